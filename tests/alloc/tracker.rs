//! Allocation test of the depth tracker: once tracking, a frame allocates
//! nothing (segmentation, fit, joint states), and neither does a frame
//! that loses the shopper and re-detects them.

use fitmirror::hw::kinect::depth_camera;
use fitmirror::skeleton::zone::EngagementZone;
use fitmirror::studio::body::BodyParams;
use fitmirror::studio::depth::{DepthNoise, DepthRenderer};
use fitmirror::studio::motion::{MotionSpec, Performance};
use fitmirror::tracker::{Tracker, TrackerParams, TrackerState};

use super::count_allocs;

#[test]
fn tracker_frames_allocate_nothing() {
    let k = depth_camera(320, 240);
    let body = BodyParams::shopper(6);
    let mut r = DepthRenderer::new(k);
    let mut tr = Tracker::new(k, TrackerParams::default(), &EngagementZone::default()).unwrap();
    let perf = Performance::new(
        &[
            MotionSpec::parse("arms-raise:speed=2").unwrap(),
            MotionSpec::parse("wave").unwrap(),
        ],
        &body.rig(),
        2,
    )
    .unwrap();
    let noise = DepthNoise::default();
    let mut frames = Vec::new();
    for i in 0..15 {
        r.frame(None, &body, &noise, 2, i);
        frames.push(r.mm.clone());
    }
    for i in 0..110 {
        let (j, _) = perf.sample(i as f64 / 30.0);
        r.frame(Some(&j), &body, &noise, 2, 100 + i);
        frames.push(r.mm.clone());
    }
    let mut t = 0.0;
    // From the first frame on: finding the floor, the empty room, the
    // lock without a gesture, the gesture's refinement and tracking.
    let (_, n) = count_allocs(|| {
        for f in &frames[..115] {
            t += 33.3;
            tr.process(f, t).unwrap();
        }
    });
    assert_eq!(tr.state(), TrackerState::Tracking);
    assert_eq!(n, 0, "locking on allocated {n} times");
    let (_, n) = count_allocs(|| {
        for f in &frames[115..120] {
            t += 33.3;
            tr.process(f, t).unwrap();
        }
    });
    assert_eq!(n, 0, "tracking frames allocated {n} times");
    tr.force_loss();
    let (_, n) = count_allocs(|| {
        for f in &frames[120..125] {
            t += 33.3;
            tr.process(f, t).unwrap();
        }
    });
    assert_eq!(tr.state(), TrackerState::Tracking, "re-detected");
    assert_eq!(n, 0, "re-detection allocated {n} times");
}
