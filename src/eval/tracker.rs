//! `fitmirror eval tracker`: the tracker against the studio's ground truth
//! on held-out shoppers (body presets and seeds no test tunes on), with
//! every Kinect v1 fault of the depth model on ([`DepthNoise::kinect`]):
//! three recordings of an empty room, then arms raised, turns, a wave,
//! walking in place and a bow (`b11`-`b13`); one with the shopper in view
//! from the first frame and no gesture at all (`n14`); one in a furnished
//! room with a passer-by behind, the room shown empty first (`f15`); and
//! one at 15 frames/s, mirror-image frames and the sensor tilted 4 degrees
//! (`q16`). Nothing tells the tracker about the room or the shopper; it
//! locks without a gesture. `--dev` runs the same kinds of recordings on
//! other bodies and seeds (presets 21-26), the set tuned on.
//!
//! Figures: mean joint error (cm) over the frames the tracker reports a
//! skeleton, the share of joints within 10 cm, a per-joint breakdown, the
//! share of motion frames with a skeleton, the time from the shopper's
//! first frame in view to the first skeleton, frames with a skeleton not on
//! the shopper (nobody there, or the HipCenter over 0.4 m from theirs: a
//! lock on furniture or the passer-by), natural losses and
//! recoveries, and forced losses (every [`FORCE_LOSS_EVERY_S`] seconds the
//! depth stream goes dark for [`BLACKOUT_MS`] while the shopper moves on)
//! with the time from the first frame back to the next skeleton, and the
//! tracker's CPU time per frame (one thread).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::skeleton::zone::EngagementZone;
use crate::skeleton::{JOINT_COUNT, Joint, Track};
use crate::studio::depth::{DepthNoise, DepthSpec, Room, render_depth};
use crate::studio::motion::{MotionSpec, Performance};
use crate::studio::{StudioError, body::BodyParams};
use crate::tracker::{DepthRecording, Tracker, TrackerParams, TrackerState};

/// Arguments of `fitmirror eval tracker`.
#[derive(Debug, Clone, clap::Args)]
pub struct TrackerEvalArgs {
    /// Print the JSON report instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Output folder (recordings cached in `depth-*/`, `tracker.json`).
    #[arg(long, default_value = "eval-out/tracker")]
    pub out: PathBuf,
    /// One short recording at 160x120: a smoke test, not a measurement.
    #[arg(long)]
    pub quick: bool,
    /// Depth image size (320x240 or 640x480).
    #[arg(long, allow_hyphen_values = true, default_value = "320x240")]
    pub size: String,
    /// Also write a picture every N frames into `pictures/` (depth in
    /// grey, the shopper's blob tinted, the ground truth in green and the
    /// tracker's skeleton in red); 0: none.
    #[arg(long, default_value_t = 0)]
    pub pictures: usize,
    /// Instead: the garment evaluation's default pipeline on its shoppers
    /// that start with the calibration gesture, fed the exact, the
    /// simulated-sensor and the tracker's skeletons (`mirror.json`).
    #[arg(long)]
    pub through_mirror: bool,
    /// Only the recordings with these names, comma separated (`b11`,
    /// `b12`, `b13`, `n14`, `f15`, `q16`; with `--dev` `d21`..`d26`; with
    /// `--through-mirror` the shoppers `shopper-b`, `shopper-a-cal`,
    /// `shopper-c-cal`); all when absent.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// The development set (other bodies and seeds, the same kinds of
    /// recordings): what the tracker's settings were tuned on.
    #[arg(long)]
    pub dev: bool,
}

/// What can go wrong in the evaluation.
#[derive(Debug, thiserror::Error)]
pub enum TrackerEvalError {
    #[error("rendering the depth recordings")]
    Studio(#[source] StudioError),
    #[error("reading a recording")]
    Recording(#[source] crate::tracker::recording::RecordingError),
    #[error("{path}: reading the ground truth")]
    Track {
        path: PathBuf,
        #[source]
        source: crate::skeleton::TrackError,
    },
    #[error("tracking")]
    Tracker(#[source] crate::tracker::TrackerError),
    #[error("the garment evaluation through the mirror")]
    Eval(#[source] crate::eval::EvalError),
    #[error("{path}: writing the report")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// One recording of the evaluation.
#[derive(Clone, Debug)]
pub struct Case {
    pub name: String,
    pub body: u32,
    pub seed: u64,
    pub motions: Vec<String>,
    pub offset_m: [f32; 2],
    /// Frames of the room without the shopper first (0: in view at once).
    pub empty_frames: usize,
    pub fps: u32,
    pub room: Room,
    pub passer_by: bool,
    pub mirrored: bool,
    pub tilt_deg: f32,
}

impl Case {
    fn new(name: &str, body: u32, seed: u64, motions: &[&str], offset_m: [f32; 2]) -> Case {
        Case {
            name: name.into(),
            body,
            seed,
            motions: motions.iter().map(|s| s.to_string()).collect(),
            offset_m,
            empty_frames: 30,
            fps: 30,
            room: Room::Plain,
            passer_by: false,
            mirrored: false,
            tilt_deg: 0.0,
        }
    }
}

/// The evaluation set: held-out shoppers (presets 11..=16), or with `dev`
/// the development set (presets 21..=26).
pub fn cases_of(quick: bool, dev: bool) -> Vec<Case> {
    if quick || !dev {
        return cases(quick);
    }
    let all = [
        "arms-raise",
        "turn-slow",
        "wave",
        "walk-in-place",
        "bow",
        "turn-fast",
    ];
    let free = [
        "wave",
        "reach",
        "arms-forward",
        "turn-slow",
        "walk-in-place",
    ];
    vec![
        Case::new("d21", 21, 201, &all, [0.1, 0.6]),
        Case::new("d22", 22, 202, &all, [-0.2, 0.3]),
        Case::new("d23", 23, 203, &all, [0.25, 0.7]),
        Case {
            empty_frames: 0,
            ..Case::new("d24", 24, 204, &free, [-0.1, 0.5])
        },
        Case {
            room: Room::Furnished,
            passer_by: true,
            empty_frames: 45,
            ..Case::new(
                "d25",
                25,
                205,
                &["reach", "wave", "turn-slow", "bow"],
                [0.1, 0.5],
            )
        },
        Case {
            fps: 15,
            mirrored: true,
            tilt_deg: -3.0,
            empty_frames: 0,
            ..Case::new(
                "d26",
                26,
                206,
                &["wave", "arms-raise", "reach", "turn-fast"],
                [-0.15, 0.4],
            )
        },
    ]
}

/// The evaluation set: held-out shoppers (presets 11..=16).
pub fn cases(quick: bool) -> Vec<Case> {
    let all = [
        "arms-raise",
        "turn-slow",
        "wave",
        "walk-in-place",
        "bow",
        "turn-fast",
    ];
    if quick {
        return vec![Case::new(
            "quick",
            11,
            11,
            &["arms-raise", "wave"],
            [0.0, 0.5],
        )];
    }
    let free = [
        "wave",
        "reach",
        "arms-forward",
        "turn-slow",
        "walk-in-place",
    ];
    vec![
        Case::new("b11", 11, 101, &all, [0.0, 0.5]),
        Case::new("b12", 12, 102, &all, [-0.25, 0.8]),
        Case::new("b13", 13, 103, &all, [0.2, 0.2]),
        Case {
            empty_frames: 0,
            ..Case::new("n14", 14, 104, &free, [0.1, 0.4])
        },
        Case {
            room: Room::Furnished,
            passer_by: true,
            empty_frames: 45,
            ..Case::new(
                "f15",
                15,
                105,
                &["arm-directions", "wave", "turn-slow", "bow"],
                [-0.1, 0.6],
            )
        },
        Case {
            fps: 15,
            mirrored: true,
            tilt_deg: 4.0,
            empty_frames: 0,
            ..Case::new(
                "q16",
                16,
                106,
                &["arms-raise", "wave", "reach", "turn-fast"],
                [0.15, 0.3],
            )
        },
    ]
}

/// Per-joint figures.
#[derive(Clone, Debug, Serialize)]
pub struct JointFigure {
    pub joint: &'static str,
    pub mean_cm: f64,
    pub within_10cm: f64,
}

/// The joint errors of one motion segment of one recording.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentFigure {
    pub recording: String,
    /// The studio's segment name (`motion@speed`).
    pub segment: String,
    /// Frames of the segment with a tracker skeleton.
    pub frames: usize,
    /// Frames of the segment (with the shopper in view).
    pub segment_frames: usize,
    pub mean_cm: f64,
    pub within_10cm: f64,
    /// Mean error of each joint ([`Joint`] order), cm.
    pub joint_cm: Vec<f64>,
}

/// One calibrated shape against the studio body's, centimetres
/// (`[tracker, truth]`); the girth has no studio counterpart.
#[derive(Clone, Debug, Serialize)]
pub struct ShapeFigure {
    pub recording: String,
    /// The standing height the average shape was taken from (measured
    /// in the calibration gesture).
    pub height_cm: [f64; 2],
    pub shoulder_half_width_cm: [f64; 2],
    pub upper_arm_cm: [f64; 2],
    /// Forearm and hand together (the hand joint's distance from the elbow).
    pub forearm_hand_cm: [f64; 2],
    pub thigh_cm: [f64; 2],
    pub shank_cm: [f64; 2],
    pub girth: f64,
}

/// The evaluation's figures.
#[derive(Clone, Debug, Serialize)]
pub struct TrackerReport {
    pub width: u32,
    pub height: u32,
    pub recordings: Vec<String>,
    pub motion_frames: usize,
    /// Share of motion frames (after the first lock) with a skeleton.
    pub coverage: f64,
    pub mean_cm: f64,
    pub within_10cm: f64,
    pub per_joint: Vec<JointFigure>,
    /// The same per recording and motion segment.
    pub per_segment: Vec<SegmentFigure>,
    /// The shopper's first frame in view to the first skeleton, ms, per
    /// recording (no gesture needed).
    pub first_lock_ms: Vec<Option<f64>>,
    /// Frames with a skeleton not on the shopper: nobody in view, or the
    /// HipCenter over 0.4 m from the shopper's (furniture, the passer-by).
    pub wrong_lock_frames: usize,
    /// Frames with an arm lost (its joints inferred) and arm re-detections.
    pub arm_lost_frames: usize,
    pub arm_redetections: u32,
    pub losses: u32,
    pub recoveries: u32,
    pub forced_losses: u32,
    pub forced_recovered: u32,
    /// Recovery times of the forced losses, ms: mean and worst.
    pub recovery_mean_ms: f64,
    pub recovery_max_ms: f64,
    /// Tracker CPU time per frame with a shopper, ms: median, mean and
    /// 95th percentile.
    pub ms_per_frame_median: f64,
    pub ms_per_frame_mean: f64,
    pub ms_per_frame_p95: f64,
    /// The slowest frame with a shopper, the slowest calibration frame
    /// (waiting or calibrating before it: bone lengths fitted too), the
    /// slowest other frame, and the slowest re-detection frame (lost before
    /// it, depth present), ms.
    pub ms_per_frame_max: f64,
    pub ms_calibration_max: f64,
    pub ms_other_max: f64,
    pub ms_redetect_max: f64,
    /// Calibrated bone length errors (upper arm, forearm, thigh, shank), cm, mean abs.
    pub bone_error_cm: f64,
    /// The calibrated shape of each recording.
    pub shapes: Vec<ShapeFigure>,
}

/// Seconds between forced losses.
pub const FORCE_LOSS_EVERY_S: f64 = 5.0;
/// Length of a forced loss (no depth at all), ms.
pub const BLACKOUT_MS: f64 = 400.0;

/// Renders (or reuses) the recording of `c` under `out`.
pub fn prepare(c: &Case, out: &Path, w: u32, h: u32) -> Result<PathBuf, TrackerEvalError> {
    let dir = out.join(format!(
        "depth-{}-{w}x{h}-z{:.0}-v2",
        c.name,
        c.offset_m[1] * 100.0
    ));
    let marker = dir.join("truth_skeleton.csv");
    if marker.is_file() && dir.join("depth.toml").is_file() {
        return Ok(dir);
    }
    let motions = c
        .motions
        .iter()
        .map(|m| {
            MotionSpec::parse(m).map_err(|e| TrackerEvalError::Studio(StudioError::Invalid(e)))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut spec = DepthSpec::new(motions);
    spec.body = BodyParams::shopper(c.body);
    spec.seed = c.seed;
    spec.width = w;
    spec.height = h;
    spec.offset_m = c.offset_m;
    spec.noise = DepthNoise::kinect();
    spec.empty_frames = c.empty_frames;
    spec.fps = c.fps;
    spec.room = c.room;
    spec.passer_by = c.passer_by;
    spec.mirrored = c.mirrored;
    spec.tilt_deg = c.tilt_deg;
    render_depth(&spec, &dir, &|_, _| {}).map_err(TrackerEvalError::Studio)?;
    Ok(dir)
}

fn thread_ms() -> f64 {
    crate::util::clock::thread_cpu_s() * 1000.0
}

/// Runs the evaluation.
pub fn evaluate(a: &TrackerEvalArgs) -> Result<TrackerReport, TrackerEvalError> {
    let (w, h) = if a.quick {
        (160, 120)
    } else {
        crate::util::parse_size(&a.size)
            .map_err(|e| TrackerEvalError::Studio(StudioError::Invalid(e)))?
    };
    let mut err_sum = [0.0f64; JOINT_COUNT];
    let mut within = [0u64; JOINT_COUNT];
    let mut n_eval = 0u64;
    let mut motion_frames = 0usize;
    let mut covered = 0usize;
    let mut after_lock = 0usize;
    let mut first_lock = Vec::new();
    let (mut losses, mut recoveries, mut forced, mut forced_ok) = (0, 0, 0, 0);
    // Blackouts begun (each is one loss to the tracker's counters).
    let mut started = 0;
    let mut rec_times = Vec::new();
    let mut ms = Vec::new();
    let mut redetect_max = 0.0f64;
    let (mut calibration_max, mut other_max) = (0.0f64, 0.0f64);
    let mut bone_err = Vec::new();
    let mut names = Vec::new();
    let mut per_segment = Vec::new();
    let mut shapes = Vec::new();
    let (mut wrong_lock, mut arm_lost_frames, mut arm_redetections) = (0usize, 0usize, 0u32);
    let chosen = cases_of(a.quick, a.dev)
        .into_iter()
        .filter(|c| a.only.is_empty() || a.only.contains(&c.name));
    for c in chosen {
        let dir = prepare(&c, &a.out, w, h)?;
        let motions = c
            .motions
            .iter()
            .map(|m| {
                MotionSpec::parse(m).map_err(|e| TrackerEvalError::Studio(StudioError::Invalid(e)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let perf = Performance::new(&motions, &BodyParams::shopper(c.body).rig(), c.seed)
            .map_err(TrackerEvalError::Studio)?;
        let seg_names = perf.segment_names();
        // Per segment: frames, error sums per joint, joints within 10 cm.
        let mut seg_acc = vec![(0usize, [0.0f64; JOINT_COUNT], 0u64, 0usize); seg_names.len()];
        let mut est_track = Track::default();
        names.push(c.name.clone());
        let rec = DepthRecording::open(&dir).map_err(TrackerEvalError::Recording)?;
        let tp = dir.join("truth_skeleton.csv");
        let truth = Track::read(&tp).map_err(|source| TrackerEvalError::Track {
            path: tp.clone(),
            source,
        })?;
        let params = TrackerParams {
            mirrored: rec.mirrored.unwrap_or(false),
            ..TrackerParams::default()
        };
        let mut tr = Tracker::new(rec.intrinsics, params, &EngagementZone::default())
            .map_err(TrackerEvalError::Tracker)?;
        let mut buf = Vec::new();
        let mut entered_at: Option<f64> = None;
        let mut locked_at: Option<f64> = None;
        let mut forced_at: Option<f64> = None;
        let mut next_force: Option<f64> = None;
        let mut blackout_until: Option<f64> = None;
        let mut forced_pending = false;
        let dt = 1000.0 / rec.fps;
        for i in 0..rec.len().min(truth.len()) {
            rec.read(i, &mut buf).map_err(TrackerEvalError::Recording)?;
            let t = i as f64 * dt;
            let gt = &truth.frames[i];
            let present = gt.states.iter().all(|s| s.is_usable());
            if present {
                motion_frames += 1;
                entered_at.get_or_insert(t);
                let motion_s = i.saturating_sub(rec.empty_frames) as f64 / rec.fps;
                seg_acc[perf.segment_at(motion_s)].3 += 1;
            }
            // Forced loss: the sensor delivers nothing for BLACKOUT_MS (a
            // cable glitch, somebody walking between), while the shopper
            // moves on; recovery is timed from the first frame back.
            if let Some(nf) = next_force
                && t >= nf
                && tr.state() == TrackerState::Tracking
            {
                started += 1;
                blackout_until = Some(t + BLACKOUT_MS);
                next_force = Some(t + FORCE_LOSS_EVERY_S * 1000.0);
            }
            let dark = blackout_until.is_some_and(|b| t < b);
            if dark {
                buf.fill(0);
            } else if blackout_until.take().is_some() {
                forced += 1;
                forced_at = Some(t);
                forced_pending = true;
            }
            let was_lost = tr.state() == TrackerState::Lost;
            let was_calibrating = matches!(
                tr.state(),
                TrackerState::Calibrating | TrackerState::Waiting
            );
            let t0 = thread_ms();
            let o = *tr.process(&buf, t).map_err(TrackerEvalError::Tracker)?;
            let spent = thread_ms() - t0;
            if was_lost && !dark {
                redetect_max = redetect_max.max(spent);
            }
            if was_calibrating {
                calibration_max = calibration_max.max(spent);
            } else if present {
                other_max = other_max.max(spent);
            }
            if present {
                ms.push(spent);
            }
            if let Some(s) = &o.skeleton {
                let hc = Joint::HipCenter.index();
                let off = !present || {
                    let (p, q) = (s.joints[hc], gt.joints[hc]);
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
                        > 0.4
                };
                wrong_lock += usize::from(off);
            }
            arm_lost_frames += usize::from(o.arm_lost.iter().any(|&l| l));
            if forced_pending
                && o.skeleton.is_some()
                && let Some(fa) = forced_at.take()
            {
                forced_ok += 1;
                forced_pending = false;
                rec_times.push(t - fa);
            }
            if locked_at.is_none() && o.skeleton.is_some() {
                locked_at = Some(t);
                next_force = Some(t + FORCE_LOSS_EVERY_S * 1000.0);
            }
            if locked_at.is_some() && present && !dark {
                after_lock += 1;
            }
            if a.pictures > 0 && i % a.pictures == 0 {
                let pd = a.out.join("pictures");
                std::fs::create_dir_all(&pd).map_err(|source| TrackerEvalError::Io {
                    path: pd.clone(),
                    source,
                })?;
                let p = pd.join(format!("{}-{i:05}.png", c.name));
                overlay(&tr, &buf, present.then_some(gt), o.skeleton.as_ref())
                    .save(&p)
                    .map_err(|e| TrackerEvalError::Io {
                        path: p.clone(),
                        source: std::io::Error::other(e),
                    })?;
            }
            est_track.push(
                0,
                o.skeleton.unwrap_or(crate::skeleton::Skeleton {
                    t_ms: t,
                    ..Default::default()
                }),
            );
            if let (Some(s), true) = (o.skeleton, present) {
                covered += 1;
                n_eval += 1;
                let motion_s = i.saturating_sub(rec.empty_frames) as f64 / rec.fps;
                let acc = &mut seg_acc[perf.segment_at(motion_s)];
                acc.0 += 1;
                for j in 0..JOINT_COUNT {
                    let (p, q) = (s.joints[j], gt.joints[j]);
                    let e = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2))
                        .sqrt();
                    err_sum[j] += f64::from(e);
                    within[j] += u64::from(e < 0.10);
                    acc.1[j] += f64::from(e);
                    acc.2 += u64::from(e < 0.10);
                }
            }
        }
        let tp = dir.join("tracker_skeleton.csv");
        est_track
            .write_csv(&tp)
            .map_err(|source| TrackerEvalError::Track { path: tp, source })?;
        for (segment, (frames, sums, inside, all)) in seg_names.into_iter().zip(&seg_acc) {
            let n = (*frames).max(1) as f64;
            per_segment.push(SegmentFigure {
                recording: c.name.clone(),
                segment,
                frames: *frames,
                segment_frames: *all,
                mean_cm: sums.iter().sum::<f64>() / (n * JOINT_COUNT as f64) * 100.0,
                within_10cm: *inside as f64 / (n * JOINT_COUNT as f64),
                joint_cm: sums.iter().map(|e| e / n * 100.0).collect(),
            });
        }
        if forced_pending {
            // Not recovered by the end of the recording: count it as the rest.
            rec_times.push(f64::INFINITY);
        }
        first_lock.push(match (entered_at, locked_at) {
            (Some(g), Some(l)) => Some(l - g),
            _ => None,
        });
        arm_redetections += tr.counters.arm_redetections;
        losses += tr.counters.losses;
        recoveries += tr.counters.recoveries;
        if let Some(s) = tr.shape() {
            let rig = BodyParams::shopper(c.body).rig();
            let e = [
                (s.upper_arm - rig.upper_arm).abs(),
                (s.forearm + s.hand - rig.forearm - rig.hand).abs(),
                (s.thigh - rig.thigh).abs(),
                (s.shank - rig.shank).abs(),
            ];
            bone_err.push(f64::from(e.iter().sum::<f32>() / 4.0) * 100.0);
            let cm = |a: f32, b: f32| [f64::from(a) * 100.0, f64::from(b) * 100.0];
            shapes.push(ShapeFigure {
                recording: c.name.clone(),
                height_cm: cm(s.height, rig.height),
                shoulder_half_width_cm: cm(s.shoulder_lat, rig.shoulder_lat),
                upper_arm_cm: cm(s.upper_arm, rig.upper_arm),
                forearm_hand_cm: cm(s.forearm + s.hand, rig.forearm + rig.hand),
                thigh_cm: cm(s.thigh, rig.thigh),
                shank_cm: cm(s.shank, rig.shank),
                girth: f64::from(s.girth),
            });
        }
    }
    // Each blackout is one loss and (when recovered) one recovery.
    losses -= started.min(losses);
    recoveries -= forced_ok.min(recoveries);
    let n = n_eval.max(1) as f64;
    let per_joint = Joint::ALL
        .iter()
        .map(|j| JointFigure {
            joint: j.name(),
            mean_cm: err_sum[j.index()] / n * 100.0,
            within_10cm: within[j.index()] as f64 / n,
        })
        .collect::<Vec<_>>();
    ms.sort_by(f64::total_cmp);
    let finite: Vec<f64> = rec_times
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    Ok(TrackerReport {
        width: w,
        height: h,
        recordings: names,
        motion_frames,
        coverage: covered as f64 / after_lock.max(1) as f64,
        mean_cm: err_sum.iter().sum::<f64>() / (n * JOINT_COUNT as f64) * 100.0,
        within_10cm: within.iter().sum::<u64>() as f64 / (n * JOINT_COUNT as f64),
        per_joint,
        per_segment,
        first_lock_ms: first_lock,
        wrong_lock_frames: wrong_lock,
        arm_lost_frames,
        arm_redetections,
        losses,
        recoveries,
        forced_losses: forced,
        forced_recovered: forced_ok,
        recovery_mean_ms: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
        recovery_max_ms: rec_times.iter().copied().fold(0.0, f64::max),
        ms_per_frame_median: ms.get(ms.len() / 2).copied().unwrap_or(0.0),
        ms_per_frame_mean: ms.iter().sum::<f64>() / ms.len().max(1) as f64,
        ms_per_frame_p95: ms.get(ms.len() * 95 / 100).copied().unwrap_or(0.0),
        ms_per_frame_max: ms.last().copied().unwrap_or(0.0),
        ms_calibration_max: calibration_max,
        ms_other_max: other_max,
        ms_redetect_max: redetect_max,
        bone_error_cm: bone_err.iter().sum::<f64>() / bone_err.len().max(1) as f64,
        shapes,
    })
}

/// A picture of one frame: depth in grey (near is bright), the tracked
/// blob tinted blue, the ground-truth bones in green, the tracker's in red
/// (inferred joints in yellow).
pub fn overlay(
    tr: &Tracker,
    depth_mm: &[u16],
    truth: Option<&crate::skeleton::Skeleton>,
    est: Option<&crate::skeleton::Skeleton>,
) -> image::RgbImage {
    let seg = tr.segmenter();
    let k = *seg.intrinsics();
    let (w, h) = (k.width, k.height);
    let mut img = image::RgbImage::new(w, h);
    let label = tr.last_label();
    for (i, &d) in depth_mm.iter().enumerate().take((w * h) as usize) {
        let g = if d == 0 {
            0
        } else {
            (255.0 - (f32::from(d) - 500.0) / 4500.0 * 200.0).clamp(30.0, 255.0) as u8
        };
        let mut px = [g, g, g];
        if label.is_some_and(|l| seg.labels[i] == l) {
            px = [g / 2, g / 2, g];
        }
        img.put_pixel(i as u32 % w, i as u32 / w, image::Rgb(px));
    }
    let mut line = |a: [f32; 2], b: [f32; 2], c: [u8; 3]| {
        let n = ((a[0] - b[0]).abs().max((a[1] - b[1]).abs()).ceil() as usize).max(1);
        for s in 0..=n {
            let t = s as f32 / n as f32;
            let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
            if x >= 0.0 && y >= 0.0 && (x as u32) < w && (y as u32) < h {
                img.put_pixel(x as u32, y as u32, image::Rgb(c));
            }
        }
    };
    for (s, col) in [(truth, [40u8, 220, 40]), (est, [240, 40, 40])] {
        let Some(s) = s else { continue };
        for j in Joint::ALL {
            let Some(p) = j.parent() else { continue };
            if let (Some(a), Some(b)) = (k.project(s.joint(j)), k.project(s.joint(p))) {
                let c = if s.state(j) == crate::skeleton::JointState::Inferred {
                    [240, 220, 40]
                } else {
                    col
                };
                line(a, b, c);
            }
        }
    }
    img
}

/// The report as a markdown table.
pub fn markdown(r: &TrackerReport) -> String {
    let mut s = format!(
        "tracker on {} ({}x{}, {} motion frames)\n\n| figure | value |\n|---|---|\n",
        r.recordings.join(", "),
        r.width,
        r.height,
        r.motion_frames
    );
    let lock: Vec<String> = r
        .first_lock_ms
        .iter()
        .map(|v| v.map_or("never".into(), |v| format!("{v:.0} ms")))
        .collect();
    for (k, v) in [
        ("mean joint error", format!("{:.2} cm", r.mean_cm)),
        (
            "joints within 10 cm",
            format!("{:.1} %", r.within_10cm * 100.0),
        ),
        (
            "frames with a skeleton after lock",
            format!("{:.1} %", r.coverage * 100.0),
        ),
        (
            "first skeleton after entering (no gesture)",
            lock.join(", "),
        ),
        (
            "frames with a skeleton not on the shopper",
            format!("{}", r.wrong_lock_frames),
        ),
        (
            "frames with an arm lost / arm re-detections",
            format!("{} / {}", r.arm_lost_frames, r.arm_redetections),
        ),
        (
            "losses / recoveries (natural)",
            format!("{} / {}", r.losses, r.recoveries),
        ),
        (
            "forced losses recovered",
            format!("{} of {}", r.forced_recovered, r.forced_losses),
        ),
        (
            "recovery time mean / worst",
            format!("{:.0} / {:.0} ms", r.recovery_mean_ms, r.recovery_max_ms),
        ),
        (
            "tracker CPU per frame median / mean / p95",
            format!(
                "{:.2} / {:.2} / {:.2} ms",
                r.ms_per_frame_median, r.ms_per_frame_mean, r.ms_per_frame_p95
            ),
        ),
        (
            "slowest frame: any / calibration / tracking or lost / re-detection",
            format!(
                "{:.2} / {:.2} / {:.2} / {:.2} ms",
                r.ms_per_frame_max, r.ms_calibration_max, r.ms_other_max, r.ms_redetect_max
            ),
        ),
        (
            "calibrated limb length error",
            format!("{:.2} cm", r.bone_error_cm),
        ),
    ] {
        s += &format!("| {k} | {v} |\n");
    }
    s += "\n| joint | mean cm | within 10 cm |\n|---|---|---|\n";
    for j in &r.per_joint {
        s += &format!(
            "| {} | {:.2} | {:.1} % |\n",
            j.joint,
            j.mean_cm,
            j.within_10cm * 100.0
        );
    }
    s += "\n| recording | height | shoulder half-width | upper arm | forearm + hand | thigh | shank | girth |\n|---|---|---|---|---|---|---|---|\n";
    for x in &r.shapes {
        let f = |v: [f64; 2]| format!("{:.1} ({:.1})", v[0], v[1]);
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.2} |\n",
            x.recording,
            f(x.height_cm),
            f(x.shoulder_half_width_cm),
            f(x.upper_arm_cm),
            f(x.forearm_hand_cm),
            f(x.thigh_cm),
            f(x.shank_cm),
            x.girth
        );
    }
    s += "\n| recording | motion segment | frames with a skeleton | mean cm | within 10 cm | elbows L / R cm | wrists L / R cm | worst joint |\n|---|---|---|---|---|---|---|---|\n";
    for g in &r.per_segment {
        let jc = |j: Joint| g.joint_cm[j.index()];
        let worst = Joint::ALL
            .iter()
            .max_by(|a, b| jc(**a).total_cmp(&jc(**b)))
            .map_or(String::new(), |j| format!("{} {:.1}", j.name(), jc(*j)));
        s += &format!(
            "| {} | {} | {} of {} | {:.2} | {:.1} % | {:.1} / {:.1} | {:.1} / {:.1} | {worst} |\n",
            g.recording,
            g.segment,
            g.frames,
            g.segment_frames,
            g.mean_cm,
            g.within_10cm * 100.0,
            jc(Joint::ElbowLeft),
            jc(Joint::ElbowRight),
            jc(Joint::WristLeft),
            jc(Joint::WristRight),
        );
    }
    s
}

/// Writes `r` as JSON to `name` in the output folder, then prints the JSON
/// (`--json`) or the Markdown summary.
fn report<R: serde::Serialize>(
    a: &TrackerEvalArgs,
    name: &str,
    r: &R,
    markdown: impl FnOnce() -> String,
) -> anyhow::Result<()> {
    let json = serde_json::to_string_pretty(r)?;
    let p = a.out.join(name);
    crate::skeleton::track::write_atomic(&p, json.as_bytes())
        .map_err(|source| TrackerEvalError::Io { path: p, source })?;
    if a.json {
        crate::outln!("{json}");
    } else {
        crate::out!("{}", markdown());
    }
    Ok(())
}

/// Entry point of `fitmirror eval tracker`.
pub fn run(a: &TrackerEvalArgs) -> anyhow::Result<()> {
    std::fs::create_dir_all(&a.out).map_err(|source| TrackerEvalError::Io {
        path: a.out.clone(),
        source,
    })?;
    let known: Vec<String> = if a.through_mirror {
        super::tracker_mirror::scenario(a.quick)
            .shoppers
            .into_iter()
            .map(|(n, _)| n)
            .collect()
    } else {
        cases_of(a.quick, a.dev)
            .into_iter()
            .map(|c| c.name)
            .collect()
    };
    if let Some(bad) = a.only.iter().find(|n| !known.contains(n)) {
        return Err(crate::util::UsageError::new(format!(
            "--only {bad}: no such recording (there are {})",
            known.join(", ")
        ))
        .into());
    }
    if a.through_mirror {
        let r = super::tracker_mirror::evaluate(a.quick, &a.out.join("mirror"), &a.only)?;
        return report(a, "mirror.json", &r, || super::tracker_mirror::markdown(&r));
    }
    let r = evaluate(a)?;
    report(a, "tracker.json", &r, || markdown(&r))
}
