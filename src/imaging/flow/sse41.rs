//! The flow kernels compiled with SSE4.1 enabled.

use super::kernels::{self, LevelSettings};
use super::{FlowParams, Level};

/// One pyramid level (see `scalar::run_level`).
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn run_level(lv: &mut Level, p: &FlowParams, s: &LevelSettings) {
    kernels::search_level(lv, s);
    kernels::densify_level(lv);
    if s.smoothing > 0 {
        kernels::smooth_level(lv, s.smoothing as usize);
    }
    if p.variational.outer > 0 {
        kernels::refine_level(lv, &p.variational);
    }
}
