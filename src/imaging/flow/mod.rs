//! Dense optical flow in the manner of DIS (Kroeger, Timofte, Dai and Van
//! Gool, "Fast Optical Flow using Dense Inverse Search", ECCV 2016):
//! a coarse-to-fine image pyramid; at each level an inverse-compositional
//! Gauss-Newton search of 8x8 patches (mean-normalised cost, Sobel
//! template gradients, damped steps, two sweeps with spatial propagation: forward
//! from the left and upper neighbours, backward from the right and lower
//! ones); densification by photometric-error-weighted averaging; and an
//! optional variational refinement (brightness and gradient constancy, each
//! normalised by its local gradient, total-variation smoothness, Charbonnier
//! penalties, red-black SOR). Large motions: the pyramid starts at the
//! coarsest level whose smaller side still holds a patch (the reference
//! rule can stop a level finer), and the levels above the one just over
//! the finest take more and longer Gauss-Newton steps and box-filter their
//! densified flow, so that they converge instead of only starting to (the
//! residual a level leaves doubles on the next); the finest levels search
//! as before. The choices follow the paper's reference
//! implementation where this crate measured them better (the figures are in
//! `hardware-notes/benchmarks-x86_64.md`). Written here rather than taken
//! from a crate: no Rust crate provides DIS, and the allocation rule below
//! needs owned scratch.
//!
//! Flow `(u, v)` at pixel `x` of image A points to where that point is in
//! image B: `A(x) ~ B(x + flow(x))`. Images are 8-bit grey (or RGBA
//! reduced to grey), processed as `f32` in 0..255.
//!
//! Invariant: [`DisFlow::new`] allocates every pyramid level and scratch
//! plane for the largest size it will see; [`DisFlow::compute`] allocates
//! nothing and refuses larger inputs with [`FlowError`].
//!
//! SIMD: the kernels in `kernels.rs` are written lane-wise on 8-wide patch
//! rows and as plain plane loops; `scalar.rs` compiles them for the
//! baseline target, `sse41.rs` and `avx2.rs` compile the same bodies with
//! those features enabled (no FMA), and `mod.rs` dispatches on the
//! [`SimdLevel`] held by [`DisFlow`].

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod io;
mod kernels;
mod params;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
pub mod sse41;

use super::RgbaView;
use super::simd::SimdLevel;
pub use kernels::{BORDER, PS};
pub use params::{FlowParams, MAX_SMOOTHING, VariationalParams};

/// Why a flow cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FlowError {
    #[error("flow input {width}x{height} exceeds the {max_w}x{max_h} it was built for")]
    TooLarge {
        width: u32,
        height: u32,
        max_w: u32,
        max_h: u32,
    },
    #[error("flow inputs differ in size: {a_w}x{a_h} vs {b_w}x{b_h}")]
    SizeMismatch {
        a_w: u32,
        a_h: u32,
        b_w: u32,
        b_h: u32,
    },
    #[error("flow input {width}x{height} is smaller than one 8x8 patch")]
    TooSmall { width: u32, height: u32 },
    #[error("flow input buffer too short for {width}x{height} with stride {stride}")]
    Buffer {
        width: u32,
        height: u32,
        stride: usize,
    },
}

/// A borrowed 8-bit grey image.
#[derive(Clone, Copy, Debug)]
pub struct GrayView<'a> {
    pub width: u32,
    pub height: u32,
    pub stride: usize,
    pub data: &'a [u8],
}

/// One pyramid level's planes (all sized for the largest input).
#[derive(Clone, Debug, Default)]
pub struct Level {
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) pstride: usize,
    pub(crate) i0: Vec<f32>,
    pub(crate) i1p: Vec<f32>,
    pub(crate) ix: Vec<f32>,
    pub(crate) iy: Vec<f32>,
    pub(crate) u: Vec<f32>,
    pub(crate) v: Vec<f32>,
    pub(crate) npx: usize,
    pub(crate) npy: usize,
    pub(crate) stride: usize,
    pub(crate) pu: Vec<f32>,
    pub(crate) pv: Vec<f32>,
    /// Densification's weighted sums of one row: u, v, weights.
    pub(crate) dense_rows: Vec<f32>,
    /// Per patch: inverse Hessian `(i11, i12, i22)` and gradient sums.
    pub(crate) pgeo: Vec<[f32; 5]>,
    // Variational refinement scratch: derivatives of the averaged images
    // (x, y, temporal and second), the increment, the system coefficients
    // and the smoothness weights of each pixel's right and lower edge.
    pub(crate) warped: Vec<f32>,
    pub(crate) rx: Vec<f32>,
    pub(crate) ry: Vec<f32>,
    pub(crate) rt: Vec<f32>,
    pub(crate) gxx: Vec<f32>,
    pub(crate) gxy: Vec<f32>,
    pub(crate) gyy: Vec<f32>,
    pub(crate) gxt: Vec<f32>,
    pub(crate) gyt: Vec<f32>,
    pub(crate) du: Vec<f32>,
    pub(crate) dv: Vec<f32>,
    pub(crate) a11: Vec<f32>,
    pub(crate) a12: Vec<f32>,
    pub(crate) a22: Vec<f32>,
    pub(crate) b1: Vec<f32>,
    pub(crate) b2: Vec<f32>,
    pub(crate) er: Vec<f32>,
    pub(crate) ed: Vec<f32>,
    /// One row of SOR results (red-black half-sweeps).
    pub(crate) row_u: Vec<f32>,
    pub(crate) row_v: Vec<f32>,
    /// Box-filter scratch: one row with its replicated ends, the ring of
    /// horizontal sums and the running column sums.
    pub(crate) box_row: Vec<f32>,
    pub(crate) box_ring: Vec<f32>,
    pub(crate) box_col: Vec<f32>,
}

fn patch_count(n: usize, stride: usize) -> usize {
    if n < PS {
        0
    } else {
        (n - PS).div_ceil(stride) + 1
    }
}

impl Level {
    fn with_capacity(w: usize, h: usize, stride: usize, refine: bool) -> Level {
        let n = w * h;
        let np = patch_count(w, stride) * patch_count(h, stride);
        let pn = (w + 2 * BORDER) * (h + 2 * BORDER);
        let r = if refine { n } else { 0 };
        Level {
            i0: vec![0.0; n],
            i1p: vec![0.0; pn],
            ix: vec![0.0; n],
            iy: vec![0.0; n],
            u: vec![0.0; n],
            v: vec![0.0; n],
            pu: vec![0.0; np],
            pv: vec![0.0; np],
            pgeo: vec![[0.0; 5]; np],
            dense_rows: vec![0.0; 3 * w],
            warped: vec![0.0; r],
            rx: vec![0.0; r],
            ry: vec![0.0; r],
            rt: vec![0.0; r],
            gxx: vec![0.0; r],
            gxy: vec![0.0; r],
            gyy: vec![0.0; r],
            gxt: vec![0.0; r],
            gyt: vec![0.0; r],
            du: vec![0.0; r],
            dv: vec![0.0; r],
            a11: vec![0.0; r],
            a12: vec![0.0; r],
            a22: vec![0.0; r],
            b1: vec![0.0; r],
            b2: vec![0.0; r],
            er: vec![0.0; r],
            ed: vec![0.0; r],
            row_u: vec![0.0; if refine { w } else { 0 }],
            row_v: vec![0.0; if refine { w } else { 0 }],
            box_row: vec![0.0; w + 2 * MAX_SMOOTHING as usize],
            box_ring: vec![0.0; (2 * MAX_SMOOTHING as usize + 2) * (w + kernels::RING_PAD)],
            box_col: vec![0.0; w],
            ..Level::default()
        }
    }

    fn set_size(&mut self, w: usize, h: usize, stride: usize) {
        self.w = w;
        self.h = h;
        self.pstride = w + 2 * BORDER;
        self.stride = stride;
        self.npx = patch_count(w, stride);
        self.npy = patch_count(h, stride);
    }

    /// Left edge of patch column `i` (the last patch is flush with the edge).
    #[inline(always)]
    pub(crate) fn patch_x(&self, i: usize) -> usize {
        (i * self.stride).min(self.w - PS)
    }

    #[inline(always)]
    pub(crate) fn patch_y(&self, j: usize) -> usize {
        (j * self.stride).min(self.h - PS)
    }
}

/// A dense flow field at input resolution, one plane per component.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlowField {
    pub width: u32,
    pub height: u32,
    pub u: Vec<f32>,
    pub v: Vec<f32>,
}

impl FlowField {
    /// A zero field.
    pub fn new(width: u32, height: u32) -> FlowField {
        let n = width as usize * height as usize;
        FlowField {
            width,
            height,
            u: vec![0.0; n],
            v: vec![0.0; n],
        }
    }

    /// The flow at pixel `(x, y)`.
    #[inline]
    pub fn at(&self, x: u32, y: u32) -> [f32; 2] {
        let q = y as usize * self.width as usize + x as usize;
        [self.u[q], self.v[q]]
    }
}

/// DIS optical flow with all its scratch.
#[derive(Clone, Debug)]
pub struct DisFlow {
    params: FlowParams,
    level: SimdLevel,
    max_w: u32,
    max_h: u32,
    levels: Vec<Level>,
    gray_a: Vec<u8>,
    gray_b: Vec<u8>,
    out: FlowField,
    up: UpTables,
}

/// Coarsest level index for a size. The DIS reference rule (`deep`
/// false): the level where the larger side is about four patches
/// (rounded), but never so coarse that the smaller side is below one
/// patch. `deep`: the coarsest level whose smaller side still holds a
/// patch, one level coarser than the reference rule for 4:3 images (the
/// same level for Sintel's 1024x436).
fn coarsest_level(w: u32, h: u32, deep: bool) -> u32 {
    let ps = PS as f32;
    let by_large = (w.max(h) as f32 / (4.0 * ps)).log2().round();
    let by_small = (w.min(h) as f32 / ps).log2().floor();
    let l = if deep {
        by_small
    } else {
        by_large.min(by_small)
    };
    l.max(0.0) as u32
}

impl DisFlow {
    /// Flow for inputs up to `max_w x max_h`.
    pub fn new(max_w: u32, max_h: u32, params: &FlowParams) -> DisFlow {
        let top = coarsest_level(max_w, max_h, params.deep_pyramid).max(params.finest_level);
        let refine = params.variational.outer > 0;
        let levels = (0..=top)
            .map(|l| {
                let (w, h) = ((max_w >> l).max(1) as usize, (max_h >> l).max(1) as usize);
                if l < params.finest_level {
                    // Only the input image is needed there.
                    let mut lv = Level::with_capacity(0, 0, 1, false);
                    lv.i0 = vec![0.0; w * h];
                    lv.i1p = vec![0.0; (w + 2 * BORDER) * (h + 2 * BORDER)];
                    lv
                } else {
                    Level::with_capacity(w, h, params.stride_at(l) as usize, refine)
                }
            })
            .collect();
        let n = max_w as usize * max_h as usize;
        DisFlow {
            params: *params,
            level: SimdLevel::capped(params.max_simd),
            max_w,
            max_h,
            levels,
            gray_a: vec![0; n],
            gray_b: vec![0; n],
            out: FlowField::new(max_w, max_h),
            up: UpTables {
                x0: vec![0; max_w as usize],
                tx: vec![0.0; max_w as usize],
                row: vec![0.0; max_w as usize],
            },
        }
    }

    /// The SIMD level the kernels run at.
    pub fn level(&self) -> SimdLevel {
        self.level
    }

    /// Forces a SIMD level (tests, benches); lowered to what the CPU has.
    pub fn set_level(&mut self, level: SimdLevel) {
        self.level = level.min(SimdLevel::detect());
    }

    /// The last result (input resolution).
    pub fn flow(&self) -> &FlowField {
        &self.out
    }

    /// Flow between two premultiplied RGBA images (reduced to luma).
    pub fn compute_rgba(
        &mut self,
        a: &RgbaView<'_>,
        b: &RgbaView<'_>,
    ) -> Result<&FlowField, FlowError> {
        self.check(a.width, a.height, b.width, b.height)?;
        for (img, dst) in [(a, 0), (b, 1)] {
            let n = img.width as usize * img.height as usize;
            let g = if dst == 0 {
                &mut self.gray_a[..n]
            } else {
                &mut self.gray_b[..n]
            };
            if img.data.len() < (img.height as usize - 1) * img.stride + img.width as usize * 4 {
                return Err(FlowError::Buffer {
                    width: img.width,
                    height: img.height,
                    stride: img.stride,
                });
            }
            rgba_to_gray(img, g);
        }
        let (w, h) = (a.width, a.height);
        let ga = std::mem::take(&mut self.gray_a);
        let gb = std::mem::take(&mut self.gray_b);
        let r = self
            .compute(
                &GrayView {
                    width: w,
                    height: h,
                    stride: w as usize,
                    data: &ga,
                },
                &GrayView {
                    width: w,
                    height: h,
                    stride: w as usize,
                    data: &gb,
                },
            )
            .map(|_| ());
        self.gray_a = ga;
        self.gray_b = gb;
        r.map(|_| &self.out)
    }

    fn check(&self, aw: u32, ah: u32, bw: u32, bh: u32) -> Result<(), FlowError> {
        if aw != bw || ah != bh {
            return Err(FlowError::SizeMismatch {
                a_w: aw,
                a_h: ah,
                b_w: bw,
                b_h: bh,
            });
        }
        if aw > self.max_w || ah > self.max_h {
            return Err(FlowError::TooLarge {
                width: aw,
                height: ah,
                max_w: self.max_w,
                max_h: self.max_h,
            });
        }
        let f = self.params.finest_level;
        if (aw >> f) < PS as u32 || (ah >> f) < PS as u32 {
            return Err(FlowError::TooSmall {
                width: aw,
                height: ah,
            });
        }
        Ok(())
    }

    /// Flow from `a` to `b` (same size, at most the size given to `new`).
    pub fn compute(&mut self, a: &GrayView<'_>, b: &GrayView<'_>) -> Result<&FlowField, FlowError> {
        self.check(a.width, a.height, b.width, b.height)?;
        for g in [a, b] {
            if g.data.len() < (g.height as usize - 1) * g.stride + g.width as usize {
                return Err(FlowError::Buffer {
                    width: g.width,
                    height: g.height,
                    stride: g.stride,
                });
            }
        }
        let (w, h) = (a.width as usize, a.height as usize);
        let fin = self.params.finest_level as usize;
        let top = (coarsest_level(a.width, a.height, self.params.deep_pyramid) as usize)
            .max(fin)
            .min(self.levels.len() - 1);
        // Pyramid.
        {
            let l0 = &mut self.levels[0];
            l0.w = w;
            l0.h = h;
            for y in 0..h {
                let src = &a.data[y * a.stride..y * a.stride + w];
                for (o, &s) in l0.i0[y * w..(y + 1) * w].iter_mut().zip(src) {
                    *o = s as f32;
                }
            }
            fill_padded(&mut l0.i1p, b, w, h);
        }
        for l in 1..=top {
            let (lo, hi) = self.levels.split_at_mut(l);
            let (p, c) = (&lo[l - 1], &mut hi[0]);
            let (cw, ch) = ((p.w / 2).max(1), (p.h / 2).max(1));
            c.w = cw;
            c.h = ch;
            downsample(&p.i0, p.w, 0, &mut c.i0, cw, ch, 0, cw);
            let pps = p.w + 2 * BORDER;
            let cps = cw + 2 * BORDER;
            downsample(&p.i1p, pps, BORDER, &mut c.i1p, cw, ch, BORDER, cps);
            pad_borders(&mut c.i1p, cw, ch);
        }
        for l in fin..=top {
            let lv = &mut self.levels[l];
            let (lw, lh) = (lv.w, lv.h);
            lv.set_size(lw, lh, self.params.stride_at(l as u32) as usize);
            gradients(&lv.i0, lw, lh, &mut lv.ix, &mut lv.iy);
        }
        // Coarse to fine: the patches start from the coarser level's flow
        // (zero at the top).
        for l in (fin..=top).rev() {
            if l < top {
                let (lo, hi) = self.levels.split_at_mut(l + 1);
                init_patches(&hi[0], &mut lo[l]);
            } else {
                let lv = &mut self.levels[l];
                let np = lv.npx * lv.npy;
                lv.pu[..np].fill(0.0);
                lv.pv[..np].fill(0.0);
            }
            let lv = &mut self.levels[l];
            if lv.npx == 0 || lv.npy == 0 {
                let n = lv.w * lv.h;
                lv.u[..n].fill(0.0);
                lv.v[..n].fill(0.0);
                continue;
            }
            let st = self.params.settings_at(l as u32, top as u32);
            run_level(self.level, lv, &self.params, &st);
        }
        // To input resolution.
        self.out.width = a.width;
        self.out.height = a.height;
        if fin == 0 {
            // Level 0 and the output have the same capacity: exchange them
            // rather than copy (level 0's planes are scratch until the
            // next call overwrites them).
            std::mem::swap(&mut self.out.u, &mut self.levels[0].u);
            std::mem::swap(&mut self.out.v, &mut self.levels[0].v);
        } else {
            let f = &self.levels[fin];
            upsample_by(&f.u, f.w, f.h, &mut self.out.u, w, h, &mut self.up);
            upsample_by(&f.v, f.w, f.h, &mut self.out.v, w, h, &mut self.up);
        }
        Ok(&self.out)
    }
}

fn run_level(level: SimdLevel, lv: &mut Level, p: &FlowParams, s: &kernels::LevelSettings) {
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 is present (checked).
            unsafe { avx2::run_level(lv, p, s) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1 is present (checked).
            unsafe { sse41::run_level(lv, p, s) }
        }
        _ => scalar::run_level(lv, p, s),
    }
}

/// The starting flow of each of `f`'s patches: the coarser level's dense
/// flow bilinearly sampled at the patch centre and doubled. Only these
/// samples of an upsampled field are ever read (densification rewrites the
/// dense planes), so the field itself is not built. The pyramid halves
/// each side exactly (odd rows and columns dropped), so fine pixel `x`
/// sits at coarse `(x + 0.5) / 2 - 0.5`.
fn init_patches(c: &Level, f: &mut Level) {
    let tap = |x: usize, n: usize| {
        let p = ((x as f32 + 0.5) * 0.5 - 0.5).clamp(0.0, (n - 1) as f32);
        let i0 = (p as usize).min(n.saturating_sub(2));
        (i0, (i0 + 1).min(n - 1), p - i0 as f32)
    };
    let cw = c.w;
    for j in 0..f.npy {
        let (y0, y1, ty) = tap(f.patch_y(j) + PS / 2, c.h);
        for i in 0..f.npx {
            let (x0, x1, tx) = tap(f.patch_x(i) + PS / 2, cw);
            let sample = |p: &[f32]| {
                let (r0, r1) = (&p[y0 * cw..], &p[y1 * cw..]);
                let a = r0[x0] + tx * (r0[x1] - r0[x0]);
                let b = r1[x0] + tx * (r1[x1] - r1[x0]);
                2.0 * (a + ty * (b - a))
            };
            let k = j * f.npx + i;
            f.pu[k] = sample(&c.u);
            f.pv[k] = sample(&c.v);
        }
    }
}

/// Luma (BT.601 integer weights) of premultiplied RGBA: transparent pixels
/// read as black, so a garment's outline is an edge the flow can follow.
pub fn rgba_to_gray(img: &RgbaView<'_>, out: &mut [u8]) {
    let w = img.width as usize;
    for y in 0..img.height as usize {
        let row = &img.data[y * img.stride..y * img.stride + w * 4];
        for (o, p) in out[y * w..(y + 1) * w].iter_mut().zip(row.chunks_exact(4)) {
            *o = ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32 + 128) >> 8) as u8;
        }
    }
}

fn fill_padded(dst: &mut [f32], b: &GrayView<'_>, w: usize, h: usize) {
    let ps = w + 2 * BORDER;
    for y in 0..h {
        let row = &b.data[y * b.stride..y * b.stride + w];
        let d = &mut dst[(y + BORDER) * ps + BORDER..(y + BORDER) * ps + BORDER + w];
        for (o, &s) in d.iter_mut().zip(row) {
            *o = s as f32;
        }
    }
    pad_borders(dst, w, h);
}

/// Replicates the edge pixels of the `w x h` interior into the border.
fn pad_borders(dst: &mut [f32], w: usize, h: usize) {
    let ps = w + 2 * BORDER;
    for y in BORDER..BORDER + h {
        let r = &mut dst[y * ps..(y + 1) * ps];
        let (l, rr) = (r[BORDER], r[BORDER + w - 1]);
        r[..BORDER].fill(l);
        r[BORDER + w..].fill(rr);
    }
    for y in 0..BORDER {
        dst.copy_within((BORDER * ps)..(BORDER + 1) * ps, y * ps);
        let last = (BORDER + h - 1) * ps;
        dst.copy_within(last..last + ps, (BORDER + h + y) * ps);
    }
}

/// 2x2 box downsampling of the interior at offset `so` of `src` (row stride
/// `ss`) into `cw x ch` at offset `co` of `dst` (stride `cs`).
#[allow(clippy::too_many_arguments)]
fn downsample(
    src: &[f32],
    ss: usize,
    so: usize,
    dst: &mut [f32],
    cw: usize,
    ch: usize,
    co: usize,
    cs: usize,
) {
    for y in 0..ch {
        let r0 = (so + 2 * y) * ss + so;
        let r1 = r0 + ss;
        let d = (co + y) * cs + co;
        for x in 0..cw {
            dst[d + x] = 0.25
                * (src[r0 + 2 * x] + src[r0 + 2 * x + 1] + src[r1 + 2 * x] + src[r1 + 2 * x + 1]);
        }
    }
}

/// Sobel gradients (3x3, scaled to intensity per pixel), edges replicated.
/// The reference code's choice: the smoothing across the derivative makes
/// the patch search markedly more accurate than plain central differences
/// (alley_1: 0.48 against 0.54 px EPE at the same settings).
fn gradients(img: &[f32], w: usize, h: usize, gx: &mut [f32], gy: &mut [f32]) {
    for y in 0..h {
        let (ym, yp) = (y.saturating_sub(1) * w, (y + 1).min(h - 1) * w);
        let r = y * w;
        let (a, b, c) = (&img[ym..ym + w], &img[r..r + w], &img[yp..yp + w]);
        let (ox, oy) = (&mut gx[r..r + w], &mut gy[r..r + w]);
        // The two edge columns, with the neighbour replicated.
        for x in [0, w - 1] {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let right = a[xp] + 2.0 * b[xp] + c[xp];
            let left = a[xm] + 2.0 * b[xm] + c[xm];
            let down = c[xm] + 2.0 * c[x] + c[xp];
            let up = a[xm] + 2.0 * a[x] + a[xp];
            ox[x] = 0.125 * (right - left);
            oy[x] = 0.125 * (down - up);
        }
        if w < 3 {
            continue;
        }
        // The interior as plain slice arithmetic the compiler vectorises:
        // the same sums in the same order as the edge columns.
        let n = w - 2;
        let (al, ac, ar) = (&a[..n], &a[1..n + 1], &a[2..]);
        let (bl, br) = (&b[..n], &b[2..]);
        let (cl, cc, cr) = (&c[..n], &c[1..n + 1], &c[2..]);
        let (ox, oy) = (&mut ox[1..n + 1], &mut oy[1..n + 1]);
        for i in 0..n {
            let right = ar[i] + 2.0 * br[i] + cr[i];
            let left = al[i] + 2.0 * bl[i] + cl[i];
            let down = cl[i] + 2.0 * cc[i] + cr[i];
            let up = al[i] + 2.0 * ac[i] + ar[i];
            ox[i] = 0.125 * (right - left);
            oy[i] = 0.125 * (down - up);
        }
    }
}

/// Column tables for [`upsample_by`], one entry per destination column.
#[derive(Clone, Debug, Default)]
struct UpTables {
    x0: Vec<u32>,
    tx: Vec<f32>,
    /// One vertically interpolated source row (exact doubling).
    row: Vec<f32>,
}

/// Bilinear upsampling of a flow plane to another size, values scaled by the
/// size ratio (flow in pixels of the finer level).
fn upsample_by(
    src: &[f32],
    sw: usize,
    sh: usize,
    dst: &mut [f32],
    dw: usize,
    dh: usize,
    t: &mut UpTables,
) {
    if dw == 2 * sw && dh == 2 * sh && sw >= 2 && sh >= 2 {
        upsample_2x(src, sw, sh, dst, &mut t.row);
        return;
    }
    let (rx, ry) = (sw as f32 / dw as f32, sh as f32 / dh as f32);
    let k = dw as f32 / sw as f32;
    for x in 0..dw {
        let fx = ((x as f32 + 0.5) * rx - 0.5).clamp(0.0, (sw - 1) as f32);
        let x0 = (fx as usize).min(sw.saturating_sub(2));
        t.x0[x] = x0 as u32;
        t.tx[x] = fx - x0 as f32;
    }
    let x1off = usize::from(sw > 1);
    for y in 0..dh {
        let fy = ((y as f32 + 0.5) * ry - 0.5).clamp(0.0, (sh - 1) as f32);
        let y0 = (fy as usize).min(sh.saturating_sub(2));
        let ty = fy - y0 as f32;
        let y1 = (y0 + 1).min(sh - 1);
        let (r0, r1) = (&src[y0 * sw..(y0 + 1) * sw], &src[y1 * sw..(y1 + 1) * sw]);
        let out = &mut dst[y * dw..(y + 1) * dw];
        for ((o, &x0), &tx) in out.iter_mut().zip(&t.x0[..dw]).zip(&t.tx[..dw]) {
            let x0 = x0 as usize;
            let a = r0[x0] + tx * (r0[x0 + x1off] - r0[x0]);
            let b = r1[x0] + tx * (r1[x0 + x1off] - r1[x0]);
            *o = k * (a + ty * (b - a));
        }
    }
}

/// [`upsample_by`] for an exact doubling of both sides (the common case:
/// even level sizes): the same bilinear weights, 1/4 and 3/4, with the
/// vertical blend done once per source row.
fn upsample_2x(src: &[f32], sw: usize, sh: usize, dst: &mut [f32], row: &mut [f32]) {
    let dw = 2 * sw;
    let t = &mut row[..sw];
    for y in 0..2 * sh {
        // Source rows and the weight of the second (clamped at the edges).
        let (y0, y1, ty) = if y % 2 == 0 {
            let i = y / 2;
            (i.saturating_sub(1), i, if i == 0 { 0.0 } else { 0.75 })
        } else {
            let i = y / 2;
            (i, (i + 1).min(sh - 1), if i + 1 < sh { 0.25 } else { 0.0 })
        };
        let (r0, r1) = (&src[y0 * sw..(y0 + 1) * sw], &src[y1 * sw..(y1 + 1) * sw]);
        for ((o, &a), &b) in t.iter_mut().zip(r0).zip(r1) {
            *o = 2.0 * (a + ty * (b - a));
        }
        let out = &mut dst[y * dw..(y + 1) * dw];
        out[0] = t[0];
        for x in 1..sw {
            let (a, b) = (t[x - 1], t[x]);
            out[2 * x - 1] = a + 0.25 * (b - a);
            out[2 * x] = a + 0.75 * (b - a);
        }
        out[dw - 1] = t[sw - 1];
    }
}

#[cfg(test)]
mod tests;
