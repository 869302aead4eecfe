//! The flow kernels compiled with SSE4.1 enabled.

use super::{FlowParams, Level, kernels};

/// One pyramid level (see `scalar::run_level`).
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn run_level(lv: &mut Level, p: &FlowParams, finest: bool) {
    kernels::search_level(lv, p.iterations, p.min_step, p.step_fraction);
    kernels::densify_level(lv);
    if finest && p.smoothing > 0 {
        kernels::smooth_level(lv, p.smoothing as usize);
    }
    if p.variational.outer > 0 {
        kernels::refine_level(lv, &p.variational);
    }
}
