//! The native skeleton tracker: Kinect v1 depth frames (millimetres) in, a
//! 20-joint skeleton with per-joint tracking states out, like the Kinect
//! SDK's, so rig A (Kinect depth + colour camera) runs without a foreign
//! tracker process.
//!
//! Stages per frame ([`Tracker::process`]): [`segment`] (background model,
//! foreground, floor removal, components, the shopper's blob by the
//! engagement zone), then by state:
//! * `Learning`: the first `learn_frames` frames build the background (the
//!   scene must be empty), then the floor is fitted;
//! * `Empty`: nobody in the zone; the background keeps learning;
//! * `Waiting`: a shopper is there but not calibrated; [`detect`] looks for
//!   the calibration gesture (both hands above the head);
//! * `Calibrating`: `calibration_frames` frames fit the pose and the bone
//!   lengths together ([`fit`] with the [`model::Shape`] free);
//! * `Tracking`: the pose is fitted to the frame starting from the
//!   prediction (half the last change of each angle, the whole of the
//!   yaw's: turns and spins keep their rate), with the temporal prior, then
//!   each folded arm is tried straightened ([`Fitter::unfold_arms`]); the
//!   yaw is continuous and unlimited, so a spin is followed through the
//!   back view instead of being folded onto the mirrored facing; a fit whose
//!   inlier share or silhouette agreement is poor for `bad_frames_to_lose`
//!   frames in a row is a loss;
//! * `Lost`: every frame re-detects the extremities and fits once from
//!   them with the calibrated shape, the hypotheses taking turns frame by
//!   frame: the last heading first, then facing the sensor, then the last
//!   heading's mirror (half a turn on); a good fit is a recovery (no new
//!   calibration). A shopper gone for `forget_after_ms` is forgotten.
//!
//! Output: a skeleton only while `Tracking`; a joint is `Tracked` when its
//! capsule is supported by depth points, `Inferred` otherwise (occluded or
//! out of view).
//!
//! Invariants: every buffer is sized in [`Tracker::new`]; `process`
//! allocates nothing (a test in `tests/alloc.rs`); a frame of the wrong
//! size is an error, never a panic. The tracker never writes files.

pub mod detect;
pub mod eval;
pub mod fit;
pub mod mirror;
pub mod model;
pub mod recording;
pub mod segment;

pub use detect::{Extremities, Geodesic};
pub use fit::{FitParams, FitStats, Fitter};
pub use model::{Pose, Shape};
pub use recording::{DepthRecording, TrackerSource};
pub use segment::{SegmentParams, Segmenter};

use crate::config::raw::EngagementSection;
use crate::skeleton::{Intrinsics, JOINT_COUNT, JointState, Skeleton, Vec3};

/// What went wrong in the tracker.
#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    #[error("depth frame holds {got} pixels, the tracker expects {expected}")]
    FrameSize { got: usize, expected: usize },
    #[error("tracker parameter {0}")]
    Invalid(String),
}

/// Share of the last frame's yaw change the prediction carries on (the
/// other angles carry half theirs): a shopper turning in front of the
/// mirror keeps turning at an even rate, and a lagging prediction lets the
/// fit settle on the mirrored facing at the profile views.
const YAW_CARRY: f32 = 1.0;

/// Tracker parameters: `[tracker]` in the configuration.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerParams {
    /// Frames of the empty scene learned before anybody is looked for.
    pub learn_frames: u32,
    /// Frames of the calibration gesture fitted with free bone lengths.
    pub calibration_frames: u32,
    /// Poor fits in a row that count as a loss.
    pub bad_frames_to_lose: u32,
    /// A fit is poor when fewer points than this share lie on the body...
    pub min_inlier_share: f32,
    /// ...or more than this share of the body lies outside the silhouette.
    pub max_outside_share: f32,
    /// A shopper unseen this long is forgotten (with their calibration), ms.
    pub forget_after_ms: f64,
    /// Iterations of a re-detection fit at most (it stops early once
    /// converged, see [`FitParams::converged_share`]).
    pub recovery_iterations: u32,
    pub segment: SegmentParams,
    pub fit: FitParams,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            learn_frames: 15,
            calibration_frames: 6,
            bad_frames_to_lose: 2,
            min_inlier_share: 0.8,
            max_outside_share: 0.2,
            forget_after_ms: 3000.0,
            recovery_iterations: 20,
            segment: SegmentParams::default(),
            fit: FitParams::default(),
        }
    }
}

impl TrackerParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1000).contains(&self.learn_frames) {
            return Err("learn_frames must be 1..=1000".into());
        }
        if !(1..=60).contains(&self.calibration_frames) {
            return Err("calibration_frames must be 1..=60".into());
        }
        if !(1..=30).contains(&self.bad_frames_to_lose) {
            return Err("bad_frames_to_lose must be 1..=30".into());
        }
        if !(0.0..=1.0).contains(&self.min_inlier_share) {
            return Err("min_inlier_share must be 0..=1".into());
        }
        if !(0.0..=1.0).contains(&self.max_outside_share) {
            return Err("max_outside_share must be 0..=1".into());
        }
        if !(self.forget_after_ms >= 0.0 && self.forget_after_ms <= 600_000.0) {
            return Err("forget_after_ms must be 0..=600000".into());
        }
        if !(1..=100).contains(&self.recovery_iterations) {
            return Err("recovery_iterations must be 1..=100".into());
        }
        self.segment
            .validate()
            .map_err(|m| format!("segment.{m}"))?;
        self.fit.validate().map_err(|m| format!("fit.{m}"))
    }
}

/// Where the tracker is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackerState {
    Learning,
    Empty,
    Waiting,
    Calibrating,
    Tracking,
    Lost,
}

impl TrackerState {
    /// Lower-case name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            TrackerState::Learning => "learning",
            TrackerState::Empty => "empty",
            TrackerState::Waiting => "waiting",
            TrackerState::Calibrating => "calibrating",
            TrackerState::Tracking => "tracking",
            TrackerState::Lost => "lost",
        }
    }
}

/// The result of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerOutput {
    pub state: TrackerState,
    /// The shopper's skeleton (while tracking).
    pub skeleton: Option<Skeleton>,
    /// Tracking id of the shopper (new per calibration).
    pub id: u32,
    /// This frame turned a loss into tracking again.
    pub recovered: bool,
    /// This frame lost the shopper.
    pub lost: bool,
    pub stats: FitStats,
}

/// Counters over the tracker's life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrackerCounters {
    pub frames: u64,
    pub calibrations: u32,
    pub losses: u32,
    pub recoveries: u32,
}

/// The tracker of one depth camera.
pub struct Tracker {
    p: TrackerParams,
    zone: EngagementSection,
    seg: Segmenter,
    fitter: Fitter,
    geo: Geodesic,
    points: Vec<Vec3>,
    state: TrackerState,
    pose: Pose,
    prev_pose: Pose,
    shape: Shape,
    calibrated: bool,
    calib_done: u32,
    bad: u32,
    /// Re-detection frames of this loss (picks the hypothesis).
    redetections: u32,
    last_seen_ms: f64,
    last_centroid: Option<Vec3>,
    last_label: Option<u32>,
    id: u32,
    out: TrackerOutput,
    pub counters: TrackerCounters,
}

impl Tracker {
    /// A tracker for depth images of camera `k`; `zone` holds the
    /// engagement rules (who counts as the shopper).
    pub fn new(
        k: Intrinsics,
        p: TrackerParams,
        zone: &EngagementSection,
    ) -> Result<Tracker, TrackerError> {
        p.validate().map_err(TrackerError::Invalid)?;
        Ok(Tracker {
            seg: Segmenter::new(k, p.segment),
            fitter: Fitter::new(p.fit),
            geo: Geodesic::new(k.width, k.height),
            points: Vec::with_capacity(p.fit.max_points),
            zone: zone.clone(),
            state: TrackerState::Learning,
            pose: model::neutral([0.0, 0.0, 2.5]),
            prev_pose: model::neutral([0.0, 0.0, 2.5]),
            shape: Shape::average(1.7),
            calibrated: false,
            calib_done: 0,
            bad: 0,
            redetections: 0,
            last_seen_ms: 0.0,
            last_centroid: None,
            last_label: None,
            id: 0,
            out: TrackerOutput {
                state: TrackerState::Learning,
                skeleton: None,
                id: 0,
                recovered: false,
                lost: false,
                stats: FitStats::default(),
            },
            counters: TrackerCounters::default(),
            p,
        })
    }

    /// The current state.
    pub fn state(&self) -> TrackerState {
        self.state
    }

    /// The calibrated shape (meaningful once calibrated).
    pub fn shape(&self) -> Option<&Shape> {
        self.calibrated.then_some(&self.shape)
    }

    /// The last fitted pose (meaningful while tracking).
    pub fn pose(&self) -> &Pose {
        &self.pose
    }

    /// The segmentation (background, labels, distance transform).
    pub fn segmenter(&self) -> &Segmenter {
        &self.seg
    }

    /// The component label of the last frame's shopper blob.
    pub fn last_label(&self) -> Option<u32> {
        self.last_label
    }

    /// The depth points of the last frame's shopper.
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// Makes the tracker lose the shopper now (as a failed fit would):
    /// the next frames re-detect. For tests and the evaluation's
    /// recovery measurement.
    pub fn force_loss(&mut self) {
        if self.state == TrackerState::Tracking {
            self.state = TrackerState::Lost;
            self.counters.losses += 1;
        }
    }

    fn floor_y_under(&self, x: Vec3) -> Option<f32> {
        self.seg
            .floor
            .map(|f| -(f[0] * x[0] + f[2] * x[2] + f[3]) / f[1].max(1e-3))
    }

    /// Processes one depth frame (millimetres, 0 = no reading) taken at
    /// `t_ms`.
    pub fn process(&mut self, depth_mm: &[u16], t_ms: f64) -> Result<&TrackerOutput, TrackerError> {
        let expected = self.seg.z.len();
        if !self.seg.load(depth_mm) {
            return Err(TrackerError::FrameSize {
                got: depth_mm.len(),
                expected,
            });
        }
        self.counters.frames += 1;
        self.out.recovered = false;
        self.out.lost = false;
        self.out.skeleton = None;
        if self.state == TrackerState::Learning {
            let n = self.seg.learned_frames;
            self.seg.learn(None, 1.0 / (n as f32 + 1.0));
            if self.seg.learned_frames >= self.p.learn_frames {
                self.seg.fit_floor();
                self.state = TrackerState::Empty;
            }
            self.out.state = self.state;
            return Ok(&self.out);
        }
        self.seg.segment();
        self.last_label = None;
        let shopper = matches!(
            self.state,
            TrackerState::Waiting
                | TrackerState::Calibrating
                | TrackerState::Tracking
                | TrackerState::Lost
        );
        let blob = self
            .seg
            .choose(&self.zone, if shopper { self.last_centroid } else { None });
        let Some(mut blob) = blob else {
            if shopper && t_ms - self.last_seen_ms > self.p.forget_after_ms {
                self.state = TrackerState::Empty;
                self.calibrated = false;
                self.last_centroid = None;
            }
            if self.state == TrackerState::Tracking {
                // Out of sight: re-detect when the shopper is back.
                self.state = TrackerState::Lost;
                self.counters.losses += 1;
                self.out.lost = true;
            }
            if self.state == TrackerState::Empty {
                self.seg.learn(None, self.p.segment.update_rate * 5.0);
            }
            self.out.state = self.state;
            return Ok(&self.out);
        };
        self.seg.merge_near(&mut blob, 1.2);
        self.last_seen_ms = t_ms;
        self.last_centroid = Some(blob.centroid);
        self.last_label = Some(blob.label);
        self.seg.sample(&blob, &mut self.points);
        self.seg.distance_transform(&blob, 40);
        match self.state {
            TrackerState::Empty | TrackerState::Waiting | TrackerState::Learning => {
                self.state = if self.calibrated {
                    TrackerState::Lost
                } else {
                    TrackerState::Waiting
                };
                if !self.calibrated {
                    let ex = self.geo.extremities(&self.seg, &blob);
                    // The whole gesture must be in view (hands not cut by the
                    // image's top), or the arms' lengths are not measurable.
                    let in_view = blob.bbox[1] > 1;
                    if ex.is_calibration_pose() && in_view {
                        let floor = self.floor_y_under(blob.centroid).unwrap_or(-0.9);
                        // The head's top (the hands are above it now).
                        let top = ex.head.map_or(blob.top_y, |h| h[1]);
                        let height = (top - floor).clamp(1.3, 2.2);
                        self.shape = Shape::average(height);
                        self.pose = detect::initial_pose(&ex, &self.shape, 0.0, Some(floor));
                        self.calib_done = 0;
                        self.state = TrackerState::Calibrating;
                    }
                }
            }
            _ => {}
        }
        match self.state {
            // Frames where the raised hands leave the view measure nothing.
            TrackerState::Calibrating if blob.bbox[1] <= 1 => {}
            TrackerState::Calibrating => {
                let s0 = Shape::average(self.shape.height);
                let pr = fit::Problem {
                    points: &self.points,
                    seg: &self.seg,
                    prior: None,
                    shape_prior: Some(&s0),
                };
                self.fitter.fit(&pr, &mut self.pose, &mut self.shape, 25);
                self.calib_done += 1;
                if self.calib_done >= self.p.calibration_frames {
                    self.calibrated = true;
                    self.counters.calibrations += 1;
                    self.id = self.id.wrapping_add(1).max(1);
                    self.prev_pose = self.pose;
                    self.state = TrackerState::Tracking;
                    self.bad = 0;
                }
            }
            TrackerState::Tracking => {
                let mut pred = self.pose;
                for (v, x) in pred.iter_mut().enumerate() {
                    let carry = if v == model::YAW { YAW_CARRY } else { 0.5 };
                    *x += carry * (self.pose[v] - self.prev_pose[v]);
                }
                self.prev_pose = self.pose;
                let mut pose = pred;
                let pr = fit::Problem {
                    points: &self.points,
                    seg: &self.seg,
                    prior: Some(&pred),
                    shape_prior: None,
                };
                self.fitter
                    .fit(&pr, &mut pose, &mut self.shape, self.p.fit.iterations);
                self.fitter.unfold_arms(&pr, &mut pose, &self.shape);
                self.pose = pose;
                if self.is_good() {
                    self.bad = 0;
                } else {
                    self.bad += 1;
                    if self.bad >= self.p.bad_frames_to_lose {
                        self.state = TrackerState::Lost;
                        self.counters.losses += 1;
                        self.out.lost = true;
                    }
                }
                self.seg.learn(Some(blob.label), self.p.segment.update_rate);
            }
            TrackerState::Lost => {
                let ex = self.geo.extremities(&self.seg, &blob);
                let floor = self.floor_y_under(blob.centroid);
                // One fit a frame (the frame budget): the hypotheses take
                // turns, the last heading first, then facing the sensor,
                // then the mirror, so a poor first guess costs a frame, not
                // a second fit in the same one.
                let headings = self.recovery_headings();
                let n = headings.iter().flatten().count().max(1);
                let pick = self.redetections as usize % n;
                self.redetections = self.redetections.wrapping_add(1);
                let mut best: Option<(f32, Pose)> = None;
                if let Some(yaw) = headings.into_iter().flatten().nth(pick) {
                    let mut pose = detect::initial_pose(&ex, &self.shape, yaw, floor);
                    let pr = fit::Problem {
                        points: &self.points,
                        seg: &self.seg,
                        prior: None,
                        shape_prior: None,
                    };
                    let e = self.fitter.fit(
                        &pr,
                        &mut pose,
                        &mut self.shape,
                        self.p.recovery_iterations,
                    );
                    if self.is_good() {
                        best = Some((e, pose));
                    }
                }
                if let Some((_, pose)) = best {
                    self.pose = pose;
                    self.prev_pose = pose;
                    self.state = TrackerState::Tracking;
                    self.counters.recoveries += 1;
                    self.out.recovered = true;
                    self.bad = 0;
                    // The next loss starts again at its last heading.
                    self.redetections = 0;
                }
            }
            _ => {}
        }
        self.out.state = self.state;
        self.out.id = self.id;
        self.out.stats = self.fitter.stats;
        if self.state == TrackerState::Tracking {
            let j = model::joints(&self.pose, &self.shape);
            let mut s = Skeleton::tracked(t_ms, j);
            let min_support = (self.points.len() / 100).max(2) as u16;
            for (k, st) in s.states.iter_mut().enumerate().take(JOINT_COUNT) {
                if *st == JointState::Tracked
                    && self.fitter.stats.support[model::JOINT_CAPSULE[k]] < min_support
                {
                    *st = JointState::Inferred;
                }
            }
            self.out.skeleton = Some(s);
        }
        Ok(&self.out)
    }

    /// The headings a re-detection fits from, in order: the last one, the
    /// one facing the sensor (the same number of whole turns as the last
    /// heading, so the yaw stays continuous), and the last heading's
    /// mirror (turned half a turn onwards in the direction of the last
    /// turning). `None`: the same as an earlier one.
    fn recovery_headings(&self) -> [Option<f32>; 3] {
        use std::f32::consts::{PI, TAU};
        let last = self.pose[model::YAW];
        let front = (last / TAU).round() * TAU;
        let turning = self.pose[model::YAW] - self.prev_pose[model::YAW];
        let mirrored = last + if turning < 0.0 { -PI } else { PI };
        let distinct = |y: f32| (y - last).abs() > 0.5;
        [
            Some(last),
            distinct(front).then_some(front),
            distinct(mirrored).then_some(mirrored),
        ]
    }

    fn is_good(&self) -> bool {
        let s = &self.fitter.stats;
        s.inlier_share >= self.p.min_inlier_share && s.outside_share <= self.p.max_outside_share
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{PI, TAU};

    fn tracker() -> Tracker {
        let k = crate::studio::depth::depth_camera(160, 120);
        Tracker::new(k, TrackerParams::default(), &EngagementSection::default()).unwrap()
    }

    #[test]
    fn recovery_headings_keep_the_turns_and_try_the_mirror_onwards() {
        let mut t = tracker();
        // Two turns and a bit into a spin to the left.
        t.prev_pose[model::YAW] = 2.0 * TAU + 0.3;
        t.pose[model::YAW] = 2.0 * TAU + 0.45;
        let h = t.recovery_headings();
        assert_eq!(h[0], Some(2.0 * TAU + 0.45));
        // Within 0.5 rad of the front: the same hypothesis as the last one.
        assert_eq!(h[1], None);
        assert!((h[2].unwrap() - (2.0 * TAU + 0.45 + PI)).abs() < 1e-5);
        // Turning the other way, seen from the side.
        t.prev_pose[model::YAW] = -TAU - 1.4;
        t.pose[model::YAW] = -TAU - 1.6;
        let h = t.recovery_headings();
        assert!((h[1].unwrap() + TAU).abs() < 1e-5, "{h:?}");
        assert!((h[2].unwrap() - (-TAU - 1.6 - PI)).abs() < 1e-5, "{h:?}");
    }

    #[test]
    fn the_yaw_has_no_limit() {
        let (lo, hi) = model::limits()[model::YAW];
        assert!(lo.is_infinite() && hi.is_infinite(), "{lo} {hi}");
    }
}
