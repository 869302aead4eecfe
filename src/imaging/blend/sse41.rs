//! SSE4.1 premultiplied "over", four pixels per iteration.

use std::arch::x86_64::*;

use super::scalar;

/// Four pixels of `src` over four of `dst` (16 bytes each).
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn over4(d: __m128i, s: __m128i) -> __m128i {
    let amask = _mm_setr_epi8(3, 3, 3, 3, 7, 7, 7, 7, 11, 11, 11, 11, 15, 15, 15, 15);
    let inv = _mm_xor_si128(_mm_shuffle_epi8(s, amask), _mm_set1_epi8(-1));
    let zero = _mm_setzero_si128();
    let c128 = _mm_set1_epi16(128);
    let lo = _mm_add_epi16(
        _mm_mullo_epi16(_mm_unpacklo_epi8(d, zero), _mm_unpacklo_epi8(inv, zero)),
        c128,
    );
    let hi = _mm_add_epi16(
        _mm_mullo_epi16(_mm_unpackhi_epi8(d, zero), _mm_unpackhi_epi8(inv, zero)),
        c128,
    );
    let lo = _mm_srli_epi16(_mm_add_epi16(lo, _mm_srli_epi16(lo, 8)), 8);
    let hi = _mm_srli_epi16(_mm_add_epi16(hi, _mm_srli_epi16(hi, 8)), 8);
    _mm_adds_epu8(s, _mm_packus_epi16(lo, hi))
}

/// SSE4.1 row kernel.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `dst.len() == src.len()`.
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn over_row(dst: &mut [u8], src: &[u8]) {
    let n = dst.len().min(src.len());
    let mut i = 0;
    while i + 16 <= n {
        // SAFETY: i + 16 <= n bytes in both slices.
        unsafe {
            let s = _mm_loadu_si128(src.as_ptr().add(i) as *const __m128i);
            // Fully transparent source (all zero): dst unchanged.
            if _mm_testz_si128(s, s) == 0 {
                let d = _mm_loadu_si128(dst.as_ptr().add(i) as *const __m128i);
                _mm_storeu_si128(dst.as_mut_ptr().add(i) as *mut __m128i, over4(d, s));
            }
        }
        i += 16;
    }
    scalar::over_row(&mut dst[i..n], &src[i..n]);
}
