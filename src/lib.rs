//! fitmirror: an image-based virtual fitting mirror for store kiosks.
//!
//! A depth camera tracks the shopper's skeleton; for every frame the
//! [`transfer`] engine picks the garment-database frame whose pose and motion
//! match best, [`imaging`] bends it onto the shopper and composites it onto the
//! live camera image, and the [`kiosk`] daemon shows it on the framebuffer.
//! The method is Zhou et al., "Image-based Clothes Animation for Virtual
//! Fitting" (SIGGRAPH Asia 2012 technical briefs).
//!
//! Layers, bottom up: [`skeleton`] (joints, tracks, filters) -> [`transfer`]
//! (features, search, DP) and [`imaging`] (kernels) -> [`garment`] (database
//! files) -> [`studio`] (synthetic captures) and [`hw`] (devices) ->
//! [`kiosk`] (the daemon) -> [`cli`].

pub mod alloc_count;
pub mod cli;
pub mod config;
pub mod error_chain;
pub mod eval;
pub mod files;
pub mod garment;
pub mod hw;
pub mod imaging;
pub mod kiosk;
pub mod param;
pub mod simd;
pub mod skeleton;
pub mod studio;
pub mod tracker;
pub mod transfer;
