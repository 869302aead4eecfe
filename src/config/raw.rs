//! The configuration file as serde sees it: one struct per TOML table,
//! unknown keys refused, every key optional with the default documented in
//! `config/fitmirror.toml`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use super::{Invalid, Warning, sections};
use crate::garment::Preload;
use crate::hw::evdev_keys::KeyOptions;
use crate::hw::gpio::GpioOptions;
use crate::hw::kinect_usb::KinectMotorOptions;
use crate::hw::selector::gesture::GestureParams;
use crate::imaging::garment_render::RenderParams;
use crate::imaging::transition::TransitionParams;
use crate::skeleton::filter::HoltParams;
use crate::skeleton::{EngagementZone, Extrinsics, Intrinsics};
use crate::transfer::TransferParams;
use crate::util::param::ParamError;

/// The whole file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawConfig {
    pub kiosk: KioskSection,
    pub garments: GarmentsSection,
    pub engagement: EngagementSection,
    pub camera: CameraSection,
    pub skeleton: SkeletonSection,
    pub filter: HoltParams,
    pub transfer: TransferParams,
    pub render: RenderParams,
    pub transition: TransitionParams,
    pub display: DisplaySection,
    pub selector: SelectorSection,
    pub kinect: KinectMotorOptions,
    pub logging: LoggingSection,
    /// Metrics for node_exporter's textfile collector.
    pub metrics: MetricsSection,
    /// The status file `fitmirror status` reads.
    pub status: StatusSection,
    /// The depth tracker (`[skeleton] source = "tracker"`).
    pub tracker: crate::tracker::TrackerParams,
}

/// `[selector]`: what changes the garment.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectorSection {
    /// GPIO buttons: `[[selector.gpio.buttons]]`.
    pub gpio: GpioOptions,
    /// Key input devices: `[[selector.keys.devices]]`.
    pub keys: KeyOptions,
    /// Gestures from the shopper's own skeleton: `[selector.gestures]`.
    pub gestures: GestureParams,
}

/// `[kiosk]`: the frame loop and the screens.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KioskSection {
    /// Frame rate of the loop when the camera does not pace it.
    pub fps: f32,
    /// Highest SIMD level to use: "auto", "avx2", "sse4.1" or "scalar".
    pub simd: String,
    /// How long the garment stays after the shopper is lost.
    pub lost_hold_ms: u32,
    /// Fade-out after the hold.
    pub lost_fade_ms: u32,
    /// Cross-fade when the garment changes.
    pub switch_fade_ms: u32,
    /// Invitation shown in the attract state.
    pub attract_text: String,
    /// Shown on the fault screen.
    pub fault_text: String,
    /// Stats line period in the log.
    pub stats_interval_s: u32,
    /// Snapshots (a selector action): off unless enabled; PNGs go to `snapshot_dir`.
    pub snapshots: bool,
    pub snapshot_dir: PathBuf,
}

impl Default for KioskSection {
    fn default() -> Self {
        KioskSection {
            fps: 30.0,
            simd: "auto".into(),
            lost_hold_ms: 1500,
            lost_fade_ms: 600,
            switch_fade_ms: 400,
            attract_text: "Step in front of the mirror to try it on".into(),
            fault_text: "Out of order - please call staff".into(),
            stats_interval_s: 60,
            snapshots: false,
            snapshot_dir: PathBuf::from("/var/lib/fitmirror/snapshots"),
        }
    }
}

/// `[garments]`: which databases to offer, in order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GarmentsSection {
    /// Folder of `.garment` files (taken in name order) when `files` is empty.
    pub dir: PathBuf,
    /// Explicit list, in display order; overrides `dir`.
    pub files: Vec<PathBuf>,
    /// Position of the garment shown first.
    pub start: u32,
    /// What to fault into memory at start: "none", "features" or "all".
    pub preload: Preload,
}

impl Default for GarmentsSection {
    fn default() -> Self {
        GarmentsSection {
            dir: PathBuf::from("/var/lib/fitmirror/garments"),
            files: Vec::new(),
            start: 0,
            preload: Preload::Features,
        }
    }
}

/// `[engagement]`: who counts as the shopper.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngagementSection {
    /// Distance range from the sensor (HipCenter z).
    pub min_distance_m: f32,
    pub max_distance_m: f32,
    /// Lateral window: |HipCenter x| at most this.
    pub half_width_m: f32,
    /// Margin a tracked shopper may drift beyond the zone before being dropped,
    /// and by which a newcomer must be closer to take over.
    pub hysteresis_m: f32,
    /// A shopper missing for this long counts as lost.
    pub lost_after_ms: u32,
    /// A newcomer must stay in the zone this long before the mirror engages
    /// (people walking past are ignored).
    pub engage_after_ms: u32,
}

impl EngagementSection {
    /// The zone these values describe.
    pub fn zone(&self) -> EngagementZone {
        EngagementZone {
            min_distance_m: self.min_distance_m,
            max_distance_m: self.max_distance_m,
            half_width_m: self.half_width_m,
            hysteresis_m: self.hysteresis_m,
            lost_after: Duration::from_millis(self.lost_after_ms.into()),
            engage_after: Duration::from_millis(self.engage_after_ms.into()),
        }
    }
}

impl Default for EngagementSection {
    fn default() -> Self {
        EngagementSection {
            min_distance_m: 0.8,
            max_distance_m: 3.5,
            half_width_m: 0.8,
            hysteresis_m: 0.15,
            lost_after_ms: 400,
            engage_after_ms: 300,
        }
    }
}

/// Kind of colour source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CameraKind {
    /// A V4L2 device (needs the `v4l2` build feature).
    V4l2,
    /// A folder of frames.
    Replay,
    /// A plain backdrop (dressing a skeleton without video).
    Neutral,
}

/// `[camera]`: the colour camera the mirror shows.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    pub source: CameraKind,
    /// V4L2 device path (or a /dev/v4l/by-id link).
    pub device: PathBuf,
    /// Pixel format to ask for: "auto", "yuyv", "mjpeg", "rgb24", "bgr24", "grbg".
    pub format: String,
    pub width: u32,
    pub height: u32,
    pub fps: f32,
    /// Replay: folder of frames (a recording's `frames/`).
    pub replay_dir: PathBuf,
    pub replay_loop: bool,
    /// Colour camera intrinsics at `width` x `height`.
    pub intrinsics: Intrinsics,
    /// Skeleton sensor to colour camera (identity: the same camera).
    pub extrinsics: Extrinsics,
}

impl Default for CameraSection {
    fn default() -> Self {
        CameraSection {
            source: CameraKind::V4l2,
            device: PathBuf::from("/dev/video0"),
            format: "auto".into(),
            width: 640,
            height: 480,
            fps: 30.0,
            replay_dir: PathBuf::new(),
            replay_loop: true,
            intrinsics: Intrinsics::default(),
            extrinsics: Extrinsics::default(),
        }
    }
}

/// Kind of skeleton source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SkeletonKind {
    /// Datagrams from a tracker process (docs/skeleton-datagram.md).
    Udp,
    /// A track file.
    Replay,
    /// The built-in depth tracker (`[tracker]`) on a depth recording
    /// (`depth_dir`) or a V4L2 depth camera (`depth_device`).
    Tracker,
}

/// `[skeleton]`: where the skeletons come from.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkeletonSection {
    pub source: SkeletonKind,
    /// UDP listen address; anything but loopback is an explicit choice.
    pub udp_listen: String,
    /// Senders the UDP feed accepts: addresses or `address/prefix`
    /// networks (default: loopback only).
    pub udp_allow: Vec<String>,
    /// Replay: a track file (the project's CSV or PRECOG).
    pub replay_track: PathBuf,
    pub replay_loop: bool,
    /// Tracker: a depth recording folder (`fitmirror synth depth` layout);
    /// empty: the live depth camera `depth_device`.
    pub depth_dir: PathBuf,
    /// Tracker: the V4L2 depth device (Kinect v1 through `gspca_kinect
    /// depth_mode=1`, or a Z16 camera).
    pub depth_device: PathBuf,
    /// Tracker on `depth_device`: write every processed depth frame (the
    /// driver's sequence number, the tracker state, the joints) to this
    /// file, for diagnostics; empty: no trace.
    pub tracker_trace: PathBuf,
}

impl Default for SkeletonSection {
    fn default() -> Self {
        SkeletonSection {
            source: SkeletonKind::Udp,
            udp_listen: format!("127.0.0.1:{}", crate::hw::udp::DEFAULT_PORT),
            udp_allow: vec!["127.0.0.0/8".into(), "::1".into()],
            replay_track: PathBuf::new(),
            replay_loop: true,
            depth_dir: PathBuf::new(),
            depth_device: PathBuf::from("/dev/video1"),
            tracker_trace: PathBuf::new(),
        }
    }
}

/// Kind of display.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisplayKind {
    /// A Linux framebuffer device.
    Fbdev,
    /// The framebuffer layout in a memory-mapped file.
    File,
    /// Every Nth frame as PNG into a folder.
    Png,
    /// Nothing (benchmarks).
    None,
}

/// How the camera image fills a screen of another aspect ratio.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScaleKind {
    /// Fill the screen, cropping the overflow.
    Cover,
    /// Show everything, with bars.
    Contain,
}

/// `[display]`: where frames go.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisplaySection {
    pub kind: DisplayKind,
    /// fbdev device.
    pub device: PathBuf,
    /// file: the mapped file; png: the folder.
    pub path: PathBuf,
    /// png: write every Nth frame.
    pub every_n: u32,
    /// file and png: screen size (0 = the camera size).
    pub width: u32,
    pub height: u32,
    /// Clockwise rotation for portrait screens: 0, 90, 180 or 270.
    pub rotation: u32,
    /// Show the shopper mirrored, as a mirror does.
    pub mirror: bool,
    pub scale: ScaleKind,
    /// Wait for vertical sync when the device supports it.
    pub vsync: bool,
}

impl Default for DisplaySection {
    fn default() -> Self {
        DisplaySection {
            kind: DisplayKind::Fbdev,
            device: PathBuf::from("/dev/fb0"),
            path: PathBuf::new(),
            every_n: 1,
            width: 0,
            height: 0,
            rotation: 0,
            mirror: true,
            scale: ScaleKind::Cover,
            vsync: true,
        }
    }
}

/// `[logging]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggingSection {
    /// "error", "warn", "info", "debug" or "trace" (RUST_LOG overrides).
    pub level: String,
}

impl Default for LoggingSection {
    fn default() -> Self {
        LoggingSection {
            level: "info".into(),
        }
    }
}

/// `[metrics]`: `fitmirror.prom` in the Prometheus text format, published
/// atomically every `interval_s` into `dir` (node_exporter's textfile
/// collector reads the folder; the kiosk opens no listening socket).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsSection {
    pub enabled: bool,
    pub dir: PathBuf,
    pub interval_s: u32,
}

impl Default for MetricsSection {
    fn default() -> Self {
        MetricsSection {
            enabled: true,
            dir: PathBuf::from("/run/fitmirror/metrics"),
            interval_s: 15,
        }
    }
}

/// `[status]`: the small JSON file the daemon rewrites every second.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StatusSection {
    pub enabled: bool,
    pub path: PathBuf,
}

impl Default for StatusSection {
    fn default() -> Self {
        StatusSection {
            enabled: true,
            path: PathBuf::from("/run/fitmirror/status.json"),
        }
    }
}

fn resolve(base: &Path, p: &mut PathBuf) {
    if !p.as_os_str().is_empty() && p.is_relative() {
        *p = base.join(&*p);
    }
}

/// Longest text the kiosk draws from the configuration (characters): the
/// painter's cost grows with it, and a screen holds no more.
pub const MAX_SCREEN_TEXT_CHARS: usize = 200;
/// Most lines in a configured screen text.
pub const MAX_SCREEN_TEXT_LINES: usize = 4;
/// Most garments offered (`garments.files`, or the `.garment` files of
/// `garments.dir`): as many as one catalogue lists.
pub const MAX_GARMENTS: usize = crate::garment::catalogue::MAX_ENTRIES;
/// Longest configured path, bytes (Linux `PATH_MAX` less the NUL).
pub const MAX_PATH_BYTES: usize = 4095;
/// Most GPIO buttons and most key input devices.
pub const MAX_BUTTONS: usize = 32;
pub const MAX_KEY_DEVICES: usize = 16;
/// Longest other configured string (device names, chips, addresses).
pub const MAX_NAME_BYTES: usize = 256;

fn screen_text(out: &mut Vec<Invalid>, key: &str, s: &str) {
    let chars = s.chars().count();
    if chars > MAX_SCREEN_TEXT_CHARS {
        out.push(Invalid::new(
            key,
            format!("{chars} characters, at most {MAX_SCREEN_TEXT_CHARS}"),
        ));
    } else if s.lines().count() > MAX_SCREEN_TEXT_LINES {
        out.push(Invalid::new(
            key,
            format!("more than {MAX_SCREEN_TEXT_LINES} lines"),
        ));
    } else if let Some(c) = s.chars().find(|&c| c.is_control() && c != '\n') {
        out.push(Invalid::new(
            key,
            format!("control character {:?} (only line breaks are drawn)", c),
        ));
    }
}

fn count(out: &mut Vec<Invalid>, key: &str, n: usize, max: usize) {
    if n > max {
        out.push(Invalid::new(key, format!("{n} entries, at most {max}")));
    }
}

fn bounded(out: &mut Vec<Invalid>, key: &str, bytes: usize, max: usize) {
    if bytes > max {
        out.push(Invalid::new(
            key,
            format!("{bytes} bytes long, at most {max}"),
        ));
    }
}

fn range<T: PartialOrd + Copy + std::fmt::Display>(
    out: &mut Vec<Invalid>,
    key: &str,
    v: T,
    lo: T,
    hi: T,
) {
    if !(v >= lo && v <= hi) {
        out.push(Invalid::new(
            key,
            format!("{v} is out of range {lo}..={hi}"),
        ));
    }
}

impl RawConfig {
    /// Makes relative paths relative to `base` (the config file's folder).
    pub fn resolve_paths(&mut self, base: &Path) {
        self.for_each_path(|_, p| resolve(base, p));
    }

    /// Calls `f` with the dotted key and the value of every path the file
    /// can hold (`garments.files` once per entry): the paths
    /// [`resolve_paths`](Self::resolve_paths) anchors at the file's folder.
    fn for_each_path(&mut self, mut f: impl FnMut(&'static str, &mut PathBuf)) {
        f("kiosk.snapshot_dir", &mut self.kiosk.snapshot_dir);
        f("garments.dir", &mut self.garments.dir);
        for p in &mut self.garments.files {
            f("garments.files", p);
        }
        f("camera.replay_dir", &mut self.camera.replay_dir);
        f("skeleton.replay_track", &mut self.skeleton.replay_track);
        f("skeleton.depth_dir", &mut self.skeleton.depth_dir);
        f("display.path", &mut self.display.path);
        f("metrics.dir", &mut self.metrics.dir);
        f("status.path", &mut self.status.path);
    }

    /// Range and consistency checks; devices that are absent are warnings.
    pub fn validate(&self, out: &mut Vec<Invalid>, warn: &mut Vec<Warning>) {
        let k = &self.kiosk;
        range(out, "kiosk.fps", k.fps, 1.0, 240.0);
        if let Err(m) = sections::simd_cap(&k.simd) {
            out.push(Invalid::new("kiosk.simd", m));
        }
        range(out, "kiosk.lost_hold_ms", k.lost_hold_ms, 0, 60_000);
        range(out, "kiosk.lost_fade_ms", k.lost_fade_ms, 0, 10_000);
        range(out, "kiosk.switch_fade_ms", k.switch_fade_ms, 0, 10_000);
        range(out, "kiosk.stats_interval_s", k.stats_interval_s, 1, 86_400);
        screen_text(out, "kiosk.attract_text", &k.attract_text);
        screen_text(out, "kiosk.fault_text", &k.fault_text);
        count(
            out,
            "garments.files",
            self.garments.files.len(),
            MAX_GARMENTS,
        );
        range(out, "metrics.interval_s", self.metrics.interval_s, 1, 3600);
        if self.status.enabled && self.status.path.file_name().is_none() {
            out.push(Invalid::new("status.path", "must name a file"));
        }
        let paths: [(&str, &Path); 10] = [
            ("metrics.dir", &self.metrics.dir),
            ("status.path", &self.status.path),
            ("kiosk.snapshot_dir", &k.snapshot_dir),
            ("garments.dir", &self.garments.dir),
            ("camera.device", &self.camera.device),
            ("camera.replay_dir", &self.camera.replay_dir),
            ("skeleton.replay_track", &self.skeleton.replay_track),
            ("skeleton.depth_dir", &self.skeleton.depth_dir),
            ("display.path", &self.display.path),
            ("display.device", &self.display.device),
        ];
        for (key, p) in paths {
            bounded(out, key, p.as_os_str().len(), MAX_PATH_BYTES);
        }
        for (i, f) in self.garments.files.iter().enumerate() {
            bounded(
                out,
                &format!("garments.files.{i}"),
                f.as_os_str().len(),
                MAX_PATH_BYTES,
            );
        }
        bounded(
            out,
            "skeleton.udp_listen",
            self.skeleton.udp_listen.len(),
            MAX_NAME_BYTES,
        );
        for (i, a) in self.skeleton.udp_allow.iter().enumerate() {
            bounded(
                out,
                &format!("skeleton.udp_allow.{i}"),
                a.len(),
                MAX_NAME_BYTES,
            );
        }
        let gpio = &self.selector.gpio.buttons;
        count(out, "selector.gpio.buttons", gpio.len(), MAX_BUTTONS);
        for (i, b) in gpio.iter().enumerate() {
            bounded(
                out,
                &format!("selector.gpio.buttons.{i}.chip"),
                b.chip.len(),
                MAX_NAME_BYTES,
            );
        }
        let keys = &self.selector.keys.devices;
        count(out, "selector.keys.devices", keys.len(), MAX_KEY_DEVICES);
        for (i, d) in keys.iter().enumerate() {
            bounded(
                out,
                &format!("selector.keys.devices.{i}.device"),
                d.device.len(),
                MAX_NAME_BYTES,
            );
            count(
                out,
                &format!("selector.keys.devices.{i}.keys"),
                d.keys.len(),
                MAX_BUTTONS,
            );
        }
        let e = &self.engagement;
        range(out, "engagement.min_distance_m", e.min_distance_m, 0.3, 8.0);
        range(out, "engagement.max_distance_m", e.max_distance_m, 0.3, 8.0);
        if e.max_distance_m <= e.min_distance_m {
            out.push(Invalid::new(
                "engagement.max_distance_m",
                "must be larger than min_distance_m",
            ));
        }
        range(out, "engagement.half_width_m", e.half_width_m, 0.1, 5.0);
        range(out, "engagement.hysteresis_m", e.hysteresis_m, 0.0, 1.0);
        range(out, "engagement.lost_after_ms", e.lost_after_ms, 0, 10_000);
        range(
            out,
            "engagement.engage_after_ms",
            e.engage_after_ms,
            0,
            10_000,
        );
        let c = &self.camera;
        range(out, "camera.width", c.width, 16, 4096);
        range(out, "camera.height", c.height, 16, 4096);
        range(out, "camera.fps", c.fps, 1.0, 240.0);
        if let Err(m) = sections::camera_format(&c.format) {
            out.push(Invalid::new("camera.format", m));
        }
        let ki = &c.intrinsics;
        if ki.width != c.width || ki.height != c.height {
            out.push(Invalid::new(
                "camera.intrinsics.width",
                format!(
                    "intrinsics are for {}x{} but the camera is {}x{}",
                    ki.width, ki.height, c.width, c.height
                ),
            ));
        }
        if !(ki.fx > 0.0 && ki.fy > 0.0 && ki.fx.is_finite() && ki.fy.is_finite()) {
            out.push(Invalid::new(
                "camera.intrinsics.fx",
                "focal lengths must be positive",
            ));
        }
        match c.source {
            CameraKind::V4l2 => {
                if !c.device.exists() {
                    warn.push(Warning(format!(
                        "camera.device: {} does not exist (yet)",
                        c.device.display()
                    )));
                }
            }
            CameraKind::Replay => {
                if c.replay_dir.as_os_str().is_empty() {
                    out.push(Invalid::new(
                        "camera.replay_dir",
                        "required when camera.source = \"replay\"",
                    ));
                } else if !c.replay_dir.is_dir() {
                    out.push(Invalid::new(
                        "camera.replay_dir",
                        format!("{} is not a folder", c.replay_dir.display()),
                    ));
                }
            }
            CameraKind::Neutral => {}
        }
        let s = &self.skeleton;
        match s.source {
            SkeletonKind::Udp => {
                match s.udp_listen.parse::<std::net::SocketAddr>() {
                    Ok(a) if a.ip().is_multicast() => out.push(Invalid::new(
                        "skeleton.udp_listen",
                        format!("{a}: multicast addresses are not supported"),
                    )),
                    Ok(a) if !a.ip().is_loopback() => warn.push(Warning(format!(
                        "skeleton.udp_listen: {a} accepts skeletons from the network, not only this machine"
                    ))),
                    Ok(_) => {}
                    Err(_) => out.push(Invalid::new(
                        "skeleton.udp_listen",
                        format!("`{}` is not an address:port", s.udp_listen),
                    )),
                }
                if s.udp_allow.is_empty() || s.udp_allow.len() > crate::hw::udp::MAX_ALLOWED_NETS {
                    out.push(Invalid::new(
                        "skeleton.udp_allow",
                        format!(
                            "{} entries: expected 1 ..= {}",
                            s.udp_allow.len(),
                            crate::hw::udp::MAX_ALLOWED_NETS
                        ),
                    ));
                }
                for (i, a) in s.udp_allow.iter().enumerate() {
                    if let Err(m) = a.parse::<crate::hw::udp::AllowedNet>() {
                        out.push(Invalid::new(format!("skeleton.udp_allow.{i}"), m));
                    }
                }
            }
            SkeletonKind::Replay => {
                if s.replay_track.as_os_str().is_empty() {
                    out.push(Invalid::new(
                        "skeleton.replay_track",
                        "required when skeleton.source = \"replay\"",
                    ));
                } else if !s.replay_track.is_file() {
                    out.push(Invalid::new(
                        "skeleton.replay_track",
                        format!("{} does not exist", s.replay_track.display()),
                    ));
                }
            }
            SkeletonKind::Tracker => {
                if !s.depth_dir.as_os_str().is_empty() {
                    if !s.depth_dir.join("depth.toml").is_file() {
                        out.push(Invalid::new(
                            "skeleton.depth_dir",
                            format!("{} holds no depth.toml", s.depth_dir.display()),
                        ));
                    }
                } else if !s.depth_device.exists() {
                    warn.push(Warning(format!(
                        "skeleton.depth_device: {} does not exist (yet)",
                        s.depth_device.display()
                    )));
                }
            }
        }
        let sections: [(&str, Result<(), ParamError>); 10] = [
            ("tracker", self.tracker.validate()),
            ("camera.extrinsics", self.camera.extrinsics.validate()),
            ("filter", self.filter.validate()),
            ("transfer", self.transfer.validate()),
            ("render", self.render.validate()),
            ("transition", self.transition.validate()),
            ("selector.gpio", self.selector.gpio.validate()),
            ("selector.keys", self.selector.keys.validate()),
            ("selector.gestures", self.selector.gestures.validate()),
            ("kinect", self.kinect.validate()),
        ];
        for (section, r) in sections {
            if let Err(e) = r {
                let e = e.within(section);
                out.push(Invalid::new(e.key, e.msg));
            }
        }
        let d = &self.display;
        range(out, "display.every_n", d.every_n, 1, 100_000);
        range(out, "display.width", d.width, 0, 8192);
        range(out, "display.height", d.height, 0, 8192);
        if ![0, 90, 180, 270].contains(&d.rotation) {
            out.push(Invalid::new(
                "display.rotation",
                format!("{}: expected 0, 90, 180 or 270", d.rotation),
            ));
        }
        match d.kind {
            DisplayKind::Fbdev => {
                if !d.device.exists() {
                    warn.push(Warning(format!(
                        "display.device: {} does not exist (yet)",
                        d.device.display()
                    )));
                }
            }
            DisplayKind::File | DisplayKind::Png => {
                if d.path.as_os_str().is_empty() {
                    out.push(Invalid::new(
                        "display.path",
                        "required for the file and png displays",
                    ));
                }
            }
            DisplayKind::None => {}
        }
        if !["error", "warn", "info", "debug", "trace"].contains(&self.logging.level.as_str()) {
            out.push(Invalid::new(
                "logging.level",
                format!(
                    "`{}`: expected error, warn, info, debug or trace",
                    self.logging.level
                ),
            ));
        }
    }

    /// The validated configuration these values describe; call after
    /// [`validate`](Self::validate) found no problem (a value it would
    /// refuse falls back to its default here).
    pub(super) fn into_sections(self) -> Sections {
        let RawConfig {
            kiosk: k,
            garments: g,
            engagement,
            camera: c,
            skeleton: s,
            filter,
            transfer,
            render,
            transition,
            display: d,
            selector,
            kinect,
            logging,
            metrics,
            status,
            tracker,
        } = self;
        let ms = |v: u32| Duration::from_millis(v.into());
        let udp = (s.source == SkeletonKind::Udp).then(|| sections::UdpFeed {
            listen: s.udp_listen.parse().unwrap_or(crate::hw::udp::DEFAULT_BIND),
            allow: s.udp_allow.iter().filter_map(|a| a.parse().ok()).collect(),
        });
        Sections {
            kiosk: sections::Kiosk {
                fps: k.fps,
                simd: sections::simd_cap(&k.simd).unwrap_or(None),
                lost_hold: ms(k.lost_hold_ms),
                lost_fade: ms(k.lost_fade_ms),
                switch_fade: ms(k.switch_fade_ms),
                attract_text: k.attract_text,
                fault_text: k.fault_text,
                stats_interval: Duration::from_secs(k.stats_interval_s.into()),
                snapshots: k.snapshots,
                snapshot_dir: k.snapshot_dir,
            },
            garments: sections::Garments {
                dir: g.dir,
                files: g.files,
                start: g.start,
                preload: g.preload,
            },
            engagement: engagement.zone(),
            camera: sections::Camera {
                source: c.source,
                device: c.device,
                format: sections::camera_format(&c.format).unwrap_or(None),
                width: c.width,
                height: c.height,
                fps: c.fps,
                replay_dir: c.replay_dir,
                replay_loop: c.replay_loop,
                intrinsics: c.intrinsics,
                extrinsics: c.extrinsics,
            },
            skeleton: sections::Skeleton {
                source: s.source,
                udp,
                replay_track: s.replay_track,
                replay_loop: s.replay_loop,
                depth_dir: s.depth_dir,
                depth_device: s.depth_device,
                tracker_trace: s.tracker_trace,
            },
            filter,
            transfer,
            render,
            transition,
            display: d,
            selector: sections::Selector {
                gpio: selector.gpio,
                keys: selector.keys,
                gestures: selector.gestures,
            },
            kinect,
            logging: sections::Logging {
                level: logging.level,
            },
            metrics: sections::Metrics {
                enabled: metrics.enabled,
                dir: metrics.dir,
                interval: Duration::from_secs(metrics.interval_s.into()),
            },
            status: sections::Status {
                enabled: status.enabled,
                path: status.path,
            },
            tracker,
        }
    }
}

/// Every validated section, before [`Config`](super::Config) adds the
/// file's own facts.
pub(super) struct Sections {
    pub kiosk: sections::Kiosk,
    pub garments: sections::Garments,
    pub engagement: EngagementZone,
    pub camera: sections::Camera,
    pub skeleton: sections::Skeleton,
    pub filter: HoltParams,
    pub transfer: TransferParams,
    pub render: RenderParams,
    pub transition: TransitionParams,
    pub display: sections::Display,
    pub selector: sections::Selector,
    pub kinect: KinectMotorOptions,
    pub logging: sections::Logging,
    pub metrics: sections::Metrics,
    pub status: sections::Status,
    pub tracker: crate::tracker::TrackerParams,
}
