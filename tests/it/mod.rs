//! Integration test modules, one per area.

mod garment;
mod tracks;
