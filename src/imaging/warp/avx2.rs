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

/// Pixels `lo` (low lane) and `hi` (high lane) of a run: their 2x2 taps
/// start at those pointers (row pitch `stride`); the weights are broadcast
/// per lane. Returns the rounded channel sums as i32.
///
/// # Safety
/// The CPU must support AVX2; `lo`, `hi`, `lo + stride` and `hi + stride`
/// must each be readable for 8 bytes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pair(
    lo: *const u8,
    hi: *const u8,
    stride: usize,
    wt: __m256i,
    wb: __m256i,
    mask: __m256i,
    round: __m256i,
) -> __m256i {
    // SAFETY: the caller guarantees the four 8-byte reads.
    let (top, bot) = unsafe {
        (
            _mm256_inserti128_si256(
                _mm256_castsi128_si256(_mm_loadl_epi64(lo as *const __m128i)),
                _mm_loadl_epi64(hi as *const __m128i),
                1,
            ),
            _mm256_inserti128_si256(
                _mm256_castsi128_si256(_mm_loadl_epi64(lo.add(stride) as *const __m128i)),
                _mm_loadl_epi64(hi.add(stride) as *const __m128i),
                1,
            ),
        )
    };
    let a = _mm256_madd_epi16(_mm256_shuffle_epi8(top, mask), wt);
    let b = _mm256_madd_epi16(_mm256_shuffle_epi8(bot, mask), wb);
    _mm256_srai_epi32(_mm256_add_epi32(_mm256_add_epi32(a, b), round), 14)
}

/// AVX2 version of `scalar::sample_run_inside`: eight pixels per iteration,
/// weights of all eight in one 256-bit pass, pixels `p` and `p + 4` sharing
/// one 256-bit multiply-add; no per-pixel branch.
///
/// # Safety
/// The CPU must support AVX2; `src.data` covers `src.height` rows of
/// `src.stride` bytes; every coordinate `c + k * step`, `k < out.len() / 4`,
/// has its integer part in `[0, width - 2] x [0, height - 2]` (no i32
/// overflow along the way).
#[target_feature(enable = "avx2")]
pub unsafe fn sample_run_inside(src: &RgbaView<'_>, c: [i32; 2], step: [i32; 2], out: &mut [u8]) {
    // SAFETY: plain load of a 16-byte array.
    let mask = unsafe { _mm_loadu_si128(INTERLEAVE.as_ptr() as *const __m128i) };
    let mask = _mm256_broadcastsi128_si256(mask);
    let n = out.len() / 4;
    let base = src.data.as_ptr();
    let stride = src.stride;
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let off_x = _mm256_mullo_epi32(lane, _mm256_set1_epi32(step[0]));
    let off_y = _mm256_mullo_epi32(lane, _mm256_set1_epi32(step[1]));
    let m127 = _mm256_set1_epi32(127);
    let one = _mm256_set1_epi32(128);
    let round = _mm256_set1_epi32(1 << 13);
    let (mut cx, mut cy) = (c[0], c[1]);
    let addr = |x: i32, y: i32| (y >> 16) as usize * stride + (x >> 16) as usize * 4;
    let mut k = 0;
    while k + 8 <= n {
        let vx = _mm256_add_epi32(_mm256_set1_epi32(cx), off_x);
        let vy = _mm256_add_epi32(_mm256_set1_epi32(cy), off_y);
        let fx = _mm256_and_si256(_mm256_srai_epi32(vx, 9), m127);
        let fy = _mm256_and_si256(_mm256_srai_epi32(vy, 9), m127);
        let (gx, gy) = (_mm256_sub_epi32(one, fx), _mm256_sub_epi32(one, fy));
        // Factors at most 128, products at most 2^14: 16-bit multiplies of
        // the low halves are exact.
        let wt = _mm256_or_si256(
            _mm256_mullo_epi16(gx, gy),
            _mm256_slli_epi32(_mm256_mullo_epi16(fx, gy), 16),
        );
        let wb = _mm256_or_si256(
            _mm256_mullo_epi16(gx, fy),
            _mm256_slli_epi32(_mm256_mullo_epi16(fx, fy), 16),
        );
        let mut o = [0usize; 8];
        let (mut x, mut y) = (cx, cy);
        for a in o.iter_mut() {
            *a = addr(x, y);
            x = x.wrapping_add(step[0]);
            y = y.wrapping_add(step[1]);
        }
        // SAFETY: the caller guarantees every pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so its 8-byte reads of rows y and
        // y + 1 lie within the view.
        let r0 = unsafe {
            pair(
                base.add(o[0]),
                base.add(o[4]),
                stride,
                _mm256_shuffle_epi32(wt, 0x00),
                _mm256_shuffle_epi32(wb, 0x00),
                mask,
                round,
            )
        };
        // SAFETY: the caller guarantees every pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so its 8-byte reads of rows y and
        // y + 1 lie within the view.
        let r1 = unsafe {
            pair(
                base.add(o[1]),
                base.add(o[1 + 4]),
                stride,
                _mm256_shuffle_epi32(wt, 0x55),
                _mm256_shuffle_epi32(wb, 0x55),
                mask,
                round,
            )
        };
        // SAFETY: the caller guarantees every pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so its 8-byte reads of rows y and
        // y + 1 lie within the view.
        let r2 = unsafe {
            pair(
                base.add(o[2]),
                base.add(o[2 + 4]),
                stride,
                _mm256_shuffle_epi32(wt, 0xAA),
                _mm256_shuffle_epi32(wb, 0xAA),
                mask,
                round,
            )
        };
        // SAFETY: the caller guarantees every pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so its 8-byte reads of rows y and
        // y + 1 lie within the view.
        let r3 = unsafe {
            pair(
                base.add(o[3]),
                base.add(o[3 + 4]),
                stride,
                _mm256_shuffle_epi32(wt, 0xFF),
                _mm256_shuffle_epi32(wb, 0xFF),
                mask,
                round,
            )
        };
        // Low lane: pixels 0..4 in order, high lane: 4..8.
        let v = _mm256_packus_epi16(_mm256_packs_epi32(r0, r1), _mm256_packs_epi32(r2, r3));
        // SAFETY: out holds pixels k..k + 8.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(k * 4) as *mut __m256i, v) };
        cx = cx.wrapping_add(step[0].wrapping_mul(8));
        cy = cy.wrapping_add(step[1].wrapping_mul(8));
        k += 8;
    }
    if k < n {
        scalar::sample_run_inside(src, [cx, cy], step, &mut out[k * 4..n * 4]);
    }
}

/// AVX2 row driver of `Resampler::resample` (see `drive_row!`).
///
/// # Safety
/// The CPU must support AVX2; `src.data` covers `src.height` rows of
/// `src.stride` bytes.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn resample_row(
    plan: &super::RowPlan<'_>,
    src: &RgbaView<'_>,
    out: &mut [u8],
    scratch: &mut [i32],
) {
    drive_row!(
        plan,
        src,
        out,
        scratch,
        crate::imaging::SimdLevel::Avx2,
        sample_run_inside
    )
}
