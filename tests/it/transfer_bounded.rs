//! The bounded exact search against a naive scan: ties, skips, every
//! feature mode and SIMD level.

use fitmirror::transfer::features::{MOTION_FRAMES, MotionHistory};
use fitmirror::transfer::search::{CandidateSet, ExactSearch, SimdLevel, eligible_frames};
use fitmirror::transfer::synthetic::SyntheticDb;
use fitmirror::transfer::{DbView, FeatureMode, POSE_DIM};

use super::transfer::{queries, shopper, weights};

/// Naive top N over the exact distances computed with `level`'s kernel,
/// summed per window frame in order k = 0..10 (as the searcher's exact
/// scoring), eligible frames only.
fn naive_exact_top(
    db: &DbView<'_>,
    mode: FeatureMode,
    hist: &MotionHistory,
    elig: &[bool],
    level: SimdLevel,
    n: usize,
) -> Vec<(f32, u32)> {
    let k = fitmirror::transfer::search::Kernels::new(level);
    let w = weights();
    let dist: Vec<f32> = (0..db.len())
        .map(|j| match mode {
            FeatureMode::Pose => k.weighted_sq_dist(hist.back(0), db.pose_of(j), &w),
            FeatureMode::Motion => {
                let idx = db.index_in_clip[j];
                let mut acc = 0f32;
                for b in 0..MOTION_FRAMES {
                    let src = fitmirror::transfer::features::motion_source_frame(j, idx, b);
                    acc += k.weighted_sq_dist(hist.back(b), db.pose_of(src), &w);
                }
                acc
            }
        })
        .collect();
    let mut v: Vec<(f32, u32)> = dist
        .iter()
        .copied()
        .zip(0..)
        .filter(|&(_, j)| elig[j as usize])
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v.truncate(n);
    v
}

#[test]
fn bounded_search_equals_naive_scan_with_ties_and_skips_most_frames() {
    let n = 75;
    // Random poses in clips of 50, with exact duplicates: every 9th frame
    // repeats the one 4 before it (pose ties) and clip 7 repeats clip 3
    // whole (motion ties at equal positions in the clip).
    let frames = 5000;
    let mut seed = 77u64;
    let mut pose: Vec<f32> = (0..frames * POSE_DIM)
        .map(|_| 800.0 * (2.0 * rnd(&mut seed) - 1.0))
        .collect();
    for j in (9..frames).step_by(9) {
        let (a, b) = pose.split_at_mut(j * POSE_DIM);
        b[..POSE_DIM].copy_from_slice(&a[(j - 4) * POSE_DIM..(j - 3) * POSE_DIM]);
    }
    let (a, b) = pose.split_at_mut(350 * POSE_DIM);
    b[..50 * POSE_DIM].copy_from_slice(&a[150 * POSE_DIM..200 * POSE_DIM]);
    let clip: Vec<u32> = (0..frames as u32).map(|j| j / 50).collect();
    let index: Vec<u32> = (0..frames as u32).map(|j| j % 50).collect();
    let random_db = DbView {
        pose: &pose,
        clip: &clip,
        index_in_clip: &index,
    };
    // Queries: random poses, and database frames themselves (distance 0,
    // and ties with their duplicates).
    let mut random_q: Vec<[f32; POSE_DIM]> = Vec::new();
    for i in 0..24 {
        let mut q = [0f32; POSE_DIM];
        if i % 2 == 0 {
            for v in &mut q {
                *v = 800.0 * (2.0 * rnd(&mut seed) - 1.0);
            }
        } else {
            let j = [150, 155, 5, 13, 160, 170][(i / 2) % 6] + i / 12;
            q.copy_from_slice(random_db.pose_of(j));
        }
        random_q.push(q);
    }
    // Real-like: gestures in clips, a shopper of another seed, dead ends
    // excluded.
    let sdb = SyntheticDb::standard(6000, 13);
    let real_q = queries(&shopper(&sdb, 40, 31));
    let cases: [(&str, DbView<'_>, &[[f32; POSE_DIM]], bool); 2] = [
        ("random", random_db, &random_q, false),
        ("real-like", sdb.view(), &real_q, true),
    ];
    for (name, db, qs, dead_ends) in cases {
        let elig = eligible_frames(&db, dead_ends, 10);
        for mode in [FeatureMode::Pose, FeatureMode::Motion] {
            for level in SimdLevel::supported() {
                let mut s =
                    ExactSearch::with_store(&db, mode, weights(), elig.clone(), n, level, true);
                assert!(s.is_compact());
                let mut hist = MotionHistory::default();
                let mut out = CandidateSet::with_capacity(n);
                let mut rescored = 0usize;
                let mut ties = 0usize;
                for (i, q) in qs.iter().enumerate() {
                    if i == 15 {
                        s.reset();
                        hist = MotionHistory::default();
                    }
                    s.push_query(&db, q);
                    hist.push(q);
                    s.top_n(&db, &mut out);
                    rescored += s.rescored();
                    let want = naive_exact_top(&db, mode, &hist, &elig, level, n);
                    ties += want.windows(2).filter(|p| p[0].0 == p[1].0).count();
                    let got: Vec<(f32, u32)> = out
                        .sq_dist
                        .iter()
                        .copied()
                        .zip(out.frames.iter().copied())
                        .collect();
                    assert_eq!(got, want, "{name} {mode:?} {level:?} query {i}");
                }
                let share = rescored as f64 / (qs.len() * db.len()) as f64;
                eprintln!(
                    "{name} {mode:?} {level:?}: {:.1} % of frames scored exactly, {ties} ties in the answers",
                    100.0 * share
                );
                if name == "random" && level == SimdLevel::Scalar {
                    assert!(ties > 0, "{mode:?}: the random case must hold ties");
                }
                if name == "real-like" {
                    assert!(
                        share < 0.25,
                        "{mode:?} {level:?}: {:.1} % of frames scored exactly",
                        100.0 * share
                    );
                }
            }
        }
    }
}

/// Uniform in [0, 1) (xorshift).
fn rnd(seed: &mut u64) -> f32 {
    *seed ^= *seed << 13;
    *seed ^= *seed >> 7;
    *seed ^= *seed << 17;
    (*seed >> 40) as f32 / (1u64 << 24) as f32
}
