//! The synthetic studio: determinism, cloth flare, BVH loading and
//! retargeting against the real clips in `../shared/data`, renderer sanity,
//! output layout and the CLI.

use std::path::Path;

use fitmirror::skeleton::{JOINT_COUNT, Joint, Track};
use fitmirror::studio::body::BodyParams;
use fitmirror::studio::bvh::{Bvh, BvhError};
use fitmirror::studio::capture::{self, CaptureSpec, FaultParams, ShopperSpec};
use fitmirror::studio::garments::GarmentKind;
use fitmirror::studio::motion::{MotionSpec, Performance, Procedural};
use fitmirror::studio::retarget::{JointMap, RetargetOptions, Retargeted};

use crate::util::{fitmirror_bin, shared_data, tempdir};

fn small_capture(g: GarmentKind, m: Procedural, frames: usize, seed: u64) -> CaptureSpec {
    let mut s = CaptureSpec::new(g, vec![MotionSpec::procedural(m)]);
    s.width = 160;
    s.height = 120;
    s.frames = Some(frames);
    s.seed = seed;
    s
}

fn files_under(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_other_seed_other_frames() {
    let t = tempdir();
    let spec = small_capture(GarmentKind::Dress, Procedural::TurnFast, 4, 7);
    let quiet = |_: usize, _: usize| {};
    capture::render_capture(&spec, &t.path().join("a"), &quiet).unwrap();
    capture::render_capture(&spec, &t.path().join("b"), &quiet).unwrap();
    let a = files_under(&t.path().join("a"));
    let b = files_under(&t.path().join("b"));
    assert_eq!(a.len(), 4 + 4 + 2);
    assert_eq!(a, b);
    let mut other = spec.clone();
    other.seed = 8;
    capture::render_capture(&other, &t.path().join("c"), &quiet).unwrap();
    let c = files_under(&t.path().join("c"));
    let frame = |v: &[(String, Vec<u8>)]| {
        v.iter()
            .find(|(n, _)| n.ends_with("000001.png") && n.starts_with("frames"))
            .unwrap()
            .1
            .clone()
    };
    assert_ne!(frame(&a), frame(&c));
}

fn hem_radii(m: Procedural, seconds: f64) -> Vec<f32> {
    let rig = BodyParams::model().rig();
    let perf = Performance::new(&[MotionSpec::procedural(m)], &rig, 1).unwrap();
    let n = (seconds.min(perf.duration()) * 30.0) as usize;
    let prep = capture::prepare(perf, Some(GarmentKind::Dress), n, 30);
    let (cloth, snaps) = prep.cloth.as_ref().unwrap();
    snaps
        .iter()
        .zip(&prep.joints)
        .map(|(s, j)| cloth.hem_radius(s, j))
        .collect()
}

#[test]
fn dress_flares_with_spin_speed_and_hangs_when_turning_slowly() {
    // Mean over the part after the spins have reached their speed (1.2 s).
    let mean_late = |v: &[f32]| {
        let a = 36.min(v.len() - 1);
        v[a..].iter().sum::<f32>() / (v.len() - a) as f32
    };
    let slow_turn = mean_late(&hem_radii(Procedural::TurnSlow, 3.0));
    let slow = mean_late(&hem_radii(Procedural::SpinSlow, 3.0));
    let fast = mean_late(&hem_radii(Procedural::SpinFast, 2.5));
    assert!(slow_turn < 0.30, "turn-slow hem radius {slow_turn}");
    assert!(
        slow >= slow_turn - 0.01,
        "spin-slow {slow} vs turn-slow {slow_turn}"
    );
    assert!(fast > slow + 0.12, "spin-fast {fast} vs spin-slow {slow}");
}

#[test]
fn every_bandai_namco_clip_loads_and_retargets_with_constant_bones() {
    let Some(dir) = shared_data("mocap/bandai_namco") else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    files.sort();
    assert!(
        files.len() >= 20,
        "{} BVH files in {}",
        files.len(),
        dir.display()
    );
    let rig = BodyParams::model().rig();
    for f in &files {
        let b = Bvh::read(f).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(b.joints.len(), 22, "{}", f.display());
        assert!(b.frame_count > 10);
        let map = JointMap::detect(&b).unwrap_or_else(|| panic!("{}: no map", f.display()));
        assert_eq!(map.name, "bandai-namco");
        let rt = Retargeted::new(&b, &map, &RetargetOptions::default(), &rig).unwrap();
        let first = rt.joints_at(0.0, &rig);
        // Faces the sensor at the start, stands about 2.5 m away on the floor.
        assert!(
            first[Joint::ShoulderLeft.index()][0] < first[Joint::ShoulderRight.index()][0],
            "{}",
            f.display()
        );
        assert!(
            (first[0][2] - 2.5).abs() < 0.05 && (first[0][1] - (-0.9 + rig.hc_height)).abs() < 0.05
        );
        let bones = |j: &[[f32; 3]; JOINT_COUNT]| -> Vec<f32> {
            Joint::ALL
                .iter()
                .filter_map(|k| {
                    k.parent().map(|p| {
                        let (a, b) = (j[k.index()], j[p.index()]);
                        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2))
                            .sqrt()
                    })
                })
                .collect()
        };
        let b0 = bones(&first);
        let mut t = 0.0;
        while t < rt.duration() {
            let j = rt.joints_at(t, &rig);
            for (x, y) in bones(&j).iter().zip(&b0) {
                assert!(
                    (x - y).abs() < 1e-4,
                    "{}: bone {x} vs {y} at {t}",
                    f.display()
                );
            }
            // Nothing flies off: every joint within 1.5 m of HipCenter.
            assert!(
                j.iter()
                    .all(|p| ((p[0] - j[0][0]).powi(2) + (p[1] - j[0][1]).powi(2)).sqrt() < 1.5)
            );
            t += 0.25;
        }
    }
}

#[test]
fn malformed_bvh_files_are_rejected_with_line_numbers() {
    let Some(dir) = shared_data("mocap/bandai_namco") else {
        return;
    };
    let text = std::fs::read_to_string(dir.join("dataset-1_bow_normal_001.bvh")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let p = Path::new("broken.bvh");
    let line_of = |t: &str| match Bvh::parse(t, p) {
        Err(BvhError::Parse { line, .. }) => line,
        other => panic!(
            "expected a parse error, got {:?}",
            other.map(|b| b.frame_count)
        ),
    };
    // A frame cut short.
    let mut v = lines.clone();
    let short: String = v[140].trim_end().rsplit_once(' ').unwrap().0.to_string();
    v[140] = &short;
    assert_eq!(line_of(&v.join("\n")), 141);
    // Fewer frames than declared.
    assert_eq!(
        line_of(&lines[..lines.len() - 3].join("\n")),
        lines.len() - 3
    );
    // A bad channel name in the hierarchy.
    let bad = text.replacen(
        "Zrotation Xrotation Yrotation",
        "Zrotation Xrotation Qrotation",
        2,
    );
    assert_eq!(line_of(&bad), 5);
    // Garbage in the motion data.
    let mut v = lines.clone();
    let g = v[200].replacen("0", "zero", 1);
    v[200] = &g;
    assert_eq!(line_of(&v.join("\n")), 201);
}

#[test]
fn renders_look_like_a_blue_screen_capture() {
    let t = tempdir();
    let mut spec = small_capture(GarmentKind::Dress, Procedural::Idle, 2, 3);
    spec.faults = FaultParams::none();
    let s = capture::render_capture(&spec, t.path(), &|_, _| {}).unwrap();
    assert_eq!(s.frames, 2);
    let frame = image::open(t.path().join("frames/000001.png"))
        .unwrap()
        .to_rgb8();
    let alpha = image::open(t.path().join("alpha/000001.png"))
        .unwrap()
        .to_luma8();
    assert_eq!((frame.width(), frame.height()), (160, 120));
    // The garment covers a plausible part of the image, with soft edges.
    let cov = alpha.pixels().filter(|p| p.0[0] > 0).count() as f32 / (160.0 * 120.0);
    assert!((0.04..0.3).contains(&cov), "coverage {cov}");
    assert!(alpha.pixels().any(|p| p.0[0] > 0 && p.0[0] < 255));
    let (mut n_bg, mut n_g) = (0, 0);
    let (mut bg, mut g) = ([0f64; 3], [0f64; 3]);
    for (x, y, px) in frame.enumerate_pixels() {
        let a = alpha.get_pixel(x, y).0[0];
        let acc = if a == 255 {
            n_g += 1;
            &mut g
        } else if a == 0 {
            n_bg += 1;
            &mut bg
        } else {
            continue;
        };
        for (a, v) in acc.iter_mut().zip(px.0) {
            *a += f64::from(v);
        }
    }
    let bg = bg.map(|v| v / f64::from(n_bg));
    let g = g.map(|v| v / f64::from(n_g));
    // Everything but the garment is blue (screen and bodysuit).
    assert!(
        bg[2] > bg[0] + 80.0 && bg[2] > bg[1] + 60.0,
        "background {bg:?}"
    );
    // The dress is red-and-cream checks: red dominates, and it is varied.
    assert!(g[0] > g[2] + 40.0, "garment {g:?}");
    let reds = frame
        .enumerate_pixels()
        .filter(|(x, y, _)| alpha.get_pixel(*x, *y).0[0] == 255)
        .map(|(_, _, p)| p.0[0])
        .collect::<Vec<_>>();
    let (lo, hi) = (reds.iter().min().unwrap(), reds.iter().max().unwrap());
    assert!(hi - lo > 80, "pattern contrast {lo}..{hi}");
    // The capture descriptor has the fields the database builder reads.
    let toml: toml::Value = std::fs::read_to_string(t.path().join("capture.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(toml["camera"]["width"].as_integer(), Some(160));
    assert_eq!(toml["camera"]["fx"].as_float(), Some(131.25));
    assert_eq!(toml["capture"]["key"].as_str(), Some("blue"));
    assert_eq!(toml["capture"]["garment"].as_str(), Some("dress"));
    assert_eq!(
        toml["capture"]["display_name"].as_str(),
        Some("Flared dress")
    );
    assert_eq!(toml["capture"]["fps"].as_integer(), Some(30));
    let track = Track::read(&t.path().join("skeleton.csv")).unwrap();
    assert_eq!(track.len(), 2);
}

#[test]
fn golden_frames() {
    // Small, fault-free and faulty renders of each garment; a change in
    // geometry, shading, pattern, cloth or noise changes these checksums.
    let mut got = Vec::new();
    for (g, m) in [
        (GarmentKind::Dress, Procedural::SpinFast),
        (GarmentKind::Jacket, Procedural::Wave),
        (GarmentKind::Tshirt, Procedural::ArmsRaise),
    ] {
        for faults in [false, true] {
            let t = tempdir();
            let mut spec = small_capture(g, m, 1, 11);
            spec.width = 80;
            spec.height = 60;
            if !faults {
                spec.faults = FaultParams::none();
            }
            capture::render_capture(&spec, t.path(), &|_, _| {}).unwrap();
            let rgb = image::open(t.path().join("frames/000000.png"))
                .unwrap()
                .to_rgb8();
            got.push(xxhash_rust::xxh3::xxh3_64(rgb.as_raw()));
        }
    }
    let want: [u64; 6] = [
        0xc28bb5114c475135,
        0xf9aa2a507f833e57,
        0xbf3b637e085a6968,
        0x984d31122b1d9b6e,
        0xdd03986101321616,
        0x5b43b49cb10450df,
    ];
    assert_eq!(got, want, "golden checksums: {got:#018x?}");
}

#[test]
fn shopper_has_noisy_skeleton_and_ground_truth() {
    let t = tempdir();
    let mut spec = ShopperSpec::new(vec![MotionSpec::procedural(Procedural::TurnFast)]);
    spec.width = 160;
    spec.height = 120;
    spec.frames = Some(3);
    spec.with_garment = Some(GarmentKind::Dress);
    capture::render_shopper(&spec, t.path(), &|_, _| {}).unwrap();
    for d in ["frames", "truth", "truth_alpha"] {
        assert!(t.path().join(d).join("000002.png").is_file(), "{d}");
    }
    let noisy = Track::read(&t.path().join("skeleton.csv")).unwrap();
    let clean = Track::read(&t.path().join("truth_skeleton.csv")).unwrap();
    assert_eq!((noisy.len(), clean.len()), (3, 3));
    assert_ne!(noisy.frames[1].joints, clean.frames[1].joints);
    let frame = image::open(t.path().join("frames/000001.png"))
        .unwrap()
        .to_rgb8();
    let truth = image::open(t.path().join("truth/000001.png"))
        .unwrap()
        .to_rgb8();
    let alpha = image::open(t.path().join("truth_alpha/000001.png"))
        .unwrap()
        .to_luma8();
    let mut covered = 0;
    for (x, y, a) in alpha.enumerate_pixels() {
        if a.0[0] == 0 {
            // Outside the garment the ground truth is the shopper's frame.
            assert_eq!(frame.get_pixel(x, y), truth.get_pixel(x, y), "({x}, {y})");
        } else {
            covered += 1;
        }
    }
    assert!(covered > 500, "{covered}");
    let toml: toml::Value = std::fs::read_to_string(t.path().join("capture.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(toml["shopper"]["garment"].as_str(), Some("dress"));
}

#[test]
fn cli_synth_capture_and_its_errors() {
    let t = tempdir();
    let out = t.path().join("cap");
    let run = |args: &[&str]| {
        std::process::Command::new(fitmirror_bin())
            .args(args)
            .output()
            .unwrap()
    };
    let ok = run(&[
        "synth",
        "capture",
        "--garment",
        "tshirt",
        "--motion",
        "wave",
        "--frames",
        "2",
        "--size",
        "96x72",
        "--key",
        "green",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(out.join("frames/000001.png").is_file() && out.join("alpha/000001.png").is_file());
    let sheet = t.path().join("sheet.png");
    let s = run(&[
        "synth",
        "sheet",
        out.to_str().unwrap(),
        "--out",
        sheet.to_str().unwrap(),
    ]);
    assert!(s.status.success() && sheet.is_file());
    let bad = run(&[
        "synth",
        "capture",
        "--garment",
        "tshirt",
        "--motion",
        "moonwalk",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("moonwalk"));
    let broken = t.path().join("broken.bvh");
    std::fs::write(&broken, "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n").unwrap();
    let bad = run(&[
        "synth",
        "capture",
        "--garment",
        "dress",
        "--motion",
        broken.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("broken.bvh:4"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
