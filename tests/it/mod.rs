//! Integration test modules, one per area.

mod config;
mod garment;
mod imaging;
mod kiosk_devices;
mod sensors;
mod studio;
mod imaging_flow;
mod imaging_transition;
mod kiosk_gestures;
mod tracks;
mod transfer;
