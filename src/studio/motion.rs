//! Motions: a pose model with joint angles, its forward kinematics onto a
//! body's [`Rig`], the procedural motions (seeded, parameterised by speed and
//! amplitude), and [`Performance`], a sequence of motion segments (procedural
//! or retargeted BVH) sampled at any time.
//!
//! Every procedural motion starts and ends in the neutral pose, facing the
//! sensor, at rest (velocities eased to zero), so segments string together
//! without a jump and share a clip id; a segment that does start with a jump
//! (a BVH clip) opens a new clip. Bone lengths are the rig's at every
//! instant, whatever the source. Sampling allocates nothing.

use std::f32::consts::{PI, TAU};
use std::path::PathBuf;

use super::StudioError;
use super::body::{FLOOR_Y, Rig, SUBJECT_Z};
use super::retarget::{JointMap, RetargetOptions, Retargeted, Travel};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, Vec3};
use crate::util::rng::Rng;

/// A pose as joint angles (radians) and a root position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// HipCenter position in Kinect space.
    pub root: Vec3,
    /// Turn about the vertical, radians (positive turns the subject to its left).
    pub yaw: f32,
    /// Forward bend of the spine (split over its two segments).
    pub bow: f32,
    /// Twist of the chest against the hips.
    pub twist: f32,
    /// Sideways bend (positive towards the subject's left).
    pub side: f32,
    /// Forward tilt of the head.
    pub head_pitch: f32,
    /// Per arm (0 left, 1 right): upper arm (abduction, flexion), forearm
    /// (abduction, flexion), in the chest frame.
    pub upper_arm: [[f32; 2]; 2],
    pub forearm: [[f32; 2]; 2],
    /// Per leg: (hip flexion, hip abduction, knee flexion).
    pub leg: [[f32; 3]; 2],
}

impl Pose {
    /// Standing, facing the sensor, arms slightly away from the body.
    pub fn neutral(rig: &Rig) -> Pose {
        let a = 12f32.to_radians();
        Pose {
            root: [0.0, FLOOR_Y + rig.hc_height, SUBJECT_Z],
            yaw: 0.0,
            bow: 0.0,
            twist: 0.0,
            side: 0.0,
            head_pitch: 0.0,
            upper_arm: [[a, 0.0]; 2],
            forearm: [[a * 0.8, 0.12]; 2],
            leg: [[0.0, 0.03, 0.0]; 2],
        }
    }

    /// Joint positions of this pose on `rig`.
    pub fn joints(&self, rig: &Rig) -> [Vec3; JOINT_COUNT] {
        let mut j = [[0.0; 3]; JOINT_COUNT];
        // Body frame at yaw 0: subject's left = -x, up = +y, forward = -z.
        let b0 = from_cols([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]);
        let pel = mul_mm(&rot_axis([0.0, 1.0, 0.0], self.yaw), &b0);
        let x = [1.0, 0.0, 0.0];
        let y = [0.0, 1.0, 0.0];
        let z = [0.0, 0.0, 1.0];
        let half = |a: f32, b: f32, c: f32| {
            mul_mm(
                &mul_mm(&rot_axis(y, a * 0.5), &rot_axis(x, b * 0.5)),
                &rot_axis(z, -c * 0.5),
            )
        };
        let t1 = mul_mm(&pel, &half(self.twist, self.bow, self.side));
        let t2 = mul_mm(&t1, &half(self.twist, self.bow, self.side));
        let put = |j: &mut [Vec3; JOINT_COUNT], k: Joint, v: Vec3| j[k.index()] = v;
        let hc = self.root;
        put(&mut j, Joint::HipCenter, hc);
        let sp = add(hc, mul_mv(&t1, [0.0, rig.spine1, 0.0]));
        put(&mut j, Joint::Spine, sp);
        let sc = add(sp, mul_mv(&t2, [0.0, rig.spine2, 0.0]));
        put(&mut j, Joint::ShoulderCenter, sc);
        let th = mul_mm(&t2, &rot_axis(x, self.head_pitch));
        put(
            &mut j,
            Joint::Head,
            add(sc, mul_mv(&th, [0.0, rig.neck, 0.0])),
        );
        let down = [0.0, -1.0, 0.0];
        let limb = |abd: f32, flex: f32, s: f32| {
            mul_mv(&rot_axis(x, -flex), mul_mv(&rot_axis(z, s * abd), down))
        };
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
        for (i, (s, sh, el, wr, ha)) in arms.into_iter().enumerate() {
            let shp = add(
                sc,
                mul_mv(&t2, [s * rig.shoulder_lat, -rig.shoulder_drop, 0.0]),
            );
            put(&mut j, sh, shp);
            let [ua, uf] = self.upper_arm[i];
            let elp = madd(shp, mul_mv(&t2, limb(ua, uf, s)), rig.upper_arm);
            put(&mut j, el, elp);
            let [fa, ff] = self.forearm[i];
            let fd = mul_mv(&t2, limb(fa, ff, s));
            let wrp = madd(elp, fd, rig.forearm);
            put(&mut j, wr, wrp);
            put(&mut j, ha, madd(wrp, fd, rig.hand));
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
        for (i, (s, hip, kn, an, ft)) in legs.into_iter().enumerate() {
            let hp = add(hc, mul_mv(&pel, [s * rig.hip_lat, -rig.hip_drop, 0.0]));
            put(&mut j, hip, hp);
            let [hf, ha, kf] = self.leg[i];
            let knp = madd(hp, mul_mv(&pel, limb(ha, hf, s)), rig.thigh);
            put(&mut j, kn, knp);
            let anp = madd(knp, mul_mv(&pel, limb(ha, hf - kf, s)), rig.shank);
            put(&mut j, an, anp);
            put(
                &mut j,
                ft,
                add(anp, mul_mv(&pel, [0.0, -rig.foot_drop, rig.foot_fwd])),
            );
        }
        j
    }
}

/// The built-in procedural motions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Procedural {
    Idle,
    TurnSlow,
    TurnFast,
    SpinSlow,
    SpinFast,
    ArmsRaise,
    Wave,
    WalkInPlace,
    Twist,
    Bow,
    /// Both arms raised forward to shoulder height and lowered.
    ArmsForward,
    /// Both arms through forward, forward-up, up, side-up, side,
    /// forward-down and back, and down again.
    ArmDirections,
    /// Hands on the hips, the body turning a little each way to check the fit.
    HandsOnHips,
    /// The right arm reaches forward and up, then the left arm across the body.
    Reach,
    /// Turned away to the left, the chest twisted back to look over the
    /// shoulder, then the same to the right.
    LookOverShoulder,
    /// Two steps to the subject's left and two back.
    SideSteps,
    /// Half a turn to the left (the back to the sensor), held, and back.
    HalfTurnLeft,
    /// Half a turn to the right, held, and back.
    HalfTurnRight,
    /// Several of the others strung together the way a clothing model
    /// performs for the camera, some at two speeds.
    FittingSession,
}

impl Procedural {
    /// Every motion, in the order of [`Procedural::name`]'s documentation.
    pub const ALL: [Procedural; 19] = [
        Procedural::Idle,
        Procedural::TurnSlow,
        Procedural::TurnFast,
        Procedural::SpinSlow,
        Procedural::SpinFast,
        Procedural::ArmsRaise,
        Procedural::Wave,
        Procedural::WalkInPlace,
        Procedural::Twist,
        Procedural::Bow,
        Procedural::ArmsForward,
        Procedural::ArmDirections,
        Procedural::HandsOnHips,
        Procedural::Reach,
        Procedural::LookOverShoulder,
        Procedural::SideSteps,
        Procedural::HalfTurnLeft,
        Procedural::HalfTurnRight,
        Procedural::FittingSession,
    ];

    /// The command-line name (`idle`, `turn-slow`, `turn-fast`,
    /// `spin-slow`, `spin-fast`, `arms-raise`, `wave`, `walk-in-place`,
    /// `twist`, `bow`, `arms-forward`, `arm-directions`, `hands-on-hips`,
    /// `reach`, `look-over-shoulder`, `side-steps`, `half-turn-left`,
    /// `half-turn-right`, `fitting-session`).
    pub const fn name(self) -> &'static str {
        match self {
            Procedural::Idle => "idle",
            Procedural::TurnSlow => "turn-slow",
            Procedural::TurnFast => "turn-fast",
            Procedural::SpinSlow => "spin-slow",
            Procedural::SpinFast => "spin-fast",
            Procedural::ArmsRaise => "arms-raise",
            Procedural::Wave => "wave",
            Procedural::WalkInPlace => "walk-in-place",
            Procedural::Twist => "twist",
            Procedural::Bow => "bow",
            Procedural::ArmsForward => "arms-forward",
            Procedural::ArmDirections => "arm-directions",
            Procedural::HandsOnHips => "hands-on-hips",
            Procedural::Reach => "reach",
            Procedural::LookOverShoulder => "look-over-shoulder",
            Procedural::SideSteps => "side-steps",
            Procedural::HalfTurnLeft => "half-turn-left",
            Procedural::HalfTurnRight => "half-turn-right",
            Procedural::FittingSession => "fitting-session",
        }
    }

    /// Looks a motion up by name.
    pub fn from_name(s: &str) -> Option<Procedural> {
        Procedural::ALL.iter().copied().find(|m| m.name() == s)
    }

    /// Duration at speed 1, seconds (fitting-session: its parts' sum).
    fn base_duration(self) -> f32 {
        match self {
            Procedural::Idle => 4.0,
            Procedural::TurnSlow => 8.0,
            Procedural::TurnFast => 3.0,
            Procedural::SpinSlow => 9.0,
            Procedural::SpinFast => 5.4,
            Procedural::ArmsRaise => 4.0,
            Procedural::Wave => 4.0,
            Procedural::WalkInPlace => 4.4,
            Procedural::Twist => 4.0,
            Procedural::Bow => 3.5,
            Procedural::ArmsForward => 3.5,
            Procedural::ArmDirections => 6.5,
            Procedural::HandsOnHips => 4.0,
            Procedural::Reach => 4.5,
            Procedural::LookOverShoulder => 6.0,
            Procedural::SideSteps => 4.5,
            Procedural::HalfTurnLeft | Procedural::HalfTurnRight => 5.0,
            Procedural::FittingSession => 0.0,
        }
    }

    /// The parts of a fitting session and their speed factors (times the
    /// session's own), about 91 s at speed 1. The arm motions come first
    /// (a capture of only the first 25 s holds all of them, as the demo's
    /// T-shirt does); then turns, spins and steps; arm raises and side
    /// steps appear at two speeds (and turns as turn-slow / turn-fast), so
    /// a motion-aware query has the same pose at different speeds to
    /// choose between. Every motion a synthetic shopper of the demo or the
    /// evaluation performs is here.
    pub const SESSION: [(Procedural, f32); 20] = [
        (Procedural::Idle, 4.0 / 3.0),
        (Procedural::ArmsRaise, 1.0),
        (Procedural::ArmsForward, 1.0),
        (Procedural::ArmDirections, 1.0),
        (Procedural::HandsOnHips, 1.0),
        (Procedural::Reach, 1.0),
        (Procedural::TurnSlow, 1.0),
        (Procedural::Wave, 1.0),
        (Procedural::HalfTurnLeft, 1.0),
        (Procedural::SpinSlow, 1.0),
        (Procedural::LookOverShoulder, 1.0),
        (Procedural::Twist, 1.0),
        (Procedural::TurnFast, 1.0),
        (Procedural::SideSteps, 1.0),
        (Procedural::SpinFast, 1.0),
        (Procedural::HalfTurnRight, 1.6),
        (Procedural::ArmsRaise, 1.6),
        (Procedural::WalkInPlace, 1.0),
        (Procedural::SideSteps, 1.6),
        (Procedural::Bow, 1.0),
    ];
}

/// Where a motion segment comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum MotionSource {
    Procedural(Procedural),
    /// A BVH file, retargeted through a joint map (`None`: recognise the
    /// naming scheme).
    Bvh {
        path: PathBuf,
        map: Option<PathBuf>,
    },
}

/// One requested motion: a source and its speed and amplitude factors.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionSpec {
    pub source: MotionSource,
    /// Playback speed factor (0.2..=4; 1 = natural).
    pub speed: f32,
    /// Extent factor of the movement (0.2..=2; 1 = natural; spins: turns).
    pub amplitude: f32,
}

impl MotionSpec {
    /// A procedural motion at natural speed and amplitude.
    pub fn procedural(m: Procedural) -> MotionSpec {
        MotionSpec {
            source: MotionSource::Procedural(m),
            speed: 1.0,
            amplitude: 1.0,
        }
    }

    /// Parses `NAME[:speed=S][:amp=A]` or `FILE.bvh[:speed=S][:map=FILE]`.
    pub fn parse(s: &str) -> Result<MotionSpec, String> {
        let mut parts = s.split(':');
        let head = parts.next().unwrap_or("");
        let mut speed = 1.0f32;
        let mut amp = 1.0f32;
        let mut map = None;
        for p in parts {
            let (k, v) = p
                .split_once('=')
                .ok_or_else(|| format!("motion `{s}`: option `{p}` is not KEY=VALUE"))?;
            let num = || {
                v.parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("motion `{s}`: `{v}` is not a number"))
            };
            match k {
                "speed" => speed = num()?,
                "amp" | "amplitude" => amp = num()?,
                "map" => map = Some(PathBuf::from(v)),
                _ => {
                    return Err(format!(
                        "motion `{s}`: unknown option `{k}` (speed, amp, map)"
                    ));
                }
            }
        }
        let source = if head.to_ascii_lowercase().ends_with(".bvh") {
            MotionSource::Bvh {
                path: PathBuf::from(head),
                map,
            }
        } else if let Some(m) = Procedural::from_name(head) {
            if map.is_some() {
                return Err(format!("motion `{s}`: `map` applies to BVH files only"));
            }
            MotionSource::Procedural(m)
        } else {
            let names: Vec<&str> = Procedural::ALL.iter().map(|m| m.name()).collect();
            return Err(format!(
                "unknown motion `{head}`: expected a .bvh file or one of {}",
                names.join(", ")
            ));
        };
        let spec = MotionSpec {
            source,
            speed,
            amplitude: amp,
        };
        spec.validate().map_err(|e| e.msg)?;
        Ok(spec)
    }

    /// Checks the factors; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(0.2..=4.0).contains(&self.speed) {
            return Err(crate::util::param::ParamError::new(
                "speed",
                format!("speed = {} is outside 0.2..=4", self.speed),
            ));
        }
        if !(0.2..=2.0).contains(&self.amplitude) {
            return Err(crate::util::param::ParamError::new(
                "amplitude",
                format!("amplitude = {} is outside 0.2..=2", self.amplitude),
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Debug)]
enum SegKind {
    Proc {
        m: Procedural,
        speed: f32,
        amp: f32,
        phase: f32,
        var: f32,
    },
    Bvh(Box<Retargeted>),
}

#[derive(Clone, Debug)]
struct Segment {
    kind: SegKind,
    start: f64,
    duration: f64,
    clip: u32,
}

/// Fraction of a frame that [`Performance::frame_count`] forgives: BVH
/// frame times carry 6 or 7 digits, so `n` frames of them fall short of
/// `n` frames at the rate they stand for by about `n * 1e-6` frames.
pub const FRAME_ROUNDING: f64 = 1e-3;

/// A sequence of motion segments on one rig, sampled at any time.
#[derive(Clone, Debug)]
pub struct Performance {
    rig: Rig,
    segments: Vec<Segment>,
    duration: f64,
}

/// Trapezoidal angle profile with cosine ramps: total `turns` full turns in
/// `dur` seconds with ramps of `ramp` seconds; returns the angle at `t`.
fn spin_angle(t: f32, dur: f32, ramp: f32, total: f32) -> f32 {
    let v = total / (dur - ramp);
    let ramp_int = |x: f32| 0.5 * (x - ramp / PI * (PI * x / ramp).sin());
    let t = t.clamp(0.0, dur);
    if t < ramp {
        v * ramp_int(t)
    } else if t > dur - ramp {
        total - v * ramp_int(dur - t)
    } else {
        v * (ramp * 0.5 + (t - ramp))
    }
}

/// Ease-in/out envelope: 0 at both ends, 1 in the middle.
fn envelope(u: f32, edge: f32) -> f32 {
    smoother(u / edge) * smoother((1.0 - u) / edge)
}

fn proc_pose(m: Procedural, rig: &Rig, t: f32, dur: f32, amp: f32, phase: f32, var: f32) -> Pose {
    let mut p = Pose::neutral(rig);
    let u = (t / dur).clamp(0.0, 1.0);
    let d = |deg: f32| deg.to_radians();
    // Breathing and a slight sway in every motion, faded in and out.
    let env = envelope(u, 0.12);
    p.root[0] += 0.008 * env * (TAU * t / 3.3 + phase).sin();
    p.upper_arm[0][0] += d(2.0) * env * (TAU * t / 3.9 + phase).sin();
    p.upper_arm[1][0] += d(2.0) * env * (TAU * t / 4.3 + phase * 1.7).sin();
    match m {
        Procedural::Idle => {
            p.head_pitch = d(4.0) * env * (TAU * t / 5.0 + phase).sin();
            p.side = d(2.0) * env * (TAU * t / 4.1 + phase).sin();
        }
        Procedural::TurnSlow | Procedural::TurnFast => {
            // Left, right, back to the front.
            p.yaw = d(70.0 * var) * amp * (TAU * smoother(u)).sin();
        }
        Procedural::SpinSlow | Procedural::SpinFast => {
            let turns = (if m == Procedural::SpinSlow { 2.0 } else { 4.0 } * amp)
                .round()
                .max(1.0);
            let ramp = 0.9f32.min(dur * 0.3);
            p.yaw = spin_angle(t, dur, ramp, TAU * turns);
            let out = envelope(u, 0.15);
            let a = if m == Procedural::SpinFast {
                35.0
            } else {
                22.0
            };
            for s in 0..2 {
                p.upper_arm[s][0] += d(a) * out;
                p.forearm[s][0] += d(a + 8.0) * out;
            }
        }
        Procedural::ArmsRaise => {
            let e = smoother(u / 0.4) * smoother((1.0 - u) / 0.4);
            for s in 0..2 {
                p.upper_arm[s][0] += d(150.0 * var) * amp.min(1.2) * e;
                p.forearm[s][0] += d(155.0 * var) * amp.min(1.2) * e;
            }
        }
        Procedural::Wave => {
            let e = smoother(u / 0.2) * smoother((1.0 - u) / 0.2);
            // The right arm waves.
            p.upper_arm[1][0] += d(70.0) * e;
            p.forearm[1][0] += d(140.0) * e + d(25.0 * amp) * e * e * (TAU * 2.0 * t + phase).sin();
            p.head_pitch = d(-3.0) * e;
        }
        Procedural::WalkInPlace => {
            let e = envelope(u, 0.12);
            let w = TAU * t / (1.1 / var) + 0.0;
            for s in 0..2 {
                let ph = (w + PI * s as f32).sin();
                let lift = ph.max(0.0);
                p.leg[s][0] = d(38.0) * amp * lift * e;
                p.leg[s][2] = d(70.0) * amp * lift * e;
                p.upper_arm[s][1] += -d(18.0) * amp * ph * e;
                p.forearm[s][1] += -d(18.0) * amp * ph * e + d(15.0) * e;
            }
            p.root[1] += 0.01 * e * (2.0 * w).cos();
        }
        Procedural::Twist => {
            let e = envelope(u, 0.12);
            p.twist = d(45.0 * var) * amp * e * (TAU * 2.0 * u).sin();
            p.yaw = d(10.0) * amp * e * (TAU * 2.0 * u).sin();
            for s in 0..2 {
                p.upper_arm[s][0] += d(25.0) * e;
                p.forearm[s][1] += d(60.0) * e;
            }
        }
        Procedural::Bow => {
            let e = (PI * smoother(u)).sin().powi(2);
            p.bow = d(45.0 * var) * amp * e;
            p.head_pitch = d(15.0) * e;
            p.root[2] += 0.05 * e;
            for s in 0..2 {
                // Arms hang: compensate the chest's tilt.
                p.upper_arm[s][1] -= p.bow * 0.85;
                p.forearm[s][1] -= p.bow * 0.85;
            }
        }
        Procedural::ArmsForward => {
            let e = smoother(u / 0.4) * smoother((1.0 - u) / 0.4);
            let fwd = [0.08, 0.0, 1.0];
            for s in 0..2 {
                set_arm(&mut p, s, slerp(NEUTRAL_ARM, fwd, e * amp.min(1.0)));
            }
        }
        Procedural::ArmDirections => {
            let d = along_keys(&ARM_KEYS, u);
            let d = slerp(NEUTRAL_ARM, d, amp.min(1.0));
            for s in 0..2 {
                set_arm(&mut p, s, d);
            }
        }
        Procedural::HandsOnHips => {
            let e = smoother(u / 0.25) * smoother((1.0 - u) / 0.25);
            for s in 0..2 {
                let n = (p.upper_arm[s], p.forearm[s]);
                p.upper_arm[s] = [
                    n.0[0] + (d(40.0) - n.0[0]) * e,
                    n.0[1] + (d(-12.0) - n.0[1]) * e,
                ];
                p.forearm[s] = [
                    n.1[0] + (d(-50.0) - n.1[0]) * e,
                    n.1[1] + (d(-5.0) - n.1[1]) * e,
                ];
            }
            p.yaw = d(18.0 * var) * amp * e * (TAU * u).sin();
            p.side = d(-3.0) * e * (TAU * u).sin();
        }
        Procedural::Reach => {
            // The right arm forward and up, then the left across the body.
            let e1 = bump(u / 0.5);
            let e2 = bump((u - 0.5) / 0.5);
            let up = [0.1, 0.6, 0.8];
            set_arm(&mut p, 1, slerp(NEUTRAL_ARM, up, e1 * amp.min(1.0)));
            let across = [-0.45, 0.1, 0.9];
            set_arm(&mut p, 0, slerp(NEUTRAL_ARM, across, e2 * amp.min(1.0)));
            p.bow = d(6.0) * e1;
            p.twist = d(-18.0 * var) * amp * e2;
            p.side = d(4.0) * e1;
        }
        Procedural::LookOverShoulder => {
            let e1 = bump(u / 0.5);
            let e2 = bump((u - 0.5) / 0.5);
            p.yaw = d(120.0 * var) * amp * (e1 - e2);
            p.twist = d(-35.0) * amp.min(1.0) * (e1 - e2);
            p.head_pitch = d(5.0) * (e1 + e2);
            for s in 0..2 {
                p.upper_arm[s][0] += d(8.0) * (e1 + e2);
            }
        }
        Procedural::SideSteps => {
            // Steps 0 and 1 to the subject's left (-x when facing the
            // sensor), 2 and 3 back; the leading leg opens, the trailing
            // leg follows.
            let n = ((u * 4.0).floor() as usize).min(3);
            let tau = u * 4.0 - n as f32;
            let dir = if n < 2 { -1.0 } else { 1.0 };
            let step = 0.2 * var * amp.min(1.2);
            let done = [0.0, -1.0, -2.0, -1.0][n];
            p.root[0] += step * (done + dir * smoother((tau - 0.2) / 0.6));
            let (lead, trail) = if dir < 0.0 { (0, 1) } else { (1, 0) };
            let open = |a: f32, b: f32| {
                let x = ((tau - a) / (b - a)).clamp(0.0, 1.0);
                (PI * x).sin()
            };
            p.leg[lead][1] += 0.22 * amp.min(1.2) * open(0.0, 0.6);
            p.leg[lead][0] += 0.12 * open(0.0, 0.6);
            p.leg[lead][2] += 0.25 * open(0.0, 0.6);
            p.leg[trail][1] += 0.18 * amp.min(1.2) * open(0.4, 1.0);
            p.leg[trail][0] += 0.10 * open(0.4, 1.0);
            p.leg[trail][2] += 0.22 * open(0.4, 1.0);
        }
        Procedural::HalfTurnLeft | Procedural::HalfTurnRight => {
            let sign = if m == Procedural::HalfTurnLeft {
                1.0
            } else {
                -1.0
            };
            let e = smoother(u / 0.4) * smoother((1.0 - u) / 0.4);
            p.yaw = sign * d(180.0 * var) * amp * e;
            for s in 0..2 {
                p.upper_arm[s][0] += d(8.0) * e;
            }
        }
        Procedural::FittingSession => {}
    }
    p
}

/// The neutral upper-arm direction (outward, up, forward), as
/// [`Pose::neutral`] holds it (12 degrees out).
const NEUTRAL_ARM: Vec3 = [0.2079, -0.9781, 0.0];

/// The directions of [`Procedural::ArmDirections`] (outward, up, forward),
/// visited at equal intervals.
const ARM_KEYS: [Vec3; 9] = [
    NEUTRAL_ARM,
    [0.1, 0.0, 1.0],
    [0.1, 0.7, 0.7],
    [0.15, 1.0, 0.1],
    [0.7, 0.7, 0.0],
    [1.0, 0.0, 0.05],
    [0.6, -0.5, 0.6],
    [0.15, -0.8, -0.55],
    NEUTRAL_ARM,
];

/// 0 at both ends of `x` in 0..=1 (and outside), 1 over its middle third.
fn bump(x: f32) -> f32 {
    if !(0.0..=1.0).contains(&x) {
        return 0.0;
    }
    smoother(x / 0.35) * smoother((1.0 - x) / 0.35)
}

/// The unit direction between `a` and `b` at `t` (normalised linear
/// interpolation: the keys are less than 120 degrees apart).
fn slerp(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    norm_or(lerp(norm_or(a, a), norm_or(b, b), t), a)
}

/// The direction at `u` (0..=1) of a path through `keys` at equal
/// intervals, each key held for the last 30 % of its interval.
fn along_keys(keys: &[Vec3], u: f32) -> Vec3 {
    let n = keys.len() - 1;
    let x = u.clamp(0.0, 1.0) * n as f32;
    let i = (x.floor() as usize).min(n - 1);
    slerp(keys[i], keys[i + 1], smoother((x - i as f32) / 0.7))
}

/// Upper-arm and forearm angles of arm `side` (0 left) pointing along `d`
/// (outward, up, forward) with the elbow slightly bent forward and up.
/// Near the neutral direction the arm blends into the pose's own angles,
/// so a motion that starts and ends at [`NEUTRAL_ARM`] starts and ends in
/// the neutral pose.
fn set_arm(p: &mut Pose, side: usize, d: Vec3) {
    let angles = |d: Vec3| {
        let d = norm_or(d, NEUTRAL_ARM);
        [d[0].clamp(-1.0, 1.0).asin(), d[2].atan2(-d[1])]
    };
    let d = norm_or(d, NEUTRAL_ARM);
    let off = dot(d, NEUTRAL_ARM).clamp(-1.0, 1.0).acos();
    let w = smoother(off / 25f32.to_radians());
    let mix = |a: [f32; 2], b: [f32; 2]| [a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w];
    p.upper_arm[side] = mix(p.upper_arm[side], angles(d));
    p.forearm[side] = mix(p.forearm[side], angles(add(d, [0.0, 0.15, 0.2])));
}

impl Performance {
    /// Builds the segments of `specs` on `rig`; `seed` varies timing, phases
    /// and extents slightly (per segment). BVH files are read here and
    /// played in place ([`Travel::InPlace`]).
    pub fn new(specs: &[MotionSpec], rig: &Rig, seed: u64) -> Result<Performance, StudioError> {
        Performance::with_travel(specs, rig, seed, Travel::InPlace)
    }

    /// [`Performance::new`] with BVH root travel handled as `travel` says.
    pub fn with_travel(
        specs: &[MotionSpec],
        rig: &Rig,
        seed: u64,
        travel: Travel,
    ) -> Result<Performance, StudioError> {
        if specs.is_empty() {
            return Err(StudioError::Invalid("no motion given".into()));
        }
        let mut segs: Vec<Segment> = Vec::new();
        let mut t = 0.0f64;
        let mut idx = 0u64;
        let push_proc = |segs: &mut Vec<Segment>,
                         t: &mut f64,
                         m: Procedural,
                         speed: f32,
                         amp: f32,
                         idx: &mut u64| {
            let mut r = Rng::new(seed, 0x4D07, *idx);
            *idx += 1;
            let var = r.range(0.9, 1.1);
            let phase = r.range(0.0, TAU);
            let dur = f64::from(m.base_duration() / speed * r.range(0.95, 1.05));
            segs.push(Segment {
                kind: SegKind::Proc {
                    m,
                    speed,
                    amp,
                    phase,
                    var,
                },
                start: *t,
                duration: dur,
                clip: 0,
            });
            *t += dur;
        };
        for spec in specs {
            spec.validate().map_err(StudioError::Param)?;
            match &spec.source {
                MotionSource::Procedural(Procedural::FittingSession) => {
                    for (m, k) in Procedural::SESSION {
                        push_proc(
                            &mut segs,
                            &mut t,
                            m,
                            spec.speed * k,
                            spec.amplitude,
                            &mut idx,
                        );
                    }
                }
                MotionSource::Procedural(m) => {
                    push_proc(&mut segs, &mut t, *m, spec.speed, spec.amplitude, &mut idx);
                }
                MotionSource::Bvh { path, map } => {
                    let bvh = super::bvh::Bvh::read(path)?;
                    let jm = match map {
                        Some(p) => JointMap::read(p)?,
                        None => JointMap::detect(&bvh)
                            .ok_or_else(|| StudioError::UnknownSkeleton { path: path.clone() })?,
                    };
                    let opts = RetargetOptions {
                        speed: spec.speed,
                        travel,
                    };
                    let rt = Retargeted::new(&bvh, &jm, &opts, rig).map_err(|e| {
                        StudioError::Retarget {
                            path: path.clone(),
                            msg: e,
                        }
                    })?;
                    let dur = rt.duration();
                    segs.push(Segment {
                        kind: SegKind::Bvh(Box::new(rt)),
                        start: t,
                        duration: dur,
                        clip: 0,
                    });
                    t += dur;
                }
            }
        }
        let mut perf = Performance {
            rig: *rig,
            segments: segs,
            duration: t,
        };
        // Clip ids: a new clip wherever a segment does not continue the last.
        let mut clip = 0u32;
        for i in 1..perf.segments.len() {
            let end = perf.segment_joints(i - 1, perf.segments[i - 1].duration);
            let start = perf.segment_joints(i, 0.0);
            let jump = end
                .iter()
                .zip(&start)
                .map(|(a, b)| dist(*a, *b))
                .fold(0.0f32, f32::max);
            if jump > 0.02 {
                clip += 1;
            }
            perf.segments[i].clip = clip;
        }
        Ok(perf)
    }

    /// Total duration, seconds.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Number of frames at `fps` covering the whole performance: the
    /// fewest whose span (`frames / fps`) reaches its duration, i.e.
    /// `ceil(duration * fps)`, less [`FRAME_ROUNDING`] of a frame first so
    /// that a duration written rounded (BVH `Frame Time: 0.0333333` for
    /// 1/30 s) does not gain a frame. A BVH clip of `n` frames resampled at
    /// its own rate gives `n` frames; at another rate, its whole duration
    /// (`n * frame_time`), the last sample holding the last frame.
    pub fn frame_count(&self, fps: f64) -> usize {
        ((self.duration * fps - FRAME_ROUNDING).ceil().max(1.0)) as usize
    }

    /// The rig the performance is computed on.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Number of distinct clips in one pass.
    pub fn clip_count(&self) -> u32 {
        self.segments.last().map_or(0, |s| s.clip + 1)
    }

    fn segment_joints(&self, i: usize, t: f64) -> [Vec3; JOINT_COUNT] {
        let s = &self.segments[i];
        match &s.kind {
            SegKind::Proc {
                m, amp, phase, var, ..
            } => proc_pose(
                *m,
                &self.rig,
                t as f32,
                s.duration as f32,
                *amp,
                *phase,
                *var,
            )
            .joints(&self.rig),
            SegKind::Bvh(rt) => rt.joints_at(t, &self.rig),
        }
    }

    /// Joints and clip id at time `t` seconds. Past the end the performance
    /// repeats, each repetition with new clip ids.
    pub fn sample(&self, t: f64) -> ([Vec3; JOINT_COUNT], u32) {
        let t = t.max(0.0);
        let rep = (t / self.duration).floor();
        let local = t - rep * self.duration;
        let i = self
            .segments
            .partition_point(|s| s.start <= local)
            .saturating_sub(1)
            .min(self.segments.len() - 1);
        let s = &self.segments[i];
        let j = self.segment_joints(i, (local - s.start).min(s.duration));
        (j, s.clip + rep as u32 * self.clip_count())
    }

    /// Index (into [`Performance::segment_names`]) of the segment playing
    /// at time `t` seconds; past the end the performance repeats.
    pub fn segment_at(&self, t: f64) -> usize {
        let t = t.max(0.0);
        let local = t - (t / self.duration).floor() * self.duration;
        self.segments
            .partition_point(|s| s.start <= local)
            .saturating_sub(1)
            .min(self.segments.len().saturating_sub(1))
    }

    /// The names of the segments, in order (for summaries).
    pub fn segment_names(&self) -> Vec<String> {
        self.segments
            .iter()
            .map(|s| match &s.kind {
                SegKind::Proc { m, speed, .. } => format!("{}@{speed}", m.name()),
                SegKind::Bvh(rt) => rt.name.clone(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
