//! SSE4.1 (SSSE3 `pshufb`) unscaled 32-bit row conversion.

use std::arch::x86_64::*;

use super::scalar;

/// SSE4.1 version of `super::shuffle_row`.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `src.len() == dst.len()`, a
/// multiple of 4.
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn shuffle_row(src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    let (m, or) = super::shuffle_mask(map, reverse);
    // SAFETY: 16-byte arrays.
    let (m, or) = unsafe {
        (
            _mm_loadu_si128(m.as_ptr() as *const __m128i),
            _mm_loadu_si128(or.as_ptr() as *const __m128i),
        )
    };
    let n = src.len().min(dst.len()) / 4;
    let mut j = 0;
    while j + 4 <= n {
        // Destination pixels j..j+4 come from source j..j+4, or reversed
        // from n-j-4..n-j.
        let s = if reverse { n - j - 4 } else { j };
        // SAFETY: s + 4 <= n and j + 4 <= n pixels in both slices.
        unsafe {
            let v = _mm_loadu_si128(src.as_ptr().add(s * 4) as *const __m128i);
            let v = _mm_or_si128(_mm_shuffle_epi8(v, m), or);
            _mm_storeu_si128(dst.as_mut_ptr().add(j * 4) as *mut __m128i, v);
        }
        j += 4;
    }
    while j < n {
        let k = if reverse { n - 1 - j } else { j };
        scalar::shuffle_px(&src[k * 4..k * 4 + 4], &mut dst[j * 4..j * 4 + 4], map);
        j += 1;
    }
}
