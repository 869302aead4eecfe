//! The flow kernels compiled for the baseline target (the reference).

use super::kernels::{self, LevelSettings};
use super::{FlowParams, Level};

/// One pyramid level: patch search, densification, the box filter,
/// refinement.
pub fn run_level(lv: &mut Level, p: &FlowParams, s: &LevelSettings) {
    kernels::search_level(lv, s);
    kernels::densify_level(lv);
    if s.smoothing > 0 {
        kernels::smooth_level(lv, s.smoothing as usize);
    }
    if p.variational.outer > 0 {
        kernels::refine_level(lv, &p.variational);
    }
}
