//! The depth tracker per frame at 320x240 (one thread): a tracking frame
//! (segmentation + fit), its segmentation alone, a re-detection frame, and
//! the re-detection's parts: the geodesic extremities and one recovery fit.

use std::time::Duration;

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use fitmirror::hw::kinect::depth_camera;
use fitmirror::skeleton::zone::EngagementZone;
use fitmirror::studio::body::BodyParams;
use fitmirror::studio::depth::{DepthNoise, DepthRenderer};
use fitmirror::studio::motion::{MotionSpec, Performance};
use fitmirror::tracker::detect::initial_pose;
use fitmirror::tracker::fit::Problem;
use fitmirror::tracker::{Fitter, Geodesic, Segmenter, Tracker, TrackerParams, TrackerState};

fn bench(c: &mut Criterion) {
    let k = depth_camera(320, 240);
    let body = BodyParams::shopper(8);
    let mut r = DepthRenderer::new(k);
    let mut tr = Tracker::new(k, TrackerParams::default(), &EngagementZone::default()).unwrap();
    let specs = [
        MotionSpec::parse("arms-raise:speed=2").unwrap(),
        MotionSpec::parse("wave").unwrap(),
    ];
    let perf = Performance::new(&specs, &body.rig(), 3).unwrap();
    let noise = DepthNoise::default();
    let mut t = 0.0;
    for i in 0..15 {
        r.frame(None, &body, &noise, 3, i);
        t += 33.3;
        tr.process(&r.mm, t).unwrap();
    }
    let mut frames = Vec::new();
    for i in 0..160 {
        let (j, _) = perf.sample(i as f64 / 30.0);
        r.frame(Some(&j), &body, &noise, 3, 100 + i);
        frames.push(r.mm.clone());
    }
    for f in &frames[..100] {
        t += 33.3;
        tr.process(f, t).unwrap();
    }
    assert_eq!(tr.state(), TrackerState::Tracking);
    let mut g = c.benchmark_group("tracker_320x240");
    g.measurement_time(Duration::from_secs(2)).sample_size(20);
    // Tracking: alternate between two consecutive frames of the wave so
    // that each call fits a small motion, as at 30 frames/s.
    let mut n = 0usize;
    g.bench_function("track_frame", |b| {
        b.iter(|| {
            n += 1;
            t += 33.3;
            let f = &frames[100 + (n % 2)];
            black_box(tr.process(black_box(f), t).unwrap().skeleton)
        })
    });
    g.bench_function("redetect_frame", |b| {
        b.iter(|| {
            tr.force_loss();
            t += 33.3;
            black_box(tr.process(black_box(&frames[101]), t).unwrap().skeleton)
        })
    });
    let mut seg = Segmenter::new(k, TrackerParams::default().segment);
    seg.load(&frames[0]);
    g.bench_function("segment_only", |b| {
        b.iter(|| {
            seg.load(black_box(&frames[101]));
            black_box(seg.segment())
        })
    });
    // The re-detection's parts on the same frame, from the tracker's own
    // segmentation of it (blob, points, distance transform).
    t += 33.3;
    tr.process(&frames[101], t).unwrap();
    let seg = tr.segmenter();
    let label = tr.last_label().expect("the shopper's blob");
    let blob = *seg.blobs().iter().find(|b| b.label == label).unwrap();
    let points = tr.points();
    let mut geo = Geodesic::new(k.width, k.height);
    g.bench_function("geodesic_only", |b| {
        b.iter(|| black_box(geo.extremities(black_box(seg), &blob)))
    });
    let ex = geo.extremities(seg, &blob);
    let shape = *tr.shape().expect("calibrated");
    let mut fitter = Fitter::new(TrackerParams::default().fit);
    let iters = TrackerParams::default().recovery_iterations;
    g.bench_function("recovery_fit", |b| {
        b.iter(|| {
            let mut pose = initial_pose(&ex, &shape, 0.0, None);
            let mut s = shape;
            let pr = Problem {
                points,
                seg,
                prior: None,
                shape_prior: None,
            };
            black_box(fitter.fit(&pr, &mut pose, &mut s, iters));
            black_box(fitter.stats.iterations)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
