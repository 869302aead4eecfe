//! The control points of one deformation: which skeleton joints (limbs,
//! torso anchors, arm midpoints) pull the garment, the per-garment mask of
//! those used, and their pairing of shopper and placed model positions.

use super::MlsParams;
use crate::imaging::placement::Placement;
use crate::skeleton::{JOINT_COUNT, Joint, JointState};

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

/// Arm bones whose middles are control points when
/// [`MlsParams::arm_midpoints`] is set.
pub const ARM_BONES: [(Joint, Joint); 4] = [
    (Joint::ShoulderLeft, Joint::ElbowLeft),
    (Joint::ElbowLeft, Joint::WristLeft),
    (Joint::ShoulderRight, Joint::ElbowRight),
    (Joint::ElbowRight, Joint::WristRight),
];

/// Most control points one deformation uses.
pub const MAX_CONTROL: usize = LIMB_JOINTS.len() + TORSO_JOINTS.len() + ARM_BONES.len();

/// Which control points a garment uses. A limb joint pulls the garment
/// only when the garment covers one of the limb's bones next to it:
/// dragging the skirt of a sleeveless dress to where the shopper's wrists
/// are (hands raised in front of the face) pulled the bodice over the
/// head. Built per garment from its frames ([`ControlMask::from_coverage`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ControlMask {
    /// Per joint (SDK order).
    pub joint: [bool; JOINT_COUNT],
    /// Per [`ARM_BONES`] entry: its midpoint.
    pub arm_mid: [bool; ARM_BONES.len()],
}

impl Default for ControlMask {
    /// Every control point.
    fn default() -> Self {
        ControlMask {
            joint: [true; JOINT_COUNT],
            arm_mid: [true; ARM_BONES.len()],
        }
    }
}

/// Limb bones whose coverage by the garment decides their end joint:
/// (parent, child).
pub const LIMB_BONES: [(Joint, Joint); 8] = [
    (Joint::ShoulderLeft, Joint::ElbowLeft),
    (Joint::ElbowLeft, Joint::WristLeft),
    (Joint::ShoulderRight, Joint::ElbowRight),
    (Joint::ElbowRight, Joint::WristRight),
    (Joint::HipLeft, Joint::KneeLeft),
    (Joint::KneeLeft, Joint::AnkleLeft),
    (Joint::HipRight, Joint::KneeRight),
    (Joint::KneeRight, Joint::AnkleRight),
];

/// A bone counts as covered when at least this share of it lies on the
/// garment (median over the sampled frames).
pub const COVERED_SHARE: f32 = 0.25;

impl ControlMask {
    /// The mask from each [`LIMB_BONES`] bone's covered share (`None`:
    /// not measured; the bone counts as covered). A bone's child joint is
    /// used when the bone is covered, and when the next bone is (a sleeve
    /// reaching past the elbow needs the elbow); the arm midpoints follow
    /// their bone. Shoulders, hips and the torso are always used.
    pub fn from_coverage(share: &[Option<f32>; LIMB_BONES.len()]) -> ControlMask {
        let covered = |k: usize| share[k].is_none_or(|s| s >= COVERED_SHARE);
        let mut m = ControlMask::default();
        for (k, (_, child)) in LIMB_BONES.iter().enumerate() {
            m.joint[child.index()] = covered(k);
        }
        for (k, &(parent, _)) in LIMB_BONES.iter().enumerate() {
            // The elbow (knee) also when the forearm (shank) is covered.
            if covered(k) {
                m.joint[parent.index()] = true;
            }
        }
        for (k, bone) in ARM_BONES.iter().enumerate() {
            let at = LIMB_BONES.iter().position(|b| b == bone).unwrap_or(0);
            m.arm_mid[k] = covered(at);
        }
        m
    }
}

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
        ControlPoints::from_joints_masked(
            shopper_2d,
            shopper_states,
            model_2d,
            model_states,
            placement,
            params,
            &ControlMask::default(),
        )
    }

    /// As [`ControlPoints::from_joints`], leaving out what `mask` excludes.
    pub fn from_joints_masked(
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
        model_2d: &[[f32; 2]; JOINT_COUNT],
        model_states: &[JointState; JOINT_COUNT],
        placement: &Placement,
        params: &MlsParams,
        mask: &ControlMask,
    ) -> ControlPoints {
        let mut cp = ControlPoints::default();
        if !params.enabled {
            return cp;
        }
        // Limbs turned too far from the model's pull nothing below them.
        let mut mask = *mask;
        if params.max_bone_turn_deg < 180.0 {
            let cos_limit = params.max_bone_turn_deg.to_radians().cos();
            for (k, &(a, b)) in LIMB_BONES.iter().enumerate() {
                let (ia, ib) = (a.index(), b.index());
                let usable =
                    |st: &[JointState; JOINT_COUNT]| st[ia].is_usable() && st[ib].is_usable();
                if !usable(shopper_states) || !usable(model_states) {
                    continue;
                }
                let u = [
                    shopper_2d[ib][0] - shopper_2d[ia][0],
                    shopper_2d[ib][1] - shopper_2d[ia][1],
                ];
                let v = [
                    model_2d[ib][0] - model_2d[ia][0],
                    model_2d[ib][1] - model_2d[ia][1],
                ];
                let n = (u[0].hypot(u[1])) * (v[0].hypot(v[1]));
                if n.is_nan() || n <= 1e-6 {
                    continue;
                }
                if (u[0] * v[0] + u[1] * v[1]) / n < cos_limit {
                    // This bone's end and, for an upper bone, the next one's.
                    mask.joint[ib] = false;
                    if k % 2 == 0 {
                        mask.joint[LIMB_BONES[k + 1].1.index()] = false;
                    }
                    for (m, bone) in ARM_BONES.iter().enumerate() {
                        if *bone == (a, b) || (k % 2 == 0 && *bone == LIMB_BONES[k + 1]) {
                            mask.arm_mid[m] = false;
                        }
                    }
                }
            }
        }
        let mask = &mask;
        // The shopper-side points of the limb joints: along each of the
        // shopper's bones, at the garment's own length (the parent first,
        // so a forearm starts where the shortened upper arm ends).
        let mut at = *shopper_2d;
        let limb = placement.limb;
        if params.keep_length && limb.is_finite() && limb > 0.0 && limb != 1.0 {
            for (a, b) in LIMB_BONES {
                let (ia, ib) = (a.index(), b.index());
                if shopper_states[ia].is_usable() && shopper_states[ib].is_usable() {
                    let d = [
                        shopper_2d[ib][0] - shopper_2d[ia][0],
                        shopper_2d[ib][1] - shopper_2d[ia][1],
                    ];
                    at[ib] = [at[ia][0] + limb * d[0], at[ia][1] + limb * d[1]];
                }
            }
        }
        let shopper_2d = &at;
        let torso: &[Joint] = if params.torso_anchors {
            &TORSO_JOINTS
        } else {
            &[]
        };
        // The weight of joint `j` (0: left out).
        let weight = |j: Joint| {
            let i = j.index();
            let (ss, ms) = (shopper_states[i], model_states[i]);
            let ok = ss.is_usable()
                && ms.is_usable()
                && shopper_2d[i]
                    .iter()
                    .chain(model_2d[i].iter())
                    .all(|v| v.is_finite());
            if !ok {
                0.0
            } else if ss == JointState::Inferred || ms == JointState::Inferred {
                params.inferred_weight
            } else {
                1.0
            }
        };
        for &j in LIMB_JOINTS.iter().chain(torso) {
            let i = j.index();
            let c = weight(j);
            if !mask.joint[i] || c <= 0.0 {
                continue;
            }
            cp.p[cp.n] = shopper_2d[i];
            cp.q[cp.n] = placement.apply(model_2d[i]);
            cp.c[cp.n] = c;
            cp.n += 1;
        }
        if params.arm_midpoints {
            for (k, (a, b)) in ARM_BONES.into_iter().enumerate() {
                if !mask.arm_mid[k] {
                    continue;
                }
                let c = weight(a).min(weight(b));
                if c <= 0.0 {
                    continue;
                }
                let (i, k) = (a.index(), b.index());
                let mid = |u: [f32; 2], v: [f32; 2]| [(u[0] + v[0]) * 0.5, (u[1] + v[1]) * 0.5];
                cp.p[cp.n] = mid(shopper_2d[i], shopper_2d[k]);
                cp.q[cp.n] = placement.apply(mid(model_2d[i], model_2d[k]));
                cp.c[cp.n] = c;
                cp.n += 1;
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A shopper with arms and legs down, pixels.
    fn shopper() -> [[f32; 2]; JOINT_COUNT] {
        let mut p = [[200.0f32, 200.0]; JOINT_COUNT];
        let mut set = |j: Joint, x: f32, y: f32| p[j.index()] = [x, y];
        set(Joint::ShoulderCenter, 200.0, 100.0);
        set(Joint::Spine, 200.0, 150.0);
        set(Joint::HipCenter, 200.0, 200.0);
        set(Joint::ShoulderLeft, 170.0, 105.0);
        set(Joint::ElbowLeft, 160.0, 150.0);
        set(Joint::WristLeft, 155.0, 190.0);
        set(Joint::ShoulderRight, 230.0, 105.0);
        set(Joint::ElbowRight, 240.0, 150.0);
        set(Joint::WristRight, 245.0, 190.0);
        set(Joint::HipLeft, 185.0, 205.0);
        set(Joint::KneeLeft, 183.0, 280.0);
        set(Joint::AnkleLeft, 182.0, 350.0);
        set(Joint::HipRight, 215.0, 205.0);
        set(Joint::KneeRight, 217.0, 280.0);
        set(Joint::AnkleRight, 218.0, 350.0);
        p
    }

    fn point_of(cp: &ControlPoints, q: [f32; 2]) -> [f32; 2] {
        let k = (0..cp.n).find(|&k| cp.q[k] == q).expect("control point");
        cp.p[k]
    }

    #[test]
    fn keep_length_pulls_limb_joints_along_the_shoppers_bones() {
        let s = shopper();
        let st = [JointState::Tracked; JOINT_COUNT];
        // The model is the shopper itself, placed at identity: only the
        // limb ratio moves the points.
        let pl = Placement {
            limb: 0.8,
            ..Placement::IDENTITY
        };
        let params = MlsParams::default();
        let cp = ControlPoints::from_joints(&s, &st, &s, &st, &pl, &params);
        let lerp = |a: [f32; 2], d: [f32; 2]| [a[0] + 0.8 * d[0], a[1] + 0.8 * d[1]];
        let sub = |a: [f32; 2], b: [f32; 2]| [a[0] - b[0], a[1] - b[1]];
        let (hl, kl, al) = (
            s[Joint::HipLeft.index()],
            s[Joint::KneeLeft.index()],
            s[Joint::AnkleLeft.index()],
        );
        let knee = lerp(hl, sub(kl, hl));
        let ankle = lerp(knee, sub(al, kl));
        let close =
            |a: [f32; 2], b: [f32; 2]| (a[0] - b[0]).abs() < 1e-4 && (a[1] - b[1]).abs() < 1e-4;
        assert!(close(point_of(&cp, kl), knee));
        assert!(close(point_of(&cp, al), ankle));
        // Shoulders, hips and the torso stay on the shopper's joints.
        for j in [Joint::ShoulderLeft, Joint::HipRight, Joint::Spine] {
            let q = s[j.index()];
            assert_eq!(point_of(&cp, q), q);
        }
        // The forearm's midpoint starts where the shortened upper arm ends.
        let (sl, el, wl) = (
            s[Joint::ShoulderLeft.index()],
            s[Joint::ElbowLeft.index()],
            s[Joint::WristLeft.index()],
        );
        let elbow = lerp(sl, sub(el, sl));
        let wrist = lerp(elbow, sub(wl, el));
        let mid_q = [(el[0] + wl[0]) * 0.5, (el[1] + wl[1]) * 0.5];
        let mid_p = [(elbow[0] + wrist[0]) * 0.5, (elbow[1] + wrist[1]) * 0.5];
        assert!(close(point_of(&cp, mid_q), mid_p));

        // Off: every point on the shopper's own joint (the paper).
        let off = MlsParams {
            keep_length: false,
            ..MlsParams::default()
        };
        let cp = ControlPoints::from_joints(&s, &st, &s, &st, &pl, &off);
        assert!((0..cp.n).all(|k| cp.p[k] == cp.q[k]));
    }
}
