//! Evaluation: how close the mirror's output comes to ground truth rendered
//! by the studio, and what each component buys.

pub mod metrics;
