//! The spill suppression's colour search, per window row: the first
//! smallest squared distance `(p1 - c1)^2 + (p2 - c2)^2` over a row of
//! planar values, at each SIMD level. Every level computes the same IEEE
//! operations in the same order (subtract, multiply, add; no fused
//! multiply-add), so all return the same value and index as the scalar
//! reference (`tests::levels_equal_scalar`).

use crate::simd::SimdLevel;

/// The smallest distance of `(p1[i], p2[i])` to `(c1, c2)` and the first
/// index holding it; `(INFINITY, 0)` for an empty row. Entries of
/// `INFINITY` (no candidate there) are never the answer unless all are.
pub fn row_min(level: SimdLevel, p1: &[f32], p2: &[f32], c1: f32, c2: f32) -> (f32, usize) {
    let n = p1.len().min(p2.len());
    let (p1, p2) = (&p1[..n], &p2[..n]);
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if n >= 8 && is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 is present (checked).
            unsafe { avx2(p1, p2, c1, c2) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if n >= 4 && is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1 is present (checked).
            unsafe { sse41(p1, p2, c1, c2) }
        }
        _ => scalar(p1, p2, c1, c2),
    }
}

/// The reference.
pub fn scalar(p1: &[f32], p2: &[f32], c1: f32, c2: f32) -> (f32, usize) {
    let (mut m, mut k) = (f32::INFINITY, 0);
    for (i, (&a, &b)) in p1.iter().zip(p2).enumerate() {
        let (da, db) = (a - c1, b - c2);
        let d = da * da + db * db;
        if d < m {
            m = d;
            k = i;
        }
    }
    (m, k)
}

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Blocks of 8 at 0, 8, ..., the last one moved back to end at `n`
/// (overlapping lanes hold the same values, so the first index found is
/// the first overall). Needs `n >= 8`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2(p1: &[f32], p2: &[f32], c1: f32, c2: f32) -> (f32, usize) {
    let n = p1.len();
    let (v1, v2) = (_mm256_set1_ps(c1), _mm256_set1_ps(c2));
    let dist = |o: usize| {
        // SAFETY: `o + 8 <= n` for every block (see the loops), both rows
        // hold `n` values.
        let (a, b) = unsafe {
            (
                _mm256_loadu_ps(p1.as_ptr().add(o)),
                _mm256_loadu_ps(p2.as_ptr().add(o)),
            )
        };
        let (da, db) = (_mm256_sub_ps(a, v1), _mm256_sub_ps(b, v2));
        _mm256_add_ps(_mm256_mul_ps(da, da), _mm256_mul_ps(db, db))
    };
    let block = |i: usize| (i * 8).min(n - 8);
    let blocks = n.div_ceil(8);
    let mut m = dist(0);
    for i in 1..blocks {
        m = _mm256_min_ps(m, dist(block(i)));
    }
    let m4 = _mm_min_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
    let m2 = _mm_min_ps(m4, _mm_movehl_ps(m4, m4));
    let m1 = _mm_min_ss(m2, _mm_shuffle_ps(m2, m2, 1));
    let best = _mm_cvtss_f32(m1);
    let vb = _mm256_set1_ps(best);
    for i in 0..blocks {
        let o = block(i);
        let hit = _mm256_movemask_ps(_mm256_cmp_ps(dist(o), vb, _CMP_EQ_OQ));
        if hit != 0 {
            return (best, o + hit.trailing_zeros() as usize);
        }
    }
    // All entries infinite (no candidate): as the scalar reference.
    (f32::INFINITY, 0)
}

/// [`avx2`] with blocks of 4. Needs `n >= 4`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.1")]
unsafe fn sse41(p1: &[f32], p2: &[f32], c1: f32, c2: f32) -> (f32, usize) {
    let n = p1.len();
    let (v1, v2) = (_mm_set1_ps(c1), _mm_set1_ps(c2));
    let dist = |o: usize| {
        // SAFETY: `o + 4 <= n` for every block, both rows hold `n` values.
        let (a, b) = unsafe {
            (
                _mm_loadu_ps(p1.as_ptr().add(o)),
                _mm_loadu_ps(p2.as_ptr().add(o)),
            )
        };
        let (da, db) = (_mm_sub_ps(a, v1), _mm_sub_ps(b, v2));
        _mm_add_ps(_mm_mul_ps(da, da), _mm_mul_ps(db, db))
    };
    let block = |i: usize| (i * 4).min(n - 4);
    let blocks = n.div_ceil(4);
    let mut m = dist(0);
    for i in 1..blocks {
        m = _mm_min_ps(m, dist(block(i)));
    }
    let m2 = _mm_min_ps(m, _mm_movehl_ps(m, m));
    let m1 = _mm_min_ss(m2, _mm_shuffle_ps(m2, m2, 1));
    let best = _mm_cvtss_f32(m1);
    let vb = _mm_set1_ps(best);
    for i in 0..blocks {
        let o = block(i);
        let hit = _mm_movemask_ps(_mm_cmpeq_ps(dist(o), vb));
        if hit != 0 {
            return (best, o + hit.trailing_zeros() as usize);
        }
    }
    (f32::INFINITY, 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_equal_scalar() {
        let mut s = 0x1234_5678u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s
        };
        for n in 0..40usize {
            for _ in 0..50 {
                let mut p1 = vec![0f32; n];
                let mut p2 = vec![0f32; n];
                for i in 0..n {
                    let r = next();
                    if r % 3 == 0 {
                        p1[i] = f32::INFINITY;
                        p2[i] = f32::INFINITY;
                    } else {
                        // Few distinct values, so that ties occur.
                        p1[i] = (r % 7) as f32 * 10.0;
                        p2[i] = ((r >> 8) % 5) as f32 * 10.0;
                    }
                }
                let (c1, c2) = ((next() % 700) as f32 / 10.0, (next() % 500) as f32 / 10.0);
                let want = scalar(&p1, &p2, c1, c2);
                for &level in SimdLevel::available() {
                    assert_eq!(row_min(level, &p1, &p2, c1, c2), want, "{level:?} n={n}");
                }
            }
        }
    }
}
