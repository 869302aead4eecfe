//! Transfer engine benches: candidate search (pose/motion x exact/kd-tree),
//! the kernels per SIMD level, the window DP, and the whole per-frame step
//! (features + search + continuation + transitions + DP), at 5k, 20k and
//! 100k database frames of synthetic skeleton motion.
//!
//! Run: `cargo bench --bench transfer` (filters: `-- search/`, `-- step/`).
//!
//! Times are the benchmark thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`
//! through the `cpu-time` crate), not wall time: the build machine is
//! shared, and "per frame on one core" is CPU time by definition; wall time
//! under load only measures the neighbours.

use std::hint::black_box;
use std::time::Duration;

use cpu_time::ThreadTime;
use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fitmirror::skeleton::Skeleton;
use fitmirror::transfer::dp::WindowDp;
use fitmirror::transfer::kdtree::{KdSearcher, axes_needed, fit_pca};
use fitmirror::transfer::search::{CandidateSet, ExactSearch, SimdLevel, eligible_frames};
use fitmirror::transfer::synthetic::{Gesture, Rng, SyntheticDb, jitter, track};
use fitmirror::transfer::{
    Engine, FeatureMode, POSE_DIM, SearchMethod, TransferParams, pose_vector,
};

const SIZES: [usize; 3] = [5_000, 20_000, 100_000];

/// Criterion measurement of the calling thread's CPU time.
struct ThreadCpu;

static WALL: WallTime = WallTime;

impl Measurement for ThreadCpu {
    type Intermediate = ThreadTime;
    type Value = Duration;
    fn start(&self) -> ThreadTime {
        ThreadTime::now()
    }
    fn end(&self, i: ThreadTime) -> Duration {
        i.elapsed()
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

type C = Criterion<ThreadCpu>;

fn shopper(frames: usize) -> Vec<Skeleton> {
    let mut rng = Rng(42);
    let g = Gesture::random(&mut rng);
    track(&g, 1.2, 2.0, frames, 1.05)
        .iter()
        .map(|s| jitter(s, 0.01, &mut rng))
        .collect()
}

fn queries(track: &[Skeleton]) -> Vec<[f32; POSE_DIM]> {
    track
        .iter()
        .map(|s| {
            let mut q = [0f32; POSE_DIM];
            pose_vector(s, &mut q);
            q
        })
        .collect()
}

fn search(c: &mut C) {
    let qs = queries(&shopper(300));
    let w = TransferParams::default().joint_weights.per_dim();
    let mut g = c.benchmark_group("search");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for &n in &SIZES {
        let sdb = SyntheticDb::standard(n, 7);
        let db = sdb.view();
        let elig = eligible_frames(&db, false, 0);
        for mode in [FeatureMode::Pose, FeatureMode::Motion] {
            let tag = format!("{mode:?}").to_lowercase();
            let mut ex = ExactSearch::new(&db, mode, w, elig.clone(), 75, SimdLevel::detect());
            let mut out = CandidateSet::with_capacity(75);
            let mut i = 0;
            g.bench_function(BenchmarkId::new(format!("{tag}/exact"), n), |b| {
                b.iter(|| {
                    ex.push_query(&db, black_box(&qs[i % qs.len()]));
                    ex.top_n(&db, &mut out);
                    i += 1;
                    black_box(out.frames[0])
                })
            });
            let pca = fit_pca(&db, &w, axes_needed(12, mode));
            let mut kd =
                KdSearcher::new(12, &db, mode, w, &elig, 75, 4, pca, SimdLevel::detect()).unwrap();
            g.bench_function(BenchmarkId::new(format!("{tag}/kdtree"), n), |b| {
                b.iter(|| {
                    kd.push_query(black_box(&qs[i % qs.len()]));
                    kd.top_n(&db, &mut out);
                    i += 1;
                    black_box(out.frames[0])
                })
            });
        }
    }
    g.finish();
}

fn simd_levels(c: &mut C) {
    let qs = queries(&shopper(300));
    let w = TransferParams::default().joint_weights.per_dim();
    let sdb = SyntheticDb::standard(20_000, 7);
    let db = sdb.view();
    let mut g = c.benchmark_group("scan_20k");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for level in SimdLevel::supported() {
        for compact in [false, true] {
            let mut ex = ExactSearch::with_store(
                &db,
                FeatureMode::Pose,
                w,
                eligible_frames(&db, false, 0),
                75,
                level,
                compact,
            );
            let mut i = 0;
            let store = if compact { "i16" } else { "f32" };
            g.bench_function(format!("{level:?}_{store}").to_lowercase(), |b| {
                b.iter(|| {
                    ex.push_query(&db, black_box(&qs[i % qs.len()]));
                    i += 1;
                    black_box(ex.sq_distance(&db, 0))
                })
            });
        }
    }
    g.finish();
}

fn dp(c: &mut C) {
    let (cap, frames) = (80, 11);
    let mut rng = Rng(3);
    let d: Vec<f32> = (0..cap * frames).map(|_| rng.range(0.0, 300.0)).collect();
    let tr: Vec<f32> = (0..cap * cap * frames)
        .map(|_| {
            if rng.uniform() < 0.05 {
                0.0
            } else {
                rng.range(100.0, 5000.0)
            }
        })
        .collect();
    let counts = [cap; 11];
    let mut solver = WindowDp::new(cap, frames);
    let mut path = [0u16; 11];
    let mut g = c.benchmark_group("dp");
    g.sample_size(20).measurement_time(Duration::from_secs(2));
    g.bench_function("window_n80_m10", |b| {
        b.iter(|| {
            solver.solve(
                black_box(&counts),
                |k, j| d[k * cap + j],
                |j| tr[j],
                |k| (&tr[k * cap * cap..(k + 1) * cap * cap], cap),
                &mut path,
            )
        })
    });
    g.finish();
}

fn step(c: &mut C) {
    let tr = shopper(600);
    let mut g = c.benchmark_group("step");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for &n in &SIZES {
        let sdb = SyntheticDb::standard(n, 7);
        let db = sdb.view();
        for (mode, search) in [
            (FeatureMode::Motion, SearchMethod::Exact),
            (FeatureMode::Pose, SearchMethod::Exact),
            (FeatureMode::Motion, SearchMethod::Kdtree),
        ] {
            let p = TransferParams {
                mode,
                search,
                ..Default::default()
            };
            let mut e = Engine::new(db, &p, None).unwrap();
            let mut i = 0;
            let tag = format!("{mode:?}_{search:?}").to_lowercase();
            g.bench_function(BenchmarkId::new(tag, n), |b| {
                b.iter(|| {
                    let d = e.push(db, black_box(&tr[i % tr.len()]));
                    i += 1;
                    if i % tr.len() == 0 {
                        e.reset();
                    }
                    black_box(d)
                })
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = search, simd_levels, dp, step
}
criterion_main!(benches);
