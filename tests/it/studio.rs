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
    let mut out: Vec<(String, Vec<u8>)> = crate::util::files_below(dir)
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(dir).unwrap().display().to_string();
            (rel, std::fs::read(&p).unwrap())
        })
        .collect();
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

// ---- Skeletons that look like the Kinect SDK's (docs/studio-skeletons.md) ----

use fitmirror::skeleton::{JointState, Skeleton};
use fitmirror::studio::motion::Pose;
use fitmirror::studio::sensor::{self, MEASURE_COUNT};

/// The PRECOG 2016 medians (per recording, then over the 48 recordings),
/// in [`sensor::MEASURES`] order, metres.
const REAL_MEDIANS: [f32; MEASURE_COUNT] = [
    0.081, 0.359, 0.184, 0.197, 0.247, 0.233, 0.081, 0.104, 0.487, 0.374, 0.088, -0.072, -0.011,
    0.063, 0.049, 0.418, 0.056, -0.109, 0.174, -0.022, 0.145, 0.332, 1.567,
];

/// Bones (the first 11 measures) within `rel` of `want`, offsets and
/// widths within `abs_m`, the Head-Foot span within twice that (the
/// recordings' per-frame span is 2 cm shorter than the sum of their median
/// parts: kicks and crouches lower the head).
fn assert_close(got: &[f32; MEASURE_COUNT], want: &[f32; MEASURE_COUNT], rel: f32, abs_m: f32) {
    for (i, (name, _)) in sensor::MEASURES.iter().enumerate() {
        let (g, w) = (got[i], want[i]);
        let ok = if i < 11 {
            (g - w).abs() <= rel * w
        } else if i == MEASURE_COUNT - 1 {
            (g - w).abs() <= 2.0 * abs_m
        } else {
            (g - w).abs() <= abs_m
        };
        assert!(ok, "{name}: studio {g:.3}, real {w:.3}");
    }
}

fn front_facing() -> Vec<MotionSpec> {
    sensor::FRONT_FACING_MOTIONS
        .iter()
        .map(|m| MotionSpec::parse(m).unwrap())
        .collect()
}

fn body(height_m: f32) -> BodyParams {
    BodyParams {
        height_m,
        width: 1.0,
        ..BodyParams::default()
    }
}

#[test]
fn studio_skeletons_have_the_sdk_proportions() {
    let (before, after) = sensor::measure_studio(&body(1.72), &front_facing(), 1).unwrap();
    // The reported skeleton of a 1.72 m body is the recordings' median
    // skeleton: bones within 6 %, offsets within 1.5 cm.
    assert_close(&after, &REAL_MEDIANS, 0.06, 0.015);
    // The anatomical one was not (thigh 0.41 against 0.49, upper arm 0.30
    // against 0.25, shoulders 2 cm instead of 11 cm below ShoulderCenter).
    assert!((before[8] - REAL_MEDIANS[8]).abs() > 0.06, "{}", before[8]);
    assert!((before[4] - REAL_MEDIANS[4]).abs() > 0.04, "{}", before[4]);
    assert!(
        (before[17] - REAL_MEDIANS[17]).abs() > 0.06,
        "{}",
        before[17]
    );
    // Tall and short bodies scale: every measure is the same fraction of
    // the height.
    let (_, tall) = sensor::measure_studio(&body(1.95), &front_facing(), 1).unwrap();
    let (_, short) = sensor::measure_studio(&body(1.55), &front_facing(), 1).unwrap();
    for i in 0..MEASURE_COUNT {
        let (t, s) = (tall[i] / 1.95, short[i] / 1.55);
        assert!(
            (t - s).abs() < 0.004,
            "{}: {t:.4} vs {s:.4} of the height",
            sensor::MEASURES[i].0
        );
    }
}

#[test]
fn studio_skeletons_match_the_real_recordings() {
    let Some(dir) = shared_data("kinect/precog16") else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 48, "{}", dir.display());
    let per: Vec<_> = files
        .iter()
        .map(|f| sensor::measure(&Track::read(f).unwrap().frames))
        .collect();
    let real = sensor::median_over(&per);
    // The measuring tool reproduces the documented medians.
    assert_close(&real, &REAL_MEDIANS, 0.01, 0.002);
    let (_, after) = sensor::measure_studio(&body(1.72), &front_facing(), 1).unwrap();
    assert_close(&after, &real, 0.06, 0.015);
}

fn turned(yaw_deg: f32) -> ([[f32; 3]; JOINT_COUNT], Skeleton) {
    let rig = BodyParams::model().rig();
    let mut p = Pose::neutral(&rig);
    p.yaw = yaw_deg.to_radians();
    let j = p.joints(&rig);
    (j, sensor::report(0.0, &j, &rig))
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn sensor_swaps_left_and_right_past_90_degrees_of_turn() {
    for yaw in [0.0f32, 45.0, 80.0, -80.0, 100.0, -100.0, 135.0, 180.0] {
        let (j, s) = turned(yaw);
        let swapped = yaw.abs() > 90.0;
        assert!(
            (sensor::turn_away_deg(&j) - yaw.abs()).abs() < 2.0,
            "{yaw}: {}",
            sensor::turn_away_deg(&j)
        );
        for (l, r) in [
            (Joint::HandLeft, Joint::HandRight),
            (Joint::ShoulderLeft, Joint::ShoulderRight),
            (Joint::KneeLeft, Joint::KneeRight),
        ] {
            let near_own = dist(s.joint(l), j[l.index()]) < dist(s.joint(l), j[r.index()]);
            assert_eq!(near_own, !swapped, "yaw {yaw}: {l:?}");
        }
    }
    // The skeleton of a back looks like the skeleton of a front: the
    // reported right shoulder has the larger x, as in the recordings.
    let (_, back) = turned(180.0);
    let (_, front) = turned(0.0);
    assert!(back.joint(Joint::ShoulderRight)[0] > back.joint(Joint::ShoulderLeft)[0]);
    assert!(front.joint(Joint::ShoulderRight)[0] > front.joint(Joint::ShoulderLeft)[0]);
    // Spine behind HipCenter (farther from the sensor) either way.
    for s in [back, front] {
        assert!(s.joint(Joint::Spine)[2] > s.joint(Joint::HipCenter)[2] + 0.03);
    }
}

#[test]
fn hidden_joints_are_inferred() {
    let inferred = |s: &Skeleton| -> Vec<Joint> {
        Joint::ALL
            .into_iter()
            .filter(|&k| s.state(k) == JointState::Inferred)
            .collect()
    };
    let (_, front) = turned(0.0);
    assert!(inferred(&front).is_empty(), "{:?}", inferred(&front));
    // Turned 90 degrees to its left, the subject shows the sensor its right
    // side: the left arm and leg are behind the body.
    let (_, side) = turned(90.0);
    let hidden = inferred(&side);
    for k in [
        Joint::ShoulderLeft,
        Joint::ElbowLeft,
        Joint::WristLeft,
        Joint::HipLeft,
        Joint::KneeLeft,
        Joint::AnkleLeft,
    ] {
        assert!(hidden.contains(&k), "{k:?} not inferred: {hidden:?}");
    }
    for k in [Joint::ElbowRight, Joint::KneeRight, Joint::HipCenter] {
        assert!(!hidden.contains(&k), "{k:?} inferred: {hidden:?}");
    }
    // Back to the sensor with the arms held forward: the hands are behind
    // the torso.
    let rig = BodyParams::model().rig();
    let mut p = Pose::neutral(&rig);
    p.yaw = std::f32::consts::PI;
    for s in 0..2 {
        p.upper_arm[s] = [0.0, 1.4];
        p.forearm[s] = [0.0, 1.4];
    }
    let s = sensor::report(0.0, &p.joints(&rig), &rig);
    for k in [Joint::HandLeft, Joint::HandRight, Joint::WristLeft] {
        assert_eq!(s.state(k), JointState::Inferred, "{k:?}");
    }
}

#[test]
fn inferred_joints_jitter_more() {
    let (_, mut clean) = turned(90.0);
    clean.states = [JointState::Tracked; JOINT_COUNT];
    clean.states[Joint::ElbowLeft.index()] = JointState::Inferred;
    let frames = vec![clean; 4000];
    let mut noisy = frames.clone();
    let params = fitmirror::studio::noise::NoiseParams {
        inferred_rate: 0.0,
        lost_rate: 0.0,
        ..Default::default()
    };
    fitmirror::studio::noise::apply(&mut noisy, &params, 3);
    let rms = |k: Joint| {
        let s: f32 = noisy
            .iter()
            .map(|s| dist(s.joint(k), clean.joint(k)).powi(2))
            .sum();
        (s / noisy.len() as f32).sqrt()
    };
    let (hidden, seen) = (rms(Joint::ElbowLeft), rms(Joint::ElbowRight));
    let f = params.inferred_jitter_factor;
    assert!(
        hidden > seen * f * 0.8 && hidden < seen * f * 1.2,
        "{hidden} vs {seen}"
    );
    assert!(
        noisy
            .iter()
            .all(|s| s.state(Joint::ElbowLeft) == JointState::Inferred)
    );
}

#[test]
fn captures_and_shoppers_write_the_sensor_skeleton() {
    let t = tempdir();
    let spec = small_capture(GarmentKind::Tshirt, Procedural::HalfTurnLeft, 4, 3);
    let mut spec = spec;
    spec.width = 80;
    spec.height = 60;
    spec.frames = Some(80);
    capture::render_capture(&spec, t.path(), &|_, _| {}).unwrap();
    let track = Track::read(&t.path().join("skeleton.csv")).unwrap();
    let rig = spec.body.rig();
    let perf = Performance::new(&spec.motions, &rig, spec.seed).unwrap();
    let mut swapped = 0;
    for (k, s) in track.frames.iter().enumerate() {
        let (j, _) = perf.sample(k as f64 / 30.0);
        let want = sensor::report(s.t_ms, &j, &rig);
        for i in 0..JOINT_COUNT {
            assert!(dist(s.joints[i], want.joints[i]) < 1e-4, "frame {k}");
            assert_eq!(s.states[i], want.states[i], "frame {k}");
        }
        if sensor::turn_away_deg(&j) > 90.0 {
            swapped += 1;
            // Still reported as facing the sensor.
            assert!(s.joint(Joint::ShoulderRight)[0] > s.joint(Joint::ShoulderLeft)[0]);
        }
    }
    assert!(swapped > 10, "{swapped}");
}

// ---- The fitting session's repertoire for real shoppers ----

/// Joints of motion `m` (natural speed) at fraction `u` of its duration.
fn at(m: Procedural, u: f64) -> [[f32; 3]; JOINT_COUNT] {
    let rig = BodyParams::model().rig();
    let perf = Performance::new(&[MotionSpec::procedural(m)], &rig, 5).unwrap();
    perf.sample(perf.duration() * u).0
}

fn j(p: &[[f32; 3]; JOINT_COUNT], k: Joint) -> [f32; 3] {
    p[k.index()]
}

#[test]
fn new_motions_reach_their_poses() {
    use Joint::*;
    // Arms forward: both hands at shoulder height, far in front of the body.
    let p = at(Procedural::ArmsForward, 0.5);
    for (h, s) in [(HandLeft, ShoulderLeft), (HandRight, ShoulderRight)] {
        assert!(j(&p, h)[2] < j(&p, s)[2] - 0.5, "{h:?} forward");
        assert!((j(&p, h)[1] - j(&p, s)[1]).abs() < 0.12, "{h:?} level");
    }
    // Arm directions: over the motion the hands go forward, overhead,
    // sideways and behind the body.
    let rig = BodyParams::model().rig();
    let perf = Performance::new(
        &[MotionSpec::procedural(Procedural::ArmDirections)],
        &rig,
        5,
    )
    .unwrap();
    let (mut fwd, mut up, mut side, mut back) = (false, false, false, false);
    let mut t = 0.0;
    while t < perf.duration() {
        let p = perf.sample(t).0;
        let (h, sh, hc) = (j(&p, HandRight), j(&p, ShoulderRight), j(&p, HipCenter));
        fwd |= h[2] < sh[2] - 0.5 && (h[1] - sh[1]).abs() < 0.15;
        up |= h[1] > j(&p, Head)[1] + 0.3;
        side |= h[0] > sh[0] + 0.5 && (h[1] - sh[1]).abs() < 0.15;
        back |= h[2] > hc[2] + 0.2;
        t += 1.0 / 30.0;
    }
    assert!(fwd && up && side && back, "{fwd} {up} {side} {back}");
    // Hands on hips: wrists beside the hips, elbows out past the shoulders.
    let p = at(Procedural::HandsOnHips, 0.5);
    for (w, hip, e, s) in [
        (WristLeft, HipLeft, ElbowLeft, ShoulderLeft),
        (WristRight, HipRight, ElbowRight, ShoulderRight),
    ] {
        assert!(dist(j(&p, w), j(&p, hip)) < 0.2, "{w:?}");
        let out = |k: Joint| (j(&p, k)[0] - j(&p, HipCenter)[0]).abs();
        assert!(out(e) > out(s) + 0.08, "{e:?} out");
    }
    // Reach: the right hand forward and above the head, then the left hand
    // across the body's midline.
    let p = at(Procedural::Reach, 0.25);
    assert!(j(&p, HandRight)[1] > j(&p, Head)[1]);
    assert!(j(&p, HandRight)[2] < j(&p, ShoulderRight)[2] - 0.4);
    let p = at(Procedural::Reach, 0.75);
    assert!(j(&p, HandLeft)[0] > j(&p, HipCenter)[0] + 0.05);
    // Look over the shoulder: the hips turned away past 90 degrees each
    // way, the chest twisted back towards the sensor.
    for (u, sign) in [(0.25, 1.0f32), (0.75, -1.0)] {
        let p = at(Procedural::LookOverShoulder, u);
        assert!(sensor::turn_away_deg(&p) > 90.0, "{u}");
        let (pelvis, chest) = fitmirror::studio::body::body_frames(&p);
        let yaw = |f: [f32; 3]| f[0].atan2(-f[2]).to_degrees();
        assert!(sign * yaw(pelvis.fwd) < -100.0 || sign * yaw(pelvis.fwd) > 100.0);
        let twist = (yaw(pelvis.fwd) - yaw(chest.fwd)).abs();
        assert!(twist > 20.0 && twist < 60.0, "{twist}");
    }
    // Side steps: two steps to the subject's left (-x) and back.
    let start = j(&at(Procedural::SideSteps, 0.0), HipCenter)[0];
    let mid = j(&at(Procedural::SideSteps, 0.5), HipCenter)[0];
    let end = j(&at(Procedural::SideSteps, 1.0), HipCenter)[0];
    assert!(mid < start - 0.3, "{start} -> {mid}");
    assert!((end - start).abs() < 0.01);
    // Half turns: the back to the sensor at the middle, one turning left
    // and the other right on the way.
    let yaw_at = |m, u| {
        let (pelvis, _) = fitmirror::studio::body::body_frames(&at(m, u));
        pelvis.fwd[0].atan2(-pelvis.fwd[2]).to_degrees()
    };
    for m in [Procedural::HalfTurnLeft, Procedural::HalfTurnRight] {
        assert!(sensor::turn_away_deg(&at(m, 0.5)) > 160.0, "{}", m.name());
    }
    let (l, r) = (
        yaw_at(Procedural::HalfTurnLeft, 0.2),
        yaw_at(Procedural::HalfTurnRight, 0.2),
    );
    assert!(l * r < 0.0 && l.abs() > 30.0 && r.abs() > 30.0, "{l} {r}");
}

#[test]
fn fitting_session_holds_the_repertoire_at_two_speeds() {
    let rig = BodyParams::model().rig();
    let perf = Performance::new(
        &[MotionSpec::procedural(Procedural::FittingSession)],
        &rig,
        1,
    )
    .unwrap();
    let names = perf.segment_names();
    let has = |n: &str| names.iter().any(|s| s.split('@').next() == Some(n));
    for m in [
        "idle",
        "turn-slow",
        "turn-fast",
        "spin-slow",
        "spin-fast",
        "arms-raise",
        "wave",
        "walk-in-place",
        "twist",
        "bow",
        "arms-forward",
        "arm-directions",
        "hands-on-hips",
        "reach",
        "look-over-shoulder",
        "side-steps",
        "half-turn-left",
        "half-turn-right",
    ] {
        assert!(has(m), "{m} missing from {names:?}");
    }
    for m in ["arms-raise", "side-steps"] {
        let speeds: std::collections::BTreeSet<String> = names
            .iter()
            .filter(|s| s.split('@').next() == Some(m))
            .cloned()
            .collect();
        assert!(speeds.len() >= 2, "{m}: {speeds:?}");
    }
    // One clip (every part starts and ends neutral), about 1.5 minutes.
    assert_eq!(perf.clip_count(), 1);
    assert!(
        (80.0..100.0).contains(&perf.duration()),
        "{}",
        perf.duration()
    );
    // The arm motions come first: the demo's T-shirt capture (25 s) holds
    // them all.
    for (i, n) in names.iter().enumerate() {
        let arm = ["arms-forward", "arm-directions", "hands-on-hips", "reach"]
            .iter()
            .any(|m| n.starts_with(m));
        if arm {
            assert!(perf.segment_at(24.0) >= i, "{n} after 24 s");
        }
    }
}

#[test]
fn cli_synth_proportions_and_skeleton_sheet() {
    let run = |args: &[&str]| {
        std::process::Command::new(fitmirror_bin())
            .args(args)
            .output()
            .unwrap()
    };
    // The studio's own table (no recordings given): every measure, the
    // anatomical thigh and the reported one.
    let out = run(&["synth", "proportions", "--height", "1.72"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 2 + MEASURE_COUNT, "{text}");
    let thigh = text.lines().find(|l| l.starts_with("| thigh")).unwrap();
    assert!(thigh.ends_with("| - | 0.413 | 0.487 |"), "{thigh}");
    let bad = run(&["synth", "proportions", "/nonexistent/track.csv"]);
    assert_eq!(bad.status.code(), Some(1));
    // A sheet with the skeleton drawn differs from one without.
    let t = tempdir();
    let dir = t.path().join("shop");
    let mut spec = ShopperSpec::new(vec![MotionSpec::procedural(Procedural::ArmsForward)]);
    spec.width = 160;
    spec.height = 120;
    spec.frames = Some(2);
    capture::render_shopper(&spec, &dir, &|_, _| {}).unwrap();
    let sheet = |name: &str, extra: &[&str]| {
        let p = t.path().join(name);
        let mut args = vec!["synth", "sheet", dir.to_str().unwrap(), "--out"];
        args.push(p.to_str().unwrap());
        args.extend_from_slice(extra);
        let o = run(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        image::open(&p).unwrap().to_rgb8()
    };
    let plain = sheet("plain.png", &[]);
    let bones = sheet("bones.png", &["--skeleton"]);
    assert_eq!(plain.dimensions(), bones.dimensions());
    let changed = plain
        .pixels()
        .zip(bones.pixels())
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 50, "{changed}");
}
