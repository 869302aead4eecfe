//! SSE4.1 kernels (4 lanes), the same functions and signatures as
//! [`super::scalar`]. Selected at run time by [`super::SimdLevel`].

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Horizontal sum of the four lanes.
#[inline]
#[target_feature(enable = "sse4.1")]
fn hsum(v: __m128) -> f32 {
    let sh = _mm_movehdup_ps(v);
    let s = _mm_add_ps(v, sh);
    let hi = _mm_movehl_ps(sh, s);
    _mm_cvtss_f32(_mm_add_ss(s, hi))
}

/// Weighted squared distance over the common length of the three slices.
///
/// # Safety
/// The CPU must support SSE4.1 (check with [`super::SimdLevel::is_supported`]).
#[inline]
#[target_feature(enable = "sse4.1")]
pub unsafe fn weighted_sq_dist(a: &[f32], b: &[f32], w: &[f32]) -> f32 {
    let n = a.len().min(b.len()).min(w.len());
    let mut acc = _mm_setzero_ps();
    let mut i = 0;
    while i + 4 <= n {
        // SAFETY: i + 4 <= n, and all three slices hold at least n values.
        let (va, vb, vw) = unsafe {
            (
                _mm_loadu_ps(a.as_ptr().add(i)),
                _mm_loadu_ps(b.as_ptr().add(i)),
                _mm_loadu_ps(w.as_ptr().add(i)),
            )
        };
        let d = _mm_sub_ps(va, vb);
        acc = _mm_add_ps(acc, _mm_mul_ps(_mm_mul_ps(d, vw), d));
        i += 4;
    }
    let mut r = hsum(acc);
    while i < n {
        let d = a[i] - b[i];
        r += w[i] * d * d;
        i += 1;
    }
    r
}

/// Row scan, as [`super::scalar::scan`].
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn scan(q: &[f32], w: &[f32], rows: &[f32], out: &mut [f32]) {
    let dim = q.len();
    if dim == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(dim)) {
        // SAFETY: this function's own contract (SSE4.1 present).
        *o = unsafe { weighted_sq_dist(q, row, w) };
    }
}

/// One frame of the DP's min-plus sweep, as
/// [`super::scalar::min_plus_cols`]: blocks of 8 columns (two registers)
/// kept in registers over all rows, then 4, then the scalar kernel.
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn min_plus_cols(
    cost: &[f32],
    table: &[f32],
    stride: usize,
    next: &mut [f32],
    back: &mut [u32],
) {
    let nb = next.len().min(back.len());
    let na = super::scalar::min_plus_rows(cost, table, stride, nb);
    if na == 0 {
        super::scalar::min_plus_cols(cost, table, stride, next, back);
        return;
    }
    let one = _mm_set1_epi32(1);
    let mut b = 0;
    while b + 4 <= nb {
        let wide = b + 8 <= nb;
        let mut m0 = _mm_set1_ps(f32::INFINITY);
        let mut m1 = m0;
        let mut g0 = _mm_setzero_ps();
        let mut g1 = g0;
        let mut va = _mm_setzero_si128();
        for (a, &ca) in cost[..na].iter().enumerate() {
            let vc = _mm_set1_ps(ca);
            let vaf = _mm_castsi128_ps(va);
            // SAFETY: a < na rows of `stride` values from `table`, the last
            // holding at least nb values (min_plus_rows), and b + 4 <= nb
            // (b + 8 <= nb for the second block).
            unsafe {
                let row = table.as_ptr().add(a * stride + b);
                let c0 = _mm_add_ps(vc, _mm_loadu_ps(row));
                let k0 = _mm_cmplt_ps(c0, m0);
                m0 = _mm_blendv_ps(m0, c0, k0);
                g0 = _mm_blendv_ps(g0, vaf, k0);
                if wide {
                    let c1 = _mm_add_ps(vc, _mm_loadu_ps(row.add(4)));
                    let k1 = _mm_cmplt_ps(c1, m1);
                    m1 = _mm_blendv_ps(m1, c1, k1);
                    g1 = _mm_blendv_ps(g1, vaf, k1);
                }
            }
            va = _mm_add_epi32(va, one);
        }
        // SAFETY: b + 4 <= nb (b + 8 for the second block) values of both.
        unsafe {
            _mm_storeu_ps(next.as_mut_ptr().add(b), m0);
            _mm_storeu_ps(back.as_mut_ptr().add(b) as *mut f32, g0);
            if wide {
                _mm_storeu_ps(next.as_mut_ptr().add(b + 4), m1);
                _mm_storeu_ps(back.as_mut_ptr().add(b + 4) as *mut f32, g1);
            }
        }
        b += if wide { 8 } else { 4 };
    }
    let tail = &table[b.min(table.len())..];
    super::scalar::min_plus_cols(cost, tail, stride, &mut next[b..nb], &mut back[b..nb]);
}

/// Pairs of rows, as [`super::scalar::weighted_sq_dist_rows`].
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn weighted_sq_dist_rows(
    rows: &[f32],
    dim: usize,
    w: &[f32],
    pairs: &[(u32, u32)],
    out: &mut [f32],
) {
    for (o, &(i, j)) in out.iter_mut().zip(pairs) {
        let (i, j) = (i as usize, j as usize);
        *o = match (rows.get(i..i + dim), rows.get(j..j + dim)) {
            // SAFETY: this function's own contract (SSE4.1 present).
            (Some(x), Some(y)) => unsafe { weighted_sq_dist(x, y, w) },
            _ => f32::NAN,
        };
    }
}

/// Compact-store scan, as [`super::scalar::scan_i16`]: 8 `i16`
/// differences squared and pair-summed per `pmaddwd`.
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn scan_i16(q: &[i16; super::scalar::COMPACT_STRIDE], rows: &[i16], out: &mut [u32]) {
    const S: usize = super::scalar::COMPACT_STRIDE;
    let mut qv = [_mm_setzero_si128(); S / 8];
    for (c, v) in qv.iter_mut().enumerate() {
        // SAFETY: (c + 1) * 8 <= S values of `q`.
        *v = unsafe { _mm_loadu_si128(q.as_ptr().add(c * 8) as *const __m128i) };
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(S)) {
        let mut acc0 = _mm_setzero_si128();
        let mut acc1 = _mm_setzero_si128();
        for c in (0..S / 8).step_by(2) {
            // SAFETY: (c + 2) * 8 <= S values of `row`.
            let (x0, x1) = unsafe {
                (
                    _mm_loadu_si128(row.as_ptr().add(c * 8) as *const __m128i),
                    _mm_loadu_si128(row.as_ptr().add(c * 8 + 8) as *const __m128i),
                )
            };
            let d0 = _mm_sub_epi16(qv[c], x0);
            let d1 = _mm_sub_epi16(qv[c + 1], x1);
            acc0 = _mm_add_epi32(acc0, _mm_madd_epi16(d0, d0));
            acc1 = _mm_add_epi32(acc1, _mm_madd_epi16(d1, d1));
        }
        let h = _mm_add_epi32(acc0, acc1);
        let h = _mm_add_epi32(h, _mm_shuffle_epi32::<0b01_00_11_10>(h));
        let h = _mm_add_epi32(h, _mm_shuffle_epi32::<0b10_11_00_01>(h));
        *o = _mm_cvtsi128_si32(h) as u32;
    }
}
