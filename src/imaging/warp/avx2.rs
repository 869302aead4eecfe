//! AVX2 bilinear sampling: the arithmetic of `sse41.rs` (`pmaddubsw` on
//! interleaved, biased tap pairs, one `pmulhrsw` for the vertical step)
//! on 256-bit registers, eight output pixels per iteration; identical
//! output to `scalar.rs`.
//!
//! The checked row kernel (taps possibly outside the image, used only on
//! the crop's edge, by the dense reference and by transitions) is the
//! SSE4.1 one: its per-pixel branches, not the arithmetic, bound it.

use std::arch::x86_64::*;

use super::sse41;
use crate::imaging::RgbaView;

/// AVX2 row kernel (see `super::sample_row`).
///
/// # Safety
/// The CPU must support AVX2; `out.len() == coords.len() * 2` and `src.data`
/// covers `src.height` rows of `src.stride` bytes (the last row at least
/// `src.width * 4`).
#[target_feature(enable = "avx2")]
pub unsafe fn sample_row(src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    // SAFETY: every AVX2 CPU has SSE4.1 and SSSE3; same contract.
    unsafe { sse41::sample_row(src, coords, out) }
}

/// The 8 bytes at `a`, `b` (low lane) and `c`, `d` (high lane), in that
/// order.
///
/// # Safety
/// The CPU must support AVX2; each pointer must be readable for 8 bytes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load_quad(a: *const u8, b: *const u8, c: *const u8, d: *const u8) -> __m256i {
    // SAFETY: the caller guarantees the four 8-byte reads (unaligned).
    unsafe {
        let lo = _mm_castpd_si128(_mm_loadh_pd(
            _mm_castsi128_pd(_mm_loadl_epi64(a as *const __m128i)),
            b as *const f64,
        ));
        let hi = _mm_castpd_si128(_mm_loadh_pd(
            _mm_castsi128_pd(_mm_loadl_epi64(c as *const __m128i)),
            d as *const f64,
        ));
        _mm256_inserti128_si256(_mm256_castsi128_si256(lo), hi, 1)
    }
}

/// AVX2 version of `scalar::sample_run_inside`: eight pixels per iteration,
/// no per-pixel branch.
///
/// # Safety
/// The CPU must support AVX2; `src.data` covers `src.height` rows of
/// `src.stride` bytes; every coordinate `c + k * step`, `k < out.len() / 4`,
/// has its integer part in `[0, width - 2] x [0, height - 2]` (no i32
/// overflow along the way).
#[inline]
#[target_feature(enable = "avx2")]
pub unsafe fn sample_run_inside(src: &RgbaView<'_>, c: [i32; 2], step: [i32; 2], out: &mut [u8]) {
    let interleave = _mm256_setr_epi8(
        0, 4, 1, 5, 2, 6, 3, 7, 8, 12, 9, 13, 10, 14, 11, 15, 0, 4, 1, 5, 2, 6, 3, 7, 8, 12, 9, 13,
        10, 14, 11, 15,
    );
    // Per 128-bit lane: the low words of i32 lanes 0 and 1 (2 and 3), each
    // over four words.
    let splat01 = _mm256_setr_epi8(
        0, 1, 0, 1, 0, 1, 0, 1, 4, 5, 4, 5, 4, 5, 4, 5, 0, 1, 0, 1, 0, 1, 0, 1, 4, 5, 4, 5, 4, 5,
        4, 5,
    );
    let splat23 = _mm256_setr_epi8(
        8, 9, 8, 9, 8, 9, 8, 9, 12, 13, 12, 13, 12, 13, 12, 13, 8, 9, 8, 9, 8, 9, 8, 9, 12, 13, 12,
        13, 12, 13, 12, 13,
    );
    let bias = _mm256_set1_epi8(-128);
    let round = _mm256_set1_epi16(16384 + 64);
    let m127 = _mm256_set1_epi32(127);
    let one = _mm256_set1_epi32(128);
    let n = out.len() / 4;
    let base = src.data.as_ptr();
    let stride = src.stride;
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let off_x = _mm256_mullo_epi32(lane, _mm256_set1_epi32(step[0]));
    let off_y = _mm256_mullo_epi32(lane, _mm256_set1_epi32(step[1]));
    let (mut cx, mut cy) = (c[0], c[1]);
    let addr = |x: i32, y: i32| (y >> 16) as usize * stride + (x >> 16) as usize * 4;
    let blend = |top: __m256i, bot: __m256i, w: __m256i, f: __m256i| {
        let t = _mm256_xor_si256(_mm256_shuffle_epi8(top, interleave), bias);
        let b = _mm256_xor_si256(_mm256_shuffle_epi8(bot, interleave), bias);
        let ht = _mm256_maddubs_epi16(w, t);
        let hb = _mm256_maddubs_epi16(w, b);
        let v = _mm256_add_epi16(ht, _mm256_mulhrs_epi16(_mm256_sub_epi16(hb, ht), f));
        _mm256_srli_epi16(_mm256_add_epi16(v, round), 7)
    };
    // Byte offsets of eight pixels in one `pmaddwd` (`x * 4 + y * stride`
    // on the 16-bit integer parts) when the stride and the row index fit
    // i16.
    let madd = stride < 1 << 15 && src.height <= 1 << 15;
    let mw = _mm256_set1_epi32(4 | (stride as i32) << 16);
    let mut vx = _mm256_add_epi32(_mm256_set1_epi32(cx), off_x);
    let mut vy = _mm256_add_epi32(_mm256_set1_epi32(cy), off_y);
    let (sx8, sy8) = (
        _mm256_set1_epi32(step[0].wrapping_mul(8)),
        _mm256_set1_epi32(step[1].wrapping_mul(8)),
    );
    let mut i = 0;
    while i + 8 <= n {
        let fx = _mm256_and_si256(_mm256_srli_epi32(vx, 9), m127);
        let fy = _mm256_slli_epi32(_mm256_and_si256(_mm256_srli_epi32(vy, 9), m127), 8);
        let wx = _mm256_or_si256(_mm256_sub_epi32(one, fx), _mm256_slli_epi32(fx, 8));
        let o = if madd {
            // Every coordinate is non-negative and below 2^31 (inside the
            // view), so its high word is the row and `>> 16` the column.
            let xy = _mm256_blend_epi16(_mm256_srli_epi32(vx, 16), vy, 0xAA);
            let off = _mm256_madd_epi16(xy, mw);
            let (l, h) = (
                _mm256_castsi256_si128(off),
                _mm256_extracti128_si256(off, 1),
            );
            let q = [
                _mm_cvtsi128_si64(l) as u64,
                _mm_extract_epi64(l, 1) as u64,
                _mm_cvtsi128_si64(h) as u64,
                _mm_extract_epi64(h, 1) as u64,
            ];
            let mut o = [0usize; 8];
            for (pair, w) in o.chunks_exact_mut(2).zip(q) {
                pair[0] = w as u32 as usize;
                pair[1] = (w >> 32) as usize;
            }
            o
        } else {
            let mut o = [0usize; 8];
            let (mut x, mut y) = (cx, cy);
            for a in o.iter_mut() {
                *a = addr(x, y);
                x = x.wrapping_add(step[0]);
                y = y.wrapping_add(step[1]);
            }
            o
        };
        // SAFETY: the caller guarantees every pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so its 8-byte reads of rows y and
        // y + 1 lie within the view; the store writes pixels i..i + 8.
        unsafe {
            let p = o.map(|a| base.add(a));
            let q = p.map(|a| a.add(stride));
            // Pixels 0, 1 | 4, 5 and 2, 3 | 6, 7: after the per-lane pack
            // the lanes hold pixels 0..4 and 4..8 in order.
            let ra = blend(
                load_quad(p[0], p[1], p[4], p[5]),
                load_quad(q[0], q[1], q[4], q[5]),
                _mm256_shuffle_epi8(wx, splat01),
                _mm256_shuffle_epi8(fy, splat01),
            );
            let rb = blend(
                load_quad(p[2], p[3], p[6], p[7]),
                load_quad(q[2], q[3], q[6], q[7]),
                _mm256_shuffle_epi8(wx, splat23),
                _mm256_shuffle_epi8(fy, splat23),
            );
            _mm256_storeu_si256(
                out.as_mut_ptr().add(i * 4) as *mut __m256i,
                _mm256_packus_epi16(ra, rb),
            );
        }
        vx = _mm256_add_epi32(vx, sx8);
        vy = _mm256_add_epi32(vy, sy8);
        cx = cx.wrapping_add(step[0].wrapping_mul(8));
        cy = cy.wrapping_add(step[1].wrapping_mul(8));
        i += 8;
    }
    if i < n {
        // SAFETY: AVX2 implies SSE4.1 and SSSE3; the remaining pixels meet
        // the same contract.
        unsafe { sse41::sample_run_inside(src, [cx, cy], step, &mut out[i * 4..n * 4]) };
    }
}

/// Samples consecutive cells of one row, from cell `i` at offset `t0`,
/// `out.len() / 4` pixels in all, each cell's run through
/// `sample_run_inside`.
///
/// # Safety
/// The CPU must support AVX2; every cell the span touches is `CELL_INSIDE` in `plan.cells` for
/// the classes of the grid `plan` comes from, `0 <= t0 < plan.cell`, and
/// the span ends within its last cell; `src.data` covers `src.height` rows
/// of `src.stride` bytes.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn sample_cells_inside(
    src: &RgbaView<'_>,
    plan: &super::RowPlan<'_>,
    mut i: usize,
    mut t0: i32,
    out: &mut [u8],
) {
    let n = out.len() / 4;
    let c = plan.cell;
    let mut p = 0;
    while p < n {
        let run = ((c - t0).max(1) as usize).min(n - p);
        let (l, st) = plan.cell_run(i);
        let start = [
            l[0].wrapping_add(st[0].wrapping_mul(t0)),
            l[1].wrapping_add(st[1].wrapping_mul(t0)),
        ];
        // SAFETY: the pixels of this cell's run have their taps inside
        // the view (the caller's contract); same CPU features.
        unsafe { sample_run_inside(src, start, st, &mut out[p * 4..(p + run) * 4]) };
        p += run;
        i += 1;
        t0 = 0;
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
        sample_run_inside,
        sample_cells_inside
    )
}
