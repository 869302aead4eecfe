//! The transfer engine against oracles: naive scans, the explicit 660-D
//! motion distance, brute-force label chains, and synthetic clips whose
//! right answer is known.

use fitmirror::skeleton::Skeleton;
use fitmirror::transfer::dp::is_continuation;
use fitmirror::transfer::features::{MOTION_DIM, MOTION_FRAMES, MotionHistory, db_motion_vector};
use fitmirror::transfer::kdtree::{KdSearcher, axes_needed, fit_pca};
use fitmirror::transfer::search::{CandidateSet, ExactSearch, SimdLevel, eligible_frames, scalar};
use fitmirror::transfer::synthetic::{ClipSpec, Gesture, Rng, SyntheticDb, jitter, track};
use fitmirror::transfer::{
    DbView, Decision, Engine, FeatureMode, POSE_DIM, SearchMethod, TransferParams, pose_vector,
};

pub(super) fn weights() -> [f32; POSE_DIM] {
    TransferParams::default().joint_weights.per_dim()
}

pub(super) fn motion_weights() -> Vec<f32> {
    (0..MOTION_FRAMES).flat_map(|_| weights()).collect()
}

/// Query pose vectors of a shopper track (no body-size scaling).
pub(super) fn queries(track: &[Skeleton]) -> Vec<[f32; POSE_DIM]> {
    track
        .iter()
        .map(|s| {
            let mut q = [0f32; POSE_DIM];
            pose_vector(s, &mut q);
            q
        })
        .collect()
}

/// Naive motion distance, summed per window frame in order k = 0..10 (the
/// same order as the ring, so results are bit-identical at scalar level).
fn naive_motion(db: &DbView<'_>, hist: &MotionHistory, j: usize) -> f32 {
    let w = weights();
    let idx = db.index_in_clip[j];
    (0..MOTION_FRAMES)
        .map(|k| {
            let src = fitmirror::transfer::features::motion_source_frame(j, idx, k);
            scalar::weighted_sq_dist(hist.back(k), db.pose_of(src), &w)
        })
        .fold(0.0, |a, b| a + b)
}

fn naive_top(dist: &[f32], n: usize) -> Vec<(f32, u32)> {
    let mut v: Vec<(f32, u32)> = dist.iter().copied().zip(0..).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    v.truncate(n);
    v
}

fn bench_db() -> SyntheticDb {
    SyntheticDb::standard(3000, 11)
}

pub(super) fn shopper(db: &SyntheticDb, frames: usize, seed: u64) -> Vec<Skeleton> {
    let mut rng = Rng(seed);
    let g = Gesture::random(&mut rng);
    let _ = db;
    track(&g, 1.0, 3.0, frames, 1.0)
        .iter()
        .map(|s| jitter(s, 0.01, &mut rng))
        .collect()
}

#[test]
fn exact_search_equals_naive_scan_pose_and_motion() {
    let sdb = bench_db();
    let db = sdb.view();
    let n = 75;
    let w = weights();
    let qs = queries(&shopper(&sdb, 40, 5));
    for (mode, compact) in [
        (FeatureMode::Pose, false),
        (FeatureMode::Motion, false),
        (FeatureMode::Pose, true),
        (FeatureMode::Motion, true),
    ] {
        let elig = eligible_frames(&db, false, 0);
        let mut s = ExactSearch::with_store(&db, mode, w, elig, n, SimdLevel::Scalar, compact);
        assert_eq!(s.is_compact(), compact);
        let mut hist = MotionHistory::default();
        let mut out = CandidateSet::with_capacity(n);
        for (i, q) in qs.iter().enumerate() {
            if i == 18 {
                // A new shopper: the windows start again from one query
                // (and the compact store's sliding sums from scratch).
                s.reset();
                hist = MotionHistory::default();
            }
            s.push_query(&db, q);
            hist.push(q);
            s.top_n(&db, &mut out);
            let dist: Vec<f32> = (0..db.len())
                .map(|j| match mode {
                    FeatureMode::Pose => scalar::weighted_sq_dist(q, db.pose_of(j), &w),
                    FeatureMode::Motion => naive_motion(&db, &hist, j),
                })
                .collect();
            let want = naive_top(&dist, n);
            let got: Vec<(f32, u32)> = out
                .sq_dist
                .iter()
                .copied()
                .zip(out.frames.iter().copied())
                .collect();
            // Bit-identical at the scalar level, with either store: the
            // compact store's candidates are re-ranked exactly.
            assert_eq!(got, want, "{mode:?} compact {compact} query {i}");
        }
    }
}

#[test]
fn ring_motion_distance_equals_explicit_660d_distance() {
    let sdb = bench_db();
    let db = sdb.view();
    let wm = motion_weights();
    let qs = queries(&shopper(&sdb, 25, 8));
    for level in SimdLevel::supported() {
        let mut s = ExactSearch::new(
            &db,
            FeatureMode::Motion,
            weights(),
            eligible_frames(&db, false, 0),
            10,
            level,
        );
        let mut hist = MotionHistory::default();
        let mut qv = vec![0f32; MOTION_DIM];
        let mut pv = vec![0f32; MOTION_DIM];
        for q in &qs {
            s.push_query(&db, q);
            hist.push(q);
            hist.motion_vector(&mut qv);
            for j in (0..db.len()).step_by(7).chain(0..40) {
                db_motion_vector(&db, j, &mut pv);
                let explicit = scalar::weighted_sq_dist(&qv, &pv, &wm);
                let ring = s.sq_distance(&db, j);
                // Stated epsilon: 1e-5 relative (summation order differs).
                assert!(
                    (explicit - ring).abs() <= 1e-5 * explicit.max(1.0),
                    "{level:?} frame {j}: explicit {explicit} ring {ring}"
                );
            }
        }
    }
}

#[test]
fn every_simd_level_gives_the_scalar_candidates() {
    let sdb = bench_db();
    let db = sdb.view();
    let qs = queries(&shopper(&sdb, 15, 9));
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        let mut reference = ExactSearch::new(
            &db,
            mode,
            weights(),
            eligible_frames(&db, false, 0),
            75,
            SimdLevel::Scalar,
        );
        let mut want = CandidateSet::with_capacity(75);
        for (level, compact) in SimdLevel::supported().flat_map(|l| [(l, false), (l, true)]) {
            let mut s = ExactSearch::with_store(
                &db,
                mode,
                weights(),
                eligible_frames(&db, false, 0),
                75,
                level,
                compact,
            );
            assert_eq!(s.level(), level);
            reference.reset();
            let mut got = CandidateSet::with_capacity(75);
            for q in &qs {
                reference.push_query(&db, q);
                reference.top_n(&db, &mut want);
                s.push_query(&db, q);
                s.top_n(&db, &mut got);
                for j in 0..db.len() {
                    let (a, b) = (reference.sq_distance(&db, j), s.sq_distance(&db, j));
                    assert!(
                        (a - b).abs() <= 1e-5 * a.max(1.0),
                        "{level:?} {mode:?} frame {j}: {a} vs {b}"
                    );
                }
                // Same set up to near-ties at the boundary.
                let worst = *want.sq_dist.last().unwrap();
                for &d in &got.sq_dist {
                    assert!(d <= worst * (1.0 + 1e-5) + 1e-3);
                }
            }
        }
    }
}

#[test]
fn dead_ends_are_never_searched() {
    let sdb = bench_db();
    let db = sdb.view();
    let elig = eligible_frames(&db, true, 10);
    let mut s = ExactSearch::new(
        &db,
        FeatureMode::Pose,
        weights(),
        elig.clone(),
        75,
        SimdLevel::detect(),
    );
    let mut out = CandidateSet::with_capacity(75);
    // Queries taken from the clips' last frames: the nearest are dead ends.
    for c in &sdb.clips {
        let q = queries(&sdb.skeletons[c.end - 1..c.end])[0];
        s.push_query(&db, &q);
        s.top_n(&db, &mut out);
        assert_eq!(out.len(), 75);
        assert!(out.frames.iter().all(|&j| elig[j as usize]));
    }
}

/// Recall@75 of the kd-tree searcher against the exact one.
fn kd_recall(mode: FeatureMode, dim: usize, over_fetch: usize) -> f32 {
    let sdb = SyntheticDb::standard(5000, 21);
    let db = sdb.view();
    let w = weights();
    let elig = eligible_frames(&db, false, 0);
    let pca = fit_pca(&db, &w, axes_needed(dim, mode));
    let mut kd = KdSearcher::new(
        dim,
        &db,
        mode,
        w,
        &elig,
        75,
        over_fetch,
        pca,
        SimdLevel::detect(),
    )
    .unwrap();
    let mut ex = ExactSearch::new(&db, mode, w, elig.clone(), 75, SimdLevel::detect());
    let (mut a, mut b) = (
        CandidateSet::with_capacity(75),
        CandidateSet::with_capacity(75),
    );
    let (mut hit, mut total) = (0usize, 0usize);
    for q in queries(&shopper(&sdb, 60, 33)) {
        kd.push_query(&q);
        ex.push_query(&db, &q);
        kd.top_n(&db, &mut a);
        ex.top_n(&db, &mut b);
        hit += b.frames.iter().filter(|f| a.frames.contains(f)).count();
        total += b.len();
    }
    hit as f32 / total as f32
}

#[test]
fn kdtree_recall_against_exact() {
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        let r = kd_recall(mode, 12, 4);
        eprintln!("kd-tree recall@75 ({mode:?}, dim 12, over-fetch 4): {r:.3}");
        assert!(r >= 0.6, "{mode:?}: recall {r}");
    }
}

#[test]
fn kdtree_rejects_a_pca_of_the_wrong_shape() {
    let sdb = SyntheticDb::standard(500, 1);
    let db = sdb.view();
    let small = fit_pca(&db, &weights(), 4);
    let p = TransferParams {
        search: SearchMethod::Kdtree,
        kd_dim: 16,
        mode: FeatureMode::Pose,
        // A stored PCA is only used on raw poses (retargeting refits it).
        retarget: false,
        ..Default::default()
    };
    assert!(Engine::new(db, &p, Some(&small)).is_err());
    let ok = fit_pca(&db, &weights(), 16);
    let round = fitmirror::transfer::pca::Pca::from_f32s(&ok.to_f32s()).unwrap();
    assert!(Engine::new(db, &p, Some(&round)).is_ok());
}

fn run(engine: &mut Engine, db: DbView<'_>, track: &[Skeleton]) -> Vec<Decision> {
    let mut out = Vec::new();
    for s in track {
        if let Some(d) = engine.push(db, s) {
            out.push(d);
        }
    }
    engine.flush(db, &mut |d| out.push(d));
    out
}

/// An arm swing, a turn, an arm raise and the swing at twice the speed.
fn four_clips() -> SyntheticDb {
    let clip = |gesture, speed, frames| ClipSpec {
        gesture,
        speed,
        start_s: 0.4,
        frames,
    };
    SyntheticDb::from_clips(&[
        clip(Gesture::arm_swing(), 1.0, 150),
        clip(Gesture::turn(), 1.0, 150),
        clip(Gesture::arm_raise(), 1.0, 150),
        clip(Gesture::arm_swing(), 2.0, 75),
    ])
}

#[test]
fn a_replayed_clip_is_followed_frame_by_frame() {
    let sdb = four_clips();
    let db = sdb.view();
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        for (search, m) in [
            (SearchMethod::Exact, 0),
            (SearchMethod::Exact, 10),
            (SearchMethod::Kdtree, 10),
        ] {
            {
                let p = TransferParams {
                    mode,
                    search,
                    lookahead_frames: m,
                    ..Default::default()
                };
                let mut e = Engine::new(db, &p, None).unwrap();
                for c in [1, 2] {
                    let q = sdb.replay(c, 0.002, 4 + c as u64);
                    let ds = run(&mut e, db, &q);
                    assert_eq!(ds.len(), q.len());
                    let start = sdb.clips[c].start as u32;
                    for (i, d) in ds.iter().enumerate() {
                        let what = format!("{mode:?} {search:?} M={m} clip {c} frame {i}: {d:?}");
                        assert_eq!(d.input_index, i as u64);
                        assert_eq!(d.new_run, i == 0, "{what}");
                        assert_eq!(d.clip, c as u32, "{what}");
                        if mode == FeatureMode::Motion {
                            // The motion vector pins the frame down exactly.
                            assert_eq!(d.db_frame, start + i as u32, "{what}");
                        } else {
                            // A pose alone is ambiguous where the motion
                            // turns round (near-equal poses): the run may
                            // hold or skip, but stays within a few frames.
                            assert!(d.db_frame.abs_diff(start + i as u32) <= 3, "{what}");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn motion_mode_tells_speeds_apart_where_pose_mode_cannot() {
    let g = Gesture::arm_swing();
    // Clip 0 at speed 1 holds every pose of clip 1 (speed 2) exactly.
    let sdb = SyntheticDb::from_clips(&[
        ClipSpec {
            gesture: g,
            speed: 1.0,
            start_s: 0.0,
            frames: 240,
        },
        ClipSpec {
            gesture: g,
            speed: 2.0,
            start_s: 0.0,
            frames: 120,
        },
    ]);
    let db = sdb.view();
    // The shopper moves at speed 2 (poses of clip 1, slightly noisy).
    let q = sdb.replay(1, 0.002, 17);
    let share = |mode| {
        let p = TransferParams {
            mode,
            ..Default::default()
        };
        let mut e = Engine::new(db, &p, None).unwrap();
        let ds = run(&mut e, db, &q);
        ds.iter().filter(|d| d.clip == 1).count() as f32 / ds.len() as f32
    };
    let motion = share(FeatureMode::Motion);
    let pose = share(FeatureMode::Pose);
    eprintln!("frames drawn from the speed-2 clip: motion {motion:.2}, pose {pose:.2}");
    assert!(
        motion >= 0.95,
        "motion mode picked the matching speed for only {motion}"
    );
    // Pose mode has no information: the same pose exists in both clips at
    // equal distance (exactly, without noise), so it cannot prefer clip 1.
    let mut a = [0f32; POSE_DIM];
    pose_vector(&sdb.skeletons[240 + 30], &mut a);
    let w = weights();
    let d1 = scalar::weighted_sq_dist(&a, db.pose_of(240 + 30), &w);
    let d0 = scalar::weighted_sq_dist(&a, db.pose_of(60), &w);
    assert_eq!(d0, d1);
    assert!(
        pose <= 0.5,
        "pose mode picked the fast clip for {pose} of the frames"
    );
}

/// E of a label chain, computed from scratch.
fn chain_cost(
    db: &DbView<'_>,
    p: &TransferParams,
    qs: &[[f32; POSE_DIM]],
    labels: &[usize],
) -> f32 {
    let w = weights();
    let wm = motion_weights();
    let mut hist = MotionHistory::default();
    let mut e = 0f32;
    let mut mv_a = vec![0f32; MOTION_DIM];
    let mut mv_b = vec![0f32; MOTION_DIM];
    for (i, q) in qs.iter().enumerate() {
        hist.push(q);
        let j = labels[i];
        let sq = match p.mode {
            FeatureMode::Pose => scalar::weighted_sq_dist(q, db.pose_of(j), &w),
            FeatureMode::Motion => naive_motion(db, &hist, j),
        };
        // Motion mode: D and the jump's motion term as RMS pose distances
        // over the 11-frame window.
        let rms = match p.mode {
            FeatureMode::Pose => 1.0,
            FeatureMode::Motion => 1.0 / (MOTION_DIM as f32 / POSE_DIM as f32).sqrt(),
        };
        e += sq.sqrt() * rms;
        if i > 0 {
            let a = labels[i - 1];
            e += if is_continuation(db, a, j, p.max_skip_frames) {
                0.0
            } else if p.mode == FeatureMode::Pose {
                p.lambda
            } else {
                db_motion_vector(db, a, &mut mv_a);
                db_motion_vector(db, j, &mut mv_b);
                p.lambda
                    + p.motion_jump_weight
                        * rms
                        * scalar::weighted_sq_dist(&mv_a, &mv_b, &wm).sqrt()
            };
        }
    }
    e
}

#[test]
fn whole_track_dp_equals_brute_force() {
    // 7 frames in 3 clips; candidates = all frames; M covers the track.
    let mut rng = Rng(77);
    for trial in 0..12 {
        let specs: Vec<ClipSpec> = [3usize, 2, 2]
            .iter()
            .map(|&f| ClipSpec {
                gesture: Gesture::random(&mut rng),
                speed: 1.0,
                start_s: rng.range(0.0, 5.0),
                frames: f,
            })
            .collect();
        let sdb = SyntheticDb::from_clips(&specs);
        let db = sdb.view();
        let n = db.len();
        let g = Gesture::random(&mut rng);
        let tr = track(&g, 1.0, 0.0, 4, 1.0);
        let qs = queries(&tr);
        let mode = if trial % 2 == 0 {
            FeatureMode::Pose
        } else {
            FeatureMode::Motion
        };
        let p = TransferParams {
            mode,
            candidates: n,
            lookahead_frames: 10,
            lambda: [100.0, 5.0, 0.2][trial % 3],
            body_size_normalisation: false,
            // The chain cost below is over the raw query vectors, every
            // frame a candidate.
            retarget: false,
            max_yaw_error_deg: 180.0,
            continuation_candidates: false,
            max_skip_frames: 1,
            ..Default::default()
        };
        let mut e = Engine::with_simd_level(db, &p, None, SimdLevel::Scalar).unwrap();
        let ds = run(&mut e, db, &tr);
        let labels: Vec<usize> = ds.iter().map(|d| d.db_frame as usize).collect();
        let got = chain_cost(&db, &p, &qs, &labels);
        let mut best = f32::INFINITY;
        let mut chain = vec![0usize; qs.len()];
        for code in 0..n.pow(qs.len() as u32) {
            let mut c = code;
            for l in chain.iter_mut() {
                *l = c % n;
                c /= n;
            }
            best = best.min(chain_cost(&db, &p, &qs, &chain));
        }
        assert!(
            (got - best).abs() <= 1e-4 * best.max(1.0),
            "trial {trial}: DP {got} brute force {best}"
        );
        // The first decision's window saw the whole track: its cost is E*.
        assert!((ds[0].window_cost - best).abs() <= 1e-3 * best.max(1.0));
    }
}

#[test]
fn engine_streams_with_the_lookahead_delay_and_resets() {
    let sdb = bench_db();
    let db = sdb.view();
    let p = TransferParams::default();
    let mut e = Engine::new(db, &p, None).unwrap();
    let tr = shopper(&sdb, 30, 3);
    for (i, s) in tr.iter().enumerate() {
        let d = e.push(db, s);
        assert_eq!(d.is_some(), i >= 10);
        if let Some(d) = d {
            assert_eq!(d.input_index, i as u64 - 10);
            assert!(d.d_mm.is_finite() && d.window_cost >= d.d_mm);
        }
        assert!(!e.candidates().is_empty() && e.candidates().len() <= p.set_capacity());
    }
    let mut rest = 0;
    e.flush(db, &mut |_| rest += 1);
    assert_eq!(rest, 10);
    assert_eq!(e.frames_pushed(), 0);
    let d = e.push(db, &tr[0]);
    assert!(d.is_none());
    e.reset();
    // A view of another database is refused, not misread.
    let other = SyntheticDb::standard(100, 2);
    assert!(e.push(other.view(), &tr[0]).is_none());
    assert_eq!(e.frames_pushed(), 0);
    // Bad parameters and databases are errors, not panics.
    let bad = TransferParams {
        candidates: 0,
        ..Default::default()
    };
    assert!(Engine::new(db, &bad, None).is_err());
    let empty = DbView {
        pose: &[],
        clip: &[],
        index_in_clip: &[],
    };
    assert!(Engine::new(empty, &p, None).is_err());
    let broken = DbView {
        pose: &sdb.pose[..POSE_DIM * 3],
        clip: &[0, 0, 0],
        index_in_clip: &[0, 2, 3],
    };
    assert!(Engine::new(broken, &p, None).is_err());
}

#[test]
fn body_size_normalisation_matches_a_taller_shopper() {
    let sdb = SyntheticDb::from_clips(&[
        ClipSpec {
            gesture: Gesture::turn(),
            speed: 1.0,
            start_s: 0.0,
            frames: 120,
        },
        ClipSpec {
            gesture: Gesture::arm_raise(),
            speed: 1.0,
            start_s: 0.0,
            frames: 120,
        },
    ]);
    let db = sdb.view();
    let tall = track(&Gesture::arm_raise(), 1.0, 0.0, 120, 1.15);
    let mean_d = |norm: bool, retarget: bool| {
        let p = TransferParams {
            body_size_normalisation: norm,
            retarget,
            ..Default::default()
        };
        let mut e = Engine::new(db, &p, None).unwrap();
        let ds = run(&mut e, db, &tall);
        ds.iter().map(|d| d.d_mm).sum::<f32>() / ds.len() as f32
    };
    let (with, without) = (mean_d(true, false), mean_d(false, false));
    let canonical = mean_d(false, true);
    eprintln!(
        "mean D for a 15 % taller shopper: {with:.1} mm normalised, {without:.1} mm not, {canonical:.1} mm retargeted"
    );
    assert!(with < 0.2 * without, "{with} vs {without}");
    // The canonical body takes the proportions out entirely.
    assert!(canonical < 0.2 * without, "{canonical} vs {without}");
    assert!(canonical <= with + 1.0, "{canonical} vs {with}");
}

/// Jumps per 100 frames for noisy shoppers whose motion is not in the
/// database (exact search, motion mode), with and without continuation
/// candidates.
fn jump_rate(continuation: bool, n: usize, ratio: f32) -> (f32, f32) {
    let sdb = SyntheticDb::standard(2500, 5);
    let db = sdb.view();
    let p = TransferParams {
        candidates: n,
        continuation_candidates: continuation,
        continuation_max_ratio: ratio,
        ..Default::default()
    };
    let mut e = Engine::new(db, &p, None).unwrap();
    let (mut jumps, mut frames, mut d_sum) = (0usize, 0usize, 0f32);
    for seed in 0..3 {
        let mut rng = Rng(100 + seed);
        let g = Gesture::random(&mut rng);
        let q: Vec<Skeleton> = track(&g, 1.0, 0.0, 120, 1.0)
            .iter()
            .map(|s| jitter(s, 0.02, &mut rng))
            .collect();
        let ds = run(&mut e, db, &q);
        jumps += ds.iter().skip(1).filter(|d| d.new_run).count();
        d_sum += ds.iter().map(|d| d.d_mm).sum::<f32>();
        frames += ds.len();
    }
    (100.0 * jumps as f32 / frames as f32, d_sum / frames as f32)
}

#[test]
fn continuation_candidates_rescue_runs_at_little_cost_in_distance() {
    let (without, d_without) = jump_rate(false, 20, 1.0);
    let (with, d_with) = jump_rate(true, 20, 1.25);
    eprintln!(
        "N=20: {with:.2} jumps/100 frames (mean D {d_with:.0} mm) with, {without:.2} ({d_without:.0} mm) without"
    );
    assert!(with < without, "{with} >= {without}");
    assert!(d_with <= 1.15 * d_without, "{d_with} vs {d_without}");
}

/// The full sweep behind the default `continuation_max_ratio` (slow; run
/// with `cargo test --test tests continuation_sweep -- --ignored --nocapture`).
#[test]
#[ignore = "slow measurement sweep: run with --ignored --nocapture"]
fn continuation_sweep() {
    for n in [5, 20, 75] {
        let (without, d_without) = jump_rate(false, n, 1.0);
        eprintln!(
            "N={n}: without continuation candidates: {without:.2} jumps per 100 frames, mean D {d_without:.0} mm"
        );
        for ratio in [1.0, 1.25, 1.5, 2.0, f32::INFINITY] {
            let (with, d_with) = jump_rate(true, n, ratio);
            eprintln!(
                "N={n}: with, max ratio {ratio}: {with:.2} jumps per 100 frames, mean D {d_with:.0} mm"
            );
            assert!(with <= without, "N={n} ratio {ratio}: {with} > {without}");
        }
    }
}

#[test]
fn motion_transitions_carry_their_terms_on_a_real_shopper_track() {
    // A shopper on the benches' kind of database: the candidate sets drift
    // a frame per frame, so most chains take their terms from the table
    // before and a pair costs far less than its 11 pose distances.
    let sdb = bench_db();
    let db = sdb.view();
    let track = shopper(&sdb, 200, 5);
    let mut e = Engine::new(db, &TransferParams::default(), None).unwrap();
    run(&mut e, db, &track);
    let s = e.transition_stats().expect("motion mode has transitions");
    assert!(s.pairs > 100_000, "{s:?}");
    assert!(s.carried_chains > 2 * s.fresh_chains, "{s:?}");
    assert!(s.distances < s.pairs, "{s:?}");
    let pose = TransferParams {
        mode: FeatureMode::Pose,
        ..Default::default()
    };
    let e = Engine::new(db, &pose, None).unwrap();
    assert!(e.transition_stats().is_none());
}

/// Every `step`-th frame of `track`, as a recording at 30/`step` Hz.
fn decimated(track: &[Skeleton], step: usize) -> fitmirror::skeleton::Track {
    let mut t = fitmirror::skeleton::Track::default();
    for (i, s) in track.iter().enumerate().step_by(step) {
        t.push(
            0,
            Skeleton {
                t_ms: i as f64 * 1000.0 / 30.0,
                ..*s
            },
        );
    }
    t
}

/// Share of the frames (after the first motion window) whose selections
/// are within one database frame, and the largest difference.
fn agreement(a: &[Decision], b: &[Decision]) -> (f64, u32) {
    let pairs: Vec<(u32, u32)> = a
        .iter()
        .zip(b)
        .skip(MOTION_FRAMES)
        .map(|(x, y)| (x.db_frame, y.db_frame))
        .collect();
    let close = pairs.iter().filter(|(x, y)| x.abs_diff(*y) <= 1).count();
    let worst = pairs.iter().map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
    (close as f64 / pairs.len().max(1) as f64, worst)
}

/// A recording at 15 frames/s, brought onto the pipeline's 30 Hz, is
/// matched like the same motion recorded at 30 (the motion window spans
/// the same 0.33 s): the selections agree within one database frame.
#[test]
fn a_15_fps_recording_selects_like_the_same_motion_at_30() {
    use fitmirror::skeleton::resample::{PIPELINE_RATE_HZ, resample};
    let sdb = four_clips();
    let db = sdb.view();
    let p = TransferParams::default();
    for c in [0, 2] {
        let full = sdb.replay(c, 0.002, 9 + c as u64);
        let at30 = run(&mut Engine::new(db, &p, None).unwrap(), db, &full);
        for step in [2usize, 4] {
            let (onto, rep) = resample(&decimated(&full, step), PIPELINE_RATE_HZ, 400.0);
            assert!(!rep.unchanged);
            let n = onto.len();
            let got = run(&mut Engine::new(db, &p, None).unwrap(), db, &onto.frames);
            let (share, worst) = agreement(&at30[..n], &got);
            eprintln!(
                "clip {c} at {} Hz: {:.1} % within one frame, worst {worst}",
                30.0 / step as f64,
                share * 100.0
            );
            if step == 2 {
                assert!(share == 1.0, "clip {c} at 15 Hz: {share} {worst}");
            }
            // Played as recorded, the 11-frame window spans 0.73 s at
            // 15 Hz: the twice-as-fast clip wins and the selections part.
            if step == 2 && c == 0 {
                let raw: Vec<Skeleton> = decimated(&full, step).frames;
                let unmatched = run(&mut Engine::new(db, &p, None).unwrap(), db, &raw);
                assert!(unmatched.iter().filter(|d| d.clip != 0).count() > raw.len() / 4);
            }
        }
    }
}

/// The same on the real recordings against the benches' database. Real
/// shoppers on a synthetic repertoire have many near-ties, so selections
/// part even between two 30 Hz runs of the same recording that differ by
/// 3 mm of noise (less than the sensor's own); the 15 Hz recording brought
/// onto 30 must agree with the 30 Hz selection nearly as well as that, and
/// far better than the same recording played at its own rate.
#[test]
fn real_recordings_at_15_fps_select_like_at_30() {
    use fitmirror::skeleton::resample::{PIPELINE_RATE_HZ, resample};
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/kinect/precog16");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        eprintln!("skipped: {} is absent (no ../shared/data)", dir.display());
        return;
    };
    let mut paths: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    paths.sort();
    let sdb = bench_db();
    let db = sdb.view();
    let p = TransferParams::default();
    // (frames within one frame, frames) for: noise, resampled, as recorded.
    let mut sums = [(0.0f64, 0usize); 3];
    let mut add = |k: usize, (share, _): (f64, u32), n: usize| {
        let n = n.saturating_sub(MOTION_FRAMES);
        sums[k].0 += share * n as f64;
        sums[k].1 += n;
    };
    let mut rng = Rng(3);
    for path in paths.iter().step_by(4) {
        let track = fitmirror::skeleton::Track::read(path).unwrap();
        let engine = || Engine::new(db, &p, None).unwrap();
        let at30 = run(&mut engine(), db, &track.frames);
        let noisy: Vec<Skeleton> = track
            .frames
            .iter()
            .map(|s| jitter(s, 0.003, &mut rng))
            .collect();
        add(
            0,
            agreement(&at30, &run(&mut engine(), db, &noisy)),
            at30.len(),
        );
        let half = decimated(&track.frames, 2);
        let (onto, _) = resample(&half, PIPELINE_RATE_HZ, 400.0);
        let got = run(&mut engine(), db, &onto.frames);
        add(1, agreement(&at30[..onto.len()], &got), onto.len());
        let raw = run(&mut engine(), db, &half.frames);
        let at30_same_times: Vec<Decision> = at30.iter().step_by(2).copied().collect();
        add(2, agreement(&at30_same_times, &raw), raw.len());
    }
    let [noise, onto, raw] = sums.map(|(c, n)| c / n.max(1) as f64);
    eprintln!(
        "{} recordings: within one frame of the 30 Hz selection: 3 mm noise {:.1} %, 15 Hz onto 30 {:.1} %, 15 Hz as recorded {:.1} % ({} frames)",
        paths.iter().step_by(4).count(),
        noise * 100.0,
        onto * 100.0,
        raw * 100.0,
        sums[1].1
    );
    // Measured: noise 93.6 %, onto 30 86.7 %, as recorded 22.4 %. What
    // parts the resampled run from the 30 Hz one is the motion between
    // 15 Hz samples that no interpolation can know (a punch's peak).
    assert!(onto >= noise - 0.1, "{onto} against {noise}");
    assert!(onto > raw + 0.5, "{onto} against {raw}");
}
