//! Integration test modules, one per area.

mod catalogue;
mod config;
mod eval;
mod garment;
mod garment_ingest;
mod images;
mod imaging;
mod imaging_flow;
mod imaging_mls;
mod imaging_transition;
mod kiosk;
mod kiosk_devices;
mod kiosk_gestures;
mod reliability;
mod rendering;
mod sensors;
mod studio;
mod studio_bvh;
mod telemetry;
mod tracker;
mod tracks;
mod transfer;
mod transfer_bounded;
mod util;
