//! Integration test modules, one per area.

mod tracks;
mod transfer;
