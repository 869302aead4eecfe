//! AVX2 bilinear sampling: eight output pixels per iteration. The integer
//! positions and the bilinear weights of all eight are computed in one
//! 256-bit pass; each pixel's two tap pairs are then widened and weighted
//! with `pmaddwd` as in `sse41.rs`. Identical arithmetic to `scalar.rs`.

use std::arch::x86_64::*;

use super::scalar;
use crate::imaging::RgbaView;

/// Interleaves `[p0 | p1]` (8 bytes) into `r0 r1 g0 g1 b0 b1 a0 a1` as u16.
const INTERLEAVE: [i8; 16] = [
    0, -128, 4, -128, 1, -128, 5, -128, 2, -128, 6, -128, 3, -128, 7, -128,
];

/// One pixel's four i32 channel sums (rounded, shifted), from its integer
/// position and packed weight words.
///
/// # Safety
/// The CPU must support AVX2; `src` meets `super::sample_row`'s contract.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pixel(src: &RgbaView<'_>, x: i32, y: i32, wt: i32, wb: i32, mask: __m128i) -> __m128i {
    let (top, bot) = if scalar::is_inside(x, y, src.width, src.height) {
        let i = y as usize * src.stride + x as usize * 4;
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
    let a = _mm_madd_epi16(_mm_shuffle_epi8(top, mask), _mm_set1_epi32(wt));
    let b = _mm_madd_epi16(_mm_shuffle_epi8(bot, mask), _mm_set1_epi32(wb));
    _mm_srai_epi32(
        _mm_add_epi32(_mm_add_epi32(a, b), _mm_set1_epi32(1 << 13)),
        14,
    )
}

/// AVX2 row kernel (see `super::sample_row`).
///
/// # Safety
/// The CPU must support AVX2; `out.len() == coords.len() * 2` and `src.data`
/// covers `src.height` rows of `src.stride` bytes (the last row at least
/// `src.width * 4`).
#[target_feature(enable = "avx2")]
pub unsafe fn sample_row(src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    // SAFETY: plain load of a 16-byte array.
    let mask = unsafe { _mm_loadu_si128(INTERLEAVE.as_ptr() as *const __m128i) };
    let deint = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
    let one = _mm256_set1_epi32(128);
    let m127 = _mm256_set1_epi32(127);
    let n = coords.len() / 2;
    let mut k = 0;
    let (mut xs, mut ys, mut wts, mut wbs) = ([0i32; 8], [0i32; 8], [0i32; 8], [0i32; 8]);
    while k + 8 <= n {
        // SAFETY: coords holds 2 * n values and k + 8 <= n, so 16 values
        // from 2k are in bounds; the stores go to 8-element arrays.
        unsafe {
            let c0 = _mm256_loadu_si256(coords.as_ptr().add(2 * k) as *const __m256i);
            let c1 = _mm256_loadu_si256(coords.as_ptr().add(2 * k + 8) as *const __m256i);
            let p0 = _mm256_permutevar8x32_epi32(c0, deint);
            let p1 = _mm256_permutevar8x32_epi32(c1, deint);
            let cx = _mm256_permute2x128_si256(p0, p1, 0x20);
            let cy = _mm256_permute2x128_si256(p0, p1, 0x31);
            let fx = _mm256_and_si256(_mm256_srai_epi32(cx, 9), m127);
            let fy = _mm256_and_si256(_mm256_srai_epi32(cy, 9), m127);
            let gx = _mm256_sub_epi32(one, fx);
            let gy = _mm256_sub_epi32(one, fy);
            let wt = _mm256_or_si256(
                _mm256_mullo_epi32(gx, gy),
                _mm256_slli_epi32(_mm256_mullo_epi32(fx, gy), 16),
            );
            let wb = _mm256_or_si256(
                _mm256_mullo_epi32(gx, fy),
                _mm256_slli_epi32(_mm256_mullo_epi32(fx, fy), 16),
            );
            _mm256_storeu_si256(xs.as_mut_ptr() as *mut __m256i, _mm256_srai_epi32(cx, 16));
            _mm256_storeu_si256(ys.as_mut_ptr() as *mut __m256i, _mm256_srai_epi32(cy, 16));
            _mm256_storeu_si256(wts.as_mut_ptr() as *mut __m256i, wt);
            _mm256_storeu_si256(wbs.as_mut_ptr() as *mut __m256i, wb);
        }
        let mut acc = [_mm_setzero_si128(); 8];
        for p in 0..8 {
            // SAFETY: AVX2 is enabled for this function; src meets the contract.
            acc[p] = unsafe { pixel(src, xs[p], ys[p], wts[p], wbs[p], mask) };
        }
        let lo = _mm_packus_epi16(
            _mm_packs_epi32(acc[0], acc[1]),
            _mm_packs_epi32(acc[2], acc[3]),
        );
        let hi = _mm_packus_epi16(
            _mm_packs_epi32(acc[4], acc[5]),
            _mm_packs_epi32(acc[6], acc[7]),
        );
        // SAFETY: out has 4 bytes per pixel, and pixels k..k+8 exist.
        unsafe {
            _mm_storeu_si128(out.as_mut_ptr().add(k * 4) as *mut __m128i, lo);
            _mm_storeu_si128(out.as_mut_ptr().add(k * 4 + 16) as *mut __m128i, hi);
        }
        k += 8;
    }
    while k < n {
        let px = scalar::sample_px(src, coords[k * 2], coords[k * 2 + 1]);
        out[k * 4..k * 4 + 4].copy_from_slice(&px);
        k += 1;
    }
}
