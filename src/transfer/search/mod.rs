//! Exact candidate search: the N database frames nearest to the query by
//! weighted squared distance, for pose (60-D) and motion (660-D) queries.
//!
//! Owns the distance kernels (one file per instruction set: [`scalar`] is
//! the reference and always compiled, `sse41.rs` and `avx2.rs` on x86_64),
//! chosen by a [`SimdLevel`] value that the searcher holds: detected at run
//! time, and forceable downwards by tests, benches and the configuration.
//! The same files hold the kernels of the motion transitions
//! ([`Kernels::weighted_sq_dist_rows`]) and of the DP ([`Kernels::min_plus_cols`]).
//!
//! Motion distances use the ring of DESIGN.md section 2: the motion distance
//! is a sum of per-pose distances, `D_t(j) = sum_k d_{t-k}(src(j, k))` with
//! `src(j, k) = j - min(k, index_in_clip(j))`, so the searcher keeps the
//! per-pose distance arrays of the last 11 query frames (one 60-D scan per
//! frame) and adds 11 shifted arrays, in one pass over L1-sized blocks.
//! Clip starts and the stream's start are clamped exactly as in
//! [`super::features`], so the result is the explicit 660-D distance (up to
//! float summation order; bit for bit at the scalar level).
//!
//! Lower-bound store (from [`COMPACT_MIN_FRAMES`] frames, or forced with
//! [`ExactSearch::with_store`]): a large database would be streamed from
//! memory once per query (100k frames are 24 MB of `f32`), so the scan
//! reads instead each frame's weighted pose projected onto the 16 leading
//! principal axes of the database's weighted poses ([`BOUND_STRIDE`]
//! orthonormal axes, fitted at construction), taken relative to each
//! coordinate's mid-range and rounded to `i16` within [`COMPACT_MAX`]
//! (32 bytes a frame, 3.2 MB at 100k). A projection onto orthonormal axes
//! never lengthens a vector, so these distances are lower bounds of the
//! exact weighted distances (pose or motion: a sum of pose distances is
//! bounded by the sum of their bounds). They are integers, summed exactly,
//! so the motion sums slide along the diagonals exactly (three arrays read
//! per query, not eleven). Rounding moves every frame by at most `E` in
//! the projected space (the largest rounding error of any frame, measured
//! when the store is made; the query's own rounding is added per window
//! frame). Selection: the N frames of smallest bound are scored exactly;
//! the largest of those exact distances, `u`, is at least the true N-th
//! smallest; every frame whose bound is within `sqrt(u) + 2E` is scored
//! exactly with `f32` distances from the database, every other one is
//! skipped (it cannot be in the top N). The result is the exact top N,
//! ties included, identical to a naive scan of the exact distances
//! ([`ExactSearch::rescored`] tells how many frames were scored).
//!
//! Top-N selection is [`TopK`], a bounded max-heap with ties broken by the
//! lower frame index; the scan offers only items not above its current
//! worst ([`TopK::bound`]), which never drops an item it would take.
//! Everything allocates in `new`; `push_query`, `top_n` and `sq_distance`
//! allocate nothing and never panic on odd lengths (kernels work on the
//! common length of their inputs). A [`Kernels`] value never holds a level
//! the CPU lacks: that is the whole safety argument of the SIMD calls.

#[cfg(target_arch = "x86_64")]
mod avx2;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
mod sse41;

use super::DbView;
use super::features::{MOTION_FRAMES, POSE_DIM, motion_source_frame};
use super::params::FeatureMode;

pub use crate::simd::SimdLevel;
pub use scalar::{BOUND_STRIDE, COMPACT_MAX, COMPACT_STRIDE};

/// The distance kernels of one [`SimdLevel`]; a level the CPU lacks is never
/// stored (construction clamps it), which is what makes the calls sound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernels {
    level: SimdLevel,
}

/// Calls the kernel `$f` of the module for `$level` (`scalar`, `sse41` or
/// `avx2`); only for a level held by a [`Kernels`].
macro_rules! dispatch {
    ($level:expr, $f:ident($($arg:expr),*)) => {
        match $level {
            SimdLevel::Scalar => scalar::$f($($arg),*),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Sse41 => unsafe { sse41::$f($($arg),*) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Kernels::new` only stores levels the CPU supports.
            SimdLevel::Avx2 => unsafe { avx2::$f($($arg),*) },
            #[cfg(not(target_arch = "x86_64"))]
            _ => scalar::$f($($arg),*),
        }
    };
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
        dispatch!(self.level, weighted_sq_dist(a, b, w))
    }

    /// Distance of `q` to each `q.len()`-value row of `rows`, into `out`.
    pub fn scan(&self, q: &[f32], w: &[f32], rows: &[f32], out: &mut [f32]) {
        dispatch!(self.level, scan(q, w, rows, out))
    }

    /// One frame of the DP's min-plus sweep (see [`scalar::min_plus_cols`]).
    #[inline]
    pub fn min_plus_cols(
        &self,
        cost: &[f32],
        table: &[f32],
        stride: usize,
        next: &mut [f32],
        back: &mut [u32],
    ) {
        dispatch!(self.level, min_plus_cols(cost, table, stride, next, back))
    }

    /// Weighted squared distances of row pairs of one buffer (see
    /// [`scalar::weighted_sq_dist_rows`]).
    pub fn weighted_sq_dist_rows(
        &self,
        rows: &[f32],
        dim: usize,
        w: &[f32],
        pairs: &[(u32, u32)],
        out: &mut [f32],
    ) {
        dispatch!(self.level, weighted_sq_dist_rows(rows, dim, w, pairs, out))
    }

    /// Compact-store scan (see [`scalar::scan_i16`]).
    pub fn scan_i16(&self, q: &[i16; COMPACT_STRIDE], rows: &[i16], out: &mut [u32]) {
        dispatch!(self.level, scan_i16(q, rows, out))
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
    /// The query of each ring slot (exact distances on demand).
    queries: Vec<[f32; POSE_DIM]>,
    /// Per ring slot: the compact query's rounding error (mm).
    query_err: Vec<f32>,
    /// The compact store, when in use (the ring then holds bounded
    /// approximations and the top N are re-ranked exactly).
    compact: Option<Box<Compact>>,
    exact_topk: TopK,
    /// Frames scored exactly by the last `top_n` (lower-bound store).
    rescored: usize,
}

/// Database sizes from which [`ExactSearch::new`] scans the compact `i16`
/// store (measured on this project's benches: at 5k frames it already
/// takes the motion step from 295 to 281 us and the pose search from 88
/// to 65 us; smaller databases keep the `f32` rows, not measured below).
pub const COMPACT_MIN_FRAMES: usize = 4_096;

/// The lower-bound store: every database pose in the weighted space
/// (`sqrt(w)` per coordinate) projected onto [`BOUND_STRIDE`] orthonormal
/// axes (the leading principal axes of the database's weighted poses),
/// scaled and rounded to `i16` within [`COMPACT_MAX`]. A projection onto
/// orthonormal axes never lengthens a vector, so the integer distances are
/// lower bounds of the exact ones (up to the rounding bound `pose_err`),
/// computed on 16 values a frame instead of 60.
#[derive(Clone, Debug)]
struct Compact {
    rows: Vec<i16>,
    /// The projection with `sqrt(w)` folded in: row `d` maps a pose
    /// vector to coordinate `d` (mm).
    axes: [[f64; POSE_DIM]; BOUND_STRIDE],
    /// Per coordinate the middle of its range, in the store's units
    /// (subtracted from rows and queries alike).
    center: [f64; BOUND_STRIDE],
    scale: f32,
    /// Bound on `|sqrt(d~) - sqrt(d)|` of one projected pose distance from
    /// the rows' rounding (mm): the largest rounding error of any frame.
    pose_err: f32,
    /// Integer pose bounds of the last queries: [`COMPACT_SLOTS`]
    /// arrays of one value per frame in motion mode (slot `query % 12`),
    /// one in pose mode.
    ring: Vec<u32>,
    /// Motion mode: per frame `j` the unclamped diagonal sum
    /// `D(j) = sum_(k <= min(10, j)) d_(t-k)(j - k)` of the newest query
    /// (valid from the 11th query after a reset on), exact in integers, so
    /// that the next query's sums are `D(j - 1) + d_t(j) - d_(t-11)(j - 11)`:
    /// three arrays read per query instead of eleven.
    run: Vec<i64>,
}

/// Compact-store ring slots in motion mode: the 11 window frames and the
/// one that leaves the window.
const COMPACT_SLOTS: usize = MOTION_FRAMES + 1;

/// Frames the principal axes of the lower-bound store are fitted on (an
/// even subsample of larger databases; any orthonormal axes give a valid
/// bound, the fit only makes it tight).
const AXES_FIT_FRAMES: usize = 20_000;

/// Orthonormal axes of the weighted poses (`sqrt(w)` folded in): the
/// leading principal axes, re-orthonormalized in `f64`.
fn bound_axes(db: &DbView<'_>, sw: &[f32; POSE_DIM]) -> [[f64; POSE_DIM]; BOUND_STRIDE] {
    let n = db.len();
    let step = n.div_ceil(AXES_FIT_FRAMES).max(1);
    let mut data = Vec::with_capacity(n / step * POSE_DIM + POSE_DIM);
    for j in (0..n).step_by(step) {
        let p = db.pose_of(j);
        if p.len() == POSE_DIM && p.iter().all(|v| v.is_finite()) {
            data.extend(p.iter().zip(sw).map(|(&x, &s)| x * s));
        }
    }
    let mut axes = [[0f64; POSE_DIM]; BOUND_STRIDE];
    if data.is_empty() {
        return axes;
    }
    let pca = super::pca::Pca::fit(&data, POSE_DIM, BOUND_STRIDE);
    let mut ortho: Vec<[f64; POSE_DIM]> = Vec::with_capacity(BOUND_STRIDE);
    for row in pca.basis.chunks_exact(POSE_DIM) {
        let mut v = [0f64; POSE_DIM];
        for (o, &x) in v.iter_mut().zip(row) {
            *o = x as f64;
        }
        // Gram-Schmidt, twice, against the axes kept so far.
        for _ in 0..2 {
            for u in &ortho {
                let dot: f64 = v.iter().zip(u).map(|(a, b)| a * b).sum();
                for (a, b) in v.iter_mut().zip(u) {
                    *a -= dot * b;
                }
            }
        }
        let norm = v.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > 0.5 && norm.is_finite() {
            for a in &mut v {
                *a /= norm;
            }
            ortho.push(v);
        }
    }
    for (o, u) in axes.iter_mut().zip(&ortho) {
        for ((a, &b), &s) in o.iter_mut().zip(u).zip(sw) {
            *a = b * s as f64;
        }
    }
    axes
}

fn project(axes: &[[f64; POSE_DIM]; BOUND_STRIDE], p: &[f32], out: &mut [f64; BOUND_STRIDE]) {
    for (o, a) in out.iter_mut().zip(axes) {
        *o = a.iter().zip(p).map(|(&a, &x)| a * x as f64).sum();
    }
}

impl Compact {
    fn new(db: &DbView<'_>, weights: &[f32; POSE_DIM], mode: FeatureMode) -> Compact {
        let mut sw = [0f32; POSE_DIM];
        for (o, &w) in sw.iter_mut().zip(weights) {
            *o = w.max(0.0).sqrt();
        }
        let axes = bound_axes(db, &sw);
        let n = db.len();
        // Per coordinate the range of the projections; values are stored
        // relative to the range's middle (distances do not change), so the
        // common scale fills [-COMPACT_MAX, COMPACT_MAX] with the widest
        // half-range.
        let mut z = vec![[0f64; BOUND_STRIDE]; n];
        let (mut lo, mut hi) = (
            [f64::INFINITY; BOUND_STRIDE],
            [f64::NEG_INFINITY; BOUND_STRIDE],
        );
        for (j, zj) in z.iter_mut().enumerate() {
            project(&axes, db.pose_of(j), zj);
            for d in 0..BOUND_STRIDE {
                if zj[d].is_finite() {
                    lo[d] = lo[d].min(zj[d]);
                    hi[d] = hi[d].max(zj[d]);
                }
            }
        }
        let mut half = 0f64;
        let mut mid = [0f64; BOUND_STRIDE];
        for d in 0..BOUND_STRIDE {
            if lo[d] <= hi[d] {
                half = half.max((hi[d] - lo[d]) * 0.5);
                mid[d] = (lo[d] + hi[d]) * 0.5;
            }
        }
        let top = COMPACT_MAX as f64;
        // A little below the full range, for the rounding of the scaled
        // middle.
        let scale = if half > 0.0 {
            (top * 0.999 / half) as f32
        } else {
            1.0
        };
        let mut center = [0f64; BOUND_STRIDE];
        for (c, &m) in center.iter_mut().zip(&mid) {
            *c = m * scale as f64;
        }
        let mut rows = vec![0i16; n * BOUND_STRIDE];
        let mut worst = 0f64;
        for (j, zj) in z.iter().enumerate() {
            let mut e = 0f64;
            for d in 0..BOUND_STRIDE {
                let exact = zj[d] * scale as f64 - center[d];
                let v = exact.round().clamp(-top, top);
                // A NaN coordinate is 0 here and makes the bound infinite
                // (every frame is then re-ranked exactly).
                let v = if v.is_nan() { 0.0 } else { v };
                rows[j * BOUND_STRIDE + d] = v as i16;
                let err = (exact - v) / scale as f64;
                e += err * err;
            }
            worst = worst.max(if e.is_nan() { f64::INFINITY } else { e });
        }
        let (slots, run) = match mode {
            FeatureMode::Pose => (1, 0),
            FeatureMode::Motion => (COMPACT_SLOTS, n),
        };
        Compact {
            rows,
            axes,
            center,
            scale,
            pose_err: (worst.sqrt() * 1.001) as f32,
            ring: vec![0; slots * n],
            run: vec![0; run],
        }
    }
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
        let compact = db.len() >= COMPACT_MIN_FRAMES;
        ExactSearch::with_store(db, mode, weights, eligible, n, level, compact)
    }

    /// As [`ExactSearch::new`], with the compact store forced on or off.
    pub fn with_store(
        db: &DbView<'_>,
        mode: FeatureMode,
        weights: [f32; POSE_DIM],
        eligible: Vec<bool>,
        n: usize,
        level: SimdLevel,
        compact: bool,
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
            // The compact store keeps its own integer ring and always
            // fills `sums`.
            ring: if compact {
                Vec::new()
            } else {
                vec![0.0; slots * len]
            },
            sums: if mode == FeatureMode::Motion || compact {
                vec![0.0; len]
            } else {
                Vec::new()
            },
            clip_heads,
            frames_len: len,
            t: 0,
            topk: TopK::new(n),
            queries: vec![[0.0; POSE_DIM]; slots],
            query_err: vec![0.0; slots],
            compact: compact.then(|| Box::new(Compact::new(db, &weights, mode))),
            exact_topk: TopK::new(n),
            rescored: 0,
        }
    }

    /// Frames whose exact distance the last [`ExactSearch::top_n`]
    /// computed after the lower bounds (0 without the compact store).
    pub fn rescored(&self) -> usize {
        self.rescored
    }

    /// True when the compact store is scanned.
    pub fn is_compact(&self) -> bool {
        self.compact.is_some()
    }

    /// The lower-bound store's query: projected and rounded like the rows;
    /// its own rounding (and any clamping, for a pose beyond the
    /// database's range) goes into the re-ranking bound of its slot.
    fn compact_query(&mut self, q: &[f32; POSE_DIM], slot: usize) -> [i16; BOUND_STRIDE] {
        let mut qs = [0i16; BOUND_STRIDE];
        let Some(c) = &self.compact else {
            return qs;
        };
        let mut z = [0f64; BOUND_STRIDE];
        project(&c.axes, q, &mut z);
        let top = COMPACT_MAX as f64;
        let mut e = 0f64;
        for ((o, &v), &m) in qs.iter_mut().zip(&z).zip(&c.center) {
            let exact = v * c.scale as f64 - m;
            let r = exact.round().clamp(-top, top);
            let r = if r.is_nan() { 0.0 } else { r };
            *o = r as i16;
            e += (exact - r) * (exact - r);
        }
        let e = (e.sqrt() / c.scale as f64) as f32;
        self.query_err[slot] = if e.is_nan() { f32::INFINITY } else { e };
        qs
    }

    /// The compact store's distances of the newest query (`self.t` queries
    /// pushed) into `sums`, in the store's units (mm^2 * scale^2).
    fn push_compact(&mut self, db: &DbView<'_>, qs: &[i16; BOUND_STRIDE], n: usize) {
        const S: usize = BOUND_STRIDE;
        let len = self.frames_len;
        let Some(c) = self.compact.as_deref_mut() else {
            return;
        };
        if self.mode == FeatureMode::Pose {
            scalar::scan_i16_bound(qs, &c.rows[..n * S], &mut c.ring[..n]);
            for (o, &d) in self.sums[..n].iter_mut().zip(&c.ring[..n]) {
                *o = d as f32;
            }
            return;
        }
        let count = self.t;
        // Slot of the query `k` back (clamped at the first after a reset).
        let back =
            |k: usize| ((count - 1 - (k as u64).min(count - 1)) % COMPACT_SLOTS as u64) as usize;
        let cur = back(0) * len;
        const BLOCK: usize = 1024;
        if count > MOTION_FRAMES as u64 {
            // The window before was complete: slide every diagonal sum.
            let old = back(MOTION_FRAMES) * len;
            let mut carry = 0i64;
            for s in (0..n).step_by(BLOCK) {
                let e = (s + BLOCK).min(n);
                scalar::scan_i16_bound(qs, &c.rows[s * S..e * S], &mut c.ring[cur + s..cur + e]);
                for j in s..e {
                    let drop = if j >= MOTION_FRAMES {
                        c.ring[old + j - MOTION_FRAMES] as i64
                    } else {
                        0
                    };
                    let v = carry + c.ring[cur + j] as i64 - drop;
                    carry = c.run[j];
                    c.run[j] = v;
                    self.sums[j] = v as f32;
                }
            }
        } else {
            // The first 11 queries: summed in full (clamped to the first
            // query, as the explicit definition); the 11th leaves `run`
            // complete for the sliding sums.
            scalar::scan_i16_bound(qs, &c.rows[..n * S], &mut c.ring[cur..cur + n]);
            for s in (0..n).step_by(BLOCK) {
                let e = (s + BLOCK).min(n);
                for (o, &d) in c.run[s..e].iter_mut().zip(&c.ring[cur + s..cur + e]) {
                    *o = d as i64;
                }
                for k in 1..MOTION_FRAMES {
                    let from = s.max(k);
                    if from >= e {
                        continue;
                    }
                    let b = back(k) * len;
                    let src = &c.ring[b + from - k..b + e - k];
                    for (o, &d) in c.run[from..e].iter_mut().zip(src) {
                        *o += d as i64;
                    }
                }
                for (o, &v) in self.sums[s..e].iter_mut().zip(&c.run[s..e]) {
                    *o = v as f32;
                }
            }
        }
        // Frames whose window reaches their clip's start: the diagonal
        // sums cross the clip boundary, so sum them exactly.
        for &j in &self.clip_heads {
            let j = j as usize;
            if j >= n {
                continue;
            }
            let idx = db.index_in_clip[j];
            let mut acc = 0i64;
            for k in 0..MOTION_FRAMES {
                acc += c.ring[back(k) * len + motion_source_frame(j, idx, k)] as i64;
            }
            self.sums[j] = acc as f32;
        }
    }

    /// The exact squared distance of frame `j` to the current query,
    /// summed as the explicit definition (window order).
    fn exact_sq(&self, db: &DbView<'_>, j: usize) -> f32 {
        match self.mode {
            FeatureMode::Pose => {
                self.kernels
                    .weighted_sq_dist(&self.queries[0], db.pose_of(j), &self.weights)
            }
            FeatureMode::Motion => {
                let idx = db.index_in_clip[j];
                let mut acc = 0f32;
                for k in 0..MOTION_FRAMES {
                    let q = &self.queries[self.slot_back(k)];
                    let src = db.pose_of(motion_source_frame(j, idx, k));
                    acc += self.kernels.weighted_sq_dist(q, src, &self.weights);
                }
                acc
            }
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
        let len = self.frames_len;
        let slot = match self.mode {
            FeatureMode::Pose => 0,
            FeatureMode::Motion => (self.t % MOTION_FRAMES as u64) as usize,
        };
        self.queries[slot] = *q;
        self.t += 1;
        if self.compact.is_some() {
            let qs = self.compact_query(q, slot);
            self.push_compact(db, &qs, n);
            return;
        }
        let out = &mut self.ring[slot * len..slot * len + n];
        self.kernels.scan(q, &self.weights, db.pose, out);
        if self.mode == FeatureMode::Motion {
            self.sum_motion(db, n);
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
    /// query to frame `j` (exact, also with the compact store); needs a
    /// pushed query and `j` below the database length.
    #[inline]
    pub fn sq_distance(&self, db: &DbView<'_>, j: usize) -> f32 {
        if self.compact.is_some() {
            return self.exact_sq(db, j);
        }
        match self.mode {
            FeatureMode::Pose => self.ring[j],
            FeatureMode::Motion => self.sums[j],
        }
    }

    /// The up-to-`n` nearest eligible frames to the current query, best
    /// first, into `out` (cleared first).
    pub fn top_n(&mut self, db: &DbView<'_>, out: &mut CandidateSet) {
        self.topk.clear();
        let dist = match (self.mode, &self.compact) {
            (FeatureMode::Pose, None) => &self.ring[..self.frames_len],
            _ => &self.sums[..],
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
        let Some(c) = &self.compact else {
            for &(d, j) in self.topk.finish() {
                out.push(j, d);
            }
            return;
        };
        // Lower-bound store: `dist` holds bounds (in the store's units,
        // `scale^2` per mm^2) and `topk` the N frames of smallest bound.
        // The N-th smallest exact distance is at most the largest exact
        // distance `u` of those N frames. With `E` the bound on what the
        // rounding of rows and queries changes in a (pose or motion)
        // bound, every true top-N frame j has sqrt(bound~(j)) <=
        // sqrt(bound(j)) + E <= sqrt(exact(j)) + E <= sqrt(u) + E (the
        // projection never lengthens): re-rank exactly everything within
        // sqrt(u) + 2E, skip the rest.
        let e = self
            .query_err
            .iter()
            .map(|&q| (c.pose_err + q) * (c.pose_err + q))
            .sum::<f32>()
            .sqrt();
        let scale = c.scale;
        let full = bound.is_finite();
        let mut u = 0f32;
        for i in 0..self.topk.heap.len() {
            let j = self.topk.heap[i].1 as usize;
            u = u.max(self.exact_sq(db, j));
        }
        let limit = if full && u.is_finite() && e.is_finite() {
            let r = u.max(0.0).sqrt() + 2.0 * e;
            (r * r * (1.0 + 1e-4) + 1e-3) * scale * scale
        } else {
            f32::INFINITY
        };
        let mut rescored = 0;
        let mut exact = std::mem::replace(&mut self.exact_topk, TopK::new(0));
        exact.clear();
        for (j, (&d, &ok)) in dist.iter().zip(&self.eligible).enumerate() {
            if ok && d.partial_cmp(&limit) != Some(std::cmp::Ordering::Greater) {
                exact.offer(self.exact_sq(db, j), j as u32);
                rescored += 1;
            }
        }
        for &(d, j) in exact.finish() {
            out.push(j, d);
        }
        self.exact_topk = exact;
        self.rescored = rescored;
    }
}

#[cfg(test)]
mod tests;
