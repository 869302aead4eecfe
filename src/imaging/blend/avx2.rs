//! AVX2 premultiplied "over", eight pixels per iteration.

use std::arch::x86_64::*;

use super::scalar;

/// Eight pixels of `s` over eight of `d` (32 bytes each).
///
/// # Safety
/// The CPU must support AVX2.
#[inline]
#[target_feature(enable = "avx2")]
pub unsafe fn over8(d: __m256i, s: __m256i) -> __m256i {
    let amask = _mm256_setr_epi8(
        3, 3, 3, 3, 7, 7, 7, 7, 11, 11, 11, 11, 15, 15, 15, 15, 3, 3, 3, 3, 7, 7, 7, 7, 11, 11, 11,
        11, 15, 15, 15, 15,
    );
    let zero = _mm256_setzero_si256();
    let c128 = _mm256_set1_epi16(128);
    let inv = _mm256_xor_si256(_mm256_shuffle_epi8(s, amask), _mm256_set1_epi8(-1));
    let lo = _mm256_add_epi16(
        _mm256_mullo_epi16(
            _mm256_unpacklo_epi8(d, zero),
            _mm256_unpacklo_epi8(inv, zero),
        ),
        c128,
    );
    let hi = _mm256_add_epi16(
        _mm256_mullo_epi16(
            _mm256_unpackhi_epi8(d, zero),
            _mm256_unpackhi_epi8(inv, zero),
        ),
        c128,
    );
    let lo = _mm256_srli_epi16(_mm256_add_epi16(lo, _mm256_srli_epi16(lo, 8)), 8);
    let hi = _mm256_srli_epi16(_mm256_add_epi16(hi, _mm256_srli_epi16(hi, 8)), 8);
    _mm256_adds_epu8(s, _mm256_packus_epi16(lo, hi))
}

/// AVX2 row kernel.
///
/// # Safety
/// The CPU must support AVX2; `dst.len() == src.len()`.
#[target_feature(enable = "avx2")]
pub unsafe fn over_row(dst: &mut [u8], src: &[u8]) {
    let n = dst.len().min(src.len());
    let mut i = 0;
    while i + 32 <= n {
        // SAFETY: i + 32 <= n bytes in both slices; AVX2 is enabled.
        unsafe {
            let s = _mm256_loadu_si256(src.as_ptr().add(i) as *const __m256i);
            if _mm256_testz_si256(s, s) == 0 {
                let d = _mm256_loadu_si256(dst.as_ptr().add(i) as *const __m256i);
                _mm256_storeu_si256(dst.as_mut_ptr().add(i) as *mut __m256i, over8(d, s));
            }
        }
        i += 32;
    }
    scalar::over_row(&mut dst[i..n], &src[i..n]);
}
