//! Test images shared by the imaging and rendering tests.

use fitmirror::imaging::RgbaImage;

/// A small deterministic generator (xorshift64*).
pub struct Rng(pub u64);
impl Rng {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: u32) -> u32 {
        (self.next() >> 33) as u32 % n
    }
}

/// Premultiplied noise (a quarter transparent, a quarter opaque, the rest
/// translucent), or opaque noise.
pub fn noise(w: u32, h: u32, seed: u64, opaque: bool) -> RgbaImage {
    let mut r = Rng(seed);
    let mut img = RgbaImage::new(w, h);
    for px in img.data.chunks_exact_mut(4) {
        let a = if opaque {
            255
        } else {
            match r.below(4) {
                0 => 0,
                1 => 255,
                _ => r.below(256),
            }
        };
        for c in &mut px[..3] {
            *c = (r.below(256) * a / 255) as u8;
        }
        px[3] = a as u8;
    }
    img
}
