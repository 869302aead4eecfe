//! Exact candidate search: the N database frames nearest to the query by
//! weighted squared distance, for pose (60-D) and motion (660-D) queries.
//!
//! Owns the distance kernels (one file per instruction set: [`scalar`] is
//! the reference and always compiled, `sse41.rs` and `avx2.rs` on x86_64),
//! chosen by a [`SimdLevel`] value that the searcher holds: detected at run
//! time, and forceable downwards by tests, benches and the configuration.
//!
//! Motion distances use the ring of DESIGN.md section 2: the motion distance
//! is a sum of per-pose distances, `D_t(j) = sum_k d_{t-k}(src(j, k))` with
//! `src(j, k) = j - min(k, index_in_clip(j))`, so the searcher keeps the
//! per-pose distance arrays of the last 11 query frames (one 60-D scan per
//! frame) and adds 11 shifted arrays. Clip starts and the stream's start
//! are clamped exactly as in [`super::features`], so the result is the
//! explicit 660-D distance (up to float summation order).
//!
//! Top-N selection is [`TopK`], a bounded max-heap with ties broken by the
//! lower frame index. Everything allocates in `new`; `push_query`,
//! `top_n` and `sq_distance` allocate nothing and never panic on odd
//! lengths (kernels work on the common length of their inputs). A
//! [`Kernels`] value never holds a level the CPU lacks: that is the whole
//! safety argument of the SIMD calls.

#[cfg(target_arch = "x86_64")]
mod avx2;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
mod sse41;

use super::DbView;
use super::features::{MOTION_FRAMES, POSE_DIM, motion_source_frame};
use super::params::FeatureMode;

pub use crate::simd::SimdLevel;

/// The distance kernels of one [`SimdLevel`]; a level the CPU lacks is never
/// stored (construction clamps it), which is what makes the calls sound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernels {
    level: SimdLevel,
}

impl Kernels {
    /// Kernels at `level`, or the best supported level below it.
    pub fn new(level: SimdLevel) -> Kernels {
        Kernels {
            level: level.clamp_to_cpu(),
        }
    }

    /// The level in use.
    pub fn level(&self) -> SimdLevel {
        self.level
    }

    /// `sum_d w[d] (a[d] - b[d])^2` over the common length.
    #[inline]
    pub fn weighted_sq_dist(&self, a: &[f32], b: &[f32], w: &[f32]) -> f32 {
        match self.level {
            SimdLevel::Scalar => scalar::weighted_sq_dist(a, b, w),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::weighted_sq_dist(a, b, w) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::weighted_sq_dist(a, b, w) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::weighted_sq_dist(a, b, w),
        }
    }

    /// Distance of `q` to each `q.len()`-value row of `rows`, into `out`.
    pub fn scan(&self, q: &[f32], w: &[f32], rows: &[f32], out: &mut [f32]) {
        match self.level {
            SimdLevel::Scalar => scalar::scan(q, w, rows, out),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::scan(q, w, rows, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::scan(q, w, rows, out) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::scan(q, w, rows, out),
        }
    }
}

impl Kernels {
    /// Dot product over the common length.
    #[inline]
    pub fn dot(&self, a: &[f32], b: &[f32]) -> f32 {
        match self.level {
            SimdLevel::Scalar => scalar::dot(a, b),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::dot(a, b) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::dot(a, b) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::dot(a, b),
        }
    }

    /// Dot product of `a` with each `a.len()`-value row of `rows`, into `out`.
    pub fn dots(&self, a: &[f32], rows: &[f32], out: &mut [f32]) {
        match self.level {
            SimdLevel::Scalar => scalar::dots(a, rows, out),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::dots(a, rows, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::dots(a, rows, out) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::dots(a, rows, out),
        }
    }
}

impl Kernels {
    /// Unweighted squared distance `sum_d (a[d] - b[d])^2` over the common
    /// length.
    #[inline]
    pub fn sq_dist(&self, a: &[f32], b: &[f32]) -> f32 {
        match self.level {
            SimdLevel::Scalar => scalar::sq_dist(a, b),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::sq_dist(a, b) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::sq_dist(a, b) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::sq_dist(a, b),
        }
    }
}

impl Kernels {
    /// One row of the DP's min-plus sweep (see [`scalar::min_plus_row`]).
    #[inline]
    pub fn min_plus_row(&self, ca: f32, row: &[f32], next: &mut [f32], back: &mut [u32], a: u32) {
        match self.level {
            SimdLevel::Scalar => scalar::min_plus_row(ca, row, next, back, a),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::min_plus_row(ca, row, next, back, a) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::min_plus_row(ca, row, next, back, a) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::min_plus_row(ca, row, next, back, a),
        }
    }
}

impl Kernels {
    /// Squared distances of row pairs (see [`scalar::sq_dist_rows`]).
    pub fn sq_dist_rows(
        &self,
        a: &[f32],
        b: &[f32],
        dim: usize,
        pairs: &[(u32, u32)],
        out: &mut [f32],
    ) {
        match self.level {
            SimdLevel::Scalar => scalar::sq_dist_rows(a, b, dim, pairs, out),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::sq_dist_rows(a, b, dim, pairs, out) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::sq_dist_rows(a, b, dim, pairs, out) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::sq_dist_rows(a, b, dim, pairs, out),
        }
    }
}

impl Kernels {
    /// Dot products of `a0` and of `a1` with each row of `rows`, into `out0`
    /// and `out1` (one pass over the rows on AVX2, two elsewhere).
    pub fn dots2(&self, a0: &[f32], a1: &[f32], rows: &[f32], out0: &mut [f32], out1: &mut [f32]) {
        match self.level {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::dots2(a0, a1, rows, out0, out1) },
            _ => {
                self.dots(a0, rows, out0);
                self.dots(a1, rows, out1);
            }
        }
    }
}

/// Bounded selection of the `k` smallest `(distance, frame)` pairs, ordered
/// by distance then frame index (the deterministic tie-break). A max-heap
/// in a buffer allocated once; `offer` is O(1) for a rejected item.
#[derive(Clone, Debug)]
pub struct TopK {
    k: usize,
    heap: Vec<(f32, u32)>,
}

#[inline]
fn key_lt(a: (f32, u32), b: (f32, u32)) -> bool {
    match a.0.total_cmp(&b.0) {
        std::cmp::Ordering::Less => true,
        std::cmp::Ordering::Greater => false,
        std::cmp::Ordering::Equal => a.1 < b.1,
    }
}

impl TopK {
    /// Room for `k` items.
    pub fn new(k: usize) -> TopK {
        TopK {
            k,
            heap: Vec::with_capacity(k),
        }
    }

    /// Empties the selection, keeping the buffer.
    pub fn clear(&mut self) {
        self.heap.clear();
    }

    /// Offers one item.
    #[inline]
    pub fn offer(&mut self, d: f32, frame: u32) {
        let item = (d, frame);
        if self.heap.len() < self.k {
            self.heap.push(item);
            let mut i = self.heap.len() - 1;
            while i > 0 {
                let p = (i - 1) / 2;
                if key_lt(self.heap[p], self.heap[i]) {
                    self.heap.swap(p, i);
                    i = p;
                } else {
                    break;
                }
            }
        } else if self.k > 0 && key_lt(item, self.heap[0]) {
            self.heap[0] = item;
            let n = self.heap.len();
            let mut i = 0;
            loop {
                let (l, r) = (2 * i + 1, 2 * i + 2);
                let mut big = i;
                if l < n && key_lt(self.heap[big], self.heap[l]) {
                    big = l;
                }
                if r < n && key_lt(self.heap[big], self.heap[r]) {
                    big = r;
                }
                if big == i {
                    break;
                }
                self.heap.swap(i, big);
                i = big;
            }
        }
    }

    /// The distance an item must not exceed to have a chance of entering:
    /// infinite while the selection is not full, its worst after (minus
    /// infinity for `k = 0`).
    #[inline]
    pub fn bound(&self) -> f32 {
        if self.heap.len() < self.k {
            f32::INFINITY
        } else {
            self.heap.first().map_or(f32::NEG_INFINITY, |w| w.0)
        }
    }

    /// Sorts the selection ascending and returns it (in place, no allocation).
    pub fn finish(&mut self) -> &[(f32, u32)] {
        self.heap
            .sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        &self.heap
    }
}

/// One frame's candidates: database frames and their squared weighted
/// distances to the query (mm^2), best first for the searched part.
#[derive(Clone, Debug, Default)]
pub struct CandidateSet {
    pub frames: Vec<u32>,
    pub sq_dist: Vec<f32>,
}

impl CandidateSet {
    /// An empty set with room for `cap` candidates.
    pub fn with_capacity(cap: usize) -> CandidateSet {
        CandidateSet {
            frames: Vec::with_capacity(cap),
            sq_dist: Vec::with_capacity(cap),
        }
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Removes every candidate, keeping the buffers.
    pub fn clear(&mut self) {
        self.frames.clear();
        self.sq_dist.clear();
    }

    /// Appends one candidate (the caller keeps within the capacity).
    pub fn push(&mut self, frame: u32, sq_dist: f32) {
        self.frames.push(frame);
        self.sq_dist.push(sq_dist);
    }
}

/// Marks the frames a search may return: all of them, or all but each
/// clip's last `dead_end_frames` when dead ends are excluded (all of them
/// again if that would exclude every frame).
pub fn eligible_frames(
    db: &DbView<'_>,
    exclude_dead_ends: bool,
    dead_end_frames: u32,
) -> Vec<bool> {
    let n = db.len();
    let mut ok = vec![true; n];
    if exclude_dead_ends && dead_end_frames > 0 {
        // Walk backwards: distance to the clip's last frame.
        let mut to_end = 0u32;
        for j in (0..n).rev() {
            let is_last =
                j + 1 == n || db.clip[j + 1] != db.clip[j] || db.index_in_clip[j + 1] == 0;
            to_end = if is_last { 0 } else { to_end + 1 };
            ok[j] = to_end >= dead_end_frames;
        }
        // Clips all shorter than the dead-end span: exclusion would leave
        // nothing to show, so it is dropped.
        if !ok.contains(&true) {
            ok.fill(true);
        }
    }
    ok
}

/// The exact searcher: full scans with the SIMD kernels.
#[derive(Clone, Debug)]
pub struct ExactSearch {
    kernels: Kernels,
    mode: FeatureMode,
    weights: [f32; POSE_DIM],
    eligible: Vec<bool>,
    /// Per-pose distance arrays: 1 (pose mode) or 11 (motion) of `n` values.
    ring: Vec<f32>,
    /// Motion sums, `n` values (motion mode only).
    sums: Vec<f32>,
    /// Frames whose motion window reaches their clip's start (index < 10).
    clip_heads: Vec<u32>,
    frames_len: usize,
    /// Query frames pushed since the last reset.
    t: u64,
    topk: TopK,
}

impl ExactSearch {
    /// A searcher for `db` (its size and clip structure are fixed from now
    /// on), returning up to `n` candidates, with `weights` per coordinate.
    pub fn new(
        db: &DbView<'_>,
        mode: FeatureMode,
        weights: [f32; POSE_DIM],
        eligible: Vec<bool>,
        n: usize,
        level: SimdLevel,
    ) -> ExactSearch {
        let len = db.len();
        let slots = match mode {
            FeatureMode::Pose => 1,
            FeatureMode::Motion => MOTION_FRAMES,
        };
        let clip_heads = if mode == FeatureMode::Motion {
            (0..len as u32)
                .filter(|&j| (db.index_in_clip[j as usize] as usize) < MOTION_FRAMES - 1)
                .collect()
        } else {
            Vec::new()
        };
        ExactSearch {
            kernels: Kernels::new(level),
            mode,
            weights,
            eligible,
            ring: vec![0.0; slots * len],
            sums: if mode == FeatureMode::Motion {
                vec![0.0; len]
            } else {
                Vec::new()
            },
            clip_heads,
            frames_len: len,
            t: 0,
            topk: TopK::new(n),
        }
    }

    /// The kernel level in use.
    pub fn level(&self) -> SimdLevel {
        self.kernels.level()
    }

    /// Forces a kernel level (clamped to what the CPU supports).
    pub fn set_level(&mut self, level: SimdLevel) {
        self.kernels = Kernels::new(level);
    }

    /// Forgets the query history (a new shopper).
    pub fn reset(&mut self) {
        self.t = 0;
    }

    #[inline]
    fn slot_back(&self, k: usize) -> usize {
        let newest = self.t.saturating_sub(1);
        (newest.saturating_sub(k as u64) % MOTION_FRAMES as u64) as usize
    }

    /// Takes the newest query pose vector (weighted distances follow) and
    /// computes the distances of every database frame to the query.
    pub fn push_query(&mut self, db: &DbView<'_>, q: &[f32; POSE_DIM]) {
        let n = self.frames_len.min(db.len());
        match self.mode {
            FeatureMode::Pose => {
                self.kernels
                    .scan(q, &self.weights, db.pose, &mut self.ring[..n]);
                self.t += 1;
            }
            FeatureMode::Motion => {
                let slot = (self.t % MOTION_FRAMES as u64) as usize;
                let len = self.frames_len;
                self.kernels.scan(
                    q,
                    &self.weights,
                    db.pose,
                    &mut self.ring[slot * len..slot * len + n],
                );
                self.t += 1;
                self.sum_motion(db, n);
            }
        }
    }

    fn sum_motion(&mut self, db: &DbView<'_>, n: usize) {
        let len = self.frames_len;
        let mut slots = [0usize; MOTION_FRAMES];
        for (k, s) in slots.iter_mut().enumerate() {
            *s = self.slot_back(k);
        }
        // One pass in blocks that stay in L1: each ring array is read once
        // and each sum written once; per frame the adds run in k order
        // (the same order as the explicit sum, so scalar results are
        // bit-identical to it).
        const BLOCK: usize = 1024;
        let mut start = 0;
        while start < n {
            let end = (start + BLOCK).min(n);
            let s0 = slots[0] * len;
            self.sums[start..end].copy_from_slice(&self.ring[s0 + start..s0 + end]);
            for (k, &slot) in slots.iter().enumerate().skip(1) {
                let from = start.max(k);
                if from >= end {
                    continue;
                }
                let base = slot * len;
                let src = &self.ring[base + from - k..base + end - k];
                for (o, &d) in self.sums[from..end].iter_mut().zip(src) {
                    *o += d;
                }
            }
            start = end;
        }
        // Frames whose window reaches their clip's start: the shifted adds
        // above read across the clip boundary, so sum them exactly.
        for &j in &self.clip_heads {
            let j = j as usize;
            if j >= n {
                continue;
            }
            let idx = db.index_in_clip[j];
            let mut acc = 0f32;
            for k in 0..MOTION_FRAMES {
                let s = self.slot_back(k);
                acc += self.ring[s * len + motion_source_frame(j, idx, k)];
            }
            self.sums[j] = acc;
        }
    }

    /// Squared weighted distance (pose or motion, per mode) of the current
    /// query to frame `j`; needs a pushed query.
    #[inline]
    pub fn sq_distance(&self, j: usize) -> f32 {
        match self.mode {
            FeatureMode::Pose => self.ring[j],
            FeatureMode::Motion => self.sums[j],
        }
    }

    /// The up-to-`n` nearest eligible frames to the current query, best
    /// first, into `out` (cleared first).
    pub fn top_n(&mut self, out: &mut CandidateSet) {
        self.topk.clear();
        let dist = match self.mode {
            FeatureMode::Pose => &self.ring[..self.frames_len],
            FeatureMode::Motion => &self.sums[..],
        };
        // Threshold pruning: once the selection is full only items not
        // above its worst can enter (`offer` decides ties and NaN exactly).
        let mut bound = self.topk.bound();
        for (j, (&d, &ok)) in dist.iter().zip(&self.eligible).enumerate() {
            // `d <= bound`, or unordered (NaN: `offer` places it).
            if ok && d.partial_cmp(&bound) != Some(std::cmp::Ordering::Greater) {
                self.topk.offer(d, j as u32);
                bound = self.topk.bound();
            }
        }
        out.clear();
        for &(d, j) in self.topk.finish() {
            out.push(j, d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
    }

    #[test]
    fn every_level_matches_scalar_on_odd_lengths_and_unaligned_starts() {
        let mut seed = 7u64;
        let a: Vec<f32> = (0..700).map(|_| rnd(&mut seed) * 800.0).collect();
        let b: Vec<f32> = (0..700).map(|_| rnd(&mut seed) * 800.0).collect();
        let w: Vec<f32> = (0..700).map(|_| rnd(&mut seed) + 0.5).collect();
        for level in SimdLevel::supported() {
            let k = Kernels::new(level);
            assert_eq!(k.level(), level);
            for len in [0, 1, 3, 4, 5, 7, 8, 9, 15, 60, 61, 660] {
                for off in [0, 1, 3] {
                    let (x, y, ww) = (&a[off..off + len], &b[off..off + len], &w[off..off + len]);
                    let r = scalar::weighted_sq_dist(x, y, ww);
                    let v = k.weighted_sq_dist(x, y, ww);
                    // Stated epsilon: relative 1e-5 (lane-wise summation order).
                    assert!(
                        (r - v).abs() <= 1e-5 * r.abs().max(1.0),
                        "{level:?} len {len}: {r} vs {v}"
                    );
                }
            }
            for len in [0, 1, 3, 4, 5, 7, 8, 9, 15, 16, 17, 60, 64, 660] {
                let (x, y) = (&a[1..1 + len], &b[2..2 + len]);
                let r = scalar::sq_dist(x, y);
                // Stated epsilon: relative 1e-5 (lane-wise summation order).
                assert!(
                    (r - k.sq_dist(x, y)).abs() <= 1e-5 * r.max(1.0),
                    "{level:?} sq_dist {len}"
                );
            }
            {
                let pairs = [(0u32, 0u32), (64, 128), (3, 7), (600, 0), (690, 5)];
                let (mut o1, mut o2) = ([0f32; 5], [0f32; 5]);
                scalar::sq_dist_rows(&a, &b, 64, &pairs, &mut o1);
                k.sq_dist_rows(&a, &b, 64, &pairs, &mut o2);
                for (r, v) in o1[..4].iter().zip(&o2[..4]) {
                    assert!((r - v).abs() <= 1e-5 * r.max(1.0), "{level:?} sq_dist_rows");
                }
                // A row past the end of its buffer gives NaN, not a panic.
                assert!(o1[4].is_nan() && o2[4].is_nan());
            }
            for len in [0, 1, 3, 4, 5, 8, 11, 16, 77] {
                // Coarse values: ties and NaN must be handled as in scalar.
                let row: Vec<f32> = (0..len)
                    .map(|i| {
                        if i % 9 == 4 {
                            f32::NAN
                        } else {
                            (a[i] / 200.0).round()
                        }
                    })
                    .collect();
                let mut n1: Vec<f32> = (0..len).map(|i| (b[i] / 200.0).round()).collect();
                let mut n2 = n1.clone();
                let mut b1: Vec<u32> = (0..len as u32).collect();
                let mut b2 = b1.clone();
                scalar::min_plus_row(1.0, &row, &mut n1, &mut b1, 99);
                k.min_plus_row(1.0, &row, &mut n2, &mut b2, 99);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&n1), bits(&n2), "{level:?} min_plus_row {len}");
                assert_eq!(b1, b2, "{level:?} min_plus_row {len}");
            }
            for len in [0, 1, 5, 8, 13, 60, 660] {
                let r = scalar::dot(&a[..len], &b[1..1 + len]);
                let v = k.dot(&a[..len], &b[1..1 + len]);
                // Stated epsilon: 1e-5 of the sum of |products| (cancellation).
                let mag: f32 = a[..len]
                    .iter()
                    .zip(&b[1..1 + len])
                    .map(|(x, y)| (x * y).abs())
                    .sum();
                assert!((r - v).abs() <= 1e-5 * mag.max(1.0), "{level:?} dot {len}");
            }
            for rows_n in [0, 1, 3, 4, 5, 9] {
                let dim = 61;
                let rows = &b[3..3 + dim * rows_n];
                let mut o1 = [0f32; 9];
                let mut o2 = [0f32; 9];
                scalar::dots(&a[..dim], rows, &mut o1[..rows_n]);
                k.dots(&a[..dim], rows, &mut o2[..rows_n]);
                for (i, (r, v)) in o1.iter().zip(&o2).enumerate().take(rows_n) {
                    let mag: f32 = a[..dim]
                        .iter()
                        .zip(&rows[i * dim..])
                        .map(|(x, y)| (x * y).abs())
                        .sum();
                    assert!(
                        (r - v).abs() <= 1e-5 * mag.max(1.0),
                        "{level:?} dots {rows_n}"
                    );
                }
            }
            {
                let dim = 661;
                let big: Vec<f32> = (0..dim * 6).map(|_| rnd(&mut seed) * 800.0).collect();
                let rows = &big[..];
                let (a0, a1) = (&big[..dim], &big[dim + 3..2 * dim + 3]);
                let (mut o0, mut o1) = ([0f32; 6], [0f32; 6]);
                k.dots2(a0, a1, rows, &mut o0, &mut o1);
                for r in 0..6 {
                    let row = &rows[r * dim..(r + 1) * dim];
                    for (x, o) in [(a0, o0[r]), (a1, o1[r])] {
                        let want = scalar::dot(x, row);
                        let mag: f32 = x.iter().zip(row).map(|(p, q)| (p * q).abs()).sum();
                        assert!(
                            (want - o).abs() <= 1e-5 * mag.max(1.0),
                            "{level:?} dots2 row {r}"
                        );
                    }
                }
            }
            let rows = &a[1..1 + 60 * 11];
            let mut o1 = [0f32; 11];
            let mut o2 = [0f32; 11];
            scalar::scan(&b[..60], &w[..60], rows, &mut o1);
            k.scan(&b[..60], &w[..60], rows, &mut o2);
            for (r, v) in o1.iter().zip(&o2) {
                assert!((r - v).abs() <= 1e-5 * r.abs().max(1.0));
            }
        }
    }

    #[test]
    fn topk_equals_sorting_with_index_tie_break() {
        let mut seed = 99;
        for trial in 0..50 {
            let n = 1 + trial * 7;
            // Coarse values so that ties are frequent.
            let d: Vec<f32> = (0..n).map(|_| (rnd(&mut seed) * 10.0).round()).collect();
            for k in [0, 1, 5, 75] {
                let mut t = TopK::new(k);
                // Offer in a scrambled order: the result must not depend on it.
                for i in (0..n).rev() {
                    t.offer(d[i], i as u32);
                }
                let mut want: Vec<(f32, u32)> = d.iter().copied().zip(0..).collect();
                want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                want.truncate(k);
                assert_eq!(t.finish(), &want[..]);
            }
        }
    }

    #[test]
    fn dead_end_marking() {
        let pose = vec![0f32; 8 * POSE_DIM];
        let clip = [0, 0, 0, 0, 0, 1, 1, 1];
        let idx = [0, 1, 2, 3, 4, 0, 1, 2];
        let db = DbView {
            pose: &pose,
            clip: &clip,
            index_in_clip: &idx,
        };
        let ok = eligible_frames(&db, true, 2);
        assert_eq!(ok, [true, true, true, false, false, true, false, false]);
        assert!(eligible_frames(&db, false, 2).iter().all(|&b| b));
    }
}
