//! Motion-mode transition costs: `base + per_mm * S(a, b)` ([`JumpCost`])
//! between every candidate `a` of the previous frame and every candidate
//! `b` of the newest frame, where `S` is the weighted Euclidean distance
//! between the two database frames' 660-D motion vectors (0 for a
//! continuation). The engine passes `base = lambda` and `per_mm` =
//! `motion_jump_weight / sqrt(11)`, so a jump costs what it costs in pose
//! mode plus the RMS pose difference of the two frames' motion windows.
//!
//! `S^2(a, b)` is a sum of 11 per-pose terms,
//! `T_k(a, b) = sum_d w_d (pose(src(a, k))_d - pose(src(b, k))_d)^2` with
//! `src(j, k) = j - min(k, index_in_clip(j))` (the clip-start clamp of
//! [`super::features`]). Because `src(j, k) = src(j - 1, k - 1)` whenever
//! `index_in_clip(j) >= 1`, a pair's terms are its predecessor pair's terms
//! shifted by one plus one new pose term: `T_k(a, b) = T_(k-1)(a - 1, b - 1)`.
//!
//! Chains. Candidate sets are full of runs of consecutive frames of one
//! clip, so the pairs of one N x N table form diagonal chains
//! `(a + i, b + i)`, `i = 0..L`. All the terms of a chain's pairs are one
//! sequence of `L + 10` pose distances, `E[j] = T_(10-j)(a, b)` for
//! `j < 10` and `E[10 + i] = T_0(a + i, b + i)`, and
//! `S^2(a + i, b + i) = E[i] + ... + E[i + 10]`: a chain costs at most
//! `L + 10` pose distances instead of `11 L`.
//!
//! Carrying. The sets advance by about one frame per frame, so the newest
//! table's chain is mostly the previous table's chain one frame on, and a
//! pose distance depends only on the two database frames: when the
//! predecessor `(a + i - 1, b + i - 1)` of a chain's pair is a pair of the
//! previous table, its stored sequence gives that pair's 11 terms and, as
//! far as the old chain goes on, the newer ones. Only the rest is computed.
//! On the benches' shopper over 5k database frames a table needs a pose
//! distance for about one pair in five.
//!
//! Continuation pairs (same clip, `0 <= b - a <= max_skip`) cost 0 and are
//! never computed; a chain of a continuation pair is all continuations
//! (same clips, same frame offset), and a continuation's predecessor is a
//! continuation, so no stored terms are ever read from one.
//!
//! The result equals the explicit 660-D distance up to float summation
//! order: each term is a 60-D weighted distance of database pose rows, and
//! `S^2` is the sum of the 11 stored terms in window order, so no error
//! accumulates along a chain (nothing is subtracted, nothing updated in
//! place).
//!
//! Allocates in [`MotionTransitions::new`] only (per database frame two
//! `u16` set positions; per table `N x N` sequence positions and at most
//! `11 N x N` terms); `push` and `reset` allocate nothing and never panic
//! on a set longer than the capacity (the excess is ignored).

use super::DbView;
use super::dp::is_continuation;
use super::features::{MOTION_FRAMES, POSE_DIM, motion_source_frame};
use super::search::Kernels;

/// The cost of a jump between two frames whose motion vectors are `S` mm
/// apart: `base + per_mm * S`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JumpCost {
    pub base: f32,
    pub per_mm: f32,
}

impl JumpCost {
    /// The cost for motion distance `s_mm`.
    #[inline]
    pub fn of(&self, s_mm: f32) -> f32 {
        self.base + self.per_mm * s_mm
    }
}

/// No position: the frame is not in the set.
const NONE: u16 = u16::MAX;
/// No sequence: a continuation pair.
const NO_SEQ: u32 = u32::MAX;
const TERMS: usize = MOTION_FRAMES;
/// Terms of a chain's sequence before its first pair's newest term.
const LEAD: usize = TERMS - 1;

/// How the tables so far were obtained.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransitionStats {
    /// Pairs with a cost (not continuations).
    pub pairs: u64,
    /// Pose distances computed (60-D each); `11 * pairs` without chains.
    pub distances: u64,
    /// Chains that took terms from the previous table.
    pub carried_chains: u64,
    /// Chains whose terms were all computed.
    pub fresh_chains: u64,
    /// Continuations (cost 0, nothing computed).
    pub continuation: u64,
}

/// Per-position links of one candidate set.
#[derive(Clone, Debug)]
struct Links {
    /// Position of `frame - 1` in the same set (same clip), or `NONE`.
    pred: Vec<u16>,
    /// Position of `frame + 1` in the same set (same clip), or `NONE`.
    succ: Vec<u16>,
    /// Position of `frame - 1` in the set before (same clip), or `NONE`.
    back: Vec<u16>,
}

impl Links {
    fn new(cap: usize) -> Links {
        Links {
            pred: vec![NONE; cap],
            succ: vec![NONE; cap],
            back: vec![NONE; cap],
        }
    }
}

/// The terms of one table's chains.
#[derive(Clone, Debug)]
struct Table {
    /// The chains' term sequences, one after the other.
    seq: Vec<f32>,
    /// Per pair `a * cap + b`: the index in `seq` of its newest term and
    /// the end of its chain's sequence (`NO_SEQ` for a continuation).
    at: Vec<(u32, u32)>,
}

/// One chain of the newest table.
#[derive(Clone, Copy, Debug)]
struct Chain {
    /// First pair in `MotionTransitions::pairs`.
    first: u32,
    len: u32,
    /// Start of its sequence in the newest table's `seq`.
    seq: u32,
}

/// The motion transition state; see the module documentation. Index 0 of
/// each pair of buffers is the previous set (or the table before), index 1
/// the newest.
#[derive(Clone, Debug)]
pub struct MotionTransitions {
    cap: usize,
    frames: usize,
    weights: [f32; POSE_DIM],
    links: [Links; 2],
    /// The sets' frames (at most `cap`).
    set: [Vec<u32>; 2],
    /// Per database frame: its position in the set, or `NONE`.
    mark: [Vec<u16>; 2],
    /// Index 0 is the previous table (sets t-2 -> t-1), index 1 the newest
    /// (t-1 -> t).
    tables: [Table; 2],
    have_prev_set: bool,
    prev_table_valid: bool,
    /// The chain being planned.
    chain: Vec<(u16, u16)>,
    chains: Vec<Chain>,
    /// The newest table's pairs, chain by chain.
    pairs: Vec<u32>,
    /// Pose distances to compute: row offsets into the database poses, and
    /// where each result goes in the newest table's `seq`.
    req: Vec<(u32, u32)>,
    req_at: Vec<u32>,
    dist: Vec<f32>,
    /// The jump cost per pair of `pairs`.
    sq: Vec<f32>,
    stats: TransitionStats,
}

impl MotionTransitions {
    /// State for a database of `frames` frames, sets of up to `cap`
    /// candidates (`cap < u16::MAX`) and the per-coordinate weights.
    pub fn new(frames: usize, cap: usize, weights: &[f32; POSE_DIM]) -> MotionTransitions {
        let cap = cap.min(NONE as usize - 1);
        let mut w = [0f32; POSE_DIM];
        for (o, &x) in w.iter_mut().zip(weights) {
            *o = x.max(0.0);
        }
        // A chain of L pairs holds L + LEAD terms, at most TERMS * L.
        let terms = cap * cap * TERMS;
        let table = || Table {
            seq: Vec::with_capacity(terms),
            at: vec![(NO_SEQ, NO_SEQ); cap * cap],
        };
        MotionTransitions {
            cap,
            frames,
            weights: w,
            links: [Links::new(cap), Links::new(cap)],
            set: [Vec::with_capacity(cap), Vec::with_capacity(cap)],
            mark: [vec![NONE; frames], vec![NONE; frames]],
            tables: [table(), table()],
            have_prev_set: false,
            prev_table_valid: false,
            chain: Vec::with_capacity(cap),
            chains: Vec::with_capacity(cap * cap),
            pairs: Vec::with_capacity(cap * cap),
            req: Vec::with_capacity(terms),
            req_at: Vec::with_capacity(terms),
            dist: vec![0.0; terms],
            sq: vec![0.0; cap * cap],
            stats: TransitionStats::default(),
        }
    }

    /// Forgets the previous sets (a new shopper).
    pub fn reset(&mut self) {
        for i in 0..2 {
            for &f in &self.set[i] {
                self.mark[i][f as usize] = NONE;
            }
            self.set[i].clear();
        }
        self.have_prev_set = false;
        self.prev_table_valid = false;
    }

    /// Counts of how tables were obtained since construction.
    pub fn stats(&self) -> TransitionStats {
        self.stats
    }

    /// Takes the newest candidate set `frames` (at most the capacity is
    /// used). When a previous set exists, writes `cost.of(S(a, b))` for
    /// candidate `a` of the previous set and `b` of this one at
    /// `out[a * cap + b]` and returns true; returns false (writing nothing)
    /// for the first set after construction or a reset, or when `db` or
    /// `out` do not fit.
    pub fn push(
        &mut self,
        db: &DbView<'_>,
        kernels: &Kernels,
        frames: &[u32],
        max_skip: u32,
        cost: JumpCost,
        out: &mut [f32],
    ) -> bool {
        let cap = self.cap;
        if db.len() != self.frames
            || db.pose.len() < self.frames * POSE_DIM
            || db.index_in_clip.len() != self.frames
            || frames.iter().any(|&f| f as usize >= self.frames)
        {
            self.reset();
            return false;
        }
        // The newest set becomes the previous one; slot 1 (the set before
        // it) is cleared and refilled.
        self.links.swap(0, 1);
        self.set.swap(0, 1);
        self.mark.swap(0, 1);
        for &f in &self.set[1] {
            self.mark[1][f as usize] = NONE;
        }
        self.set[1].clear();
        let nb = frames.len().min(cap);
        for (pos, &f) in frames[..nb].iter().enumerate() {
            self.set[1].push(f);
            self.mark[1][f as usize] = pos as u16;
        }
        self.link_newest(db);
        if !self.have_prev_set {
            self.have_prev_set = true;
            self.prev_table_valid = false;
            return false;
        }
        let na = self.set[0].len();
        if out.len() < cap * cap {
            self.prev_table_valid = false;
            return false;
        }
        self.tables.swap(0, 1);
        self.tables[1].seq.clear();
        self.chains.clear();
        self.pairs.clear();
        self.req.clear();
        self.req_at.clear();
        for a in 0..na {
            for b in 0..nb {
                if self.links[0].pred[a] != NONE && self.links[1].pred[b] != NONE {
                    continue; // planned from its chain's root
                }
                self.plan_chain(db, a, b, max_skip, out);
            }
        }
        self.assemble(db, kernels, cost, out);
        self.prev_table_valid = true;
        true
    }

    /// Predecessor, successor and back links of the newest set.
    fn link_newest(&mut self, db: &DbView<'_>) {
        let n = self.frames;
        let have_prev = self.have_prev_set;
        let (m0, m1) = (&self.mark[0], &self.mark[1]);
        let l = &mut self.links[1];
        for (pos, &f) in self.set[1].iter().enumerate() {
            let j = f as usize;
            let has_pred = db.index_in_clip[j] >= 1;
            let has_succ = j + 1 < n && db.index_in_clip[j + 1] >= 1;
            l.pred[pos] = if has_pred { m1[j - 1] } else { NONE };
            l.succ[pos] = if has_succ { m1[j + 1] } else { NONE };
            l.back[pos] = if has_pred && have_prev {
                m0[j - 1]
            } else {
                NONE
            };
        }
    }

    /// Plans the chain of pairs `(a, b), (succ a, succ b), ...` that starts
    /// at the root `(a, b)`: lays out its sequence, copies what the
    /// previous table knows, and requests the other pose distances.
    /// Continuation chains are written (0) at once.
    fn plan_chain(&mut self, db: &DbView<'_>, a: usize, b: usize, max_skip: u32, out: &mut [f32]) {
        let cap = self.cap;
        self.chain.clear();
        let (mut x, mut y) = (a as u16, b as u16);
        loop {
            self.chain.push((x, y));
            let (sx, sy) = (
                self.links[0].succ[x as usize],
                self.links[1].succ[y as usize],
            );
            if sx == NONE || sy == NONE {
                break;
            }
            (x, y) = (sx, sy);
        }
        let pair = |(x, y): (u16, u16)| x as usize * cap + y as usize;
        let (old, cur) = self.tables.split_at_mut(1);
        let (old, cur) = (&old[0], &mut cur[0]);
        let (fa, fb) = (self.set[0][a] as usize, self.set[1][b] as usize);
        // Frames of a clip are contiguous: most pairs are too far apart to
        // be a continuation, without reading the clip arrays.
        let near = fb >= fa && fb - fa <= max_skip as usize;
        if near && is_continuation(db, fa, fb, max_skip) {
            for &p in &self.chain {
                cur.at[pair(p)] = (NO_SEQ, NO_SEQ);
                out[pair(p)] = 0.0;
            }
            self.stats.continuation += self.chain.len() as u64;
            return;
        }
        let len = self.chain.len();
        let start = cur.seq.len();
        let end = start + len + LEAD;
        cur.seq.resize(end, 0.0);
        self.chains.push(Chain {
            first: self.pairs.len() as u32,
            len: len as u32,
            seq: start as u32,
        });
        for (i, &p) in self.chain.iter().enumerate() {
            cur.at[pair(p)] = ((start + LEAD + i) as u32, end as u32);
            self.pairs.push(pair(p) as u32);
        }
        // The sequence range [lo, hi) known from the previous table: the
        // first pair `i` whose predecessor pair is there gives
        // E[i - 1 ..= i + 9] (its predecessor's 11 terms, E[-1] dropped)
        // and, while the old chain goes on, the terms after them.
        let (mut lo, mut hi) = (0, 0);
        if self.prev_table_valid {
            let found = self.chain.iter().enumerate().find_map(|(i, &(x, y))| {
                let (p, q) = (
                    self.links[0].back[x as usize],
                    self.links[1].back[y as usize],
                );
                if p == NONE || q == NONE {
                    return None;
                }
                let (o, e) = old.at[pair((p, q))];
                (o != NO_SEQ).then_some((i, o as usize, e as usize))
            });
            if let Some((i, o, e)) = found {
                // E[j] = old E'[j + o + 1 - LEAD - i].
                lo = i.saturating_sub(1);
                let from = o + 1 + lo - (LEAD + i);
                hi = (len + LEAD).min(lo + (e - from));
                cur.seq[start + lo..start + hi].copy_from_slice(&old.seq[from..from + hi - lo]);
                self.stats.carried_chains += 1;
            } else {
                self.stats.fresh_chains += 1;
            }
        } else {
            self.stats.fresh_chains += 1;
        }
        let (x0, y0) = (fa, fb);
        let (ix, iy) = (db.index_in_clip[x0], db.index_in_clip[y0]);
        for j in (0..lo).chain(hi..len + LEAD) {
            let (fx, fy) = if j < LEAD {
                let k = LEAD - j;
                (
                    motion_source_frame(x0, ix, k),
                    motion_source_frame(y0, iy, k),
                )
            } else {
                let (x, y) = self.chain[j - LEAD];
                (
                    self.set[0][x as usize] as usize,
                    self.set[1][y as usize] as usize,
                )
            };
            self.req
                .push(((fx * POSE_DIM) as u32, (fy * POSE_DIM) as u32));
            self.req_at.push((start + j) as u32);
        }
        self.stats.pairs += len as u64;
        self.stats.distances += (lo + len + LEAD - hi) as u64;
    }

    /// Runs the requested pose distances in one kernel call, puts them in
    /// place, and sums every chain pair's 11 terms.
    fn assemble(&mut self, db: &DbView<'_>, kernels: &Kernels, cost: JumpCost, out: &mut [f32]) {
        let n = self.req.len();
        let rows = &db.pose[..self.frames * POSE_DIM];
        kernels.weighted_sq_dist_rows(
            rows,
            POSE_DIM,
            &self.weights,
            &self.req,
            &mut self.dist[..n],
        );
        let seq = &mut self.tables[1].seq;
        for (&at, &d) in self.req_at.iter().zip(&self.dist[..n]) {
            seq[at as usize] = d;
        }
        // Sums in chain order, then `base + per_mm * sqrt` over them in one
        // vectorisable pass, then into the table.
        let sq = &mut self.sq[..self.pairs.len()];
        for c in &self.chains {
            let (first, len, s) = (c.first as usize, c.len as usize, c.seq as usize);
            let terms = &seq[s..s + len + LEAD];
            for (i, o) in sq[first..first + len].iter_mut().enumerate() {
                *o = terms[i..i + TERMS].iter().sum();
            }
        }
        for v in sq.iter_mut() {
            *v = cost.base + cost.per_mm * v.max(0.0).sqrt();
        }
        for (&p, &v) in self.pairs.iter().zip(sq.iter()) {
            out[p as usize] = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::TransferParams;
    use crate::transfer::features::{MOTION_DIM, db_motion_vector};
    use crate::transfer::search::{SimdLevel, scalar};
    use crate::transfer::synthetic::{Rng, SyntheticDb};

    /// Candidate sets that drift like real ones: most frames advance by one
    /// (or hold, or skip), some are replaced at random, runs of consecutive
    /// frames are common.
    fn next_set(db: &DbView<'_>, prev: &[u32], rng: &mut Rng, size: usize) -> Vec<u32> {
        let n = db.len() as u32;
        let mut out: Vec<u32> = Vec::new();
        for &f in prev {
            let step = match (rng.uniform() * 10.0) as u32 {
                0 => 0,
                1 => 2,
                _ => 1,
            };
            let g = if rng.uniform() < 0.1 {
                (rng.uniform() * n as f32) as u32 % n
            } else {
                (f + step).min(n - 1)
            };
            if !out.contains(&g) {
                out.push(g);
            }
        }
        while out.len() < size {
            let start = (rng.uniform() * n as f32) as u32 % n;
            for g in start..(start + 4).min(n) {
                if out.len() < size && !out.contains(&g) {
                    out.push(g);
                }
            }
        }
        out
    }

    #[test]
    fn every_level_equals_the_explicit_660d_distance_along_drifting_sets() {
        let sdb = SyntheticDb::standard(800, 5);
        let db = sdb.view();
        let w = TransferParams::default().joint_weights.per_dim();
        let wm: Vec<f32> = (0..MOTION_FRAMES).flat_map(|_| w).collect();
        let (cap, max_skip) = (24, 4);
        let cost = JumpCost {
            base: 100.0,
            per_mm: 30.0,
        };
        for level in SimdLevel::supported() {
            let kernels = Kernels::new(level);
            let mut tr = MotionTransitions::new(db.len(), cap, &w);
            let mut rng = Rng(17);
            let mut set = next_set(&db, &[], &mut rng, cap);
            let mut out = vec![f32::NAN; cap * cap];
            let (mut va, mut vb) = (vec![0f32; MOTION_DIM], vec![0f32; MOTION_DIM]);
            assert!(!tr.push(&db, &kernels, &set, max_skip, cost, &mut out));
            for step in 0..60 {
                if step == 30 {
                    // A reset in the middle: the next set starts afresh.
                    tr.reset();
                    assert!(!tr.push(&db, &kernels, &set, max_skip, cost, &mut out));
                }
                let next = next_set(&db, &set, &mut rng, cap - (step % 3));
                out.fill(f32::NAN);
                assert!(tr.push(&db, &kernels, &next, max_skip, cost, &mut out));
                for (a, &fa) in set.iter().enumerate() {
                    for (b, &fb) in next.iter().enumerate() {
                        let want = if is_continuation(&db, fa as usize, fb as usize, max_skip) {
                            0.0
                        } else {
                            db_motion_vector(&db, fa as usize, &mut va);
                            db_motion_vector(&db, fb as usize, &mut vb);
                            cost.of(scalar::weighted_sq_dist(&va, &vb, &wm).sqrt())
                        };
                        let got = out[a * cap + b];
                        // Stated epsilon: 1e-5 relative on S^2, i.e. 5e-6 on
                        // S, plus 1e-3 absolute (both in cost units).
                        assert!(
                            (got - want).abs() <= 5e-6 * want + 1e-3,
                            "{level:?} step {step} pair ({fa}, {fb}): {got} vs {want}"
                        );
                    }
                }
                set = next;
            }
            let s = tr.stats();
            assert!(
                s.fresh_chains > 0 && s.carried_chains > 0 && s.continuation > 0,
                "{level:?}: every path must be exercised: {s:?}"
            );
            // Even on these scattered sets chains and carrying save pose
            // distances (11 per pair without them).
            assert!(
                s.distances * 3 < s.pairs * TERMS as u64 * 2,
                "{level:?}: too many pose distances: {s:?}"
            );
        }
    }

    #[test]
    fn sets_advancing_by_one_cost_one_pose_distance_per_chain() {
        // Four runs of six consecutive frames, far from clip starts and from
        // each other (no continuations), every run one frame on per push:
        // each new chain is an old chain one frame on, so only its last
        // pair's newest term is new.
        let sdb = SyntheticDb::standard(3000, 5);
        let db = sdb.view();
        let w = TransferParams::default().joint_weights.per_dim();
        let kernels = Kernels::new(SimdLevel::Scalar);
        let clip_ok = |f: usize| (0..40).all(|k| db.clip[f + k] == db.clip[f]);
        let mut runs = Vec::new();
        let mut j = 0;
        while runs.len() < 4 {
            if db.index_in_clip[j] >= 20 && clip_ok(j) {
                runs.push(j as u32);
                j += 500;
            } else {
                j += 1;
            }
        }
        let set_at = |t: u32| -> Vec<u32> {
            runs.iter()
                .flat_map(|&r| (0..6).map(move |i| r + t + i))
                .collect()
        };
        let cap = 24;
        let mut tr = MotionTransitions::new(db.len(), cap, &w);
        let mut out = vec![f32::NAN; cap * cap];
        assert!(!tr.push(
            &db,
            &kernels,
            &set_at(0),
            4,
            JumpCost {
                base: 100.0,
                per_mm: 1.0
            },
            &mut out
        ));
        assert!(tr.push(
            &db,
            &kernels,
            &set_at(1),
            4,
            JumpCost {
                base: 100.0,
                per_mm: 1.0
            },
            &mut out
        ));
        let first = tr.stats();
        for t in 2..12 {
            let before = tr.stats();
            assert!(tr.push(
                &db,
                &kernels,
                &set_at(t),
                4,
                JumpCost {
                    base: 100.0,
                    per_mm: 1.0
                },
                &mut out
            ));
            let s = tr.stats();
            let chains = s.carried_chains - before.carried_chains;
            assert_eq!(s.fresh_chains, before.fresh_chains, "step {t}: {s:?}");
            // 4 x 4 run pairs, 11 diagonals each; the run of a set paired
            // with itself (same clip, same offset) has continuations.
            assert_eq!(s.distances - before.distances, chains, "step {t}: {s:?}");
            assert!(chains > 0);
        }
        assert!(first.distances > 0 && first.fresh_chains > 0, "{first:?}");
    }
}
