//! AVX2 unscaled 32-bit row conversion, with the garment (and text)
//! composited on the way for the fused pass.
//!
//! Memory, not arithmetic, bounds these rows (a 640x480 frame is 1.2 MB in
//! and 1.2 MB out, more than Zen 1's 512 kB L2), so every kernel walks the
//! source forwards, also when mirroring (the destination is then written
//! backwards): consecutive rows read one ascending stream the hardware
//! prefetcher follows. The last, partial block of a row overlaps the one
//! before it (the same bytes written twice) instead of a scalar tail.
//! Non-temporal stores were measured and rejected: 2.7 times slower here
//! (`hardware-notes/benchmarks-x86_64.md`).
//!
//! Rows shorter than one block take the scalar reference.

use std::arch::x86_64::*;

use super::scalar;

/// Runs `$block` (an expression of the source pixel index `$s` giving the
/// eight converted pixels in destination order) over a row of `$n`
/// pixels into `$dst` (`*mut u8`). Needs `$n >= 8`.
macro_rules! row_blocks {
    ($n:expr, $dst:expr, $reverse:expr, |$s:ident| $block:expr) => {{
        let (n, dst, reverse): (usize, *mut u8, bool) = ($n, $dst, $reverse);
        let mut $s = 0usize;
        while $s + 8 <= n {
            let v = $block;
            let j = if reverse { n - $s - 8 } else { $s };
            _mm256_storeu_si256(dst.add(j * 4) as *mut __m256i, v);
            $s += 8;
        }
        if $s < n {
            // The last block, overlapping the one before: the same bytes
            // twice instead of a scalar tail.
            let $s = n - 8;
            let v = $block;
            let j = if reverse { 0 } else { n - 8 };
            _mm256_storeu_si256(dst.add(j * 4) as *mut __m256i, v);
        }
    }};
}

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
/// precomputed (`map` serves rows under 8 pixels).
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
    let n = src.len().min(dst.len()) / 4;
    if n < 8 {
        scalar::shuffle_row(&src[..n * 4], &mut dst[..n * 4], map, reverse);
        return;
    }
    // SAFETY: 16-byte arrays; every block reads source pixels s..s+8 and
    // writes destination pixels at(s)..at(s)+8 with s + 8 <= n, inside both
    // slices; AVX2 is enabled for this function.
    unsafe {
        let m = _mm256_broadcastsi128_si256(_mm_loadu_si128(m.as_ptr() as *const __m128i));
        let or = _mm256_broadcastsi128_si256(_mm_loadu_si128(or.as_ptr() as *const __m128i));
        let sp = src.as_ptr();
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            _mm256_or_si256(_mm256_shuffle_epi8(load8(sp.add(s * 4), reverse), m), or)
        });
    }
}

/// AVX2 version of `super::over_shuffle_row`: eight pixels per block,
/// `blend::avx2::over8` (where needed) then the byte shuffle.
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
/// precomputed (`map` serves rows under 8 pixels).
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
    let n = cam.len().min(layer.len()).min(dst.len()) / 4;
    if n < 8 {
        let r = ..n * 4;
        scalar::over_shuffle_row(&cam[r], &layer[r], &mut dst[r], map, reverse);
        return;
    }
    // SAFETY: as in `shuffle_row_masked`, for the three slices.
    unsafe {
        let m = _mm256_broadcastsi128_si256(_mm_loadu_si128(m.as_ptr() as *const __m128i));
        let or = _mm256_broadcastsi128_si256(_mm_loadu_si128(or.as_ptr() as *const __m128i));
        let (cp, lp) = (cam.as_ptr(), layer.as_ptr());
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            let l = load8(lp.add(s * 4), reverse);
            let v = over8_lazy(cp.add(s * 4), l, reverse);
            _mm256_or_si256(_mm256_shuffle_epi8(v, m), or)
        });
    }
}

/// AVX2 version of `super::over2_shuffle_row` with the mask of
/// `super::shuffle_mask(map, reverse)` precomputed: `layer` over the
/// camera, `top` over that, then the byte shuffle.
///
/// # Safety
/// The CPU must support AVX2; `cam`, `layer`, `top` and `dst` have the
/// same length, a multiple of 4.
#[allow(clippy::too_many_arguments)]
#[target_feature(enable = "avx2")]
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
    if n < 8 {
        let r = ..n * 4;
        scalar::over2_shuffle_row(&cam[r], &layer[r], &top[r], &mut dst[r], map, reverse);
        return;
    }
    // SAFETY: as in `shuffle_row_masked`, for the four slices.
    unsafe {
        let m = _mm256_broadcastsi128_si256(_mm_loadu_si128(m.as_ptr() as *const __m128i));
        let or = _mm256_broadcastsi128_si256(_mm_loadu_si128(or.as_ptr() as *const __m128i));
        let opaque = _mm256_set1_epi32(0xFF00_0000_u32 as i32);
        let (cp, lp, tp) = (cam.as_ptr(), layer.as_ptr(), top.as_ptr());
        row_blocks!(n, dst.as_mut_ptr(), reverse, |s| {
            let t = load8(tp.add(s * 4), reverse);
            let v = if _mm256_testc_si256(t, opaque) != 0 {
                t
            } else {
                let l = load8(lp.add(s * 4), reverse);
                let v = over8_lazy(cp.add(s * 4), l, reverse);
                if _mm256_testz_si256(t, t) != 0 {
                    v
                } else {
                    crate::imaging::blend::avx2::over8(v, t)
                }
            };
            _mm256_or_si256(_mm256_shuffle_epi8(v, m), or)
        });
    }
}

/// Eight layer pixels `l` over the eight camera pixels at `cam` (loaded as
/// `load8(cam, reverse)`), reading the camera only when needed: a
/// transparent block is the camera's, an opaque one (every alpha 255) the
/// layer's, bit for bit what `over8` gives for them. The garment's inside
/// is opaque and much of its box transparent, so `over8` runs on the
/// edges only.
///
/// # Safety
/// The CPU must support AVX2; `cam` points at 32 readable bytes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn over8_lazy(cam: *const u8, l: __m256i, reverse: bool) -> __m256i {
    let opaque = _mm256_set1_epi32(0xFF00_0000_u32 as i32);
    // SAFETY: the caller's contract; AVX2 is enabled.
    unsafe {
        if _mm256_testz_si256(l, l) != 0 {
            load8(cam, reverse)
        } else if _mm256_testc_si256(l, opaque) != 0 {
            l
        } else {
            crate::imaging::blend::avx2::over8(load8(cam, reverse), l)
        }
    }
}

/// Eight pixels from `p`; with `reverse` the two 128-bit halves swapped
/// (the mask then reverses four pixels per lane). Two 128-bit loads
/// instead of a lane permute: `vperm2i128` is 8 uops on Zen 1 (Agner Fog,
/// instruction tables), a 128-bit insert from memory one or two.
///
/// # Safety
/// The CPU must support AVX2; `p` points at 32 readable bytes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load8(p: *const u8, reverse: bool) -> __m256i {
    // SAFETY: 32 readable bytes at `p` (the caller's contract).
    unsafe {
        if reverse {
            let hi = _mm_loadu_si128(p as *const __m128i);
            let lo = _mm_loadu_si128(p.add(16) as *const __m128i);
            _mm256_inserti128_si256(_mm256_castsi128_si256(lo), hi, 1)
        } else {
            _mm256_loadu_si256(p as *const __m256i)
        }
    }
}

/// AVX2 version of `scalar::pack16_row`: eight pixels per block (the
/// four-lane dither pattern twice), the same `f32` operations as
/// `scalar::pack16_channel`, the tail in scalar.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub unsafe fn pack16_row(src: &[u8], dst: &mut [u8], k: &super::Pack16Lanes, reverse: bool) {
    let n = (src.len() / 4).min(dst.len() / 2);
    let blocks = n / 8;
    // SAFETY: block `b` reads source pixels 8b..8b+8 and writes destination
    // pixels j..j+8 with j = 8b or n - 8b - 8, all below `n`; AVX2 is
    // enabled for this function.
    unsafe {
        let byte = _mm256_set1_epi32(0xFF);
        let fixed = _mm256_set1_epi32(k.fixed as i32);
        let mul = k.mul.map(|m| _mm256_set1_ps(m));
        let inv = k.inv.map(|m| _mm256_set1_ps(m));
        let max = k.max.map(|m| _mm256_set1_epi32(m));
        let shift = k.shift.map(|s| _mm_cvtsi32_si128(s as i32));
        let add = k.add.map(|a| {
            let h = _mm_loadu_ps(a.as_ptr());
            _mm256_set_m128(h, h)
        });
        // Eight 16-bit values reversed.
        let rev = _mm_setr_epi8(14, 15, 12, 13, 10, 11, 8, 9, 6, 7, 4, 5, 2, 3, 0, 1);
        for b in 0..blocks {
            let s = b * 8;
            let v = _mm256_loadu_si256(src.as_ptr().add(s * 4) as *const __m256i);
            let chans = [
                _mm256_and_si256(v, byte),
                _mm256_and_si256(_mm256_srli_epi32::<8>(v), byte),
                _mm256_and_si256(_mm256_srli_epi32::<16>(v), byte),
            ];
            let mut out = fixed;
            for (ch, c) in chans.into_iter().enumerate() {
                let u = _mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(c), mul[ch]), add[ch]);
                let q = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_mul_ps(u, inv[ch])), max[ch]);
                out = _mm256_or_si256(out, _mm256_sll_epi32(q, shift[ch]));
            }
            let p = _mm_packus_epi32(
                _mm256_castsi256_si128(out),
                _mm256_extracti128_si256::<1>(out),
            );
            let (p, j) = if reverse {
                (_mm_shuffle_epi8(p, rev), n - s - 8)
            } else {
                (p, s)
            };
            _mm_storeu_si128(dst.as_mut_ptr().add(j * 2) as *mut __m128i, p);
        }
    }
    // The tail pixels (the row's last forwards, its first when mirrored);
    // the tail starts a multiple of four pixels in, so its lanes match.
    let rest = n - blocks * 8;
    let d = if reverse {
        &mut dst[..rest * 2]
    } else {
        &mut dst[blocks * 8 * 2..n * 2]
    };
    scalar::pack16_row(&src[blocks * 8 * 4..n * 4], d, k, reverse);
}
