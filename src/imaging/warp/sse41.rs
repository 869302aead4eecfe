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
