//! AVX2 unscaled 32-bit row conversion.

use std::arch::x86_64::*;

use super::scalar;

/// AVX2 version of `super::shuffle_row`.
///
/// # Safety
/// The CPU must support AVX2; `src.len() == dst.len()`, a multiple of 4.
#[target_feature(enable = "avx2")]
pub unsafe fn shuffle_row(src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    let (m, or) = super::shuffle_mask(map, reverse);
    // SAFETY: 16-byte arrays.
    let (m, or) = unsafe {
        (
            _mm256_broadcastsi128_si256(_mm_loadu_si128(m.as_ptr() as *const __m128i)),
            _mm256_broadcastsi128_si256(_mm_loadu_si128(or.as_ptr() as *const __m128i)),
        )
    };
    // Reversing eight pixels = swap the two lanes, then reverse four per lane
    // (the mask already does the latter).
    let n = src.len().min(dst.len()) / 4;
    let mut j = 0;
    while j + 8 <= n {
        let s = if reverse { n - j - 8 } else { j };
        // SAFETY: s + 8 <= n and j + 8 <= n pixels in both slices.
        unsafe {
            let mut v = _mm256_loadu_si256(src.as_ptr().add(s * 4) as *const __m256i);
            if reverse {
                v = _mm256_permute2x128_si256(v, v, 0x01);
            }
            let v = _mm256_or_si256(_mm256_shuffle_epi8(v, m), or);
            _mm256_storeu_si256(dst.as_mut_ptr().add(j * 4) as *mut __m256i, v);
        }
        j += 8;
    }
    while j < n {
        let k = if reverse { n - 1 - j } else { j };
        scalar::shuffle_px(&src[k * 4..k * 4 + 4], &mut dst[j * 4..j * 4 + 4], map);
        j += 1;
    }
}
