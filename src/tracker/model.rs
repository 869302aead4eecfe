//! The tracker's articulated body: a pose vector of [`NP`] joint angles and a
//! root position, a [`Shape`] of bone lengths and girth, forward kinematics
//! onto the 20 Kinect joints and the tapered capsules the fit measures the
//! depth points against.
//!
//! Body frame at yaw 0: the subject's left is -x in Kinect space, up is +y,
//! forward (towards the sensor) is -z. A limb direction is two angles in
//! its parent frame (abduction away from the body's side, flexion forward);
//! the knee is a hinge. Pure functions, no allocation.

use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};

/// Number of pose parameters.
pub const NP: usize = 22;
/// Root position (HipCenter), metres: indices 0..3.
pub const ROOT: usize = 0;
/// Turn about the vertical (positive: towards the subject's left).
pub const YAW: usize = 3;
/// Forward bend, sideways bend and twist of the spine (over two segments).
pub const BOW: usize = 4;
pub const SIDE: usize = 5;
pub const TWIST: usize = 6;
pub const HEAD_PITCH: usize = 7;
/// Upper arm (abduction, flexion) of the left (8, 9) and right (10, 11) arm.
pub const UPPER_ARM: usize = 8;
/// Forearm direction (abduction, flexion) in the chest frame: 12..16.
pub const FOREARM: usize = 12;
/// Per leg (hip flexion, hip abduction, knee flexion): 16..22.
pub const LEG: usize = 16;

/// A pose vector.
pub type PoseVector = [f32; NP];

/// Joint limits (lower, upper) of each angle; the root and the yaw are
/// unlimited.
pub fn limits() -> [(f32, f32); NP] {
    let d = |a: f32| a.to_radians();
    let inf = (f32::NEG_INFINITY, f32::INFINITY);
    let mut l = [inf; NP];
    // The yaw is unlimited and never wrapped: a shopper spinning in front
    // of the mirror turns through whole turns, and the fit must follow them
    // continuously (a limit would force the mirrored facing at the back).
    l[BOW] = (d(-25.0), d(95.0));
    l[SIDE] = (d(-35.0), d(35.0));
    l[TWIST] = (d(-60.0), d(60.0));
    l[HEAD_PITCH] = (d(-40.0), d(50.0));
    for s in 0..2 {
        l[UPPER_ARM + 2 * s] = (d(-40.0), d(185.0));
        l[UPPER_ARM + 2 * s + 1] = (d(-90.0), d(180.0));
        l[FOREARM + 2 * s] = (d(-60.0), d(190.0));
        l[FOREARM + 2 * s + 1] = (d(-100.0), d(200.0));
        l[LEG + 3 * s] = (d(-45.0), d(120.0));
        l[LEG + 3 * s + 1] = (d(-30.0), d(60.0));
        l[LEG + 3 * s + 2] = (d(-2.0), d(150.0));
    }
    l
}

/// Bone lengths (metres) and girth of one person.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shape {
    /// HipCenter to Spine and Spine to ShoulderCenter.
    pub spine1: f32,
    pub spine2: f32,
    /// ShoulderCenter to Head.
    pub neck: f32,
    /// ShoulderCenter to each shoulder, sideways.
    pub shoulder_lat: f32,
    pub upper_arm: f32,
    /// Elbow to wrist.
    pub forearm: f32,
    /// Wrist to the hand joint.
    pub hand: f32,
    /// HipCenter to each hip, sideways.
    pub hip_lat: f32,
    pub thigh: f32,
    pub shank: f32,
    /// Radius scale of every capsule (1 = average build at 1.70 m).
    pub girth: f32,
    /// The standing height this shape was derived from, metres.
    pub height: f32,
}

/// Number of calibrated shape values ([`Shape::get`] / [`Shape::set`]).
pub const NS: usize = 9;

impl Shape {
    /// The average shape of a person `height` metres tall: segment lengths
    /// as fractions of the height from Drillis and Contini's anthropometric
    /// table (as reproduced in Winter, "Biomechanics and Motor Control of
    /// Human Movement", fig. 4.1), girth 1, except the shoulders: the
    /// table's shoulder breadth (0.259 h) is measured over the deltoids,
    /// while the skeleton's shoulder joints are the joint centres, under the
    /// acromion and about 0.024 h further in on each side, hence 0.105 h
    /// (a start the calibration refines, within [`Shape::range`]).
    pub fn average(height: f32) -> Shape {
        let h = height;
        Shape {
            spine1: 0.10 * h,
            spine2: 0.17 * h,
            neck: 0.09 * h,
            shoulder_lat: 0.105 * h,
            upper_arm: 0.186 * h,
            forearm: 0.146 * h,
            hand: 0.04 * h,
            hip_lat: 0.05 * h,
            thigh: 0.245 * h,
            shank: 0.246 * h,
            girth: 1.0,
            height: h,
        }
    }

    /// The calibrated values: spine (both segments), neck, shoulder, upper
    /// arm, forearm, hip, thigh, shank, girth.
    pub fn get(&self) -> [f32; NS] {
        [
            self.spine1 + self.spine2,
            self.neck,
            self.shoulder_lat,
            self.upper_arm,
            self.forearm,
            self.hip_lat,
            self.thigh,
            self.shank,
            self.girth,
        ]
    }

    /// Sets the calibrated values (the spine split keeps its ratio).
    pub fn set(&mut self, v: &[f32; NS]) {
        let r = self.spine1 / (self.spine1 + self.spine2).max(1e-6);
        self.spine1 = v[0] * r;
        self.spine2 = v[0] * (1.0 - r);
        self.neck = v[1];
        self.shoulder_lat = v[2];
        self.upper_arm = v[3];
        self.forearm = v[4];
        self.hip_lat = v[5];
        self.thigh = v[6];
        self.shank = v[7];
        self.girth = v[8];
    }

    /// Plausible range of each calibrated value.
    pub fn range(&self) -> [(f32, f32); NS] {
        let h = self.height;
        [
            (0.18 * h, 0.36 * h),
            (0.05 * h, 0.13 * h),
            (0.07 * h, 0.16 * h),
            (0.13 * h, 0.23 * h),
            (0.11 * h, 0.2 * h),
            (0.03 * h, 0.08 * h),
            (0.19 * h, 0.3 * h),
            (0.19 * h, 0.3 * h),
            (0.7, 1.4),
        ]
    }

    /// HipCenter height above the floor when standing straight.
    pub fn hip_height(&self) -> f32 {
        self.thigh + self.shank + 0.05 * self.height
    }
}

/// The standing pose facing the sensor with HipCenter at `root`.
pub fn neutral(root: Vec3) -> PoseVector {
    let mut p = [0.0; NP];
    p[ROOT..ROOT + 3].copy_from_slice(&root);
    for s in 0..2 {
        p[UPPER_ARM + 2 * s] = 0.2;
        p[FOREARM + 2 * s] = 0.2;
        p[FOREARM + 2 * s + 1] = 0.1;
        p[LEG + 3 * s + 1] = 0.03;
    }
    p
}

/// A limb direction in its parent frame: abduction `abd` away from the side
/// `s` (+1 left, -1 right), then flexion `flex` forward, from pointing down.
#[inline]
pub fn limb_dir(abd: f32, flex: f32, s: f32) -> Vec3 {
    let (sa, ca) = abd.sin_cos();
    let (sf, cf) = flex.sin_cos();
    [s * sa, -ca * cf, ca * sf]
}

/// The angles of a limb direction `d` (parent frame): inverse of [`limb_dir`].
pub fn limb_angles(d: Vec3, s: f32) -> (f32, f32) {
    let abd = (s * d[0]).atan2((d[1] * d[1] + d[2] * d[2]).sqrt());
    let flex = d[2].atan2(-d[1]);
    (abd, flex)
}

/// The angles of a limb direction `d` (parent frame) that leave the most
/// room to the limits `abd` and `flex` (lower, upper). Every direction but
/// the lateral one has two: [`limb_angles`]' (abduction within +-90
/// degrees, flexion up to +-180) and the one abducted past the horizontal
/// with the flexion half a turn on. A hand raised above the shoulder at the
/// side is the second (abduction about 135, flexion near 0): as the first
/// its flexion sits at +-180 degrees, on or past the limit, and a fit
/// started there swings the arm through the front to get inside.
pub fn limb_angles_within(d: Vec3, s: f32, abd: (f32, f32), flex: (f32, f32)) -> (f32, f32) {
    use std::f32::consts::PI;
    let (a1, f1) = limb_angles(d, s);
    let (a2, f2) = (PI - a1, if f1 > 0.0 { f1 - PI } else { f1 + PI });
    let room = |a: f32, f: f32| (a - abd.0).min(abd.1 - a).min(f - flex.0).min(flex.1 - f);
    if room(a2, f2) > room(a1, f1) {
        (a2, f2)
    } else {
        (a1, f1)
    }
}

fn half(a: f32, b: f32, c: f32) -> Mat3 {
    mul_mm(
        &mul_mm(
            &rot_axis([0.0, 1.0, 0.0], a * 0.5),
            &rot_axis([1.0, 0.0, 0.0], b * 0.5),
        ),
        &rot_axis([0.0, 0.0, 1.0], -c * 0.5),
    )
}

/// The frames of the body: pelvis and chest (columns: left, up, forward).
pub fn frames(p: &PoseVector) -> (Mat3, Mat3) {
    let b0 = from_cols([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
    let pel = mul_mm(&rot_axis([0.0, 1.0, 0.0], p[YAW]), &b0);
    let h = half(p[TWIST], p[BOW], p[SIDE]);
    let t1 = mul_mm(&pel, &h);
    let t2 = mul_mm(&t1, &h);
    (pel, t2)
}

/// Forward kinematics: the 20 joints of pose `p` on shape `s`.
pub fn joints(p: &PoseVector, s: &Shape) -> [Vec3; JOINT_COUNT] {
    let mut j = [[0.0; 3]; JOINT_COUNT];
    let b0 = from_cols([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
    let pel = mul_mm(&rot_axis([0.0, 1.0, 0.0], p[YAW]), &b0);
    let h = half(p[TWIST], p[BOW], p[SIDE]);
    let t1 = mul_mm(&pel, &h);
    let t2 = mul_mm(&t1, &h);
    let hc = [p[0], p[1], p[2]];
    let put = |j: &mut [Vec3; JOINT_COUNT], k: Joint, v: Vec3| j[k.index()] = v;
    put(&mut j, Joint::HipCenter, hc);
    let sp = add(hc, mul_mv(&t1, [0.0, s.spine1, 0.0]));
    put(&mut j, Joint::Spine, sp);
    let sc = add(sp, mul_mv(&t2, [0.0, s.spine2, 0.0]));
    put(&mut j, Joint::ShoulderCenter, sc);
    let th = mul_mm(&t2, &rot_axis([1.0, 0.0, 0.0], p[HEAD_PITCH]));
    put(
        &mut j,
        Joint::Head,
        add(sc, mul_mv(&th, [0.0, s.neck, 0.0])),
    );
    let arms = [
        (
            1.0,
            Joint::ShoulderLeft,
            Joint::ElbowLeft,
            Joint::WristLeft,
            Joint::HandLeft,
        ),
        (
            -1.0,
            Joint::ShoulderRight,
            Joint::ElbowRight,
            Joint::WristRight,
            Joint::HandRight,
        ),
    ];
    let drop = 0.012 * s.height;
    for (i, (sg, sh, el, wr, ha)) in arms.into_iter().enumerate() {
        let shp = add(sc, mul_mv(&t2, [sg * s.shoulder_lat, -drop, 0.0]));
        put(&mut j, sh, shp);
        let ud = mul_mv(
            &t2,
            limb_dir(p[UPPER_ARM + 2 * i], p[UPPER_ARM + 2 * i + 1], sg),
        );
        let elp = madd(shp, ud, s.upper_arm);
        put(&mut j, el, elp);
        let fd = mul_mv(
            &t2,
            limb_dir(p[FOREARM + 2 * i], p[FOREARM + 2 * i + 1], sg),
        );
        let wrp = madd(elp, fd, s.forearm);
        put(&mut j, wr, wrp);
        put(&mut j, ha, madd(wrp, fd, s.hand));
    }
    let legs = [
        (
            1.0,
            Joint::HipLeft,
            Joint::KneeLeft,
            Joint::AnkleLeft,
            Joint::FootLeft,
        ),
        (
            -1.0,
            Joint::HipRight,
            Joint::KneeRight,
            Joint::AnkleRight,
            Joint::FootRight,
        ),
    ];
    let hip_drop = 0.03 * s.height;
    for (i, (sg, hip, kn, an, ft)) in legs.into_iter().enumerate() {
        let hp = add(hc, mul_mv(&pel, [sg * s.hip_lat, -hip_drop, 0.0]));
        put(&mut j, hip, hp);
        let (hf, ha, kf) = (p[LEG + 3 * i], p[LEG + 3 * i + 1], p[LEG + 3 * i + 2]);
        let knp = madd(hp, mul_mv(&pel, limb_dir(ha, hf, sg)), s.thigh);
        put(&mut j, kn, knp);
        let anp = madd(knp, mul_mv(&pel, limb_dir(ha, hf - kf, sg)), s.shank);
        put(&mut j, an, anp);
        let foot = [0.0, -0.028 * s.height, 0.075 * s.height];
        put(&mut j, ft, add(anp, mul_mv(&pel, foot)));
    }
    j
}

/// Number of capsules.
pub const NC: usize = 13;

/// A tapered capsule: axis from `a` to `b`, radius `ra` at `a`, `rb` at `b`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Capsule {
    pub a: Vec3,
    pub b: Vec3,
    pub ra: f32,
    pub rb: f32,
}

impl Capsule {
    /// Signed distance of `p` from the surface (negative inside) and the
    /// axis parameter of the nearest axis point (0 at `a`, 1 at `b`).
    #[inline]
    pub fn distance(&self, p: Vec3) -> (f32, f32) {
        let ab = sub(self.b, self.a);
        let ap = sub(p, self.a);
        let l2 = dot(ab, ab).max(1e-12);
        let t = (dot(ap, ab) / l2).clamp(0.0, 1.0);
        let q = madd(self.a, ab, t);
        let r = self.ra + (self.rb - self.ra) * t;
        (len(sub(p, q)) - r, t)
    }
}

/// Which capsule a joint's evidence comes from ([`Joint`] order).
pub const JOINT_CAPSULE: [usize; JOINT_COUNT] = [
    0, 0, 1, 2, // HipCenter, Spine, ShoulderCenter, Head
    3, 3, 5, 5, // left arm
    4, 4, 6, 6, // right arm
    7, 7, 9, 11, // left leg
    8, 8, 10, 12, // right leg
];

/// The capsules of joints `j` (from pose `p`) on shape `s`: torso left and
/// right halves (0, 1), head (2), upper arms (3 L, 4 R), forearms with the
/// hand (5, 6), thighs (7, 8), shanks (9, 10), feet (11, 12).
pub fn capsules(p: &PoseVector, j: &[Vec3; JOINT_COUNT], s: &Shape, out: &mut [Capsule; NC]) {
    let (pel, chest) = frames(p);
    let k = s.height / 1.70 * s.girth;
    let g = |x: Joint| j[x.index()];
    for (i, sg) in [1.0f32, -1.0].into_iter().enumerate() {
        let lo = add(
            g(Joint::HipCenter),
            mul_mv(&pel, [sg * 0.065 * k, 0.0, 0.0]),
        );
        // The chest's width scales with the girth, not with the shoulder
        // joints: tied to the shoulders, the chest's edge points pulled the
        // calibrated shoulders 9-10 % narrow on the evaluation's shoppers
        // (5-7 % with the girth), and the garment is scaled by that width.
        let hi = add(
            g(Joint::ShoulderCenter),
            mul_mv(&chest, [sg * 0.075 * k, -0.075 * k, 0.0]),
        );
        out[i] = Capsule {
            a: lo,
            b: hi,
            ra: 0.1 * k,
            rb: 0.095 * k,
        };
    }
    let up = [chest[0][1], chest[1][1], chest[2][1]];
    let head = g(Joint::Head);
    out[2] = Capsule {
        a: madd(head, up, -0.02 * k),
        b: madd(head, up, 0.05 * k),
        ra: 0.085 * k,
        rb: 0.085 * k,
    };
    let limbs = [
        (Joint::ShoulderLeft, Joint::ElbowLeft, 0.047, 0.038, 0.0),
        (Joint::ShoulderRight, Joint::ElbowRight, 0.047, 0.038, 0.0),
        (Joint::ElbowLeft, Joint::HandLeft, 0.036, 0.03, 0.03),
        (Joint::ElbowRight, Joint::HandRight, 0.036, 0.03, 0.03),
        (Joint::HipLeft, Joint::KneeLeft, 0.078, 0.052, 0.0),
        (Joint::HipRight, Joint::KneeRight, 0.078, 0.052, 0.0),
        (Joint::KneeLeft, Joint::AnkleLeft, 0.05, 0.035, 0.0),
        (Joint::KneeRight, Joint::AnkleRight, 0.05, 0.035, 0.0),
        (Joint::AnkleLeft, Joint::FootLeft, 0.042, 0.04, 0.03),
        (Joint::AnkleRight, Joint::FootRight, 0.042, 0.04, 0.03),
    ];
    for (i, (a, b, ra, rb, ext)) in limbs.into_iter().enumerate() {
        let (pa, pb) = (g(a), g(b));
        let d = norm_or(sub(pb, pa), [0.0, -1.0, 0.0]);
        out[3 + i] = Capsule {
            a: pa,
            b: madd(pb, d, ext * k),
            ra: ra * k,
            rb: rb * k,
        };
    }
}

/// Bit mask of the capsules pose parameter `i` moves.
pub fn param_capsules(i: usize) -> u16 {
    let all = (1u16 << NC) - 1;
    let upper = 0b11 | 1 << 2 | 1 << 3 | 1 << 4 | 1 << 5 | 1 << 6;
    match i {
        0..=3 => all,
        BOW | SIDE | TWIST => upper,
        HEAD_PITCH => 1 << 2,
        8 | 9 => 1 << 3 | 1 << 5,
        10 | 11 => 1 << 4 | 1 << 6,
        12 | 13 => 1 << 5,
        14 | 15 => 1 << 6,
        16 | 17 => 1 << 7 | 1 << 9 | 1 << 11,
        18 => 1 << 9 | 1 << 11,
        19 | 20 => 1 << 8 | 1 << 10 | 1 << 12,
        21 => 1 << 10 | 1 << 12,
        _ => 0,
    }
}

/// Bit mask of the capsules shape value `i` ([`Shape::get`] order) changes.
pub fn shape_capsules(i: usize) -> u16 {
    let all = (1u16 << NC) - 1;
    match i {
        0 | 8 => all,
        1 => 1 << 2,
        2 => 0b11 | 0b1111 << 3,
        3 => 0b1111 << 3,
        4 => 0b11 << 5,
        5 => 0b11_1111 << 7,
        6 => 0b11_1111 << 7,
        7 => 0b1111 << 9,
        _ => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limb_angles_invert_limb_dir() {
        for (a, f) in [(0.2f32, 0.1f32), (1.0, -0.4), (2.8, 0.3), (-0.3, 1.2)] {
            for s in [1.0, -1.0] {
                let d = limb_dir(a, f, s);
                let (a2, f2) = limb_angles(d, s);
                let d2 = limb_dir(a2, f2, s);
                assert!(len(sub(d, d2)) < 1e-5, "{a} {f} {s}");
            }
        }
    }

    #[test]
    fn raised_limbs_get_the_angles_inside_the_limits() {
        let l = limits();
        let (abd, flex) = (l[UPPER_ARM], l[UPPER_ARM + 1]);
        for s in [1.0f32, -1.0] {
            // Raised at the side, the hand a little in front of the
            // shoulder and a little behind it.
            for z in [-0.1f32, 0.1] {
                let d = norm_or([s * 0.7, 0.7, z], [0.0, -1.0, 0.0]);
                let (a, f) = limb_angles_within(d, s, abd, flex);
                assert!(len(sub(limb_dir(a, f, s), d)) < 1e-5, "{s} {z}");
                assert!(a > 1.7 && f.abs() < 0.5, "{s} {z}: {a} {f}");
            }
            // Forward and up, and hanging down: the usual angles.
            for d in [[0.0, 0.5, 0.866f32], [s * 0.2, -0.98, 0.0]] {
                let (a, f) = limb_angles_within(d, s, abd, flex);
                assert_eq!((a, f), limb_angles(d, s), "{d:?}");
            }
        }
    }

    #[test]
    fn neutral_pose_is_upright_and_sided_like_kinect() {
        let s = Shape::average(1.7);
        let j = joints(&neutral([0.0, 0.0, 2.5]), &s);
        assert!(j[Joint::Head.index()][1] > 0.5);
        // Facing the sensor, the subject's right side has the larger x.
        assert!(j[Joint::ShoulderRight.index()][0] > j[Joint::ShoulderLeft.index()][0]);
        assert!(j[Joint::FootLeft.index()][2] < j[Joint::AnkleLeft.index()][2]);
        let mut c = [Capsule::default(); NC];
        capsules(&neutral([0.0, 0.0, 2.5]), &j, &s, &mut c);
        let (d, _) = c[3].distance(j[Joint::ElbowLeft.index()]);
        assert!(d < 0.0);
    }
}
