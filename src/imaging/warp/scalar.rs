//! Scalar reference for bilinear sampling of premultiplied RGBA8. The SIMD
//! kernels reproduce this arithmetic exactly.

use super::{COORD_FRAC_BITS, WEIGHT_BITS};
use crate::imaging::RgbaView;

const ONE: i32 = 1 << WEIGHT_BITS;
const ROUND: i32 = 1 << (2 * WEIGHT_BITS - 1);

/// Splits a 16.16 coordinate into its integer pixel and 7-bit fraction.
#[inline(always)]
pub fn split(c: i32) -> (i32, i32) {
    (
        c >> COORD_FRAC_BITS,
        (c >> (COORD_FRAC_BITS - WEIGHT_BITS)) & (ONE - 1),
    )
}

/// The four bilinear weights `(w00, w10, w01, w11)`, summing to 2^14.
#[inline(always)]
pub fn weights(fx: i32, fy: i32) -> [i32; 4] {
    [
        (ONE - fx) * (ONE - fy),
        fx * (ONE - fy),
        (ONE - fx) * fy,
        fx * fy,
    ]
}

/// True when the 2x2 neighbourhood at `(x, y)` lies inside the image.
#[inline(always)]
pub fn is_inside(x: i32, y: i32, w: u32, h: u32) -> bool {
    (x as u32) < w.saturating_sub(1) && (y as u32) < h.saturating_sub(1)
}

/// True when the 2x2 neighbourhood at `(x, y)` misses the image entirely.
#[inline(always)]
pub fn is_outside(x: i32, y: i32, w: u32, h: u32) -> bool {
    x < -1 || y < -1 || x >= w as i32 || y >= h as i32
}

/// The four taps `(p00, p10, p01, p11)` as little-endian RGBA words, zero for
/// taps outside the image.
#[inline]
pub fn taps(src: &RgbaView<'_>, x: i32, y: i32) -> [u32; 4] {
    let get = |xx: i32, yy: i32| -> u32 {
        if xx < 0 || yy < 0 || xx >= src.width as i32 || yy >= src.height as i32 {
            0
        } else {
            let i = yy as usize * src.stride + xx as usize * 4;
            u32::from_le_bytes([
                src.data[i],
                src.data[i + 1],
                src.data[i + 2],
                src.data[i + 3],
            ])
        }
    };
    [get(x, y), get(x + 1, y), get(x, y + 1), get(x + 1, y + 1)]
}

/// Blends four taps with four weights, rounding to nearest.
#[inline(always)]
pub fn blend(t: [u32; 4], w: [i32; 4]) -> [u8; 4] {
    let mut out = [0u8; 4];
    for (ch, o) in out.iter_mut().enumerate() {
        let s = ch * 8;
        let v = ((t[0] >> s) & 255) as i32 * w[0]
            + ((t[1] >> s) & 255) as i32 * w[1]
            + ((t[2] >> s) & 255) as i32 * w[2]
            + ((t[3] >> s) & 255) as i32 * w[3];
        *o = ((v + ROUND) >> (2 * WEIGHT_BITS)) as u8;
    }
    out
}

/// One pixel at 16.16 coordinates `(cx, cy)`.
#[inline]
pub fn sample_px(src: &RgbaView<'_>, cx: i32, cy: i32) -> [u8; 4] {
    let (x, fx) = split(cx);
    let (y, fy) = split(cy);
    if is_outside(x, y, src.width, src.height) {
        return [0; 4];
    }
    blend(taps(src, x, y), weights(fx, fy))
}

/// The reference row kernel (see `super::sample_row`).
pub fn sample_row(src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    for (c, o) in coords.chunks_exact(2).zip(out.chunks_exact_mut(4)) {
        o.copy_from_slice(&sample_px(src, c[0], c[1]));
    }
}

/// A run of pixels at 16.16 coordinates `c + k * step` whose taps all lie
/// inside `src` (the caller checked both ends; see `super::sample_run`).
pub fn sample_run_inside(src: &RgbaView<'_>, c: [i32; 2], step: [i32; 2], out: &mut [u8]) {
    let (mut cx, mut cy) = (c[0], c[1]);
    let word = |i: usize| {
        u32::from_le_bytes([
            src.data[i],
            src.data[i + 1],
            src.data[i + 2],
            src.data[i + 3],
        ])
    };
    for o in out.chunks_exact_mut(4) {
        let (x, fx) = split(cx);
        let (y, fy) = split(cy);
        let i = y as usize * src.stride + x as usize * 4;
        let j = i + src.stride;
        let t = [word(i), word(i + 4), word(j), word(j + 4)];
        o.copy_from_slice(&blend(t, weights(fx, fy)));
        cx = cx.wrapping_add(step[0]);
        cy = cy.wrapping_add(step[1]);
    }
}

/// The reference row driver of `Resampler::resample` (see `drive_row!`).
pub(crate) fn resample_row(
    plan: &super::RowPlan<'_>,
    src: &RgbaView<'_>,
    out: &mut [u8],
    scratch: &mut [i32],
) {
    drive_row!(
        plan,
        src,
        out,
        scratch,
        crate::imaging::SimdLevel::Scalar,
        sample_run_inside
    )
}
