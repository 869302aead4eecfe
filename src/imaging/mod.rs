//! Images and pixel kernels: the buffer types every stage shares, and (in
//! submodules) warping, resampling, flow, blending and pixel formats.
//!
//! Convention: every image in the pipeline is 8-bit RGBA with premultiplied
//! alpha, rows tightly packed unless a view says otherwise. Camera frames are
//! the same layout with alpha 255.

pub mod blend;
pub mod buffer;
pub mod convert;
pub mod flow;
pub mod mls;
pub mod pixfmt;
pub mod placement;
pub mod render;
pub mod simd;
pub mod synth;
pub mod text;
pub mod transition;
pub mod warp;

pub use buffer::{RgbaImage, RgbaView, RgbaViewMut};
pub use render::{GarmentLayer, GarmentRenderer, RenderInfo, RenderParams};
pub use simd::SimdLevel;
