#!/usr/bin/env python3
"""Optical-flow accuracy and time: the project's DIS flow (examples/flow.rs)
side by side with OpenCV's DIS presets, single thread, on Sintel alley_1
(clean pass, frame 2 -> 3 by default).

    pip install opencv-python-headless
    cargo build --release --example flow
    python3 benches/flow_vs_opencv.py [SINTEL_DIR] [--frame 2]

Times are medians: wall clock and the thread's CPU time (the second is
what a machine shared with other jobs inflates least). EPE is the mean
end-point error over all pixels (ignoring Sintel's invalid
mask) and over non-occluded ones (occlusion mask == 0).

This is one small-motion pair; `benches/flow_large_motion.py` runs it in
both passes beside pairs with large motions and exact ground truth.
"""
import argparse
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


def epe(flow, gt, occ, invalid):
    e = np.linalg.norm(flow - gt, axis=2)
    valid = ~invalid
    return float(e[valid].mean()), float(e[valid & ~occ].mean())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sintel", nargs="?", default=os.path.join(ROOT, "../shared/data/flow/sintel"))
    ap.add_argument("--scene", default="alley_1")
    ap.add_argument("--frame", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--bin", default=None, help="path of the built flow example")
    ap.add_argument("--ours", action="append", default=[],
                    help="extra settings for our flow, e.g. 'outer=2 iterations=8' "
                         "(repeatable: one row each)")
    ap.add_argument("--no-opencv", action="store_true", help="only run ours")
    args = ap.parse_args()
    cv2.setNumThreads(1)

    d = os.path.join(args.sintel, "clean", args.scene)
    fa = os.path.join(d, f"frame_{args.frame:04d}.png")
    fb = os.path.join(d, f"frame_{args.frame + 1:04d}.png")
    gt = read_flo(os.path.join(d, "gt", f"frame_{args.frame:04d}.flo"))
    occ = cv2.imread(os.path.join(d, "gt", "occlusions", f"frame_{args.frame:04d}.png"), 0) > 127
    inv_path = os.path.join(d, "gt", "invalid", f"frame_{args.frame:04d}.png")
    invalid = cv2.imread(inv_path, 0) > 127 if os.path.exists(inv_path) else np.zeros_like(occ)
    a = cv2.imread(fa, cv2.IMREAD_GRAYSCALE)
    b = cv2.imread(fb, cv2.IMREAD_GRAYSCALE)
    h, w = a.shape
    print(f"{args.scene} frame {args.frame} -> {args.frame + 1}, {w}x{h}, one thread, "
          f"median of {args.repeat} runs")
    print(f"{'method':<28}{'EPE all':>10}{'EPE noc':>10}{'wall ms':>10}{'CPU ms':>10}")

    presets = [] if args.no_opencv else [("opencv DIS ultrafast", cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST),
                         ("opencv DIS fast", cv2.DISOPTICAL_FLOW_PRESET_FAST),
                         ("opencv DIS medium", cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)]
    for name, preset in presets:
        dis = cv2.DISOpticalFlow_create(preset)
        flow = None
        ts, cs = [], []
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.thread_time()
            flow = dis.calc(a, b, None)
            cs.append((time.thread_time() - c) * 1e3)
            ts.append((time.perf_counter() - t) * 1e3)
        ea, en = epe(flow, gt, occ, invalid)
        print(f"{name:<28}{ea:>10.3f}{en:>10.3f}{statistics.median(ts):>10.2f}"
              f"{statistics.median(cs):>10.2f}")

    exe = args.bin or os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")),
                                   "release", "examples", "flow")
    if not os.path.exists(exe):
        sys.exit(f"{exe} is missing: run `cargo build --release --example flow` first")
    for extra in [""] + args.ours:
        sets = []
        for kv in extra.split():
            sets += ["--set", kv]
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "out.flo")
            r = subprocess.run([exe, fa, fb, out, "--repeat", str(args.repeat)] + sets,
                               check=True, capture_output=True, text=True)
            m = re.search(r"median ([0-9.]+) ms", r.stdout)
            c = re.search(r"thread CPU median ([0-9.]+) ms", r.stdout)
            ours = read_flo(out)
        ea, en = epe(ours, gt, occ, invalid)
        label = "fitmirror DIS " + (extra or "(default)")
        print(f"{label:<28}{ea:>10.3f}{en:>10.3f}{float(m.group(1)):>10.2f}"
              f"{float(c.group(1)):>10.2f}")


if __name__ == "__main__":
    main()
