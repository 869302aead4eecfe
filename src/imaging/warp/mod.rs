//! Backward warping: bilinear resampling of a premultiplied RGBA garment crop
//! through a [`GridMap`] into an output-size layer, within a bounding box.
//!
//! The grid is interpolated inside the sampling loop, one output row at a
//! time: the node values of the row are blended vertically in `f32`, turned
//! into 16.16 fixed point, and stepped across each cell in integers. The
//! per-pixel sampling is pure integer arithmetic (7-bit bilinear weights,
//! exact rounding), so every SIMD level produces bit-identical output to
//! `scalar.rs`. Pixels outside the source read as transparent, so the
//! garment's border is anti-aliased rather than clamped or smeared.
//!
//! Invariant: [`Resampler`] allocates its row scratch in `new` (for the
//! largest output width) and nothing afterwards.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
pub mod sse41;

use super::mls::GridMap;
use super::simd::SimdLevel;
use super::{RgbaView, RgbaViewMut};

/// Fractional bits of the source coordinates handed to the row kernels.
pub const COORD_FRAC_BITS: u32 = 16;
/// Bits of each bilinear weight (weights run 0..=128).
pub const WEIGHT_BITS: u32 = 7;
/// Source coordinates are clamped to +-this many pixels before conversion to
/// fixed point, so that no garment crop ever overflows the 16.16 range.
pub const COORD_LIMIT_PX: f32 = 8192.0;

/// Resamples garment crops through grid maps; holds the SIMD level and the
/// per-row scratch.
#[derive(Clone, Debug)]
pub struct Resampler {
    level: SimdLevel,
    /// Interleaved (x, y) 16.16 source coordinates of one output row.
    coords: Vec<i32>,
    /// Node values of the current row, 16.16.
    row_nodes: Vec<[i32; 2]>,
}

impl Resampler {
    /// A resampler for output rows up to `max_w` pixels wide running at
    /// `level` (use [`SimdLevel::capped`] to pick it).
    pub fn new(max_w: u32, max_grid_cols: u32, level: SimdLevel) -> Resampler {
        Resampler {
            level: level.min(SimdLevel::detect()),
            coords: vec![0; max_w as usize * 2],
            row_nodes: vec![[0; 2]; max_grid_cols as usize + 1],
        }
    }

    /// The level this resampler runs at.
    pub fn level(&self) -> SimdLevel {
        self.level
    }

    /// Fills `dst` within `bbox = [x0, y0, x1, y1)` (output pixels, clipped to
    /// `dst`) with `src` sampled through `grid`; pixels of `dst` outside the
    /// box are untouched. The grid must cover the box (as
    /// [`GridMap::build`] with the same box makes it).
    pub fn resample(
        &mut self,
        src: &RgbaView<'_>,
        grid: &GridMap,
        bbox: [u32; 4],
        dst: &mut RgbaViewMut<'_>,
    ) {
        let x1 = bbox[2].min(dst.width);
        let y1 = bbox[3].min(dst.height);
        let (x0, y0) = (bbox[0], bbox[1]);
        if x0 >= x1 || y0 >= y1 || grid.cols < 2 || grid.rows < 2 {
            return;
        }
        let w = (x1 - x0) as usize;
        if w * 2 > self.coords.len() || grid.cols as usize > self.row_nodes.len() {
            return;
        }
        let c = grid.cell as i32;
        let inv_c = 1.0 / grid.cell as f32;
        let scale = (1u32 << COORD_FRAC_BITS) as f32;
        for y in y0..y1 {
            let gy = y as i32 - grid.y0;
            if gy < 0 {
                continue;
            }
            let j = ((gy / c) as u32).min(grid.rows - 2);
            let ty = (gy - j as i32 * c) as f32 * inv_c;
            for i in 0..grid.cols {
                let a = grid.node(i, j);
                let b = grid.node(i, j + 1);
                let v = [a[0] + (b[0] - a[0]) * ty, a[1] + (b[1] - a[1]) * ty];
                self.row_nodes[i as usize] = [to_fixed(v[0], scale), to_fixed(v[1], scale)];
            }
            fill_row_coords(
                &self.row_nodes[..grid.cols as usize],
                x0 as i32 - grid.x0,
                c,
                &mut self.coords[..w * 2],
            );
            let s = y as usize * dst.stride + x0 as usize * 4;
            let out = &mut dst.data[s..s + w * 4];
            let coords = &self.coords[..w * 2];
            sample_row(self.level, src, coords, out);
        }
    }
}

#[inline]
fn to_fixed(v: f32, scale: f32) -> i32 {
    let v = if v.is_finite() { v } else { -COORD_LIMIT_PX };
    // Add 0.5 and truncate (`f32::round` is a libm call on the baseline
    // target); off by at most 1/65536 px for negative values, at every level.
    (v.clamp(-COORD_LIMIT_PX, COORD_LIMIT_PX) * scale + 0.5) as i32
}

/// Steps the row's node values across each cell: pixel `gx0 + k` (grid
/// coordinates) gets `L + ((R - L) / c) * t` for its cell `[L, R]`, `t` its
/// offset in the cell.
fn fill_row_coords(nodes: &[[i32; 2]], gx0: i32, c: i32, out: &mut [i32]) {
    let n = out.len() / 2;
    // A float reciprocal instead of two integer divisions per cell (the
    // step's rounding differs by at most 1/65536 px, identically at every
    // SIMD level since this code is shared).
    let inv_c = 1.0 / c as f32;
    let last = nodes.len() as i32 - 2;
    let mut k = 0usize;
    while k < n {
        let gx = gx0 + k as i32;
        let i = (gx.max(0) / c).min(last.max(0));
        let t0 = gx - i * c;
        let (l, r) = (nodes[i as usize], nodes[i as usize + 1]);
        let step = [
            ((r[0] - l[0]) as f32 * inv_c) as i32,
            ((r[1] - l[1]) as f32 * inv_c) as i32,
        ];
        let mut cx = l[0] + step[0] * t0;
        let mut cy = l[1] + step[1] * t0;
        let run = ((c - t0).max(1) as usize).min(n - k);
        for px in out[k * 2..(k + run) * 2].chunks_exact_mut(2) {
            px[0] = cx;
            px[1] = cy;
            cx += step[0];
            cy += step[1];
        }
        k += run;
    }
}

/// Samples one row at `level`: `coords` holds interleaved 16.16 source
/// coordinates, `out` receives `coords.len() / 2` RGBA pixels.
pub fn sample_row(level: SimdLevel, src: &RgbaView<'_>, coords: &[i32], out: &mut [u8]) {
    assert_eq!(
        coords.len() * 2,
        out.len(),
        "one RGBA pixel per coordinate pair"
    );
    assert!(
        src.height == 0
            || src.data.len() >= (src.height as usize - 1) * src.stride + src.width as usize * 4,
        "source view smaller than its size"
    );
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 is present (checked above); the slices satisfy the
            // kernel's length contract (asserted above).
            unsafe { avx2::sample_row(src, coords, out) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1 (and SSSE3, implied on every SSE4.1 CPU) is
            // present; the slice contract is asserted above.
            unsafe { sse41::sample_row(src, coords, out) }
        }
        _ => scalar::sample_row(src, coords, out),
    }
}
