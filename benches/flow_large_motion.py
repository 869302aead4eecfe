#!/usr/bin/env python3
"""Optical flow on large motions with known ground truth: the project's DIS
flow (examples/flow.rs) beside OpenCV's DIS presets, single thread, all in
one run.

    pip install opencv-python-headless
    cargo build --release --example flow
    python3 benches/flow_large_motion.py [SINTEL_DIR] [--repeat 9] [--ours "k=v ..."]

Sintel alley_1 (frame 2 -> 3) moves about 3 px on average, too little to
test the coarse levels. Besides the real pair (clean and final) this runs
pairs built from it whose ground truth is exact:

- `cam-shift`, `cam-rotzoom`: frame 3 moved by a global affine map `h`
  (a camera motion added to the real one): `B'(y) = B(h^-1(y))`, so the
  flow is `h(x + gt(x)) - x` and the real occlusions are kept, plus every
  pixel that leaves the frame.
- `two-motion`: frame 2 against itself, its background moved by one affine
  map and an elliptical region by another (a foreground object crossing
  it); the background the region covers in B is occluded, and so is
  whatever leaves the frame.

Each is built from the clean and from the final pass (the same geometry;
final adds blur, fog and noise). EPE is the mean end-point error over all
valid pixels and over the non-occluded ones; times are medians of the
thread's CPU time (what a shared machine inflates least) and wall clock.
"""
import argparse
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def read_flo(path):
    with open(path, "rb") as f:
        tag = np.frombuffer(f.read(4), "<f4")[0]
        assert abs(tag - 202021.25) < 1e-3, f"{path}: not a .flo file"
        w, h = np.frombuffer(f.read(8), "<i4")
        data = np.frombuffer(f.read(), "<f4", count=int(w) * int(h) * 2)
    return data.reshape(int(h), int(w), 2)


def affine(w, h, deg=0.0, scale=1.0, tx=0.0, ty=0.0, cx=None, cy=None):
    """2x3 map: rotation by `deg` and zoom `scale` about (cx, cy) (default
    the image centre), then a shift (tx, ty)."""
    cx = w / 2 if cx is None else cx
    cy = h / 2 if cy is None else cy
    c, s = scale * math.cos(math.radians(deg)), scale * math.sin(math.radians(deg))
    return np.array([[c, -s, cx - c * cx + s * cy + tx],
                     [s, c, cy - s * cx - c * cy + ty]], np.float64)


def apply(m, x, y):
    return m[0, 0] * x + m[0, 1] * y + m[0, 2], m[1, 0] * x + m[1, 1] * y + m[1, 2]


def inverse(m):
    return cv2.invertAffineTransform(m)


def outside(x, y, w, h):
    return (x < 0) | (x > w - 1) | (y < 0) | (y > h - 1)


def camera_pair(a, b, gt, occ, m):
    """Frame B moved by the affine map `m` on top of the real motion."""
    h, w = a.shape
    b2 = cv2.warpAffine(b, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    qx, qy = apply(m, xs + gt[..., 0], ys + gt[..., 1])
    flow = np.stack([qx - xs, qy - ys], axis=2).astype(np.float32)
    return a, b2, flow, occ | outside(qx, qy, w, h)


def two_motion_pair(a, m_bg, m_fg, centre, radii):
    """`a` against itself: the background moved by `m_bg`, the ellipse
    (`centre`, `radii`) of `a` moved by `m_fg` and drawn over it."""
    h, w = a.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)

    def inside(x, y):
        return ((x - centre[0]) / radii[0]) ** 2 + ((y - centre[1]) / radii[1]) ** 2 <= 1.0

    bg = cv2.warpAffine(a, m_bg, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    fg = cv2.warpAffine(a, m_fg, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    # A pixel y of B shows the region when m_fg^-1(y) lies in it.
    ix, iy = apply(inverse(m_fg), xs, ys)
    b = np.where(inside(ix, iy), fg, bg)
    region = inside(xs, ys)
    bx, by = apply(m_bg, xs, ys)
    fx, fy = apply(m_fg, xs, ys)
    qx, qy = np.where(region, fx, bx), np.where(region, fy, by)
    flow = np.stack([qx - xs, qy - ys], axis=2).astype(np.float32)
    # Background whose destination the region covers in B.
    cx, cy = apply(inverse(m_fg), bx, by)
    occ = (~region & inside(cx, cy)) | outside(qx, qy, w, h)
    return a, b, flow, occ


def pairs(sintel, scene, frame):
    d = os.path.join(sintel, "clean", scene)
    gt = read_flo(os.path.join(d, "gt", f"frame_{frame:04d}.flo"))
    occ = cv2.imread(os.path.join(d, "gt", "occlusions", f"frame_{frame:04d}.png"), 0) > 127
    inv_path = os.path.join(d, "gt", "invalid", f"frame_{frame:04d}.png")
    invalid = cv2.imread(inv_path, 0) > 127 if os.path.exists(inv_path) else np.zeros_like(occ)
    out = []
    for pss in ["clean", "final"]:
        dp = os.path.join(sintel, pss, scene)
        a = cv2.imread(os.path.join(dp, f"frame_{frame:04d}.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(os.path.join(dp, f"frame_{frame + 1:04d}.png"), cv2.IMREAD_GRAYSCALE)
        if a is None or b is None:
            print(f"({pss} pass missing, skipped)")
            continue
        h, w = a.shape
        out.append((f"{pss} real", a, b, gt, occ, invalid))
        cases = [
            ("cam-shift", camera_pair(a, b, gt, occ, affine(w, h, tx=38, ty=-21))),
            ("cam-rotzoom", camera_pair(a, b, gt, occ,
                                        affine(w, h, deg=3.0, scale=1.05, tx=-26, ty=9))),
            ("two-motion", two_motion_pair(
                a, affine(w, h, deg=-1.5, tx=-47, ty=6),
                affine(w, h, tx=22, ty=-27),
                (0.62 * w, 0.48 * h), (0.13 * w, 0.23 * h))),
        ]
        for name, (pa, pb, pf, po) in cases:
            out.append((f"{pss} {name}", pa, pb, pf, po, invalid if name.startswith("cam") else
                        np.zeros_like(po)))
    return out


def epe(flow, gt, occ, invalid):
    e = np.linalg.norm(flow - gt, axis=2)
    valid = ~invalid
    return float(e[valid].mean()), float(e[valid & ~occ].mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sintel", nargs="?", default=os.path.join(ROOT, "../shared/data/flow/sintel"))
    ap.add_argument("--scene", default="alley_1")
    ap.add_argument("--frame", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--bin", default=None, help="path of the built flow example")
    ap.add_argument("--ours", action="append", default=[],
                    help="extra settings for our flow, e.g. 'iterations=4' (repeatable)")
    ap.add_argument("--only", default=None, help="run only pairs whose name contains this")
    ap.add_argument("--no-opencv", action="store_true", help="only run ours")
    args = ap.parse_args()
    if not os.path.isdir(args.sintel):
        sys.exit(f"{args.sintel}: no Sintel data")
    cv2.setNumThreads(1)
    exe = args.bin or os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")),
                                   "release", "examples", "flow")
    if not os.path.exists(exe):
        sys.exit(f"{exe} is missing: run `cargo build --release --example flow` first")
    presets = [] if args.no_opencv else [
        ("DIS ultrafast", cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST),
        ("DIS fast", cv2.DISOPTICAL_FLOW_PRESET_FAST),
        ("DIS medium", cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)]
    methods = [n for n, _ in presets] + ["ours " + (e or "(default)") for e in [""] + args.ours]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, a, b, gt, occ, invalid in pairs(args.sintel, args.scene, args.frame):
            if args.only and args.only not in name:
                continue
            mag = np.linalg.norm(gt, axis=2)[~invalid]
            res = {}
            for label, preset in presets:
                dis = cv2.DISOpticalFlow_create(preset)
                ts, cs = [], []
                for _ in range(args.repeat):
                    t, c = time.perf_counter(), time.thread_time()
                    flow = dis.calc(a, b, None)
                    cs.append((time.thread_time() - c) * 1e3)
                    ts.append((time.perf_counter() - t) * 1e3)
                res[label] = epe(flow, gt, occ, invalid) + (statistics.median(cs),
                                                            statistics.median(ts))
            fa, fb = os.path.join(tmp, "a.png"), os.path.join(tmp, "b.png")
            cv2.imwrite(fa, a)
            cv2.imwrite(fb, b)
            for extra, label in zip([""] + args.ours, methods[len(presets):]):
                sets = []
                for kv in extra.split():
                    sets += ["--set", kv]
                out = os.path.join(tmp, "out.flo")
                r = subprocess.run([exe, fa, fb, out, "--repeat", str(args.repeat)] + sets,
                                   check=True, capture_output=True, text=True)
                m = re.search(r"median ([0-9.]+) ms", r.stdout)
                c = re.search(r"thread CPU median ([0-9.]+) ms", r.stdout)
                res[label] = epe(read_flo(out), gt, occ, invalid) + (float(c.group(1)),
                                                                     float(m.group(1)))
            rows.append((name, float(mag.mean()), float(mag.max()), res))
            print(f"{name:<20} mean |gt| {mag.mean():5.1f} px, max {mag.max():5.1f}: " +
                  ", ".join(f"{k} {v[0]:.3f}/{v[1]:.3f} @{v[2]:.1f}ms" for k, v in res.items()),
                  flush=True)
    h, w = a.shape
    print(f"\n{args.scene} frame {args.frame} -> {args.frame + 1} and derived pairs, {w}x{h}, "
          f"one thread, medians of {args.repeat} runs; EPE all / non-occluded (px), CPU ms")
    print("| pair | mean / max motion px | " + " | ".join(methods) + " |")
    print("|---|---|" + "---|" * len(methods))
    for name, mm, mx, res in rows:
        print(f"| {name} | {mm:.1f} / {mx:.0f} | " +
              " | ".join(f"{res[k][0]:.3f} / {res[k][1]:.3f} ({res[k][2]:.1f})" for k in methods) +
              " |")
    if presets:
        for k in methods[len(presets):]:
            better = sum(r[3][k][0] <= r[3]["DIS medium"][0] for r in rows)
            faster = sum(r[3][k][2] <= r[3]["DIS fast"][2] for r in rows)
            print(f"{k}: EPE all <= DIS medium on {better} of {len(rows)} pairs, "
                  f"CPU <= DIS fast on {faster} of {len(rows)}")


if __name__ == "__main__":
    main()
