//! The garment transfer engine (the paper's Section 4): pose and motion
//! features, candidate search and the windowed dynamic programme that picks
//! one database frame per shopper frame.
//!
//! Entry point: [`Engine`] (owns parameters, searcher, DP scratch and rings;
//! allocates in `new` only) with [`TransferParams`]. Modules, bottom up:
//! [`features`] (pose and motion vectors), [`search`] (exact SIMD scan and
//! its per-ISA kernels, also those of the two modules after it), [`kdtree`]
//! (kiddo over a PCA projection), [`transitions`] (motion-mode transition
//! costs), [`dp`] (the window DP), [`engine`], and [`synthetic`]
//! (procedural motion for tests and benches). The engine never borrows the database: each call
//! takes a [`DbView`].

pub mod dp;
pub mod engine;
pub mod features;
pub mod kdtree;
pub mod params;
pub mod pca;
pub mod search;
pub mod synthetic;
pub mod transitions;

pub use engine::{Decision, Engine, TransferError};
pub use features::{MOTION_DIM, POSE_DIM, pose_vector};
pub use params::{FeatureMode, JointWeights, SearchMethod, TransferParams};
pub use search::SimdLevel;

/// A read-only view of the database the engine searches: per-frame pose
/// vectors (unweighted, millimetres, relative to HipCenter; see
/// [`features`]) and clip structure. Borrowed from memory or from a
/// memory-mapped garment file.
#[derive(Clone, Copy, Debug)]
pub struct DbView<'a> {
    /// `frames * POSE_DIM` values, frame-major.
    pub pose: &'a [f32],
    /// Clip id per frame.
    pub clip: &'a [u32],
    /// Index of each frame within its clip (0 at the clip's first frame).
    pub index_in_clip: &'a [u32],
}

impl DbView<'_> {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.clip.len()
    }

    /// True for an empty database.
    pub fn is_empty(&self) -> bool {
        self.clip.is_empty()
    }

    /// The pose vector of frame `i`.
    pub fn pose_of(&self, i: usize) -> &[f32] {
        &self.pose[i * POSE_DIM..(i + 1) * POSE_DIM]
    }
}
