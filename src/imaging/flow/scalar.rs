//! The flow kernels compiled for the baseline target (the reference).

use super::{FlowParams, Level, kernels};

/// One pyramid level: patch search, densification, on the finest level
/// the box filter, refinement.
pub fn run_level(lv: &mut Level, p: &FlowParams, finest: bool) {
    kernels::search_level(lv, p.iterations, p.min_step, p.step_fraction);
    kernels::densify_level(lv);
    if finest && p.smoothing > 0 {
        kernels::smooth_level(lv, p.smoothing as usize);
    }
    if p.variational.outer > 0 {
        kernels::refine_level(lv, &p.variational);
    }
}
