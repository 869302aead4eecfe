//! Integration test modules, one per area.

mod sensors;
mod tracks;
