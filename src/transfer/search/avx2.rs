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
