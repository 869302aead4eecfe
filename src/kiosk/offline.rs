//! Offline runs of the kiosk pipeline: a recording in, frames out. `replay`
//! and `demo` use this; the same [`Pipeline`] and [`Output`] as the daemon,
//! driven in lockstep (one colour frame and one skeleton frame per step, the
//! recording's own timestamps as the clock), so runs are deterministic.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;

use crate::config::Config;
use crate::hw::{ColourSource, SkeletonFrame, SkeletonSource};
use crate::imaging::RgbaImage;
use crate::kiosk::output::Output;
use crate::kiosk::pipeline::{FrameReport, Pipeline};
use crate::kiosk::stats::{Stage, Stats};

/// How long a source may take to deliver one frame offline before the run
/// counts it as finished.
const OFFLINE_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

/// A scripted action at an input frame (the demo presses "next").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scripted {
    NextGarment,
}

/// What an offline run produced.
#[derive(Clone, Debug, Default)]
pub struct OfflineSummary {
    pub frames: u64,
    pub frames_with_garment: u64,
    pub wall_s: f64,
    pub stats: Stats,
    pub switches: u32,
}

impl OfflineSummary {
    /// Frames per second of the pipeline alone (median frame time).
    pub fn pipeline_fps(&self) -> f64 {
        let p50 = self.stats.stage(Stage::Frame).quantile_ms(0.5);
        if p50 > 0.0 { 1000.0 / p50 } else { 0.0 }
    }

    /// A multi-line summary for the terminal.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "frames: {} ({} with a garment), jumps: {}, transitions: {}, garment switches: {}\n",
            self.frames,
            self.frames_with_garment,
            self.stats.jumps,
            self.stats.transitions,
            self.switches
        );
        s += &format!(
            "wall time: {:.1} s ({:.0} frames/s including decoding and PNG output)\n",
            self.wall_s,
            self.frames as f64 / self.wall_s.max(1e-9)
        );
        s += &format!(
            "pipeline: {:.0} frames/s (median frame time)\n",
            self.pipeline_fps()
        );
        s += "per stage, ms (p50 / p99):";
        for st in Stage::ALL {
            let h = self.stats.stage(st);
            if h.count() > 0 {
                s += &format!(
                    " {} {:.3}/{:.3}",
                    st.name(),
                    h.quantile_ms(0.5),
                    h.quantile_ms(0.99)
                );
            }
        }
        s
    }
}

/// Writes one JSON object per frame (the `--trace` file).
pub struct Trace {
    file: std::io::BufWriter<std::fs::File>,
    path: PathBuf,
}

impl Trace {
    pub fn create(path: &std::path::Path) -> anyhow::Result<Trace> {
        let f = std::fs::File::create(path)
            .with_context(|| format!("{}: cannot create the trace", path.display()))?;
        Ok(Trace {
            file: std::io::BufWriter::new(f),
            path: path.to_path_buf(),
        })
    }

    fn write(
        &mut self,
        frame: u64,
        r: &FrameReport,
        tracker: Option<serde_json::Value>,
    ) -> anyhow::Result<()> {
        let d = r.decision;
        let ri = r.render;
        let mut obj = serde_json::json!({
            "frame": frame,
            "shown_frame": r.shown_frame,
            "state": r.state.map(|s| s.name()),
            "db_frame": d.map(|d| d.db_frame),
            "clip": d.map(|d| d.clip),
            "d": d.map(|d| d.d_mm),
            "jump": d.map(|d| d.new_run),
            "window_cost": d.map(|d| d.window_cost),
            "yaw_err_deg": d.map(|d| d.yaw_err_deg),
            "fallback": d.map(|d| d.fallback),
            "folds": ri.map(|i| i.folds),
            "hidden": r.hidden,
            "translate": ri.map(|i| i.translate),
            "scale": ri.map(|i| i.scale),
            "bbox": ri.map(|i| i.bbox),
            "transition": r.transition,
            "ms": Stage::ALL.iter().map(|s| (s.name().to_string(), serde_json::Value::from(r.stage_ms[*s as usize]))).collect::<serde_json::Map<_, _>>(),
        });
        if let (Some(t), Some(o)) = (tracker, obj.as_object_mut()) {
            o.insert("tracker".into(), t);
        }
        writeln!(self.file, "{obj}").with_context(|| format!("{}: write", self.path.display()))
    }

    fn finish(mut self) -> anyhow::Result<()> {
        self.file
            .flush()
            .with_context(|| format!("{}: write", self.path.display()))
    }
}

/// Runs `pipeline` over the recording until either source ends.
#[allow(clippy::too_many_arguments)]
pub fn run(
    cfg: &Config,
    pipeline: &mut Pipeline,
    colour: &mut dyn ColourSource,
    skeletons: &mut dyn SkeletonSource,
    outputs: &mut [Output],
    mut trace: Option<Trace>,
    script: &[(u64, Scripted)],
    max_frames: Option<u64>,
) -> anyhow::Result<OfflineSummary> {
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let mut img = RgbaImage::new(w, h);
    let mut skel = SkeletonFrame::default();
    let mut summary = OfflineSummary::default();
    let t0 = std::time::Instant::now();
    let mut frame = 0u64;
    loop {
        if max_frames.is_some_and(|m| frame >= m) {
            break;
        }
        if !skeletons
            .poll(&mut skel, OFFLINE_WAIT)
            .context("skeleton source")?
        {
            break;
        }
        if colour
            .next_frame(&mut img, OFFLINE_WAIT)
            .context("colour source")?
            .is_none()
        {
            break;
        }
        let now_ms = skel.t_ms;
        for (at, what) in script {
            if *at == frame {
                match what {
                    Scripted::NextGarment => {
                        pipeline.next_garment(now_ms)?;
                        summary.switches += 1;
                    }
                }
            }
        }
        let rep = pipeline.step(&img, &skel, now_ms, true);
        if let Some((old, new)) = rep.changed {
            tracing::info!(frame, "state={new} (was {old})");
        }
        pipeline.overlay();
        let t_show = std::time::Instant::now();
        for o in outputs.iter_mut() {
            o.show_screen(&pipeline.screen())
                .with_context(|| o.describe())?;
        }
        if !outputs.is_empty() {
            let show_ms = t_show.elapsed().as_secs_f64() * 1000.0;
            pipeline.record_display(show_ms);
        }
        if !pipeline.shown_layer().is_empty() {
            summary.frames_with_garment += 1;
        }
        if let Some(t) = trace.as_mut() {
            t.write(frame, &rep, skeletons.tracker_trace())?;
        }
        frame += 1;
    }
    if let Some(t) = trace {
        t.finish()?;
    }
    summary.frames = frame;
    summary.wall_s = t0.elapsed().as_secs_f64();
    summary.stats = pipeline.stats().clone();
    Ok(summary)
}
