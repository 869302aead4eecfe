//! Motion-mode transition costs: `lambda * S(a, b)` between every candidate
//! `a` of the previous frame and every candidate `b` of the newest frame,
//! where `S` is the weighted Euclidean distance between the two database
//! frames' 660-D motion vectors (0 for a continuation).
//!
//! `S^2(a, b)` is a sum of 11 per-pose terms,
//! `T_k(a, b) = |W^(1/2) (pose(src(a, k)) - pose(src(b, k)))|^2` with
//! `src(j, k) = j - min(k, index_in_clip(j))` (the clip-start clamp of
//! [`super::features`]). Because `src(j, k) = src(j - 1, k - 1)` whenever
//! `index_in_clip(j) >= 1`, the terms of a pair are its predecessor pair's
//! terms shifted by one plus one new pose term:
//! `T(a, b) = [T_0(a, b), T_0..=9(a - 1, b - 1)]`. Candidate sets are full of
//! such pairs: consecutive frames of one clip sit in the same set (a
//! diagonal chain `(a + i, b + i)` inside one N x N table), and a set's
//! frames are mostly the previous set's frames advanced by one (the pair
//! `(a - 1, b - 1)` is in the previous table). So every pair's 11 terms are
//! stored, and a pair costs one 60-D pose distance when its predecessor
//! (this table) or its successor (walking a chain backwards:
//! `T(a, b) = [T_1..=10(a + 1, b + 1), T_10(a, b)]`) or its predecessor in
//! the previous table is known; only the chains with none of these are
//! summed in full (11 pose distances). On the benches' shopper over 5k
//! database frames about 98 % of the pairs are slid or carried.
//!
//! Continuation pairs (same clip, `0 <= b - a <= max_skip`) cost 0 and are
//! never computed; a chain of a continuation pair is all continuations
//! (same clips, same frame offset), so no stored terms are ever read from
//! one.
//!
//! The result equals the explicit 660-D distance up to float summation
//! order: each term is a 60-D distance of pose rows pre-multiplied by
//! `sqrt(w)`, and `S^2` is the sum of the 11 stored terms in window order,
//! so no error accumulates along a chain (nothing is subtracted).
//!
//! Allocates in [`MotionTransitions::new`] only (per database frame two
//! `u16` set positions, and `N x N x 11` terms for two tables); `push` and
//! `reset` allocate nothing and never panic on a set longer than the
//! capacity (the excess is ignored).

use super::DbView;
use super::dp::is_continuation;
use super::features::{MOTION_FRAMES, POSE_DIM, motion_source_frame};
use super::search::Kernels;

/// Padded length of one scaled pose row (zeros after `POSE_DIM`), so that
/// every SIMD level runs whole vectors.
const STRIDE: usize = 64;
/// No position: the frame is not in the set.
const NONE: u16 = u16::MAX;
const TERMS: usize = MOTION_FRAMES;

/// How the pairs of the tables so far were obtained.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransitionStats {
    /// Summed in full (11 pose distances).
    pub full: u64,
    /// Carried from the previous table's predecessor pair (1 pose distance).
    pub carried: u64,
    /// Slid along a chain inside the table (1 pose distance).
    pub slid: u64,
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

/// The motion transition state; see the module documentation. Index 0 of
/// each pair of buffers is the previous set (or the table before), index 1
/// the newest.
#[derive(Clone, Debug)]
pub struct MotionTransitions {
    cap: usize,
    frames: usize,
    sqrt_w: [f32; POSE_DIM],
    /// Scaled motion windows, `cap * TERMS * STRIDE` per set.
    win: [Vec<f32>; 2],
    links: [Links; 2],
    /// The sets' frames (at most `cap`).
    set: [Vec<u32>; 2],
    /// Per database frame: its position in the set, or `NONE`.
    mark: [Vec<u16>; 2],
    /// Per pair `a * cap + b`: its terms. Index 0 is the previous
    /// table (sets t-2 -> t-1), index 1 the newest (t-1 -> t).
    terms: [Vec<Terms>; 2],
    have_prev_set: bool,
    prev_table_valid: bool,
    chain: Vec<(u16, u16)>,
    /// The newest table's planned pairs, in dependency order.
    steps: Vec<Step>,
    /// Pose distances the steps need: row offsets into `win[0]`, `win[1]`.
    req: Vec<(u32, u32)>,
    dist: Vec<f32>,
    /// `S^2` per pair of the newest table (0 for continuations).
    sq: Vec<f32>,
    stats: TransitionStats,
}

impl MotionTransitions {
    /// State for a database of `frames` frames, sets of up to `cap`
    /// candidates (`cap < u16::MAX`) and the per-coordinate weights.
    pub fn new(frames: usize, cap: usize, weights: &[f32; POSE_DIM]) -> MotionTransitions {
        let cap = cap.min(NONE as usize - 1);
        let mut sqrt_w = [0f32; POSE_DIM];
        for (s, w) in sqrt_w.iter_mut().zip(weights) {
            *s = w.max(0.0).sqrt();
        }
        MotionTransitions {
            cap,
            frames,
            sqrt_w,
            win: [
                vec![0.0; cap * TERMS * STRIDE],
                vec![0.0; cap * TERMS * STRIDE],
            ],
            links: [Links::new(cap), Links::new(cap)],
            set: [Vec::with_capacity(cap), Vec::with_capacity(cap)],
            mark: [vec![NONE; frames], vec![NONE; frames]],
            terms: [
                vec![Terms([0.0; SLOTS]); cap * cap],
                vec![Terms([0.0; SLOTS]); cap * cap],
            ],
            sq: vec![0.0; cap * cap],
            have_prev_set: false,
            prev_table_valid: false,
            chain: Vec::with_capacity(cap),
            steps: Vec::with_capacity(cap * cap),
            req: Vec::with_capacity(cap * cap * TERMS),
            dist: vec![0.0; cap * cap * TERMS],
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

    /// Counts of how pairs were obtained since construction.
    pub fn stats(&self) -> TransitionStats {
        self.stats
    }

    /// Takes the newest candidate set `frames` (at most the capacity is
    /// used). When a previous set exists, writes `lambda * S(a, b)` for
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
        lambda: f32,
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
        self.win.swap(0, 1);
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
        self.build_windows(db);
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
        self.terms.swap(0, 1);
        self.steps.clear();
        self.req.clear();
        for a in 0..na {
            for b in 0..nb {
                if self.links[0].pred[a] != NONE && self.links[1].pred[b] != NONE {
                    continue; // planned from its chain's root
                }
                self.plan_chain(db, a, b, max_skip);
            }
        }
        self.assemble(kernels);
        for a in 0..na {
            let row = &mut out[a * cap..a * cap + nb];
            for (o, &sq) in row.iter_mut().zip(&self.sq[a * cap..a * cap + nb]) {
                *o = lambda * sq.max(0.0).sqrt();
            }
        }
        self.prev_table_valid = true;
        true
    }

    /// Scaled motion windows of the newest set.
    fn build_windows(&mut self, db: &DbView<'_>) {
        let cap = self.cap;
        let win = &mut self.win[1];
        for (c, &f) in self.set[1].iter().enumerate() {
            let j = f as usize;
            let idx = db.index_in_clip[j];
            for k in 0..TERMS {
                let src = motion_source_frame(j, idx, k);
                let at = Self::row_at(cap, c, k) as usize;
                let row = &mut win[at..at + POSE_DIM];
                for ((o, &x), &s) in row.iter_mut().zip(db.pose_of(src)).zip(&self.sqrt_w) {
                    *o = x * s;
                }
            }
        }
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

    /// Ring origin of a pair whose first candidate is `x` of the previous set.
    #[inline]
    fn base(&self, x: u16) -> u8 {
        (self.set[0][x as usize] as usize % SLOTS) as u8
    }

    /// Offset of the scaled pose row `k` of candidate `c` in a window
    /// buffer: offset-major, so that the rows the slid and carried pairs
    /// read (offset 0) are one contiguous block.
    #[inline]
    fn row_at(cap: usize, c: usize, k: usize) -> u32 {
        ((k * cap + c) * STRIDE) as u32
    }

    /// Plans the chain of pairs `(a, b), (succ a, succ b), ...` that starts
    /// at the root `(a, b)`: steps in an order where each step's source is
    /// planned before it, and the pose distances they need. Continuation
    /// chains are written (0) at once.
    fn plan_chain(&mut self, db: &DbView<'_>, a: usize, b: usize, max_skip: u32) {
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
        let (fa, fb) = (self.set[0][a] as usize, self.set[1][b] as usize);
        if is_continuation(db, fa, fb, max_skip) {
            for &(x, y) in &self.chain {
                self.sq[x as usize * cap + y as usize] = 0.0;
            }
            self.stats.continuation += self.chain.len() as u64;
            return;
        }
        let pair = |(x, y): (u16, u16)| x as u32 * cap as u32 + y as u32;
        // An anchor: a pair whose predecessor is in the previous table.
        let anchor = if self.prev_table_valid {
            self.chain.iter().position(|&(x, y)| {
                self.links[0].back[x as usize] != NONE && self.links[1].back[y as usize] != NONE
            })
        } else {
            None
        };
        let start = match anchor {
            Some(i) => {
                let (x, y) = self.chain[i];
                let (p, q) = (
                    self.links[0].back[x as usize],
                    self.links[1].back[y as usize],
                );
                self.steps.push(Step {
                    pair: pair((x, y)),
                    src: pair((p, q)),
                    kind: StepKind::Carry,
                    base: self.base(x),
                });
                self.req.push((
                    Self::row_at(cap, x as usize, 0),
                    Self::row_at(cap, y as usize, 0),
                ));
                self.stats.carried += 1;
                i
            }
            None => {
                let (x, y) = self.chain[0];
                self.steps.push(Step {
                    pair: pair((x, y)),
                    src: 0,
                    kind: StepKind::Full,
                    base: self.base(x),
                });
                for k in 0..TERMS {
                    self.req.push((
                        Self::row_at(cap, x as usize, k),
                        Self::row_at(cap, y as usize, k),
                    ));
                }
                self.stats.full += 1;
                0
            }
        };
        // Backwards from the start: drop the newest term, add the oldest.
        for i in (0..start).rev() {
            let (x, y) = self.chain[i];
            self.steps.push(Step {
                pair: pair((x, y)),
                src: pair(self.chain[i + 1]),
                kind: StepKind::Back,
                base: self.base(x),
            });
            self.req.push((
                Self::row_at(cap, x as usize, TERMS - 1),
                Self::row_at(cap, y as usize, TERMS - 1),
            ));
        }
        // Forwards: shift, add the newest term.
        for i in start + 1..self.chain.len() {
            let (x, y) = self.chain[i];
            self.steps.push(Step {
                pair: pair((x, y)),
                src: pair(self.chain[i - 1]),
                kind: StepKind::Forward,
                base: self.base(x),
            });
            self.req.push((
                Self::row_at(cap, x as usize, 0),
                Self::row_at(cap, y as usize, 0),
            ));
        }
        self.stats.slid += (self.chain.len() - 1) as u64;
    }

    /// Runs the planned pose distances in one kernel call, then assembles
    /// every planned pair's terms and squared distance.
    fn assemble(&mut self, kernels: &Kernels) {
        let n = self.req.len();
        kernels.sq_dist_rows(
            &self.win[0],
            &self.win[1],
            STRIDE,
            &self.req,
            &mut self.dist[..n],
        );
        let (old, cur) = self.terms.split_at_mut(1);
        let (old, cur) = (&old[0], &mut cur[0]);
        let dist = &self.dist[..n];
        let mut at = 0;
        for st in &self.steps {
            let base = st.base as usize;
            let pair = st.pair as usize;
            let (src, drop, add) = match st.kind {
                StepKind::Full => {
                    let d = &dist[at..at + TERMS];
                    at += TERMS;
                    let mut t = [0f32; SLOTS];
                    for (i, v) in t.iter_mut().enumerate() {
                        let k = (base + SLOTS - i) % SLOTS;
                        *v = if k < TERMS { d[k] } else { 0.0 };
                    }
                    let t = Terms(t);
                    cur[pair] = t;
                    self.sq[pair] = t.sum();
                    continue;
                }
                // Drop offset 11 (the predecessor's oldest), add offset 0.
                StepKind::Carry => (old[st.src as usize], (base + SLOTS - TERMS) % SLOTS, base),
                StepKind::Forward => (cur[st.src as usize], (base + SLOTS - TERMS) % SLOTS, base),
                // Drop offset -1 (the successor's newest), add offset 10.
                StepKind::Back => (
                    cur[st.src as usize],
                    (base + 1) % SLOTS,
                    (base + SLOTS - (TERMS - 1)) % SLOTS,
                ),
            };
            let d = dist[at];
            at += 1;
            // The whole ring is copied, then two slots are stored in place
            // (no reload of a patched copy); the sum comes from the source
            // ring, whose `add` slot is 0 (outside its window).
            let dst = &mut cur[pair];
            *dst = src;
            dst.0[drop] = 0.0;
            dst.0[add] = d;
            self.sq[pair] = (src.sum() - src.0[drop]) + d;
        }
    }
}

/// Number of slots of a pair's term ring (a power of two above `TERMS`).
const SLOTS: usize = 16;

/// The 11 pose terms of one pair in a ring of 16 slots: window offset `k`
/// of the pair `(a, b)` sits in slot `(a - k) mod 16`, so that a pair
/// derived from its predecessor or successor copies the whole ring and
/// changes two slots (the 5 slots outside the window hold 0).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Terms([f32; SLOTS]);

impl Terms {
    /// `S^2`: the sum of the terms (a fixed pairwise order).
    #[inline]
    fn sum(&self) -> f32 {
        let v = &self.0;
        let mut h = [0f32; 8];
        for i in 0..8 {
            h[i] = v[i] + v[i + 8];
        }
        let q = [h[0] + h[4], h[1] + h[5], h[2] + h[6], h[3] + h[7]];
        (q[0] + q[2]) + (q[1] + q[3])
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum StepKind {
    /// All 11 terms computed.
    Full,
    /// From the previous table's pair `src`, plus the newest term.
    Carry,
    /// From this table's predecessor pair `src`, plus the newest term.
    Forward,
    /// From this table's successor pair `src`, plus the oldest term.
    Back,
}

/// One planned pair.
#[derive(Clone, Copy, Debug)]
struct Step {
    pair: u32,
    src: u32,
    kind: StepKind,
    /// The pair's first frame mod `SLOTS` (its ring origin).
    base: u8,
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
            let step = match (rng.unit() * 10.0) as u32 {
                0 => 0,
                1 => 2,
                _ => 1,
            };
            let g = if rng.unit() < 0.1 {
                (rng.unit() * n as f32) as u32 % n
            } else {
                (f + step).min(n - 1)
            };
            if !out.contains(&g) {
                out.push(g);
            }
        }
        while out.len() < size {
            let start = (rng.unit() * n as f32) as u32 % n;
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
        let (cap, lambda, max_skip) = (24, 100.0, 4);
        for level in SimdLevel::supported() {
            let kernels = Kernels::new(level);
            let mut tr = MotionTransitions::new(db.len(), cap, &w);
            let mut rng = Rng(17);
            let mut set = next_set(&db, &[], &mut rng, cap);
            let mut out = vec![f32::NAN; cap * cap];
            let (mut va, mut vb) = (vec![0f32; MOTION_DIM], vec![0f32; MOTION_DIM]);
            assert!(!tr.push(&db, &kernels, &set, max_skip, lambda, &mut out));
            for step in 0..60 {
                if step == 30 {
                    // A reset in the middle: the next set starts afresh.
                    tr.reset();
                    assert!(!tr.push(&db, &kernels, &set, max_skip, lambda, &mut out));
                }
                let next = next_set(&db, &set, &mut rng, cap - (step % 3));
                out.fill(f32::NAN);
                assert!(tr.push(&db, &kernels, &next, max_skip, lambda, &mut out));
                for (a, &fa) in set.iter().enumerate() {
                    for (b, &fb) in next.iter().enumerate() {
                        let want = if is_continuation(&db, fa as usize, fb as usize, max_skip) {
                            0.0
                        } else {
                            db_motion_vector(&db, fa as usize, &mut va);
                            db_motion_vector(&db, fb as usize, &mut vb);
                            lambda * scalar::weighted_sq_dist(&va, &vb, &wm).sqrt()
                        };
                        let got = out[a * cap + b];
                        // Stated epsilon: 1e-5 relative on S^2, i.e. 5e-6 on
                        // S, plus 1e-3 absolute (both in lambda * mm).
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
                s.full > 0 && s.carried > 0 && s.slid > 0 && s.continuation > 0,
                "{level:?}: every path must be exercised: {s:?}"
            );
        }
    }
}
