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

/// Dot product over the common length.
///
/// # Safety
/// The CPU must support SSE4.1.
#[inline]
#[target_feature(enable = "sse4.1")]
pub unsafe fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let mut acc = _mm_setzero_ps();
    let mut i = 0;
    while i + 4 <= n {
        // SAFETY: i + 4 <= n, and both slices hold at least n values.
        let (va, vb) = unsafe {
            (
                _mm_loadu_ps(a.as_ptr().add(i)),
                _mm_loadu_ps(b.as_ptr().add(i)),
            )
        };
        acc = _mm_add_ps(acc, _mm_mul_ps(va, vb));
        i += 4;
    }
    let mut r = hsum(acc);
    while i < n {
        r += a[i] * b[i];
        i += 1;
    }
    r
}

/// Dot products with each row, as [`super::scalar::dots`].
///
/// # Safety
/// The CPU must support SSE4.1.
#[target_feature(enable = "sse4.1")]
pub unsafe fn dots(a: &[f32], rows: &[f32], out: &mut [f32]) {
    let dim = a.len();
    if dim == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(dim)) {
        // SAFETY: this function's own contract (SSE4.1 present).
        *o = unsafe { dot(a, row) };
    }
}
