//! SSE4.1 (SSSE3 `pshufb`) unscaled 32-bit row conversion, with the
//! garment (and text) composited on the way for the fused pass.
//!
//! The same shape as `avx2.rs` (see there): a forward source walk also
//! when mirroring, an overlapping last block instead of a scalar tail.
//! Rows shorter than one block take the scalar reference.

use std::arch::x86_64::*;

use super::scalar;

/// Runs `$block` (an expression of the source pixel index `$s` giving the
/// four converted pixels in destination order) over a row of `$n` pixels
/// into `$dst` (`*mut u8`). Needs `$n >= 4`.
macro_rules! row_blocks {
    ($n:expr, $dst:expr, $reverse:expr, |$s:ident| $block:expr) => {{
        let (n, dst, reverse): (usize, *mut u8, bool) = ($n, $dst, $reverse);
        let mut $s = 0usize;
        while $s + 4 <= n {
            let v = $block;
            let j = if reverse { n - $s - 4 } else { $s };
            _mm_storeu_si128(dst.add(j * 4) as *mut __m128i, v);
            $s += 4;
        }
        if $s < n {
            // The last block, overlapping the one before: the same bytes
            // twice instead of a scalar tail.
            let $s = n - 4;
            let v = $block;
            let j = if reverse { 0 } else { n - 4 };
            _mm_storeu_si128(dst.add(j * 4) as *mut __m128i, v);
        }
    }};
}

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
/// precomputed (`map` serves rows under 4 pixels).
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
    let n = src.len().min(dst.len()) / 4;
    if n < 4 {
        scalar::shuffle_row(&src[..n * 4], &mut dst[..n * 4], map, reverse);
        return;
    }
    // SAFETY: 16-byte arrays; every block reads source pixels s..s+4 and
    // writes destination pixels at(s)..at(s)+4 with s + 4 <= n, inside both
    // slices; the CPU features are enabled for this function.
    unsafe {
        let m = _mm_loadu_si128(m.as_ptr() as *const __m128i);
        let or = _mm_loadu_si128(or.as_ptr() as *const __m128i);
        let sp = src.as_ptr();
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            let v = _mm_loadu_si128(sp.add(s * 4) as *const __m128i);
            _mm_or_si128(_mm_shuffle_epi8(v, m), or)
        });
    }
}

/// SSE4.1 version of `super::over_shuffle_row`: four pixels per block,
/// `blend::sse41::over4` (where needed) then the byte shuffle.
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
/// precomputed (`map` serves rows under 4 pixels).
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
    let n = cam.len().min(layer.len()).min(dst.len()) / 4;
    if n < 4 {
        let r = ..n * 4;
        scalar::over_shuffle_row(&cam[r], &layer[r], &mut dst[r], map, reverse);
        return;
    }
    // SAFETY: as in `shuffle_row_masked`, for the three slices.
    unsafe {
        let m = _mm_loadu_si128(m.as_ptr() as *const __m128i);
        let or = _mm_loadu_si128(or.as_ptr() as *const __m128i);
        let (cp, lp) = (cam.as_ptr(), layer.as_ptr());
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            let l = _mm_loadu_si128(lp.add(s * 4) as *const __m128i);
            let v = over4_lazy(cp.add(s * 4), l);
            _mm_or_si128(_mm_shuffle_epi8(v, m), or)
        });
    }
}

/// SSE4.1 version of `super::over2_shuffle_row` with the mask of
/// `super::shuffle_mask(map, reverse)` precomputed: `layer` over the
/// camera, `top` over that, then the byte shuffle.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `cam`, `layer`, `top` and `dst`
/// have the same length, a multiple of 4.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn over2_shuffle_row_masked(
    cam: &[u8],
    layer: &[u8],
    top: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    m: &[i8; 16],
    or: &[u8; 16],
    reverse: bool,
) {
    let n = cam.len().min(layer.len()).min(top.len()).min(dst.len()) / 4;
    if n < 4 {
        let r = ..n * 4;
        scalar::over2_shuffle_row(&cam[r], &layer[r], &top[r], &mut dst[r], map, reverse);
        return;
    }
    // SAFETY: as in `shuffle_row_masked`, for the four slices.
    unsafe {
        let m = _mm_loadu_si128(m.as_ptr() as *const __m128i);
        let or = _mm_loadu_si128(or.as_ptr() as *const __m128i);
        let opaque = _mm_set1_epi32(0xFF00_0000_u32 as i32);
        let (cp, lp, tp) = (cam.as_ptr(), layer.as_ptr(), top.as_ptr());
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            let t = _mm_loadu_si128(tp.add(s * 4) as *const __m128i);
            let v = if _mm_testc_si128(t, opaque) != 0 {
                t
            } else {
                let l = _mm_loadu_si128(lp.add(s * 4) as *const __m128i);
                let v = over4_lazy(cp.add(s * 4), l);
                if _mm_testz_si128(t, t) != 0 {
                    v
                } else {
                    crate::imaging::blend::sse41::over4(v, t)
                }
            };
            _mm_or_si128(_mm_shuffle_epi8(v, m), or)
        });
    }
}

/// Four layer pixels `l` over the four camera pixels at `cam`, reading the
/// camera only when needed: a transparent block is the camera's, an opaque
/// one (every alpha 255) the layer's, bit for bit what `over4` gives.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `cam` points at 16 readable
/// bytes.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn over4_lazy(cam: *const u8, l: __m128i) -> __m128i {
    let opaque = _mm_set1_epi32(0xFF00_0000_u32 as i32);
    // SAFETY: the caller's contract; the CPU features are enabled.
    unsafe {
        if _mm_testz_si128(l, l) != 0 {
            _mm_loadu_si128(cam as *const __m128i)
        } else if _mm_testc_si128(l, opaque) != 0 {
            l
        } else {
            crate::imaging::blend::sse41::over4(_mm_loadu_si128(cam as *const __m128i), l)
        }
    }
}

/// SSE4.1 version of `scalar::pack16_row`: four pixels per block, the
/// channel arithmetic of `super::Pack16Lanes` in `f32` lanes (the same
/// operations in the same order as `scalar::pack16_channel`, so the same
/// values), the tail in scalar.
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn pack16_row(src: &[u8], dst: &mut [u8], k: &super::Pack16Lanes, reverse: bool) {
    let n = (src.len() / 4).min(dst.len() / 2);
    let blocks = n / 4;
    // SAFETY: block `b` reads source pixels 4b..4b+4 and writes destination
    // pixels j..j+4 with j = 4b or n - 4b - 4, all below `n`; SSE4.1 is
    // enabled for this function.
    unsafe {
        let byte = _mm_set1_epi32(0xFF);
        let fixed = _mm_set1_epi32(k.fixed as i32);
        let mul = k.mul.map(|m| _mm_set1_ps(m));
        let inv = k.inv.map(|m| _mm_set1_ps(m));
        let max = k.max.map(|m| _mm_set1_epi32(m));
        let shift = k.shift.map(|s| _mm_cvtsi32_si128(s as i32));
        let add = k.add.map(|a| _mm_loadu_ps(a.as_ptr()));
        for b in 0..blocks {
            let s = b * 4;
            let v = _mm_loadu_si128(src.as_ptr().add(s * 4) as *const __m128i);
            let chans = [
                _mm_and_si128(v, byte),
                _mm_and_si128(_mm_srli_epi32::<8>(v), byte),
                _mm_and_si128(_mm_srli_epi32::<16>(v), byte),
            ];
            let mut out = fixed;
            for (ch, c) in chans.into_iter().enumerate() {
                let u = _mm_add_ps(_mm_mul_ps(_mm_cvtepi32_ps(c), mul[ch]), add[ch]);
                let q = _mm_min_epi32(_mm_cvttps_epi32(_mm_mul_ps(u, inv[ch])), max[ch]);
                out = _mm_or_si128(out, _mm_sll_epi32(q, shift[ch]));
            }
            let p = _mm_packus_epi32(out, out);
            let (p, j) = if reverse {
                (_mm_shufflelo_epi16::<0x1B>(p), n - s - 4)
            } else {
                (p, s)
            };
            _mm_storel_epi64(dst.as_mut_ptr().add(j * 2) as *mut __m128i, p);
        }
    }
    // The tail pixels (the row's last forwards, its first when mirrored);
    // the tail starts a multiple of four pixels in, so its lanes match.
    let rest = n - blocks * 4;
    let d = if reverse {
        &mut dst[..rest * 2]
    } else {
        &mut dst[blocks * 4 * 2..n * 2]
    };
    scalar::pack16_row(&src[blocks * 4 * 4..n * 4], d, k, reverse);
}

/// SSSE3 version of `scalar::bytes24_row`: four pixels per `pshufb` into
/// 12 bytes, stored as 8 + 4 bytes (a 16-byte store would overwrite the
/// next block, which mirrored rows have written already); the tail in
/// scalar.
///
/// # Safety
/// The CPU must support SSSE3.
#[target_feature(enable = "ssse3")]
pub unsafe fn bytes24_row(src: &[u8], dst: &mut [u8], map: [u8; 3], reverse: bool) {
    let n = (src.len() / 4).min(dst.len() / 3);
    let blocks = n / 4;
    let mut m = [-128i8; 16];
    for p in 0..4 {
        let sp = if reverse { 3 - p } else { p };
        for (j, &s) in map.iter().enumerate() {
            m[p * 3 + j] = (sp * 4 + s as usize) as i8;
        }
    }
    // SAFETY: block `b` reads source pixels 4b..4b+4 and writes the 12
    // bytes of destination pixels j..j+4 with j = 4b or n - 4b - 4, all
    // below `n`; SSSE3 is enabled for this function.
    unsafe {
        let mask = _mm_loadu_si128(m.as_ptr() as *const __m128i);
        for b in 0..blocks {
            let s = b * 4;
            let v = _mm_loadu_si128(src.as_ptr().add(s * 4) as *const __m128i);
            let p = _mm_shuffle_epi8(v, mask);
            let j = if reverse { n - s - 4 } else { s };
            let d = dst.as_mut_ptr().add(j * 3);
            _mm_storel_epi64(d as *mut __m128i, p);
            let hi = _mm_cvtsi128_si32(_mm_srli_si128::<8>(p));
            std::ptr::write_unaligned(d.add(8) as *mut i32, hi);
        }
    }
    let (s, d) = (&src[blocks * 16..n * 4], &mut dst[..n * 3]);
    let rest = n - blocks * 4;
    // The tail pixels: the last `rest` of the row forwards, the first
    // `rest` when mirrored.
    let d = if reverse {
        &mut d[..rest * 3]
    } else {
        &mut d[blocks * 12..]
    };
    scalar::bytes24_row(s, d, map, reverse);
}
