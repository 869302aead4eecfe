//! AVX2 + FMA MLS grid: eight nodes per vector (`__m256`), the body of
//! `mls_kernel!` over the lane helpers below; `fmadd` and `fnmadd` are
//! fused (one rounding), so sums differ from scalar in the last bits.
//!
//! On Zen 1 every 256-bit operation is two 128-bit micro-ops, so this level
//! does the arithmetic of the SSE4.1 one in fewer instructions (and FMA
//! halves the multiply-adds) rather than twice as fast.

use std::arch::x86_64::*;

/// The vector of node values.
type V = __m256;

/// Nodes per vector.
const L: usize = 8;

#[inline]
#[target_feature(enable = "avx2,fma")]
fn splat(a: f32) -> V {
    _mm256_set1_ps(a)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn zero() -> V {
    _mm256_setzero_ps()
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn add(a: V, b: V) -> V {
    _mm256_add_ps(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn sub(a: V, b: V) -> V {
    _mm256_sub_ps(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn mul(a: V, b: V) -> V {
    _mm256_mul_ps(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn div(a: V, b: V) -> V {
    _mm256_div_ps(a, b)
}

/// The reciprocal estimate (relative error below 1.5 * 2^-12).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn rcp(a: V) -> V {
    _mm256_rcp_ps(a)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn min(a: V, b: V) -> V {
    _mm256_min_ps(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn max(a: V, b: V) -> V {
    _mm256_max_ps(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn sqrt(a: V) -> V {
    _mm256_sqrt_ps(a)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn abs(a: V) -> V {
    _mm256_andnot_ps(_mm256_set1_ps(-0.0), a)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn round(a: V) -> V {
    _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(a)
}

/// `a * b + c`, fused.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn fmadd(a: V, b: V, c: V) -> V {
    _mm256_fmadd_ps(a, b, c)
}

/// `c - a * b`, fused.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn fnmadd(a: V, b: V, c: V) -> V {
    _mm256_fnmadd_ps(a, b, c)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn gt(a: V, b: V) -> V {
    _mm256_cmp_ps::<_CMP_GT_OQ>(a, b)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn lt(a: V, b: V) -> V {
    _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)
}

/// `if_set` where `mask` is set, `if_clear` elsewhere.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn select(mask: V, if_set: V, if_clear: V) -> V {
    _mm256_blendv_ps(if_clear, if_set, mask)
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn and(a: V, b: V) -> V {
    _mm256_and_ps(a, b)
}

/// One bit per lane (the sign bit), lane 0 lowest.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn mask_bits(a: V) -> u32 {
    _mm256_movemask_ps(a) as u32
}

#[inline]
#[target_feature(enable = "avx2,fma")]
fn load(a: &[f32; L]) -> V {
    // SAFETY: `a` is 8 readable floats (unaligned load).
    unsafe { _mm256_loadu_ps(a.as_ptr()) }
}

/// Stores lane `l` of `x` and `y` as `out[l] = [x, y]`. The in-lane
/// unpacks give nodes 0, 1, 4, 5 and 2, 3, 6, 7; the 128-bit halves are
/// stored in place (no lane-crossing shuffle, which Zen 1 splits).
#[inline]
#[target_feature(enable = "avx2,fma")]
fn store_pairs(x: V, y: V, out: &mut [[f32; 2]; L]) {
    let lo = _mm256_unpacklo_ps(x, y);
    let hi = _mm256_unpackhi_ps(x, y);
    let p = out.as_mut_ptr() as *mut f32;
    // SAFETY: `out` is 16 contiguous writable floats; the four stores cover
    // floats 0..4, 4..8, 8..12 and 12..16 (unaligned).
    unsafe {
        _mm_storeu_ps(p, _mm256_castps256_ps128(lo));
        _mm_storeu_ps(p.add(4), _mm256_castps256_ps128(hi));
        _mm_storeu_ps(p.add(8), _mm256_extractf128_ps::<1>(lo));
        _mm_storeu_ps(p.add(12), _mm256_extractf128_ps::<1>(hi));
    }
}

/// `d = 2^e * m` with `m` in `[1, 2)`, for positive normal `d`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn split_exponent(d: V) -> (V, V) {
    let bits = _mm256_castps_si256(d);
    let e = _mm256_sub_epi32(_mm256_srli_epi32::<23>(bits), _mm256_set1_epi32(127));
    let m = _mm256_or_si256(
        _mm256_and_si256(bits, _mm256_set1_epi32(0x007f_ffff)),
        _mm256_set1_epi32(0x3f80_0000),
    );
    (_mm256_cvtepi32_ps(e), _mm256_castsi256_ps(m))
}

/// `2^n` for integral `n` in `-126..=127`.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn pow2i(n: V) -> V {
    let e = _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127));
    _mm256_castsi256_ps(_mm256_slli_epi32::<23>(e))
}

mls_kernel!("avx2,fma");
