//! Scalar conversion kernels: the table gather every path can fall back to,
//! and the reference byte shuffle the SIMD files reproduce.

use super::{FILL_OPAQUE, FILL_ZERO};

/// A `Bytes32` map as shifts on little-endian pixel words: destination
/// byte `j` takes source byte `src[j]` (R, G, B only), then `fill` is ORed in.
#[derive(Clone, Copy, Debug)]
pub struct ShiftMap {
    src: [u32; 3],
    dst: [u32; 3],
    fill: u32,
}

impl ShiftMap {
    #[inline]
    pub fn new(map: [u8; 4]) -> ShiftMap {
        let (mut src, mut dst, mut fill, mut n) = ([0; 3], [0; 3], 0u32, 0);
        for (j, &m) in map.iter().enumerate() {
            match m {
                FILL_OPAQUE => fill |= 0xFF << (8 * j),
                FILL_ZERO => {}
                m => {
                    src[n] = 8 * m as u32;
                    dst[n] = 8 * j as u32;
                    n += 1;
                }
            }
        }
        ShiftMap { src, dst, fill }
    }

    #[inline(always)]
    pub fn apply(&self, v: u32) -> u32 {
        (((v >> self.src[0]) & 0xFF) << self.dst[0])
            | (((v >> self.src[1]) & 0xFF) << self.dst[1])
            | (((v >> self.src[2]) & 0xFF) << self.dst[2])
            | self.fill
    }
}

/// The little-endian 32-bit word at byte `o` of `s`.
#[inline(always)]
pub fn word(s: &[u8], o: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&s[o..o + 4]);
    u32::from_le_bytes(b)
}

/// One pixel through a `Bytes32` map.
#[inline(always)]
pub fn shuffle_px(s: &[u8], d: &mut [u8], map: [u8; 4]) {
    d[..4].copy_from_slice(&ShiftMap::new(map).apply(word(s, 0)).to_le_bytes());
}

/// Reference for `super::shuffle_row`.
pub fn shuffle_row(src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    let m = ShiftMap::new(map);
    let n = src.len() / 4;
    for (j, d) in dst.chunks_exact_mut(4).enumerate() {
        let k = if reverse { n - 1 - j } else { j };
        d.copy_from_slice(&m.apply(word(src, k * 4)).to_le_bytes());
    }
}

/// Scaled/rotated 32-bit byte-aligned rows: pixel `j` comes from
/// `src[base + cols[j]]`.
pub fn gather_bytes32(src: &[u8], base: usize, cols: &[u32], dst: &mut [u8], map: [u8; 4]) {
    let m = ShiftMap::new(map);
    for (&c, d) in cols.iter().zip(dst.chunks_exact_mut(4)) {
        d.copy_from_slice(&m.apply(word(src, base + c as usize)).to_le_bytes());
    }
}

/// Any other layout: per-channel tables, written little-endian in
/// `bytes_pp` bytes. `dither = Some((row_phase, dx0))` selects the Bayer
/// column phase from the absolute destination column.
#[allow(clippy::too_many_arguments)]
pub fn gather_lut(
    src: &[u8],
    base: usize,
    cols: &[u32],
    dst: &mut [u8],
    lut: &[u32],
    dither: Option<(usize, usize)>,
    fixed: u32,
    bytes_pp: usize,
) {
    // One loop per pixel size, so that every store has a constant length.
    match bytes_pp {
        1 => gather_lut_n::<1>(src, base, cols, dst, lut, dither, fixed),
        2 => gather_lut_n::<2>(src, base, cols, dst, lut, dither, fixed),
        3 => gather_lut_n::<3>(src, base, cols, dst, lut, dither, fixed),
        _ => gather_lut_n::<4>(src, base, cols, dst, lut, dither, fixed),
    }
}

#[inline(always)]
fn gather_lut_n<const B: usize>(
    src: &[u8],
    base: usize,
    cols: &[u32],
    dst: &mut [u8],
    lut: &[u32],
    dither: Option<(usize, usize)>,
    fixed: u32,
) {
    let phases = if dither.is_some() { 16 } else { 1 };
    let (lr, rest) = lut.split_at(phases * 256);
    let (lg, lb) = rest.split_at(phases * 256);
    for (j, (&c, d)) in cols.iter().zip(dst.chunks_exact_mut(B)).enumerate() {
        let o = base + c as usize;
        let ph = match dither {
            Some((row, dx0)) => (row + ((dx0 + j) & 3)) * 256,
            None => 0,
        };
        let v = lr[ph + src[o] as usize]
            | lg[ph + src[o + 1] as usize]
            | lb[ph + src[o + 2] as usize]
            | fixed;
        let b: [u8; 4] = v.to_le_bytes();
        d.copy_from_slice(&b[..B]);
    }
}

/// Fills a row with one packed value.
pub fn fill(row: &mut [u8], v: u32, bytes_pp: usize) {
    let b = v.to_le_bytes();
    for d in row.chunks_exact_mut(bytes_pp) {
        d.copy_from_slice(&b[..bytes_pp]);
    }
}

/// Reference for `super::over_shuffle_row`.
pub fn over_shuffle_row(cam: &[u8], layer: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    let m = ShiftMap::new(map);
    let n = cam.len() / 4;
    for (j, d) in dst.chunks_exact_mut(4).enumerate() {
        let k = if reverse { n - 1 - j } else { j };
        let mut px = [0u8; 4];
        px.copy_from_slice(&cam[k * 4..k * 4 + 4]);
        crate::imaging::blend::scalar::over_row(&mut px, &layer[k * 4..k * 4 + 4]);
        d.copy_from_slice(&m.apply(u32::from_le_bytes(px)).to_le_bytes());
    }
}

/// Reference for `super::over2_shuffle_row`: `layer` over the camera
/// pixel, then `top` over that, then the shuffle.
pub fn over2_shuffle_row(
    cam: &[u8],
    layer: &[u8],
    top: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    reverse: bool,
) {
    let m = ShiftMap::new(map);
    let n = cam.len() / 4;
    for (j, d) in dst.chunks_exact_mut(4).enumerate() {
        let k = if reverse { n - 1 - j } else { j };
        let mut px = [0u8; 4];
        px.copy_from_slice(&cam[k * 4..k * 4 + 4]);
        crate::imaging::blend::scalar::over_row(&mut px, &layer[k * 4..k * 4 + 4]);
        crate::imaging::blend::scalar::over_row(&mut px, &top[k * 4..k * 4 + 4]);
        d.copy_from_slice(&m.apply(u32::from_le_bytes(px)).to_le_bytes());
    }
}

/// The scaled/rotated paths of the fused conversion: destination pixel `j`
/// (of `bytes_pp` bytes) is the low bytes of `px(j)`.
pub fn gather_with(cols: &[u32], dst: &mut [u8], bytes_pp: usize, px: impl Fn(usize) -> u32) {
    for (j, d) in dst.chunks_exact_mut(bytes_pp).take(cols.len()).enumerate() {
        d.copy_from_slice(&px(j).to_le_bytes()[..bytes_pp]);
    }
}

/// Channel `ch` of value `c` at lane `lane` through `super::Pack16Lanes`,
/// unshifted: the reference of the SIMD packers (and their tails).
#[inline(always)]
pub fn pack16_channel(c: u32, ch: usize, lane: usize, k: &super::Pack16Lanes) -> u32 {
    let u = c as f32 * k.mul[ch] + k.add[ch][lane];
    ((u * k.inv[ch]) as i32).min(k.max[ch]) as u32
}

/// One RGBA word at lane `lane` (`i & 3` of its position in the run)
/// through `super::Pack16Lanes`.
#[inline(always)]
pub fn pack16_px(v: u32, lane: usize, k: &super::Pack16Lanes) -> u16 {
    let b = v.to_le_bytes();
    let mut out = k.fixed;
    for (ch, &c) in b[..3].iter().enumerate() {
        out |= pack16_channel(c as u32, ch, lane, k) << k.shift[ch];
    }
    out as u16
}

/// Packs the RGBA pixels of `src` into 16-bit little-endian pixels in
/// `dst` (reversed when `reverse`): the reference of the SIMD packers.
pub fn pack16_row(src: &[u8], dst: &mut [u8], k: &super::Pack16Lanes, reverse: bool) {
    let n = (src.len() / 4).min(dst.len() / 2);
    for i in 0..n {
        let j = if reverse { n - 1 - i } else { i };
        dst[j * 2..j * 2 + 2].copy_from_slice(&pack16_px(word(src, i * 4), i & 3, k).to_le_bytes());
    }
}

/// Packs the RGBA pixels of `src` into 3-byte pixels in `dst` (reversed
/// when `reverse`), destination byte `j` taking source byte `map[j]`: the
/// reference of `sse41::bytes24_row`.
pub fn bytes24_row(src: &[u8], dst: &mut [u8], map: [u8; 3], reverse: bool) {
    let n = (src.len() / 4).min(dst.len() / 3);
    for i in 0..n {
        let j = if reverse { n - 1 - i } else { i };
        for (k, &m) in map.iter().enumerate() {
            dst[j * 3 + k] = src[i * 4 + m as usize];
        }
    }
}
