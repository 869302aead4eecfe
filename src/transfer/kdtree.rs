//! Approximate candidate search for large databases: kiddo kd-trees over a
//! low-dimensional PCA projection, over-fetch, then exact re-ranking by the
//! same weighted distance as [`super::search`].
//!
//! kiddo 5.3's k-nearest queries (`nearest_n`, `nearest_n_within`,
//! `best_n_within`, `within_unsorted_iter`) all build a fresh `Vec`,
//! `BinaryHeap` or generator stack per call; only `nearest_one` allocates
//! nothing. So the frames are dealt round-robin into `P = kd_over_fetch * N`
//! shards, each an `ImmutableKdTree` (which, unlike the mutable tree, takes
//! any number of equal points), and a query asks every shard for its
//! nearest frame: `P` fetched frames, re-ranked exactly into the top N.
//! Consecutive frames of a clip (the usual top-N members) land in different
//! shards, which is what keeps recall high; recall@N against the exact
//! search is measured in the benches and tests.
//!
//! Projection: the PCA is of the weighted pose vectors (`sqrt(w) * x`, see
//! [`fit_pca`]); it may come from the garment file. Pose mode uses its first
//! `K` axes. Motion mode concatenates `K/2` axes of frame t with `K/4` axes
//! of frames t-5 and t-10 (clamped as in [`super::features`]), a
//! `K`-dimensional sketch of the 660-D motion vector; re-ranking uses the
//! full 660-D distance.
//!
//! Everything is built in `new`; queries allocate nothing.

use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;

use super::DbView;
use super::features::{MOTION_FRAMES, MotionHistory, POSE_DIM, motion_source_frame};
use super::params::FeatureMode;
use super::pca::Pca;
use super::search::{CandidateSet, Kernels, SimdLevel, TopK};

/// Leaf bucket size of the trees (kiddo's usual default).
const BUCKET: usize = 32;

/// Most frames used to fit a PCA (a regular subsample beyond that).
const PCA_FIT_FRAMES: usize = 20_000;

/// Fits the PCA the kd-tree search expects: over the pose vectors scaled by
/// the square roots of the per-coordinate `weights`, keeping `dim_out` axes.
pub fn fit_pca(db: &DbView<'_>, weights: &[f32; POSE_DIM], dim_out: usize) -> Pca {
    let n = db.len();
    let stride = n.div_ceil(PCA_FIT_FRAMES).max(1);
    let sw: Vec<f32> = weights.iter().map(|w| w.sqrt()).collect();
    let mut data = Vec::with_capacity(n.div_ceil(stride) * POSE_DIM);
    for j in (0..n).step_by(stride) {
        data.extend(db.pose_of(j).iter().zip(&sw).map(|(x, s)| x * s));
    }
    Pca::fit(&data, POSE_DIM, dim_out.clamp(1, POSE_DIM))
}

/// Axes of the PCA a `K`-dimensional tree needs in `mode`.
pub fn axes_needed(k: usize, mode: FeatureMode) -> usize {
    match mode {
        FeatureMode::Pose => k,
        FeatureMode::Motion => k / 2,
    }
}

/// Why a kd-tree search could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KdError {
    #[error(
        "PCA maps {dim_in} -> {dim_out} dimensions; the kd-tree needs {POSE_DIM} -> at least {need}"
    )]
    PcaShape {
        dim_in: usize,
        dim_out: usize,
        need: usize,
    },
    #[error("no database frame is eligible for the kd-tree")]
    NoFrames,
}

struct Shard<const K: usize> {
    tree: ImmutableKdTree<f32, u32, K, BUCKET>,
    frames: Vec<u32>,
}

/// The kd-tree searcher at dimension `K`.
pub struct KdSearch<const K: usize> {
    kernels: Kernels,
    mode: FeatureMode,
    weights: [f32; POSE_DIM],
    sqrt_w: [f32; POSE_DIM],
    pca: Pca,
    shards: Vec<Shard<K>>,
    history: MotionHistory,
    /// Exact distance of each fetched frame, re-ranked.
    topk: TopK,
    scaled: [f32; POSE_DIM],
    proj: Vec<f32>,
}

impl<const K: usize> std::fmt::Debug for KdSearch<K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KdSearch")
            .field("dim", &K)
            .field("mode", &self.mode)
            .field("shards", &self.shards.len())
            .field("level", &self.kernels.level())
            .finish()
    }
}

impl<const K: usize> KdSearch<K> {
    /// Builds `over_fetch * n` shards (at most one per eligible frame) over
    /// the eligible frames of `db`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        db: &DbView<'_>,
        mode: FeatureMode,
        weights: [f32; POSE_DIM],
        eligible: &[bool],
        n: usize,
        over_fetch: usize,
        pca: Pca,
        level: SimdLevel,
    ) -> Result<KdSearch<K>, KdError> {
        let need = axes_needed(K, mode);
        if pca.dim_in != POSE_DIM || pca.dim_out < need {
            return Err(KdError::PcaShape {
                dim_in: pca.dim_in,
                dim_out: pca.dim_out,
                need,
            });
        }
        let mut sqrt_w = [0f32; POSE_DIM];
        for (s, w) in sqrt_w.iter_mut().zip(&weights) {
            *s = w.sqrt();
        }
        let mut me = KdSearch {
            kernels: Kernels::new(level),
            mode,
            weights,
            sqrt_w,
            pca,
            shards: Vec::new(),
            history: MotionHistory::default(),
            topk: TopK::new(n),
            scaled: [0.0; POSE_DIM],
            proj: Vec::new(),
        };
        me.proj = vec![0.0; me.pca.dim_out];
        // Projection of every frame (first `need` axes).
        let len = db.len();
        let mut projected = vec![0f32; len * need];
        for j in 0..len {
            me.project_pose(db.pose_of(j));
            projected[j * need..(j + 1) * need].copy_from_slice(&me.proj[..need]);
        }
        let eligible_frames: Vec<u32> = (0..len as u32)
            .filter(|&j| eligible.get(j as usize).copied().unwrap_or(false))
            .collect();
        if eligible_frames.is_empty() {
            return Err(KdError::NoFrames);
        }
        let p = (over_fetch.max(1) * n.max(1)).min(eligible_frames.len());
        let mut points: Vec<Vec<[f32; K]>> = vec![Vec::new(); p];
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); p];
        for (m, &j) in eligible_frames.iter().enumerate() {
            let pt = me.point_of_frame(db, j as usize, &projected, need);
            points[m % p].push(pt);
            members[m % p].push(j);
        }
        me.shards = points
            .iter()
            .zip(members)
            .map(|(pts, frames)| Shard {
                tree: ImmutableKdTree::new_from_slice(pts),
                frames,
            })
            .collect();
        Ok(me)
    }

    fn project_pose(&mut self, x: &[f32]) {
        for ((s, &v), &w) in self.scaled.iter_mut().zip(x).zip(&self.sqrt_w) {
            *s = if v.is_finite() { v * w } else { 0.0 };
        }
        self.pca.project(&self.scaled, &mut self.proj);
    }

    fn point_of_frame(
        &self,
        db: &DbView<'_>,
        j: usize,
        projected: &[f32],
        need: usize,
    ) -> [f32; K] {
        let mut pt = [0f32; K];
        let row = |f: usize| &projected[f * need..(f + 1) * need];
        match self.mode {
            FeatureMode::Pose => pt.copy_from_slice(&row(j)[..K]),
            FeatureMode::Motion => {
                let idx = db.index_in_clip[j];
                let (h, q) = (K / 2, K / 4);
                pt[..h].copy_from_slice(&row(j)[..h]);
                pt[h..h + q].copy_from_slice(&row(motion_source_frame(j, idx, 5))[..q]);
                pt[h + q..].copy_from_slice(&row(motion_source_frame(j, idx, 10))[..K - h - q]);
            }
        }
        pt
    }

    /// The kernel level in use.
    pub fn level(&self) -> SimdLevel {
        self.kernels.level()
    }

    /// Forces a kernel level (clamped to what the CPU supports).
    pub fn set_level(&mut self, level: SimdLevel) {
        self.kernels = Kernels::new(level);
    }

    /// Forgets the query history.
    pub fn reset(&mut self) {
        self.history.reset();
    }

    /// Takes the newest query pose vector.
    pub fn push_query(&mut self, q: &[f32; POSE_DIM]) {
        self.history.push(q);
    }

    /// Exact squared weighted distance (pose or motion) of the current query
    /// to frame `j`.
    pub fn sq_distance(&self, db: &DbView<'_>, j: usize) -> f32 {
        match self.mode {
            FeatureMode::Pose => {
                self.kernels
                    .weighted_sq_dist(self.history.back(0), db.pose_of(j), &self.weights)
            }
            FeatureMode::Motion => {
                let idx = db.index_in_clip[j];
                let mut acc = 0f32;
                for k in 0..MOTION_FRAMES {
                    acc += self.kernels.weighted_sq_dist(
                        self.history.back(k),
                        db.pose_of(motion_source_frame(j, idx, k)),
                        &self.weights,
                    );
                }
                acc
            }
        }
    }

    /// Fetches one frame per shard and keeps the `n` best by exact distance.
    pub fn top_n(&mut self, db: &DbView<'_>, out: &mut CandidateSet) {
        let mut query = [0f32; K];
        match self.mode {
            FeatureMode::Pose => {
                let q = *self.history.back(0);
                self.project_pose(&q);
                query.copy_from_slice(&self.proj[..K]);
            }
            FeatureMode::Motion => {
                let (h, qn) = (K / 2, K / 4);
                let q0 = *self.history.back(0);
                self.project_pose(&q0);
                query[..h].copy_from_slice(&self.proj[..h]);
                let q5 = *self.history.back(5);
                self.project_pose(&q5);
                query[h..h + qn].copy_from_slice(&self.proj[..qn]);
                let q10 = *self.history.back(10);
                self.project_pose(&q10);
                query[h + qn..].copy_from_slice(&self.proj[..K - h - qn]);
            }
        }
        self.topk.clear();
        for s in 0..self.shards.len() {
            let shard = &self.shards[s];
            let hit = shard.tree.nearest_one::<SquaredEuclidean>(&query);
            let Some(&frame) = shard.frames.get(hit.item as usize) else {
                continue;
            };
            let d = self.sq_distance(db, frame as usize);
            self.topk.offer(d, frame);
        }
        out.clear();
        for &(d, j) in self.topk.finish() {
            out.push(j, d);
        }
    }
}

/// A kd-tree searcher of one of the supported dimensions (8, 12, 16).
#[derive(Debug)]
pub enum KdSearcher {
    D8(KdSearch<8>),
    D12(KdSearch<12>),
    D16(KdSearch<16>),
}

macro_rules! each {
    ($self:expr, $s:ident => $e:expr) => {
        match $self {
            KdSearcher::D8($s) => $e,
            KdSearcher::D12($s) => $e,
            KdSearcher::D16($s) => $e,
        }
    };
}

impl KdSearcher {
    /// Builds the searcher of dimension `dim` (8, 12 or 16; others become 12).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        dim: usize,
        db: &DbView<'_>,
        mode: FeatureMode,
        weights: [f32; POSE_DIM],
        eligible: &[bool],
        n: usize,
        over_fetch: usize,
        pca: Pca,
        level: SimdLevel,
    ) -> Result<KdSearcher, KdError> {
        Ok(match dim {
            8 => KdSearcher::D8(KdSearch::new(
                db, mode, weights, eligible, n, over_fetch, pca, level,
            )?),
            16 => KdSearcher::D16(KdSearch::new(
                db, mode, weights, eligible, n, over_fetch, pca, level,
            )?),
            _ => KdSearcher::D12(KdSearch::new(
                db, mode, weights, eligible, n, over_fetch, pca, level,
            )?),
        })
    }

    /// The kernel level in use.
    pub fn level(&self) -> SimdLevel {
        each!(self, s => s.level())
    }

    /// Forces a kernel level.
    pub fn set_level(&mut self, level: SimdLevel) {
        each!(self, s => s.set_level(level))
    }

    /// Forgets the query history.
    pub fn reset(&mut self) {
        each!(self, s => s.reset())
    }

    /// Takes the newest query pose vector.
    pub fn push_query(&mut self, q: &[f32; POSE_DIM]) {
        each!(self, s => s.push_query(q))
    }

    /// Exact squared distance of the current query to frame `j`.
    pub fn sq_distance(&self, db: &DbView<'_>, j: usize) -> f32 {
        each!(self, s => s.sq_distance(db, j))
    }

    /// The `n` best fetched frames, exactly re-ranked.
    pub fn top_n(&mut self, db: &DbView<'_>, out: &mut CandidateSet) {
        each!(self, s => s.top_n(db, out))
    }
}
