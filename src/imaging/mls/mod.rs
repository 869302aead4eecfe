//! Moving-least-squares image deformation (Schaefer, McPhail and Warren,
//! "Image Deformation Using Moving Least Squares", SIGGRAPH 2006), driven by
//! the skeleton's limb joints, evaluated as a backward map on a coarse grid.
//!
//! The map is *backward*: for an output pixel `v` near the shopper's joints
//! `p_i` it gives the point of the placed garment (model joints `q_i` after
//! [`Placement`]) to sample, then undoes the placement and the crop origin,
//! so one grid holds `output pixel -> garment-crop pixel` and one resampling
//! pass does placement and MLS together (see `super::warp`).
//!
//! Modes (the paper's closed forms, in complex-number notation): affine,
//! similarity and rigid (the default: it keeps local lengths, so cloth does
//! not stretch). Weights `w_i = c_i / |p_i - v|^(2 alpha)` with `c_i = 1`
//! for tracked joints and [`MlsParams::inferred_weight`] for inferred ones;
//! joints not tracked in either skeleton are left out.
//!
//! Grid evaluation runs at the [`SimdLevel`] the [`GridMap`] holds:
//! `scalar.rs` is the reference (one node at a time, [`deform`]);
//! `sse41.rs` (4 nodes per vector) and `avx2.rs` (8 nodes, fused
//! multiply-add) evaluate the same closed forms across nodes, all three
//! modes and any alpha at every level. Their sums run in another order
//! (and fused at AVX2) and their weights come from the hardware reciprocal
//! estimate (which differs between CPU makers), so they are not bit-exact:
//! the tests hold every level within [`SIMD_TOLERANCE_PX`] of scalar, and
//! nodes on a control point equal scalar exactly. [`GridMap::new`] runs at
//! the detected level; the renderer passes
//! [`SimdLevel::capped`]`(max_simd)`, so configuration only lowers it. Details of the vector
//! kernels (one body, `mls_kernel!`, expanded in each per-ISA file over
//! that file's lane helpers; the weights for alpha other than 1) are at
//! the macro.
//!
//! Invariant: [`GridMap`] allocates its node buffer once in `new` for the
//! largest bounding box (the output size); [`GridMap::build`] allocates
//! nothing at any level (the vector kernels keep their per-node scratch on
//! the stack).

use crate::util::param::ParamError;
use serde::Deserialize;

use super::placement::Placement;
use super::simd::SimdLevel;

mod control;
#[cfg(test)]
mod tests;

pub use control::{
    ARM_BONES, COVERED_SHARE, ControlMask, ControlPoints, LIMB_BONES, LIMB_JOINTS, MAX_CONTROL,
    TORSO_JOINTS,
};
pub use scalar::deform;

/// Which family of transforms MLS fits locally.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MlsMode {
    /// Rotation + translation (keeps local lengths).
    #[default]
    Rigid,
    /// Rotation + uniform scale + translation.
    Similarity,
    /// Any linear map + translation (may shear).
    Affine,
}

/// MLS settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlsParams {
    /// Warp the garment onto the shopper's limbs. When false the garment is
    /// only placed (translate and scale): no control point is used, so the
    /// deformation is the identity. Default true.
    pub enabled: bool,
    /// Local transform family. Default rigid.
    pub mode: MlsMode,
    /// Grid cell size in output pixels. Default 8.
    pub grid_px: u32,
    /// Weight falloff exponent (`w = 1/d^(2 alpha)`). Default 1.
    pub alpha: f32,
    /// Weight of an inferred joint relative to a tracked one. Default 0.3.
    pub inferred_weight: f32,
    /// Also use ShoulderCenter, Spine and HipCenter as control points, so the
    /// torso stays rigid between the limbs. Default true.
    pub torso_anchors: bool,
    /// Also use the middle of each upper arm and forearm, so a sleeve
    /// stays on its arm when the shopper's arm is raised otherwise than the
    /// model's (with the joints alone the torso anchors pulled the middle
    /// of the sleeve off the arm). Default true.
    pub arm_midpoints: bool,
    /// A limb bone of the shopper turned further than this from the
    /// model's (degrees, in the image) does not pull the garment: its end
    /// joint and the joints below it are left out, so a high kick does not
    /// drag a skirt up to the chest and fold it (0..=180; 180 = never).
    /// Default 75.
    pub max_bone_turn_deg: f32,
    /// The garment keeps its real length along the limbs: each limb joint
    /// pulls the garment to the point along the shopper's bone where the
    /// model's bone would end on the shopper's body ([`Placement::limb`]),
    /// so a dress ends higher on a taller shopper's legs instead of being
    /// stretched to them. False: to the shopper's joints (the paper).
    /// Default true.
    ///
    /// [`Placement::limb`]: crate::imaging::placement::Placement::limb
    pub keep_length: bool,
}

impl Default for MlsParams {
    fn default() -> Self {
        MlsParams {
            enabled: true,
            mode: MlsMode::Rigid,
            grid_px: 8,
            alpha: 1.0,
            inferred_weight: 0.3,
            torso_anchors: true,
            arm_midpoints: true,
            max_bone_turn_deg: 75.0,
            keep_length: true,
        }
    }
}

impl MlsParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(2..=64).contains(&self.grid_px) {
            return Err(ParamError::new(
                "grid_px",
                format!("mls.grid_px = {}: must be 2..=64", self.grid_px),
            ));
        }
        if !(self.alpha.is_finite() && (0.25..=4.0).contains(&self.alpha)) {
            return Err(ParamError::new(
                "alpha",
                format!("mls.alpha = {}: must be 0.25..=4", self.alpha),
            ));
        }
        if !(0.0..=180.0).contains(&self.max_bone_turn_deg) {
            return Err(ParamError::new(
                "max_bone_turn_deg",
                format!(
                    "mls.max_bone_turn_deg = {}: must be 0..=180",
                    self.max_bone_turn_deg
                ),
            ));
        }
        if !(self.inferred_weight.is_finite() && (0.0..=1.0).contains(&self.inferred_weight)) {
            return Err(ParamError::new(
                "inferred_weight",
                format!(
                    "mls.inferred_weight = {}: must be 0..=1",
                    self.inferred_weight
                ),
            ));
        }
        Ok(())
    }
}

/// Largest distance, in output pixels, between a grid node of any SIMD level
/// and the scalar one that the tests accept (the sums run in another order
/// and, at AVX2, fused; measured well below this on the renderer's grids).
pub const SIMD_TOLERANCE_PX: f32 = 1e-3;

/// `mode` as the vector kernels' const parameter.
const RIGID: u8 = 0;
const SIMILARITY: u8 = 1;
const AFFINE: u8 = 2;

/// Squared distance below which the scalar code snaps a node onto its
/// control point (`deform` returns `q_i`).
const SNAP_D2: f32 = 1e-10;

/// The vector kernels hand every node closer than this (squared, output
/// pixels) to a control point to [`scalar::node`]: twice [`SNAP_D2`], so
/// that a fused squared distance cannot hide a node the scalar code snaps.
const SNAP_CHECK_D2: f32 = 2.0 * SNAP_D2;

/// Everything one grid evaluation needs, shared by the kernels of every
/// level: the control points (and a structure-of-arrays copy padded to MAX_CONTROL
/// lanes for the vector kernels), the weights, and the post map
/// `crop = placement^-1(mls(v)) - origin`.
struct NodeJob<'a> {
    cp: &'a ControlPoints,
    mode: MlsMode,
    alpha: f32,
    /// `alpha` with its 12 low mantissa bits cleared: times an exponent
    /// (at most 8 bits) the product is exact in `f32`.
    alpha_hi: f32,
    /// `alpha - alpha_hi` (exact).
    alpha_lo: f32,
    placement: Placement,
    origin: [f32; 2],
    x0: i32,
    y0: i32,
    cell: u32,
    cols: u32,
    px: [f32; MAX_CONTROL],
    py: [f32; MAX_CONTROL],
    qx: [f32; MAX_CONTROL],
    qy: [f32; MAX_CONTROL],
    c: [f32; MAX_CONTROL],
}

impl<'a> NodeJob<'a> {
    #[allow(clippy::too_many_arguments)] // the grid geometry, unpacked
    fn new(
        cp: &'a ControlPoints,
        params: &MlsParams,
        placement: &Placement,
        origin: [f32; 2],
        x0: i32,
        y0: i32,
        cell: u32,
        cols: u32,
    ) -> NodeJob<'a> {
        let alpha_hi = f32::from_bits(params.alpha.to_bits() & !0xfff);
        let mut job = NodeJob {
            cp,
            mode: params.mode,
            alpha: params.alpha,
            alpha_hi,
            alpha_lo: params.alpha - alpha_hi,
            placement: *placement,
            origin,
            x0,
            y0,
            cell,
            cols,
            px: [0.0; MAX_CONTROL],
            py: [0.0; MAX_CONTROL],
            qx: [0.0; MAX_CONTROL],
            qy: [0.0; MAX_CONTROL],
            c: [0.0; MAX_CONTROL],
        };
        for k in 0..cp.n.min(MAX_CONTROL) {
            job.px[k] = cp.p[k][0];
            job.py[k] = cp.p[k][1];
            job.qx[k] = cp.q[k][0];
            job.qy[k] = cp.q[k][1];
            job.c[k] = cp.c[k];
        }
        job
    }

    /// Output pixel of node `(i, j)`.
    #[inline]
    fn position(&self, i: u32, j: u32) -> [f32; 2] {
        [
            (self.x0 + (i * self.cell) as i32) as f32,
            (self.y0 + (j * self.cell) as i32) as f32,
        ]
    }

    /// The mode as the kernels' const parameter.
    fn mode_id(&self) -> u8 {
        match self.mode {
            MlsMode::Rigid => RIGID,
            MlsMode::Similarity => SIMILARITY,
            MlsMode::Affine => AFFINE,
        }
    }
}

/// The vector grid kernel, written once over a per-ISA set of lane helpers
/// and expanded in `sse41.rs` and `avx2.rs` with that file's
/// `#[target_feature]` string. The expanding module provides the vector
/// type `V`, its lane count `L` and these helpers (`#[target_feature]`
/// functions of the same feature string): `splat`, `zero`, `add`, `sub`,
/// `mul`, `div`, `rcp` (the hardware estimate), `min`, `max`, `sqrt`,
/// `abs`, `round` (to nearest),
/// `fmadd(a, b, c) = a * b + c`, `fnmadd(a, b, c) = c - a * b`, `gt`, `lt`
/// (lane masks), `select(mask, if_set, if_clear)`, `and`, `mask_bits`,
/// `load`, `store_pairs` (interleaved `[x, y]` nodes), `split_exponent`
/// (`d = 2^e * m`, `m` in `[1, 2)`, for positive normal `d`) and `pow2i`
/// (`2^n` for integral `n` in `-126..=127`).
///
/// Per block of `L` consecutive nodes (row-major, so a block may wrap to
/// the next grid row): first pass over the control points for the weights
/// (kept on the stack), the weighted centroids and the nearest squared
/// distance; second pass for the moments the mode needs; then the closed
/// forms and the post map. Nodes within `sqrt(SNAP_CHECK_D2)` of a control
/// point are redone by `scalar::node`, so a node on a control point gives
/// exactly the scalar result (its target).
///
/// Weights: `c / d2` for alpha = 1 (the default) from the reciprocal
/// estimate and one Newton step (relative error about 2e-7; a division
/// per control point bounded the loop). Otherwise `c * d2^-alpha` as `c * 2^(-alpha log2 d2)`:
/// `log2 d2 = e + log2 m` with `m` in `[sqrt(1/2), sqrt(2))`, `log2 m` from
/// the `atanh` series in `s = (m - 1) / (m + 1)` to `s^11` (truncation below
/// 1e-9); `alpha * e` is split exactly (`alpha_hi * e` has at most 20
/// significant bits), so only a few units in the last place of a number of
/// magnitude 2 reach the exponent: the weight is within about 3e-7 of
/// `powf`'s. `2^f` on `[-1/2, 1/2]` is its Taylor polynomial of degree 7
/// (truncation 5e-9). A weight above `2^127` (a node within about 1e-4 px of
/// a control point at alpha near 4, where `powf` overflows to infinity)
/// saturates there instead.
macro_rules! mls_kernel {
    ($feature:literal) => {
        use $crate::imaging::mls::{
            AFFINE, MAX_CONTROL, NodeJob, RIGID, SIMILARITY, SNAP_CHECK_D2, scalar,
        };

        /// Fills `out` (the grid's nodes, row-major, `job.cols` per row) as
        /// `scalar::fill_nodes` does, `L` nodes at a time.
        ///
        /// # Safety
        /// The CPU must support the instruction sets this file's
        /// `#[target_feature]` names.
        #[target_feature(enable = $feature)]
        pub unsafe fn fill_nodes(job: &NodeJob<'_>, out: &mut [[f32; 2]]) {
            if job.cp.n == 0 {
                // The identity plus the placement: nothing to vectorise.
                return scalar::fill_nodes(job, out);
            }
            match (job.alpha == 1.0, job.mode_id()) {
                (true, RIGID) => fill::<false, RIGID>(job, out),
                (true, SIMILARITY) => fill::<false, SIMILARITY>(job, out),
                (true, _) => fill::<false, AFFINE>(job, out),
                (false, RIGID) => fill::<true, RIGID>(job, out),
                (false, SIMILARITY) => fill::<true, SIMILARITY>(job, out),
                (false, _) => fill::<true, AFFINE>(job, out),
            }
        }

        #[target_feature(enable = $feature)]
        fn fill<const POW: bool, const MODE: u8>(job: &NodeJob<'_>, out: &mut [[f32; 2]]) {
            let total = out.len();
            let cols = job.cols.max(1) as usize;
            // Node indices of the block's lanes as floats (exact integers):
            // column `fi`, row `fj`, stepped by `L` and wrapped at `cols`.
            let mut lane = [0.0f32; L];
            for (l, v) in lane.iter_mut().enumerate() {
                *v = l as f32;
            }
            let (mut fi, mut fj) = (load(&lane), zero());
            let cols_f = splat(cols as f32);
            wrap(&mut fi, &mut fj, cols_f);
            let cell = splat(job.cell as f32);
            let (x0, y0) = (splat(job.x0 as f32), splat(job.y0 as f32));
            // The control points splatted once (`p`, `q`, `c`), so that the
            // loops below take them as memory operands instead of
            // broadcasting each anew; and the weights of one block, kept for
            // the second pass (entries past the control point count are
            // never read).
            let mut cpv = [[zero(); 5]; MAX_CONTROL];
            for (t, v) in cpv.iter_mut().enumerate().take(job.cp.n) {
                *v = [
                    splat(job.px[t]),
                    splat(job.py[t]),
                    splat(job.qx[t]),
                    splat(job.qy[t]),
                    splat(job.c[t]),
                ];
            }
            let mut w = [zero(); MAX_CONTROL];
            let mut tail = [[0.0f32; 2]; L];
            let mut k = 0;
            while k < total {
                let m = L.min(total - k);
                // Exact: integers below 2^24 (as `NodeJob::position`).
                let vx = fmadd(fi, cell, x0);
                let vy = fmadd(fj, cell, y0);
                let (rx, ry, near) = block::<POW, MODE>(job, &cpv, vx, vy, &mut w);
                let dst = &mut out[k..k + m];
                match <&mut [[f32; 2]; L]>::try_from(&mut *dst) {
                    Ok(full) => store_pairs(rx, ry, full),
                    Err(_) => {
                        // Lanes past the last node are computed, not stored.
                        store_pairs(rx, ry, &mut tail);
                        dst.copy_from_slice(&tail[..m]);
                    }
                }
                let mut snap = mask_bits(lt(near, splat(SNAP_CHECK_D2))) & ((1u32 << m) - 1);
                while snap != 0 {
                    let l = snap.trailing_zeros() as usize;
                    let (i, j) = ((k + l) % cols, (k + l) / cols);
                    dst[l] = scalar::node(job, job.position(i as u32, j as u32));
                    snap &= snap - 1;
                }
                fi = add(fi, splat(L as f32));
                wrap(&mut fi, &mut fj, cols_f);
                k += m;
            }
        }

        /// Moves the lanes' node columns `fi` at or past `cols` to the next
        /// rows (`fj`), as often as needed (grids narrower than `L`).
        #[inline]
        #[target_feature(enable = $feature)]
        fn wrap(fi: &mut V, fj: &mut V, cols: V) {
            loop {
                let over = gt(*fi, sub(cols, splat(0.5)));
                if mask_bits(over) == 0 {
                    break;
                }
                *fi = sub(*fi, and(over, cols));
                *fj = add(*fj, and(over, splat(1.0)));
            }
        }

        /// `L` nodes at `(vx, vy)`: their crop coordinates and the nearest
        /// squared distance to a control point. `cpv` holds the control
        /// points splatted (`[px, py, qx, qy, c]`), `w` is scratch.
        #[inline]
        #[target_feature(enable = $feature)]
        fn block<const POW: bool, const MODE: u8>(
            job: &NodeJob<'_>,
            cpv: &[[V; 5]; MAX_CONTROL],
            vx: V,
            vy: V,
            w: &mut [V; MAX_CONTROL],
        ) -> (V, V, V) {
            let n = job.cp.n.min(MAX_CONTROL);
            let one = splat(1.0);
            let (mut sw, mut psx, mut psy, mut qsx, mut qsy) =
                (zero(), zero(), zero(), zero(), zero());
            let mut near = splat(f32::MAX);
            for t in 0..n {
                let [px, py, qx, qy, c] = cpv[t];
                let dx = sub(px, vx);
                let dy = sub(py, vy);
                let d2 = fmadd(dy, dy, mul(dx, dx));
                near = min(near, d2);
                let wt = if POW {
                    weight_pow(job, d2, c)
                } else {
                    // c / d2 by the reciprocal estimate and one Newton step
                    // (the division alone bounded this loop).
                    let r = rcp(d2);
                    mul(mul(c, r), fnmadd(d2, r, splat(2.0)))
                };
                w[t] = wt;
                sw = add(sw, wt);
                psx = fmadd(wt, dx, psx);
                psy = fmadd(wt, dy, psy);
                qsx = fmadd(wt, qx, qsx);
                qsy = fmadd(wt, qy, qsy);
            }
            // `psx, psy` is `p* - v`, as in scalar.
            let inv = div(one, sw);
            let (psx, psy) = (mul(psx, inv), mul(psy, inv));
            let (qsx, qsy) = (mul(qsx, inv), mul(qsy, inv));
            // Moments: mu = sum w q^ conj(p^) (re, im), |p^|^2 (pp); affine
            // keeps the 2x2 blocks sum w p^ p^T (a..) and sum w p^ q^T (b..).
            let (mut re, mut im, mut pp) = (zero(), zero(), zero());
            let (mut a11, mut a12, mut a22) = (zero(), zero(), zero());
            let (mut b11, mut b12, mut b21, mut b22) = (zero(), zero(), zero(), zero());
            for t in 0..n {
                // `p - v` again (cheaper than keeping it: Zen 1 stores one
                // 128-bit half per cycle).
                let [px, py, qx, qy, _] = cpv[t];
                let phx = sub(sub(px, vx), psx);
                let phy = sub(sub(py, vy), psy);
                let qhx = sub(qx, qsx);
                let qhy = sub(qy, qsy);
                let wx = mul(w[t], phx);
                let wy = mul(w[t], phy);
                if MODE == AFFINE {
                    a11 = fmadd(wx, phx, a11);
                    a12 = fmadd(wx, phy, a12);
                    a22 = fmadd(wy, phy, a22);
                    b11 = fmadd(wx, qhx, b11);
                    b12 = fmadd(wx, qhy, b12);
                    b21 = fmadd(wy, qhx, b21);
                    b22 = fmadd(wy, qhy, b22);
                } else {
                    re = fmadd(wy, qhy, fmadd(wx, qhx, re));
                    im = fnmadd(wy, qhx, fmadd(wx, qhy, im));
                    if MODE == SIMILARITY {
                        pp = fmadd(wy, phy, fmadd(wx, phx, pp));
                    }
                }
            }
            let dx = sub(zero(), psx);
            let dy = sub(zero(), psy);
            let (ox, oy) = if MODE == RIGID {
                let m = sqrt(add(mul(re, re), mul(im, im)));
                rotate_or_keep(re, im, m, dx, dy)
            } else if MODE == SIMILARITY {
                rotate_or_keep(re, im, pp, dx, dy)
            } else {
                let det = sub(mul(a11, a22), mul(a12, a12));
                let ok = gt(
                    abs(det),
                    mul(splat(1e-6), max(abs(mul(a11, a22)), splat(1e-12))),
                );
                // M = A^-1 B, f = d^T M.
                let inv = div(one, det);
                let (i11, i12, i22) = (mul(a22, inv), mul(sub(zero(), a12), inv), mul(a11, inv));
                let m11 = add(mul(i11, b11), mul(i12, b21));
                let m12 = add(mul(i11, b12), mul(i12, b22));
                let m21 = add(mul(i12, b11), mul(i22, b21));
                let m22 = add(mul(i12, b12), mul(i22, b22));
                let ax = add(mul(dx, m11), mul(dy, m21));
                let ay = add(mul(dx, m12), mul(dy, m22));
                // Collinear control points: similarity, as in scalar.
                let (sx, sy) = rotate_or_keep(add(b11, b22), sub(b12, b21), add(a11, a22), dx, dy);
                (select(ok, ax, sx), select(ok, ay, sy))
            };
            let (tx, ty) = (
                splat(job.placement.translate[0]),
                splat(job.placement.translate[1]),
            );
            let s = splat(job.placement.scale);
            let rx = sub(div(sub(add(ox, qsx), tx), s), splat(job.origin[0]));
            let ry = sub(div(sub(add(oy, qsy), ty), s), splat(job.origin[1]));
            (rx, ry, near)
        }

        /// `d` rotated and scaled by `(re, im) / den`, or `d` itself where
        /// `den <= 1e-12` (as scalar).
        #[inline]
        #[target_feature(enable = $feature)]
        fn rotate_or_keep(re: V, im: V, den: V, dx: V, dy: V) -> (V, V) {
            let ok = gt(den, splat(1e-12));
            let inv = div(splat(1.0), den);
            let (cs, sn) = (mul(re, inv), mul(im, inv));
            let ox = sub(mul(cs, dx), mul(sn, dy));
            let oy = add(mul(sn, dx), mul(cs, dy));
            (select(ok, ox, dx), select(ok, oy, dy))
        }

        /// `c * d2^-alpha` for positive normal `d2` (see the macro's
        /// documentation for the method and its error).
        #[inline]
        #[target_feature(enable = $feature)]
        fn weight_pow(job: &NodeJob<'_>, d2: V, c: V) -> V {
            let one = splat(1.0);
            let (e, m) = split_exponent(d2);
            let big = gt(m, splat(std::f32::consts::SQRT_2));
            let m = select(big, mul(m, splat(0.5)), m);
            let e = add(e, and(big, one));
            let s = div(sub(m, one), add(m, one));
            let s2 = mul(s, s);
            // log2 m = (2 / ln 2) * atanh(s), odd series.
            let mut p = splat(0.262_308_19);
            p = fmadd(p, s2, splat(0.320_598_9));
            p = fmadd(p, s2, splat(0.412_198_58));
            p = fmadd(p, s2, splat(0.577_078));
            p = fmadd(p, s2, splat(0.961_796_7));
            p = fmadd(p, s2, splat(2.885_39));
            let log2m = mul(s, p);
            // -alpha * log2 d2 = n + r, n integral, |r| < 3.
            let he = mul(splat(-job.alpha_hi), e);
            let n = round(he);
            let r = sub(
                sub(sub(he, n), mul(splat(job.alpha_lo), e)),
                mul(splat(job.alpha), log2m),
            );
            let k = round(r);
            let f = sub(r, k);
            // 2^f, Taylor in f ln 2.
            let mut q = splat(1.525_273_4e-5);
            q = fmadd(q, f, splat(1.540_353e-4));
            q = fmadd(q, f, splat(1.333_355_8e-3));
            q = fmadd(q, f, splat(9.618_129e-3));
            q = fmadd(q, f, splat(5.550_411e-2));
            q = fmadd(q, f, splat(0.240_226_5));
            q = fmadd(q, f, splat(std::f32::consts::LN_2));
            q = fmadd(q, f, one);
            let nk = min(max(add(n, k), splat(-126.0)), splat(127.0));
            mul(mul(c, q), pow2i(nk))
        }

        #[cfg(test)]
        mod tests {
            use super::*;

            /// `weight_pow` at the given squared distances.
            #[target_feature(enable = $feature)]
            fn weights(job: &NodeJob<'_>, d2: &[f32; L]) -> [f32; L] {
                let mut out = [[0.0f32; 2]; L];
                let w = weight_pow(job, load(d2), splat(1.0));
                store_pairs(w, w, &mut out);
                out.map(|p| p[0])
            }

            #[test]
            fn weight_pow_matches_powf() {
                if !$crate::imaging::mls::tests::cpu_has($feature) {
                    return;
                }
                let cp = $crate::imaging::mls::ControlPoints::default();
                let mut worst = 0.0f64;
                for alpha in [0.25f32, 0.5, 0.7, 1.3, 1.7, 2.0, 3.3, 4.0] {
                    let params = $crate::imaging::mls::MlsParams {
                        alpha,
                        ..Default::default()
                    };
                    let pl = $crate::imaging::placement::Placement::IDENTITY;
                    let job = NodeJob::new(&cp, &params, &pl, [0.0; 2], 0, 0, 8, 1);
                    let mut d = 1.3e-9f32;
                    while d < 4e6 {
                        let mut d2 = [0.0f32; L];
                        for (l, v) in d2.iter_mut().enumerate() {
                            *v = d * (1.0 + 0.37 * l as f32);
                        }
                        // SAFETY: the CPU has the features (checked above).
                        let got = unsafe { weights(&job, &d2) };
                        for l in 0..L {
                            let want = (d2[l] as f64).powf(-(alpha as f64));
                            let rel = (got[l] as f64 / want - 1.0).abs();
                            assert!(
                                rel < 1e-6,
                                "alpha {alpha} d2 {}: {} vs {want}",
                                d2[l],
                                got[l]
                            );
                            worst = worst.max(rel);
                        }
                        d *= 1.7;
                    }
                }
                eprintln!("weight_pow worst relative error {worst:e}");
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
mod avx2;
mod scalar;
#[cfg(target_arch = "x86_64")]
mod sse41;

mod fold;
pub use fold::FOLD_MARGIN;

/// A backward map sampled on a regular grid: node `(i, j)` sits at output
/// pixel `(x0 + i * cell, y0 + j * cell)` and holds the garment-crop pixel
/// to sample there. Holds the SIMD level its evaluation runs at.
#[derive(Clone, Debug)]
pub struct GridMap {
    pub x0: i32,
    pub y0: i32,
    pub cell: u32,
    /// Node counts.
    pub cols: u32,
    pub rows: u32,
    nodes: Vec<[f32; 2]>,
    /// Per-node weights of [`GridMap::unfold`] (as many as `nodes`).
    unfold_weights: Vec<f32>,
    level: SimdLevel,
}

impl GridMap {
    /// A grid able to cover `max_w x max_h` output pixels, evaluated at the
    /// highest SIMD level this CPU has.
    pub fn new(max_w: u32, max_h: u32, cell: u32) -> GridMap {
        GridMap::with_level(max_w, max_h, cell, SimdLevel::detect())
    }

    /// The same, evaluated at `level` (lowered to what the CPU has; use
    /// [`SimdLevel::capped`] to apply a configured maximum).
    pub fn with_level(max_w: u32, max_h: u32, cell: u32, level: SimdLevel) -> GridMap {
        let cell = cell.max(1);
        let cols = max_w.div_ceil(cell) + 2;
        let rows = max_h.div_ceil(cell) + 2;
        GridMap {
            x0: 0,
            y0: 0,
            cell,
            cols: 0,
            rows: 0,
            nodes: vec![[0.0; 2]; cols as usize * rows as usize],
            unfold_weights: vec![0.0; cols as usize * rows as usize],
            level: level.clamp_to_cpu(),
        }
    }

    /// The level [`GridMap::build`] runs at.
    pub fn level(&self) -> SimdLevel {
        self.level
    }

    /// Forces a level (tests and benches); lowered to what the CPU has.
    pub fn set_level(&mut self, level: SimdLevel) {
        self.level = level.clamp_to_cpu();
    }

    /// The node values, row-major, `cols * rows` of them.
    pub fn nodes(&self) -> &[[f32; 2]] {
        &self.nodes[..self.cols as usize * self.rows as usize]
    }

    /// Node `(i, j)`.
    #[inline]
    pub fn node(&self, i: u32, j: u32) -> [f32; 2] {
        self.nodes[(j * self.cols + i) as usize]
    }

    /// Fills the grid over the output box `[x0, x1) x [y0, y1)` with
    /// `crop = placement^-1(mls(v)) - origin`. The box is clipped to what the
    /// buffer from `new` can hold (it never reallocates).
    pub fn build(
        &mut self,
        bbox: [u32; 4],
        cp: &ControlPoints,
        params: &MlsParams,
        placement: &Placement,
        origin: [i32; 2],
    ) {
        let c = self.cell;
        let cap = self.nodes.len() as u32;
        self.x0 = bbox[0] as i32;
        self.y0 = bbox[1] as i32;
        self.cols = (bbox[2].saturating_sub(bbox[0])).div_ceil(c) + 1;
        self.rows = (bbox[3].saturating_sub(bbox[1])).div_ceil(c) + 1;
        if self.cols * self.rows > cap {
            self.rows = cap / self.cols.max(1);
        }
        let o = [origin[0] as f32, origin[1] as f32];
        let job = NodeJob::new(cp, params, placement, o, self.x0, self.y0, c, self.cols);
        let nodes = &mut self.nodes[..self.cols as usize * self.rows as usize];
        match self.level {
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2
                if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") =>
            {
                // SAFETY: AVX2 and FMA are present.
                unsafe { avx2::fill_nodes(&job, nodes) }
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
                // SAFETY: SSE4.1 is present.
                unsafe { sse41::fill_nodes(&job, nodes) }
            }
            _ => scalar::fill_nodes(&job, nodes),
        }
        self.pin_control_points(cp, placement, o);
    }

    /// The MLS map has a cone-shaped singularity at each control point, which
    /// bilinear interpolation of an 8 px grid rounds off by up to ~0.6 px.
    /// Nudge the four nodes around each control point (minimum-norm update,
    /// two Gauss-Seidel sweeps for neighbouring points) so that the
    /// interpolated map sends it exactly to its target.
    #[allow(clippy::needless_range_loop)] // parallel arrays indexed together
    fn pin_control_points(&mut self, cp: &ControlPoints, placement: &Placement, o: [f32; 2]) {
        if self.cols < 2 || self.rows < 2 {
            return;
        }
        let c = self.cell as f32;
        for _ in 0..2 {
            for k in 0..cp.n {
                let gx = (cp.p[k][0] - self.x0 as f32) / c;
                let gy = (cp.p[k][1] - self.y0 as f32) / c;
                if !(gx >= 0.0
                    && gy >= 0.0
                    && gx < (self.cols - 1) as f32
                    && gy < (self.rows - 1) as f32)
                {
                    continue;
                }
                let (i, j) = (gx as u32, gy as u32);
                let (tx, ty) = (gx - i as f32, gy - j as f32);
                let w = [
                    (1.0 - tx) * (1.0 - ty),
                    tx * (1.0 - ty),
                    (1.0 - tx) * ty,
                    tx * ty,
                ];
                let idx = [
                    (j * self.cols + i) as usize,
                    (j * self.cols + i + 1) as usize,
                    ((j + 1) * self.cols + i) as usize,
                    ((j + 1) * self.cols + i + 1) as usize,
                ];
                let t = placement.invert(cp.q[k]);
                let want = [t[0] - o[0], t[1] - o[1]];
                let ww: f32 = w.iter().map(|a| a * a).sum();
                for a in 0..2 {
                    let got: f32 = (0..4).map(|n| w[n] * self.nodes[idx[n]][a]).sum();
                    let r = (want[a] - got) / ww;
                    for n in 0..4 {
                        self.nodes[idx[n]][a] += w[n] * r;
                    }
                }
            }
        }
    }

    /// Bilinear interpolation of the map at output pixel `(x, y)` (float; the
    /// resampler uses the equivalent fixed-point form).
    pub fn sample(&self, x: f32, y: f32) -> [f32; 2] {
        let c = self.cell as f32;
        let gx = ((x - self.x0 as f32) / c).clamp(0.0, (self.cols - 1) as f32);
        let gy = ((y - self.y0 as f32) / c).clamp(0.0, (self.rows - 1) as f32);
        let (i, j) = (
            (gx as u32).min(self.cols.saturating_sub(2)),
            (gy as u32).min(self.rows.saturating_sub(2)),
        );
        let (tx, ty) = (gx - i as f32, gy - j as f32);
        let i1 = (i + 1).min(self.cols - 1);
        let j1 = (j + 1).min(self.rows - 1);
        let (a, b, cc, d) = (
            self.node(i, j),
            self.node(i1, j),
            self.node(i, j1),
            self.node(i1, j1),
        );
        let mut out = [0.0; 2];
        for k in 0..2 {
            let top = a[k] + (b[k] - a[k]) * tx;
            let bot = cc[k] + (d[k] - cc[k]) * tx;
            out[k] = top + (bot - top) * ty;
        }
        out
    }
}
