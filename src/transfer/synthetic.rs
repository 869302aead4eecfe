//! Procedural skeleton motion for tests, benches and demos: a standing body
//! swinging and raising its arms, bending and turning, at chosen speeds, as
//! separate clips of a database.
//!
//! A [`Gesture`] is a function of gesture time `u` (seconds); a clip samples
//! it at `u = frame * speed / 30`, so a clip at speed 2 holds exactly every
//! other pose of the same gesture at speed 1 (bit-identical floats), which
//! is what the speed-discrimination tests rely on. Amplitudes are slowly
//! modulated with an incommensurate period, so a clip never repeats a pose
//! exactly and a replayed clip has one right answer.
//!
//! Deterministic: everything derives from explicit seeds. Allocates freely;
//! not for the per-frame path.

use std::ops::Range;

use super::{DbView, POSE_DIM, pose_vector};
use crate::skeleton::{JOINT_COUNT, Joint, Skeleton, Vec3};
pub use crate::util::rng::Rng;

/// Frame rate of the generated clips (Kinect v1 skeleton rate).
pub const FPS: f32 = 30.0;

/// One movement: amplitudes in radians, a main period in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gesture {
    /// Forward/back swing of the left and right arm.
    pub swing: [f32; 2],
    /// Sideways raise of the left and right arm (added to a rest angle).
    pub raise: [f32; 2],
    /// Elbow bend amplitude.
    pub elbow: f32,
    /// Yaw of the whole body about the vertical axis.
    pub turn: f32,
    /// Forward bend of the torso.
    pub bend: f32,
    /// Main period, seconds.
    pub period_s: f32,
    /// Phase offset of the right arm against the left, radians.
    pub phase: f32,
}

impl Gesture {
    /// Both arms swinging in opposition, as when walking on the spot.
    pub fn arm_swing() -> Gesture {
        Gesture {
            swing: [0.7, 0.7],
            raise: [0.0, 0.0],
            elbow: 0.4,
            turn: 0.0,
            bend: 0.0,
            period_s: 1.6,
            phase: std::f32::consts::PI,
        }
    }

    /// Turning left and right to look at the garment, arms slightly out.
    pub fn turn() -> Gesture {
        Gesture {
            swing: [0.1, 0.1],
            raise: [0.3, 0.3],
            elbow: 0.2,
            turn: 0.8,
            bend: 0.0,
            period_s: 3.0,
            phase: 0.0,
        }
    }

    /// Raising both arms sideways.
    pub fn arm_raise() -> Gesture {
        Gesture {
            swing: [0.0, 0.0],
            raise: [1.3, 1.3],
            elbow: 0.1,
            turn: 0.0,
            bend: 0.1,
            period_s: 2.4,
            phase: 0.0,
        }
    }

    /// A random mixture (for benchmark databases of many clips).
    pub fn random(rng: &mut Rng) -> Gesture {
        Gesture {
            swing: [rng.range(0.0, 0.9), rng.range(0.0, 0.9)],
            raise: [rng.range(0.0, 1.4), rng.range(0.0, 1.4)],
            elbow: rng.range(0.0, 1.0),
            turn: rng.range(0.0, 0.9),
            bend: rng.range(0.0, 0.4),
            period_s: rng.range(1.0, 4.0),
            phase: rng.range(0.0, std::f32::consts::TAU),
        }
    }

    /// The skeleton at gesture time `u` seconds.
    pub fn skeleton_at(&self, u: f32) -> Skeleton {
        use std::f32::consts::TAU;
        let w = TAU / self.period_s;
        // Slow amplitude modulation (period ~17 s, incommensurate with w).
        let env = 0.65 + 0.35 * (0.37 * u + 0.5).sin();
        let s = (w * u).sin() * env;
        let s2 = (w * u + self.phase).sin() * env;
        let c = (0.5 * w * u).sin() * env;
        // A slow drift of the arms' rest position that no amplitude scales,
        // so that the rest pose of one cycle differs from the next.
        let rest_raise = |k: f32| 0.12 + 0.15 * (1.0 + (0.29 * u + k).sin());
        let left = Arm {
            swing: self.swing[0] * s,
            raise: rest_raise(1.0) + self.raise[0] * (0.5 - 0.5 * (w * u).cos()) * env,
            elbow: 0.15 + self.elbow * (0.5 + 0.5 * s),
        };
        let right = Arm {
            swing: self.swing[1] * s2,
            raise: rest_raise(2.3) + self.raise[1] * (0.5 - 0.5 * (w * u + self.phase).cos()) * env,
            elbow: 0.15 + self.elbow * (0.5 + 0.5 * s2),
        };
        body(
            left,
            right,
            self.turn * c,
            self.bend * (0.5 - 0.5 * (w * u).cos()),
        )
    }
}

struct Arm {
    swing: f32,
    raise: f32,
    elbow: f32,
}

fn rot_x(v: Vec3, a: f32) -> Vec3 {
    let (s, c) = a.sin_cos();
    [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]
}
fn rot_y(v: Vec3, a: f32) -> Vec3 {
    let (s, c) = a.sin_cos();
    [c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]]
}
fn rot_z(v: Vec3, a: f32) -> Vec3 {
    let (s, c) = a.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}
fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: Vec3, k: f32) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Segment lengths (m) of a 1.75 m adult, roughly.
const UPPER_ARM_M: f32 = 0.29;
const FOREARM_M: f32 = 0.25;
const HAND_M: f32 = 0.08;

fn arm_chain(shoulder: Vec3, arm: &Arm, side: f32) -> [Vec3; 3] {
    // Rest: hanging down. Raise rotates outwards (towards `side` x), swing
    // rotates forwards (towards the sensor, -z).
    let down = [0.0, -1.0, 0.0];
    let upper = rot_x(rot_z(down, side * arm.raise), arm.swing);
    let fore = rot_x(rot_z(down, side * arm.raise), arm.swing + arm.elbow);
    let elbow = add(shoulder, scale(upper, UPPER_ARM_M));
    let wrist = add(elbow, scale(fore, FOREARM_M));
    let hand = add(wrist, scale(fore, HAND_M));
    [elbow, wrist, hand]
}

fn body(left: Arm, right: Arm, yaw: f32, bend: f32) -> Skeleton {
    // Body frame: HipCenter at the origin, +x the body's right, +y up, -z
    // forwards (towards the sensor).
    let mut j = [[0f32; 3]; JOINT_COUNT];
    let torso = |v: Vec3| rot_x(v, bend);
    j[Joint::Spine.index()] = torso([0.0, 0.10, 0.0]);
    j[Joint::ShoulderCenter.index()] = torso([0.0, 0.45, 0.0]);
    j[Joint::Head.index()] = torso([0.0, 0.62, 0.0]);
    let sl = torso([-0.18, 0.42, 0.0]);
    let sr = torso([0.18, 0.42, 0.0]);
    j[Joint::ShoulderLeft.index()] = sl;
    j[Joint::ShoulderRight.index()] = sr;
    let [el, wl, hl] = arm_chain(sl, &left, -1.0);
    let [er, wr, hr] = arm_chain(sr, &right, 1.0);
    j[Joint::ElbowLeft.index()] = el;
    j[Joint::WristLeft.index()] = wl;
    j[Joint::HandLeft.index()] = hl;
    j[Joint::ElbowRight.index()] = er;
    j[Joint::WristRight.index()] = wr;
    j[Joint::HandRight.index()] = hr;
    for (side, hip, knee, ankle, foot) in [
        (
            -1.0,
            Joint::HipLeft,
            Joint::KneeLeft,
            Joint::AnkleLeft,
            Joint::FootLeft,
        ),
        (
            1.0,
            Joint::HipRight,
            Joint::KneeRight,
            Joint::AnkleRight,
            Joint::FootRight,
        ),
    ] {
        let x = side * 0.09;
        j[hip.index()] = [x, -0.05, 0.0];
        j[knee.index()] = [x, -0.48, -0.01];
        j[ankle.index()] = [x, -0.88, 0.0];
        j[foot.index()] = [x, -0.93, -0.08];
    }
    // Turn the whole body about the vertical axis, then place it in front
    // of the sensor (HipCenter 0.95 m up, 2.5 m away).
    let origin = [0.0, 0.95, 2.5];
    for p in &mut j {
        *p = add(rot_y(*p, yaw), origin);
    }
    Skeleton::tracked(0.0, j)
}

/// One clip of a synthetic database.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipSpec {
    pub gesture: Gesture,
    /// Playback speed: gesture seconds per real second.
    pub speed: f32,
    /// Gesture time at the clip's first frame, seconds.
    pub start_s: f32,
    pub frames: usize,
}

/// A generated database held in memory.
#[derive(Clone, Debug, Default)]
pub struct SyntheticDb {
    pub skeletons: Vec<Skeleton>,
    /// `frames * POSE_DIM` pose vectors (mm, relative to HipCenter).
    pub pose: Vec<f32>,
    pub clip: Vec<u32>,
    pub index_in_clip: Vec<u32>,
    /// Frame range of each clip.
    pub clips: Vec<Range<usize>>,
}

impl SyntheticDb {
    /// Generates the clips in order (clip ids 0, 1, ...).
    pub fn from_clips(specs: &[ClipSpec]) -> SyntheticDb {
        let mut db = SyntheticDb::default();
        for (c, spec) in specs.iter().enumerate() {
            let start = db.clip.len();
            for f in 0..spec.frames {
                let u = spec.start_s + (f as f32 * spec.speed) / FPS;
                let mut s = spec.gesture.skeleton_at(u);
                s.t_ms = f as f64 * 1000.0 / FPS as f64;
                db.push(&s, c as u32, f as u32);
            }
            db.clips.push(start..db.clip.len());
        }
        db
    }

    /// About `frames` frames of random gestures at speeds 0.5 to 2, in
    /// clips of 100 to 300 frames: a stand-in for a real capture.
    pub fn standard(frames: usize, seed: u64) -> SyntheticDb {
        let mut rng = Rng(seed);
        let mut specs = Vec::new();
        let mut total = 0;
        while total < frames {
            let len = ((rng.range(100.0, 300.0)) as usize)
                .min(frames - total)
                .max(1);
            let speed = [0.5, 1.0, 1.5, 2.0][(rng.next_u64() % 4) as usize];
            specs.push(ClipSpec {
                gesture: Gesture::random(&mut rng),
                speed,
                start_s: rng.range(0.0, 20.0),
                frames: len,
            });
            total += len;
        }
        SyntheticDb::from_clips(&specs)
    }

    fn push(&mut self, s: &Skeleton, clip: u32, index: u32) {
        let mut v = [0f32; POSE_DIM];
        pose_vector(s, &mut v);
        self.pose.extend_from_slice(&v);
        self.skeletons.push(*s);
        self.clip.push(clip);
        self.index_in_clip.push(index);
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.clip.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.clip.is_empty()
    }

    /// The engine's view.
    pub fn view(&self) -> DbView<'_> {
        DbView {
            pose: &self.pose,
            clip: &self.clip,
            index_in_clip: &self.index_in_clip,
        }
    }

    /// The skeletons of clip `c` with uniform noise of up to `noise_m`
    /// metres on every coordinate (a replayed, imperfectly tracked shopper).
    pub fn replay(&self, c: usize, noise_m: f32, seed: u64) -> Vec<Skeleton> {
        let mut rng = Rng(seed);
        self.skeletons[self.clips[c].clone()]
            .iter()
            .map(|s| jitter(s, noise_m, &mut rng))
            .collect()
    }
}

/// `s` with uniform noise of up to `noise_m` metres on every coordinate.
pub fn jitter(s: &Skeleton, noise_m: f32, rng: &mut Rng) -> Skeleton {
    let mut out = *s;
    for p in &mut out.joints {
        for v in p.iter_mut() {
            *v += rng.range(-noise_m, noise_m);
        }
    }
    out
}

/// A shopper track: `frames` frames of `gesture` at `speed`, starting at
/// gesture time `start_s`, scaled in size by `body_scale` about HipCenter.
pub fn track(
    gesture: &Gesture,
    speed: f32,
    start_s: f32,
    frames: usize,
    body_scale: f32,
) -> Vec<Skeleton> {
    (0..frames)
        .map(|f| {
            let mut s = gesture.skeleton_at(start_s + (f as f32 * speed) / FPS);
            let root = s.joint(Joint::HipCenter);
            for p in &mut s.joints {
                for k in 0..3 {
                    p[k] = root[k] + (p[k] - root[k]) * body_scale;
                }
            }
            s.t_ms = f as f64 * 1000.0 / FPS as f64;
            s
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faster_clip_is_a_subsample_and_body_is_plausible() {
        let g = Gesture::arm_swing();
        let db = SyntheticDb::from_clips(&[
            ClipSpec {
                gesture: g,
                speed: 1.0,
                start_s: 0.0,
                frames: 40,
            },
            ClipSpec {
                gesture: g,
                speed: 2.0,
                start_s: 0.0,
                frames: 20,
            },
        ]);
        assert_eq!(db.len(), 60);
        for k in 0..20 {
            assert_eq!(db.view().pose_of(40 + k), db.view().pose_of(2 * k));
        }
        let s = &db.skeletons[7];
        assert!(s.joint(Joint::ShoulderRight)[0] > s.joint(Joint::ShoulderLeft)[0]);
        let torso = s.distance(Joint::HipCenter, Joint::ShoulderCenter);
        assert!((0.4..0.5).contains(&torso), "{torso}");
        // Consecutive poses differ (it moves), distant ones more.
        let d = |a: usize, b: usize| -> f32 {
            db.view()
                .pose_of(a)
                .iter()
                .zip(db.view().pose_of(b))
                .map(|(x, y)| (x - y).powi(2))
                .sum()
        };
        assert!(d(0, 1) > 0.0 && d(0, 12) > d(0, 1));
        let big = SyntheticDb::standard(1000, 3);
        assert_eq!(big.len(), 1000);
        assert!(big.clips.len() >= 4);
    }
}
