//! `fitmirror record`: colour frames and skeletons into a capture folder
//! ([`crate::hw::record`]), from the sources the command line or the
//! kiosk's configuration names.

use std::path::PathBuf;

use crate::hw::record::{RecordError, RecordOptions, Recorder};
use crate::hw::{ColourSource, SkeletonSource};
use crate::util::UsageError;

/// Arguments of `fitmirror record`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("colour").required(true).args(["video", "replay_frames", "config"])))]
#[command(group(clap::ArgGroup::new("skeletons").required(true).args(["udp", "replay_skeleton", "config"])))]
pub struct RecordArgs {
    /// Take the sources (camera, skeleton feed, intrinsics) from the kiosk's
    /// configuration file; explicit source options override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// V4L2 colour camera (device node or /dev/v4l/by-id link; needs the v4l2 feature).
    #[arg(long, value_name = "PATH")]
    pub video: Option<PathBuf>,
    /// Capture size and rate asked of --video.
    #[arg(long, default_value_t = crate::hw::capture::DEFAULT_WIDTH)]
    pub width: u32,
    #[arg(long, default_value_t = crate::hw::capture::DEFAULT_HEIGHT)]
    pub height: u32,
    #[arg(long, default_value_t = crate::hw::capture::DEFAULT_FPS)]
    pub fps: u32,
    /// Replay a frames folder (DIR or DIR/frames) instead of a camera.
    #[arg(long, value_name = "DIR")]
    pub replay_frames: Option<PathBuf>,
    /// Listen for skeletons on this UDP address (e.g. 127.0.0.1:7150).
    #[arg(long, value_name = "ADDR")]
    pub udp: Option<std::net::SocketAddr>,
    /// Replay a skeleton track file instead.
    #[arg(long, value_name = "FILE")]
    pub replay_skeleton: Option<PathBuf>,
    /// Play replays as fast as possible instead of in real time.
    #[arg(long)]
    pub unpaced: bool,
    /// Recording length, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Output folder (new or empty).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `fitmirror record` with the sources named on the command line.
pub fn run(a: &RecordArgs) -> anyhow::Result<()> {
    let cfg = match &a.config {
        Some(p) => Some(crate::config::Config::load(p).map_err(UsageError::of)?.0),
        None => None,
    };
    let opts = RecordOptions {
        seconds: a.seconds,
        camera: cfg.as_ref().map(|c| c.camera.intrinsics),
    };
    opts.validate()
        .map_err(|m| UsageError::new(format!("--seconds: {m}")))?;
    let mut colour: Box<dyn ColourSource> = match (&a.video, &a.replay_frames) {
        (Some(dev), _) => Box::new(crate::hw::v4l2::V4l2Colour::open(
            &crate::hw::capture::CaptureOptions {
                device: dev.clone(),
                width: a.width,
                height: a.height,
                fps: a.fps,
                ..crate::hw::capture::CaptureOptions::default()
            },
        )?),
        (None, Some(dir)) => Box::new(
            crate::hw::replay::ReplayColour::open(
                dir,
                crate::hw::replay::ReplayOptions {
                    paced: !a.unpaced,
                    ..crate::hw::replay::ReplayOptions::default()
                },
            )
            .map_err(|e| UsageError::caused("--replay-frames", e))?,
        ),
        (None, None) => match &cfg {
            Some(c) => crate::kiosk::daemon::open_colour(c)?,
            None => {
                return Err(UsageError::new("give --video, --replay-frames or --config").into());
            }
        },
    };
    let mut skeleton: Box<dyn SkeletonSource> = match (&a.udp, &a.replay_skeleton) {
        (Some(addr), _) => Box::new(crate::hw::udp::UdpSkeletonSource::bind(
            crate::hw::udp::UdpOptions {
                bind: *addr,
                ..crate::hw::udp::UdpOptions::default()
            },
        )?),
        (None, Some(file)) => Box::new(
            crate::hw::replay::ReplaySkeleton::open(
                file,
                crate::hw::replay::TrackReplayOptions {
                    paced: !a.unpaced,
                    ..crate::hw::replay::TrackReplayOptions::default()
                },
            )
            .map_err(|e| UsageError::caused("--replay-skeleton", e))?,
        ),
        (None, None) => match &cfg {
            Some(c) => crate::kiosk::daemon::open_skeletons(c, &Default::default())?,
            None => {
                return Err(UsageError::new("give --udp, --replay-skeleton or --config").into());
            }
        },
    };
    let mut rec = Recorder::new(&a.out, opts).map_err(|e| match e {
        RecordError::NotEmpty { .. } => anyhow::Error::new(UsageError::of(e)),
        other => other.into(),
    })?;
    eprintln!(
        "recording {} s from {} and {} into {}",
        a.seconds,
        colour.describe(),
        skeleton.describe(),
        a.out.display()
    );
    let s = rec.run(colour.as_mut(), skeleton.as_mut())?;
    crate::outln!(
        "{}: {} frames ({} with a skeleton), {:.2} s{}",
        a.out.display(),
        s.frames,
        s.frames_with_skeleton,
        s.seconds,
        if s.ended_early {
            "; the colour source stopped early"
        } else {
            ""
        }
    );
    Ok(())
}
