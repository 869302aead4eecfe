//! `fitmirror render`: one composed screen frame, offline. A technician's
//! answer to "what will the mirror show with this configuration, this
//! camera picture and this shopper": the daemon's [`Pipeline`] runs in
//! lockstep over a skeleton track with the same still camera picture every
//! frame, until the picture settles, and the last frame is written as the
//! screen would show it (rotation, mirroring and scaling of `[display]`).
//!
//! Owns: the still colour input, the settle rule and the screen-size rule.
//! Settled means: the kiosk is in `fitting` and the composed frame has not
//! changed for [`SETTLE_FRAMES`] frames in a row (a still shopper and a
//! garment that has stopped moving); `--frames N` instead takes frame N,
//! settled or not. The clock is the track's own timestamps, so a render is
//! deterministic: the same inputs give the same bytes.
//!
//! Must never: open a device (camera, display, buttons, Kinect); it reads
//! the configuration, the garments, the track and the picture only.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context as _;

use crate::config::Config;
use crate::config::SkeletonKind;
use crate::hw::replay::{ReplaySkeleton, TrackReplayOptions};
use crate::hw::{SkeletonFrame, SkeletonSource};
use crate::imaging::RgbaImage;
use crate::imaging::convert::Converter;
use crate::imaging::pixfmt::FrameLayout;
use crate::kiosk::output::convert_params;
use crate::kiosk::pipeline::{Pipeline, open_garments};
use crate::kiosk::state::State;
use crate::util::UsageError;

/// The composed frame must stay unchanged for this many frames in a row
/// (in `fitting`) to count as settled: longer than a look-ahead window's
/// worth of decisions at the default `lookahead_frames` (10).
pub const SETTLE_FRAMES: u64 = 15;
/// Without `--frames`, give up when nothing settled after this many frames.
pub const MAX_SETTLE_FRAMES: u64 = 900;
/// An unpaced track replay delivers at once; this only bounds a stall.
const TRACK_WAIT: Duration = Duration::from_secs(5);

/// Arguments of `fitmirror render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// Configuration file (garments, camera size, transfer, rendering and display settings).
    #[arg(long)]
    pub config: PathBuf,
    /// The camera picture (PNG or JPEG of camera.width x camera.height), used for every frame.
    #[arg(long)]
    pub camera_frame: PathBuf,
    /// Skeleton track (the project's CSV or a PRECOG recording); default:
    /// skeleton.replay_track of the configuration.
    #[arg(long)]
    pub skeleton: Option<PathBuf>,
    /// The PNG to write: the screen's picture.
    #[arg(long)]
    pub out: PathBuf,
    /// Take frame N (from 1) instead of waiting for the picture to settle.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Screen size WIDTHxHEIGHT; default: display.width/height, or the
    /// camera size (turned for rotation 90/270) when those are 0.
    #[arg(long, value_parser = parse_size)]
    pub screen: Option<(u32, u32)>,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| (1..=8192).contains(&n))
            .ok_or_else(|| format!("{s:?}: sizes are 1..8192"))
    };
    Ok((num(w)?, num(h)?))
}

/// The screen size `run` would use for a file or PNG display: the
/// configured size, else the camera size turned by the rotation.
pub fn screen_size(cfg: &Config) -> (u32, u32) {
    let d = &cfg.display;
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    if d.width != 0 && d.height != 0 {
        (d.width, d.height)
    } else if matches!(d.rotation, 90 | 270) {
        (h, w)
    } else {
        (w, h)
    }
}

/// What a render did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RenderSummary {
    /// Frames run through the pipeline.
    pub frames: u64,
    /// The frame the picture stopped changing at (`None`: not settled).
    pub settled_at: Option<u64>,
    /// The kiosk's state at the last frame.
    pub state: State,
}

/// Loads a picture as an opaque premultiplied frame of exactly `w` x `h`.
pub fn load_camera_frame(path: &Path, w: u32, h: u32) -> anyhow::Result<RgbaImage> {
    let img = image::open(path)
        .map_err(|e| UsageError::caused(format!("{}: cannot read the picture", path.display()), e))?
        .to_rgba8();
    if img.dimensions() != (w, h) {
        return Err(UsageError::new(format!(
            "{}: the picture is {}x{}, camera.width/height say {w}x{h}",
            path.display(),
            img.width(),
            img.height()
        ))
        .into());
    }
    let mut frame = RgbaImage::from_straight_image(&img);
    for px in frame.data.chunks_exact_mut(4) {
        px[3] = 255;
    }
    Ok(frame)
}

/// Runs `pipeline` over `skeletons` with `camera` as every colour frame;
/// stops at frame `frames` when given, else once settled (see the module
/// doc). The result is in `pipeline.composed()`.
pub fn compose(
    pipeline: &mut Pipeline,
    camera: &RgbaImage,
    skeletons: &mut dyn SkeletonSource,
    frames: Option<u64>,
) -> anyhow::Result<RenderSummary> {
    let limit = frames.unwrap_or(MAX_SETTLE_FRAMES);
    let mut skel = SkeletonFrame::default();
    let mut last = RgbaImage::new(camera.width, camera.height);
    let mut unchanged = 0u64;
    let mut settled_at = None;
    let mut n = 0u64;
    while n < limit {
        if !skeletons
            .poll(&mut skel, TRACK_WAIT)
            .context("skeleton track")?
        {
            break;
        }
        pipeline.step(camera, &skel, skel.t_ms, true);
        pipeline.overlay();
        n += 1;
        let same = pipeline.composed().data == last.data;
        last.data.copy_from_slice(&pipeline.composed().data);
        if same && pipeline.state() == State::Fitting {
            unchanged += 1;
            if unchanged >= SETTLE_FRAMES && settled_at.is_none() {
                settled_at = Some(n - SETTLE_FRAMES);
                if frames.is_none() {
                    break;
                }
            }
        } else {
            unchanged = 0;
            settled_at = None;
        }
    }
    Ok(RenderSummary {
        frames: n,
        settled_at,
        state: pipeline.state(),
    })
}

/// Runs `fitmirror render`.
pub fn run(a: &RenderArgs) -> anyhow::Result<()> {
    let (cfg, warnings) = Config::load(&a.config).map_err(UsageError::of)?;
    for w in warnings {
        tracing::debug!("{w}");
    }
    if a.frames == Some(0) {
        return Err(UsageError::new("--frames: must be at least 1").into());
    }
    let track = match (&a.skeleton, cfg.skeleton.source) {
        (Some(t), _) => t.clone(),
        (None, SkeletonKind::Replay) => cfg.skeleton.replay_track.clone(),
        (None, SkeletonKind::Udp) => {
            return Err(UsageError::new(format!(
                "{}: skeleton.source is \"udp\": give a track with --skeleton",
                a.config.display()
            ))
            .into());
        }
        (None, SkeletonKind::Tracker) => {
            return Err(UsageError::new(format!(
                "{}: skeleton.source is \"tracker\": give a track with --skeleton",
                a.config.display()
            ))
            .into());
        }
    };
    if !track.is_file() {
        return Err(UsageError::new(format!("{}: no such track file", track.display())).into());
    }
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let camera = load_camera_frame(&a.camera_frame, w, h)?;
    let garments = open_garments(&cfg);
    if garments.is_empty() {
        return Err(UsageError::new(format!(
            "{}: no usable garment database (garments.dir = {})",
            a.config.display(),
            cfg.garments.dir.display()
        ))
        .into());
    }
    let mut skeletons = ReplaySkeleton::open(
        &track,
        TrackReplayOptions {
            paced: false,
            looping: cfg.skeleton.replay_loop,
            max_gap_ms: cfg.engagement.lost_after_ms(),
            ..TrackReplayOptions::default()
        },
    )
    .map_err(|e| UsageError::caused(track.display().to_string(), e))?;
    let (sw, sh) = a.screen.unwrap_or_else(|| screen_size(&cfg));
    let level = cfg.kiosk.simd_level();
    let layout = FrameLayout::rgba8888(sw, sh);
    let converter = Converter::new(w, h, &layout, &convert_params(&cfg), level)
        .map_err(|e| UsageError::caused(format!("screen {sw}x{sh}"), e))?;
    let mut pipeline = Pipeline::new(&cfg, garments, 0.0)?;
    let s = compose(&mut pipeline, &camera, &mut skeletons, a.frames)?;
    if a.frames.is_some_and(|want| s.frames < want) {
        anyhow::bail!(
            "{}: the track ended after {} frames (skeleton.replay_loop is off)",
            track.display(),
            s.frames
        );
    }
    if a.frames.is_none() && s.settled_at.is_none() {
        anyhow::bail!(
            "the picture did not settle within {} frames (state {}): pass --frames N to take a frame anyway",
            s.frames,
            s.state
        );
    }
    let mut screen = vec![0u8; layout.frame_bytes()];
    // The daemon's own path: the fused pass in the steady state.
    pipeline
        .screen()
        .convert(&converter, &mut screen)
        .context("screen conversion")?;
    crate::hw::display_file::write_png_rgba(&a.out, sw, sh, &screen)
        .with_context(|| format!("{}: cannot write", a.out.display()))?;
    match s.settled_at {
        Some(at) => crate::outln!(
            "{}: frame {} of {sw}x{sh}, state {}, settled at frame {at}",
            a.out.display(),
            s.frames,
            s.state
        ),
        None => crate::outln!(
            "{}: frame {} of {sw}x{sh}, state {} (not settled)",
            a.out.display(),
            s.frames,
            s.state
        ),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screen_sizes_parse() {
        assert_eq!(parse_size("640x480"), Ok((640, 480)));
        assert_eq!(parse_size("1080X1920"), Ok((1080, 1920)));
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x480").is_err());
        assert!(parse_size("640x-1").is_err());
    }
}
