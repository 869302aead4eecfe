//! `fitmirror replay`: a skeleton recording (and optionally its video) in,
//! the mirror's frames out, through the daemon's pipeline. Without video the
//! garment is drawn over a neutral backdrop: this also dresses a virtual
//! character from motion capture, as the paper suggests.

use std::path::PathBuf;

use crate::config::Config;
use crate::config::DisplayKind;
use crate::hw::ColourSource;
use crate::hw::replay::{
    NeutralColour, ReplayColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions, frames_dir,
};
use crate::kiosk::offline::{self, Trace};
use crate::kiosk::output::Output;
use crate::kiosk::pipeline::{Pipeline, open_garments};
use crate::util::UsageError;

/// Arguments of `fitmirror replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Configuration file (garments, transfer, rendering settings).
    #[arg(long)]
    pub config: PathBuf,
    /// Skeleton track (the project's CSV or a PRECOG recording).
    #[arg(long, required_unless_present = "depth", conflicts_with = "depth")]
    pub skeleton: Option<PathBuf>,
    /// Instead of a track: a depth recording (`fitmirror synth depth`
    /// layout) run through the built-in tracker (the configuration's
    /// `[tracker]` and `[engagement]`).
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Colour frames (a recording folder or its frames/); without it, a neutral backdrop.
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Folder for the output frames (PNG).
    #[arg(long)]
    pub out: PathBuf,
    /// One JSON object per input frame: decision, placement, timings.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Write every Nth frame (default: the configuration's display.every_n).
    #[arg(long)]
    pub every: Option<u32>,
    /// Stop after this many frames.
    #[arg(long)]
    pub max_frames: Option<u64>,
}

/// Runs a replay.
pub fn run(a: &ReplayArgs) -> anyhow::Result<()> {
    let (mut cfg, warnings) = Config::load(&a.config).map_err(UsageError::of)?;
    for w in warnings {
        tracing::debug!("{w}");
    }
    if let Some(sk) = &a.skeleton
        && !sk.is_file()
    {
        return Err(UsageError::new(format!("{}: no such track file", sk.display())).into());
    }
    if let Some(d) = &a.depth
        && !d.join("depth.toml").is_file()
    {
        return Err(UsageError::new(format!(
            "{}: not a depth recording (no depth.toml)",
            d.display()
        ))
        .into());
    }
    cfg.display.kind = DisplayKind::Png;
    cfg.display.path = a.out.clone();
    if let Some(n) = a.every {
        cfg.display.every_n = n.max(1);
    }
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let fast = ReplayOptions {
        paced: false,
        ..ReplayOptions::default()
    };
    let mut colour: Box<dyn ColourSource> = match &a.video {
        Some(v) => {
            let c = ReplayColour::open(&frames_dir(v), fast)?;
            if c.size() != (w, h) {
                return Err(UsageError::new(format!(
                    "{}: frames are {}x{}, camera.width/height in {} say {w}x{h}",
                    v.display(),
                    c.size().0,
                    c.size().1,
                    a.config.display()
                ))
                .into());
            }
            Box::new(c)
        }
        None => Box::new(NeutralColour::grey(
            w,
            h,
            ReplayOptions {
                looping: true,
                ..fast
            },
        )?),
    };
    let mut skel: Box<dyn crate::hw::SkeletonSource> = match (&a.skeleton, &a.depth) {
        (Some(sk), _) => Box::new(ReplaySkeleton::open(
            sk,
            TrackReplayOptions {
                paced: false,
                max_gap_ms: cfg.engagement.lost_after_ms(),
                ..TrackReplayOptions::default()
            },
        )?),
        (None, Some(d)) => Box::new(crate::tracker::TrackerSource::open(
            d,
            cfg.tracker.clone(),
            &cfg.engagement,
            false,
        )?),
        (None, None) => return Err(UsageError::new("give --skeleton or --depth").into()),
    };
    let garments = open_garments(&cfg);
    if garments.is_empty() {
        return Err(UsageError::new(format!(
            "{}: no usable garment database (garments.dir = {})",
            a.config.display(),
            cfg.garments.dir.display()
        ))
        .into());
    }
    let level = cfg.kiosk.simd_level();
    let mut outputs = vec![Output::open(&cfg, w, h, level)?];
    let mut pipeline = Pipeline::new(&cfg, garments, 0.0)?;
    let trace = a.trace.as_deref().map(Trace::create).transpose()?;
    let summary = offline::run(
        &cfg,
        &mut pipeline,
        colour.as_mut(),
        skel.as_mut(),
        &mut outputs,
        trace,
        &[],
        a.max_frames,
    )?;
    crate::outln!("{}", summary.describe());
    Ok(())
}
