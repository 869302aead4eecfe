//! Images and pixel kernels: the buffer types every stage shares, and (in
//! submodules) warping, resampling, flow, blending and pixel formats.
//!
//! Convention: every image in the pipeline is 8-bit RGBA with premultiplied
//! alpha, rows tightly packed unless a view says otherwise. Camera frames are
//! the same layout with alpha 255.

pub mod buffer;
pub mod pixfmt;

pub use buffer::{RgbaImage, RgbaView, RgbaViewMut};
