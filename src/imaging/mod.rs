//! Images and pixel kernels: the buffer types every stage shares, and (in
//! submodules) warping, resampling, flow, blending and pixel formats.
//!
//! Convention: every image in the pipeline is 8-bit RGBA with premultiplied
//! alpha, rows tightly packed unless a view says otherwise. Camera frames are
//! the same layout with alpha 255.
//!
//! One frame of the pipeline, each stage built once and allocation-free
//! afterwards:
//!
//! ```text
//! placement::project_joints(shopper skeleton)          -> shopper_2d, states
//! GarmentRenderer::render(frame, shopper_2d, states)   -> GarmentLayer
//! Transition::begin(A_n, B_1) at a jump; step(B_k)     -> GarmentLayer
//! blend::over(camera frame, layer, layer.bbox)
//! text::TextPainter (pre-mirrored)                      -> camera frame
//! Converter::convert(camera frame, framebuffer bytes)   (mirror, rotate, scale)
//! ```
//!
//! The kiosk's steady state does the last three in one pass:
//! `Converter::convert_layers(camera frame, [garment layer, text layer],
//! framebuffer bytes)`, the text drawn once per garment onto its own
//! transparent layer.
//!
//! Everything before `Converter` works in the camera's unmirrored view.
//! SIMD kernels (`warp`, `blend`, `convert`, `flow`) keep a scalar reference
//! and take their [`SimdLevel`] from the struct that owns them.

pub mod blend;
pub mod buffer;
pub mod camera_formats;
pub mod convert;
pub mod flow;
pub mod garment_frame;
pub mod garment_render;
pub mod mls;
pub mod pixfmt;
pub mod placement;
pub mod simd;
pub mod synth;
pub mod text;
pub mod transition;
pub mod warp;

pub use buffer::{RgbaImage, RgbaView, RgbaViewMut};
pub use garment_render::{GarmentLayer, GarmentRenderer, RenderInfo, RenderParams};
pub use simd::SimdLevel;
