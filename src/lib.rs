//! fitmirror: an image-based virtual fitting mirror for store kiosks.
//!
//! A depth camera tracks the shopper's skeleton; for every frame the
//! [`transfer`] engine picks the garment-database frame whose pose and motion
//! match best, [`imaging`] bends it onto the shopper and composites it onto the
//! live camera image, and the [`kiosk`] daemon shows it on the framebuffer.
//! The method is Zhou et al., "Image-based Clothes Animation for Virtual
//! Fitting" (SIGGRAPH Asia 2012 technical briefs).
//!
//! Layers, bottom up: [`util`] (files, error chains, output, the clock) |
//! [`skeleton`] (joints, tracks, filters, geometry) | [`simd`] |
//! [`imaging`] (kernels), [`transfer`] (features, search, DP) | [`garment`]
//! (database files) | [`hw`] (device boundaries) | [`tracker`] (depth
//! tracking) | [`studio`] (synthetic captures) | [`config`] (typed
//! parameters) | [`kiosk`] (the daemon) | [`eval`] (scores, demo, bench) |
//! [`cli`] (the subcommands). Each names only the layers before it
//! (`tests/layers.rs` checks it).

pub mod cli;
pub mod config;
pub mod eval;
pub mod garment;
pub mod hw;
pub mod imaging;
pub mod kiosk;
pub mod simd;
pub mod skeleton;
pub mod studio;
pub mod tracker;
pub mod transfer;
pub mod util;
