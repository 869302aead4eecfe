//! The skeleton a Kinect v1 (SDK 1.8) would report for a studio body: the
//! mapping "anatomical joints -> sensor joints" applied wherever the studio
//! hands a skeleton out (`skeleton.csv` of captures and shoppers,
//! `truth_skeleton.csv`), and the measurements that justify it.
//!
//! The studio's bodies are driven by anatomical joints ([`super::motion`]
//! and [`super::retarget`] produce them, [`super::body`] builds the mesh
//! on them); the mesh never sees this module. The SDK's skeleton is not
//! anatomical: measured on the 48 PRECOG 2016 recordings
//! (`../shared/data/kinect/precog16`, per-recording medians, then the
//! median over recordings) its thighs are 0.49 m and its upper arms
//! 0.25 m where an anatomical 1.72 m body has 0.41 m and 0.30 m, its
//! Spine joint sits 8 cm above HipCenter and 5 cm behind it, its shoulders
//! 11 cm below ShoulderCenter. [`report`] rebuilds the skeleton with those
//! proportions: torso joints as offsets in the body's own frames, limbs
//! along the anatomical bone directions with the sensor's bone lengths,
//! all as fractions of the body's height (lateral ones also times its
//! width), so tall and short bodies scale. The numbers are the real
//! medians in metres divided by [`REFERENCE_HEIGHT_M`]: the recordings'
//! subjects are of unknown height, and 1.72 m makes the reported standing
//! skeleton span 1.56 m from Head to Foot, as the recordings do (median
//! 1.57 m). ShoulderCenter is kept level with the anatomical one (the
//! base of the neck); HipCenter then sits 4.6 cm above the anatomical hip
//! centre, as the recordings' HipCenter-to-ShoulderCenter height demands.
//!
//! The SDK's habits, reproduced:
//! - it assumes the person faces the sensor: when the torso is turned more
//!   than [`SWAP_TURN_DEG`] away, left and right are swapped (the joint
//!   reported as ShoulderLeft is the anatomical right shoulder) and the
//!   forward offsets point at the sensor, so the skeleton of a back
//!   looks like the skeleton of a front;
//! - joints it cannot see are INFERRED: a limb joint (elbow, wrist, hand,
//!   knee, ankle, foot) whose line of sight passes through the torso, the
//!   head or another limb, and the far shoulder and hip once the torso is
//!   turned more than [`FAR_SIDE_TURN_DEG`] (they are behind the chest);
//! - inferred joints jitter more: [`super::noise`] scales their jitter.
//!
//! [`measure`] computes the table of proportions for any track (real
//! recordings or the studio's), used by `fitmirror synth proportions` and
//! by the tests; `docs/studio-skeletons.md` has the table. Allocates
//! nothing in [`report`].

use super::body::{FOREARM_R, SHANK_R, THIGH_R, UPPER_ARM_R};
use super::body::{Frame, Rig, body_frames, torso_section};
use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, JointState, Skeleton, Vec3};

/// Height assumed for the recordings' subjects when their metres are
/// turned into fractions of height (see the module documentation).
pub const REFERENCE_HEIGHT_M: f32 = 1.72;

/// Turn of the torso away from the sensor past which the SDK swaps left
/// and right, degrees.
pub const SWAP_TURN_DEG: f32 = 90.0;

/// Turn of the torso past which the far shoulder and hip are INFERRED,
/// degrees.
pub const FAR_SIDE_TURN_DEG: f32 = 60.0;

/// The sensor's proportions, metres at [`REFERENCE_HEIGHT_M`] (PRECOG 2016
/// medians; divided by it at use). Offsets are (lateral, up, forward) in
/// the body's frame, forward = where the subject faces.
mod real {
    /// HipCenter -> HipLeft: half the hip width 0.145, 0.072 down, 0.011
    /// nearer the sensor (HipCenter-Hip 0.104).
    pub const HIP: [f32; 3] = [0.0725, -0.072, 0.011];
    /// HipCenter -> Spine: 0.063 up, 0.049 behind (bone 0.081).
    pub const SPINE: [f32; 2] = [0.063, -0.049];
    /// Spine -> ShoulderCenter: ShoulderCenter is 0.418 above and 0.056
    /// behind HipCenter (bone 0.359).
    pub const SHOULDER_CENTER: [f32; 2] = [0.418 - 0.063, -(0.056 - 0.049)];
    /// ShoulderCenter -> Head: 0.174 up, 0.022 nearer (bone 0.184; the
    /// bone's median is longer than the offsets' because the head moves).
    pub const HEAD: [f32; 2] = [0.177, 0.024];
    /// ShoulderCenter -> ShoulderLeft: half the shoulder width 0.332,
    /// 0.109 down (bone 0.197).
    pub const SHOULDER: [f32; 2] = [0.166, -0.109];
    pub const UPPER_ARM: f32 = 0.247;
    pub const FOREARM: f32 = 0.233;
    pub const HAND: f32 = 0.081;
    pub const THIGH: f32 = 0.487;
    pub const SHANK: f32 = 0.374;
    /// Ankle -> Foot: 0.062 down, 0.055 nearer (bone 0.088), in the pelvis
    /// frame as the studio's feet are.
    pub const FOOT: [f32; 2] = [-0.066, 0.059];
}

/// A limb chain: root joint, its three descendants.
type Chain = [Joint; 4];

const ARMS: [Chain; 2] = [
    [
        Joint::ShoulderLeft,
        Joint::ElbowLeft,
        Joint::WristLeft,
        Joint::HandLeft,
    ],
    [
        Joint::ShoulderRight,
        Joint::ElbowRight,
        Joint::WristRight,
        Joint::HandRight,
    ],
];
const LEGS: [Chain; 2] = [
    [
        Joint::HipLeft,
        Joint::KneeLeft,
        Joint::AnkleLeft,
        Joint::FootLeft,
    ],
    [
        Joint::HipRight,
        Joint::KneeRight,
        Joint::AnkleRight,
        Joint::FootRight,
    ],
];

/// The joint the SDK reports under `j`'s name when it has swapped sides.
pub const fn mirrored(j: Joint) -> Joint {
    use Joint::*;
    match j {
        ShoulderLeft => ShoulderRight,
        ElbowLeft => ElbowRight,
        WristLeft => WristRight,
        HandLeft => HandRight,
        ShoulderRight => ShoulderLeft,
        ElbowRight => ElbowLeft,
        WristRight => WristLeft,
        HandRight => HandLeft,
        HipLeft => HipRight,
        KneeLeft => KneeRight,
        AnkleLeft => AnkleRight,
        FootLeft => FootRight,
        HipRight => HipLeft,
        KneeRight => KneeLeft,
        AnkleRight => AnkleLeft,
        FootRight => FootLeft,
        other => other,
    }
}

/// How far the torso of anatomical joints `j` is turned away from the
/// sensor (at the origin), degrees: 0 facing it, 180 showing the back.
/// The torso's facing is the mean of the pelvis's and the chest's,
/// projected on the floor.
pub fn turn_away_deg(j: &[Vec3; JOINT_COUNT]) -> f32 {
    let (pelvis, chest) = body_frames(j);
    let f = add(pelvis.fwd, chest.fwd);
    let f = norm_or([f[0], 0.0, f[2]], [0.0, 0.0, -1.0]);
    let hc = j[Joint::HipCenter.index()];
    let to_sensor = norm_or([-hc[0], 0.0, -hc[2]], [0.0, 0.0, -1.0]);
    dot(f, to_sensor).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The frame `f` as the SDK sees it when it has swapped sides: turned
/// half round about its up axis (left and forward reversed).
fn apparent(f: Frame, swapped: bool) -> Frame {
    if swapped {
        Frame {
            lat: scale(f.lat, -1.0),
            fwd: scale(f.fwd, -1.0),
            ..f
        }
    } else {
        f
    }
}

/// The skeleton the SDK reports at `t_ms` for a body of rig `rig` whose
/// anatomical joints are `j` (positions and states; see the module
/// documentation).
pub fn report(t_ms: f64, j: &[Vec3; JOINT_COUNT], rig: &Rig) -> Skeleton {
    let h = rig.height / REFERENCE_HEIGHT_M;
    let w = rig.width;
    let g = |k: Joint| j[k.index()];
    let turn = turn_away_deg(j);
    let swapped = turn > SWAP_TURN_DEG;
    let (pelvis, chest) = body_frames(j);
    let along = |a: Joint, b: Joint, lat: Vec3| {
        apparent(Frame::from_lat_up(g(a), lat, sub(g(b), g(a))), swapped)
    };
    let spine1 = along(Joint::HipCenter, Joint::Spine, pelvis.lat);
    let spine2 = along(Joint::Spine, Joint::ShoulderCenter, chest.lat);
    let neck = along(Joint::ShoulderCenter, Joint::Head, chest.lat);
    let (pelvis, chest) = (apparent(pelvis, swapped), apparent(chest, swapped));
    let mut s = Skeleton {
        t_ms,
        joints: [[0.0; 3]; JOINT_COUNT],
        states: [JointState::Tracked; JOINT_COUNT],
    };
    let put = |s: &mut Skeleton, k: Joint, v: Vec3| s.joints[k.index()] = v;
    // HipCenter: raised so that ShoulderCenter ends level with the
    // anatomical one.
    let hc_up = rig.spine1 + rig.spine2 - real::SHOULDER_CENTER[0] * h - real::SPINE[0] * h;
    let hc = madd(g(Joint::HipCenter), pelvis.up, hc_up);
    put(&mut s, Joint::HipCenter, hc);
    let sp = add(
        hc,
        local(&spine1, 0.0, real::SPINE[0] * h, real::SPINE[1] * h),
    );
    put(&mut s, Joint::Spine, sp);
    let sc = add(
        sp,
        local(
            &spine2,
            0.0,
            real::SHOULDER_CENTER[0] * h,
            real::SHOULDER_CENTER[1] * h,
        ),
    );
    put(&mut s, Joint::ShoulderCenter, sc);
    put(
        &mut s,
        Joint::Head,
        add(sc, local(&neck, 0.0, real::HEAD[0] * h, real::HEAD[1] * h)),
    );
    let arm_len = [real::UPPER_ARM * h, real::FOREARM * h, real::HAND * h];
    let leg_len = [real::THIGH * h, real::SHANK * h];
    for (side, sign) in [(0usize, 1.0f32), (1, -1.0)] {
        // The sensor's side `side` is drawn from the anatomical chain of the
        // same name, or of the other side when swapped.
        let src = if swapped { 1 - side } else { side };
        let (arm, leg) = (ARMS[src], LEGS[src]);
        let out = (ARMS[side], LEGS[side]);
        let sh = add(
            sc,
            local(
                &chest,
                sign * real::SHOULDER[0] * h * w,
                real::SHOULDER[1] * h,
                0.0,
            ),
        );
        put(&mut s, out.0[0], sh);
        let mut p = sh;
        for k in 1..4 {
            let d = norm_or(sub(g(arm[k]), g(arm[k - 1])), [0.0, -1.0, 0.0]);
            p = madd(p, d, arm_len[k - 1]);
            put(&mut s, out.0[k], p);
        }
        let hip = add(
            hc,
            local(
                &pelvis,
                sign * real::HIP[0] * h * w,
                real::HIP[1] * h,
                real::HIP[2] * h,
            ),
        );
        put(&mut s, out.1[0], hip);
        let mut p = hip;
        for k in 1..3 {
            let d = norm_or(sub(g(leg[k]), g(leg[k - 1])), [0.0, -1.0, 0.0]);
            p = madd(p, d, leg_len[k - 1]);
            put(&mut s, out.1[k], p);
        }
        put(
            &mut s,
            out.1[3],
            add(p, local(&pelvis, 0.0, real::FOOT[0] * h, real::FOOT[1] * h)),
        );
    }
    hidden_states(j, rig, turn, swapped, &mut s.states);
    s.sanitize();
    s
}

/// A vector of local (lat, up, fwd) coordinates in frame `f`.
fn local(f: &Frame, l: f32, u: f32, fw: f32) -> Vec3 {
    madd(madd(scale(f.lat, l), f.up, u), f.fwd, fw)
}

/// Number of torso cross-sections the line-of-sight test uses.
const SECTIONS: usize = 11;
/// Line-of-sight samples: step and count (0.8 m in front of the joint),
/// and the gap left in front of the joint itself.
const SIGHT_STEP_M: f32 = 0.02;
const SIGHT_STEPS: usize = 40;
const SIGHT_GAP_M: f32 = 0.05;
/// How close to a body part a joint counts as resting on it, metres.
const TOUCH_M: f32 = 0.03;

/// Marks the joints the sensor cannot see as INFERRED (sensor names).
fn hidden_states(
    j: &[Vec3; JOINT_COUNT],
    rig: &Rig,
    turn: f32,
    swapped: bool,
    states: &mut [JointState; JOINT_COUNT],
) {
    let g = |k: Joint| j[k.index()];
    let k = rig.height / 1.70;
    let mut sections = [(
        Frame {
            o: [0.0; 3],
            lat: [0.0; 3],
            up: [0.0; 3],
            fwd: [0.0; 3],
        },
        0.0f32,
        0.0f32,
    ); SECTIONS];
    for (i, sec) in sections.iter_mut().enumerate() {
        *sec = torso_section(j, rig, i as f32 / (SECTIONS - 1) as f32, 0.0);
    }
    let in_torso = |p: Vec3| {
        let mut best = (f32::INFINITY, 0usize);
        for (i, (f, _, _)) in sections.iter().enumerate() {
            let u = dot(sub(p, f.o), f.up).abs();
            if u < best.0 {
                best = (u, i);
            }
        }
        let (f, hw, hd) = sections[best.1];
        let d = sub(p, f.o);
        let u = dot(d, f.up);
        if (best.1 == 0 && u < 0.0) || (best.1 == SECTIONS - 1 && u > 0.0) {
            return false;
        }
        let (l, fw) = (dot(d, f.lat) / hw, dot(d, f.fwd) / hd);
        l * l + fw * fw <= 1.0
    };
    let w = rig.width;
    let capsules: [(Joint, Joint, f32); 8] = [
        (Joint::ShoulderLeft, Joint::ElbowLeft, UPPER_ARM_R.0),
        (Joint::ElbowLeft, Joint::WristLeft, FOREARM_R.0),
        (Joint::ShoulderRight, Joint::ElbowRight, UPPER_ARM_R.0),
        (Joint::ElbowRight, Joint::WristRight, FOREARM_R.0),
        (Joint::HipLeft, Joint::KneeLeft, THIGH_R.0),
        (Joint::KneeLeft, Joint::AnkleLeft, SHANK_R.0),
        (Joint::HipRight, Joint::KneeRight, THIGH_R.0),
        (Joint::KneeRight, Joint::AnkleRight, SHANK_R.0),
    ];
    let head = madd(g(Joint::Head), body_frames(j).1.up, 0.02 * k);
    let head_r = 0.1 * k;
    // A capsule never hides the joints of its own limb beyond its root.
    let same_limb = |a: Joint, x: Joint| {
        let chain = ARMS
            .iter()
            .chain(LEGS.iter())
            .find(|c| c.contains(&a))
            .copied();
        chain.is_some_and(|c| c.contains(&x))
    };
    // An occluder that holds the joint itself (inflated by
    // `TOUCH_M`) does not hide it: the joint rests on that part of the
    // body (hands on the hips) and the sensor sees it there.
    let hidden = |x: Joint| {
        let p = g(x);
        let d = norm_or(scale(p, -1.0), [0.0, 0.0, -1.0]);
        let on_torso = in_torso(p);
        let on_head = dist(p, head) < head_r + TOUCH_M;
        let mut on_limb = [false; 8];
        for (o, &(a, b, r)) in on_limb.iter_mut().zip(&capsules) {
            *o = same_limb(a, x) || seg_dist(p, g(a), g(b)) < r * k * w + TOUCH_M;
        }
        (0..SIGHT_STEPS).any(|i| {
            let q = madd(p, d, SIGHT_GAP_M + i as f32 * SIGHT_STEP_M);
            (!on_torso && in_torso(q))
                || (!on_head && dist(q, head) < head_r)
                || capsules
                    .iter()
                    .zip(&on_limb)
                    .any(|(&(a, b, r), &on)| !on && seg_dist(q, g(a), g(b)) < r * k * w)
        })
    };
    for chain in ARMS.iter().chain(LEGS.iter()) {
        for &x in &chain[1..] {
            if hidden(x) {
                let name = if swapped { mirrored(x) } else { x };
                states[name.index()] = JointState::Inferred;
            }
        }
    }
    if turn > FAR_SIDE_TURN_DEG && turn < 180.0 - FAR_SIDE_TURN_DEG {
        // The far side: the side whose lateral axis points away from the
        // sensor.
        let (pelvis, _) = body_frames(j);
        let hc = g(Joint::HipCenter);
        let to_sensor = norm_or(scale(hc, -1.0), [0.0, 0.0, -1.0]);
        let left_far = dot(pelvis.lat, to_sensor) < 0.0;
        let (sh, hip) = if left_far {
            (Joint::ShoulderLeft, Joint::HipLeft)
        } else {
            (Joint::ShoulderRight, Joint::HipRight)
        };
        for x in [sh, hip] {
            let name = if swapped { mirrored(x) } else { x };
            states[name.index()] = JointState::Inferred;
        }
    }
}

/// Distance from `p` to the segment `a`-`b`.
fn seg_dist(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = sub(b, a);
    let t = (dot(sub(p, a), ab) / dot(ab, ab).max(1e-12)).clamp(0.0, 1.0);
    dist(p, madd(a, ab, t))
}

/// The proportions [`measure`] reports, in table order: (name, what),
/// metres. Offsets are in sensor space (y up, z away from the sensor) and
/// assume a subject facing the sensor.
pub const MEASURES: [(&str, &str); 23] = [
    ("HipCenter-Spine", "bone"),
    ("Spine-ShoulderCenter", "bone"),
    ("ShoulderCenter-Head", "bone"),
    ("ShoulderCenter-Shoulder", "bone, both sides"),
    ("upper arm (Shoulder-Elbow)", "bone, both sides"),
    ("forearm (Elbow-Wrist)", "bone, both sides"),
    ("Wrist-Hand", "bone, both sides"),
    ("HipCenter-Hip", "bone, both sides"),
    ("thigh (Hip-Knee)", "bone, both sides"),
    ("shank (Knee-Ankle)", "bone, both sides"),
    ("Ankle-Foot", "bone, both sides"),
    ("mean of hips, y", "relative to HipCenter"),
    ("mean of hips, z", "relative to HipCenter"),
    ("Spine, y", "relative to HipCenter"),
    ("Spine, z", "relative to HipCenter"),
    ("ShoulderCenter, y", "relative to HipCenter"),
    ("ShoulderCenter, z", "relative to HipCenter"),
    ("mean of shoulders, y", "relative to ShoulderCenter"),
    ("Head, y", "relative to ShoulderCenter"),
    ("Head, z", "relative to ShoulderCenter"),
    ("hip width (HipLeft-HipRight)", "distance"),
    ("shoulder width", "distance"),
    ("Head-Foot span", "Head above the lower Foot, y"),
];

/// Number of entries of [`MEASURES`].
pub const MEASURE_COUNT: usize = MEASURES.len();

fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return f32::NAN;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The per-recording medians of [`MEASURES`] over the frames of `track`
/// (a measure uses the frames where its joints are usable; NaN when there
/// is none).
pub fn measure(track: &[Skeleton]) -> [f32; MEASURE_COUNT] {
    use Joint::*;
    let mut samples: Vec<Vec<f32>> = vec![Vec::new(); MEASURE_COUNT];
    let bones: [&[(Joint, Joint)]; 11] = [
        &[(HipCenter, Spine)],
        &[(Spine, ShoulderCenter)],
        &[(ShoulderCenter, Head)],
        &[
            (ShoulderCenter, ShoulderLeft),
            (ShoulderCenter, ShoulderRight),
        ],
        &[(ShoulderLeft, ElbowLeft), (ShoulderRight, ElbowRight)],
        &[(ElbowLeft, WristLeft), (ElbowRight, WristRight)],
        &[(WristLeft, HandLeft), (WristRight, HandRight)],
        &[(HipCenter, HipLeft), (HipCenter, HipRight)],
        &[(HipLeft, KneeLeft), (HipRight, KneeRight)],
        &[(KneeLeft, AnkleLeft), (KneeRight, AnkleRight)],
        &[(AnkleLeft, FootLeft), (AnkleRight, FootRight)],
    ];
    for s in track {
        let ok = |js: &[Joint]| js.iter().all(|&x| s.state(x).is_usable());
        let p = |x: Joint| s.joint(x);
        for (m, pairs) in bones.iter().enumerate() {
            for &(a, b) in pairs.iter() {
                if ok(&[a, b]) {
                    samples[m].push(dist(p(a), p(b)));
                }
            }
        }
        let hc = p(HipCenter);
        let sc = p(ShoulderCenter);
        if ok(&[HipCenter, HipLeft, HipRight]) {
            let hips = lerp(p(HipLeft), p(HipRight), 0.5);
            samples[11].push(hips[1] - hc[1]);
            samples[12].push(hips[2] - hc[2]);
            samples[20].push(dist(p(HipLeft), p(HipRight)));
        }
        if ok(&[HipCenter, Spine]) {
            samples[13].push(p(Spine)[1] - hc[1]);
            samples[14].push(p(Spine)[2] - hc[2]);
        }
        if ok(&[HipCenter, ShoulderCenter]) {
            samples[15].push(sc[1] - hc[1]);
            samples[16].push(sc[2] - hc[2]);
        }
        if ok(&[ShoulderCenter, ShoulderLeft, ShoulderRight]) {
            let sh = lerp(p(ShoulderLeft), p(ShoulderRight), 0.5);
            samples[17].push(sh[1] - sc[1]);
            samples[21].push(dist(p(ShoulderLeft), p(ShoulderRight)));
        }
        if ok(&[ShoulderCenter, Head]) {
            samples[18].push(p(Head)[1] - sc[1]);
            samples[19].push(p(Head)[2] - sc[2]);
        }
        if ok(&[Head, FootLeft, FootRight]) {
            samples[22].push(p(Head)[1] - p(FootLeft)[1].min(p(FootRight)[1]));
        }
    }
    let mut out = [f32::NAN; MEASURE_COUNT];
    for (o, v) in out.iter_mut().zip(samples.iter_mut()) {
        *o = median(v);
    }
    out
}

/// The median over recordings of per-recording [`measure`]s (NaNs left
/// out).
pub fn median_over(recordings: &[[f32; MEASURE_COUNT]]) -> [f32; MEASURE_COUNT] {
    let mut out = [f32::NAN; MEASURE_COUNT];
    for (m, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f32> = recordings
            .iter()
            .map(|r| r[m])
            .filter(|x| x.is_finite())
            .collect();
        *o = median(&mut v);
    }
    out
}

/// The motions the studio's side of the proportions table is measured on:
/// front-facing ones, as the recordings are (their subjects face the
/// sensor while they punch and kick).
pub const FRONT_FACING_MOTIONS: [&str; 5] = [
    "idle",
    "arms-raise",
    "wave",
    "walk-in-place",
    "arms-forward",
];

/// [`measure`] of the studio body `body` through each of `motions`
/// (one recording per motion, sampled at 30 frames/s), then
/// [`median_over`] them: (before: the anatomical joints as they were
/// written until the sensor mapping existed, after: [`report`]).
pub fn measure_studio(
    body: &super::body::BodyParams,
    motions: &[super::motion::MotionSpec],
    seed: u64,
) -> Result<([f32; MEASURE_COUNT], [f32; MEASURE_COUNT]), super::StudioError> {
    let rig = body.rig();
    let mut before = Vec::new();
    let mut after = Vec::new();
    for m in motions {
        let perf = super::motion::Performance::new(std::slice::from_ref(m), &rig, seed)?;
        let n = perf.frame_count(30.0);
        let (mut a, mut b) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            let t_ms = k as f64 * 1000.0 / 30.0;
            let (j, _) = perf.sample(t_ms / 1000.0);
            a.push(Skeleton::tracked(t_ms, j));
            b.push(report(t_ms, &j, &rig));
        }
        before.push(measure(&a));
        after.push(measure(&b));
    }
    Ok((median_over(&before), median_over(&after)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studio::body::BodyParams;
    use crate::studio::motion::{MotionSpec, Performance, Procedural};

    #[test]
    fn mirrored_swaps_sides_and_is_an_involution() {
        for j in Joint::ALL {
            let m = mirrored(j);
            assert_eq!(mirrored(m), j);
            let n = j.name();
            if let Some(stem) = n.strip_suffix("Left") {
                assert_eq!(m.name(), format!("{stem}Right"));
            } else if let Some(stem) = n.strip_suffix("Right") {
                assert_eq!(m.name(), format!("{stem}Left"));
            } else {
                assert_eq!(m, j);
            }
        }
    }

    #[test]
    fn reported_limbs_keep_the_sensor_lengths_through_a_spin() {
        // Swapped or not, every limb bone has the sensor's length at every
        // instant, and nothing is NaN.
        let rig = BodyParams::model().rig();
        let h = rig.height / REFERENCE_HEIGHT_M;
        let perf =
            Performance::new(&[MotionSpec::procedural(Procedural::SpinFast)], &rig, 2).unwrap();
        let mut swaps = 0;
        let mut t = 0.0;
        while t < perf.duration() {
            let (j, _) = perf.sample(t);
            let s = report(0.0, &j, &rig);
            assert!(s.joints.iter().flatten().all(|v| v.is_finite()));
            for (a, b, len) in [
                (Joint::ShoulderLeft, Joint::ElbowLeft, real::UPPER_ARM),
                (Joint::ElbowRight, Joint::WristRight, real::FOREARM),
                (Joint::HipLeft, Joint::KneeLeft, real::THIGH),
                (Joint::KneeRight, Joint::AnkleRight, real::SHANK),
            ] {
                assert!((s.distance(a, b) - len * h).abs() < 1e-4, "{a:?} at {t}");
            }
            swaps += usize::from(turn_away_deg(&j) > SWAP_TURN_DEG);
            t += 0.05;
        }
        assert!(swaps > 20, "{swaps}");
    }
}
