//! Track files against the real recordings in `../shared/data`.

use fitmirror::skeleton::{JOINT_COUNT, Track};

use crate::util::shared_data;

#[test]
fn every_precog_file_loads() {
    let Some(dir) = shared_data("kinect/precog16") else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    assert_eq!(
        files.len(),
        48,
        "expected 48 PRECOG recordings in {}",
        dir.display()
    );
    for f in files {
        let t = Track::read(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            (142..=504).contains(&t.len()),
            "{}: {} frames",
            f.display(),
            t.len()
        );
        let s = &t.frames[0];
        assert!(s.joints.iter().all(|p| p.iter().all(|v| v.is_finite())));
        // Kinect space: the shopper stands 1-4 m away; ShoulderRight has the larger x.
        assert!((1.0..4.5).contains(&s.joints[0][2]), "{}", f.display());
        assert_eq!(s.states.len(), JOINT_COUNT);
    }
}

#[test]
fn precog_converts_to_csv_and_back() {
    let Some(dir) = shared_data("kinect/precog16") else {
        return;
    };
    let t = Track::read(&dir.join("Seq1_1.csv")).unwrap();
    let tmp = crate::util::tempdir();
    let out = tmp.path().join("t.csv");
    t.write_csv(&out).unwrap();
    let back = Track::read(&out).unwrap();
    assert_eq!(back.len(), t.len());
    for (a, b) in back.frames.iter().zip(&t.frames) {
        for (p, q) in a.joints.iter().zip(&b.joints) {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 2e-6);
            }
        }
    }
}

/// A CSV track of `rows` (t_ms, clip, then the same joint for all 20).
fn csv(rows: &[(f64, u32, [f32; 3], u8)]) -> String {
    let mut s = Track::csv_header();
    s.push('\n');
    for (t, clip, p, st) in rows {
        s.push_str(&format!("{t},{clip}"));
        for j in 0..JOINT_COUNT {
            let x = p[0] + j as f32 * 0.01;
            s.push_str(&format!(",{x},{},{},{st}", p[1], p[2]));
        }
        s.push('\n');
    }
    s
}

/// Regression (issue 18, item 7): timestamps going backwards or repeated,
/// coordinates of 1e30 and all-zero recordings were accepted silently.
/// Each is an error naming its line; `track` says how many frames are usable.
#[test]
fn implausible_tracks_are_reported_with_their_line() {
    let p = std::path::Path::new("t.csv");
    let ok = [0.1, 0.2, 2.5];
    let err = |text: &str| Track::parse(text, p).unwrap_err().to_string();
    let e = err(&csv(&[(0.0, 0, ok, 2), (33.0, 0, ok, 2), (20.0, 0, ok, 2)]));
    assert!(e.starts_with("t.csv:4:1: t_ms 20 does not increase"), "{e}");
    let e = err(&csv(&[(0.0, 0, ok, 2), (0.0, 0, ok, 2)]));
    assert!(
        e.starts_with("t.csv:3:1:") && e.contains("line 2 has 0"),
        "{e}"
    );
    // A new clip may start its clock again.
    let t = Track::parse(&csv(&[(50.0, 0, ok, 2), (0.0, 1, ok, 2)]), p).unwrap();
    assert_eq!(t.len(), 2);
    let e = err(&csv(&[(0.0, 0, ok, 2), (33.0, 0, [1e30, 0.2, 2.5], 2)]));
    assert!(
        e.starts_with("t.csv:3:6:") && e.contains("beyond 10 m"),
        "{e}"
    );
    let e = err(&csv(&[(0.0, 0, [0.0, 0.2, -10.5], 2)]));
    assert!(
        e.starts_with("t.csv:2:11:") && e.contains("`-10.5` m is beyond 10 m"),
        "{e}"
    );
    // All zero (x is 0.01 j: make every joint exactly zero).
    let mut zero = Track::csv_header();
    zero.push('\n');
    for i in 0..3 {
        zero.push_str(&format!("{},0", i * 33));
        for _ in 0..JOINT_COUNT {
            zero.push_str(",0,0,0,2");
        }
        zero.push('\n');
    }
    let e = err(&zero);
    assert!(
        e.starts_with("t.csv:2:1: none of the 3 frames has a usable joint"),
        "{e}"
    );
    // A zero joint among real ones is not tracked, not a body part at the sensor.
    let t = Track::parse(&csv(&[(0.0, 0, [0.0, 0.0, 0.0], 2), (33.0, 0, ok, 2)]), p).unwrap();
    assert!(t.frames[0].states[1].is_usable(), "x = 0.01: not all zero");
    assert!(!t.frames[0].states[0].is_usable(), "joint 0 at the origin");
}

#[test]
fn track_command_reports_usable_frames() {
    let tmp = crate::util::tempdir();
    let f = tmp.path().join("t.csv");
    let ok = [0.1, 0.2, 2.5];
    std::fs::write(
        &f,
        csv(&[(0.0, 0, ok, 2), (33.0, 0, ok, 0), (66.0, 0, ok, 2)]),
    )
    .unwrap();
    let out = std::process::Command::new(crate::util::fitmirror_bin())
        .arg("track")
        .arg(&f)
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("usable frames (torso tracked): 2 of 3"), "{s}");
}
