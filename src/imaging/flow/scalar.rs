//! The flow kernels compiled for the baseline target (the reference).

use super::{FlowParams, Level, kernels};

/// One pyramid level: patch search, densification, refinement.
pub fn run_level(lv: &mut Level, p: &FlowParams) {
    kernels::search_level(lv, p.iterations, p.min_step);
    kernels::densify_level(lv);
    if p.variational.outer > 0 {
        kernels::refine_level(lv, &p.variational);
    }
}
