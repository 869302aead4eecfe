//! Integration test modules, one per area.

mod kiosk_devices;
mod kiosk_gestures;
mod tracks;
