//! The native skeleton tracker: Kinect v1 depth frames (millimetres) in, a
//! 20-joint skeleton with per-joint tracking states out, like the Kinect
//! SDK's, so rig A (Kinect depth + colour camera) runs without a foreign
//! tracker process.
//!
//! Stages per frame ([`Tracker::process`]): [`segment`] (floor plane,
//! components by depth, the person-like blob in the engagement zone, an
//! online background model as a help), then by state:
//! * `Learning`: no floor plane found yet (nobody can be told from the
//!   furniture); no empty room is needed, the floor is fitted to the frame;
//! * `Empty`: nobody person-shaped in the zone;
//! * `Waiting`: a person-shaped blob is in the zone; after `lock_frames`
//!   frames in a row (temporal persistence) one fit from its extremities
//!   ([`detect`]) with the average shape of its measured height locks on
//!   when good (facing the sensor, the next try facing away). No gesture
//!   is needed; the calibration gesture (both hands above the head), when
//!   seen before the lock, goes through `Calibrating` instead;
//! * `Calibrating`: `calibration_frames` frames fit the pose and the bone
//!   lengths together ([`fit`] with the [`model::Shape`] free);
//! * `Tracking`: the pose is fitted to the frame starting from the
//!   prediction (half the last change of each angle, the whole of the
//!   yaw's: turns and spins keep their rate), with the temporal prior
//!   (widened with the frame interval: 15 frames/s moves twice as far),
//!   then each folded arm is tried straightened ([`Fitter::unfold_arms`]);
//!   the bone lengths are refined online on a few early frames and on the
//!   gesture's frames when the shopper does it. An arm lying mostly outside
//!   the silhouette is lost: it is re-aimed at a silhouette extremity in
//!   its reach and kept where that lowers the energy, and its joints are
//!   reported inferred while lost; the rest of the skeleton stays tracked.
//!   Only a fit whose inlier share or torso silhouette agreement is poor
//!   for `bad_frames_to_lose` frames in a row is a loss;
//! * `Lost`: every frame re-detects the extremities and fits once from
//!   them with the shopper's shape, the hypotheses taking turns frame by
//!   frame: the last heading first, then facing the sensor, then the last
//!   heading's mirror (half a turn on); a good fit is a recovery (no new
//!   lock). A shopper gone for `forget_after_ms` is forgotten.
//!
//! Mirror-image frames (`mirrored`) are flipped back on loading; a sensor
//! tilted by a few degrees is handled by the floor plane (heights are
//! measured from it) and the spine and leg angles.
//!
//! Output: a skeleton only while `Tracking`; a joint is `Tracked` when its
//! capsule is supported by depth points, `Inferred` otherwise (occluded or
//! out of view).
//!
//! Invariants: every buffer is sized in [`Tracker::new`]; `process`
//! allocates nothing (a test in `tests/alloc.rs`); a frame of the wrong
//! size is an error, never a panic. The tracker never writes files.

pub mod detect;
pub mod fit;
pub mod model;
pub mod recording;
pub mod segment;

pub use detect::{Extremities, Geodesic};
pub use fit::{FitParams, FitStats, Fitter};
pub use model::{PoseVector, Shape};
pub use recording::{DepthRecording, TrackerSource};
pub use segment::{SegmentParams, Segmenter};

use crate::skeleton::zone::EngagementZone;
use crate::skeleton::{Intrinsics, JOINT_COUNT, Joint, JointState, Skeleton, Vec3};
use crate::util::param::ParamError;

/// What went wrong in the tracker.
#[derive(Debug, thiserror::Error)]
pub enum TrackerError {
    #[error("depth frame holds {got} pixels, the tracker expects {expected}")]
    FrameSize { got: usize, expected: usize },
    #[error("tracker parameter {0}")]
    Invalid(ParamError),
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
    /// Frames a depth reading must hold still, outside any person, before
    /// it becomes background (no empty room is needed at start).
    pub learn_frames: u32,
    /// Frames of the (optional) calibration gesture fitted with free bone
    /// lengths.
    pub calibration_frames: u32,
    /// Poor fits in a row that count as a loss.
    pub bad_frames_to_lose: u32,
    /// A fit is poor when fewer points than this share lie on the body...
    pub min_inlier_share: f32,
    /// ...or more than this share of the torso and head lies outside the
    /// silhouette (a limb outside it is re-detected, not a loss).
    pub max_outside_share: f32,
    /// A shopper unseen this long is forgotten (with their shape), ms.
    pub forget_after_ms: f64,
    /// Iterations of a lock or re-detection fit at most (it stops early
    /// once converged, see [`FitParams::converged_share`]).
    pub recovery_iterations: u32,
    /// Lock onto a standing person without the calibration gesture (the
    /// shape from the average of the measured height, refined online).
    pub lock_without_gesture: bool,
    /// Frames in a row a person-like blob must be seen in the engagement
    /// zone before a lock is tried (temporal persistence).
    pub lock_frames: u32,
    /// Online shape refinement: the first `refine_frames` frames of every
    /// `refine_every` tracking frames fit the bone lengths too (held to
    /// the average shape of the measured height); 0 turns it off.
    pub refine_frames: u32,
    pub refine_every: u32,
    /// The depth frames are mirror images (`u = cx + f x / z`, as some
    /// recording tools write them); a recording's `depth.toml` overrides it.
    pub mirrored: bool,
    pub segment: SegmentParams,
    pub fit: FitParams,
}

impl Default for TrackerParams {
    fn default() -> Self {
        TrackerParams {
            learn_frames: 45,
            calibration_frames: 6,
            bad_frames_to_lose: 2,
            min_inlier_share: 0.7,
            max_outside_share: 0.2,
            forget_after_ms: 3000.0,
            recovery_iterations: 20,
            lock_without_gesture: true,
            lock_frames: 3,
            refine_frames: 10,
            refine_every: 3,
            mirrored: false,
            segment: SegmentParams::default(),
            fit: FitParams::default(),
        }
    }
}

impl TrackerParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=1000).contains(&self.learn_frames) {
            return Err(ParamError::new(
                "learn_frames",
                "learn_frames must be 1..=1000",
            ));
        }
        if !(1..=60).contains(&self.calibration_frames) {
            return Err(ParamError::new(
                "calibration_frames",
                "calibration_frames must be 1..=60",
            ));
        }
        if !(1..=30).contains(&self.bad_frames_to_lose) {
            return Err(ParamError::new(
                "bad_frames_to_lose",
                "bad_frames_to_lose must be 1..=30",
            ));
        }
        if !(0.0..=1.0).contains(&self.min_inlier_share) {
            return Err(ParamError::new(
                "min_inlier_share",
                "min_inlier_share must be 0..=1",
            ));
        }
        if !(0.0..=1.0).contains(&self.max_outside_share) {
            return Err(ParamError::new(
                "max_outside_share",
                "max_outside_share must be 0..=1",
            ));
        }
        if !(self.forget_after_ms >= 0.0 && self.forget_after_ms <= 600_000.0) {
            return Err(ParamError::new(
                "forget_after_ms",
                "forget_after_ms must be 0..=600000",
            ));
        }
        if !(1..=100).contains(&self.recovery_iterations) {
            return Err(ParamError::new(
                "recovery_iterations",
                "recovery_iterations must be 1..=100",
            ));
        }
        if !(1..=60).contains(&self.lock_frames) {
            return Err(ParamError::new("lock_frames", "lock_frames must be 1..=60"));
        }
        if self.refine_frames > 1000 {
            return Err(ParamError::new(
                "refine_frames",
                "refine_frames must be 0..=1000",
            ));
        }
        if !(1..=100).contains(&self.refine_every) {
            return Err(ParamError::new(
                "refine_every",
                "refine_every must be 1..=100",
            ));
        }
        // The messages name the key from `[tracker]` as well.
        let nested = |table: &str, e: ParamError| ParamError {
            msg: format!("{table}.{}", e.msg),
            ..e.within(table)
        };
        self.segment.validate().map_err(|e| nested("segment", e))?;
        self.fit.validate().map_err(|e| nested("fit", e))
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
    /// Tracking id of the shopper (new per lock).
    pub id: u32,
    /// This frame turned a loss into tracking again.
    pub recovered: bool,
    /// This frame lost the shopper.
    pub lost: bool,
    /// Arms (left, right) lost this frame (their joints inferred) and
    /// re-detected this frame.
    pub arm_lost: [bool; 2],
    pub arm_redetected: [bool; 2],
    pub stats: FitStats,
}

/// Counters over the tracker's life.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrackerCounters {
    pub frames: u64,
    /// Locks onto a new shopper (with or without the gesture).
    pub calibrations: u32,
    /// Of those, locks with the calibration gesture.
    pub gesture_calibrations: u32,
    pub losses: u32,
    pub recoveries: u32,
    /// Arms re-detected from the silhouette's extremities.
    pub arm_redetections: u32,
}

/// The tracker of one depth camera.
pub struct Tracker {
    p: TrackerParams,
    zone: EngagementZone,
    seg: Segmenter,
    fitter: Fitter,
    geo: Geodesic,
    points: Vec<Vec3>,
    state: TrackerState,
    pose: PoseVector,
    prev_pose: PoseVector,
    shape: Shape,
    calibrated: bool,
    calib_done: u32,
    /// Calibration-gesture frames still to fit with free bone lengths
    /// while tracking, and whether this shopper did the gesture already.
    calib_left: u32,
    gesture_done: bool,
    /// Tracking frames since the lock (picks the refinement frames).
    tracked_frames: u32,
    bad: u32,
    /// Re-detection frames of this loss (picks the hypothesis).
    redetections: u32,
    /// Frames in a row with a person-like blob (before a lock), lock fits tried.
    candidate_frames: u32,
    lock_attempts: u32,
    frames_since_floor: u32,
    last_t_ms: Option<f64>,
    last_seen_ms: f64,
    last_centroid: Option<Vec3>,
    last_label: Option<u32>,
    id: u32,
    out: TrackerOutput,
    pub counters: TrackerCounters,
}

/// Frames between floor refits while nobody is tracked.
const FLOOR_REFIT_FRAMES: u32 = 90;

impl Tracker {
    /// A tracker for depth images of camera `k`; `zone` holds the
    /// engagement rules (who counts as the shopper).
    pub fn new(
        k: Intrinsics,
        p: TrackerParams,
        zone: &EngagementZone,
    ) -> Result<Tracker, TrackerError> {
        p.validate().map_err(TrackerError::Invalid)?;
        let mut sp = p.segment;
        sp.stable_frames = p.learn_frames;
        Ok(Tracker {
            seg: Segmenter::new(k, sp),
            fitter: Fitter::new(p.fit),
            geo: Geodesic::new(k.width, k.height),
            points: Vec::with_capacity(p.fit.max_points),
            zone: *zone,
            state: TrackerState::Learning,
            pose: model::neutral([0.0, 0.0, 2.5]),
            prev_pose: model::neutral([0.0, 0.0, 2.5]),
            shape: Shape::average(1.7),
            calibrated: false,
            calib_done: 0,
            calib_left: 0,
            gesture_done: false,
            tracked_frames: 0,
            bad: 0,
            redetections: 0,
            candidate_frames: 0,
            lock_attempts: 0,
            frames_since_floor: 0,
            last_t_ms: None,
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
                arm_lost: [false; 2],
                arm_redetected: [false; 2],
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

    /// The parameters.
    pub fn params(&self) -> &TrackerParams {
        &self.p
    }

    /// The shopper's shape (meaningful once locked).
    pub fn shape(&self) -> Option<&Shape> {
        self.calibrated.then_some(&self.shape)
    }

    /// The last fitted pose (meaningful while tracking).
    pub fn pose(&self) -> &PoseVector {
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
        if !self.seg.load_oriented(depth_mm, self.p.mirrored) {
            return Err(TrackerError::FrameSize {
                got: depth_mm.len(),
                expected,
            });
        }
        self.counters.frames += 1;
        self.out.recovered = false;
        self.out.lost = false;
        self.out.arm_lost = [false; 2];
        self.out.arm_redetected = [false; 2];
        self.out.skeleton = None;
        // The temporal prior widens with the frame interval (15 frames/s).
        let dt = self
            .last_t_ms
            .map_or(1000.0 / 30.0, |t0| (t_ms - t0).clamp(1.0, 250.0));
        self.last_t_ms = Some(t_ms);
        self.fitter.prior_scale = (dt * 30.0 / 1000.0).clamp(1.0, 3.0) as f32;
        let tracking_now = matches!(
            self.state,
            TrackerState::Tracking | TrackerState::Calibrating
        );
        self.frames_since_floor = self.frames_since_floor.saturating_add(1);
        let refit = self.seg.floor.is_none()
            || (!tracking_now && self.frames_since_floor >= FLOOR_REFIT_FRAMES);
        if refit && self.seg.fit_floor() {
            self.frames_since_floor = 0;
        }
        self.seg.segment();
        if self.seg.floor.is_none() {
            // No floor: nobody can be told from the furniture yet.
            self.seg.learn(None, self.p.segment.update_rate * 5.0);
            self.state = TrackerState::Learning;
            self.out.state = self.state;
            return Ok(&self.out);
        }
        if self.state == TrackerState::Learning {
            self.state = if self.calibrated {
                TrackerState::Lost
            } else {
                TrackerState::Empty
            };
        }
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
            self.candidate_frames = 0;
            if shopper && t_ms - self.last_seen_ms > self.p.forget_after_ms {
                self.state = TrackerState::Empty;
                self.calibrated = false;
                self.last_centroid = None;
            }
            if self.state == TrackerState::Waiting {
                self.state = TrackerState::Empty;
                self.last_centroid = None;
            }
            if matches!(
                self.state,
                TrackerState::Tracking | TrackerState::Calibrating
            ) {
                // Out of sight: re-detect when the shopper is back.
                self.state = TrackerState::Lost;
                self.counters.losses += 1;
                self.out.lost = true;
            }
            self.seg.learn(None, self.p.segment.update_rate * 5.0);
            self.out.state = self.state;
            return Ok(&self.out);
        };
        self.seg.merge_near(&mut blob, 1.2);
        self.last_seen_ms = t_ms;
        let moved = self
            .last_centroid
            .is_none_or(|c| crate::skeleton::math::dist(c, blob.centroid) > 0.3);
        self.last_centroid = Some(blob.centroid);
        self.last_label = Some(blob.label);
        self.seg.sample(&blob, &mut self.points);
        self.seg.distance_transform(&blob, 40);
        if matches!(self.state, TrackerState::Empty | TrackerState::Waiting) {
            if self.calibrated {
                self.state = TrackerState::Lost;
            } else {
                self.state = TrackerState::Waiting;
                self.candidate_frames = if blob.person && !moved {
                    self.candidate_frames + 1
                } else {
                    u32::from(blob.person)
                };
                self.try_lock(&blob);
            }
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
                    self.gesture_done = true;
                    self.start_tracking();
                    self.counters.gesture_calibrations += 1;
                }
            }
            TrackerState::Tracking => self.track(&blob),
            TrackerState::Lost => self.redetect(&blob),
            _ => {}
        }
        if self.state == TrackerState::Tracking {
            self.seg.learn(Some(blob.label), self.p.segment.update_rate);
        } else {
            self.seg
                .learn(Some(blob.label), self.p.segment.update_rate * 5.0);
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
            for (side, arm) in [
                [Joint::ElbowLeft, Joint::WristLeft, Joint::HandLeft],
                [Joint::ElbowRight, Joint::WristRight, Joint::HandRight],
            ]
            .iter()
            .enumerate()
            {
                if self.out.arm_lost[side] {
                    for j in arm {
                        s.states[j.index()] = JointState::Inferred;
                    }
                }
            }
            self.out.skeleton = Some(s);
        }
        Ok(&self.out)
    }

    /// A person-like blob in the zone, not locked yet: the calibration
    /// gesture starts the calibration (bone lengths measured); otherwise,
    /// once the blob has persisted `lock_frames` frames, one fit from its
    /// extremities with the average shape of its measured height (facing
    /// the sensor, and on the next try facing away) locks when good.
    fn try_lock(&mut self, blob: &segment::Blob) {
        let ex = self.geo.extremities(&self.seg, blob);
        let floor = self.floor_y_under(blob.centroid);
        // The whole gesture must be in view (hands not cut by the image's
        // top), or the arms' lengths are not measurable.
        if ex.is_calibration_pose() && blob.bbox[1] > 1 {
            let fl = floor.unwrap_or(-0.9);
            // The head's top (the hands are above it now).
            let top = ex.head.map_or(blob.top_y, |h| h[1]);
            let height = (top - fl).clamp(1.3, 2.2);
            self.shape = Shape::average(height);
            self.pose = detect::initial_pose(&ex, &self.shape, 0.0, Some(fl));
            self.calib_done = 0;
            self.state = TrackerState::Calibrating;
            return;
        }
        if !self.p.lock_without_gesture
            || !blob.person
            || self.candidate_frames < self.p.lock_frames
        {
            return;
        }
        let height = blob.top_h.clamp(1.3, 2.2);
        let shape = Shape::average(height);
        let yaw = if self.lock_attempts.is_multiple_of(2) {
            0.0
        } else {
            std::f32::consts::PI
        };
        self.lock_attempts = self.lock_attempts.wrapping_add(1);
        let mut pose = detect::initial_pose(&ex, &shape, yaw, floor);
        let mut sh = shape;
        let pr = fit::Problem {
            points: &self.points,
            seg: &self.seg,
            prior: None,
            shape_prior: None,
        };
        self.fitter
            .fit(&pr, &mut pose, &mut sh, self.p.recovery_iterations);
        if self.is_good() {
            self.shape = shape;
            self.pose = pose;
            self.gesture_done = false;
            self.start_tracking();
        }
    }

    fn start_tracking(&mut self) {
        self.calibrated = true;
        self.counters.calibrations += 1;
        self.id = self.id.wrapping_add(1).max(1);
        self.prev_pose = self.pose;
        self.state = TrackerState::Tracking;
        self.bad = 0;
        self.tracked_frames = 0;
        self.lock_attempts = 0;
        self.candidate_frames = 0;
        self.calib_left = 0;
    }

    /// One tracking frame: the fit from the prediction (with the bone
    /// lengths free on refinement and gesture frames), the arm unfolding,
    /// the re-detection of lost arms, and the loss test on the torso.
    fn track(&mut self, blob: &segment::Blob) {
        let mut pred = self.pose;
        for (v, x) in pred.iter_mut().enumerate() {
            let carry = if v == model::YAW { YAW_CARRY } else { 0.5 };
            *x += carry * (self.pose[v] - self.prev_pose[v]);
        }
        self.prev_pose = self.pose;
        let mut pose = pred;
        self.tracked_frames = self.tracked_frames.saturating_add(1);
        let gesture = self.calib_left > 0 && blob.bbox[1] > 1;
        let refine = gesture
            || (self.tracked_frames <= self.p.refine_frames * self.p.refine_every
                && self.tracked_frames.is_multiple_of(self.p.refine_every));
        let s0 = Shape::average(self.shape.height);
        let pr = fit::Problem {
            points: &self.points,
            seg: &self.seg,
            prior: Some(&pred),
            shape_prior: refine.then_some(&s0),
        };
        let iterations = if gesture { 25 } else { self.p.fit.iterations };
        let mut shape = self.shape;
        self.fitter.fit(&pr, &mut pose, &mut shape, iterations);
        let pr = fit::Problem {
            shape_prior: None,
            ..pr
        };
        self.fitter.unfold_arms(&pr, &mut pose, &shape);
        self.shape = shape;
        self.calib_left = self.calib_left.saturating_sub(1);
        // Lost arms: re-aimed at the silhouette's extremities.
        let lost = self.lost_arms();
        if lost != [false; 2] {
            let found = self.redetect_arms(blob, &pred, &mut pose, lost);
            let now = self.lost_arms();
            for s in 0..2 {
                self.out.arm_redetected[s] = found[s];
                self.out.arm_lost[s] = now[s];
                if found[s] {
                    self.counters.arm_redetections += 1;
                }
            }
        }
        self.pose = pose;
        // The calibration gesture while tracking refines the bone lengths.
        if !self.gesture_done && blob.bbox[1] > 1 {
            let j = model::joints(&self.pose, &self.shape);
            let head = j[Joint::Head.index()][1];
            if j[Joint::HandLeft.index()][1] > head + 0.05
                && j[Joint::HandRight.index()][1] > head + 0.05
            {
                self.gesture_done = true;
                self.calib_left = self.p.calibration_frames;
                self.counters.gesture_calibrations += 1;
            }
        }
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
    }

    /// Arms whose capsules lie mostly outside the silhouette (at least
    /// three of their six axis samples).
    fn lost_arms(&self) -> [bool; 2] {
        let o = &self.fitter.stats.outside;
        [o[3] + o[5] >= 3, o[4] + o[6] >= 3]
    }

    /// Re-aims each lost arm at the silhouette's extremity that fits it
    /// (within its reach of the shoulder, away from the head, the feet and
    /// the other hand), fits a few iterations from there, and keeps the
    /// change where the energy (without the temporal prior) is lower.
    /// Returns the arms changed; [`Fitter::stats`] is left for `pose`.
    fn redetect_arms(
        &mut self,
        blob: &segment::Blob,
        pred: &PoseVector,
        pose: &mut PoseVector,
        lost: [bool; 2],
    ) -> [bool; 2] {
        let ex = self.geo.extremities(&self.seg, blob);
        let mut found = [false; 2];
        let free = fit::Problem {
            points: &self.points,
            seg: &self.seg,
            prior: None,
            shape_prior: None,
        };
        for s in 0..2 {
            if !lost[s] {
                continue;
            }
            let j = model::joints(pose, &self.shape);
            let (sh, hand, other) = if s == 0 {
                (Joint::ShoulderLeft, Joint::HandLeft, Joint::HandRight)
            } else {
                (Joint::ShoulderRight, Joint::HandRight, Joint::HandLeft)
            };
            let shoulder = j[sh.index()];
            let reach = self.shape.upper_arm + self.shape.forearm + self.shape.hand + 0.1;
            let head = j[Joint::Head.index()];
            let hip = j[Joint::HipCenter.index()];
            let d = crate::skeleton::math::dist;
            let target = ex.raw[..ex.count]
                .iter()
                .copied()
                .filter(|&e| {
                    d(e, shoulder) <= reach
                        && d(e, shoulder) > 0.25
                        && d(e, head) > 0.15
                        && e[1] > hip[1] - 0.35
                        && (lost[1 - s] || d(e, j[other.index()]) > 0.2)
                })
                .min_by(|a, b| d(*a, j[hand.index()]).total_cmp(&d(*b, j[hand.index()])));
            let Some(target) = target else { continue };
            let e0 = self.fitter.evaluate(&free, pose, &self.shape);
            let mut cand = *pose;
            detect::aim_arm(&mut cand, &self.shape, s, target);
            // The prediction with this arm where the extremity puts it.
            let mut prior = *pred;
            for v in [model::UPPER_ARM, model::FOREARM] {
                prior[v + 2 * s] = cand[v + 2 * s];
                prior[v + 2 * s + 1] = cand[v + 2 * s + 1];
            }
            let pr = fit::Problem {
                prior: Some(&prior),
                ..free
            };
            let mut shape = self.shape;
            self.fitter.fit(&pr, &mut cand, &mut shape, 4);
            let e1 = self.fitter.evaluate(&free, &cand, &self.shape);
            if e1 < e0 {
                *pose = cand;
                found[s] = true;
            }
        }
        // Statistics of the pose kept.
        self.fitter.evaluate(&free, pose, &self.shape);
        found
    }

    /// One re-detection frame: the extremities, one fit from them with
    /// the shopper's shape, the hypotheses taking turns frame by frame:
    /// the last heading first, then facing the sensor, then the last
    /// heading's mirror (half a turn on), so a poor first guess costs a
    /// frame, not a second fit in the same one.
    fn redetect(&mut self, blob: &segment::Blob) {
        let ex = self.geo.extremities(&self.seg, blob);
        let floor = self.floor_y_under(blob.centroid);
        let headings = self.recovery_headings();
        let n = headings.iter().flatten().count().max(1);
        let pick = self.redetections as usize % n;
        self.redetections = self.redetections.wrapping_add(1);
        let Some(yaw) = headings.into_iter().flatten().nth(pick) else {
            return;
        };
        let mut pose = detect::initial_pose(&ex, &self.shape, yaw, floor);
        let pr = fit::Problem {
            points: &self.points,
            seg: &self.seg,
            prior: None,
            shape_prior: None,
        };
        self.fitter
            .fit(&pr, &mut pose, &mut self.shape, self.p.recovery_iterations);
        if self.is_good() {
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

    /// A fit explains the frame: enough of the points lie on the body and
    /// the torso and head lie inside the silhouette (limbs may not).
    fn is_good(&self) -> bool {
        let s = &self.fitter.stats;
        s.inlier_share >= self.p.min_inlier_share
            && s.torso_outside_share <= self.p.max_outside_share
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{PI, TAU};

    fn tracker() -> Tracker {
        let k = crate::hw::kinect::depth_camera(160, 120);
        Tracker::new(k, TrackerParams::default(), &EngagementZone::default()).unwrap()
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
