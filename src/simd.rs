//! The instruction-set level a kernel runs at.
//!
//! A [`SimdLevel`] is a plain value held by the struct that owns a kernel's
//! scratch buffers (never a global), chosen once by [`SimdLevel::detect`] and
//! optionally lowered by configuration ([`SimdLevel::capped`]) so that tests
//! and benches can force every level. A level above what the CPU supports can
//! never be selected: `capped` only lowers, and kernels re-check nothing.

use serde::{Deserialize, Serialize};

/// Instruction-set levels, ordered from lowest to highest.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SimdLevel {
    /// Portable Rust, the reference every other level is tested against.
    Scalar,
    /// x86_64 SSE4.1 (with SSSE3 byte shuffles).
    Sse41,
    /// x86_64 AVX2 with FMA (the float kernels use fused multiply-add).
    Avx2,
}

impl SimdLevel {
    /// The highest level this CPU supports (runtime detection).
    pub fn detect() -> SimdLevel {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2")
                && is_x86_feature_detected!("fma")
                && is_x86_feature_detected!("sse4.1")
                && is_x86_feature_detected!("ssse3")
            {
                return SimdLevel::Avx2;
            }
            if is_x86_feature_detected!("sse4.1") && is_x86_feature_detected!("ssse3") {
                return SimdLevel::Sse41;
            }
        }
        SimdLevel::Scalar
    }

    /// The detected level, lowered to `max` when `max` is given: a
    /// configuration can only lower the level, never raise it.
    pub fn capped(max: Option<SimdLevel>) -> SimdLevel {
        let d = SimdLevel::detect();
        match max {
            Some(m) if m < d => m,
            _ => d,
        }
    }

    /// Every level this CPU supports, lowest first (for tests and benches).
    pub fn available() -> &'static [SimdLevel] {
        const ALL: [SimdLevel; 3] = [SimdLevel::Scalar, SimdLevel::Sse41, SimdLevel::Avx2];
        let d = SimdLevel::detect();
        let n = ALL.iter().position(|&l| l == d).unwrap_or(0) + 1;
        &ALL[..n]
    }

    /// True when this CPU can run the level.
    pub fn is_supported(self) -> bool {
        self <= SimdLevel::detect()
    }

    /// Every level this CPU supports, scalar first.
    pub fn supported() -> impl Iterator<Item = SimdLevel> {
        SimdLevel::available().iter().copied()
    }

    /// `self` if the CPU supports it, else the best supported level below it.
    pub fn clamp_to_cpu(self) -> SimdLevel {
        self.min(SimdLevel::detect())
    }

    /// Lower-case name, as in the configuration.
    pub const fn name(self) -> &'static str {
        match self {
            SimdLevel::Scalar => "scalar",
            SimdLevel::Sse41 => "sse41",
            SimdLevel::Avx2 => "avx2",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn capped_never_raises() {
        let d = SimdLevel::detect();
        assert_eq!(SimdLevel::capped(None), d);
        assert_eq!(
            SimdLevel::capped(Some(SimdLevel::Scalar)),
            SimdLevel::Scalar
        );
        assert!(SimdLevel::capped(Some(SimdLevel::Avx2)) <= d);
        assert_eq!(*SimdLevel::available().last().unwrap(), d);
    }
}
