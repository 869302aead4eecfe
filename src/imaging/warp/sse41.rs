//! SSE4.1 bilinear sampling, four output pixels per iteration, in the
//! 16-bit arithmetic `scalar.rs` defines: each pixel's tap pairs are loaded
//! as 8 bytes per row (two pixels per register), their channels
//! interleaved, biased by -128 and weighted horizontally with `pmaddubsw`
//! (`gx * (p0 - 128) + fx * (p1 - 128) = top - 16384`, no saturation since
//! the weights sum to 128); the vertical step is one `pmulhrsw` by
//! `fy << 8`, which is exactly `((bot - top) * fy + 64) >> 7`. The bias
//! cancels in the difference and is put back with the final rounding, so
//! the output equals the scalar reference bit for bit.

use std::arch::x86_64::*;

use super::scalar;
use crate::imaging::RgbaView;

/// The per-call constants of the kernels.
#[derive(Clone, Copy)]
struct Consts {
    /// Interleaves `[p0 | p1]` (8 bytes, twice) into `r0 r1 g0 g1 ...`.
    interleave: __m128i,
    /// Broadcasts the low 16 bits of i32 lanes 0 and 1 (2 and 3) over four
    /// words each.
    splat01: __m128i,
    splat23: __m128i,
    bias: __m128i,
    /// `16384 + 64`: the bias put back and the final rounding.
    round: __m128i,
    m127: __m128i,
    one: __m128i,
}

/// # Safety
/// The CPU must support SSE4.1 and SSSE3.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn consts() -> Consts {
    Consts {
        interleave: _mm_setr_epi8(0, 4, 1, 5, 2, 6, 3, 7, 8, 12, 9, 13, 10, 14, 11, 15),
        splat01: _mm_setr_epi8(0, 1, 0, 1, 0, 1, 0, 1, 4, 5, 4, 5, 4, 5, 4, 5),
        splat23: _mm_setr_epi8(8, 9, 8, 9, 8, 9, 8, 9, 12, 13, 12, 13, 12, 13, 12, 13),
        bias: _mm_set1_epi8(-128),
        round: _mm_set1_epi16(16384 + 64),
        m127: _mm_set1_epi32(127),
        one: _mm_set1_epi32(128),
    }
}

/// Horizontal weight words (`gx | fx << 8`) and vertical factors
/// (`fy << 8`) of four pixels at 16.16 coordinates `vx`, `vy`, one per
/// i32 lane.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn weights(vx: __m128i, vy: __m128i, k: &Consts) -> (__m128i, __m128i) {
    let fx = _mm_and_si128(_mm_srli_epi32(vx, 9), k.m127);
    let fy = _mm_and_si128(_mm_srli_epi32(vy, 9), k.m127);
    let wx = _mm_or_si128(_mm_sub_epi32(k.one, fx), _mm_slli_epi32(fx, 8));
    (wx, _mm_slli_epi32(fy, 8))
}

/// Two pixels from their tap rows (`top`, `bot`: `[p00 p10]` of pixel 0 in
/// the low 8 bytes, of pixel 1 in the high 8), weight bytes `w` and
/// vertical factors `f` broadcast per pixel; the two RGBA results as eight
/// u16 (0..=255).
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn blend2(top: __m128i, bot: __m128i, w: __m128i, f: __m128i, k: &Consts) -> __m128i {
    let t = _mm_xor_si128(_mm_shuffle_epi8(top, k.interleave), k.bias);
    let b = _mm_xor_si128(_mm_shuffle_epi8(bot, k.interleave), k.bias);
    let ht = _mm_maddubs_epi16(w, t);
    let hb = _mm_maddubs_epi16(w, b);
    let v = _mm_add_epi16(ht, _mm_mulhrs_epi16(_mm_sub_epi16(hb, ht), f));
    _mm_srli_epi16(_mm_add_epi16(v, k.round), 7)
}

/// Four pixels from their tap pairs (`top[i]`, `bot[i]`: 8 bytes each, as
/// u64 words) and weights, stored as 16 bytes at `out`.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `out` must be writable for 16
/// bytes.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn blend4(
    top: [__m128i; 2],
    bot: [__m128i; 2],
    wx: __m128i,
    fy: __m128i,
    k: &Consts,
    out: *mut u8,
) {
    let w01 = _mm_shuffle_epi8(wx, k.splat01);
    let w23 = _mm_shuffle_epi8(wx, k.splat23);
    let f01 = _mm_shuffle_epi8(fy, k.splat01);
    let f23 = _mm_shuffle_epi8(fy, k.splat23);
    // SAFETY: SSE4.1 and SSSE3 are enabled for this function.
    let (r01, r23) = unsafe {
        (
            blend2(top[0], bot[0], w01, f01, k),
            blend2(top[1], bot[1], w23, f23, k),
        )
    };
    // SAFETY: the caller guarantees 16 writable bytes.
    unsafe { _mm_storeu_si128(out as *mut __m128i, _mm_packus_epi16(r01, r23)) };
}

/// The 8 bytes at `a` in the low half and at `b` in the high half.
///
/// # Safety
/// The CPU must support SSE4.1; `a` and `b` must each be readable for 8
/// bytes.
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
unsafe fn load_pair(a: *const u8, b: *const u8) -> __m128i {
    // SAFETY: the caller guarantees both 8-byte reads (unaligned loads).
    unsafe {
        let lo = _mm_loadl_epi64(a as *const __m128i);
        _mm_castpd_si128(_mm_loadh_pd(_mm_castsi128_pd(lo), b as *const f64))
    }
}

/// The taps of one pixel at 16.16 `(cx, cy)` as `(top, bottom)` 8-byte
/// words, zero outside the image.
#[inline(always)]
fn checked_taps(src: &RgbaView<'_>, cx: i32, cy: i32) -> (u64, u64) {
    let x = cx >> 16;
    let y = cy >> 16;
    if scalar::is_inside(x, y, src.width, src.height) {
        let i = y as usize * src.stride + x as usize * 4;
        let j = i + src.stride;
        let word = |a: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&src.data[a..a + 8]);
            u64::from_le_bytes(b)
        };
        (word(i), word(j))
    } else if scalar::is_outside(x, y, src.width, src.height) {
        (0, 0)
    } else {
        let t = scalar::taps(src, x, y);
        (
            t[0] as u64 | (t[1] as u64) << 32,
            t[2] as u64 | (t[3] as u64) << 32,
        )
    }
}

/// SSE4.1 row kernel (see `super::sample_row`): coordinates anywhere, taps
/// outside the image read as zero.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `out.len() == coords.len() * 2`
/// and `src.data` covers `src.height` rows of `src.stride` bytes (the last
/// row at least `src.width * 4`).
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn sample_row(src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    // SAFETY: SSE4.1 and SSSE3 are enabled for this function.
    let k = unsafe { consts() };
    let n = coords.len() / 2;
    assert!(out.len() >= n * 4, "one RGBA pixel per coordinate pair");
    let base = src.data.as_ptr();
    let stride = src.stride;
    let mut i = 0;
    while i + 4 <= n {
        let c = &coords[i * 2..i * 2 + 8];
        let vx = _mm_setr_epi32(c[0], c[2], c[4], c[6]);
        let vy = _mm_setr_epi32(c[1], c[3], c[5], c[7]);
        let inside = (0..4)
            .all(|p| scalar::is_inside(c[2 * p] >> 16, c[2 * p + 1] >> 16, src.width, src.height));
        let (top, bot) = if inside {
            let p = [0, 1, 2, 3].map(|p| {
                let (x, y) = ((c[2 * p] >> 16) as usize, (c[2 * p + 1] >> 16) as usize);
                // SAFETY: `is_inside` (checked above) puts the pixel's taps
                // inside the view, whose data covers its size.
                unsafe { base.add(y * stride + x * 4) }
            });
            // SAFETY: each pixel's 2x2 taps lie inside the view (checked
            // above): both 8-byte reads of rows y and y + 1 are in bounds.
            unsafe {
                (
                    [load_pair(p[0], p[1]), load_pair(p[2], p[3])],
                    [
                        load_pair(p[0].add(stride), p[1].add(stride)),
                        load_pair(p[2].add(stride), p[3].add(stride)),
                    ],
                )
            }
        } else {
            let t = [
                checked_taps(src, c[0], c[1]),
                checked_taps(src, c[2], c[3]),
                checked_taps(src, c[4], c[5]),
                checked_taps(src, c[6], c[7]),
            ];
            let pair = |a: u64, b: u64| _mm_set_epi64x(b as i64, a as i64);
            (
                [pair(t[0].0, t[1].0), pair(t[2].0, t[3].0)],
                [pair(t[0].1, t[1].1), pair(t[2].1, t[3].1)],
            )
        };
        // SAFETY: SSE4.1 and SSSE3 are enabled; out holds pixels i..i + 4
        // (asserted above).
        unsafe {
            let (wx, fy) = weights(vx, vy, &k);
            blend4(top, bot, wx, fy, &k, out.as_mut_ptr().add(i * 4));
        }
        i += 4;
    }
    while i < n {
        let px = scalar::sample_px(src, coords[i * 2], coords[i * 2 + 1]);
        out[i * 4..i * 4 + 4].copy_from_slice(&px);
        i += 1;
    }
}

/// SSE4.1 version of `scalar::sample_run_inside`: four pixels per
/// iteration, positions stepped in general registers, no per-pixel branch.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `src.data` covers `src.height`
/// rows of `src.stride` bytes; every coordinate `c + k * step`,
/// `k < out.len() / 4`, has its integer part in `[0, width - 2] x
/// [0, height - 2]` (no i32 overflow along the way).
#[inline]
#[target_feature(enable = "sse4.1,ssse3")]
pub unsafe fn sample_run_inside(src: &RgbaView<'_>, c: [i32; 2], step: [i32; 2], out: &mut [u8]) {
    // SAFETY: SSE4.1 and SSSE3 are enabled for this function.
    let k = unsafe { consts() };
    let n = out.len() / 4;
    let base = src.data.as_ptr();
    let stride = src.stride;
    let lane = _mm_setr_epi32(0, 1, 2, 3);
    let off_x = _mm_mullo_epi32(lane, _mm_set1_epi32(step[0]));
    let off_y = _mm_mullo_epi32(lane, _mm_set1_epi32(step[1]));
    let (mut cx, mut cy) = (c[0], c[1]);
    let addr = |x: i32, y: i32| (y >> 16) as usize * stride + (x >> 16) as usize * 4;
    // Byte offsets of four pixels in one `pmaddwd` (`x * 4 + y * stride` on
    // the 16-bit integer parts) when the stride and the row index fit i16.
    let madd = stride < 1 << 15 && src.height <= 1 << 15;
    let mw = _mm_set1_epi32(4 | (stride as i32) << 16);
    let mut vx = _mm_add_epi32(_mm_set1_epi32(cx), off_x);
    let mut vy = _mm_add_epi32(_mm_set1_epi32(cy), off_y);
    let (sx4, sy4) = (
        _mm_set1_epi32(step[0].wrapping_mul(4)),
        _mm_set1_epi32(step[1].wrapping_mul(4)),
    );
    let mut i = 0;
    while i + 4 <= n {
        let o = if madd {
            // Every coordinate is non-negative and below 2^31 (inside the
            // view), so its high word is the row and `>> 16` the column.
            let xy = _mm_blend_epi16(_mm_srli_epi32(vx, 16), vy, 0xAA);
            let off = _mm_madd_epi16(xy, mw);
            let lo = _mm_cvtsi128_si64(off) as u64;
            let hi = _mm_extract_epi64(off, 1) as u64;
            [
                lo as u32 as usize,
                (lo >> 32) as usize,
                hi as u32 as usize,
                (hi >> 32) as usize,
            ]
        } else {
            let mut o = [0usize; 4];
            let (mut x, mut y) = (cx, cy);
            for a in o.iter_mut() {
                *a = addr(x, y);
                x = x.wrapping_add(step[0]);
                y = y.wrapping_add(step[1]);
            }
            o
        };
        // SAFETY: the caller guarantees each pixel's integer position is
        // inside [0, w - 2] x [0, h - 2], so both 8-byte reads of rows y and
        // y + 1 lie within the view; the store writes pixels i..i + 4 of out.
        unsafe {
            let (wx, fy) = weights(vx, vy, &k);
            let p = [
                base.add(o[0]),
                base.add(o[1]),
                base.add(o[2]),
                base.add(o[3]),
            ];
            blend4(
                [load_pair(p[0], p[1]), load_pair(p[2], p[3])],
                [
                    load_pair(p[0].add(stride), p[1].add(stride)),
                    load_pair(p[2].add(stride), p[3].add(stride)),
                ],
                wx,
                fy,
                &k,
                out.as_mut_ptr().add(i * 4),
            );
        }
        vx = _mm_add_epi32(vx, sx4);
        vy = _mm_add_epi32(vy, sy4);
        cx = cx.wrapping_add(step[0].wrapping_mul(4));
        cy = cy.wrapping_add(step[1].wrapping_mul(4));
        i += 4;
    }
    if i < n {
        scalar::sample_run_inside(src, [cx, cy], step, &mut out[i * 4..n * 4]);
    }
}

/// Samples consecutive cells of one row, from cell `i` at offset `t0`,
/// `out.len() / 4` pixels in all, each cell's run through
/// `sample_run_inside`.
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; every cell the span touches is `CELL_INSIDE` in `plan.cells` for
/// the classes of the grid `plan` comes from, `0 <= t0 < plan.cell`, and
/// the span ends within its last cell; `src.data` covers `src.height` rows
/// of `src.stride` bytes.
#[target_feature(enable = "sse4.1,ssse3")]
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

/// SSE4.1 row driver of `Resampler::resample` (see `drive_row!`).
///
/// # Safety
/// The CPU must support SSE4.1 and SSSE3; `src.data` covers `src.height`
/// rows of `src.stride` bytes.
#[target_feature(enable = "sse4.1,ssse3")]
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
        crate::imaging::SimdLevel::Sse41,
        sample_run_inside,
        sample_cells_inside
    )
}
