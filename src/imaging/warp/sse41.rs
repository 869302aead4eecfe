//! SSE4.1 bilinear sampling: four output pixels per iteration, each pixel's
//! two tap pairs widened to 16 bits and weighted with `pmaddwd`; identical
//! arithmetic to `scalar.rs`.

use std::arch::x86_64::*;

use super::scalar;
use crate::imaging::RgbaView;

/// Interleaves `[p0 | p1]` (8 bytes) into `r0 r1 g0 g1 b0 b1 a0 a1` as u16.
#[inline(always)]
fn interleave_mask() -> [i8; 16] {
    [
        0, -128, 4, -128, 1, -128, 5, -128, 2, -128, 6, -128, 3, -128, 7, -128,
    ]
}

/// The two tap pairs `(top, bottom)` of the pixel at 16.16 `(cx, cy)` and its
/// weight words, or `None` when the neighbourhood misses the image.
///
/// # Safety
/// The CPU must support SSE4.1; `src` must satisfy `super::sample_row`'s
/// length contract.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn pixel_acc(src: &RgbaView<'_>, cx: i32, cy: i32, mask: __m128i) -> __m128i {
    let (x, fx) = scalar::split(cx);
    let (y, fy) = scalar::split(cy);
    let (top, bot) = if scalar::is_inside(x, y, src.width, src.height) {
        let i = y as usize * src.stride + x as usize * 4;
        debug_assert!(i + src.stride + 8 <= src.data.len());
        // SAFETY: is_inside guarantees x + 1 < width and y + 1 < height, so
        // both 8-byte loads lie within rows y and y + 1 of the view.
        unsafe {
            let p = src.data.as_ptr().add(i);
            (
                _mm_loadl_epi64(p as *const __m128i),
                _mm_loadl_epi64(p.add(src.stride) as *const __m128i),
            )
        }
    } else if scalar::is_outside(x, y, src.width, src.height) {
        return _mm_setzero_si128();
    } else {
        let t = scalar::taps(src, x, y);
        (
            _mm_set_epi32(0, 0, t[1] as i32, t[0] as i32),
            _mm_set_epi32(0, 0, t[3] as i32, t[2] as i32),
        )
    };
    let w = scalar::weights(fx, fy);
    let wt = _mm_set1_epi32(w[0] | (w[1] << 16));
    let wb = _mm_set1_epi32(w[2] | (w[3] << 16));
    let a = _mm_madd_epi16(_mm_shuffle_epi8(top, mask), wt);
    let b = _mm_madd_epi16(_mm_shuffle_epi8(bot, mask), wb);
    let r = _mm_add_epi32(_mm_add_epi32(a, b), _mm_set1_epi32(1 << 13));
    _mm_srai_epi32(r, 14)
}

/// SSE4.1 row kernel (see `super::sample_row`).
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `out.len() == coords.len() * 2`
/// and `src.data` covers `src.height` rows of `src.stride` bytes (the last
/// row at least `src.width * 4`).
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn sample_row(src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    // SAFETY: plain load of a 16-byte array.
    let mask = unsafe { _mm_loadu_si128(interleave_mask().as_ptr() as *const __m128i) };
    let n = coords.len() / 2;
    let mut k = 0;
    while k + 4 <= n {
        let c = &coords[k * 2..k * 2 + 8];
        // SAFETY: SSE4.1 is enabled for this function; src meets the contract.
        let (a0, a1, a2, a3) = unsafe {
            (
                pixel_acc(src, c[0], c[1], mask),
                pixel_acc(src, c[2], c[3], mask),
                pixel_acc(src, c[4], c[5], mask),
                pixel_acc(src, c[6], c[7], mask),
            )
        };
        let v = _mm_packus_epi16(_mm_packs_epi32(a0, a1), _mm_packs_epi32(a2, a3));
        // SAFETY: out has 4 bytes per pixel, and pixels k..k+4 exist.
        unsafe { _mm_storeu_si128(out.as_mut_ptr().add(k * 4) as *mut __m128i, v) };
        k += 4;
    }
    while k < n {
        let px = scalar::sample_px(src, coords[k * 2], coords[k * 2 + 1]);
        out[k * 4..k * 4 + 4].copy_from_slice(&px);
        k += 1;
    }
}

/// Weight words of four pixels at 16.16 coordinates `vx`, `vy`: per pixel
/// `(w00 | w10 << 16, w01 | w11 << 16)` as in `scalar::weights`.
///
/// # Safety
/// The CPU must support SSE4.1.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn weight_words(vx: __m128i, vy: __m128i) -> (__m128i, __m128i) {
    let m127 = _mm_set1_epi32(127);
    let one = _mm_set1_epi32(128);
    let fx = _mm_and_si128(_mm_srai_epi32(vx, 9), m127);
    let fy = _mm_and_si128(_mm_srai_epi32(vy, 9), m127);
    let (gx, gy) = (_mm_sub_epi32(one, fx), _mm_sub_epi32(one, fy));
    // Each factor is at most 128, each product at most 2^14: 16-bit
    // multiplies of the low halves are exact.
    let wt = _mm_or_si128(
        _mm_mullo_epi16(gx, gy),
        _mm_slli_epi32(_mm_mullo_epi16(fx, gy), 16),
    );
    let wb = _mm_or_si128(
        _mm_mullo_epi16(gx, fy),
        _mm_slli_epi32(_mm_mullo_epi16(fx, fy), 16),
    );
    (wt, wb)
}

/// One pixel whose 2x2 taps start at `p` (row pitch `stride`), weighted by
/// the broadcast words `wt`, `wb`; the four channel sums, rounded, as i32.
///
/// # Safety
/// The CPU must support SSE4.1; `p` and `p + stride` must each be readable
/// for 8 bytes.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn tap_px(p: *const u8, stride: usize, wt: __m128i, wb: __m128i, mask: __m128i) -> __m128i {
    // SAFETY: the caller guarantees both 8-byte reads.
    let (top, bot) = unsafe {
        (
            _mm_loadl_epi64(p as *const __m128i),
            _mm_loadl_epi64(p.add(stride) as *const __m128i),
        )
    };
    let a = _mm_madd_epi16(_mm_shuffle_epi8(top, mask), wt);
    let b = _mm_madd_epi16(_mm_shuffle_epi8(bot, mask), wb);
    _mm_srai_epi32(
        _mm_add_epi32(_mm_add_epi32(a, b), _mm_set1_epi32(1 << 13)),
        14,
    )
}

/// SSE4.1 version of `scalar::sample_run_inside`: four pixels per
/// iteration, positions stepped in general registers, weights of four
/// pixels computed in one pass, no per-pixel branch.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `src.data` covers `src.height`
/// rows of `src.stride` bytes; every coordinate `c + k * step`,
/// `k < out.len() / 4`, has its integer part in `[0, width - 2] x
/// [0, height - 2]` (no i32 overflow along the way).
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn sample_run_inside(src: &RgbaView<'_>, c: [i32; 2], step: [i32; 2], out: &mut [u8]) {
    // SAFETY: plain load of a 16-byte array.
    let mask = unsafe { _mm_loadu_si128(interleave_mask().as_ptr() as *const __m128i) };
    let n = out.len() / 4;
    let base = src.data.as_ptr();
    let stride = src.stride;
    let lane = _mm_setr_epi32(0, 1, 2, 3);
    let off_x = _mm_mullo_epi32(lane, _mm_set1_epi32(step[0]));
    let off_y = _mm_mullo_epi32(lane, _mm_set1_epi32(step[1]));
    let (mut cx, mut cy) = (c[0], c[1]);
    let addr = |x: i32, y: i32| (y >> 16) as usize * stride + (x >> 16) as usize * 4;
    let mut k = 0;
    while k + 4 <= n {
        let vx = _mm_add_epi32(_mm_set1_epi32(cx), off_x);
        let vy = _mm_add_epi32(_mm_set1_epi32(cy), off_y);
        // SAFETY: SSE4.1 is enabled for this function.
        let (wt, wb) = unsafe { weight_words(vx, vy) };
        let o = [
            addr(cx, cy),
            addr(cx.wrapping_add(step[0]), cy.wrapping_add(step[1])),
            addr(cx.wrapping_add(2 * step[0]), cy.wrapping_add(2 * step[1])),
            addr(cx.wrapping_add(3 * step[0]), cy.wrapping_add(3 * step[1])),
        ];
        // SAFETY: the caller guarantees each pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so both 8-byte reads of rows y and
        // y + 1 lie within the view; the store writes pixels k..k + 4 of out.
        unsafe {
            let a0 = tap_px(
                base.add(o[0]),
                stride,
                _mm_shuffle_epi32(wt, 0x00),
                _mm_shuffle_epi32(wb, 0x00),
                mask,
            );
            let a1 = tap_px(
                base.add(o[1]),
                stride,
                _mm_shuffle_epi32(wt, 0x55),
                _mm_shuffle_epi32(wb, 0x55),
                mask,
            );
            let a2 = tap_px(
                base.add(o[2]),
                stride,
                _mm_shuffle_epi32(wt, 0xAA),
                _mm_shuffle_epi32(wb, 0xAA),
                mask,
            );
            let a3 = tap_px(
                base.add(o[3]),
                stride,
                _mm_shuffle_epi32(wt, 0xFF),
                _mm_shuffle_epi32(wb, 0xFF),
                mask,
            );
            let v = _mm_packus_epi16(_mm_packs_epi32(a0, a1), _mm_packs_epi32(a2, a3));
            _mm_storeu_si128(out.as_mut_ptr().add(k * 4) as *mut __m128i, v);
        }
        cx = cx.wrapping_add(step[0].wrapping_mul(4));
        cy = cy.wrapping_add(step[1].wrapping_mul(4));
        k += 4;
    }
    if k < n {
        scalar::sample_run_inside(src, [cx, cy], step, &mut out[k * 4..n * 4]);
    }
}

/// SSE4.1 row driver of `Resampler::resample` (see `drive_row!`).
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `src.data` covers `src.height`
/// rows of `src.stride` bytes.
#[target_feature(enable = "sse4.1,ssse3")]
pub(crate) unsafe fn resample_row(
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
        crate::imaging::SimdLevel::Sse41,
        sample_run_inside
    )
}
