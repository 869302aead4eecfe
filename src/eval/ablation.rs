//! The ablations: one pipeline run per setting over every shopper, scored
//! frame by frame against the ground truth, and the aggregation of those
//! frames into one row.
//!
//! A frame is scored when the pipeline shows a garment on it (a decision
//! was rendered and placed). The shown colour frame lags the input by the
//! look-ahead M; the score compares the output with the ground truth of
//! the frame actually shown (`FrameReport::shown_frame`), so every M is
//! judged on the same instants. Regions: PSNR and flicker are measured over
//! the union of the output's and the truth's garment masks (a garment drawn
//! where there is none, or missing where there is one, both count).

use serde::Serialize;

use super::EvalError;
use super::data::{Prepared, Scenario, Shopper};
use super::metrics::{MASK_THRESHOLD, mask_iou, mean, mean_abs_diff, psnr_in};
use crate::config::Config;
use crate::garment::{GarmentDb, OpenOptions};
use crate::hw::{Body, SkeletonFrame};
use crate::imaging::placement::{ANCHOR_JOINTS, project_joints};
use crate::imaging::transition::TransitionMode;
use crate::kiosk::pipeline::{Pipeline, open_garments};
use crate::kiosk::stats::Stage;
use crate::skeleton::Extrinsics;
use crate::transfer::FeatureMode;

/// The settings one ablation row varies; everything else is the default.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Setting {
    /// Short name of the row ("default", "query=pose", ...).
    pub name: String,
    pub query: FeatureMode,
    pub warp: bool,
    #[serde(serialize_with = "transition_name")]
    pub transition: TransitionMode,
    pub lookahead: usize,
    pub lambda: f32,
}

/// The configuration spelling of a transition mode.
pub fn transition_str(m: TransitionMode) -> &'static str {
    match m {
        TransitionMode::Off => "off",
        TransitionMode::Crossfade => "crossfade",
        TransitionMode::Flow => "flow",
    }
}

fn transition_name<S: serde::Serializer>(m: &TransitionMode, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(transition_str(*m))
}

impl Setting {
    /// The defaults: motion query, MLS on, flow transitions, M = 10, lambda 100.
    pub fn default_row() -> Setting {
        Setting {
            name: "default".into(),
            query: FeatureMode::Motion,
            warp: true,
            transition: TransitionMode::Flow,
            lookahead: 10,
            lambda: 100.0,
        }
    }

    /// Every ablation of the evaluation, the default first; each row changes
    /// the settings its name lists (`key=value`, comma-separated).
    pub fn all() -> Vec<Setting> {
        let d = Setting::default_row();
        let mut v = vec![d.clone()];
        let with = |name: &str, f: &dyn Fn(&mut Setting)| {
            let mut s = d.clone();
            s.name = name.to_string();
            f(&mut s);
            s
        };
        v.push(with("query=pose", &|s| s.query = FeatureMode::Pose));
        v.push(with("warp=off", &|s| s.warp = false));
        v.push(with("transition=off", &|s| {
            s.transition = TransitionMode::Off
        }));
        v.push(with("transition=crossfade", &|s| {
            s.transition = TransitionMode::Crossfade
        }));
        for m in [0, 2, 5] {
            v.push(with(&format!("M={m}"), &|s| s.lookahead = m));
        }
        for l in [0.0f32, 10.0, 1000.0] {
            v.push(with(&format!("lambda={l}"), &|s| s.lambda = l));
        }
        // The pose query's own lambda sweep: its jump cost is lambda itself,
        // the motion query's is lambda times a motion distance, so the two
        // are compared at several lambdas, not only at the default.
        for l in [0.0f32, 10.0, 1000.0] {
            v.push(with(&format!("query=pose,lambda={l}"), &|s| {
                s.query = FeatureMode::Pose;
                s.lambda = l;
            }));
        }
        v
    }
}

/// Scores of one shown frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct FrameScore {
    /// Index of the shown frame in the shopper's recording.
    pub frame: usize,
    pub iou: f64,
    /// dB over the union of both masks; `None` when both are empty.
    pub psnr: Option<f64>,
    /// Mean distance of the placed model anchors (shoulders, hips) to the
    /// shopper's true joints, px.
    pub placement_px: f64,
    /// Mean consecutive-frame difference of the output minus that of the
    /// truth, in the garment region (`None` for the first scored frame).
    pub flicker: Option<f64>,
    /// The selection started a new run here (not counting the first).
    pub jump: bool,
    pub transition: bool,
    /// The pipeline's own time for the frame, ms.
    pub frame_ms: f64,
}

/// One aggregated ablation row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    pub setting: Setting,
    /// Mean garment-mask IoU.
    pub iou: f64,
    /// Mean PSNR (dB) inside the union of the masks.
    pub psnr: f64,
    pub placement_px: f64,
    pub flicker: f64,
    /// New runs per second of scored video.
    pub jump_rate: f64,
    /// Share of scored frames inside a transition.
    pub transition_share: f64,
    /// Look-ahead latency M / fps, ms (processing excluded).
    pub lookahead_latency_ms: f64,
    /// Mean pipeline time per frame, ms.
    pub frame_ms: f64,
    pub frames_scored: usize,
}

/// Aggregates per-frame scores into a row. `fps` converts frames to seconds.
pub fn aggregate(setting: &Setting, frames: &[FrameScore], fps: f64) -> Row {
    let iou: Vec<f64> = frames.iter().map(|f| f.iou).collect();
    let psnr: Vec<f64> = frames.iter().filter_map(|f| f.psnr).collect();
    let place: Vec<f64> = frames.iter().map(|f| f.placement_px).collect();
    let flicker: Vec<f64> = frames.iter().filter_map(|f| f.flicker).collect();
    let ms: Vec<f64> = frames.iter().map(|f| f.frame_ms).collect();
    let jumps = frames.iter().filter(|f| f.jump).count();
    let secs = frames.len() as f64 / fps;
    Row {
        setting: setting.clone(),
        iou: mean(&iou),
        psnr: mean(&psnr),
        placement_px: mean(&place),
        flicker: mean(&flicker),
        jump_rate: if secs > 0.0 { jumps as f64 / secs } else { 0.0 },
        transition_share: if frames.is_empty() {
            0.0
        } else {
            frames.iter().filter(|f| f.transition).count() as f64 / frames.len() as f64
        },
        lookahead_latency_ms: setting.lookahead as f64 * 1000.0 / fps,
        frame_ms: mean(&ms),
        frames_scored: frames.len(),
    }
}

/// The configuration of one setting: neutral camera (frames are fed by the
/// evaluation), the scenario's camera, the garment database.
pub fn config_for(sc: &Scenario, db: &std::path::Path, s: &Setting) -> Result<Config, EvalError> {
    let k = sc.intrinsics();
    let text = format!(
        "[garments]\nfiles = [{:?}]\npreload = \"all\"\n\n[camera]\nsource = \"neutral\"\nwidth = {}\nheight = {}\nfps = {}\n\n[camera.intrinsics]\nwidth = {}\nheight = {}\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n\n[display]\nkind = \"none\"\n\n[logging]\nlevel = \"warn\"\n",
        db.display().to_string(),
        sc.width,
        sc.height,
        sc.fps,
        k.width,
        k.height,
        k.fx,
        k.fy,
        k.cx,
        k.cy
    );
    let (mut cfg, _) = Config::from_str(&text, std::path::Path::new("<eval>"))
        .map_err(|e| EvalError::Config(Box::new(e)))?;
    let r = &mut cfg;
    r.camera.extrinsics = Extrinsics::default();
    r.transfer.mode = s.query;
    r.transfer.lookahead_frames = s.lookahead;
    r.transfer.lambda = s.lambda;
    r.render.mls.enabled = s.warp;
    r.transition.mode = s.transition;
    Ok(cfg)
}

/// Scratch kept between frames of one run.
struct Scratch {
    out_alpha: Vec<u8>,
    region: Vec<u8>,
    prev_region: Vec<u8>,
    union4: Vec<u8>,
    prev_out: Vec<u8>,
}

fn union_into(dst: &mut Vec<u8>, a: &[u8], b: &[u8]) {
    dst.clear();
    dst.extend(a.iter().zip(b).map(|(&x, &y)| {
        if x >= MASK_THRESHOLD || y >= MASK_THRESHOLD {
            255
        } else {
            0
        }
    }));
}

/// Runs one setting over one shopper and scores every shown frame.
pub fn run_shopper(
    sc: &Scenario,
    prep: &Prepared,
    shopper: &Shopper,
    s: &Setting,
) -> Result<Vec<FrameScore>, EvalError> {
    let cfg = config_for(sc, &prep.db_path, s)?;
    let garments = open_garments(&cfg);
    if garments.is_empty() {
        return Err(EvalError::NoGarment(prep.db_path.clone()));
    }
    let db = GarmentDb::open(&prep.db_path, &OpenOptions::default()).map_err(|source| {
        EvalError::Db {
            path: prep.db_path.clone(),
            source,
        }
    })?;
    let mut p = Pipeline::new(&cfg, garments, 0.0).map_err(|e| EvalError::Pipeline(e.into()))?;
    let k = sc.intrinsics();
    let ext = Extrinsics::default();
    let mut out = Vec::new();
    let mut sc_buf = Scratch {
        out_alpha: Vec::new(),
        region: Vec::new(),
        prev_region: Vec::new(),
        union4: Vec::new(),
        prev_out: Vec::new(),
    };
    let mut prev_shown: Option<usize> = None;
    let mut seen_decision = false;
    let dt = 1000.0 / sc.fps as f64;
    for (i, colour) in shopper.frames.iter().enumerate() {
        let mut sf = SkeletonFrame {
            t_ms: i as f64 * dt,
            seq: i as u64,
            ..SkeletonFrame::default()
        };
        // A frame whose skeleton has no usable joint (a skeleton source
        // that lost the shopper) reaches the pipeline as no body at all.
        let skeleton = shopper.track.frames[i];
        if skeleton.states.iter().any(|s| s.is_usable()) {
            sf.push(Body { id: 1, skeleton });
        }
        let rep = p.step(colour, &sf, i as f64 * dt, true);
        let (Some(d), Some(info)) = (rep.decision, rep.render) else {
            prev_shown = None;
            continue;
        };
        if !info.placed {
            prev_shown = None;
            continue;
        }
        let shown = rep.shown_frame as usize;
        let Some(truth) = shopper.truth.get(shown) else {
            continue;
        };
        let gt_alpha = &shopper.truth_alpha[shown];
        super::metrics::alpha_of(&p.shown_layer().image.data, &mut sc_buf.out_alpha);
        let composed = &p.composed().data;
        let iou = mask_iou(&sc_buf.out_alpha, gt_alpha);
        union_into(&mut sc_buf.region, &sc_buf.out_alpha, gt_alpha);
        let psnr = psnr_in(composed, &truth.data, &sc_buf.region);
        // Anchors: the placed model joints against the shopper's true ones.
        let frame = db.frame(d.db_frame).map_err(|source| EvalError::Db {
            path: prep.db_path.clone(),
            source,
        })?;
        let (truth_uv, truth_st) = project_joints(&shopper.truth_track.frames[shown], &k, &ext);
        let mut errs = Vec::with_capacity(4);
        for j in ANCHOR_JOINTS {
            let ji = j.index();
            if !truth_st[ji].is_usable() {
                continue;
            }
            let m = frame.joints_2d[ji];
            let placed = [
                info.scale * m[0] + info.translate[0],
                info.scale * m[1] + info.translate[1],
            ];
            let (dx, dy) = (placed[0] - truth_uv[ji][0], placed[1] - truth_uv[ji][1]);
            errs.push(((dx * dx + dy * dy) as f64).sqrt());
        }
        let placement_px = mean(&errs);
        let flicker = match prev_shown {
            Some(ps) if ps + 1 == shown => {
                union_into(&mut sc_buf.union4, &sc_buf.region, &sc_buf.prev_region);
                let fo = mean_abs_diff(composed, &sc_buf.prev_out, Some(&sc_buf.union4));
                let fg = mean_abs_diff(&truth.data, &shopper.truth[ps].data, Some(&sc_buf.union4));
                Some(fo - fg)
            }
            _ => None,
        };
        let jump = d.new_run && seen_decision;
        seen_decision = true;
        out.push(FrameScore {
            frame: shown,
            iou,
            psnr,
            placement_px,
            flicker,
            jump,
            transition: rep.transition,
            frame_ms: rep.stage_ms[Stage::Frame as usize],
        });
        std::mem::swap(&mut sc_buf.prev_region, &mut sc_buf.region);
        sc_buf.prev_out.clear();
        sc_buf.prev_out.extend_from_slice(composed);
        prev_shown = Some(shown);
    }
    Ok(out)
}

/// Per-frame scores of one setting, tagged with the shopper.
pub struct SettingRun {
    pub row: Row,
    pub frames: Vec<(String, FrameScore)>,
}

/// Runs every setting over every shopper.
pub fn run_all(
    sc: &Scenario,
    prep: &Prepared,
    settings: &[Setting],
) -> Result<Vec<SettingRun>, EvalError> {
    let mut runs = Vec::new();
    for s in settings {
        let t = std::time::Instant::now();
        let mut all = Vec::new();
        let mut tagged = Vec::new();
        for sh in &prep.shoppers {
            let f = run_shopper(sc, prep, sh, s)?;
            tagged.extend(f.iter().map(|x| (sh.name.clone(), *x)));
            all.extend(f);
        }
        let row = aggregate(s, &all, sc.fps as f64);
        eprintln!(
            "eval: {:<22} iou {:.3} psnr {:.2} dB placement {:.2} px flicker {:+.3} jumps {:.2}/s ({:.1} s)",
            s.name,
            row.iou,
            row.psnr,
            row.placement_px,
            row.flicker,
            row.jump_rate,
            t.elapsed().as_secs_f64()
        );
        runs.push(SettingRun {
            row,
            frames: tagged,
        });
    }
    Ok(runs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aggregation_of_known_frames() {
        let s = Setting::default_row();
        let f = |iou, psnr, flicker, jump| FrameScore {
            iou,
            psnr,
            placement_px: 2.0,
            flicker,
            jump,
            ..FrameScore::default()
        };
        let frames = [
            f(0.5, Some(20.0), None, false),
            f(0.7, None, Some(1.0), true),
            f(0.9, Some(30.0), Some(3.0), false),
        ];
        let r = aggregate(&s, &frames, 30.0);
        assert!((r.iou - 0.7).abs() < 1e-12);
        assert!((r.psnr - 25.0).abs() < 1e-12);
        assert!((r.flicker - 2.0).abs() < 1e-12);
        // One jump in 3 frames at 30 fps = 10 per second.
        assert!((r.jump_rate - 10.0).abs() < 1e-9);
        assert_eq!(r.frames_scored, 3);
        assert!((r.lookahead_latency_ms - 1000.0 / 3.0).abs() < 1e-9);
    }

    #[test]
    fn every_ablation_changes_what_its_name_says() {
        let all = Setting::all();
        let d = &all[0];
        assert_eq!(d.name, "default");
        for s in &all[1..] {
            let diffs = (s.query != d.query) as u32
                + (s.warp != d.warp) as u32
                + (s.transition != d.transition) as u32
                + (s.lookahead != d.lookahead) as u32
                + (s.lambda != d.lambda) as u32;
            assert_eq!(diffs as usize, s.name.split(',').count(), "{}", s.name);
        }
    }
}
