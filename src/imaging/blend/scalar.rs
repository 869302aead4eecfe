//! Scalar reference of premultiplied "over".

/// `d * (255 - a) / 255`, rounded to nearest, exact for all 8-bit inputs.
#[inline(always)]
pub fn scale_inv(d: u8, a: u8) -> u8 {
    let t = d as u32 * (255 - a as u32) + 128;
    ((t + (t >> 8)) >> 8) as u8
}

/// One pixel: `src` over `dst`.
#[inline(always)]
pub fn over_px(dst: &mut [u8], src: &[u8]) {
    let a = src[3];
    for c in 0..4 {
        dst[c] = src[c].saturating_add(scale_inv(dst[c], a));
    }
}

/// The reference row kernel.
pub fn over_row(dst: &mut [u8], src: &[u8]) {
    for (d, s) in dst.chunks_exact_mut(4).zip(src.chunks_exact(4)) {
        match s[3] {
            0 if s[..3] == [0, 0, 0] => {}
            255 => d.copy_from_slice(s),
            _ => over_px(d, s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_inv_is_exact_rounding() {
        for d in 0..=255u32 {
            for a in 0..=255u32 {
                let want = ((d * (255 - a)) as f64 / 255.0).round() as u32;
                assert_eq!(scale_inv(d as u8, a as u8) as u32, want, "d={d} a={a}");
            }
        }
    }
}
