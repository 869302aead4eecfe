//! The status file and `fitmirror status`.
//!
//! The daemon rewrites a small JSON document (`[status] path`, by default
//! `/run/fitmirror/status.json` in the unit's runtime folder) atomically
//! once a second: state, garment, fps, devices, the last warnings and
//! errors, uptime, and the time it was written. `fitmirror status` reads
//! it, so a technician over SSH gets an answer in one command without
//! talking to the daemon: a file older than [`STALE_AFTER_S`] means a
//! wedged or killed daemon, a missing one a daemon that is not running (or
//! a status file turned off), and a daemon that stopped cleanly leaves
//! `"running": false`. Each of those exits 2; a fresh file exits 0.
//!
//! Writing serialises into a buffer reused from one second to the next,
//! from borrowed fields: after the first write it allocates nothing. The
//! reader takes at most [`MAX_STATUS_BYTES`] from a regular file and never
//! panics on what it finds; errors name the file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::kiosk::metrics::DeviceReport;
use crate::kiosk::recent::{RecentErrors, unix_ms_now};
use crate::util::files::AtomicFile;

/// Version of the document's layout (a new field does not change it).
pub const STATUS_FORMAT: u32 = 1;
/// A status file older than this (seconds) is stale: the daemon rewrites
/// it every second, and its watchdog restarts it after 10 s without a frame.
pub const STALE_AFTER_S: f64 = 5.0;
/// Largest status file read, bytes (a real one is under 4 KB).
pub const MAX_STATUS_BYTES: u64 = 256 * 1024;
/// Default status file.
pub const DEFAULT_STATUS_FILE: &str = "/run/fitmirror/status.json";

/// What the daemon reports in one status write.
#[derive(Clone, Copy, Debug)]
pub struct StatusView<'a> {
    pub started_unix_ms: u64,
    pub uptime_s: f64,
    pub running: bool,
    pub state: &'a str,
    pub state_for_s: f64,
    pub garment: &'a str,
    pub garment_display_name: &'a str,
    pub garments: usize,
    pub fps: f64,
    pub frame_p50_ms: f64,
    pub frame_p99_ms: f64,
    pub sessions: u64,
    pub frames_total: u64,
    pub devices: &'a [DeviceReport],
    pub errors: &'a RecentErrors,
}

#[derive(Serialize)]
struct DeviceOut<'a> {
    name: &'a str,
    state: &'a str,
    failures: u64,
    reopens: u64,
    dropped_frames: u64,
}

struct DevicesOut<'a>(&'a [DeviceReport]);

impl Serialize for DevicesOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter().map(|d| DeviceOut {
            name: d.name,
            state: d.state(),
            failures: d.failures,
            reopens: d.reopens,
            dropped_frames: d.dropped,
        }))
    }
}

#[derive(Serialize)]
struct ErrorOut<'a> {
    unix_ms: u64,
    level: &'a str,
    message: &'a str,
}

struct ErrorsOut<'a>(&'a RecentErrors);

impl Serialize for ErrorsOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.with_entries(|it| {
            s.collect_seq(it.map(|e| ErrorOut {
                unix_ms: e.unix_ms,
                level: e.level,
                message: &e.message,
            }))
        })
    }
}

#[derive(Serialize)]
struct StatusOut<'a> {
    format: u32,
    version: &'a str,
    pid: u32,
    written_unix_ms: u64,
    started_unix_ms: u64,
    uptime_s: f64,
    running: bool,
    state: &'a str,
    state_for_s: f64,
    garment: &'a str,
    garment_display_name: &'a str,
    garments: usize,
    fps: f64,
    frame_p50_ms: f64,
    frame_p99_ms: f64,
    sessions: u64,
    frames_total: u64,
    devices: DevicesOut<'a>,
    errors: ErrorsOut<'a>,
}

/// The status document as read back.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct Status {
    pub format: u32,
    pub version: String,
    pub pid: u32,
    pub written_unix_ms: u64,
    pub started_unix_ms: u64,
    pub uptime_s: f64,
    pub running: bool,
    pub state: String,
    pub state_for_s: f64,
    pub garment: String,
    pub garment_display_name: String,
    pub garments: usize,
    pub fps: f64,
    pub frame_p50_ms: f64,
    pub frame_p99_ms: f64,
    pub sessions: u64,
    pub frames_total: u64,
    pub devices: Vec<DeviceStatus>,
    pub errors: Vec<ErrorStatus>,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct DeviceStatus {
    pub name: String,
    pub state: String,
    pub failures: u64,
    pub reopens: u64,
    pub dropped_frames: u64,
}

#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(default)]
pub struct ErrorStatus {
    pub unix_ms: u64,
    pub level: String,
    pub message: String,
}

/// The daemon's status file: a reused buffer and the atomic publisher.
#[derive(Debug)]
pub struct StatusFile {
    file: AtomicFile,
    buf: Vec<u8>,
}

impl StatusFile {
    /// `None` when `path` names no file.
    pub fn new(path: &Path) -> Option<StatusFile> {
        Some(StatusFile {
            file: AtomicFile::new(path, 0o644)?,
            buf: Vec::with_capacity(8192),
        })
    }

    pub fn path(&self) -> &Path {
        self.file.path()
    }

    /// Serialises `v` and publishes it (the folder is created when
    /// missing, mode 0755). Allocates nothing once the buffer has grown.
    pub fn write(&mut self, v: &StatusView<'_>) -> std::io::Result<()> {
        self.buf.clear();
        let doc = StatusOut {
            format: STATUS_FORMAT,
            version: env!("CARGO_PKG_VERSION"),
            pid: std::process::id(),
            written_unix_ms: unix_ms_now(),
            started_unix_ms: v.started_unix_ms,
            uptime_s: v.uptime_s,
            running: v.running,
            state: v.state,
            state_for_s: v.state_for_s,
            garment: v.garment,
            garment_display_name: v.garment_display_name,
            garments: v.garments,
            fps: finite(v.fps),
            frame_p50_ms: finite(v.frame_p50_ms),
            frame_p99_ms: finite(v.frame_p99_ms),
            sessions: v.sessions,
            frames_total: v.frames_total,
            devices: DevicesOut(v.devices),
            errors: ErrorsOut(v.errors),
        };
        serde_json::to_writer(&mut self.buf, &doc).map_err(std::io::Error::other)?;
        self.buf.push(b'\n');
        match self.file.publish(&self.buf) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                self.file.ensure_dir(0o755)?;
                self.file.publish(&self.buf)
            }
            r => r,
        }
    }
}

/// JSON has no NaN or infinity.
fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// What the status file says about the daemon.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Fresh and running.
    Running,
    /// Older than [`STALE_AFTER_S`]: wedged, or killed without a word.
    Stale,
    /// The daemon stopped and said so.
    Stopped,
    /// No status file.
    Missing,
    /// Unreadable or not a status document.
    Invalid,
}

/// The reader's answer.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub file: PathBuf,
    pub verdict: Verdict,
    /// Seconds since the daemon wrote the file.
    pub age_s: Option<f64>,
    /// What is wrong, in a sentence (none while running).
    pub problem: Option<String>,
    pub daemon: Option<Status>,
}

/// Reads and judges the status file at `path`, at `now_unix_ms`.
pub fn read_report(path: &Path, now_unix_ms: u64) -> Report {
    let mut r = Report {
        file: path.to_path_buf(),
        verdict: Verdict::Invalid,
        age_s: None,
        problem: None,
        daemon: None,
    };
    let d = path.display();
    let bytes = match crate::util::files::read_regular(path, MAX_STATUS_BYTES) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            r.verdict = Verdict::Missing;
            r.problem = Some(format!(
                "{d}: no status file: the daemon is not running (systemctl status fitmirror), \
                 or [status] is off in its configuration"
            ));
            return r;
        }
        Err(e) => {
            r.problem = Some(format!("{d}: cannot read: {e}"));
            return r;
        }
    };
    let s: Status = match serde_json::from_slice(&bytes) {
        Ok(s) => s,
        Err(e) => {
            r.problem = Some(format!("{d}: not a status document: {e}"));
            return r;
        }
    };
    let age = (now_unix_ms as f64 - s.written_unix_ms as f64) / 1000.0;
    r.age_s = Some(age);
    if !s.running {
        r.verdict = Verdict::Stopped;
        r.problem = Some(format!(
            "{d}: the daemon (pid {}) stopped {} ago",
            s.pid,
            human_duration(age)
        ));
    } else if age > STALE_AFTER_S {
        r.verdict = Verdict::Stale;
        r.problem = Some(if crate::kiosk::sys::is_process_gone(s.pid) {
            format!(
                "{d}: written {} ago by pid {}, which is gone: the daemon ended without a clean stop",
                human_duration(age),
                s.pid
            )
        } else {
            format!(
                "{d}: written {} ago by pid {}, which still runs: its frame loop is stuck",
                human_duration(age),
                s.pid
            )
        });
    } else {
        r.verdict = Verdict::Running;
    }
    r.daemon = Some(s);
    r
}

/// `42 s`, `12 min 05 s`, `3 h 07 min`, `2 d 4 h`.
pub fn human_duration(s: f64) -> String {
    let s = if s.is_finite() { s.max(0.0) as u64 } else { 0 };
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        3600..86400 => format!("{} h {:02} min", s / 3600, s % 3600 / 60),
        _ => format!("{} d {} h", s / 86400, s % 86400 / 3600),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view<'a>(devices: &'a [DeviceReport], errors: &'a RecentErrors) -> StatusView<'a> {
        StatusView {
            started_unix_ms: 1,
            uptime_s: 3725.0,
            running: true,
            state: "fitting",
            state_for_s: 2.0,
            garment: "blue",
            garment_display_name: "Blue \"dress\"",
            garments: 3,
            fps: f64::NAN,
            frame_p50_ms: 1.5,
            frame_p99_ms: 2.5,
            sessions: 4,
            frames_total: 1000,
            devices,
            errors,
        }
    }

    #[test]
    fn written_documents_read_back_and_age() {
        let dir = std::env::temp_dir().join(format!("fitmirror-status-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("run").join("status.json");
        let dev = [DeviceReport {
            name: "camera",
            up: false,
            failed: true,
            failures: 2,
            reopens: 1,
            dropped: 5,
        }];
        let errs = RecentErrors::new();
        errs.record("error", |o| {
            let _ = std::fmt::Write::write_str(o, "camera source failed");
        });
        let mut f = StatusFile::new(&path).unwrap();
        f.write(&view(&dev, &errs)).unwrap();
        let r = read_report(&path, unix_ms_now());
        assert_eq!(r.verdict, Verdict::Running, "{r:?}");
        let s = r.daemon.unwrap();
        assert_eq!(s.garment_display_name, "Blue \"dress\"");
        assert_eq!(s.fps, 0.0, "NaN is written as 0");
        assert_eq!(s.devices[0].state, "failed");
        assert_eq!(s.errors[0].message, "camera source failed");
        assert_eq!(s.pid, std::process::id());
        let r = read_report(&path, unix_ms_now() + 60_000);
        assert_eq!(r.verdict, Verdict::Stale);
        assert!(r.problem.unwrap().contains("still runs"));
        let mut stopped = view(&dev, &errs);
        stopped.running = false;
        f.write(&stopped).unwrap();
        assert_eq!(read_report(&path, unix_ms_now()).verdict, Verdict::Stopped);
        std::fs::write(&path, b"{\"state\": 3").unwrap();
        let r = read_report(&path, 0);
        assert_eq!(r.verdict, Verdict::Invalid);
        assert!(
            r.problem
                .unwrap()
                .contains("status.json: not a status document")
        );
        std::fs::remove_file(&path).unwrap();
        assert_eq!(read_report(&path, 0).verdict, Verdict::Missing);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn durations_read_well() {
        assert_eq!(human_duration(42.9), "42 s");
        assert_eq!(human_duration(725.0), "12 min 05 s");
        assert_eq!(human_duration(3725.0), "1 h 02 min");
        assert_eq!(human_duration(2.0 * 86400.0 + 7200.0), "2 d 2 h");
        assert_eq!(human_duration(f64::NAN), "0 s");
    }
}
