//! `fitmirror eval tracker --through-mirror`: the garment evaluation's
//! default pipeline run on the same shopper recordings with three skeleton
//! sources, scored with the same garment IoU ([`crate::eval::ablation`]):
//! the exact joints (`truth_skeleton.csv`), the studio's simulated sensor
//! skeleton that `fitmirror eval` feeds (`skeleton.csv`), and the depth
//! tracker run on a depth recording the studio renders of the same motion
//! (same body, seed, motions and frame times).
//!
//! Conventions: the studio's colour camera ([`crate::studio::capture::camera`])
//! and its depth camera ([`crate::hw::kinect::depth_camera`]) both sit at
//! the studio's origin looking down +z, and the depth recording is rendered
//! without a shopper offset, so its joints and the colour recording's are
//! the same points in one camera space: the tracker's skeletons are fed to
//! the pipeline as they come (no extrinsic transform), re-timed to the
//! colour frame they belong to (depth frame minus the empty-room frames).
//! A depth frame without a tracker skeleton gives the pipeline no body.
//!
//! The tracker no longer needs the calibration gesture (`arms-raise`) to
//! lock, but it still refines the bone lengths on it: the garment
//! evaluation's shoppers whose motions begin with it are used as they are,
//! the others with the gesture put in front (`<name>-cal`), as when these
//! figures were first taken. The headline
//! difference compares the frames both runs score (the pipeline shows a
//! garment in both); the frames the tracker run never shows are counted
//! separately. Nothing here is on the kiosk's frame path; it allocates freely
//! and writes only under the output folder it is given.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::tracker::TrackerEvalError;
use crate::eval::ablation::{FrameScore, Setting, run_shopper};
use crate::eval::data::{Scenario, prepare};
use crate::eval::metrics::mean;
use crate::skeleton::zone::EngagementZone;
use crate::skeleton::{Skeleton, Track};
use crate::studio::StudioError;
use crate::studio::depth::{DepthSpec, render_depth};
use crate::studio::motion::{MotionSource, MotionSpec, Performance, Procedural};
use crate::tracker::{DepthRecording, Tracker, TrackerParams};

/// IoU of one shopper with one skeleton source.
#[derive(Clone, Debug, Serialize)]
pub struct SourceIou {
    /// Mean garment IoU over the frames this run scored.
    pub iou: f64,
    pub frames_scored: usize,
}

/// The frames of one motion segment both runs scored.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentIou {
    /// The studio's segment name (`motion@speed`).
    pub segment: String,
    pub common_frames: usize,
    pub truth_iou: f64,
    pub tracker_iou: f64,
}

/// One shopper through the mirror.
#[derive(Clone, Debug, Serialize)]
pub struct MirrorShopper {
    pub shopper: String,
    pub frames: usize,
    /// Exact joints.
    pub truth: SourceIou,
    /// The studio's simulated sensor skeleton (what `fitmirror eval` feeds).
    pub sensor: SourceIou,
    /// The depth tracker's skeletons.
    pub tracker: SourceIou,
    /// Colour frames with a tracker skeleton.
    pub tracker_skeleton_frames: usize,
    /// Frames both the truth run and the tracker run scored.
    pub common_frames: usize,
    pub truth_iou_common: f64,
    pub tracker_iou_common: f64,
    /// The common frames split by motion segment.
    pub segments: Vec<SegmentIou>,
}

/// The through-the-mirror figures.
#[derive(Clone, Debug, Serialize)]
pub struct MirrorReport {
    pub colour_size: [u32; 2],
    pub depth_size: [u32; 2],
    pub shoppers: Vec<MirrorShopper>,
    /// Over all shoppers, frames both runs scored: truth IoU, tracker IoU,
    /// and truth minus tracker (the budget is 0.03).
    pub truth_iou_common: f64,
    pub tracker_iou_common: f64,
    pub iou_loss: f64,
    pub common_frames: usize,
    /// Over each run's own scored frames.
    pub truth_iou: f64,
    pub sensor_iou: f64,
    pub tracker_iou: f64,
    /// Frames the truth run scored but the tracker run did not.
    pub tracker_missed_frames: usize,
}

/// The scenario: the garment evaluation's (quick or full) with the
/// shoppers that start with the calibration gesture, then the others with
/// the gesture put first; the quick one gets a short shopper of its own
/// that does (the quick garment shopper does not).
pub fn scenario(quick: bool) -> Scenario {
    let starts_calibrated = |m: &[MotionSpec]| {
        m.first()
            .is_some_and(|f| matches!(f.source, MotionSource::Procedural(Procedural::ArmsRaise)))
    };
    if quick {
        let mut sc = Scenario::quick();
        if let Some((name, s)) = sc.shoppers.first_mut() {
            *name = "shopper-cal".into();
            s.motions = ["arms-raise", "turn-fast:speed=1.25"]
                .iter()
                .map(|m| MotionSpec::parse(m).expect("built-in motion names parse"))
                .collect();
            s.frames = Some(150);
        }
        return sc;
    }
    let mut sc = Scenario::full();
    // The shoppers that do not start with the gesture come in a second
    // time with it put first (same body, seed and length; their last
    // motion is cut shorter), so more than one body and motion set is
    // measured.
    let mut extra = Vec::new();
    for (name, s) in &sc.shoppers {
        if !starts_calibrated(&s.motions) {
            let mut s = s.clone();
            let raise = MotionSpec::parse("arms-raise").expect("built-in motion names parse");
            s.motions.insert(0, raise);
            extra.push((format!("{name}-cal"), s));
        }
    }
    sc.shoppers.retain(|(_, s)| starts_calibrated(&s.motions));
    sc.shoppers.extend(extra);
    sc
}

fn depth_dir(
    root: &Path,
    name: &str,
    spec: &crate::studio::capture::ShopperSpec,
    w: u32,
    h: u32,
) -> Result<PathBuf, TrackerEvalError> {
    let mut d = DepthSpec::new(spec.motions.clone());
    d.body = spec.body.clone();
    d.seed = spec.seed;
    d.frames = spec.frames;
    d.fps = spec.fps;
    d.width = w;
    d.height = h;
    let dir = root.join(format!("depth-{name}"));
    let stamp = format!("{d:?}");
    let sp = dir.join("spec.txt");
    if std::fs::read_to_string(&sp).is_ok_and(|s| s == stamp) {
        return Ok(dir);
    }
    eprintln!("eval: rendering the depth of {name} into {}", dir.display());
    render_depth(&d, &dir, &|_, _| {}).map_err(TrackerEvalError::Studio)?;
    std::fs::write(&sp, stamp).map_err(|source| TrackerEvalError::Io { path: sp, source })?;
    Ok(dir)
}

/// Runs the tracker over the depth recording in `dir`; one skeleton per
/// colour frame (not tracked where the tracker gave none), timed at `fps`.
pub fn tracker_track(dir: &Path, frames: usize, fps: u32) -> Result<Track, TrackerEvalError> {
    let rec = DepthRecording::open(dir).map_err(TrackerEvalError::Recording)?;
    let mut tr = Tracker::new(
        rec.intrinsics,
        TrackerParams::default(),
        &EngagementZone::default(),
    )
    .map_err(TrackerEvalError::Tracker)?;
    let dt_depth = 1000.0 / rec.fps;
    let dt = 1000.0 / f64::from(fps);
    let mut out = Track::default();
    let mut buf = Vec::new();
    for i in 0..rec.len() {
        rec.read(i, &mut buf).map_err(TrackerEvalError::Recording)?;
        let o = *tr
            .process(&buf, i as f64 * dt_depth)
            .map_err(TrackerEvalError::Tracker)?;
        let Some(c) = i.checked_sub(rec.empty_frames) else {
            continue;
        };
        if c >= frames {
            break;
        }
        let t_ms = c as f64 * dt;
        let s = match o.skeleton {
            Some(mut s) => {
                s.t_ms = t_ms;
                s
            }
            None => Skeleton {
                t_ms,
                ..Skeleton::default()
            },
        };
        out.push(0, s);
    }
    Ok(out)
}

fn source(f: &[FrameScore]) -> SourceIou {
    SourceIou {
        iou: mean(&f.iter().map(|x| x.iou).collect::<Vec<_>>()),
        frames_scored: f.len(),
    }
}

/// Runs the through-the-mirror evaluation into `out` (studio data cached
/// in `out/data`, depth recordings in `out/depth-*` with the tracker's
/// skeletons beside them in `tracker_skeleton.csv`, per-frame IoUs in
/// `out/frames-<shopper>.csv`). `only`: the shoppers to run (by name;
/// empty: all).
pub fn evaluate(
    quick: bool,
    out: &Path,
    only: &[String],
) -> Result<MirrorReport, TrackerEvalError> {
    let mut sc = scenario(quick);
    if !only.is_empty() {
        sc.shoppers.retain(|(name, _)| only.contains(name));
    }
    let (dw, dh) = if quick { (160, 120) } else { (320, 240) };
    let data = out.join("data");
    std::fs::create_dir_all(&data).map_err(|source| TrackerEvalError::Io {
        path: data.clone(),
        source,
    })?;
    let data = data.canonicalize().map_err(|source| TrackerEvalError::Io {
        path: data.clone(),
        source,
    })?;
    let mut prep = prepare(&sc, &data).map_err(TrackerEvalError::Eval)?;
    let setting = Setting::default_row();
    let mut rows = Vec::new();
    let (mut gt_c, mut tr_c, mut missed) = (Vec::new(), Vec::new(), 0);
    let (mut all_gt, mut all_sensor, mut all_tr) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..prep.shoppers.len() {
        let (name, spec) = &sc.shoppers[k];
        let n = prep.shoppers[k].frames.len();
        let dir = depth_dir(out, name, spec, dw, dh)?;
        let tracked = tracker_track(&dir, n, sc.fps)?;
        let tp = dir.join("tracker_skeleton.csv");
        tracked
            .write_csv(&tp)
            .map_err(|source| TrackerEvalError::Track { path: tp, source })?;
        if tracked.len() != n {
            return Err(TrackerEvalError::Studio(StudioError::Invalid(format!(
                "{}: {} depth motion frames for {n} colour frames",
                dir.display(),
                tracked.len()
            ))));
        }
        let with_skeleton = tracked
            .frames
            .iter()
            .filter(|s| s.states.iter().any(|j| j.is_usable()))
            .count();
        let sensor =
            run_shopper(&sc, &prep, &prep.shoppers[k], &setting).map_err(TrackerEvalError::Eval)?;
        let exact = prep.shoppers[k].truth_track.clone();
        let sensor_track = std::mem::replace(&mut prep.shoppers[k].track, exact);
        let gt =
            run_shopper(&sc, &prep, &prep.shoppers[k], &setting).map_err(TrackerEvalError::Eval)?;
        prep.shoppers[k].track = tracked;
        let trk =
            run_shopper(&sc, &prep, &prep.shoppers[k], &setting).map_err(TrackerEvalError::Eval)?;
        prep.shoppers[k].track = sensor_track;
        let perf = Performance::new(&spec.motions, &spec.body.rig(), spec.seed)
            .map_err(TrackerEvalError::Studio)?;
        let seg_names = perf.segment_names();
        let mut seg: Vec<(Vec<f64>, Vec<f64>)> = vec![(Vec::new(), Vec::new()); seg_names.len()];
        let (mut g, mut t) = (Vec::new(), Vec::new());
        let mut csv = String::from("frame,truth_iou,tracker_iou\n");
        for a in &gt {
            match trk.iter().find(|b| b.frame == a.frame) {
                Some(b) => {
                    g.push(a.iou);
                    t.push(b.iou);
                    let si = perf.segment_at(a.frame as f64 / f64::from(sc.fps));
                    if let Some((sg, st)) = seg.get_mut(si) {
                        sg.push(a.iou);
                        st.push(b.iou);
                    }
                    csv += &format!("{},{:.4},{:.4}\n", a.frame, a.iou, b.iou);
                }
                None => {
                    missed += 1;
                    csv += &format!("{},{:.4},\n", a.frame, a.iou);
                }
            }
        }
        let fp = out.join(format!("frames-{name}.csv"));
        std::fs::write(&fp, csv).map_err(|source| TrackerEvalError::Io { path: fp, source })?;
        rows.push(MirrorShopper {
            shopper: name.clone(),
            frames: n,
            truth: source(&gt),
            sensor: source(&sensor),
            tracker: source(&trk),
            tracker_skeleton_frames: with_skeleton,
            common_frames: g.len(),
            truth_iou_common: mean(&g),
            tracker_iou_common: mean(&t),
            segments: seg_names
                .into_iter()
                .zip(&seg)
                .map(|(segment, (sg, st))| SegmentIou {
                    segment,
                    common_frames: sg.len(),
                    truth_iou: mean(sg),
                    tracker_iou: mean(st),
                })
                .collect(),
        });
        eprintln!(
            "eval: {name} through the mirror: truth {:.3}, sensor {:.3}, tracker {:.3} ({} common frames)",
            mean(&g),
            source(&sensor).iou,
            mean(&t),
            g.len()
        );
        gt_c.extend(g);
        tr_c.extend(t);
        all_gt.extend(gt.iter().map(|x| x.iou));
        all_sensor.extend(sensor.iter().map(|x| x.iou));
        all_tr.extend(trk.iter().map(|x| x.iou));
    }
    let (gi, ti) = (mean(&gt_c), mean(&tr_c));
    Ok(MirrorReport {
        colour_size: [sc.width, sc.height],
        depth_size: [dw, dh],
        shoppers: rows,
        truth_iou_common: gi,
        tracker_iou_common: ti,
        iou_loss: gi - ti,
        common_frames: gt_c.len(),
        truth_iou: mean(&all_gt),
        sensor_iou: mean(&all_sensor),
        tracker_iou: mean(&all_tr),
        tracker_missed_frames: missed,
    })
}

/// The report as a markdown table.
pub fn markdown(r: &MirrorReport) -> String {
    let mut s = format!(
        "garment IoU through the mirror (colour {}x{}, depth {}x{}, default pipeline)\n\n| shopper | frames | tracker skeleton frames | truth IoU (own frames) | sensor IoU | tracker IoU (own frames) | common frames | truth IoU (common) | tracker IoU (common) | loss |\n|---|---|---|---|---|---|---|---|---|---|\n",
        r.colour_size[0], r.colour_size[1], r.depth_size[0], r.depth_size[1]
    );
    for x in &r.shoppers {
        s += &format!(
            "| {} | {} | {} | {:.3} ({}) | {:.3} ({}) | {:.3} ({}) | {} | {:.3} | {:.3} | {:+.3} |\n",
            x.shopper,
            x.frames,
            x.tracker_skeleton_frames,
            x.truth.iou,
            x.truth.frames_scored,
            x.sensor.iou,
            x.sensor.frames_scored,
            x.tracker.iou,
            x.tracker.frames_scored,
            x.common_frames,
            x.truth_iou_common,
            x.tracker_iou_common,
            x.truth_iou_common - x.tracker_iou_common
        );
    }
    s += "\n| shopper | motion segment | common frames | truth IoU | tracker IoU | loss |\n|---|---|---|---|---|---|\n";
    for x in &r.shoppers {
        for g in &x.segments {
            s += &format!(
                "| {} | {} | {} | {:.3} | {:.3} | {:+.3} |\n",
                x.shopper,
                g.segment,
                g.common_frames,
                g.truth_iou,
                g.tracker_iou,
                g.truth_iou - g.tracker_iou
            );
        }
    }
    s += &format!(
        "\nall: truth {:.3}, tracker {:.3} on {} common frames, loss {:+.3} (budget 0.03); {} frames scored with the truth but not with the tracker.\n",
        r.truth_iou_common,
        r.tracker_iou_common,
        r.common_frames,
        r.iou_loss,
        r.tracker_missed_frames
    );
    s
}
