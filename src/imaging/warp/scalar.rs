//! Scalar reference for bilinear sampling of premultiplied RGBA8. The SIMD
//! kernels reproduce this arithmetic exactly.
//!
//! The blend is separable and stays within 16 bits, so that SSSE3's
//! `pmaddubsw` and `pmulhrsw` compute it directly: with 7-bit fractions
//! `fx`, `fy` (0..=127) and `gx = 128 - fx`, per channel
//!
//! ```text
//! top = gx * p00 + fx * p10                    (0..=32640)
//! bot = gx * p01 + fx * p11
//! v   = top + (((bot - top) * fy + 64) >> 7)   (arithmetic shift)
//! out = (v + 64) >> 7                          (0..=255)
//! ```
//!
//! `v` lies between `top` and `bot`, so `out` never leaves a byte; the
//! result is within one unit of the exact bilinear value.

use super::{COORD_FRAC_BITS, WEIGHT_BITS};
use crate::imaging::RgbaView;

const ONE: i32 = 1 << WEIGHT_BITS;
const HALF: i32 = 1 << (WEIGHT_BITS - 1);

/// Splits a 16.16 coordinate into its integer pixel and 7-bit fraction.
#[inline(always)]
pub fn split(c: i32) -> (i32, i32) {
    (
        c >> COORD_FRAC_BITS,
        (c >> (COORD_FRAC_BITS - WEIGHT_BITS)) & (ONE - 1),
    )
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

/// Blends the taps `(p00, p10, p01, p11)` at fractions `(fx, fy)` as the
/// module doc defines.
#[inline(always)]
pub fn blend(t: [u32; 4], fx: i32, fy: i32) -> [u8; 4] {
    let gx = ONE - fx;
    let mut out = [0u8; 4];
    for (ch, o) in out.iter_mut().enumerate() {
        let s = ch * 8;
        let c = |v: u32| ((v >> s) & 255) as i32;
        let top = gx * c(t[0]) + fx * c(t[1]);
        let bot = gx * c(t[2]) + fx * c(t[3]);
        let v = top + (((bot - top) * fy + HALF) >> WEIGHT_BITS);
        *o = ((v + HALF) >> WEIGHT_BITS) as u8;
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
    blend(taps(src, x, y), fx, fy)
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
        o.copy_from_slice(&blend(t, fx, fy));
        cx = cx.wrapping_add(step[0]);
        cy = cy.wrapping_add(step[1]);
    }
}

/// Samples consecutive cells of one row, from cell `i` at offset `t0`,
/// `out.len() / 4` pixels in all, each cell's run through
/// `sample_run_inside` (the reference of the SIMD span kernels, whose
/// callers guarantee that every cell of the span is `CELL_INSIDE`; here
/// every read is bounds-checked).
pub(crate) fn sample_cells_inside(
    src: &RgbaView<'_>,
    plan: &super::RowPlan<'_>,
    mut i: usize,
    mut t0: i32,
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let c = plan.cell;
    let mut p = 0;
    while p < n {
        let run = ((c - t0).max(1) as usize).min(n - p);
        let (l, st) = plan.cell_run(i);
        let start = [
            l[0].wrapping_add(st[0].wrapping_mul(t0)),
            l[1].wrapping_add(st[1].wrapping_mul(t0)),
        ];
        sample_run_inside(src, start, st, &mut out[p * 4..(p + run) * 4]);
        p += run;
        i += 1;
        t0 = 0;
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
        sample_run_inside,
        sample_cells_inside
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blend_is_within_one_of_exact_bilinear_and_keeps_constants() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for _ in 0..20_000 {
            let t = [next() as u32, next() as u32, next() as u32, next() as u32];
            let (fx, fy) = ((next() % 128) as i32, (next() % 128) as i32);
            let got = blend(t, fx, fy);
            let (ax, ay) = (fx as f64 / 128.0, fy as f64 / 128.0);
            for (ch, &g) in got.iter().enumerate() {
                let c = |v: u32| ((v >> (ch * 8)) & 255) as f64;
                let exact = (1.0 - ay) * ((1.0 - ax) * c(t[0]) + ax * c(t[1]))
                    + ay * ((1.0 - ax) * c(t[2]) + ax * c(t[3]));
                assert!(
                    (g as f64 - exact).abs() <= 1.0,
                    "{t:08x?} fx={fx} fy={fy} ch={ch}: {g} vs {exact}"
                );
            }
            // A flat neighbourhood comes back unchanged at any fraction.
            let v = t[0];
            assert_eq!(blend([v; 4], fx, fy), v.to_le_bytes());
        }
        // Whole-pixel positions return the tap exactly.
        let t = [0x0102_0304, 0xffee_ddcc, 0x8040_2010, 0x00ff_00ff];
        assert_eq!(blend(t, 0, 0), t[0].to_le_bytes());
    }
}
