//! AVX2 bilinear sampling: eight output pixels per iteration, two pixels per
//! 256-bit register (one per lane); identical arithmetic to `scalar.rs`.

use std::arch::x86_64::*;

use super::scalar;
use crate::imaging::RgbaView;

/// Reorders `[p0 | p1]` (8 bytes) per lane into `r0 r1 g0 g1 b0 b1 a0 a1`.
const SHUF: [i8; 16] = [0, 4, 1, 5, 2, 6, 3, 7, 8, 12, 9, 13, 10, 14, 11, 15];

/// Tap pairs of one pixel as two 8-byte halves `(top, bottom)` packed in the
/// low 64 bits of each value, plus its weight words.
///
/// # Safety
/// The CPU must support AVX2; `src` meets `super::sample_row`'s contract.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pixel_taps(src: &RgbaView<'_>, cx: i32, cy: i32) -> (u64, u64, i32, i32) {
    let (x, fx) = scalar::split(cx);
    let (y, fy) = scalar::split(cy);
    let w = scalar::weights(fx, fy);
    let (wt, wb) = (w[0] | (w[1] << 16), w[2] | (w[3] << 16));
    if scalar::is_inside(x, y, src.width, src.height) {
        let i = y as usize * src.stride + x as usize * 4;
        // SAFETY: is_inside guarantees both 8-byte reads lie within rows y
        // and y + 1 of the view.
        unsafe {
            let p = src.data.as_ptr().add(i);
            (
                (p as *const u64).read_unaligned(),
                (p.add(src.stride) as *const u64).read_unaligned(),
                wt,
                wb,
            )
        }
    } else if scalar::is_outside(x, y, src.width, src.height) {
        (0, 0, 0, 0)
    } else {
        let t = scalar::taps(src, x, y);
        (
            t[0] as u64 | (t[1] as u64) << 32,
            t[2] as u64 | (t[3] as u64) << 32,
            wt,
            wb,
        )
    }
}

/// Two pixels' accumulators, `[pixel a | pixel b]`, 4 x i32 each.
///
/// # Safety
/// The CPU must support AVX2; `src` meets `super::sample_row`'s contract.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pair_acc(src: &RgbaView<'_>, c: &[i32], shuf: __m128i) -> __m256i {
    // SAFETY: AVX2 is enabled for this function.
    let (a, b) = unsafe { (pixel_taps(src, c[0], c[1]), pixel_taps(src, c[2], c[3])) };
    let top = _mm_shuffle_epi8(_mm_set_epi64x(b.0 as i64, a.0 as i64), shuf);
    let bot = _mm_shuffle_epi8(_mm_set_epi64x(b.1 as i64, a.1 as i64), shuf);
    let top = _mm256_cvtepu8_epi16(top);
    let bot = _mm256_cvtepu8_epi16(bot);
    let wt = _mm256_setr_epi32(a.2, a.2, a.2, a.2, b.2, b.2, b.2, b.2);
    let wb = _mm256_setr_epi32(a.3, a.3, a.3, a.3, b.3, b.3, b.3, b.3);
    let s = _mm256_add_epi32(_mm256_madd_epi16(top, wt), _mm256_madd_epi16(bot, wb));
    _mm256_srai_epi32(_mm256_add_epi32(s, _mm256_set1_epi32(1 << 13)), 14)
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
    let shuf = unsafe { _mm_loadu_si128(SHUF.as_ptr() as *const __m128i) };
    let perm = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let n = coords.len() / 2;
    let mut k = 0;
    while k + 8 <= n {
        let c = &coords[k * 2..k * 2 + 16];
        // SAFETY: AVX2 is enabled for this function; src meets the contract.
        let (ab, cd, ef, gh) = unsafe {
            (
                pair_acc(src, &c[0..4], shuf),
                pair_acc(src, &c[4..8], shuf),
                pair_acc(src, &c[8..12], shuf),
                pair_acc(src, &c[12..16], shuf),
            )
        };
        // packs: lane0 [a c], lane1 [b d]; packus: lane0 [a c e g], lane1 [b d f h].
        let v = _mm256_packus_epi16(_mm256_packs_epi32(ab, cd), _mm256_packs_epi32(ef, gh));
        let v = _mm256_permutevar8x32_epi32(v, perm);
        // SAFETY: out has 4 bytes per pixel, and pixels k..k+8 exist.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(k * 4) as *mut __m256i, v) };
        k += 8;
    }
    while k < n {
        let px = scalar::sample_px(src, coords[k * 2], coords[k * 2 + 1]);
        out[k * 4..k * 4 + 4].copy_from_slice(&px);
        k += 1;
    }
}
