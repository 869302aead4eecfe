//! AVX2 + FMA kernels (8 lanes, 4-lane tail), the same functions and
//! signatures as [`super::scalar`]. Selected at run time by
//! [`super::SimdLevel`]; the level requires both `avx2` and `fma`.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Weighted squared distance over the common length of the three slices.
///
/// # Safety
/// The CPU must support AVX2 and FMA (check with
/// [`super::SimdLevel::is_supported`]).
#[inline]
#[target_feature(enable = "avx2,fma")]
pub unsafe fn weighted_sq_dist(a: &[f32], b: &[f32], w: &[f32]) -> f32 {
    let n = a.len().min(b.len()).min(w.len());
    let mut acc = _mm256_setzero_ps();
    let mut i = 0;
    while i + 8 <= n {
        // SAFETY: i + 8 <= n, and all three slices hold at least n values.
        let (va, vb, vw) = unsafe {
            (
                _mm256_loadu_ps(a.as_ptr().add(i)),
                _mm256_loadu_ps(b.as_ptr().add(i)),
                _mm256_loadu_ps(w.as_ptr().add(i)),
            )
        };
        let d = _mm256_sub_ps(va, vb);
        acc = _mm256_fmadd_ps(_mm256_mul_ps(d, vw), d, acc);
        i += 8;
    }
    let mut acc4 = _mm_add_ps(_mm256_castps256_ps128(acc), _mm256_extractf128_ps::<1>(acc));
    if i + 4 <= n {
        // SAFETY: i + 4 <= n, and all three slices hold at least n values.
        let (va, vb, vw) = unsafe {
            (
                _mm_loadu_ps(a.as_ptr().add(i)),
                _mm_loadu_ps(b.as_ptr().add(i)),
                _mm_loadu_ps(w.as_ptr().add(i)),
            )
        };
        let d = _mm_sub_ps(va, vb);
        acc4 = _mm_fmadd_ps(_mm_mul_ps(d, vw), d, acc4);
        i += 4;
    }
    let sh = _mm_movehdup_ps(acc4);
    let s = _mm_add_ps(acc4, sh);
    let hi = _mm_movehl_ps(sh, s);
    let mut r = _mm_cvtss_f32(_mm_add_ss(s, hi));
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
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn scan(q: &[f32], w: &[f32], rows: &[f32], out: &mut [f32]) {
    let dim = q.len();
    if dim == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(dim)) {
        // SAFETY: this function's own contract (AVX2 and FMA present).
        *o = unsafe { weighted_sq_dist(q, row, w) };
    }
}

/// One frame of the DP's min-plus sweep, as
/// [`super::scalar::min_plus_cols`]: blocks of 16 columns (two registers)
/// kept in registers over all rows, then 8, then the SSE4.1 kernel.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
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
    let one = _mm256_set1_epi32(1);
    let mut b = 0;
    while b + 8 <= nb {
        let wide = b + 16 <= nb;
        let mut m0 = _mm256_set1_ps(f32::INFINITY);
        let mut m1 = m0;
        let mut g0 = _mm256_setzero_ps();
        let mut g1 = g0;
        let mut va = _mm256_setzero_si256();
        for (a, &ca) in cost[..na].iter().enumerate() {
            let vc = _mm256_set1_ps(ca);
            let vaf = _mm256_castsi256_ps(va);
            // SAFETY: a < na rows of `stride` values from `table`, the last
            // holding at least nb values (min_plus_rows), and b + 8 <= nb
            // (b + 16 <= nb for the second block).
            unsafe {
                let row = table.as_ptr().add(a * stride + b);
                let c0 = _mm256_add_ps(vc, _mm256_loadu_ps(row));
                let k0 = _mm256_cmp_ps::<_CMP_LT_OQ>(c0, m0);
                m0 = _mm256_blendv_ps(m0, c0, k0);
                g0 = _mm256_blendv_ps(g0, vaf, k0);
                if wide {
                    let c1 = _mm256_add_ps(vc, _mm256_loadu_ps(row.add(8)));
                    let k1 = _mm256_cmp_ps::<_CMP_LT_OQ>(c1, m1);
                    m1 = _mm256_blendv_ps(m1, c1, k1);
                    g1 = _mm256_blendv_ps(g1, vaf, k1);
                }
            }
            va = _mm256_add_epi32(va, one);
        }
        // SAFETY: b + 8 <= nb (b + 16 for the second block) values of both.
        unsafe {
            _mm256_storeu_ps(next.as_mut_ptr().add(b), m0);
            _mm256_storeu_ps(back.as_mut_ptr().add(b) as *mut f32, g0);
            if wide {
                _mm256_storeu_ps(next.as_mut_ptr().add(b + 8), m1);
                _mm256_storeu_ps(back.as_mut_ptr().add(b + 8) as *mut f32, g1);
            }
        }
        b += if wide { 16 } else { 8 };
    }
    let tail = &table[b.min(table.len())..];
    // SAFETY: AVX2 implies SSE4.1 (this function's contract).
    unsafe { super::sse41::min_plus_cols(cost, tail, stride, &mut next[b..nb], &mut back[b..nb]) };
}

/// Pairs of rows, as [`super::scalar::weighted_sq_dist_rows`] (the distance kernel
/// inlined, so consecutive pairs overlap in the pipeline).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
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
            // SAFETY: this function's own contract (AVX2 and FMA present).
            (Some(x), Some(y)) => unsafe { weighted_sq_dist(x, y, w) },
            _ => f32::NAN,
        };
    }
}

/// Compact-store scan, as [`super::scalar::scan_i16`]: the query held in
/// four registers, 16 `i16` differences squared and pair-summed per
/// `vpmaddwd` (a quarter of the memory traffic of the `f32` rows' values
/// and weights, no conversions in the loop).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn scan_i16(q: &[i16; super::scalar::COMPACT_STRIDE], rows: &[i16], out: &mut [u32]) {
    const S: usize = super::scalar::COMPACT_STRIDE;
    let mut qv = [_mm256_setzero_si256(); S / 16];
    for (c, v) in qv.iter_mut().enumerate() {
        // SAFETY: (c + 1) * 16 <= S values of `q`.
        *v = unsafe { _mm256_loadu_si256(q.as_ptr().add(c * 16) as *const __m256i) };
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(S)) {
        let mut acc0 = _mm256_setzero_si256();
        let mut acc1 = _mm256_setzero_si256();
        for c in (0..S / 16).step_by(2) {
            // SAFETY: (c + 2) * 16 <= S values of `row`.
            let (x0, x1) = unsafe {
                (
                    _mm256_loadu_si256(row.as_ptr().add(c * 16) as *const __m256i),
                    _mm256_loadu_si256(row.as_ptr().add(c * 16 + 16) as *const __m256i),
                )
            };
            let d0 = _mm256_sub_epi16(qv[c], x0);
            let d1 = _mm256_sub_epi16(qv[c + 1], x1);
            acc0 = _mm256_add_epi32(acc0, _mm256_madd_epi16(d0, d0));
            acc1 = _mm256_add_epi32(acc1, _mm256_madd_epi16(d1, d1));
        }
        let s = _mm256_add_epi32(acc0, acc1);
        let h = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256::<1>(s));
        let h = _mm_add_epi32(h, _mm_shuffle_epi32::<0b01_00_11_10>(h));
        let h = _mm_add_epi32(h, _mm_shuffle_epi32::<0b10_11_00_01>(h));
        *o = _mm_cvtsi128_si32(h) as u32;
    }
}
