//! Integration test modules, one per area.

mod config;
mod garment;
mod sensors;
mod imaging;
mod kiosk_devices;
mod tracks;
