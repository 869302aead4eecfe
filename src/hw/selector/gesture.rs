//! Gestures from the shopper's own skeleton, for shoppers who stand back
//! from any button: a hand swipe at chest height steps to the next or the
//! previous garment, and both hands raised above the head and held for
//! about a second means "start".
//!
//! Direction, and the mirror: the screen is a mirror, so the shopper sees
//! their right hand on their right. A swipe toward the shopper's *own
//! right* (Kinect +x: ShoulderRight has the larger x) is [`Gesture::Next`],
//! toward their own left [`Gesture::Previous`]: in the mirror the hand
//! moves rightwards, the way a left-to-right list steps forward. Either hand
//! may swipe.
//!
//! Measurement frame: hand positions are taken relative to ShoulderCenter
//! and projected onto the shopper's own shoulder axis (lateral `u`) and its
//! horizontal normal (forward `w`, toward the sensor), so walking sideways
//! moves nothing and turning to look at oneself (the commonest fitting
//! movement) barely moves a hand that turns with the torso. Heights are
//! fractions of the torso length (HipCenter to ShoulderCenter) above the
//! hip, so tall and short shoppers get the same band.
//!
//! A swipe is a stroke from rest to rest: the hand is still (slower than
//! `rest_speed_mps`) for `rest_before_ms`, moves, and stops moving sideways
//! for [`END_REST_SAMPLES`] frames (it may already be dropping), all
//! inside the chest band, in front of
//! the body, with the shoulders facing the sensor. The stroke counts when
//! it lasted between `swipe_min_ms` and `swipe_max_ms`, travelled at least
//! `swipe_min_distance_m` along `u` at an average of at least
//! `swipe_min_speed_mps`, without turning back along the way (at most
//! `swipe_max_reversal_m` against its direction: tolerates jitter, not a
//! there-and-back), with little vertical or forward
//! travel (at most `swipe_max_off_axis` of the lateral distance), and with a
//! still torso (shoulders turning at most `max_torso_turn_deg`, moving at
//! most `max_body_travel_m`). Those last rules are what the real recordings
//! taught: in punches, kicks and dancing the hand crosses the chest just as
//! fast, but it never starts and ends at rest, and the torso swings with it
//! (the PRECOG test reports what remains). A single step faster than
//! `max_hand_speed_mps` is a tracking glitch and aborts the stroke.
//!
//! Hysteresis: after a swipe the hand must come to rest before another
//! stroke can begin, and no gesture fires within `cooldown_ms` (0.7 s) of
//! the previous one, which swallows the return stroke. The raise fires once
//! per raise: the hands must come down below the head before it can fire
//! again; dropouts shorter than `raise_grace_ms` do not break a hold.
//!
//! Invariants: off by default ([`GestureParams::enabled`]);
//! [`GestureDetector::update`] allocates nothing (a few fixed-size samples
//! per hand) and never panics on any skeleton (untracked, inferred or
//! non-finite joints only abort strokes).

use crate::util::param::ParamError;
use serde::Deserialize;

use crate::hw::SelectorAction;
use crate::skeleton::{Joint, JointState, Skeleton};

/// Consecutive slow frames that end a stroke.
pub const END_REST_SAMPLES: u32 = 3;
/// Largest gap between two samples of one stroke, ms; a longer gap (lost
/// tracking, dropped frames) aborts the stroke.
const MAX_SAMPLE_GAP_MS: f64 = 200.0;
/// Narrowest plausible shoulder width, metres (narrower: shoulders
/// mis-tracked or the shopper stands side-on).
const MIN_SHOULDER_WIDTH_M: f32 = 0.15;
/// Shortest plausible torso (HipCenter to ShoulderCenter), metres.
const MIN_TORSO_M: f32 = 0.2;

/// A recognised gesture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Gesture {
    /// Swipe toward the shopper's own right.
    Next,
    /// Swipe toward the shopper's own left.
    Previous,
    /// Both hands above the head, held.
    Start,
}

impl Gesture {
    /// The selector action of a swipe; `None` for [`Gesture::Start`] (the
    /// pipeline's business: leave the attract screen).
    pub fn action(self) -> Option<SelectorAction> {
        match self {
            Gesture::Next => Some(SelectorAction::Next),
            Gesture::Previous => Some(SelectorAction::Previous),
            Gesture::Start => None,
        }
    }
}

/// Gesture thresholds. Config section `[selector.gestures]`.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GestureParams {
    /// Recognise gestures at all. Default false.
    pub enabled: bool,
    /// Lateral travel of a swipe, metres. Default 0.30.
    pub swipe_min_distance_m: f32,
    /// Average lateral speed of a swipe, m/s. Default 0.6.
    pub swipe_min_speed_mps: f32,
    /// Shortest swipe, ms (shorter is a glitch or a punch). Default 150.
    pub swipe_min_ms: f32,
    /// Longest swipe, ms. Default 900.
    pub swipe_max_ms: f32,
    /// Largest lateral pull-back against the swipe's direction during the
    /// stroke, metres (Kinect jitter is about 0.01). Default 0.06.
    pub swipe_max_reversal_m: f32,
    /// Vertical and forward travel allowed, as a fraction of the lateral
    /// distance. Default 0.6.
    pub swipe_max_off_axis: f32,
    /// Chest band, lower edge, in torso lengths above HipCenter. Default 0.45.
    pub band_low: f32,
    /// Chest band, upper edge, in torso lengths above HipCenter. Default 1.25.
    pub band_high: f32,
    /// How far in front of the shoulders a swiping hand must be, metres.
    /// Default 0.12.
    pub min_reach_m: f32,
    /// Largest turn of the shoulders away from the sensor, degrees, for
    /// swipes (a turned shopper is looking at themselves). Default 40.
    pub max_turn_deg: f32,
    /// Largest shoulder turn during a swipe, degrees. Default 20.
    pub max_torso_turn_deg: f32,
    /// Largest ShoulderCenter travel during a swipe, metres. Default 0.12.
    pub max_body_travel_m: f32,
    /// A hand slower than this is at rest, m/s (over two frames). Default 0.5.
    pub rest_speed_mps: f32,
    /// Rest before a stroke, ms. Default 100.
    pub rest_before_ms: f32,
    /// A hand step faster than this is a tracking glitch, m/s. Default 6.
    pub max_hand_speed_mps: f32,
    /// How far above the head both hands must be for "start", metres.
    /// Default 0.05.
    pub raise_margin_m: f32,
    /// How long both hands must stay raised, ms. Default 1000.
    pub raise_hold_ms: f32,
    /// Tracking dropouts tolerated while holding, ms. Default 150.
    pub raise_grace_ms: f32,
    /// No gesture within this time of the previous one, ms. Default 700.
    pub cooldown_ms: f32,
}

impl Default for GestureParams {
    fn default() -> Self {
        GestureParams {
            enabled: false,
            swipe_min_distance_m: 0.30,
            swipe_min_speed_mps: 0.6,
            swipe_min_ms: 150.0,
            swipe_max_ms: 900.0,
            swipe_max_reversal_m: 0.06,
            swipe_max_off_axis: 0.6,
            band_low: 0.45,
            band_high: 1.25,
            min_reach_m: 0.12,
            max_turn_deg: 40.0,
            max_torso_turn_deg: 20.0,
            max_body_travel_m: 0.12,
            rest_speed_mps: 0.5,
            rest_before_ms: 100.0,
            max_hand_speed_mps: 6.0,
            raise_margin_m: 0.05,
            raise_hold_ms: 1000.0,
            raise_grace_ms: 150.0,
            cooldown_ms: 700.0,
        }
    }
}

impl GestureParams {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if !(pos(self.swipe_min_distance_m) && self.swipe_min_distance_m <= 2.0) {
            return Err(ParamError::new(
                "swipe_min_distance_m",
                "swipe_min_distance_m must be within (0, 2]",
            ));
        }
        if !(pos(self.swipe_min_speed_mps) && self.swipe_min_speed_mps <= 10.0) {
            return Err(ParamError::new(
                "swipe_min_speed_mps",
                "swipe_min_speed_mps must be within (0, 10]",
            ));
        }
        if !nonneg(self.swipe_min_ms) {
            return Err(ParamError::new(
                "swipe_min_ms",
                "swipe_min_ms must be at least 0",
            ));
        }
        if !(self.swipe_max_ms > self.swipe_min_ms && self.swipe_max_ms <= 3000.0) {
            return Err(ParamError::new(
                "swipe_max_ms",
                "swipe_max_ms must be above swipe_min_ms and at most 3000",
            ));
        }
        if !(self.swipe_max_reversal_m.is_finite()
            && self.swipe_max_reversal_m >= 0.0
            && self.swipe_max_reversal_m < self.swipe_min_distance_m)
        {
            return Err(ParamError::new(
                "swipe_max_reversal_m",
                "swipe_max_reversal_m must be within [0, swipe_min_distance_m)",
            ));
        }
        if !pos(self.swipe_max_off_axis) {
            return Err(ParamError::new(
                "swipe_max_off_axis",
                "swipe_max_off_axis must be above 0",
            ));
        }
        if !(self.band_low.is_finite()
            && self.band_high.is_finite()
            && self.band_low < self.band_high)
        {
            return Err(ParamError::new(
                "band_low",
                "band_low must be below band_high",
            ));
        }
        if !(self.min_reach_m.is_finite() && self.min_reach_m >= -0.5) {
            return Err(ParamError::new(
                "min_reach_m",
                "min_reach_m must be at least -0.5",
            ));
        }
        if !(pos(self.max_turn_deg) && self.max_turn_deg < 90.0) {
            return Err(ParamError::new(
                "max_turn_deg",
                "max_turn_deg must be within (0, 90)",
            ));
        }
        if !(pos(self.max_torso_turn_deg) && self.max_torso_turn_deg <= 180.0) {
            return Err(ParamError::new(
                "max_torso_turn_deg",
                "max_torso_turn_deg must be within (0, 180]",
            ));
        }
        if !pos(self.max_body_travel_m) {
            return Err(ParamError::new(
                "max_body_travel_m",
                "max_body_travel_m must be above 0",
            ));
        }
        if !(pos(self.rest_speed_mps) && self.rest_speed_mps < self.swipe_min_speed_mps * 4.0) {
            return Err(ParamError::new(
                "rest_speed_mps",
                "rest_speed_mps must be above 0 and well below a swipe",
            ));
        }
        if !nonneg(self.rest_before_ms) {
            return Err(ParamError::new(
                "rest_before_ms",
                "rest_before_ms must be at least 0",
            ));
        }
        if !(pos(self.max_hand_speed_mps) && self.max_hand_speed_mps > self.swipe_min_speed_mps) {
            return Err(ParamError::new(
                "max_hand_speed_mps",
                "max_hand_speed_mps must be above swipe_min_speed_mps",
            ));
        }
        if !nonneg(self.raise_margin_m) {
            return Err(ParamError::new(
                "raise_margin_m",
                "raise_margin_m must be at least 0",
            ));
        }
        if !(self.raise_hold_ms.is_finite() && self.raise_hold_ms >= 100.0) {
            return Err(ParamError::new(
                "raise_hold_ms",
                "raise_hold_ms must be at least 100",
            ));
        }
        if !nonneg(self.raise_grace_ms) {
            return Err(ParamError::new(
                "raise_grace_ms",
                "raise_grace_ms must be at least 0",
            ));
        }
        if !nonneg(self.cooldown_ms) {
            return Err(ParamError::new(
                "cooldown_ms",
                "cooldown_ms must be at least 0",
            ));
        }
        Ok(())
    }
}

/// One hand sample in the shopper's body frame.
#[derive(Clone, Copy, Debug, Default)]
struct Sample {
    t_ms: f64,
    /// Lateral, + toward the shopper's right, metres.
    u: f32,
    /// Height above HipCenter, metres.
    y: f32,
    /// Forward of ShoulderCenter (toward the sensor), metres.
    w: f32,
    /// Shoulder-axis angle from the sensor's x axis, radians.
    yaw: f32,
    /// ShoulderCenter on the floor plane (x, z), metres.
    cx: f32,
    cz: f32,
}

impl Sample {
    fn dist(&self, o: &Sample) -> f32 {
        ((self.u - o.u).powi(2) + (self.y - o.y).powi(2) + (self.w - o.w).powi(2)).sqrt()
    }
}

/// A stroke in progress: where it started and what it did since.
#[derive(Clone, Copy, Debug)]
struct Stroke {
    start: Sample,
    /// The first of the slow samples that may end it.
    end: Sample,
    slow: u32,
    /// Running lateral extremes and the largest pull-back from each.
    u: (f32, f32),
    back_from_max: f32,
    back_from_min: f32,
    y: (f32, f32),
    w: (f32, f32),
    yaw: (f32, f32),
    travel: f32,
}

impl Stroke {
    fn new(start: Sample) -> Self {
        Stroke {
            start,
            end: start,
            slow: 0,
            u: (start.u, start.u),
            back_from_max: 0.0,
            back_from_min: 0.0,
            y: (start.y, start.y),
            w: (start.w, start.w),
            yaw: (start.yaw, start.yaw),
            travel: 0.0,
        }
    }

    fn add(&mut self, s: &Sample) {
        self.u = (self.u.0.min(s.u), self.u.1.max(s.u));
        self.back_from_max = self.back_from_max.max(self.u.1 - s.u);
        self.back_from_min = self.back_from_min.max(s.u - self.u.0);
        self.y = (self.y.0.min(s.y), self.y.1.max(s.y));
        self.w = (self.w.0.min(s.w), self.w.1.max(s.w));
        self.yaw = (self.yaw.0.min(s.yaw), self.yaw.1.max(s.yaw));
        let t = ((s.cx - self.start.cx).powi(2) + (s.cz - self.start.cz).powi(2)).sqrt();
        self.travel = self.travel.max(t);
    }
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    /// Waiting for the hand to rest (after a swipe, an abort, or at start).
    Unsettled,
    /// At rest since `since`; `anchor` is the latest rest sample.
    Resting {
        since: f64,
        anchor: Sample,
    },
    Moving(Stroke),
}

/// One hand's state.
#[derive(Clone, Copy, Debug)]
struct Hand {
    /// The last two valid samples (newest first), for speeds.
    recent: [Option<Sample>; 2],
    phase: Phase,
}

impl Hand {
    const fn new() -> Self {
        Hand {
            recent: [None, None],
            phase: Phase::Unsettled,
        }
    }

    fn lose(&mut self) {
        self.recent = [None, None];
        self.phase = Phase::Unsettled;
    }
}

/// The body frame of one skeleton.
#[derive(Clone, Copy, Debug)]
struct BodyFrame {
    centre: [f32; 3],
    /// Unit shoulder axis in the x-z plane, toward the shopper's right.
    axis: [f32; 2],
    hip_y: f32,
    torso: f32,
    head_y: f32,
    facing: bool,
}

fn usable(s: &Skeleton, j: Joint) -> bool {
    s.state(j) == JointState::Tracked && s.joint(j).iter().all(|v| v.is_finite() && v.abs() < 100.0)
}

impl BodyFrame {
    fn of(s: &Skeleton, cos_max_turn: f32) -> Option<BodyFrame> {
        use Joint::*;
        if ![ShoulderCenter, ShoulderLeft, ShoulderRight, HipCenter]
            .iter()
            .all(|&j| usable(s, j))
        {
            return None;
        }
        let (l, r, c) = (
            s.joint(ShoulderLeft),
            s.joint(ShoulderRight),
            s.joint(ShoulderCenter),
        );
        let (ax, az) = (r[0] - l[0], r[2] - l[2]);
        let width = (ax * ax + az * az).sqrt();
        let torso = c[1] - s.joint(HipCenter)[1];
        if width < MIN_SHOULDER_WIDTH_M || torso < MIN_TORSO_M {
            return None;
        }
        let axis = [ax / width, az / width];
        let head_y = if usable(s, Head) {
            s.joint(Head)[1]
        } else {
            c[1] + 0.3 * torso
        };
        Some(BodyFrame {
            centre: c,
            axis,
            hip_y: s.joint(HipCenter)[1],
            torso,
            head_y,
            facing: axis[0] >= cos_max_turn,
        })
    }

    fn sample(&self, t_ms: f64, hand: [f32; 3]) -> Sample {
        let dx = hand[0] - self.centre[0];
        let dz = hand[2] - self.centre[2];
        Sample {
            t_ms,
            u: dx * self.axis[0] + dz * self.axis[1],
            // Forward = the axis turned a quarter turn, (az, -ax): toward the sensor.
            w: dx * self.axis[1] - dz * self.axis[0],
            y: hand[1] - self.hip_y,
            yaw: self.axis[1].atan2(self.axis[0]),
            cx: self.centre[0],
            cz: self.centre[2],
        }
    }
}

/// Recognises gestures frame by frame; one per tracked shopper.
#[derive(Clone, Debug)]
pub struct GestureDetector {
    params: GestureParams,
    cos_max_turn: f32,
    hands: [Hand; 2],
    raise_since_ms: Option<f64>,
    raise_last_ok_ms: f64,
    raise_latched: bool,
    last_fire_ms: Option<f64>,
}

impl GestureDetector {
    /// A detector with `params` (validate them first; invalid values make
    /// it recognise little, never misbehave).
    pub fn new(params: GestureParams) -> Self {
        let cos_max_turn = params.max_turn_deg.to_radians().cos();
        GestureDetector {
            params,
            cos_max_turn,
            hands: [Hand::new(), Hand::new()],
            raise_since_ms: None,
            raise_last_ok_ms: 0.0,
            raise_latched: false,
            last_fire_ms: None,
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &GestureParams {
        &self.params
    }

    /// Forgets all history (a new shopper).
    pub fn reset(&mut self) {
        self.hands = [Hand::new(), Hand::new()];
        self.raise_since_ms = None;
        self.raise_latched = false;
        self.last_fire_ms = None;
    }

    /// Feeds the shopper's skeleton of one frame (timestamps `t_ms`
    /// increasing); returns a gesture when one completes on this frame.
    pub fn update(&mut self, s: &Skeleton) -> Option<Gesture> {
        if !self.params.enabled {
            return None;
        }
        let t = s.t_ms;
        let Some(body) = BodyFrame::of(s, self.cos_max_turn) else {
            for h in &mut self.hands {
                h.lose();
            }
            self.raise_step(t, false, true);
            return None;
        };
        let mut found = None;
        for (i, joint) in [Joint::HandLeft, Joint::HandRight].into_iter().enumerate() {
            let sample = usable(s, joint).then(|| body.sample(t, s.joint(joint)));
            if let Some(g) = self.hand_step(i, &body, sample) {
                found = found.or(Some(g));
            }
        }
        let margin = self.params.raise_margin_m;
        let raised = |j: Joint| usable(s, j) && s.joint(j)[1] > body.head_y + margin;
        let below = |j: Joint| usable(s, j) && s.joint(j)[1] < body.head_y;
        let both_up = raised(Joint::HandLeft) && raised(Joint::HandRight);
        let any_down = below(Joint::HandLeft) || below(Joint::HandRight);
        if let Some(g) = self.raise_step(t, both_up, any_down) {
            found = found.or(Some(g));
        }
        let g = found?;
        if matches!(g, Gesture::Next | Gesture::Previous) {
            // Both hands must settle again: the other hand's stroke, and the
            // return stroke, are not new gestures.
            for h in &mut self.hands {
                h.phase = Phase::Unsettled;
            }
        }
        let cooling = self
            .last_fire_ms
            .is_some_and(|last| t >= last && t - last < f64::from(self.params.cooldown_ms));
        if cooling {
            return None;
        }
        self.last_fire_ms = Some(t);
        Some(g)
    }

    /// The two-hands-raised hold; returns Start when the hold completes.
    fn raise_step(&mut self, t: f64, both_up: bool, any_down: bool) -> Option<Gesture> {
        let p = &self.params;
        if any_down {
            self.raise_latched = false;
        }
        if both_up {
            self.raise_last_ok_ms = t;
            let since = *self.raise_since_ms.get_or_insert(t);
            if !self.raise_latched && t - since >= f64::from(p.raise_hold_ms) {
                self.raise_latched = true;
                self.raise_since_ms = None;
                return Some(Gesture::Start);
            }
        } else if self.raise_since_ms.is_some()
            && t - self.raise_last_ok_ms > f64::from(p.raise_grace_ms)
        {
            self.raise_since_ms = None;
        }
        None
    }

    /// Judges a finished stroke.
    fn judge(&self, k: &Stroke) -> Option<Gesture> {
        let p = &self.params;
        let dt = k.end.t_ms - k.start.t_ms;
        if dt < f64::from(p.swipe_min_ms) || dt > f64::from(p.swipe_max_ms) {
            return None;
        }
        let du = k.end.u - k.start.u;
        let dist = du.abs();
        if dist < p.swipe_min_distance_m || dist / (dt as f32 / 1000.0) < p.swipe_min_speed_mps {
            return None;
        }
        let reversal = if du > 0.0 {
            k.back_from_max
        } else {
            k.back_from_min
        };
        if reversal > p.swipe_max_reversal_m {
            return None;
        }
        let off = p.swipe_max_off_axis * dist;
        if k.y.1 - k.y.0 > off || k.w.1 - k.w.0 > off {
            return None;
        }
        if (k.yaw.1 - k.yaw.0).to_degrees() > p.max_torso_turn_deg || k.travel > p.max_body_travel_m
        {
            return None;
        }
        Some(if du > 0.0 {
            Gesture::Next
        } else {
            Gesture::Previous
        })
    }

    /// One hand's step; returns a swipe direction when a stroke completes.
    fn hand_step(&mut self, i: usize, body: &BodyFrame, sample: Option<Sample>) -> Option<Gesture> {
        let Some(s) = sample else {
            self.hands[i].lose();
            return None;
        };
        let p = &self.params;
        let h = self.hands[i];
        let contiguous = |q: &Sample| s.t_ms > q.t_ms && s.t_ms - q.t_ms <= MAX_SAMPLE_GAP_MS;
        let (step_speed, speed, lateral_speed) = match h.recent {
            [Some(a), b] if contiguous(&a) => {
                let step = s.dist(&a) / ((s.t_ms - a.t_ms) as f32 / 1000.0);
                // Rest is judged over two frames: Kinect jitter is about 1 cm
                // a frame, which alone reads as 0.3 m/s.
                let base = match b {
                    Some(b) if s.t_ms > b.t_ms && s.t_ms - b.t_ms <= 2.0 * MAX_SAMPLE_GAP_MS => b,
                    _ => a,
                };
                let dt = (s.t_ms - base.t_ms) as f32 / 1000.0;
                (step, s.dist(&base) / dt, (s.u - base.u).abs() / dt)
            }
            _ => {
                let hand = &mut self.hands[i];
                hand.recent = [Some(s), None];
                hand.phase = Phase::Unsettled;
                return None;
            }
        };
        let valid = s.y >= p.band_low * body.torso
            && s.y <= p.band_high * body.torso
            && body.facing
            && s.w >= p.min_reach_m
            && step_speed <= p.max_hand_speed_mps;
        let at_rest = speed < p.rest_speed_mps;
        // A stroke ends when the hand stops moving sideways; it may already
        // be dropping.
        let lateral_rest = lateral_speed < p.rest_speed_mps;
        let rest_before = f64::from(p.rest_before_ms);
        let mut fired = None;
        let phase = if !valid {
            Phase::Unsettled
        } else {
            match h.phase {
                Phase::Unsettled | Phase::Resting { .. } if at_rest => {
                    let since = match h.phase {
                        Phase::Resting { since, .. } => since,
                        _ => s.t_ms,
                    };
                    Phase::Resting { since, anchor: s }
                }
                Phase::Unsettled => Phase::Unsettled,
                Phase::Resting { since, anchor } => {
                    if anchor.t_ms - since >= rest_before {
                        let mut k = Stroke::new(anchor);
                        k.add(&s);
                        Phase::Moving(k)
                    } else {
                        Phase::Unsettled
                    }
                }
                Phase::Moving(mut k) => {
                    k.add(&s);
                    if lateral_rest {
                        if k.slow == 0 {
                            k.end = s;
                        }
                        k.slow += 1;
                    } else {
                        k.slow = 0;
                    }
                    if k.slow >= END_REST_SAMPLES {
                        fired = self.judge(&k);
                        Phase::Resting {
                            since: k.end.t_ms,
                            anchor: s,
                        }
                    } else if s.t_ms - k.start.t_ms > f64::from(p.swipe_max_ms) + 200.0 {
                        Phase::Unsettled
                    } else {
                        Phase::Moving(k)
                    }
                }
            }
        };
        let hand = &mut self.hands[i];
        hand.recent = [Some(s), h.recent[0]];
        hand.phase = phase;
        fired
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_are_off() {
        let p = GestureParams::default();
        assert!(p.validate().is_ok());
        assert!(!p.enabled);
        let mut d = GestureDetector::new(p);
        assert_eq!(d.update(&Skeleton::default()), None);
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = GestureParams {
            band_low: 2.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("band_low"));
        let p = GestureParams {
            swipe_max_ms: 50.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("swipe_max_ms"));
        let p = GestureParams {
            cooldown_ms: f32::NAN,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().msg.starts_with("cooldown_ms"));
        let p: GestureParams = toml::from_str("enabled = true\ncooldown_ms = 500").unwrap();
        assert!(p.enabled && p.cooldown_ms == 500.0 && p.validate().is_ok());
        assert!(toml::from_str::<GestureParams>("cooldown = 1").is_err());
    }

    #[test]
    fn garbage_skeletons_do_not_panic() {
        let mut d = GestureDetector::new(GestureParams {
            enabled: true,
            ..Default::default()
        });
        let mut s = Skeleton::tracked(0.0, [[f32::NAN; 3]; 20]);
        for i in 0..100 {
            s.t_ms = f64::from(i) * 33.3;
            s.states = [JointState::Tracked; 20];
            s.joints[7] = [i as f32, 1e30, -1e30];
            assert_eq!(d.update(&s), None);
        }
    }

    #[test]
    fn gestures_map_to_actions() {
        assert_eq!(Gesture::Next.action(), Some(SelectorAction::Next));
        assert_eq!(Gesture::Previous.action(), Some(SelectorAction::Previous));
        assert_eq!(Gesture::Start.action(), None);
    }
}
