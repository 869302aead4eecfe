//! The crate's seeded random numbers: SplitMix64 (the studio's captures,
//! the synthetic garment databases and motions of the transfer tests and
//! the bench).
//!
//! Hand-written on purpose: captures must be byte-identical for a seed across
//! releases and platforms (golden checksums in the tests), and a generator
//! whose stream is fixed by its ten-line definition guarantees that where a
//! crate's "standard" generator may change between versions. Streams are
//! derived from (seed, purpose, index) so parallel frames never share state.

/// SplitMix64 (Steele, Lea, Flood 2014): a 64-bit state advanced by a Weyl
/// constant and finalised by a bijective mixer.
/// `Rng(state)` starts the stream at a raw state; [`Rng::new`] derives one
/// from (seed, purpose, index).
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for one purpose (a small constant) and index (a frame, a
    /// segment) of one seed.
    pub fn new(seed: u64, purpose: u64, index: u64) -> Rng {
        Rng(mix(seed
            ^ mix(
                purpose.wrapping_mul(GOLDEN) ^ mix(index.wrapping_add(1))
            )))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        mix(self.0)
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller, one of the pair).
    pub fn normal(&mut self) -> f32 {
        let u1 = self.uniform().max(1e-7);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| Rng::new(7, 1, 0).next_u64()).collect();
        assert!(a.iter().all(|&v| v == a[0]));
        assert_ne!(Rng::new(7, 1, 0).next_u64(), Rng::new(7, 1, 1).next_u64());
        assert_ne!(Rng::new(7, 1, 0).next_u64(), Rng::new(8, 1, 0).next_u64());
        let mut r = Rng::new(1, 2, 3);
        let n = 20000;
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let v = r.normal() as f64;
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }
}
