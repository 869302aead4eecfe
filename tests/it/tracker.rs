//! The depth tracker on rendered depth: calibration, accuracy, loss and
//! recovery, the recording layout as a skeleton source, the config key.

use fitmirror::hw::{SkeletonFrame, SkeletonSource};
use fitmirror::skeleton::zone::EngagementZone;
use fitmirror::skeleton::{JOINT_COUNT, Joint, Vec3};
use fitmirror::studio::body::BodyParams;
use fitmirror::studio::depth::{DepthNoise, DepthRenderer, DepthSpec, depth_camera, render_depth};
use fitmirror::studio::motion::{MotionSpec, Performance};
use fitmirror::tracker::{Tracker, TrackerParams, TrackerSource, TrackerState};

fn motion(names: &[&str], body: &BodyParams, seed: u64) -> Vec<[Vec3; JOINT_COUNT]> {
    let specs: Vec<MotionSpec> = names
        .iter()
        .map(|n| MotionSpec::parse(n).unwrap())
        .collect();
    let perf = Performance::new(&specs, &body.rig(), seed).unwrap();
    (0..perf.frame_count(30.0))
        .map(|i| perf.sample(i as f64 / 30.0).0)
        .collect()
}

fn error_m(a: &[Vec3; JOINT_COUNT], b: &[Vec3; JOINT_COUNT]) -> f32 {
    let mut s = 0.0;
    for j in 0..JOINT_COUNT {
        s += ((a[j][0] - b[j][0]).powi(2)
            + (a[j][1] - b[j][1]).powi(2)
            + (a[j][2] - b[j][2]).powi(2))
        .sqrt();
    }
    s / JOINT_COUNT as f32
}

#[test]
fn tracker_calibrates_tracks_and_recovers_without_recalibrating() {
    let k = depth_camera(320, 240);
    let body = BodyParams::shopper(5);
    let mut r = DepthRenderer::new(k);
    let mut tr = Tracker::new(k, TrackerParams::default(), &EngagementZone::default()).unwrap();
    let noise = DepthNoise::default();
    let mut t = 0.0;
    let mut frame = 0u64;
    let mut step =
        |r: &mut DepthRenderer, tr: &mut Tracker, j: Option<&[Vec3; JOINT_COUNT]>, blank: bool| {
            r.frame(j, &body, &noise, 7, frame);
            if blank {
                r.mm.fill(0);
            }
            frame += 1;
            t += 1000.0 / 30.0;
            *tr.process(&r.mm, t).unwrap()
        };
    for _ in 0..15 {
        step(&mut r, &mut tr, None, false);
    }
    assert_eq!(tr.state(), TrackerState::Empty, "background learned");
    let calib = motion(&["arms-raise:speed=2"], &body, 7);
    let mut errs = Vec::new();
    for j in &calib {
        let o = step(&mut r, &mut tr, Some(j), false);
        if let Some(s) = o.skeleton {
            errs.push(error_m(&s.joints, j));
        }
    }
    let shape = *tr.shape().expect("calibrated during the gesture");
    let rig = body.rig();
    // Limb lengths from the gesture (the average shape starts 2-6 cm off).
    // Straight limbs show only their whole length, not the split at the
    // elbow or knee, so the whole lengths are checked.
    let avg = fitmirror::tracker::Shape::average(body.height_m);
    for (name, est, start, truth) in [
        (
            "arm",
            shape.upper_arm + shape.forearm + shape.hand,
            avg.upper_arm + avg.forearm + avg.hand,
            rig.upper_arm + rig.forearm + rig.hand,
        ),
        (
            "leg",
            shape.thigh + shape.shank,
            avg.thigh + avg.shank,
            rig.thigh + rig.shank,
        ),
    ] {
        eprintln!("{name}: calibrated {est:.3} m, average {start:.3} m, truth {truth:.3} m");
        // Known bias: legs come out short (the body model's crotch and
        // feet differ from the studio's surface); arms within 4 cm.
        let tol = if name == "arm" { 0.04 } else { 0.10 };
        assert!((est - truth).abs() < tol, "{name}: {est} vs {truth}");
    }
    let wave = motion(&["wave"], &body, 7);
    for j in &wave[..60] {
        let o = step(&mut r, &mut tr, Some(j), false);
        let s = o.skeleton.expect("tracking through the wave");
        errs.push(error_m(&s.joints, j));
    }
    let mean = errs.iter().sum::<f32>() / errs.len() as f32;
    assert!(mean < 0.06, "mean joint error {mean} m");
    // The sensor goes dark for 10 frames while the arm moves on.
    for j in &wave[60..70] {
        let o = step(&mut r, &mut tr, Some(j), true);
        assert!(o.skeleton.is_none());
    }
    assert_eq!(tr.state(), TrackerState::Lost);
    let mut back_after = None;
    for (n, j) in wave[70..100].iter().enumerate() {
        let o = step(&mut r, &mut tr, Some(j), false);
        if let Some(s) = o.skeleton {
            back_after.get_or_insert(n);
            assert!(error_m(&s.joints, j) < 0.08, "recovered pose off");
        }
    }
    let n = back_after.expect("recovered within a second");
    assert!(n < 30);
    assert_eq!(tr.counters.calibrations, 1, "no second calibration");
    assert!(tr.counters.recoveries >= 1);
}

#[test]
fn depth_recording_plays_as_a_skeleton_source() {
    let dir = crate::util::tempdir();
    let mut spec = DepthSpec::new(vec![MotionSpec::parse("arms-raise:speed=2").unwrap()]);
    spec.width = 160;
    spec.height = 120;
    spec.empty_frames = 15;
    spec.body = BodyParams::shopper(4);
    spec.offset_m = [0.0, 0.5];
    let s = render_depth(&spec, dir.path(), &|_, _| {}).unwrap();
    assert!(s.frames > 15 + 50, "{}", s.frames);
    let last = dir.path().join(format!("depth/{:06}.png", s.frames - 1));
    assert!(last.is_file());
    let truth = fitmirror::skeleton::Track::read(&dir.path().join("truth_skeleton.csv")).unwrap();
    assert_eq!(truth.len(), s.frames);
    assert!(!truth.frames[3].states.iter().any(|s| s.is_usable()));
    let mut src = TrackerSource::open(
        dir.path(),
        TrackerParams::default(),
        &EngagementZone::default(),
        false,
    )
    .unwrap();
    let mut f = SkeletonFrame::default();
    let mut with_body = 0;
    let mut polls = 0;
    while src
        .poll(&mut f, std::time::Duration::from_millis(1))
        .unwrap()
    {
        polls += 1;
        if let Some(b) = f.bodies().first() {
            with_body += 1;
            let hc = b.skeleton.joint(Joint::HipCenter);
            assert!((hc[2] - 3.0).abs() < 0.2, "{hc:?}");
        }
    }
    assert_eq!(polls, s.frames);
    // Locks during the gesture (frames 15.. are the shopper).
    assert!(with_body > 10, "{with_body} frames with a body");
}

#[test]
fn tracker_source_needs_a_depth_recording() {
    let dir = crate::util::tempdir();
    let f = dir.path().join("fitmirror.toml");
    std::fs::write(
        &f,
        "[skeleton]\nsource = \"tracker\"\ndepth_dir = \"nowhere\"\n",
    )
    .unwrap();
    let e = fitmirror::config::Config::load(&f).unwrap_err().to_string();
    assert!(e.contains("skeleton.depth_dir"), "{e}");
    std::fs::write(&f, "[tracker.fit]\niterations = 0\n").unwrap();
    let e = fitmirror::config::Config::load(&f).unwrap_err().to_string();
    assert!(e.contains("tracker"), "{e}");
}

#[test]
fn garment_iou_through_the_mirror_with_tracker_skeletons() {
    let dir = crate::util::tempdir();
    let r = fitmirror::eval::tracker_mirror::evaluate(true, dir.path(), &[]).unwrap();
    assert_eq!(r.shoppers.len(), 1);
    let s = &r.shoppers[0];
    assert!(s.truth.frames_scored > 0, "truth run scored nothing");
    assert!(s.tracker_skeleton_frames > 0, "the tracker never locked");
    assert!(r.common_frames > 0, "no frame scored by both runs");
    for v in [
        r.truth_iou,
        r.sensor_iou,
        r.tracker_iou,
        r.truth_iou_common,
        r.tracker_iou_common,
    ] {
        assert!((0.0..=1.0).contains(&v), "IoU {v} outside [0, 1]");
    }
    assert!((r.iou_loss - (r.truth_iou_common - r.tracker_iou_common)).abs() < 1e-12);
    // A tracker skeleton exists only after the calibration gesture, so the
    // tracker run cannot show a garment on more frames than it has skeletons.
    assert!(s.tracker.frames_scored <= s.tracker_skeleton_frames);
    // The segments split the common frames: arms-raise, then turn-fast.
    assert_eq!(s.segments.len(), 2);
    assert_eq!(
        s.segments.iter().map(|g| g.common_frames).sum::<usize>(),
        s.common_frames
    );
    for g in &s.segments {
        assert!((0.0..=1.0).contains(&g.truth_iou) && (0.0..=1.0).contains(&g.tracker_iou));
    }
    let md = fitmirror::eval::tracker_mirror::markdown(&r);
    assert!(md.contains("shopper-cal"), "{md}");
}

/// A furnished room (table, chair, boxes, shelf, coat stand, side wall)
/// with somebody walking across behind, no empty room learnt and no
/// gesture: nothing is tracked until the shopper steps in, then they are
/// locked within a second and the skeleton is on them, not on the
/// furniture or the passer-by.
#[test]
fn furnished_room_locks_on_the_shopper_only_and_without_a_gesture() {
    let dir = tempfile::tempdir().unwrap();
    let mut spec = DepthSpec::new(vec![MotionSpec::parse("wave").unwrap()]);
    spec.body = BodyParams::shopper(31);
    spec.seed = 31;
    spec.empty_frames = 40;
    spec.frames = Some(30);
    spec.noise = DepthNoise::kinect();
    spec.room = fitmirror::studio::depth::Room::Furnished;
    spec.passer_by = true;
    spec.offset_m = [0.1, 0.4];
    render_depth(&spec, dir.path(), &|_, _| {}).unwrap();
    let rec = fitmirror::tracker::DepthRecording::open(dir.path()).unwrap();
    let truth = fitmirror::skeleton::Track::read(&dir.path().join("truth_skeleton.csv")).unwrap();
    let mut tr = Tracker::new(
        rec.intrinsics,
        TrackerParams::default(),
        &EngagementZone::default(),
    )
    .unwrap();
    let mut buf = Vec::new();
    let mut first = None;
    for i in 0..rec.len() {
        rec.read(i, &mut buf).unwrap();
        let o = *tr.process(&buf, i as f64 * 1000.0 / 30.0).unwrap();
        let Some(s) = o.skeleton else { continue };
        assert!(i >= 40, "a skeleton at frame {i}, before the shopper came");
        first.get_or_insert(i);
        let (p, q) = (
            s.joint(Joint::HipCenter),
            truth.frames[i].joint(Joint::HipCenter),
        );
        let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
        assert!(d < 0.3, "frame {i}: HipCenter {d} m from the shopper's");
    }
    let first = first.expect("the shopper was never locked");
    assert!(
        first - 40 < 30,
        "locked {} frames after entering",
        first - 40
    );
    assert!(tr.counters.gesture_calibrations == 0, "no gesture was made");
}
