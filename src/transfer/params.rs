//! Parameters of the transfer engine, as the configuration file spells them
//! (`[transfer]` table). Defaults are the paper's (N = 75, M = 10,
//! lambda = 100, skips up to x4) plus this project's choices (motion mode,
//! exact search, hands and feet down-weighted); [`TransferParams::validate`]
//! names the first bad field.

use crate::util::param::ParamError;
use serde::{Deserialize, Deserializer, Serialize};

use crate::skeleton::{JOINT_COUNT, Joint};

/// What the query vector is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeatureMode {
    /// One pose vector (60-D); a jump costs `lambda`.
    Pose,
    /// The causal window of 11 pose vectors (660-D); D is the RMS pose
    /// distance over the window (the 660-D distance / sqrt(11), so it reads
    /// in the same mm as the pose query's) and a jump costs `lambda` plus
    /// `motion_jump_weight` times the RMS pose difference of the two frames'
    /// windows: the same `lambda` is the same stickiness in both modes.
    Motion,
}

/// How candidates are found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SearchMethod {
    /// Exact SIMD scan of every database frame.
    Exact,
    /// kiddo kd-trees over a PCA projection, over-fetch, exact re-ranking.
    Kdtree,
}

/// Weight of each joint in the squared pose distance, SDK order. In the
/// configuration either an array of 20 numbers or a table by joint name
/// (`{ HandLeft = 0.3 }`; joints not named keep their default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointWeights(pub [f32; JOINT_COUNT]);

/// Default weight of hands and feet: their Kinect v1 estimates are the
/// noisiest joints (often inferred), so they count a third.
pub const EXTREMITY_WEIGHT: f32 = 0.3;

impl Default for JointWeights {
    fn default() -> Self {
        let mut w = [1.0; JOINT_COUNT];
        for j in [
            Joint::HandLeft,
            Joint::HandRight,
            Joint::FootLeft,
            Joint::FootRight,
        ] {
            w[j.index()] = EXTREMITY_WEIGHT;
        }
        JointWeights(w)
    }
}

impl JointWeights {
    /// The weight of joint `j`.
    pub fn get(&self, j: Joint) -> f32 {
        self.0[j.index()]
    }

    /// The 60 per-coordinate weights (each joint's weight three times).
    pub fn per_dim(&self) -> [f32; JOINT_COUNT * 3] {
        let mut out = [0.0; JOINT_COUNT * 3];
        for (j, &w) in self.0.iter().enumerate() {
            out[j * 3..j * 3 + 3].fill(w);
        }
        out
    }
}

impl<'de> Deserialize<'de> for JointWeights {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Array(Vec<f32>),
            Table(std::collections::BTreeMap<String, f32>),
        }
        match Raw::deserialize(d)? {
            Raw::Array(v) => {
                let arr: [f32; JOINT_COUNT] = v.as_slice().try_into().map_err(|_| {
                    serde::de::Error::custom(format!(
                        "joint_weights: expected {JOINT_COUNT} numbers in SDK order, got {}",
                        v.len()
                    ))
                })?;
                Ok(JointWeights(arr))
            }
            Raw::Table(t) => {
                let mut w = JointWeights::default();
                for (name, value) in t {
                    let j = Joint::from_name(&name).ok_or_else(|| {
                        serde::de::Error::custom(format!(
                            "joint_weights: unknown joint `{name}` (use SDK names such as HandLeft)"
                        ))
                    })?;
                    w.0[j.index()] = value;
                }
                Ok(w)
            }
        }
    }
}

/// Every setting of the transfer engine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransferParams {
    /// N: candidates per frame from the search (75).
    pub candidates: usize,
    /// M: frames of look-ahead; the decision for frame i is made when frame
    /// i + M arrives (10; 0 is allowed: lowest latency, no look-ahead).
    pub lookahead_frames: usize,
    /// Weight of the smoothness term; with D in mm, a pose-mode jump costs
    /// as much as `lambda` mm of pose distance (100).
    pub lambda: f32,
    /// Largest step b - a inside one clip that still counts as continuing a
    /// run (4: up to x4 speed-up; 0 only allows holding a frame).
    pub max_skip_frames: u32,
    /// Query features: `pose` or `motion` (default).
    pub mode: FeatureMode,
    /// Candidate search: `exact` (default) or `kdtree`.
    pub search: SearchMethod,
    /// kd-tree dimension after PCA: 8, 12 (default) or 16.
    pub kd_dim: usize,
    /// kd-tree over-fetch: frames fetched per candidate before exact
    /// re-ranking (4).
    pub kd_over_fetch: usize,
    /// Per-joint weights of the distance (hands and feet 0.3, others 1).
    pub joint_weights: JointWeights,
    /// Scale the shopper's pose by the ratio of torso lengths (model /
    /// shopper), so a tall shopper matches the model's poses (true). Only
    /// used with `retarget = false`: the canonical body already takes
    /// every proportion out.
    pub body_size_normalisation: bool,
    /// Retarget every skeleton (database frames and shopper) onto the
    /// canonical body before any distance: bone directions with the torso
    /// yaw taken out, times canonical bone lengths, the yaw as an explicit
    /// term (true). Off: raw joint positions relative to HipCenter.
    pub retarget: bool,
    /// Weight of facing in the canonical pose: the torso yaw is the point
    /// `yaw_radius_mm * (sin yaw, 0, cos yaw)` in the HipCenter
    /// coordinates, so 25 degrees of yaw cost 0.43 times this in mm (500).
    pub yaw_radius_mm: f32,
    /// Weight of the torso's twist (shoulder line against hip line) in the
    /// canonical pose: `twist_radius_mm * sin twist` in the middle HipCenter
    /// coordinate, so 20 degrees of twist cost 0.34 times this in mm (500).
    /// The canonical torso itself is untwisted.
    pub twist_radius_mm: f32,
    /// A candidate whose torso yaw differs from the shopper's by more than
    /// this is dropped whenever a candidate within it exists; when none of
    /// the searched candidates is, the database's frames within it are
    /// searched as well (20 degrees: 95 % of frames within 20 degrees is
    /// the target, and a frame more than 25 off must never be shown while
    /// one within exists; 180 turns the rule off).
    pub max_yaw_error_deg: f32,
    /// Motion mode: a jump costs `lambda` plus this times the RMS pose
    /// difference (mm) of the two frames' motion windows (1).
    pub motion_jump_weight: f32,
    /// A decision whose distance D (mm, RMS over the motion window in
    /// motion mode) is above this is out of the repertoire: the engine
    /// shows the database's most neutral frame of the shopper's facing
    /// instead of a wild one (1500: about a third of a metre per joint;
    /// `inf` turns it off).
    pub max_match_mm: f32,
    /// Leave each clip's last `dead_end_frames` frames out of the searched
    /// candidates (false). Continuations may still reach them.
    pub exclude_dead_ends: bool,
    /// How many frames at a clip's end count as dead ends (10).
    pub dead_end_frames: u32,
    /// Add the successors (+0 .. +max_skip_frames in its clip) of the
    /// previous frame's current best label to every candidate set (true).
    pub continuation_candidates: bool,
    /// A continuation candidate is added only when its distance D is at most
    /// this many times the worst searched candidate's (1.25): it rescues a
    /// run whose next frame just missed the top N, and does not keep a run
    /// alive that has drifted far from the shopper. `inf` disables the cap.
    pub continuation_max_ratio: f32,
}

impl Default for TransferParams {
    fn default() -> Self {
        TransferParams {
            candidates: 75,
            lookahead_frames: 10,
            lambda: 100.0,
            max_skip_frames: 4,
            mode: FeatureMode::Motion,
            search: SearchMethod::Exact,
            kd_dim: 12,
            kd_over_fetch: 4,
            joint_weights: JointWeights::default(),
            body_size_normalisation: true,
            retarget: true,
            yaw_radius_mm: 500.0,
            twist_radius_mm: 500.0,
            max_yaw_error_deg: 20.0,
            motion_jump_weight: 1.0,
            max_match_mm: 1500.0,
            exclude_dead_ends: false,
            dead_end_frames: 10,
            continuation_candidates: true,
            continuation_max_ratio: 1.25,
        }
    }
}

/// Largest accepted `candidates` (transition matrices are N x N per frame).
pub const MAX_CANDIDATES: usize = 1024;
/// Largest accepted `lookahead_frames` (4 s at 30 fps).
pub const MAX_LOOKAHEAD_FRAMES: usize = 120;

impl TransferParams {
    /// Checks every field; the message names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.candidates == 0 || self.candidates > MAX_CANDIDATES {
            return Err(ParamError::new(
                "candidates",
                "candidates must be within 1..=1024",
            ));
        }
        if self.lookahead_frames > MAX_LOOKAHEAD_FRAMES {
            return Err(ParamError::new(
                "lookahead_frames",
                "lookahead_frames must be within 0..=120",
            ));
        }
        if !(self.lambda.is_finite() && self.lambda >= 0.0) {
            return Err(ParamError::new("lambda", "lambda must be finite and >= 0"));
        }
        if self.max_skip_frames > 30 {
            return Err(ParamError::new(
                "max_skip_frames",
                "max_skip_frames must be within 0..=30",
            ));
        }
        if ![8, 12, 16].contains(&self.kd_dim) {
            return Err(ParamError::new("kd_dim", "kd_dim must be 8, 12 or 16"));
        }
        if self.kd_over_fetch == 0 || self.kd_over_fetch > 64 {
            return Err(ParamError::new(
                "kd_over_fetch",
                "kd_over_fetch must be within 1..=64",
            ));
        }
        if !self
            .joint_weights
            .0
            .iter()
            .all(|w| w.is_finite() && *w >= 0.0)
        {
            return Err(ParamError::new(
                "joint_weights",
                "joint_weights must all be finite and >= 0",
            ));
        }
        if self.joint_weights.0.iter().all(|w| *w == 0.0) {
            return Err(ParamError::new(
                "joint_weights",
                "joint_weights must not all be zero",
            ));
        }
        if self.continuation_max_ratio.is_nan() || self.continuation_max_ratio < 1.0 {
            return Err(ParamError::new(
                "continuation_max_ratio",
                "continuation_max_ratio must be >= 1",
            ));
        }
        if !(self.yaw_radius_mm.is_finite() && (0.0..=5000.0).contains(&self.yaw_radius_mm)) {
            return Err(ParamError::new(
                "yaw_radius_mm",
                "yaw_radius_mm must be within 0..=5000",
            ));
        }
        if !(self.twist_radius_mm.is_finite() && (0.0..=5000.0).contains(&self.twist_radius_mm)) {
            return Err(ParamError::new(
                "twist_radius_mm",
                "twist_radius_mm must be within 0..=5000",
            ));
        }
        if !(0.0..=180.0).contains(&self.max_yaw_error_deg) {
            return Err(ParamError::new(
                "max_yaw_error_deg",
                "max_yaw_error_deg must be within 0..=180",
            ));
        }
        if !(self.motion_jump_weight.is_finite() && self.motion_jump_weight >= 0.0) {
            return Err(ParamError::new(
                "motion_jump_weight",
                "motion_jump_weight must be finite and >= 0",
            ));
        }
        if self.max_match_mm.is_nan() || self.max_match_mm <= 0.0 {
            return Err(ParamError::new(
                "max_match_mm",
                "max_match_mm must be > 0 (inf turns it off)",
            ));
        }
        if self.dead_end_frames > 1000 {
            return Err(ParamError::new(
                "dead_end_frames",
                "dead_end_frames must be within 0..=1000",
            ));
        }
        Ok(())
    }

    /// Capacity of one candidate set: N plus the continuation candidates.
    pub fn set_capacity(&self) -> usize {
        self.candidates
            + if self.continuation_candidates {
                self.max_skip_frames as usize + 1
            } else {
                0
            }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_toml_maps_on() {
        assert_eq!(TransferParams::default().validate(), Ok(()));
        let p: TransferParams = toml::from_str(
            "candidates = 40\nmode = \"pose\"\nsearch = \"kdtree\"\n\
             joint_weights = { HandLeft = 0.1, Head = 2.0 }",
        )
        .unwrap();
        assert_eq!(p.candidates, 40);
        assert_eq!(p.mode, FeatureMode::Pose);
        assert_eq!(p.search, SearchMethod::Kdtree);
        assert_eq!(p.joint_weights.get(Joint::HandLeft), 0.1);
        assert_eq!(p.joint_weights.get(Joint::Head), 2.0);
        assert_eq!(p.joint_weights.get(Joint::FootLeft), EXTREMITY_WEIGHT);
        assert_eq!(p.lambda, 100.0);
        let arr = format!("joint_weights = [{}]", vec!["0.5"; 20].join(","));
        let p: TransferParams = toml::from_str(&arr).unwrap();
        assert!(p.joint_weights.0.iter().all(|&w| w == 0.5));
    }

    #[test]
    fn bad_input_is_refused_with_the_field_named() {
        assert!(toml::from_str::<TransferParams>("candidate = 3").is_err());
        let e = toml::from_str::<TransferParams>("joint_weights = { Hand = 1.0 }")
            .unwrap_err()
            .to_string();
        assert!(e.contains("joint_weights"), "{e}");
        assert!(toml::from_str::<TransferParams>("joint_weights = [1.0, 2.0]").is_err());
        let p = TransferParams {
            kd_dim: 10,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("kd_dim"));
        let p = TransferParams {
            lambda: f32::NAN,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("lambda"));
        let p = TransferParams {
            candidates: 0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("candidates"));
    }
}
