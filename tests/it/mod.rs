//! Integration test modules, one per area.

mod studio;
mod tracks;
