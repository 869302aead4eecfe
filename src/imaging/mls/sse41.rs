//! SSE4.1 MLS grid: four nodes per vector (`__m128`), the body of
//! `mls_kernel!` over the lane helpers below. SSE4.1 has no fused
//! multiply-add, so `fmadd` rounds the product and the sum separately, as
//! the scalar code does.

use std::arch::x86_64::*;

/// The vector of node values.
type V = __m128;

/// Nodes per vector.
const L: usize = 4;

#[inline]
#[target_feature(enable = "sse4.1")]
fn splat(a: f32) -> V {
    _mm_set1_ps(a)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn zero() -> V {
    _mm_setzero_ps()
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn add(a: V, b: V) -> V {
    _mm_add_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn sub(a: V, b: V) -> V {
    _mm_sub_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn mul(a: V, b: V) -> V {
    _mm_mul_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn div(a: V, b: V) -> V {
    _mm_div_ps(a, b)
}

/// The reciprocal estimate (relative error below 1.5 * 2^-12).
#[inline]
#[target_feature(enable = "sse4.1")]
fn rcp(a: V) -> V {
    _mm_rcp_ps(a)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn min(a: V, b: V) -> V {
    _mm_min_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn max(a: V, b: V) -> V {
    _mm_max_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn sqrt(a: V) -> V {
    _mm_sqrt_ps(a)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn abs(a: V) -> V {
    _mm_andnot_ps(_mm_set1_ps(-0.0), a)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn round(a: V) -> V {
    _mm_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(a)
}

/// `a * b + c` (two roundings).
#[inline]
#[target_feature(enable = "sse4.1")]
fn fmadd(a: V, b: V, c: V) -> V {
    _mm_add_ps(_mm_mul_ps(a, b), c)
}

/// `c - a * b` (two roundings).
#[inline]
#[target_feature(enable = "sse4.1")]
fn fnmadd(a: V, b: V, c: V) -> V {
    _mm_sub_ps(c, _mm_mul_ps(a, b))
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn gt(a: V, b: V) -> V {
    _mm_cmpgt_ps(a, b)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn lt(a: V, b: V) -> V {
    _mm_cmplt_ps(a, b)
}

/// `if_set` where `mask` is set, `if_clear` elsewhere.
#[inline]
#[target_feature(enable = "sse4.1")]
fn select(mask: V, if_set: V, if_clear: V) -> V {
    _mm_blendv_ps(if_clear, if_set, mask)
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn and(a: V, b: V) -> V {
    _mm_and_ps(a, b)
}

/// One bit per lane (the sign bit), lane 0 lowest.
#[inline]
#[target_feature(enable = "sse4.1")]
fn mask_bits(a: V) -> u32 {
    _mm_movemask_ps(a) as u32
}

#[inline]
#[target_feature(enable = "sse4.1")]
fn load(a: &[f32; L]) -> V {
    // SAFETY: `a` is 4 readable floats (unaligned load).
    unsafe { _mm_loadu_ps(a.as_ptr()) }
}

/// Stores lane `l` of `x` and `y` as `out[l] = [x, y]`.
#[inline]
#[target_feature(enable = "sse4.1")]
fn store_pairs(x: V, y: V, out: &mut [[f32; 2]; L]) {
    let p = out.as_mut_ptr() as *mut f32;
    // SAFETY: `out` is 8 contiguous writable floats; the two stores cover
    // floats 0..4 and 4..8 (unaligned).
    unsafe {
        _mm_storeu_ps(p, _mm_unpacklo_ps(x, y));
        _mm_storeu_ps(p.add(4), _mm_unpackhi_ps(x, y));
    }
}

/// `d = 2^e * m` with `m` in `[1, 2)`, for positive normal `d`.
#[inline]
#[target_feature(enable = "sse4.1")]
fn split_exponent(d: V) -> (V, V) {
    let bits = _mm_castps_si128(d);
    let e = _mm_sub_epi32(_mm_srli_epi32::<23>(bits), _mm_set1_epi32(127));
    let m = _mm_or_si128(
        _mm_and_si128(bits, _mm_set1_epi32(0x007f_ffff)),
        _mm_set1_epi32(0x3f80_0000),
    );
    (_mm_cvtepi32_ps(e), _mm_castsi128_ps(m))
}

/// `2^n` for integral `n` in `-126..=127`.
#[inline]
#[target_feature(enable = "sse4.1")]
fn pow2i(n: V) -> V {
    let e = _mm_add_epi32(_mm_cvtps_epi32(n), _mm_set1_epi32(127));
    _mm_castsi128_ps(_mm_slli_epi32::<23>(e))
}

mls_kernel!("sse4.1");
