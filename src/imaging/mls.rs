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
//! Invariant: [`GridMap`] allocates its node buffer once in `new` for the
//! largest bounding box (the output size); [`GridMap::build`] allocates
//! nothing.

use serde::Deserialize;

use super::placement::Placement;
use crate::skeleton::{JOINT_COUNT, Joint, JointState};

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
        }
    }
}

impl MlsParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if !(2..=64).contains(&self.grid_px) {
            return Err(format!("mls.grid_px = {}: must be 2..=64", self.grid_px));
        }
        if !(self.alpha.is_finite() && (0.25..=4.0).contains(&self.alpha)) {
            return Err(format!("mls.alpha = {}: must be 0.25..=4", self.alpha));
        }
        if !(self.inferred_weight.is_finite() && (0.0..=1.0).contains(&self.inferred_weight)) {
            return Err(format!(
                "mls.inferred_weight = {}: must be 0..=1",
                self.inferred_weight
            ));
        }
        Ok(())
    }
}

/// Limb joints used as control points.
pub const LIMB_JOINTS: [Joint; 12] = [
    Joint::ShoulderLeft,
    Joint::ShoulderRight,
    Joint::ElbowLeft,
    Joint::ElbowRight,
    Joint::WristLeft,
    Joint::WristRight,
    Joint::HipLeft,
    Joint::HipRight,
    Joint::KneeLeft,
    Joint::KneeRight,
    Joint::AnkleLeft,
    Joint::AnkleRight,
];

/// Torso anchors added when [`MlsParams::torso_anchors`] is set.
pub const TORSO_JOINTS: [Joint; 3] = [Joint::ShoulderCenter, Joint::Spine, Joint::HipCenter];

/// Most control points one deformation uses.
pub const MAX_CONTROL: usize = LIMB_JOINTS.len() + TORSO_JOINTS.len();

/// Control points of one deformation: `p` where the map is evaluated
/// (shopper, output pixels), `q` where each maps to (placed model joints).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlPoints {
    pub p: [[f32; 2]; MAX_CONTROL],
    pub q: [[f32; 2]; MAX_CONTROL],
    pub c: [f32; MAX_CONTROL],
    pub n: usize,
}

impl ControlPoints {
    /// Pairs the shopper's joints with the placed model joints; joints not
    /// usable in both are left out, inferred ones down-weighted. None at all when
    /// `params.enabled` is false (placement only).
    pub fn from_joints(
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
        model_2d: &[[f32; 2]; JOINT_COUNT],
        model_states: &[JointState; JOINT_COUNT],
        placement: &Placement,
        params: &MlsParams,
    ) -> ControlPoints {
        let mut cp = ControlPoints::default();
        if !params.enabled {
            return cp;
        }
        let torso: &[Joint] = if params.torso_anchors {
            &TORSO_JOINTS
        } else {
            &[]
        };
        for &j in LIMB_JOINTS.iter().chain(torso) {
            let i = j.index();
            let (ss, ms) = (shopper_states[i], model_states[i]);
            if !ss.is_usable() || !ms.is_usable() {
                continue;
            }
            let (p, m) = (shopper_2d[i], model_2d[i]);
            if !p.iter().chain(m.iter()).all(|v| v.is_finite()) {
                continue;
            }
            let c = if ss == JointState::Inferred || ms == JointState::Inferred {
                params.inferred_weight
            } else {
                1.0
            };
            if c <= 0.0 {
                continue;
            }
            cp.p[cp.n] = p;
            cp.q[cp.n] = placement.apply(m);
            cp.c[cp.n] = c;
            cp.n += 1;
        }
        cp
    }

    /// The same points with `p` and `q` exchanged (the forward map).
    pub fn swapped(&self) -> ControlPoints {
        ControlPoints {
            p: self.q,
            q: self.p,
            c: self.c,
            n: self.n,
        }
    }
}

#[allow(clippy::needless_range_loop)] // parallel arrays indexed together
/// Evaluates the MLS deformation of `v` (from the `p` configuration to the
/// `q` configuration). With no control point it is the identity.
pub fn deform(cp: &ControlPoints, v: [f32; 2], mode: MlsMode, alpha: f32) -> [f32; 2] {
    if cp.n == 0 {
        return v;
    }
    // Fixed-size lanes (unused ones carry weight 0) so that the per-point
    // arithmetic vectorises; sums keep a fixed order.
    let mut w = [0.0f32; MAX_CONTROL];
    for i in 0..MAX_CONTROL {
        let dx = cp.p[i][0] - v[0];
        let dy = cp.p[i][1] - v[1];
        w[i] = dx * dx + dy * dy;
    }
    for i in 0..cp.n {
        if w[i] < 1e-10 {
            return cp.q[i];
        }
    }
    for i in 0..MAX_CONTROL {
        let c = if i < cp.n { cp.c[i] } else { 0.0 };
        let d2 = w[i].max(1e-10);
        w[i] = if alpha == 1.0 {
            c / d2
        } else {
            c / d2.powf(alpha)
        };
    }
    let (mut sw, mut ps, mut qs) = (0.0f32, [0.0f32; 2], [0.0f32; 2]);
    for i in 0..MAX_CONTROL {
        let wi = w[i];
        sw += wi;
        ps[0] += wi * cp.p[i][0];
        ps[1] += wi * cp.p[i][1];
        qs[0] += wi * cp.q[i][0];
        qs[1] += wi * cp.q[i][1];
    }
    ps = [ps[0] / sw, ps[1] / sw];
    qs = [qs[0] / sw, qs[1] / sw];
    let d = [v[0] - ps[0], v[1] - ps[1]];
    // mu = sum w q^ conj(p^) (complex), plus the moments affine needs.
    let (mut re, mut im, mut pp) = (0.0f32, 0.0f32, 0.0f32);
    let (mut a11, mut a12, mut a22) = (0.0f32, 0.0f32, 0.0f32);
    let (mut b11, mut b12, mut b21, mut b22) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for i in 0..MAX_CONTROL {
        let ph = [cp.p[i][0] - ps[0], cp.p[i][1] - ps[1]];
        let qh = [cp.q[i][0] - qs[0], cp.q[i][1] - qs[1]];
        let wi = w[i];
        re += wi * (qh[0] * ph[0] + qh[1] * ph[1]);
        im += wi * (qh[1] * ph[0] - qh[0] * ph[1]);
        pp += wi * (ph[0] * ph[0] + ph[1] * ph[1]);
        if mode == MlsMode::Affine {
            a11 += wi * ph[0] * ph[0];
            a12 += wi * ph[0] * ph[1];
            a22 += wi * ph[1] * ph[1];
            b11 += wi * ph[0] * qh[0];
            b12 += wi * ph[0] * qh[1];
            b21 += wi * ph[1] * qh[0];
            b22 += wi * ph[1] * qh[1];
        }
    }
    let rotate = |re: f32, im: f32| [re * d[0] - im * d[1], im * d[0] + re * d[1]];
    let similarity = || {
        if pp > 1e-12 {
            rotate(re / pp, im / pp)
        } else {
            d
        }
    };
    let off = match mode {
        MlsMode::Rigid => {
            let m = (re * re + im * im).sqrt();
            if m > 1e-12 { rotate(re / m, im / m) } else { d }
        }
        MlsMode::Similarity => similarity(),
        MlsMode::Affine => {
            let det = a11 * a22 - a12 * a12;
            if det.abs() > 1e-6 * (a11 * a22).abs().max(1e-12) {
                // M = A^-1 B, f = d^T M.
                let (i11, i12, i22) = (a22 / det, -a12 / det, a11 / det);
                let m11 = i11 * b11 + i12 * b21;
                let m12 = i11 * b12 + i12 * b22;
                let m21 = i12 * b11 + i22 * b21;
                let m22 = i12 * b12 + i22 * b22;
                [d[0] * m11 + d[1] * m21, d[0] * m12 + d[1] * m22]
            } else {
                // Collinear control points: the affine fit is undetermined.
                similarity()
            }
        }
    };
    [off[0] + qs[0], off[1] + qs[1]]
}

/// A backward map sampled on a regular grid: node `(i, j)` sits at output
/// pixel `(x0 + i * cell, y0 + j * cell)` and holds the garment-crop pixel
/// to sample there.
#[derive(Clone, Debug)]
pub struct GridMap {
    pub x0: i32,
    pub y0: i32,
    pub cell: u32,
    /// Node counts.
    pub cols: u32,
    pub rows: u32,
    nodes: Vec<[f32; 2]>,
}

impl GridMap {
    /// A grid able to cover `max_w x max_h` output pixels.
    pub fn new(max_w: u32, max_h: u32, cell: u32) -> GridMap {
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
        }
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
        for j in 0..self.rows {
            for i in 0..self.cols {
                let v = [
                    (self.x0 + (i * c) as i32) as f32,
                    (self.y0 + (j * c) as i32) as f32,
                ];
                let m = placement.invert(deform(cp, v, params.mode, params.alpha));
                self.nodes[(j * self.cols + i) as usize] = [m[0] - o[0], m[1] - o[1]];
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn cps(p: &[[f32; 2]], q: &[[f32; 2]]) -> ControlPoints {
        let mut cp = ControlPoints::default();
        for (i, (a, b)) in p.iter().zip(q).enumerate() {
            cp.p[i] = *a;
            cp.q[i] = *b;
            cp.c[i] = 1.0;
        }
        cp.n = p.len();
        cp
    }

    const P: [[f32; 2]; 5] = [
        [10.0, 10.0],
        [90.0, 12.0],
        [50.0, 60.0],
        [20.0, 110.0],
        [85.0, 105.0],
    ];

    #[test]
    fn identity_when_source_equals_target() {
        let cp = cps(&P, &P);
        for mode in [MlsMode::Rigid, MlsMode::Similarity, MlsMode::Affine] {
            for v in [[0.0, 0.0], [33.3, 47.1], [120.0, -5.0]] {
                let f = deform(&cp, v, mode, 1.0);
                assert!(
                    (f[0] - v[0]).abs() < 1e-3 && (f[1] - v[1]).abs() < 1e-3,
                    "{mode:?}"
                );
            }
        }
    }

    #[test]
    fn modes_reproduce_their_global_transform() {
        // A global similarity is reproduced exactly by similarity and affine.
        let (s, th) = (1.3f32, 0.2f32);
        let q: Vec<[f32; 2]> = P
            .iter()
            .map(|p| {
                [
                    s * (th.cos() * p[0] - th.sin() * p[1]) + 5.0,
                    s * (th.sin() * p[0] + th.cos() * p[1]) - 7.0,
                ]
            })
            .collect();
        let cp = cps(&P, &q);
        let v = [40.0, 70.0];
        let want = [
            s * (th.cos() * v[0] - th.sin() * v[1]) + 5.0,
            s * (th.sin() * v[0] + th.cos() * v[1]) - 7.0,
        ];
        for mode in [MlsMode::Similarity, MlsMode::Affine] {
            let f = deform(&cp, v, mode, 1.0);
            assert!((f[0] - want[0]).abs() < 1e-2 && (f[1] - want[1]).abs() < 1e-2);
        }
        // A global rotation is reproduced by all three modes.
        let q: Vec<[f32; 2]> = P
            .iter()
            .map(|p| {
                [
                    th.cos() * p[0] - th.sin() * p[1] + 5.0,
                    th.sin() * p[0] + th.cos() * p[1] - 7.0,
                ]
            })
            .collect();
        let cp = cps(&P, &q);
        let want = [
            th.cos() * v[0] - th.sin() * v[1] + 5.0,
            th.sin() * v[0] + th.cos() * v[1] - 7.0,
        ];
        for mode in [MlsMode::Rigid, MlsMode::Similarity, MlsMode::Affine] {
            let f = deform(&cp, v, mode, 1.0);
            assert!(
                (f[0] - want[0]).abs() < 1e-2 && (f[1] - want[1]).abs() < 1e-2,
                "{mode:?}"
            );
        }
        // Control points map exactly onto their targets.
        for (p, q) in P.iter().zip(&q) {
            let f = deform(&cp, *p, MlsMode::Rigid, 1.0);
            assert_eq!(f, *q);
        }
    }
}
