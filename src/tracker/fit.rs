//! Levenberg-Marquardt fit of the articulated body to the shopper's point
//! cloud.
//!
//! Energy (each term a sum of squared, scaled residuals):
//! * data: the distance of each depth point from the nearest capsule
//!   surface over `sigma_data_m`, Huber-weighted, points farther than
//!   `outlier_m` from every capsule ignored (re-weighted every iteration);
//! * silhouette: capsule axis samples that project outside the shopper's
//!   silhouette, by their distance transform value (pixels, turned into
//!   metres at the sample's depth), so limbs cannot wander into free space;
//! * temporal prior: the distance from the predicted pose, per parameter;
//! * joint limits: a steep penalty outside [`super::model::limits`];
//! * when calibrating, the shape values join the unknowns with a prior
//!   towards the average shape of the measured height (`SHAPE_SIGMA`).
//!
//! After a tracking fit, [`Fitter::unfold_arms`] tests each arm straightened
//! against the fitted pose by energy alone (no fit): a forearm folded over
//! its upper arm is a minimum the descent cannot leave.
//!
//! The Jacobian is by forward differences, but sparse: a parameter only
//! moves the capsules of [`param_capsules`], so each residual is differenced
//! against the few perturbed capsule sets it depends on. The normal
//! equations (at most [`NT`] unknowns) are solved by Cholesky in f64.
//!
//! Invariants: per-point scratch is sized in [`Fitter::new`]; fitting
//! allocates nothing. Written by hand rather than with a solver crate
//! (argmin, levenberg-marquardt): those allocate their vectors per
//! iteration, which the per-frame allocation rule forbids.

use super::model::*;
use super::segment::Segmenter;
use crate::skeleton::Vec3;
use crate::util::param::ParamError;

/// Shape values whose split is not measurable from the calibration
/// gesture (straight limbs show only their sum): upper arm and forearm,
/// thigh and shank keep the average shape's ratio within [`SPLIT_SIGMA`].
const SPLITS: [(usize, usize); 2] = [(3, 4), (6, 7)];
const SPLIT_SIGMA: f64 = 0.03;

#[inline]
fn split_residual(a: &[f32; NS], b: &[f32; NS], i: usize, j: usize) -> f32 {
    ((f64::from(a[i]) / f64::from(b[i]) - f64::from(a[j]) / f64::from(b[j])) / SPLIT_SIGMA) as f32
}

/// Relative standard deviation of each calibrated shape value
/// ([`Shape::get`] order) around the average shape of the measured height.
/// The shoulders and arms are held closest: with the arms raised, a wider
/// shoulder and a longer, steeper arm explain the same points, and a free
/// fit drifted to 25 % too wide and 30 % too long (studio shopper 3, held
/// towards the average by 20 %); the garment placement scales by the
/// shoulder width, so that drift was the largest loss through the mirror.
const SHAPE_SIGMA: [f32; NS] = [0.08, 0.08, 0.03, 0.05, 0.05, 0.08, 0.08, 0.08, 0.2];

/// [`Fitter::unfold_arms`] tries only forearms bent at least this far
/// (sum of the two angle differences to the upper arm), radians.
const UNFOLD_MIN_BEND_RAD: f32 = 1.2;
/// ... and only knees bent at least this far.
const UNFOLD_MIN_KNEE_RAD: f32 = 0.7;

/// Most unknowns: pose and shape.
pub const NT: usize = NP + NS;
/// Axis samples per capsule for the silhouette term.
const SIL_SAMPLES: usize = 3;

/// Fit parameters (part of [`super::TrackerParams`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitParams {
    /// Levenberg-Marquardt iterations per frame (1..=50).
    pub iterations: u32,
    /// Depth points used per frame (50..=4000).
    pub max_points: usize,
    /// Expected distance of a point from the body surface, metres.
    pub sigma_data_m: f32,
    /// Points farther than this from every capsule are outliers, metres.
    pub outlier_m: f32,
    /// Weight of the silhouette term against the data term.
    pub silhouette_weight: f32,
    /// Temporal prior: expected frame-to-frame change of the root (metres)
    /// and of the angles (radians) beyond the prediction.
    pub prior_root_m: f32,
    pub prior_angle_rad: f32,
    /// Early stop: a pose fit ends once an accepted step lowers the energy
    /// by less than this share of it (converged); 0 runs every iteration.
    /// Fits with a free shape (calibration) always run every iteration: the
    /// bone lengths move slowly and a small gain is still a gain.
    pub converged_share: f32,
}

impl Default for FitParams {
    fn default() -> Self {
        FitParams {
            iterations: 8,
            max_points: 500,
            sigma_data_m: 0.02,
            outlier_m: 0.15,
            silhouette_weight: 6.0,
            prior_root_m: 0.05,
            prior_angle_rad: 0.35,
            converged_share: 1e-3,
        }
    }
}

impl FitParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=50).contains(&self.iterations) {
            return Err(ParamError::new("iterations", "iterations must be 1..=50"));
        }
        if !(50..=4000).contains(&self.max_points) {
            return Err(ParamError::new(
                "max_points",
                "max_points must be 50..=4000",
            ));
        }
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if !pos(self.sigma_data_m) || !pos(self.outlier_m) {
            return Err(ParamError::new(
                "sigma_data_m",
                "sigma_data_m and outlier_m must be > 0",
            ));
        }
        if !(self.silhouette_weight.is_finite() && self.silhouette_weight >= 0.0) {
            return Err(ParamError::new(
                "silhouette_weight",
                "silhouette_weight must be >= 0",
            ));
        }
        if !pos(self.prior_root_m) || !pos(self.prior_angle_rad) {
            return Err(ParamError::new(
                "prior_root_m",
                "prior_root_m and prior_angle_rad must be > 0",
            ));
        }
        if !(0.0..=0.1).contains(&self.converged_share) {
            return Err(ParamError::new(
                "converged_share",
                "converged_share must be 0..=0.1",
            ));
        }
        Ok(())
    }
}

/// How well the last fit explains the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FitStats {
    /// Final energy per point.
    pub energy: f32,
    /// Share of points within 5 cm of the body surface.
    pub inlier_share: f32,
    /// Mean absolute surface distance of the inliers, metres.
    pub mean_abs_m: f32,
    /// Share of the axis samples more than 3 px outside the silhouette.
    pub outside_share: f32,
    /// The same over the torso and head capsules only (a limb that lost
    /// its depth does not count against the body).
    pub torso_outside_share: f32,
    /// Axis samples more than 3 px outside the silhouette, per capsule.
    pub outside: [u8; NC],
    /// Points within 4 cm of each capsule.
    pub support: [u16; NC],
    pub iterations: u32,
}

/// What a fit may change and what holds it back.
#[derive(Clone, Copy)]
pub struct Problem<'a> {
    pub points: &'a [Vec3],
    pub seg: &'a Segmenter,
    /// The predicted pose (temporal prior); `None`: no prior.
    pub prior: Option<&'a PoseVector>,
    /// Also fit the shape, held towards this one.
    pub shape_prior: Option<&'a Shape>,
}

/// Scratch and statistics of the fitter.
pub struct Fitter {
    p: FitParams,
    /// Scale of the temporal prior's deviations: the frame interval over
    /// 1/30 s (a 15 frames/s camera moves twice as far between frames).
    pub prior_scale: f32,
    assign: Vec<u8>,
    dist: Vec<f32>,
    pub stats: FitStats,
    limits: [(f32, f32); NP],
}

struct Model {
    caps: [Capsule; NC],
}

impl Model {
    fn new(p: &PoseVector, s: &Shape) -> Model {
        let j = joints(p, s);
        let mut caps = [Capsule::default(); NC];
        capsules(p, &j, s, &mut caps);
        Model { caps }
    }
}

fn huber(r: f32, k: f32) -> (f32, f32) {
    let a = r.abs();
    if a <= k {
        (0.5 * r * r, 1.0)
    } else {
        (k * (a - 0.5 * k), k / a)
    }
}

impl Fitter {
    /// Scratch for `p.max_points` points.
    pub fn new(p: FitParams) -> Fitter {
        Fitter {
            p,
            prior_scale: 1.0,
            assign: vec![0; p.max_points],
            dist: vec![0.0; p.max_points],
            stats: FitStats::default(),
            limits: limits(),
        }
    }

    /// The parameters.
    pub fn params(&self) -> &FitParams {
        &self.p
    }

    fn sigma(&self, v: usize) -> f32 {
        self.prior_scale
            * match v {
                0..=2 => self.p.prior_root_m,
                YAW => self.p.prior_angle_rad * 0.6,
                _ => self.p.prior_angle_rad,
            }
    }

    /// The energy per point of `pose` on `shape` for the problem (no
    /// fitting); fills [`Fitter::stats`] for that pose.
    pub fn evaluate(&mut self, pr: &Problem<'_>, pose: &PoseVector, shape: &Shape) -> f32 {
        let n = pr.points.len().min(self.assign.len());
        let pr = &Problem {
            points: &pr.points[..n],
            ..*pr
        };
        let m = Model::new(pose, shape);
        let e = self.energy(pr, pose, shape, &m);
        let it = self.stats.iterations;
        self.finish_stats(pr, &m, e, it);
        self.stats.energy
    }

    /// Energy of `pose`/`shape`; assigns every point to its nearest capsule.
    fn energy(&mut self, pr: &Problem<'_>, pose: &PoseVector, shape: &Shape, m: &Model) -> f64 {
        let k = 1.5;
        let sd = self.p.sigma_data_m;
        let mut e = 0.0f64;
        for (i, p) in pr.points.iter().enumerate() {
            let (mut best, mut bc) = (f32::INFINITY, 0u8);
            for (c, cap) in m.caps.iter().enumerate() {
                let d = cap.distance(*p).0;
                if d.abs() < best.abs() {
                    best = d;
                    bc = c as u8;
                }
            }
            self.assign[i] = bc;
            self.dist[i] = best;
            if best.abs() < self.p.outlier_m {
                e += f64::from(huber(best / sd, k).0);
            } else {
                e += f64::from(huber(self.p.outlier_m / sd, k).0);
            }
        }
        let ws = self.p.silhouette_weight * (pr.points.len() as f32 / 300.0).max(0.2);
        let kk = pr.seg.intrinsics();
        for cap in &m.caps {
            for t in 0..SIL_SAMPLES {
                let q =
                    crate::skeleton::math::lerp(cap.a, cap.b, t as f32 / (SIL_SAMPLES - 1) as f32);
                let r = self.sil_residual(pr.seg, kk, q);
                e += f64::from(0.5 * ws * r * r);
            }
        }
        if let Some(prior) = pr.prior {
            for v in 0..NP {
                let r = (pose[v] - prior[v]) / self.sigma(v);
                e += f64::from(0.5 * r * r);
            }
        }
        for (v, &(lo, hi)) in self.limits.iter().enumerate() {
            let x = pose[v];
            let r = (x - x.clamp(lo, hi)) / 0.01;
            e += f64::from(0.5 * r * r);
        }
        if let Some(s0) = pr.shape_prior {
            let (a, b, rg) = (shape.get(), s0.get(), s0.range());
            for i in 0..NS {
                let r = (a[i] - b[i]) / (SHAPE_SIGMA[i] * b[i]);
                let out = (a[i] - a[i].clamp(rg[i].0, rg[i].1)) / 0.005;
                e += f64::from(0.5 * (r * r + out * out));
            }
            for (i, j) in SPLITS {
                let r = split_residual(&a, &b, i, j);
                e += f64::from(0.5 * r * r);
            }
        }
        e
    }

    #[inline]
    fn sil_residual(&self, seg: &Segmenter, k: &crate::skeleton::Intrinsics, q: Vec3) -> f32 {
        match k.project(q) {
            Some(uv) => seg.silhouette_distance(uv) * q[2] / k.fx / 0.03,
            None => 10.0,
        }
    }

    // Index loops: the normal equations read as their formulas.
    #[allow(clippy::needless_range_loop)]
    /// Fits `pose` (and with `pr.shape_prior`, `shape`) to the problem;
    /// returns the final energy per point and fills [`Fitter::stats`].
    pub fn fit(
        &mut self,
        pr: &Problem<'_>,
        pose: &mut PoseVector,
        shape: &mut Shape,
        iterations: u32,
    ) -> f32 {
        let n = pr.points.len().min(self.assign.len());
        let pr = &Problem {
            points: &pr.points[..n],
            ..*pr
        };
        let nt = if pr.shape_prior.is_some() { NT } else { NP };
        let mut m = Model::new(pose, shape);
        let mut e = self.energy(pr, pose, shape, &m);
        let mut lambda = 1e-2f64;
        let mut it = 0;
        let hstep = 1e-3f32;
        let sd = self.p.sigma_data_m;
        let ws = self.p.silhouette_weight * (pr.points.len() as f32 / 300.0).max(0.2);
        let kk = *pr.seg.intrinsics();
        let mut pert = [[Capsule::default(); NC]; NT];
        let mut masks = [0u16; NT];
        while it < iterations {
            it += 1;
            // Perturbed capsule sets.
            for v in 0..nt {
                let (mut pp, mut ss) = (*pose, *shape);
                if v < NP {
                    pp[v] += hstep;
                    masks[v] = param_capsules(v);
                } else {
                    let mut sv = ss.get();
                    sv[v - NP] += hstep;
                    ss.set(&sv);
                    masks[v] = shape_capsules(v - NP);
                }
                pert[v] = Model::new(&pp, &ss).caps;
            }
            let mut h = [[0.0f64; NT]; NT];
            let mut g = [0.0f64; NT];
            let mut row = [0.0f32; NT];
            let mut idx = [0usize; NT];
            let accumulate = |row: &[f32; NT],
                              idx: &[usize; NT],
                              nz: usize,
                              r: f32,
                              w: f32,
                              h: &mut [[f64; NT]; NT],
                              g: &mut [f64; NT]| {
                for a in 0..nz {
                    let ja = f64::from(row[a]) * f64::from(w);
                    g[idx[a]] += ja * f64::from(r);
                    for b in 0..=a {
                        h[idx[a]][idx[b]] += ja * f64::from(row[b]);
                    }
                }
            };
            for (i, p) in pr.points.iter().enumerate() {
                let d0 = self.dist[i];
                if d0.abs() >= self.p.outlier_m {
                    continue;
                }
                let c = self.assign[i] as usize;
                let r = d0 / sd;
                let w = huber(r, 1.5).1;
                let mut nz = 0;
                for v in 0..nt {
                    if masks[v] & (1 << c) != 0 {
                        let d1 = pert[v][c].distance(*p).0;
                        row[nz] = (d1 - d0) / hstep / sd;
                        idx[nz] = v;
                        nz += 1;
                    }
                }
                accumulate(&row, &idx, nz, r, w, &mut h, &mut g);
            }
            for c in 0..NC {
                for t in 0..SIL_SAMPLES {
                    let f = t as f32 / (SIL_SAMPLES - 1) as f32;
                    let cap = m.caps[c];
                    let q = crate::skeleton::math::lerp(cap.a, cap.b, f);
                    let r = self.sil_residual(pr.seg, &kk, q);
                    let mut nz = 0;
                    for v in 0..nt {
                        if masks[v] & (1 << c) != 0 {
                            let pc = pert[v][c];
                            let q1 = crate::skeleton::math::lerp(pc.a, pc.b, f);
                            let r1 = self.sil_residual(pr.seg, &kk, q1);
                            row[nz] = (r1 - r) / hstep;
                            idx[nz] = v;
                            nz += 1;
                        }
                    }
                    if r > 0.0 || row[..nz].iter().any(|x| *x != 0.0) {
                        accumulate(&row, &idx, nz, r, ws, &mut h, &mut g);
                    }
                }
            }
            if let Some(prior) = pr.prior {
                for v in 0..NP {
                    let s = self.sigma(v);
                    let r = (pose[v] - prior[v]) / s;
                    h[v][v] += f64::from(1.0 / (s * s));
                    g[v] += f64::from(r / s);
                }
            }
            for (v, &(lo, hi)) in self.limits.iter().enumerate() {
                let x = pose[v];
                if x < lo || x > hi {
                    let r = (x - x.clamp(lo, hi)) / 0.01;
                    h[v][v] += 1.0 / 1e-4;
                    g[v] += f64::from(r / 0.01);
                }
            }
            if let Some(s0) = pr.shape_prior {
                let (a, b, rg) = (shape.get(), s0.get(), s0.range());
                for i in 0..NS {
                    let s = SHAPE_SIGMA[i] * b[i];
                    h[NP + i][NP + i] += f64::from(1.0 / (s * s));
                    g[NP + i] += f64::from((a[i] - b[i]) / (s * s));
                    if a[i] < rg[i].0 || a[i] > rg[i].1 {
                        h[NP + i][NP + i] += 1.0 / 2.5e-5;
                        g[NP + i] += f64::from((a[i] - a[i].clamp(rg[i].0, rg[i].1)) / 2.5e-5);
                    }
                }
                for (i, j) in SPLITS {
                    let r = f64::from(split_residual(&a, &b, i, j));
                    let ji = 1.0 / (f64::from(b[i]) * SPLIT_SIGMA);
                    let jj = -1.0 / (f64::from(b[j]) * SPLIT_SIGMA);
                    let (pi, pj) = (NP + i, NP + j);
                    h[pi][pi] += ji * ji;
                    h[pj][pj] += jj * jj;
                    // Lower triangle only; mirrored below.
                    h[pi.max(pj)][pi.min(pj)] += ji * jj;
                    g[pi] += ji * r;
                    g[pj] += jj * r;
                }
            }
            for a in 0..nt {
                for b in 0..a {
                    h[b][a] = h[a][b];
                }
            }
            // Damped steps until one lowers the energy (or we give up).
            let mut accepted = false;
            let mut converged = false;
            while it <= iterations {
                let mut a = h;
                for v in 0..nt {
                    a[v][v] += lambda * h[v][v] + 1e-6;
                }
                let Some(step) = cholesky_solve(&mut a, &g, nt) else {
                    lambda *= 10.0;
                    it += 1;
                    continue;
                };
                let (mut pp, mut ss) = (*pose, *shape);
                for v in 0..nt.min(NP) {
                    pp[v] -= step[v] as f32;
                }
                if nt > NP {
                    let mut sv = ss.get();
                    for i in 0..NS {
                        sv[i] -= step[NP + i] as f32;
                    }
                    ss.set(&sv);
                }
                let m1 = Model::new(&pp, &ss);
                let e1 = self.energy(pr, &pp, &ss, &m1);
                if e1 < e {
                    converged = nt == NP && e - e1 < f64::from(self.p.converged_share) * e;
                    *pose = pp;
                    *shape = ss;
                    m = m1;
                    e = e1;
                    lambda = (lambda / 3.0).max(1e-6);
                    accepted = true;
                    break;
                }
                lambda *= 4.0;
                it += 1;
            }
            // Restore the assignment of the accepted model.
            let _ = self.energy(pr, pose, shape, &m);
            if !accepted || converged || lambda > 1e4 {
                break;
            }
        }
        self.finish_stats(pr, &m, e, it);
        self.stats.energy
    }

    /// After a [`Fitter::fit`] of `pose` on the same problem: tries each
    /// arm straightened (the forearm along the upper arm) and keeps the
    /// change where it lowers the energy (the forearm's own prior terms
    /// left out of the comparison). A forearm folded back over its
    /// upper arm is a local minimum of the fit: the folded capsule lies
    /// inside the silhouette and the points of the real forearm are mere
    /// outliers to it, so no step leaves it. The same for each knee bent
    /// well (the shank folded up behind the thigh). Returns the limbs
    /// changed (bit 0 left arm, 1 right arm, 2 left leg, 3 right leg);
    /// updates [`Fitter::stats`] when one was.
    pub fn unfold_arms(&mut self, pr: &Problem<'_>, pose: &mut PoseVector, shape: &Shape) -> u8 {
        let n = pr.points.len().min(self.assign.len());
        let pr = &Problem {
            points: &pr.points[..n],
            ..*pr
        };
        let mut changed = 0u8;
        let mut best = Model::new(pose, shape);
        // Arms 0 and 1: the forearm along the upper arm; legs 2 and 3: the
        // knee straight (a shank folded up behind the thigh is the same
        // kind of minimum, seen where dark trousers leave holes).
        for limb in 0..4 {
            let mut cand = *pose;
            let freed: [usize; 2] = if limb < 2 {
                let (ua, fa) = (UPPER_ARM + 2 * limb, FOREARM + 2 * limb);
                // Only forearms bent well away from their upper arm.
                let bend = (pose[ua] - pose[fa]).abs() + (pose[ua + 1] - pose[fa + 1]).abs();
                if bend < UNFOLD_MIN_BEND_RAD {
                    continue;
                }
                cand[fa] = pose[ua];
                cand[fa + 1] = pose[ua + 1];
                [fa, fa + 1]
            } else {
                let knee = LEG + 3 * (limb - 2) + 2;
                if pose[knee] < UNFOLD_MIN_KNEE_RAD {
                    continue;
                }
                cand[knee] = 0.0;
                [knee, knee]
            };
            // The prediction of a folded limb is folded too: both poses
            // are scored without its prior terms.
            let free = |p: &PoseVector| {
                pr.prior.map(|q| {
                    let mut q = *q;
                    for v in freed {
                        q[v] = p[v];
                    }
                    q
                })
            };
            let (q0, q1) = (free(pose), free(&cand));
            let p0 = Problem {
                prior: q0.as_ref(),
                ..*pr
            };
            let p1 = Problem {
                prior: q1.as_ref(),
                ..*pr
            };
            let e0 = self.energy(&p0, pose, shape, &best);
            let m = Model::new(&cand, shape);
            let e1 = self.energy(&p1, &cand, shape, &m);
            if e1 < e0 {
                *pose = cand;
                best = m;
                changed |= 1 << limb;
            }
        }
        // Restore the assignment of the kept pose (the trials moved it).
        let e = self.energy(pr, pose, shape, &best);
        if changed != 0 {
            let it = self.stats.iterations;
            self.finish_stats(pr, &best, e, it);
        }
        changed
    }

    fn finish_stats(&mut self, pr: &Problem<'_>, m: &Model, e: f64, it: u32) {
        let n = pr.points.len().max(1);
        let mut inl = 0;
        let mut sum = 0.0;
        let mut support = [0u16; NC];
        for i in 0..pr.points.len() {
            let d = self.dist[i].abs();
            if d < 0.05 {
                inl += 1;
                sum += d;
            }
            if d < 0.04 {
                let c = self.assign[i] as usize;
                support[c] = support[c].saturating_add(1);
            }
        }
        let k = pr.seg.intrinsics();
        let mut out = 0;
        let mut per = [0u8; NC];
        for (c, cap) in m.caps.iter().enumerate() {
            for t in 0..SIL_SAMPLES {
                let q =
                    crate::skeleton::math::lerp(cap.a, cap.b, t as f32 / (SIL_SAMPLES - 1) as f32);
                let far = k
                    .project(q)
                    .is_none_or(|uv| pr.seg.silhouette_distance(uv) > 3.0);
                out += usize::from(far);
                per[c] += u8::from(far);
            }
        }
        let torso_out: u32 = per[..3].iter().map(|&v| u32::from(v)).sum();
        self.stats = FitStats {
            energy: (e / n as f64) as f32,
            inlier_share: inl as f32 / n as f32,
            mean_abs_m: if inl > 0 { sum / inl as f32 } else { 0.0 },
            outside_share: out as f32 / (NC * SIL_SAMPLES) as f32,
            torso_outside_share: torso_out as f32 / (3 * SIL_SAMPLES) as f32,
            outside: per,
            support,
            iterations: it,
        };
    }
}

#[allow(clippy::needless_range_loop)]
/// Solves `a x = b` for the leading `n x n` block of symmetric positive
/// definite `a` (overwritten by its Cholesky factor). `None` if not SPD.
fn cholesky_solve(a: &mut [[f64; NT]; NT], b: &[f64; NT], n: usize) -> Option<[f64; NT]> {
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    let mut x = [0.0; NT];
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * x[k];
        }
        x[i] = s / a[i][i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= a[k][i] * x[k];
        }
        x[i] = s / a[i][i];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        let mut a = [[0.0; NT]; NT];
        a[0][0] = 4.0;
        a[0][1] = 2.0;
        a[1][0] = 2.0;
        a[1][1] = 3.0;
        let mut b = [0.0; NT];
        b[0] = 2.0;
        b[1] = 5.0;
        let x = cholesky_solve(&mut a, &b, 2).unwrap();
        assert!((4.0 * x[0] + 2.0 * x[1] - 2.0).abs() < 1e-9);
        assert!((2.0 * x[0] + 3.0 * x[1] - 5.0).abs() < 1e-9);
    }
}

#[cfg(test)]
mod fit_tests {
    use super::*;
    use crate::hw::kinect::depth_camera;
    use crate::skeleton::EngagementZone;
    use crate::skeleton::JOINT_COUNT;
    use crate::studio::body::BodyParams;
    use crate::studio::depth::{DepthNoise, DepthRenderer};
    use crate::studio::motion::Pose as StudioPose;
    use crate::tracker::segment::{Blob, SegmentParams, Segmenter};

    /// The studio's body 3 in the neutral pose changed by `edit`, rendered
    /// at 320x240 over its learnt empty scene: the segmentation (distance
    /// transform done), the shopper's blob, the sampled points, the true
    /// joints and the body.
    pub(super) fn rendered_scene(
        edit: impl Fn(&mut StudioPose),
    ) -> (Segmenter, Blob, Vec<Vec3>, [Vec3; JOINT_COUNT], BodyParams) {
        let k = depth_camera(320, 240);
        let mut r = DepthRenderer::new(k);
        let body = BodyParams::shopper(3);
        let rig = body.rig();
        let mut seg = Segmenter::new(k, SegmentParams::default());
        r.frame(None, &body, &DepthNoise::default(), 1, 0);
        seg.load(&r.mm);
        seg.learn(None, 1.0);
        seg.fit_floor();
        let mut sp = StudioPose::neutral(&rig);
        edit(&mut sp);
        let j = sp.joints(&rig);
        r.frame(Some(&j), &body, &DepthNoise::default(), 1, 1);
        seg.load(&r.mm);
        seg.segment();
        let mut b = seg.choose(&EngagementZone::default(), None).unwrap();
        seg.merge_near(&mut b, 1.2);
        let mut pts = Vec::with_capacity(500);
        seg.sample(&b, &mut pts);
        seg.distance_transform(&b, 40);
        (seg, b, pts, j, body)
    }

    #[test]
    fn fit_converges_on_rendered_pose() {
        let (seg, b, pts, j, body) = rendered_scene(|sp| {
            sp.upper_arm[0][0] = 0.9;
            sp.forearm[0][0] = 1.2;
            sp.upper_arm[1][1] = 0.5;
            sp.forearm[1][1] = 1.0;
        });
        let mut shape = Shape::average(body.height_m);
        let mut geo = crate::tracker::detect::Geodesic::new(320, 240);
        let ex = geo.extremities(&seg, &b);
        let mut pose = crate::tracker::detect::initial_pose(&ex, &shape, 0.0, Some(-0.9));
        let start = pose;
        let mut f = Fitter::new(FitParams::default());
        let pr = Problem {
            points: &pts,
            seg: &seg,
            prior: None,
            shape_prior: None,
        };
        let early = f.fit(&pr, &mut pose, &mut shape, 30);
        let early_iterations = f.stats.iterations;
        // Without the early stop: every iteration, hardly a lower energy.
        let mut full = Fitter::new(FitParams {
            converged_share: 0.0,
            ..FitParams::default()
        });
        let (mut pose_full, mut shape_full) = (start, shape);
        let e_full = full.fit(&pr, &mut pose_full, &mut shape_full, 30);
        println!(
            "early stop: {early} after {early_iterations} iterations; all: {e_full} after {}",
            full.stats.iterations
        );
        assert!(early_iterations <= full.stats.iterations);
        assert!(early <= e_full * 1.05 + 1e-3, "{early} vs {e_full}");
        let est = joints(&pose, &shape);
        let mut worst = 0.0f32;
        for i in 0..20 {
            let e = crate::skeleton::math::dist(est[i], j[i]);
            worst = worst.max(e);
        }
        assert!(worst < 0.10, "worst joint {worst} m");
        assert!(f.stats.inlier_share > 0.95, "{:?}", f.stats);
    }
}

#[cfg(test)]
mod turn_tests {
    use super::*;
    use crate::skeleton::{JOINT_COUNT, Joint};
    use crate::studio::body::BodyParams;
    use crate::studio::motion::Pose as StudioPose;

    /// The scene of [`super::fit_tests::rendered_scene`] with the studio's
    /// own proportions in the shape where they matter here, so the tests
    /// measure the pose and not the average shape's error.
    fn rendered(
        edit: impl Fn(&mut StudioPose),
    ) -> (Segmenter, Vec<Vec3>, [Vec3; JOINT_COUNT], Shape) {
        let (seg, _, pts, j, body) = super::fit_tests::rendered_scene(edit);
        let rig = body.rig();
        let mut shape = Shape::average(body.height_m);
        shape.upper_arm = rig.upper_arm;
        shape.forearm = rig.forearm;
        shape.shoulder_lat = rig.shoulder_lat;
        (seg, pts, j, shape)
    }

    /// The studio pose's angles as a tracker pose (same conventions).
    fn start_from(j: &[Vec3; JOINT_COUNT], sp: &StudioPose) -> PoseVector {
        let mut p = neutral(j[Joint::HipCenter.index()]);
        p[YAW] = sp.yaw;
        for s in 0..2 {
            p[UPPER_ARM + 2 * s] = sp.upper_arm[s][0];
            p[UPPER_ARM + 2 * s + 1] = sp.upper_arm[s][1];
            p[FOREARM + 2 * s] = sp.forearm[s][0];
            p[FOREARM + 2 * s + 1] = sp.forearm[s][1];
        }
        p
    }

    #[test]
    fn fit_follows_a_turn_past_the_profile_to_the_back() {
        let yaw = 165f32.to_radians();
        let edit = |p: &mut StudioPose| p.yaw = yaw;
        let (seg, pts, j, mut shape) = rendered(edit);
        let rig = BodyParams::shopper(3).rig();
        let mut sp = StudioPose::neutral(&rig);
        edit(&mut sp);
        // The pose a frame earlier in a spin (about 9 degrees a frame), as
        // the prediction and the start.
        let mut pose = start_from(&j, &sp);
        pose[YAW] = 150f32.to_radians();
        let pred = pose;
        let pr = Problem {
            points: &pts,
            seg: &seg,
            prior: Some(&pred),
            shape_prior: None,
        };
        let mut f = Fitter::new(FitParams::default());
        f.fit(&pr, &mut pose, &mut shape, 15);
        let got = pose[YAW].to_degrees();
        assert!((got - 165.0).abs() < 12.0, "yaw {got} degrees, truth 165");
        let est = joints(&pose, &shape);
        for k in [Joint::ShoulderLeft, Joint::ShoulderRight] {
            let e = crate::skeleton::math::dist(est[k.index()], j[k.index()]);
            assert!(e < 0.08, "{k:?} {e} m off");
        }
    }

    #[test]
    fn a_folded_forearm_is_unfolded() {
        // Both arms out sideways and straight.
        let edit = |p: &mut StudioPose| {
            for s in 0..2 {
                p.upper_arm[s][0] = 1.2;
                p.forearm[s][0] = 1.2;
            }
        };
        let (seg, pts, j, mut shape) = rendered(edit);
        let rig = BodyParams::shopper(3).rig();
        let mut sp = StudioPose::neutral(&rig);
        edit(&mut sp);
        let truth_start = start_from(&j, &sp);
        // Left forearm folded back along the upper arm, towards the shoulder.
        let mut pose = truth_start;
        pose[FOREARM] = truth_start[UPPER_ARM] + 2.6;
        // As in tracking: the prediction is the folded pose itself.
        let prior = pose;
        let pr = Problem {
            points: &pts,
            seg: &seg,
            prior: Some(&prior),
            shape_prior: None,
        };
        let mut f = Fitter::new(FitParams::default());
        f.fit(&pr, &mut pose, &mut shape, 8);
        let hand = Joint::HandLeft.index();
        let before = crate::skeleton::math::dist(joints(&pose, &shape)[hand], j[hand]);
        let changed = f.unfold_arms(&pr, &mut pose, &shape);
        let after = crate::skeleton::math::dist(joints(&pose, &shape)[hand], j[hand]);
        assert_eq!(
            changed & 1,
            1,
            "left arm not unfolded (hand {before} m off)"
        );
        assert!(after < 0.1 && after < before, "hand {before} -> {after} m");
        // The right arm was straight already: nothing to try there.
        assert_eq!(changed & 2, 0);
        assert!(f.stats.inlier_share > 0.9, "{:?}", f.stats);
    }
}
