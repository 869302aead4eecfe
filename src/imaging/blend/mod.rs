//! Premultiplied "over": the garment layer onto the camera frame, within a
//! bounding box: `dst = src + dst * (255 - src.a) / 255`, rounded to nearest
//! with the exact integer form `t = d * (255 - a) + 128; (t + (t >> 8)) >> 8`
//! and a saturating add (premultiplied input never saturates). Every SIMD
//! level is bit-identical to `scalar.rs`.
//!
//! The 4- and 8-pixel kernels (`sse41::over4`, `avx2::over8`) are also
//! used by `convert::Converter::convert_layers`, which composites on the way
//! into the framebuffer.
//!
//! Pure row kernels over borrowed buffers: nothing here allocates.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
pub mod sse41;

use super::simd::SimdLevel;
use super::{RgbaView, RgbaViewMut};

/// Composites `layer` over `dst` inside `bbox = [x0, y0, x1, y1)`, both
/// images in the same coordinates (the box is clipped to both). Pixels
/// outside the box are untouched.
pub fn over(level: SimdLevel, dst: &mut RgbaViewMut<'_>, layer: &RgbaView<'_>, bbox: [u32; 4]) {
    let x1 = bbox[2].min(dst.width).min(layer.width);
    let y1 = bbox[3].min(dst.height).min(layer.height);
    let (x0, y0) = (bbox[0], bbox[1]);
    if x0 >= x1 || y0 >= y1 {
        return;
    }
    let n = (x1 - x0) as usize * 4;
    for y in y0..y1 {
        let d = y as usize * dst.stride + x0 as usize * 4;
        let s = y as usize * layer.stride + x0 as usize * 4;
        over_row(level, &mut dst.data[d..d + n], &layer.data[s..s + n]);
    }
}

/// One row: `dst` and `src` hold the same number of RGBA pixels.
pub fn over_row(level: SimdLevel, dst: &mut [u8], src: &[u8]) {
    assert_eq!(dst.len(), src.len(), "rows of equal length");
    assert_eq!(dst.len() % 4, 0, "whole RGBA pixels");
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 present; equal lengths asserted above.
            unsafe { avx2::over_row(dst, src) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1/SSSE3 present; equal lengths asserted above.
            unsafe { sse41::over_row(dst, src) }
        }
        _ => scalar::over_row(dst, src),
    }
}
