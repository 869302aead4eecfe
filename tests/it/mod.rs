//! Integration test modules, one per area.

mod imaging;
mod imaging_flow;
mod imaging_transition;
mod tracks;
