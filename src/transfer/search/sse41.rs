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

/// One row of the DP's min-plus sweep, as [`super::scalar::min_plus_row`].
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn min_plus_row(ca: f32, row: &[f32], next: &mut [f32], back: &mut [u32], a: u32) {
    let n = row.len().min(next.len()).min(back.len());
    let vca = _mm_set1_ps(ca);
    let va = _mm_castsi128_ps(_mm_set1_epi32(a as i32));
    let mut i = 0;
    while i + 4 <= n {
        // SAFETY: i + 4 <= n, and the three slices hold at least n values.
        unsafe {
            let c = _mm_add_ps(vca, _mm_loadu_ps(row.as_ptr().add(i)));
            let cur = _mm_loadu_ps(next.as_ptr().add(i));
            let bk = _mm_loadu_ps(back.as_ptr().add(i) as *const f32);
            let m = _mm_cmplt_ps(c, cur);
            _mm_storeu_ps(next.as_mut_ptr().add(i), _mm_blendv_ps(cur, c, m));
            _mm_storeu_ps(
                back.as_mut_ptr().add(i) as *mut f32,
                _mm_blendv_ps(bk, va, m),
            );
        }
        i += 4;
    }
    super::scalar::min_plus_row(ca, &row[i..n], &mut next[i..n], &mut back[i..n], a);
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

/// Compact-store scan, as [`super::scalar::scan_i16`] (4 lanes).
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn scan_i16(q: &[f32; super::scalar::COMPACT_STRIDE], rows: &[i16], out: &mut [f32]) {
    const S: usize = super::scalar::COMPACT_STRIDE;
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(S)) {
        let mut acc0 = _mm_setzero_ps();
        let mut acc1 = _mm_setzero_ps();
        let mut i = 0;
        while i < S {
            // SAFETY: i + 8 <= S; `row` and `q` hold S values each.
            unsafe {
                let x16 = _mm_loadu_si128(row.as_ptr().add(i) as *const __m128i);
                let x0 = _mm_cvtepi32_ps(_mm_cvtepi16_epi32(x16));
                let x1 = _mm_cvtepi32_ps(_mm_cvtepi16_epi32(_mm_srli_si128::<8>(x16)));
                let d0 = _mm_sub_ps(_mm_loadu_ps(q.as_ptr().add(i)), x0);
                let d1 = _mm_sub_ps(_mm_loadu_ps(q.as_ptr().add(i + 4)), x1);
                acc0 = _mm_add_ps(acc0, _mm_mul_ps(d0, d0));
                acc1 = _mm_add_ps(acc1, _mm_mul_ps(d1, d1));
            }
            i += 8;
        }
        *o = hsum(_mm_add_ps(acc0, acc1));
    }
}
