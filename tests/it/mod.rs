//! Integration test modules, one per area.

mod kiosk_devices;
mod tracks;
