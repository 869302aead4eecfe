//! The flow kernels compiled with AVX2 enabled (no FMA, so products are
//! rounded as in the scalar build).

use super::kernels::{self, LevelSettings};
use super::{FlowParams, Level};

/// One pyramid level (see `scalar::run_level`).
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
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
