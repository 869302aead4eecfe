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
    // SAFETY: same contract; the CPU features are enabled here.
    unsafe { shuffle_row_masked(src, dst, map, &m, &or, reverse) }
}

/// `shuffle_row` with the mask of `super::shuffle_mask(map, reverse)`
/// precomputed (`map` serves the scalar tail).
///
/// # Safety
/// As `shuffle_row`.
#[target_feature(enable = "sse4.1,ssse3")]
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
    if j < n {
        // The pixels left over: at the end of dst; from the start of the
        // source when reversed.
        let (a, b) = if reverse { (0, n - j) } else { (j, n) };
        scalar::shuffle_row(&src[a * 4..b * 4], &mut dst[j * 4..n * 4], map, reverse);
    }
}

/// SSE4.1 version of `super::over_shuffle_row`: four pixels per iteration,
/// `blend::sse41::over4` then the byte shuffle.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `cam`, `layer` and `dst` have
/// the same length, a multiple of 4.
#[target_feature(enable = "sse4.1,ssse3")]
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
#[target_feature(enable = "sse4.1,ssse3")]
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
            _mm_loadu_si128(m.as_ptr() as *const __m128i),
            _mm_loadu_si128(or.as_ptr() as *const __m128i),
        )
    };
    let n = cam.len().min(layer.len()).min(dst.len()) / 4;
    let mut j = 0;
    while j + 4 <= n {
        let s = if reverse { n - j - 4 } else { j };
        // SAFETY: s + 4 <= n and j + 4 <= n pixels in all three slices; the
        // CPU features are enabled for this function.
        unsafe {
            let mut v = _mm_loadu_si128(cam.as_ptr().add(s * 4) as *const __m128i);
            let l = _mm_loadu_si128(layer.as_ptr().add(s * 4) as *const __m128i);
            if _mm_testz_si128(l, l) == 0 {
                v = crate::imaging::blend::sse41::over4(v, l);
            }
            let v = _mm_or_si128(_mm_shuffle_epi8(v, m), or);
            _mm_storeu_si128(dst.as_mut_ptr().add(j * 4) as *mut __m128i, v);
        }
        j += 4;
    }
    // The 0..3 pixels left over: at the end of dst; from the start of the
    // source when reversed.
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
