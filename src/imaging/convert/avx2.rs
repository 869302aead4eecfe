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
    // SAFETY: same contract; the CPU features are enabled here.
    unsafe { shuffle_row_masked(src, dst, map, &m, &or, reverse) }
}

/// `shuffle_row` with the mask of `super::shuffle_mask(map, reverse)`
/// precomputed (`map` serves the scalar tail).
///
/// # Safety
/// As `shuffle_row`.
#[target_feature(enable = "avx2")]
pub unsafe fn shuffle_row_masked(
    src: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    m: &[i8; 16],
    or: &[u8; 16],
    reverse: bool,
) {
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
    if j < n {
        // The pixels left over: at the end of dst; from the start of the
        // source when reversed.
        let (a, b) = if reverse { (0, n - j) } else { (j, n) };
        scalar::shuffle_row(&src[a * 4..b * 4], &mut dst[j * 4..n * 4], map, reverse);
    }
}

/// AVX2 version of `super::over_shuffle_row`: eight pixels per iteration,
/// `blend::avx2::over8` then the byte shuffle.
///
/// # Safety
/// The CPU must support AVX2; `cam`, `layer` and `dst` have the same
/// length, a multiple of 4.
#[target_feature(enable = "avx2")]
pub unsafe fn over_shuffle_row(
    cam: &[u8],
    layer: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    reverse: bool,
) {
    let (m, or) = super::shuffle_mask(map, reverse);
    // SAFETY: same contract; the CPU features are enabled here.
    unsafe { over_shuffle_row_masked(cam, layer, dst, map, &m, &or, reverse) }
}

/// `over_shuffle_row` with the mask of `super::shuffle_mask(map, reverse)`
/// precomputed (`map` serves the scalar tail).
///
/// # Safety
/// As `over_shuffle_row`.
#[target_feature(enable = "avx2")]
pub unsafe fn over_shuffle_row_masked(
    cam: &[u8],
    layer: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    m: &[i8; 16],
    or: &[u8; 16],
    reverse: bool,
) {
    // SAFETY: 16-byte arrays.
    let (m, or) = unsafe {
        (
            _mm256_broadcastsi128_si256(_mm_loadu_si128(m.as_ptr() as *const __m128i)),
            _mm256_broadcastsi128_si256(_mm_loadu_si128(or.as_ptr() as *const __m128i)),
        )
    };
    let n = cam.len().min(layer.len()).min(dst.len()) / 4;
    let mut j = 0;
    while j + 8 <= n {
        let s = if reverse { n - j - 8 } else { j };
        // SAFETY: s + 8 <= n and j + 8 <= n pixels in all three slices; AVX2
        // is enabled for this function.
        unsafe {
            let mut v = _mm256_loadu_si256(cam.as_ptr().add(s * 4) as *const __m256i);
            let l = _mm256_loadu_si256(layer.as_ptr().add(s * 4) as *const __m256i);
            if _mm256_testz_si256(l, l) == 0 {
                v = crate::imaging::blend::avx2::over8(v, l);
            }
            if reverse {
                v = _mm256_permute2x128_si256(v, v, 0x01);
            }
            let v = _mm256_or_si256(_mm256_shuffle_epi8(v, m), or);
            _mm256_storeu_si256(dst.as_mut_ptr().add(j * 4) as *mut __m256i, v);
        }
        j += 8;
    }
    if j < n {
        let (a, b) = if reverse { (0, n - j) } else { (j, n) };
        scalar::over_shuffle_row(
            &cam[a * 4..b * 4],
            &layer[a * 4..b * 4],
            &mut dst[j * 4..n * 4],
            map,
            reverse,
        );
    }
}
