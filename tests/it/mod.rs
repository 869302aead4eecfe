//! Integration test modules, one per area.

mod imaging;
mod tracks;
