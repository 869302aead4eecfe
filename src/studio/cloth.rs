//! Position-based cloth for skirts and hems (Müller et al., "Position Based
//! Dynamics", 2007): a grid of particles hanging from a ring on the torso,
//! with gravity, velocity damping, stretch constraints (vertical, around the
//! ring, diagonal shear), bend constraints (two particles apart) and
//! collisions with the hips and legs (tapered capsules built from the joints).
//!
//! The ring constraints resist stretching fully but compression only weakly
//! (`compress_stiffness`): real fabric gathers into folds rather than pushing
//! back, so a flared skirt at rest hangs close to the legs and flies out
//! (up to its cut's full width) when the body spins. Folds finer than the
//! grid are added when the mesh is built, from each ring's slack
//! ([`Cloth::ring_slack`]).
//!
//! The solver steps at the fixed rate `rate_hz`, independent of the output
//! frame rate; [`simulate`] samples the motion at every step and interpolates
//! the two states around each output frame. Sequential and deterministic:
//! fixed constraint order, no threads, no randomness. A [`Cloth`] allocates
//! in `new` only; [`simulate`] allocates the per-frame snapshots it returns.

use serde::Deserialize;

use super::body::{Rig, SHANK_R, THIGH_R, body_frames, torso_section};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};

/// Parameters of one piece of cloth.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothParams {
    /// Particle rows from the attachment ring (row 0) to the hem.
    pub rows: usize,
    /// Particle columns around the ring.
    pub cols: usize,
    /// Length from the ring to the hem along the cloth, metres.
    pub length_m: f32,
    /// Angle of the cut from the vertical, degrees: the cone the cloth forms
    /// when fully spread (a circle skirt is 90).
    pub flare_deg: f32,
    /// Where the ring sits on the torso profile (0 crotch .. 1 neck).
    pub attach_s: f32,
    /// Distance of the ring outside the body surface, metres.
    pub pad_m: f32,
    /// Solver steps per second.
    pub rate_hz: f32,
    /// Constraint iterations per step.
    pub iterations: usize,
    pub gravity: f32,
    /// Velocity damping per second (fraction of velocity lost per second).
    pub damping: f32,
    /// Stiffness (0..=1) against compression around the ring.
    pub compress_stiffness: f32,
    /// Stiffness (0..=1) of the bend constraints.
    pub bend_stiffness: f32,
    /// Cloth thickness kept from the collision surfaces, metres.
    pub thickness_m: f32,
    /// Seconds simulated with the first pose held, at the start and after
    /// every discontinuity, so the cloth starts at rest.
    pub settle_s: f32,
}

impl Default for ClothParams {
    /// A knee-length flared skirt.
    fn default() -> Self {
        ClothParams {
            rows: 14,
            cols: 56,
            length_m: 0.50,
            flare_deg: 62.0,
            attach_s: 0.30,
            pad_m: 0.008,
            rate_hz: 240.0,
            iterations: 6,
            gravity: 9.81,
            damping: 0.6,
            compress_stiffness: 0.02,
            bend_stiffness: 0.25,
            thickness_m: 0.012,
            settle_s: 1.0,
        }
    }
}

impl ClothParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(3..=64).contains(&self.rows) {
            return Err(crate::util::param::ParamError::new(
                "rows",
                format!("rows = {} is outside 3..=64", self.rows),
            ));
        }
        if !(8..=256).contains(&self.cols) {
            return Err(crate::util::param::ParamError::new(
                "cols",
                format!("cols = {} is outside 8..=256", self.cols),
            ));
        }
        if !(0.02..=1.5).contains(&self.length_m) {
            return Err(crate::util::param::ParamError::new(
                "length_m",
                format!("length_m = {} is outside 0.02..=1.5", self.length_m),
            ));
        }
        if !(0.0..=90.0).contains(&self.flare_deg) {
            return Err(crate::util::param::ParamError::new(
                "flare_deg",
                format!("flare_deg = {} is outside 0..=90", self.flare_deg),
            ));
        }
        if !(0.0..=1.0).contains(&self.attach_s) {
            return Err(crate::util::param::ParamError::new(
                "attach_s",
                format!("attach_s = {} is outside 0..=1", self.attach_s),
            ));
        }
        if !(30.0..=2000.0).contains(&self.rate_hz) {
            return Err(crate::util::param::ParamError::new(
                "rate_hz",
                format!("rate_hz = {} is outside 30..=2000", self.rate_hz),
            ));
        }
        if !(1..=50).contains(&self.iterations) {
            return Err(crate::util::param::ParamError::new(
                "iterations",
                format!("iterations = {} is outside 1..=50", self.iterations),
            ));
        }
        for (name, v) in [
            ("compress_stiffness", self.compress_stiffness),
            ("bend_stiffness", self.bend_stiffness),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(crate::util::param::ParamError::new(
                    name,
                    format!("{name} = {v} is outside 0..=1"),
                ));
            }
        }
        if !(0.0..=20.0).contains(&self.damping) {
            return Err(crate::util::param::ParamError::new(
                "damping",
                format!("damping = {} is outside 0..=20", self.damping),
            ));
        }
        if !(0.0..=5.0).contains(&self.settle_s) {
            return Err(crate::util::param::ParamError::new(
                "settle_s",
                format!("settle_s = {} is outside 0..=5", self.settle_s),
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug)]
struct Con {
    a: u32,
    b: u32,
    rest: f32,
    k_stretch: f32,
    k_compress: f32,
}

#[derive(Clone, Copy, Debug, Default)]
struct Capsule {
    a: Vec3,
    b: Vec3,
    ra: f32,
    rb: f32,
}

/// The state of one piece of cloth.
#[derive(Clone, Debug)]
pub struct Cloth {
    p: ClothParams,
    rig: Rig,
    pos: Vec<Vec3>,
    prev: Vec<Vec3>,
    cons: Vec<Con>,
    ring_rest: Vec<f32>,
    colliders: [Capsule; 6],
}

impl Cloth {
    /// Cloth for a body, draped at rest on the pose `j`.
    pub fn new(p: ClothParams, rig: Rig, j: &[Vec3; JOINT_COUNT]) -> Cloth {
        let (rows, cols) = (p.rows, p.cols);
        let n = rows * cols;
        let mut c = Cloth {
            rig,
            pos: vec![[0.0; 3]; n],
            prev: vec![[0.0; 3]; n],
            cons: Vec::with_capacity(n * 8),
            ring_rest: vec![0.0; rows],
            colliders: [Capsule::default(); 6],
            p,
        };
        // Rest geometry: the cut's cone below the ring of the standing pose.
        let seg = c.p.length_m / (rows - 1) as f32;
        let a = c.p.flare_deg.to_radians();
        let (_, hw, hd) = torso_section(j, &rig, c.p.attach_s, c.p.pad_m);
        let mut rest = vec![[0.0f32; 3]; n];
        for col in 0..cols {
            let th = std::f32::consts::TAU * col as f32 / cols as f32 + std::f32::consts::PI;
            let top = [hw * th.sin(), 0.0, hd * th.cos()];
            let out = norm_or([th.sin() / hw, 0.0, th.cos() / hd], [0.0, 0.0, 1.0]);
            for row in 0..rows {
                let d = seg * row as f32;
                rest[row * cols + col] = [
                    top[0] + out[0] * d * a.sin(),
                    -d * a.cos(),
                    top[2] + out[2] * d * a.sin(),
                ];
            }
        }
        let id = |r: usize, k: usize| (r * cols + k % cols) as u32;
        let push = |cons: &mut Vec<Con>, a: u32, b: u32, ks: f32, kc: f32| {
            let rl = dist(rest[a as usize], rest[b as usize]);
            cons.push(Con {
                a,
                b,
                rest: rl,
                k_stretch: ks,
                k_compress: kc,
            });
        };
        for r in 0..rows {
            for k in 0..cols {
                if r + 1 < rows {
                    push(&mut c.cons, id(r, k), id(r + 1, k), 1.0, 1.0);
                    push(&mut c.cons, id(r, k), id(r + 1, k + 1), 0.7, 0.0);
                    push(&mut c.cons, id(r, k + 1), id(r + 1, k), 0.7, 0.0);
                }
                if r + 2 < rows {
                    push(
                        &mut c.cons,
                        id(r, k),
                        id(r + 2, k),
                        c.p.bend_stiffness,
                        c.p.bend_stiffness,
                    );
                }
                push(
                    &mut c.cons,
                    id(r, k),
                    id(r, k + 1),
                    1.0,
                    c.p.compress_stiffness,
                );
                push(&mut c.cons, id(r, k), id(r, k + 2), c.p.bend_stiffness, 0.0);
            }
            let mut circ = 0.0;
            for k in 0..cols {
                circ += dist(rest[id(r, k) as usize], rest[id(r, k + 1) as usize]);
            }
            c.ring_rest[r] = circ;
        }
        c.reset(j);
        c
    }

    /// Rows and columns of the particle grid.
    pub fn dims(&self) -> (usize, usize) {
        (self.p.rows, self.p.cols)
    }

    /// Particle positions, row-major (row 0 is the attachment ring).
    pub fn positions(&self) -> &[Vec3] {
        &self.pos
    }

    /// Rest circumference of each row, metres.
    pub fn ring_rest(&self) -> &[f32] {
        &self.ring_rest
    }

    /// How much a row is gathered: 1 - current / rest circumference, >= 0.
    pub fn ring_slack(&self, positions: &[Vec3], row: usize) -> f32 {
        let cols = self.p.cols;
        let mut circ = 0.0;
        for k in 0..cols {
            circ += dist(
                positions[row * cols + k],
                positions[row * cols + (k + 1) % cols],
            );
        }
        (1.0 - circ / self.ring_rest[row].max(1e-6)).max(0.0)
    }

    fn ring_point(&self, f: &super::body::Frame, hw: f32, hd: f32, col: usize) -> Vec3 {
        // Column 0 at the back, as the torso's seam.
        let th = std::f32::consts::TAU * col as f32 / self.p.cols as f32 + std::f32::consts::PI;
        f.at(hw * th.sin(), 0.0, hd * th.cos())
    }

    /// Drapes the cloth straight down (slightly spread) from the ring of pose
    /// `j`, at rest, and refreshes the colliders.
    pub fn reset(&mut self, j: &[Vec3; JOINT_COUNT]) {
        let (rows, cols) = (self.p.rows, self.p.cols);
        let seg = self.p.length_m / (rows - 1) as f32;
        let (f, hw, hd) = torso_section(j, &self.rig, self.p.attach_s, self.p.pad_m);
        let spread = 0.35f32;
        for col in 0..cols {
            let top = self.ring_point(&f, hw, hd, col);
            let out = norm_or(sub(top, f.o), f.fwd);
            for row in 0..rows {
                let d = seg * row as f32;
                let p = madd(madd(top, f.up, -d * spread.cos()), out, d * spread.sin());
                self.pos[row * cols + col] = p;
                self.prev[row * cols + col] = p;
            }
        }
        self.update_colliders(j);
        for _ in 0..4 {
            self.collide();
        }
        self.prev.copy_from_slice(&self.pos);
    }

    fn update_colliders(&mut self, j: &[Vec3; JOINT_COUNT]) {
        let g = |x: Joint| j[x.index()];
        let k = self.rig.height / 1.70;
        let w = self.rig.width;
        let (pelvis, _) = body_frames(j);
        let pr = 0.10 * k * w;
        self.colliders[0] = Capsule {
            a: madd(g(Joint::HipLeft), pelvis.up, 0.02 * k),
            b: madd(g(Joint::HipRight), pelvis.up, 0.02 * k),
            ra: pr,
            rb: pr,
        };
        self.colliders[1] = Capsule {
            a: g(Joint::HipCenter),
            b: g(Joint::Spine),
            ra: 0.11 * k * w,
            rb: 0.10 * k * w,
        };
        let legs = [
            (Joint::HipLeft, Joint::KneeLeft, Joint::AnkleLeft),
            (Joint::HipRight, Joint::KneeRight, Joint::AnkleRight),
        ];
        for (i, (h, kn, an)) in legs.into_iter().enumerate() {
            self.colliders[2 + 2 * i] = Capsule {
                a: g(h),
                b: g(kn),
                ra: THIGH_R.0 * k * w,
                rb: THIGH_R.1 * k * w,
            };
            self.colliders[3 + 2 * i] = Capsule {
                a: g(kn),
                b: g(an),
                ra: SHANK_R.0 * k * w,
                rb: SHANK_R.1 * k * w,
            };
        }
    }

    fn collide(&mut self) {
        let th = self.p.thickness_m;
        let cols = self.p.cols;
        let floor = super::body::FLOOR_Y + th;
        for p in &mut self.pos[cols..] {
            for c in &self.colliders {
                let ab = sub(c.b, c.a);
                let l2 = dot(ab, ab).max(1e-12);
                let t = (dot(sub(*p, c.a), ab) / l2).clamp(0.0, 1.0);
                let q = madd(c.a, ab, t);
                let d = sub(*p, q);
                let r = c.ra + (c.rb - c.ra) * t + th;
                let dl2 = dot(d, d);
                if dl2 < r * r {
                    let dl = dl2.sqrt();
                    let n = if dl > 1e-7 {
                        scale(d, 1.0 / dl)
                    } else {
                        [0.0, 0.0, -1.0]
                    };
                    *p = madd(q, n, r);
                }
            }
            if p[1] < floor {
                p[1] = floor;
            }
        }
    }

    /// Advances the cloth by one solver step (`1 / rate_hz` seconds) with the
    /// body in pose `j`; `extra_damping` (per second) is added while settling.
    pub fn step(&mut self, j: &[Vec3; JOINT_COUNT], extra_damping: f32) {
        let dt = 1.0 / self.p.rate_hz;
        let cols = self.p.cols;
        let (f, hw, hd) = torso_section(j, &self.rig, self.p.attach_s, self.p.pad_m);
        for col in 0..cols {
            let q = self.ring_point(&f, hw, hd, col);
            self.prev[col] = self.pos[col];
            self.pos[col] = q;
        }
        self.update_colliders(j);
        let keep = (1.0 - (self.p.damping + extra_damping) * dt).clamp(0.0, 1.0);
        let gdt2 = self.p.gravity * dt * dt;
        for i in cols..self.pos.len() {
            let x = self.pos[i];
            let v = scale(sub(x, self.prev[i]), keep);
            self.prev[i] = x;
            self.pos[i] = [x[0] + v[0], x[1] + v[1] - gdt2, x[2] + v[2]];
        }
        let iters = self.p.iterations;
        for it in 0..iters {
            for c in &self.cons {
                let (a, b) = (c.a as usize, c.b as usize);
                let wa = if a < cols { 0.0 } else { 1.0 };
                let wb = if b < cols { 0.0 } else { 1.0 };
                let w = wa + wb;
                if w == 0.0 {
                    continue;
                }
                let d = sub(self.pos[b], self.pos[a]);
                let l = len(d);
                if l < 1e-9 {
                    continue;
                }
                let err = l - c.rest;
                let k = if err > 0.0 { c.k_stretch } else { c.k_compress };
                if k == 0.0 {
                    continue;
                }
                let s = k * err / (l * w);
                self.pos[a] = madd(self.pos[a], d, s * wa);
                self.pos[b] = madd(self.pos[b], d, -s * wb);
            }
            // Collisions after every second pass and the last: at 240 Hz a
            // particle moves millimetres per step, so this loses nothing.
            if it % 2 == 1 || it + 1 == iters {
                self.collide();
            }
        }
    }

    /// Mean distance of the hem row from the axis through HipCenter along the
    /// pelvis' up vector, metres (the flare measure).
    pub fn hem_radius(&self, positions: &[Vec3], j: &[Vec3; JOINT_COUNT]) -> f32 {
        let (pelvis, _) = body_frames(j);
        let cols = self.p.cols;
        let hem = &positions[(self.p.rows - 1) * cols..self.p.rows * cols];
        let mut s = 0.0;
        for p in hem {
            let d = sub(*p, pelvis.o);
            s += len(madd(d, pelvis.up, -dot(d, pelvis.up)));
        }
        s / cols as f32
    }
}

/// Simulates cloth through a motion and returns the particle positions at
/// each output frame `k` (time `k / fps`). `pose_at(t)` gives the joints and
/// the clip id at time `t` seconds; a change of clip re-drapes and settles
/// the cloth on the new pose.
pub fn simulate(
    params: &ClothParams,
    rig: &Rig,
    frames: usize,
    fps: f64,
    mut pose_at: impl FnMut(f64) -> ([Vec3; JOINT_COUNT], u32),
) -> (Cloth, Vec<Vec<Vec3>>) {
    let (j0, mut clip) = pose_at(0.0);
    let mut cloth = Cloth::new(params.clone(), *rig, &j0);
    let dt = 1.0 / f64::from(params.rate_hz);
    let settle_steps = (f64::from(params.settle_s) / dt).round() as usize;
    let settle = |cloth: &mut Cloth, j: &[Vec3; JOINT_COUNT]| {
        cloth.reset(j);
        for _ in 0..settle_steps {
            cloth.step(j, 6.0);
        }
    };
    settle(&mut cloth, &j0);
    let mut t = 0.0f64;
    let mut step_index = 0u64;
    let mut out = Vec::with_capacity(frames);
    for k in 0..frames {
        let tk = k as f64 / fps;
        while t < tk - 1e-9 {
            step_index += 1;
            t = step_index as f64 * dt;
            let (j, c) = pose_at(t);
            if c != clip {
                clip = c;
                settle(&mut cloth, &j);
            } else {
                cloth.step(&j, 0.0);
            }
        }
        // The state at `t` and the one before bracket `tk`.
        let a = if t > 0.0 {
            (1.0 - (t - tk) / dt).clamp(0.0, 1.0) as f32
        } else {
            1.0
        };
        let snap: Vec<Vec3> = cloth
            .prev
            .iter()
            .zip(&cloth.pos)
            .map(|(p, q)| lerp(*p, *q, a))
            .collect();
        out.push(snap);
    }
    (cloth, out)
}
