//! The validated sections of [`Config`](super::Config): what the file's
//! tables mean once checked. Durations are [`Duration`]s, the SIMD cap a
//! [`SimdLevel`], addresses parsed, paths resolved against the file's
//! folder. Sections compare with `==` (a reload tells which changed).
//!
//! The pipeline's parameter tables (`[filter]`, `[transfer]`, `[render]`,
//! `[transition]`, `[tracker]`, the selectors, `[kinect]`) are the owning
//! modules' own types, read and validated as they are.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::Invalid;
use super::raw::MAX_GARMENTS;
pub use super::raw::{CameraKind, DisplayKind, ScaleKind, SkeletonKind};
use crate::garment::Preload;
use crate::hw::capture::PixelFormat;
use crate::hw::evdev_keys::KeyOptions;
use crate::hw::gpio::GpioOptions;
use crate::hw::selector::gesture::GestureParams;
use crate::hw::udp::AllowedNet;
use crate::simd::SimdLevel;
use crate::skeleton::{Extrinsics, Intrinsics};

/// `[kiosk]`: the frame loop and the screens.
#[derive(Debug, Clone, PartialEq)]
pub struct Kiosk {
    /// Frame rate of the loop when the camera does not pace it.
    pub fps: f32,
    /// Highest SIMD level any stage may use; `None`: the best this CPU has.
    pub simd: Option<SimdLevel>,
    /// How long the garment stays after the shopper is lost.
    pub lost_hold: Duration,
    /// Fade-out after the hold.
    pub lost_fade: Duration,
    /// Cross-fade when the garment changes.
    pub switch_fade: Duration,
    /// Invitation shown in the attract state.
    pub attract_text: String,
    /// Shown on the fault screen.
    pub fault_text: String,
    /// Stats line period in the log.
    pub stats_interval: Duration,
    /// Snapshots (a selector action) are taken; PNGs go to `snapshot_dir`.
    pub snapshots: bool,
    pub snapshot_dir: PathBuf,
}

impl Kiosk {
    /// The SIMD level every stage is capped to on this CPU.
    pub fn simd_level(&self) -> SimdLevel {
        SimdLevel::capped(self.simd)
    }
}

/// `[garments]`: which databases to offer, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Garments {
    /// Folder of `.garment` files (taken in name order) when `files` is empty.
    pub dir: PathBuf,
    /// Explicit list, in display order; overrides `dir`.
    pub files: Vec<PathBuf>,
    /// Position of the garment shown first.
    pub start: u32,
    /// What to fault into memory at start.
    pub preload: Preload,
}

impl Garments {
    /// The garment files in display order: `files` (each must exist), else
    /// the `*.garment` files of `dir` in name order (not hidden ones, at
    /// most [`MAX_GARMENTS`]). A missing folder yields no garments (the
    /// daemon shows its fault screen).
    pub fn in_order(&self) -> Result<Vec<PathBuf>, Invalid> {
        if !self.files.is_empty() {
            for (i, f) in self.files.iter().enumerate() {
                if !f.is_file() {
                    return Err(Invalid::new(
                        format!("garments.files.{i}"),
                        format!("{} does not exist", f.display()),
                    ));
                }
            }
            return Ok(self.files.clone());
        }
        let Ok(rd) = std::fs::read_dir(&self.dir) else {
            return Ok(Vec::new());
        };
        let mut v: Vec<PathBuf> = Vec::new();
        for p in rd.filter_map(|e| e.ok().map(|e| e.path())) {
            // Hidden files are skipped: an install copies to `.x.garment`
            // first and renames it into place (deployment notes).
            let hidden = p
                .file_name()
                .is_some_and(|n| n.as_encoded_bytes().starts_with(b"."));
            if p.extension().is_some_and(|e| e == "garment") && !hidden {
                if v.len() == MAX_GARMENTS {
                    return Err(Invalid::new(
                        "garments.dir",
                        format!(
                            "{} holds more than {MAX_GARMENTS} .garment files",
                            self.dir.display()
                        ),
                    ));
                }
                v.push(p);
            }
        }
        v.sort();
        Ok(v)
    }
}

/// `[camera]`: the colour camera the mirror shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub source: CameraKind,
    /// V4L2 device path (or a /dev/v4l/by-id link).
    pub device: PathBuf,
    /// Pixel format to ask for; `None`: whichever the camera offers first
    /// among those the capture code reads.
    pub format: Option<PixelFormat>,
    pub width: u32,
    pub height: u32,
    pub fps: f32,
    /// Replay: folder of frames (a recording's `frames/`).
    pub replay_dir: PathBuf,
    pub replay_loop: bool,
    /// Colour camera intrinsics at `width` x `height`.
    pub intrinsics: Intrinsics,
    /// Skeleton sensor to colour camera.
    pub extrinsics: Extrinsics,
}

/// The UDP skeleton feed's socket and senders.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UdpFeed {
    pub listen: SocketAddr,
    pub allow: Vec<AllowedNet>,
}

/// `[skeleton]`: where the skeletons come from.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    pub source: SkeletonKind,
    /// The feed's address and senders: `Some` exactly when `source` is
    /// [`SkeletonKind::Udp`] (the keys are only checked then).
    pub udp: Option<UdpFeed>,
    /// Replay: a track file.
    pub replay_track: PathBuf,
    pub replay_loop: bool,
    /// Tracker: a depth recording folder; empty: the live `depth_device`.
    pub depth_dir: PathBuf,
    /// Tracker: the V4L2 depth device.
    pub depth_device: PathBuf,
    /// Tracker on `depth_device`: the diagnostic trace file; empty: none.
    pub tracker_trace: PathBuf,
}

/// `[display]`: where frames go. The file's table is already typed and
/// checked as it is read, so the section is that table.
pub use super::raw::DisplaySection as Display;

/// `[selector]`: what changes the garment.
#[derive(Debug, Clone, PartialEq)]
pub struct Selector {
    pub gpio: GpioOptions,
    pub keys: KeyOptions,
    pub gestures: GestureParams,
}

/// `[logging]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Logging {
    /// "error", "warn", "info", "debug" or "trace" (RUST_LOG overrides).
    pub level: String,
}

/// `[metrics]`: the Prometheus text file for node_exporter.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Metrics {
    pub enabled: bool,
    pub dir: PathBuf,
    /// How often the file is published.
    pub interval: Duration,
}

/// `[status]`: the small JSON file the daemon rewrites every second.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    pub enabled: bool,
    pub path: PathBuf,
}

/// `kiosk.simd`: `None` for "auto".
pub(super) fn simd_cap(s: &str) -> Result<Option<SimdLevel>, String> {
    match s {
        "auto" => Ok(None),
        "scalar" => Ok(Some(SimdLevel::Scalar)),
        "sse41" | "sse4.1" => Ok(Some(SimdLevel::Sse41)),
        "avx2" => Ok(Some(SimdLevel::Avx2)),
        _ => Err(format!("`{s}`: expected auto, avx2, sse41 or scalar")),
    }
}

/// `camera.format`: `None` for "auto".
pub(super) fn camera_format(s: &str) -> Result<Option<PixelFormat>, String> {
    match s {
        "auto" => Ok(None),
        "yuyv" => Ok(Some(PixelFormat::Yuyv)),
        "mjpeg" => Ok(Some(PixelFormat::Mjpeg)),
        "rgb24" => Ok(Some(PixelFormat::Rgb24)),
        "bgr24" => Ok(Some(PixelFormat::Bgr24)),
        "grbg" => Ok(Some(PixelFormat::Grbg)),
        _ => Err(format!(
            "`{s}`: expected auto, yuyv, mjpeg, rgb24, bgr24 or grbg"
        )),
    }
}

/// Calls `f` with the dotted key and the value of every path the file can
/// hold (`garments.files` once per entry): the paths anchored at the file's
/// folder.
pub(super) fn for_each_path(c: &mut super::Config, mut f: impl FnMut(&'static str, &mut PathBuf)) {
    f("kiosk.snapshot_dir", &mut c.kiosk.snapshot_dir);
    f("garments.dir", &mut c.garments.dir);
    for p in &mut c.garments.files {
        f("garments.files", p);
    }
    f("camera.replay_dir", &mut c.camera.replay_dir);
    f("skeleton.replay_track", &mut c.skeleton.replay_track);
    f("skeleton.depth_dir", &mut c.skeleton.depth_dir);
    f("display.path", &mut c.display.path);
    f("metrics.dir", &mut c.metrics.dir);
    f("status.path", &mut c.status.path);
}
