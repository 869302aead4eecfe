//! Holt double-exponential joint filter, as in the Kinect SDK's
//! `NUI_TRANSFORM_SMOOTH_PARAMETERS` (smoothing, correction, prediction,
//! jitter radius, max deviation radius), applied per joint.
//!
//! The update follows the SDK's documented double-exponential filter: a
//! jitter clamp pulls small moves towards the previous estimate, the trend is
//! smoothed with `correction`, the output is predicted `prediction` frames
//! ahead and never strays more than `max_deviation_radius_m` from the raw
//! input. A joint that is not tracked resets its history, so a joint that
//! comes back does not drag a stale trend with it.
//!
//! Allocates nothing: the state is a fixed array inside the struct.

use crate::util::param::ParamError;
use serde::{Deserialize, Serialize};

use super::{JOINT_COUNT, JointState, Skeleton, Vec3};

/// Parameters of the filter; the defaults are the Kinect SDK's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoltParams {
    pub smoothing: f32,
    pub correction: f32,
    pub prediction: f32,
    pub jitter_radius_m: f32,
    pub max_deviation_radius_m: f32,
}

impl Default for HoltParams {
    fn default() -> Self {
        HoltParams {
            smoothing: 0.5,
            correction: 0.5,
            prediction: 0.5,
            jitter_radius_m: 0.05,
            max_deviation_radius_m: 0.04,
        }
    }
}

impl HoltParams {
    /// Checks the ranges the SDK documents (smoothing, correction in [0, 1],
    /// radii positive). Returns the name of the first bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(0.0..=1.0).contains(&self.smoothing) {
            return Err(ParamError::new(
                "smoothing",
                "smoothing must be within 0..=1",
            ));
        }
        if !(0.0..=1.0).contains(&self.correction) {
            return Err(ParamError::new(
                "correction",
                "correction must be within 0..=1",
            ));
        }
        if !(self.prediction >= 0.0 && self.prediction <= 10.0) {
            return Err(ParamError::new(
                "prediction",
                "prediction must be within 0..=10",
            ));
        }
        if !(self.jitter_radius_m > 0.0 && self.jitter_radius_m <= 1.0) {
            return Err(ParamError::new(
                "jitter_radius_m",
                "jitter_radius_m must be within (0, 1]",
            ));
        }
        if !(self.max_deviation_radius_m > 0.0 && self.max_deviation_radius_m <= 1.0) {
            return Err(ParamError::new(
                "max_deviation_radius_m",
                "max_deviation_radius_m must be within (0, 1]",
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct JointHistory {
    raw: Vec3,
    filtered: Vec3,
    trend: Vec3,
    frames: u32,
}

/// Per-joint Holt filter over a stream of skeletons of one person.
#[derive(Clone, Debug)]
pub struct HoltFilter {
    params: HoltParams,
    history: [JointHistory; JOINT_COUNT],
}

#[inline]
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
fn scale(a: Vec3, s: f32) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
fn len(a: Vec3) -> f32 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
#[inline]
fn lerp(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    // a * t + b * (1 - t)
    add(scale(a, t), scale(b, 1.0 - t))
}

impl HoltFilter {
    /// A filter with empty history.
    pub fn new(params: HoltParams) -> Self {
        HoltFilter {
            params,
            history: [JointHistory::default(); JOINT_COUNT],
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> HoltParams {
        self.params
    }

    /// Replaces the parameters, keeping the history.
    pub fn set_params(&mut self, params: HoltParams) {
        self.params = params;
    }

    /// Forgets all history (a new person).
    pub fn reset(&mut self) {
        self.history = [JointHistory::default(); JOINT_COUNT];
    }

    /// Filters `s` in place.
    pub fn apply(&mut self, s: &mut Skeleton) {
        let p = self.params;
        for j in 0..JOINT_COUNT {
            let h = &mut self.history[j];
            if s.states[j] == JointState::NotTracked {
                *h = JointHistory::default();
                continue;
            }
            let raw = s.joints[j];
            let (filtered, trend) = match h.frames {
                0 => (raw, [0.0; 3]),
                1 => {
                    let f = scale(add(raw, h.raw), 0.5);
                    let d = sub(f, h.filtered);
                    (f, lerp(d, h.trend, p.correction))
                }
                _ => {
                    let d = sub(raw, h.filtered);
                    let l = len(d);
                    let raw_c = if l <= p.jitter_radius_m {
                        lerp(raw, h.filtered, l / p.jitter_radius_m)
                    } else {
                        raw
                    };
                    let f = lerp(raw_c, add(h.filtered, h.trend), 1.0 - p.smoothing);
                    let d = sub(f, h.filtered);
                    (f, lerp(d, h.trend, p.correction))
                }
            };
            let mut out = add(filtered, scale(trend, p.prediction));
            let dev = sub(out, raw);
            let l = len(dev);
            if l > p.max_deviation_radius_m {
                out = lerp(out, raw, p.max_deviation_radius_m / l);
            }
            *h = JointHistory {
                raw,
                filtered,
                trend,
                frames: h.frames.saturating_add(1),
            };
            s.joints[j] = out;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn skel(x: f32) -> Skeleton {
        Skeleton::tracked(0.0, [[x, 0.0, 2.0]; JOINT_COUNT])
    }

    #[test]
    fn still_input_stays_still() {
        let mut f = HoltFilter::new(HoltParams::default());
        for _ in 0..50 {
            let mut s = skel(0.3);
            f.apply(&mut s);
            assert!((s.joints[0][0] - 0.3).abs() < 1e-6);
        }
    }

    #[test]
    fn jitter_is_damped_and_deviation_bounded() {
        let mut f = HoltFilter::new(HoltParams::default());
        let mut max_out = 0.0f32;
        for i in 0..200 {
            let raw = if i % 2 == 0 { 0.01 } else { -0.01 };
            let mut s = skel(raw);
            f.apply(&mut s);
            if i > 10 {
                max_out = max_out.max(s.joints[0][0].abs());
            }
            assert!((s.joints[0][0] - raw).abs() <= 0.04 + 1e-6);
        }
        assert!(max_out < 0.01, "jitter not damped: {max_out}");
    }

    #[test]
    fn follows_a_ramp_and_resets_on_loss() {
        let mut f = HoltFilter::new(HoltParams::default());
        let mut last = 0.0;
        for i in 0..60 {
            let mut s = skel(i as f32 * 0.02);
            f.apply(&mut s);
            last = s.joints[0][0];
        }
        assert!((last - 59.0 * 0.02).abs() < 0.04);
        let mut lost = skel(5.0);
        lost.states[0] = JointState::NotTracked;
        f.apply(&mut lost);
        let mut back = skel(-1.0);
        f.apply(&mut back);
        assert_eq!(back.joints[0][0], -1.0);
    }
}
