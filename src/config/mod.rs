//! Configuration: one TOML file, read in two steps.
//!
//! 1. [`raw`]: serde structs that mirror the file, `deny_unknown_fields`,
//!    every key optional with its documented default. Syntax errors, unknown
//!    keys and wrong types come out of this step with the span serde reports.
//! 2. [`Config`]: the validated, resolved values, one typed section per
//!    table (paths made absolute relative to the file's folder, durations,
//!    the SIMD cap, addresses, the garment table). [`RawConfig`] is only the
//!    file's shape; nothing after loading reads it. Range
//!    checks name the dotted key; [`toml_span`](crate::util::toml_span) turns that key into a line and
//!    column, so every error reads `FILE:LINE:COL: message`.
//!
//! Loading never touches hardware: device paths that do not exist are
//! warnings (devices may appear later), files the config needs (garments,
//! replay tracks) are errors.

use crate::util::toml_span as locate;
pub mod raw;
mod sections;

use std::path::{Path, PathBuf};

pub use raw::RawConfig;
pub use sections::{
    Camera, CameraKind, Display, DisplayKind, Garments, Kiosk, Logging, Metrics, ScaleKind,
    Selector, Skeleton, SkeletonKind, Status, UdpFeed,
};

use crate::hw::kinect_usb::KinectMotorOptions;
use crate::imaging::garment_render::RenderParams;
use crate::imaging::transition::TransitionParams;
use crate::skeleton::EngagementZone;
use crate::skeleton::filter::HoltParams;
use crate::tracker::TrackerParams;
use crate::transfer::TransferParams;

/// Largest configuration file read (bytes): the documented file with every
/// key is under 20 KB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A configuration error with its position in the file.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{}:{line}:{col}: {}{msg}", path.display(), key.as_deref().map(|k| format!("{k}: ")).unwrap_or_default())]
pub struct ConfigError {
    pub path: PathBuf,
    /// Position in the file (1-based; 0:0 when the file could not be read).
    pub line: usize,
    pub col: usize,
    /// The dotted key the problem is about (`render.mls.alpha`), when the
    /// problem is a value's rather than the file's syntax.
    pub key: Option<String>,
    /// What is wrong.
    pub msg: String,
    /// The error that found it (the file could not be read).
    #[source]
    pub source: Option<std::sync::Arc<std::io::Error>>,
}

/// A problem found by validation, before it is given a position.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {msg}")]
pub struct Invalid {
    /// Dotted key, e.g. `transfer.lambda` or `selector.gpio.0.line`.
    pub key: String,
    pub msg: String,
}

impl Invalid {
    pub fn new(key: impl Into<String>, msg: impl Into<String>) -> Self {
        Invalid {
            key: key.into(),
            msg: msg.into(),
        }
    }
}

/// The validated configuration: one typed value per table of the file,
/// every default filled in, paths resolved against the file's folder.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The file it came from (for reloads and messages), if any.
    pub source: Option<PathBuf>,
    pub kiosk: Kiosk,
    pub garments: Garments,
    /// `[engagement]`: who counts as the shopper.
    pub engagement: EngagementZone,
    pub camera: Camera,
    pub skeleton: Skeleton,
    /// `[filter]`: the pose filter.
    pub filter: HoltParams,
    /// `[transfer]`: the garment-frame search.
    pub transfer: TransferParams,
    /// `[render]`: placement and warp.
    pub render: RenderParams,
    /// `[transition]`: garment-frame transitions.
    pub transition: TransitionParams,
    pub display: Display,
    pub selector: Selector,
    /// `[kinect]`: the Kinect's motor and LED.
    pub kinect: KinectMotorOptions,
    pub logging: Logging,
    pub metrics: Metrics,
    pub status: Status,
    /// `[tracker]`: the depth tracker.
    pub tracker: TrackerParams,
    /// Garment files in display order (resolved from `garments.dir` or `garments.files`).
    pub garment_files: Vec<PathBuf>,
    /// The file's text, to place errors found after loading ([`Config::error_at`]).
    pub text: String,
}

/// What `load` found that is not an error (missing devices).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Warning(pub String);

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Config {
    /// Reads and validates a configuration file.
    pub fn load(path: &Path) -> Result<(Config, Vec<Warning>), ConfigError> {
        let text = crate::util::files::read_regular_text(path, MAX_CONFIG_BYTES).map_err(|e| {
            ConfigError {
                path: path.to_path_buf(),
                line: 0,
                col: 0,
                key: None,
                msg: "cannot read".into(),
                source: Some(std::sync::Arc::new(e)),
            }
        })?;
        Config::from_str(&text, path)
    }

    /// An error about `key` (dotted path) found after loading, placed at the
    /// key in the file (or the nearest enclosing key; 1:1 when absent).
    pub fn error_at(&self, key: &str, msg: impl Into<String>) -> ConfigError {
        let (line, col) = locate::line_col(&self.text, locate::span_of(&self.text, key));
        ConfigError {
            path: self.source.clone().unwrap_or_default(),
            line,
            col,
            key: Some(key.to_string()),
            msg: msg.into(),
            source: None,
        }
    }

    /// Calls `f` with the dotted key and the value of every path the file
    /// can hold (`garments.files` once per entry): the paths resolved
    /// against the file's folder.
    pub fn for_each_path(&mut self, f: impl FnMut(&'static str, &mut PathBuf)) {
        sections::for_each_path(self, f);
    }

    /// Parses and validates configuration text; `path` names it in errors
    /// and anchors relative paths. Reports the first problem.
    pub fn from_str(text: &str, path: &Path) -> Result<(Config, Vec<Warning>), ConfigError> {
        Config::parse(text, path).map_err(|mut errs| errs.swap_remove(0))
    }

    /// Every problem in the file, not only the first (for `check-config`).
    pub fn check_all(text: &str, path: &Path) -> Result<Vec<Warning>, Vec<ConfigError>> {
        Config::parse(text, path).map(|(_, w)| w)
    }

    /// Both steps; on failure every problem, in file order of detection
    /// (never empty).
    fn parse(text: &str, path: &Path) -> Result<(Config, Vec<Warning>), Vec<ConfigError>> {
        let at = |pos: usize, key: Option<String>, msg: String| {
            let (line, col) = locate::line_col(text, pos);
            ConfigError {
                path: path.to_path_buf(),
                line,
                col,
                key,
                msg,
                source: None,
            }
        };
        let mut raw: RawConfig = toml::from_str(text).map_err(|e: toml::de::Error| {
            vec![at(
                e.span().map_or(0, |s| s.start),
                None,
                e.message().trim().replace('\n', "; "),
            )]
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        raw.resolve_paths(&base);
        let mut problems = Vec::new();
        let mut warnings = Vec::new();
        raw.validate(&mut problems, &mut warnings);
        let s = raw.into_sections();
        let garment_files = s.garments.in_order().unwrap_or_else(|p| {
            problems.push(p);
            Vec::new()
        });
        if !problems.is_empty() {
            return Err(problems
                .into_iter()
                .map(|p| at(locate::span_of(text, &p.key), Some(p.key), p.msg))
                .collect());
        }
        Ok((
            Config {
                source: Some(path.to_path_buf()),
                kiosk: s.kiosk,
                garments: s.garments,
                engagement: s.engagement,
                camera: s.camera,
                skeleton: s.skeleton,
                filter: s.filter,
                transfer: s.transfer,
                render: s.render,
                transition: s.transition,
                display: s.display,
                selector: s.selector,
                kinect: s.kinect,
                logging: s.logging,
                metrics: s.metrics,
                status: s.status,
                tracker: s.tracker,
                garment_files,
                text: text.to_string(),
            },
            warnings,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> ConfigError {
        Config::from_str(text, Path::new("t.toml"))
            .map(|_| ())
            .unwrap_err()
    }

    #[test]
    fn defaults_are_valid() {
        let (c, _w) = Config::from_str("", Path::new("/etc/fitmirror/t.toml")).unwrap();
        assert_eq!(c.kiosk.fps, 30.0);
        assert!(c.garment_files.is_empty());
    }

    #[test]
    fn errors_carry_line_and_column() {
        let e = err("[kiosk]\nfps = 30\nbogus = 1\n");
        assert_eq!((e.line, e.col), (3, 1), "{e}");
        assert!(e.msg.contains("unknown field"), "{e}");
        let e = err("[kiosk]\n\nfps = \"fast\"\n");
        assert_eq!(e.line, 3, "{e}");
        let e =
            err("[kiosk]\nfps = 30\n[engagement]\nmin_distance_m = 0.8\nmax_distance_m = 0.5\n");
        assert_eq!((e.line, e.col), (5, 1), "{e}");
        assert!(
            e.to_string()
                .starts_with("t.toml:5:1: engagement.max_distance_m"),
            "{e}"
        );
        let e = err("[filter]\nsmoothing = 2.0\n");
        assert_eq!(e.line, 2, "{e}");
        let e = err("[display]\nkind = \"hologram\"\n");
        assert_eq!(e.line, 2, "{e}");
        let e = err("[kiosk\nfps = 1\n");
        assert_eq!(e.line, 1, "{e}");
    }

    #[test]
    fn an_unreadable_file_keeps_the_os_error() {
        let e = Config::load(Path::new("/nonexistent/fitmirror.toml")).unwrap_err();
        assert_eq!((e.line, e.col, e.key.as_deref()), (0, 0, None));
        assert!(std::error::Error::source(&e).is_some(), "{e:?}");
        let shown = crate::util::error_chain::ErrorChain(&e).to_string();
        assert!(
            shown.starts_with("/nonexistent/fitmirror.toml:0:0: cannot read: "),
            "{shown}"
        );
    }

    #[test]
    fn nested_parameter_errors_name_the_whole_key() {
        let e = err("[render.mls]\nalpha = 9.0\n");
        assert_eq!((e.line, e.col), (2, 1), "{e}");
        assert!(
            e.to_string().starts_with("t.toml:2:1: render.mls.alpha: "),
            "{e}"
        );
        let e = err("[transition.flow]\niterations = 900\n");
        assert!(
            e.to_string()
                .starts_with("t.toml:2:1: transition.flow.iterations: "),
            "{e}"
        );
        let e = err("[tracker.segment]\nconnect_m = 9.0\n");
        assert!(
            e.to_string()
                .starts_with("t.toml:2:1: tracker.segment.connect_m: "),
            "{e}"
        );
        let e = err("[[selector.gpio.buttons]]\nchip = \"\"\nline = 3\naction = \"next\"\n");
        assert!(
            e.to_string()
                .starts_with("t.toml:2:1: selector.gpio.buttons.0.chip: "),
            "{e}"
        );
    }

    #[test]
    fn missing_named_files_are_errors_devices_only_warnings() {
        let e = err("[garments]\nfiles = [\"/nonexistent/a.garment\"]\n");
        assert_eq!(e.line, 2, "{e}");
        let e = err("[skeleton]\nsource = \"replay\"\nreplay_track = \"/nonexistent/t.csv\"\n");
        assert_eq!(e.line, 3, "{e}");
        let (_, w) = Config::from_str(
            "[camera]\ndevice = \"/dev/nonexistent-video\"\n",
            Path::new("t.toml"),
        )
        .unwrap();
        assert!(w.iter().any(|w| w.0.contains("camera.device")), "{w:?}");
    }
}
