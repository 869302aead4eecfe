//! A Kinect-like noise model for skeleton tracks: per-joint jitter that is
//! correlated in time (larger at hands and feet), and tracking dropouts
//! that last a few frames: joints reported INFERRED with a drifting offset,
//! or NOT_TRACKED (position zeroed, as the SDK reports them). Dropouts are
//! more frequent when the subject turns away from the sensor. Joints the
//! sensor already reports INFERRED (hidden from it, [`super::sensor`])
//! jitter [`NoiseParams::inferred_jitter_factor`] times more, as the SDK's
//! guessed joints do; a frame with several hidden joints (a body seen from
//! the side or the back: the SDK's skeleton of a back looks like a front,
//! so the shoulders' order cannot tell) has the higher dropout rate.
//!
//! The rates and magnitudes are of the order reported for Kinect v1
//! skeletons at 2-3 m (a few millimetres on the torso, one to two
//! centimetres at the hands; Obdržálek et al. 2012, "Accuracy and robustness
//! of Kinect pose estimation in the context of coaching of elderly
//! population"). Deterministic for a seed; sequential over frames.

use serde::Deserialize;

use crate::skeleton::math::*;
use crate::skeleton::{JOINT_COUNT, Joint, JointState, Skeleton};
use crate::util::rng::Rng;

/// Parameters of the noise model.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseParams {
    /// Jitter standard deviation on torso joints, metres.
    pub jitter_m: f32,
    /// Jitter multiplier for hands, wrists, feet and ankles.
    pub extremity_factor: f32,
    /// Frame-to-frame correlation of the jitter (0 white .. <1).
    pub correlation: f32,
    /// Probability per joint and frame that an INFERRED episode starts.
    pub inferred_rate: f32,
    /// Probability per joint and frame that a NOT_TRACKED episode starts.
    pub lost_rate: f32,
    /// Episode length range, frames.
    pub episode_frames: [u32; 2],
    /// Offset of an inferred joint, metres (standard deviation).
    pub inferred_offset_m: f32,
    /// Jitter multiplier for joints the clean skeleton already reports
    /// INFERRED (hidden from the sensor).
    pub inferred_jitter_factor: f32,
}

impl Default for NoiseParams {
    fn default() -> Self {
        NoiseParams {
            jitter_m: 0.004,
            extremity_factor: 3.0,
            correlation: 0.6,
            inferred_rate: 0.004,
            lost_rate: 0.0008,
            episode_frames: [3, 12],
            inferred_offset_m: 0.04,
            inferred_jitter_factor: 3.0,
        }
    }
}

impl NoiseParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(0.0..=0.1).contains(&self.jitter_m) {
            return Err(crate::util::param::ParamError::new(
                "jitter_m",
                format!("jitter_m = {} is outside 0..=0.1", self.jitter_m),
            ));
        }
        if !(0.0..=10.0).contains(&self.extremity_factor) {
            return Err(crate::util::param::ParamError::new(
                "extremity_factor",
                format!(
                    "extremity_factor = {} is outside 0..=10",
                    self.extremity_factor
                ),
            ));
        }
        if !(0.0..1.0).contains(&self.correlation) {
            return Err(crate::util::param::ParamError::new(
                "correlation",
                format!("correlation = {} is outside 0..1", self.correlation),
            ));
        }
        for (n, v) in [
            ("inferred_rate", self.inferred_rate),
            ("lost_rate", self.lost_rate),
        ] {
            if !(0.0..=0.5).contains(&v) {
                return Err(crate::util::param::ParamError::new(
                    n,
                    format!("{n} = {v} is outside 0..=0.5"),
                ));
            }
        }
        if self.episode_frames[0] == 0 || self.episode_frames[0] > self.episode_frames[1] {
            return Err(crate::util::param::ParamError::new(
                "episode_frames",
                format!(
                    "episode_frames = {:?} is not 1 <= min <= max",
                    self.episode_frames
                ),
            ));
        }
        if !(0.0..=0.5).contains(&self.inferred_offset_m) {
            return Err(crate::util::param::ParamError::new(
                "inferred_offset_m",
                format!(
                    "inferred_offset_m = {} is outside 0..=0.5",
                    self.inferred_offset_m
                ),
            ));
        }
        if !(1.0..=10.0).contains(&self.inferred_jitter_factor) {
            return Err(crate::util::param::ParamError::new(
                "inferred_jitter_factor",
                format!(
                    "inferred_jitter_factor = {} is outside 1..=10",
                    self.inferred_jitter_factor
                ),
            ));
        }
        Ok(())
    }
}

/// Hidden joints in a frame from which it counts as seen from the side or
/// the back (dropouts more frequent).
const AWAY_HIDDEN_JOINTS: usize = 3;

fn is_extremity(j: Joint) -> bool {
    use Joint::*;
    matches!(
        j,
        HandLeft
            | HandRight
            | WristLeft
            | WristRight
            | FootLeft
            | FootRight
            | AnkleLeft
            | AnkleRight
    )
}

/// Applies the noise model to a sequence of clean skeletons in place.
pub fn apply(frames: &mut [Skeleton], p: &NoiseParams, seed: u64) {
    let mut r = Rng::new(seed, 0x0150, 0);
    let mut jit = [[0.0f32; 3]; JOINT_COUNT];
    let mut episode = [(0u32, JointState::Tracked, [0.0f32; 3]); JOINT_COUNT];
    let c = p.correlation;
    let innov = (1.0 - c * c).sqrt();
    for s in frames.iter_mut() {
        // Seen from the side or the back (several joints hidden, or the
        // shoulders' order reversed) raises dropouts.
        let sl = s.joints[Joint::ShoulderLeft.index()];
        let sr = s.joints[Joint::ShoulderRight.index()];
        let hidden = s
            .states
            .iter()
            .filter(|&&st| st == JointState::Inferred)
            .count();
        let away = if sl[0] > sr[0] || hidden >= AWAY_HIDDEN_JOINTS {
            6.0
        } else {
            1.0
        };
        for j in Joint::ALL {
            let i = j.index();
            let sigma = p.jitter_m
                * if is_extremity(j) {
                    p.extremity_factor
                } else {
                    1.0
                }
                * if s.states[i] == JointState::Inferred {
                    p.inferred_jitter_factor
                } else {
                    1.0
                };
            for v in &mut jit[i] {
                *v = c * *v + innov * sigma * r.normal();
            }
            let (left, state, off) = &mut episode[i];
            if *left == 0 {
                let u = r.uniform();
                let ext = if is_extremity(j) { 3.0 } else { 1.0 };
                let len = p.episode_frames[0]
                    + (r.next_u64() % u64::from(p.episode_frames[1] - p.episode_frames[0] + 1))
                        as u32;
                if u < p.lost_rate * ext * away {
                    *left = len;
                    *state = JointState::NotTracked;
                } else if u < (p.lost_rate + p.inferred_rate) * ext * away {
                    *left = len;
                    *state = JointState::Inferred;
                    *off = [
                        r.normal() * p.inferred_offset_m,
                        r.normal() * p.inferred_offset_m,
                        r.normal() * p.inferred_offset_m,
                    ];
                }
            }
            if *left > 0 {
                *left -= 1;
                s.states[i] = *state;
                match *state {
                    JointState::NotTracked => s.joints[i] = [0.0; 3],
                    _ => s.joints[i] = add(add(s.joints[i], *off), jit[i]),
                }
                if *state == JointState::Inferred {
                    *off = scale(*off, 1.05);
                }
            } else {
                s.joints[i] = add(s.joints[i], jit[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_small_seeded_and_drops_some_joints() {
        let clean = vec![Skeleton::tracked(0.0, [[0.1, 0.2, 2.5]; JOINT_COUNT]); 3000];
        let mut a = clean.clone();
        apply(&mut a, &NoiseParams::default(), 5);
        let mut b = clean.clone();
        apply(&mut b, &NoiseParams::default(), 5);
        assert_eq!(a, b);
        let mut inferred = 0;
        let mut lost = 0;
        let mut err = 0.0f64;
        let mut n = 0;
        for s in &a {
            for i in 0..JOINT_COUNT {
                match s.states[i] {
                    JointState::Inferred => inferred += 1,
                    JointState::NotTracked => lost += 1,
                    JointState::Tracked => {
                        err += f64::from(dist(s.joints[i], [0.1, 0.2, 2.5]));
                        n += 1;
                    }
                }
            }
        }
        let mean = err / n as f64;
        assert!(mean > 0.002 && mean < 0.03, "{mean}");
        assert!(inferred > 100 && lost > 10, "{inferred} {lost}");
        assert!(inferred + lost < 3000 * JOINT_COUNT / 10);
    }
}
