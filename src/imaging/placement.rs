//! Placement of a garment frame on the shopper (the paper's Section 4):
//! translate so that the mean of the model's hip and shoulder joints lands on
//! the mean of the shopper's, and scale by the ratio of shoulder widths.
//!
//! Also owns the projection of the shopper's 3D joints into the colour
//! image (skeleton sensor -> colour camera via [`Extrinsics`], then
//! [`Intrinsics`]). Coordinates are image pixels with pixel centres at
//! integers, +u right, +v down, in the camera's own (unmirrored) view.
//!
//! Steady placement ([`Placer`]): the paper's shoulder-width ratio breaks
//! on real shoppers (a side-view model frame has almost no 2D shoulder
//! width, so its garment was blown up twofold over a front-facing
//! shopper; every database jump changed the scale). The placer instead
//! scales by what does not depend on the chosen frame's facing: the ratio
//! of pixels per metre at the shopper's and at the model's depth, times
//! the ratio of their 3D body sizes (torso length and shoulder width: the
//! shopper's a running estimate over the frames where the SDK tracks the
//! joints and the body faces the sensor, the model's the median over the
//! database). That target is then smoothed over time and its change per
//! frame bounded ([`MAX_SCALE_STEP`]), so a jump between database frames
//! cannot make the garment pulse. The translation still puts the model's
//! hip-and-shoulder centre on the shopper's, every frame.
//!
//! Pure functions on small arrays: nothing here allocates.

use crate::skeleton::{Extrinsics, Intrinsics, JOINT_COUNT, Joint, JointState, Skeleton};

/// Joints whose mean anchors the placement.
pub const ANCHOR_JOINTS: [Joint; 4] = [
    Joint::ShoulderLeft,
    Joint::ShoulderRight,
    Joint::HipLeft,
    Joint::HipRight,
];

/// Smallest model shoulder width (pixels) placement accepts.
pub const MIN_SHOULDER_WIDTH_PX: f32 = 2.0;
/// Placement scales outside `[1/MAX_SCALE, MAX_SCALE]` are refused: they
/// mean a joint is badly wrong, not a shopper of another size.
pub const MAX_SCALE: f32 = 8.0;

/// Projects every usable joint of `skel` into the colour image. Joints that
/// are not tracked, not finite, or behind the camera come out as
/// `NotTracked` (position `[0, 0]`).
pub fn project_joints(
    skel: &Skeleton,
    intrinsics: &Intrinsics,
    extrinsics: &Extrinsics,
) -> ([[f32; 2]; JOINT_COUNT], [JointState; JOINT_COUNT]) {
    let mut uv = [[0.0f32; 2]; JOINT_COUNT];
    let mut st = [JointState::NotTracked; JOINT_COUNT];
    for j in 0..JOINT_COUNT {
        if !skel.states[j].is_usable() {
            continue;
        }
        let p = extrinsics.apply(skel.joints[j]);
        if let Some(q) = intrinsics.project(p)
            && q[0].is_finite()
            && q[1].is_finite()
        {
            uv[j] = q;
            st[j] = skel.states[j];
        }
    }
    (uv, st)
}

/// A uniform scale about the origin followed by a translation, mapping
/// capture-image pixels (model) to output pixels (shopper):
/// `out = scale * model + translate`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    pub scale: f32,
    pub translate: [f32; 2],
    /// Length of the garment along the shopper's limbs, relative to the
    /// shopper's own limbs: 1 stretches it to them (the paper), the steady
    /// placer's model-to-shopper body ratio keeps the garment's real length
    /// (a skirt ends higher on a taller shopper's legs, a sleeve higher up
    /// a longer arm). Used by the warp's limb control points
    /// (`mls::ControlPoints`), not by `apply`.
    pub limb: f32,
}

impl Placement {
    /// The identity placement.
    pub const IDENTITY: Placement = Placement {
        scale: 1.0,
        translate: [0.0, 0.0],
        limb: 1.0,
    };

    /// Model pixel -> output pixel.
    #[inline]
    pub fn apply(&self, p: [f32; 2]) -> [f32; 2] {
        [
            self.scale * p[0] + self.translate[0],
            self.scale * p[1] + self.translate[1],
        ]
    }

    /// Output pixel -> model pixel.
    #[inline]
    pub fn invert(&self, q: [f32; 2]) -> [f32; 2] {
        [
            (q[0] - self.translate[0]) / self.scale,
            (q[1] - self.translate[1]) / self.scale,
        ]
    }

    /// The paper's placement. The anchor mean uses the [`ANCHOR_JOINTS`]
    /// usable in both skeletons (both shoulders are required: they give the
    /// scale). `None` when the shoulders are missing, the model's shoulder
    /// width is under [`MIN_SHOULDER_WIDTH_PX`], or the scale is implausible.
    pub fn fit(
        model_2d: &[[f32; 2]; JOINT_COUNT],
        model_states: &[JointState; JOINT_COUNT],
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
    ) -> Option<Placement> {
        let (scale, cm, cs) = fit_parts(model_2d, model_states, shopper_2d, shopper_states)?;
        Some(Placement::anchored(scale, cm, cs))
    }

    /// The placement at `scale` that puts model point `cm` on shopper
    /// point `cs`.
    fn anchored(scale: f32, cm: [f32; 2], cs: [f32; 2]) -> Placement {
        Placement {
            scale,
            translate: [cs[0] - scale * cm[0], cs[1] - scale * cm[1]],
            limb: 1.0,
        }
    }
}

/// The paper's fit in parts: the shoulder-width scale and the anchor means
/// of the model and the shopper (see [`Placement::fit`]).
fn fit_parts(
    model_2d: &[[f32; 2]; JOINT_COUNT],
    model_states: &[JointState; JOINT_COUNT],
    shopper_2d: &[[f32; 2]; JOINT_COUNT],
    shopper_states: &[JointState; JOINT_COUNT],
) -> Option<(f32, [f32; 2], [f32; 2])> {
    let usable = |j: Joint| {
        let i = j.index();
        model_states[i].is_usable()
            && shopper_states[i].is_usable()
            && model_2d[i]
                .iter()
                .chain(shopper_2d[i].iter())
                .all(|v| v.is_finite())
    };
    let (sl, sr) = (Joint::ShoulderLeft, Joint::ShoulderRight);
    if !usable(sl) || !usable(sr) {
        return None;
    }
    let width = |p: &[[f32; 2]; JOINT_COUNT]| {
        let (a, b) = (p[sl.index()], p[sr.index()]);
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    };
    let wm = width(model_2d);
    let ws = width(shopper_2d);
    if wm < MIN_SHOULDER_WIDTH_PX {
        return None;
    }
    let scale = ws / wm;
    if !(1.0 / MAX_SCALE..=MAX_SCALE).contains(&scale) {
        return None;
    }
    let (cm, cs) = anchors_2d(model_2d, model_states, shopper_2d, shopper_states)?;
    Some((scale, cm, cs))
}

/// Largest relative change of the placement scale from one frame to the
/// next (the placer's bound).
pub const MAX_SCALE_STEP: f32 = 0.025;
/// Largest correction of the garment's length along the limbs
/// ([`Placement::limb`]) either way: a body ratio past it is a wrong
/// estimate, not a shopper of another size.
const MAX_LIMB_RATIO: f32 = 1.3;
/// Share of the gap to the target scale closed per frame.
const SCALE_FOLLOW: f32 = 0.35;
/// Share of a new body measurement taken into the shopper's estimate.
const BODY_EMA: f32 = 0.05;
/// Shoulder widths are measured only while the torso faces the sensor
/// within this (radians; about 30 degrees): turned, the SDK's shoulders
/// close up.
const WIDTH_MAX_YAW: f32 = 0.52;

/// 3D body measures, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodySize {
    /// HipCenter to ShoulderCenter.
    pub torso_m: f32,
    /// ShoulderLeft to ShoulderRight.
    pub shoulder_m: f32,
}

impl BodySize {
    /// Plausible adult measures (anything else is a tracking error).
    fn plausible(&self) -> bool {
        (0.15..=0.9).contains(&self.torso_m) && (0.15..=0.7).contains(&self.shoulder_m)
    }
}

/// What the placer needs of the shown database frame.
#[derive(Clone, Copy, Debug)]
pub struct ModelPose<'a> {
    /// The model's joints in capture pixels and their states.
    pub joints_2d: &'a [[f32; 2]; JOINT_COUNT],
    /// The model's 3D skeleton (capture sensor space, metres).
    pub skeleton: &'a Skeleton,
    /// Horizontal focal length of the capture camera, pixels.
    pub capture_fx: f32,
    /// The model's body (median over the database).
    pub body: BodySize,
}

/// Mean of the usable [`ANCHOR_JOINTS`] of a 3D skeleton.
fn anchor_3d(s: &Skeleton) -> Option<[f32; 3]> {
    let (mut m, mut n) = ([0.0f32; 3], 0.0f32);
    for j in ANCHOR_JOINTS {
        if s.state(j).is_usable() {
            let p = s.joint(j);
            if p.iter().all(|v| v.is_finite()) {
                for k in 0..3 {
                    m[k] += p[k];
                }
                n += 1.0;
            }
        }
    }
    (n > 0.0).then(|| [m[0] / n, m[1] / n, m[2] / n])
}

fn dist3(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Steady placement over a stream of frames (see the module
/// documentation). Holds no buffers; `reset` for a new shopper.
#[derive(Clone, Copy, Debug, Default)]
pub struct Placer {
    torso_m: Option<f32>,
    shoulder_m: Option<f32>,
    scale: Option<f32>,
}

impl Placer {
    /// Forgets the shopper.
    pub fn reset(&mut self) {
        *self = Placer::default();
    }

    /// The shopper's body estimate so far (`None` before the first
    /// frame with a tracked torso).
    pub fn shopper_body(&self) -> Option<BodySize> {
        let t = self.torso_m?;
        Some(BodySize {
            torso_m: t,
            shoulder_m: self.shoulder_m.unwrap_or(f32::NAN),
        })
    }

    /// Takes one skeleton of the shopper into the running body estimate:
    /// the torso when HipCenter and ShoulderCenter are tracked (not
    /// inferred), the shoulder width when both shoulders are and the
    /// torso faces the sensor.
    pub fn observe(&mut self, s: &Skeleton) {
        let tracked = |j: Joint| s.state(j) == JointState::Tracked;
        let ema = |e: &mut Option<f32>, v: f32| {
            *e = Some(match *e {
                None => v,
                Some(x) => x + BODY_EMA * (v - x),
            })
        };
        if tracked(Joint::HipCenter) && tracked(Joint::ShoulderCenter) {
            let t = dist3(s.joint(Joint::HipCenter), s.joint(Joint::ShoulderCenter));
            if (0.15..=0.9).contains(&t) {
                ema(&mut self.torso_m, t);
            }
        }
        if tracked(Joint::ShoulderLeft) && tracked(Joint::ShoulderRight) {
            let (l, r) = (s.joint(Joint::ShoulderLeft), s.joint(Joint::ShoulderRight));
            let yaw = (r[2] - l[2]).atan2(r[0] - l[0]);
            let w = dist3(l, r);
            if yaw.abs() <= WIDTH_MAX_YAW && (0.15..=0.7).contains(&w) {
                ema(&mut self.shoulder_m, w);
            }
        }
    }

    /// The placement of `model` on the shopper (`shopper_2d`/`states` in
    /// output pixels, `shopper` in sensor space, projected by
    /// `intrinsics`/`extrinsics`). `None` when the shoulders are missing
    /// in either or the scale would be implausible; the smoothed scale is
    /// kept for the next frame.
    #[allow(clippy::too_many_arguments)]
    pub fn place(
        &mut self,
        model: &ModelPose<'_>,
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
        shopper: &Skeleton,
        intrinsics: &Intrinsics,
        extrinsics: &Extrinsics,
    ) -> Option<Placement> {
        let model_states = &model.skeleton.states;
        let (fit_scale, am, as_) =
            fit_parts(model.joints_2d, model_states, shopper_2d, shopper_states)?;
        let (target, body) = self
            .target_scale(model, shopper, intrinsics, extrinsics)
            .unwrap_or((fit_scale, 1.0));
        let scale = match self.scale {
            None => target,
            Some(prev) => {
                let want = prev + SCALE_FOLLOW * (target - prev);
                want.clamp(prev * (1.0 - MAX_SCALE_STEP), prev * (1.0 + MAX_SCALE_STEP))
            }
        };
        if !(1.0 / MAX_SCALE..=MAX_SCALE).contains(&scale) {
            return None;
        }
        self.scale = Some(scale);
        // The paper's anchor means, at the steady scale.
        let mut pl = Placement::anchored(scale, am, as_);
        pl.limb = (1.0 / body).clamp(1.0 / MAX_LIMB_RATIO, MAX_LIMB_RATIO);
        Some(pl)
    }

    /// Pixels per metre at the shopper's depth over those at the model's,
    /// times the ratio of body sizes; and that ratio (shopper over model).
    fn target_scale(
        &self,
        model: &ModelPose<'_>,
        shopper: &Skeleton,
        intrinsics: &Intrinsics,
        extrinsics: &Extrinsics,
    ) -> Option<(f32, f32)> {
        let zs = extrinsics.apply(anchor_3d(shopper)?)[2];
        let zm = anchor_3d(model.skeleton)?[2];
        if !(zs > 0.3 && zm > 0.3 && model.capture_fx > 0.0) {
            return None;
        }
        let ppm = (intrinsics.fx / zs) / (model.capture_fx / zm);
        let mb = model.body;
        let mut body = 1.0f32;
        if mb.plausible() {
            let t = self.torso_m.map_or(1.0, |t| t / mb.torso_m);
            let w = self.shoulder_m.map_or(t, |w| w / mb.shoulder_m);
            body = (t * w).sqrt();
        }
        let s = ppm * body;
        (s.is_finite() && body.is_finite()).then_some((s, body))
    }
}

/// Mean of the [`ANCHOR_JOINTS`] usable in both skeletons: (model, shopper).
fn anchors_2d(
    model_2d: &[[f32; 2]; JOINT_COUNT],
    model_states: &[JointState; JOINT_COUNT],
    shopper_2d: &[[f32; 2]; JOINT_COUNT],
    shopper_states: &[JointState; JOINT_COUNT],
) -> Option<([f32; 2], [f32; 2])> {
    let (mut cm, mut cs, mut n) = ([0.0f64; 2], [0.0f64; 2], 0.0f64);
    for j in ANCHOR_JOINTS {
        let i = j.index();
        let (m, s) = (model_2d[i], shopper_2d[i]);
        if model_states[i].is_usable()
            && shopper_states[i].is_usable()
            && m.iter().chain(s.iter()).all(|v| v.is_finite())
        {
            cm[0] += m[0] as f64;
            cm[1] += m[1] as f64;
            cs[0] += s[0] as f64;
            cs[1] += s[1] as f64;
            n += 1.0;
        }
    }
    (n > 0.0).then(|| {
        (
            [(cm[0] / n) as f32, (cm[1] / n) as f32],
            [(cs[0] / n) as f32, (cs[1] / n) as f32],
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> [[f32; 2]; JOINT_COUNT] {
        let mut p = [[0.0f32; 2]; JOINT_COUNT];
        for (i, q) in p.iter_mut().enumerate() {
            *q = [100.0 + 7.3 * i as f32, 50.0 + 11.1 * (i % 7) as f32];
        }
        p[Joint::ShoulderLeft.index()] = [80.0, 60.0];
        p[Joint::ShoulderRight.index()] = [140.0, 62.0];
        p[Joint::HipLeft.index()] = [90.0, 180.0];
        p[Joint::HipRight.index()] = [130.0, 181.0];
        p
    }

    #[test]
    fn recovers_scale_and_shift_exactly() {
        let m = model();
        let st = [JointState::Tracked; JOINT_COUNT];
        let (s, t) = (1.37f32, [212.25f32, -31.5f32]);
        let sh = m.map(|p| [s * p[0] + t[0], s * p[1] + t[1]]);
        let pl = Placement::fit(&m, &st, &sh, &st).unwrap();
        assert!((pl.scale - s).abs() < 1e-5);
        for (a, b) in m.iter().zip(sh.iter()) {
            let q = pl.apply(*a);
            assert!((q[0] - b[0]).abs() < 1e-3 && (q[1] - b[1]).abs() < 1e-3);
            let r = pl.invert(q);
            assert!((r[0] - a[0]).abs() < 1e-3 && (r[1] - a[1]).abs() < 1e-3);
        }
    }

    #[test]
    fn refuses_without_shoulders() {
        let m = model();
        let mut st = [JointState::Tracked; JOINT_COUNT];
        st[Joint::ShoulderRight.index()] = JointState::NotTracked;
        assert!(Placement::fit(&m, &[JointState::Tracked; JOINT_COUNT], &m, &st).is_none());
        st[Joint::ShoulderRight.index()] = JointState::Tracked;
        st[Joint::HipLeft.index()] = JointState::NotTracked;
        assert!(Placement::fit(&m, &[JointState::Tracked; JOINT_COUNT], &m, &st).is_some());
    }

    #[test]
    fn projection_marks_unusable_joints() {
        let mut s = Skeleton::tracked(0.0, [[0.1, 0.2, 2.0]; JOINT_COUNT]);
        s.joints[3] = [0.0, 0.0, -1.0];
        s.states[4] = JointState::NotTracked;
        s.states[5] = JointState::Inferred;
        let (uv, st) = project_joints(&s, &Intrinsics::default(), &Extrinsics::default());
        assert_eq!(st[3], JointState::NotTracked);
        assert_eq!(st[4], JointState::NotTracked);
        assert_eq!(st[5], JointState::Inferred);
        assert!((uv[0][0] - (319.5 - 525.0 * 0.05)).abs() < 1e-4);
    }

    /// A standing body at `z` metres, `size` times the reference body.
    fn body(size: f32, z: f32) -> Skeleton {
        let mut j = [[0.0f32, 0.0, z]; JOINT_COUNT];
        let at = |x: f32, y: f32| [size * x, size * y, z];
        j[Joint::HipCenter.index()] = at(0.0, 0.0);
        j[Joint::ShoulderCenter.index()] = at(0.0, 0.5);
        j[Joint::ShoulderLeft.index()] = at(-0.2, 0.45);
        j[Joint::ShoulderRight.index()] = at(0.2, 0.45);
        j[Joint::HipLeft.index()] = at(-0.1, -0.05);
        j[Joint::HipRight.index()] = at(0.1, -0.05);
        j[Joint::KneeLeft.index()] = at(-0.1, -0.5);
        j[Joint::KneeRight.index()] = at(0.1, -0.5);
        Skeleton::tracked(0.0, j)
    }

    #[test]
    fn placer_scales_by_body_and_keeps_the_garments_length_on_the_limbs() {
        let k = Intrinsics::default();
        let ext = Extrinsics::default();
        let model = body(1.0, 2.5);
        let (m2d, _) = project_joints(&model, &k, &ext);
        let mp = ModelPose {
            joints_2d: &m2d,
            skeleton: &model,
            capture_fx: k.fx,
            body: BodySize {
                torso_m: 0.5,
                shoulder_m: 0.4,
            },
        };
        // A shopper 10 % larger than the model at the same distance.
        let shopper = body(1.1, 2.5);
        let (s2d, sst) = project_joints(&shopper, &k, &ext);
        let mut placer = Placer::default();
        let mut last = None;
        for _ in 0..200 {
            placer.observe(&shopper);
            last = placer.place(&mp, &s2d, &sst, &shopper, &k, &ext);
        }
        let pl = last.expect("placed");
        assert!((pl.scale - 1.1).abs() < 1e-3, "scale {}", pl.scale);
        assert!((pl.limb - 1.0 / 1.1).abs() < 1e-3, "limb {}", pl.limb);
        // The paper's fit stretches the garment to the shopper's limbs.
        let fit = Placement::fit(&m2d, &model.states, &s2d, &sst).expect("fit");
        assert_eq!(fit.limb, 1.0);
    }
}
