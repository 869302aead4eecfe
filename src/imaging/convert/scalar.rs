//! Scalar conversion kernels: the table gather every path can fall back to,
//! and the reference byte shuffle the SIMD files reproduce.

use super::{FILL_OPAQUE, FILL_ZERO};

/// One pixel through a `Bytes32` map.
#[inline(always)]
pub fn shuffle_px(s: &[u8], d: &mut [u8], map: [u8; 4]) {
    for j in 0..4 {
        d[j] = match map[j] {
            FILL_OPAQUE => 0xFF,
            FILL_ZERO => 0,
            m => s[m as usize],
        };
    }
}

/// Reference for `super::shuffle_row`.
pub fn shuffle_row(src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    let n = src.len() / 4;
    for (j, d) in dst.chunks_exact_mut(4).enumerate() {
        let k = if reverse { n - 1 - j } else { j };
        shuffle_px(&src[k * 4..k * 4 + 4], d, map);
    }
}

/// Scaled/rotated 32-bit byte-aligned rows: pixel `j` comes from
/// `src[base + cols[j]]`.
pub fn gather_bytes32(src: &[u8], base: usize, cols: &[u32], dst: &mut [u8], map: [u8; 4]) {
    for (&c, d) in cols.iter().zip(dst.chunks_exact_mut(4)) {
        let o = base + c as usize;
        shuffle_px(&src[o..o + 4], d, map);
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
    let phases = if dither.is_some() { 16 } else { 1 };
    let (lr, rest) = lut.split_at(phases * 256);
    let (lg, lb) = rest.split_at(phases * 256);
    for (j, (&c, d)) in cols.iter().zip(dst.chunks_exact_mut(bytes_pp)).enumerate() {
        let o = base + c as usize;
        let ph = match dither {
            Some((row, dx0)) => (row + ((dx0 + j) & 3)) * 256,
            None => 0,
        };
        let v = lr[ph + src[o] as usize]
            | lg[ph + src[o + 1] as usize]
            | lb[ph + src[o + 2] as usize]
            | fixed;
        d.copy_from_slice(&v.to_le_bytes()[..bytes_pp]);
    }
}

/// Fills a row with one packed value.
pub fn fill(row: &mut [u8], v: u32, bytes_pp: usize) {
    let b = v.to_le_bytes();
    for d in row.chunks_exact_mut(bytes_pp) {
        d.copy_from_slice(&b[..bytes_pp]);
    }
}
