//! The instruction-set level of the pixel kernels: the crate-wide
//! [`crate::simd::SimdLevel`], re-exported where the kernels live.

pub use crate::simd::SimdLevel;
