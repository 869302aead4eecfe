//! Configuration: one TOML file, read in two steps.
//!
//! 1. [`raw`]: serde structs that mirror the file, `deny_unknown_fields`,
//!    every key optional with its documented default. Syntax errors, unknown
//!    keys and wrong types come out of this step with the span serde reports.
//! 2. [`Config`]: the validated, resolved values (paths made absolute
//!    relative to the file's folder, durations, the garment table). Range
//!    checks name the dotted key; [`toml_span`](crate::util::toml_span) turns that key into a line and
//!    column, so every error reads `FILE:LINE:COL: message`.
//!
//! Loading never touches hardware: device paths that do not exist are
//! warnings (devices may appear later), files the config needs (garments,
//! replay tracks) are errors.

use crate::util::toml_span as locate;
pub mod raw;

use std::path::{Path, PathBuf};

pub use raw::RawConfig;

/// Largest configuration file read (bytes): the documented file with every
/// key is under 20 KB.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A configuration error with its position in the file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}:{line}:{col}: {msg}", path.display())]
pub struct ConfigError {
    pub path: PathBuf,
    pub line: usize,
    pub col: usize,
    pub msg: String,
}

/// A problem found by validation, before it is given a position.
#[derive(Debug, Clone, PartialEq, Eq)]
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

/// The validated configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// The file it came from (for reloads and messages), if any.
    pub source: Option<PathBuf>,
    /// The raw values, every default filled in, paths resolved.
    pub raw: RawConfig,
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
                msg: format!("cannot read: {e}"),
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
            msg: msg.into(),
        }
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
        let at = |pos: usize, msg: String| {
            let (line, col) = locate::line_col(text, pos);
            ConfigError {
                path: path.to_path_buf(),
                line,
                col,
                msg,
            }
        };
        let mut raw: RawConfig = toml::from_str(text).map_err(|e: toml::de::Error| {
            vec![at(
                e.span().map_or(0, |s| s.start),
                e.message().trim().replace('\n', "; "),
            )]
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        raw.resolve_paths(&base);
        let mut problems = Vec::new();
        let mut warnings = Vec::new();
        raw.validate(&mut problems, &mut warnings);
        let garment_files = raw.garment_files().unwrap_or_else(|p| {
            problems.push(p);
            Vec::new()
        });
        if !problems.is_empty() {
            return Err(problems
                .into_iter()
                .map(|p| {
                    at(
                        locate::span_of(text, &p.key),
                        format!("{}: {}", p.key, p.msg),
                    )
                })
                .collect());
        }
        Ok((
            Config {
                source: Some(path.to_path_buf()),
                raw,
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
        assert_eq!(c.raw.kiosk.fps, 30.0);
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
