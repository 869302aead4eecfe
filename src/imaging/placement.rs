//! Placement of a garment frame on the shopper (the paper's Section 4):
//! translate so that the mean of the model's hip and shoulder joints lands on
//! the mean of the shopper's, and scale by the ratio of shoulder widths.
//!
//! Also owns the projection of the shopper's 3D joints into the colour
//! image (skeleton sensor -> colour camera via [`Extrinsics`], then
//! [`Intrinsics`]). Coordinates are image pixels with pixel centres at
//! integers, +u right, +v down, in the camera's own (unmirrored) view.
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
}

impl Placement {
    /// The identity placement.
    pub const IDENTITY: Placement = Placement {
        scale: 1.0,
        translate: [0.0, 0.0],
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
        let (mut cm, mut cs, mut n) = ([0.0f64; 2], [0.0f64; 2], 0.0f64);
        for j in ANCHOR_JOINTS {
            if usable(j) {
                let (m, s) = (model_2d[j.index()], shopper_2d[j.index()]);
                cm[0] += m[0] as f64;
                cm[1] += m[1] as f64;
                cs[0] += s[0] as f64;
                cs[1] += s[1] as f64;
                n += 1.0;
            }
        }
        let cm = [(cm[0] / n) as f32, (cm[1] / n) as f32];
        let cs = [(cs[0] / n) as f32, (cs[1] / n) as f32];
        Some(Placement {
            scale,
            translate: [cs[0] - scale * cm[0], cs[1] - scale * cm[1]],
        })
    }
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
}
