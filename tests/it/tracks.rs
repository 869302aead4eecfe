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
