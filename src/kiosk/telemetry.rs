//! What the daemon tells the outside while it runs, besides its log lines:
//! the Prometheus metrics file ([`crate::kiosk::metrics`]), the status file
//! ([`crate::kiosk::status`]), and one summary event per shopper session
//! ([`crate::kiosk::session`]). The frame loop owns one [`Telemetry`] and
//! calls it through a few hooks.
//!
//! Cadence: [`Telemetry::on_frame`] every frame (counters and the session
//! tracker: fixed-size, allocates nothing); [`Telemetry::tick`] every frame
//! too, but it writes the status file at most once a second and the
//! metrics file once per `metrics.interval_s`, both atomically into the
//! runtime folder (tmpfs under systemd, so the fsync costs nothing). The
//! status write reuses its buffer and allocates nothing; the metrics
//! rendering reuses its text buffer (reading the resident set size from
//! `/proc` allocates, once per interval).
//!
//! Failure: a file that cannot be written is logged once (with its path
//! and the OS error) and retried at every period, never fatal; its
//! recovery is logged too.

use std::path::Path;
use std::sync::Arc;

use crate::config::Config;
use crate::kiosk::metrics::{self, Counters, DeviceSide, METRICS_FILE, ProcessFacts};
use crate::kiosk::pipeline::{FrameReport, Pipeline};
use crate::kiosk::recent::{RecentErrors, unix_ms_now};
use crate::kiosk::session::{SessionEnd, SessionTracker, log_summary};
use crate::kiosk::stats::Stage;
use crate::kiosk::status::{StatusFile, StatusView};
use crate::util::files::AtomicFile;

/// Status file period, milliseconds.
const STATUS_PERIOD_MS: f64 = 1000.0;

/// One published file and whether its last write failed (logged once).
#[derive(Debug)]
struct Health {
    what: &'static str,
    failing: bool,
}

impl Health {
    fn new(what: &'static str) -> Health {
        Health {
            what,
            failing: false,
        }
    }

    fn note(&mut self, path: &Path, r: std::io::Result<()>) {
        match r {
            Ok(()) if self.failing => {
                self.failing = false;
                tracing::info!(path = %path.display(), "{}: writing {} again", self.what, path.display());
            }
            Ok(()) => {}
            Err(e) if !self.failing => {
                self.failing = true;
                tracing::warn!(
                    path = %path.display(),
                    "{}: cannot write {}: {e} (retried every period; the kiosk runs on)",
                    self.what,
                    path.display()
                );
            }
            Err(_) => {}
        }
    }
}

/// The daemon's counters, session tracker and published files.
#[derive(Debug)]
pub struct Telemetry {
    counters: Counters,
    sessions: SessionTracker,
    metrics: Option<AtomicFile>,
    metrics_health: Health,
    metrics_period_ms: f64,
    last_metrics_ms: f64,
    text: String,
    status: Option<StatusFile>,
    status_health: Health,
    last_status_ms: f64,
    started_unix_ms: u64,
    state_since_ms: f64,
    recent: Arc<RecentErrors>,
}

impl Telemetry {
    /// For the configuration `cfg`, at `now_ms` on the daemon's clock.
    pub fn new(cfg: &Config, recent: Arc<RecentErrors>, now_ms: f64) -> Telemetry {
        let mut t = Telemetry {
            counters: Counters::new(now_ms),
            sessions: SessionTracker::default(),
            metrics: None,
            metrics_health: Health::new("metrics"),
            metrics_period_ms: 0.0,
            last_metrics_ms: now_ms,
            text: String::with_capacity(16 * 1024),
            status: None,
            status_health: Health::new("status file"),
            last_status_ms: f64::NEG_INFINITY,
            started_unix_ms: unix_ms_now().saturating_sub(now_ms as u64),
            state_since_ms: now_ms,
            recent,
        };
        t.configure(cfg);
        t
    }

    /// Applies `[metrics]` and `[status]` (at start and on a reload).
    pub fn configure(&mut self, cfg: &Config) {
        let m = &cfg.metrics;
        let path = m.dir.join(METRICS_FILE);
        self.metrics = m.enabled.then(|| AtomicFile::new(&path, 0o644)).flatten();
        self.metrics_period_ms = m
            .interval
            .max(std::time::Duration::from_secs(1))
            .as_millis() as f64;
        let s = &cfg.status;
        if !s.enabled {
            self.status = None;
        } else if self.status.as_ref().is_none_or(|f| f.path() != s.path) {
            self.status = StatusFile::new(&s.path);
        }
    }

    /// One frame shown (`display_ms`: the display stage, timed by the loop).
    pub fn on_frame(&mut self, rep: &FrameReport, p: &Pipeline, display_ms: f64, now_ms: f64) {
        if rep.changed.is_some() {
            self.state_since_ms = now_ms;
        }
        self.counters.on_frame(rep, p.stats(), display_ms);
        let state = rep.state.unwrap_or(self.counters.state);
        if let Some(s) = self.sessions.observe(state, p.active_index(), now_ms) {
            self.session_ended(&s, p);
        }
    }

    fn session_ended(&mut self, s: &crate::kiosk::session::SessionSummary, p: &Pipeline) {
        self.counters.on_session(s);
        log_summary(s, p.active_garment().map(|g| g.db.name()).unwrap_or(""));
    }

    /// A shopper chose the pipeline's active garment.
    pub fn on_selection(&mut self, p: &Pipeline) {
        if let Some(g) = p.active_garment() {
            self.counters.on_selection(g.db.name());
        }
    }

    /// Garment files refused while opening a set.
    pub fn on_garment_load_failures(&mut self, n: usize) {
        self.counters.on_garment_load_failures(n);
    }

    /// The pipeline was replaced (a reload): the session under way ends.
    pub fn on_pipeline_rebuilt(&mut self, p: &Pipeline, now_ms: f64) {
        if let Some(s) = self.sessions.close(SessionEnd::Reload) {
            self.session_ended(&s, p);
        }
        self.sessions = SessionTracker::default();
        self.state_since_ms = now_ms;
    }

    /// Publishes what is due: the status file every second, the metrics
    /// every interval.
    pub fn tick(&mut self, p: &Pipeline, dev: &DeviceSide, now_ms: f64) {
        if now_ms - self.last_status_ms >= STATUS_PERIOD_MS {
            self.last_status_ms = now_ms;
            self.write_status(p, dev, now_ms, true);
        }
        if now_ms - self.last_metrics_ms >= self.metrics_period_ms {
            self.last_metrics_ms = now_ms;
            self.write_metrics(p, dev, now_ms);
        }
    }

    /// The daemon stops: the session under way ends, the metrics are
    /// published a last time, and the status file says it stopped.
    pub fn stop(&mut self, p: &Pipeline, dev: &DeviceSide, now_ms: f64) {
        if let Some(s) = self.sessions.close(SessionEnd::Stopped) {
            self.session_ended(&s, p);
        }
        self.write_metrics(p, dev, now_ms);
        self.write_status(p, dev, now_ms, false);
    }

    fn write_status(&mut self, p: &Pipeline, dev: &DeviceSide, now_ms: f64, running: bool) {
        let Some(f) = self.status.as_mut() else {
            return;
        };
        let g = p.active_garment();
        let frame = p.stats().stage(Stage::Frame);
        let v = StatusView {
            started_unix_ms: self.started_unix_ms,
            uptime_s: now_ms / 1000.0,
            running,
            state: self.counters.state.name(),
            state_for_s: (now_ms - self.state_since_ms) / 1000.0,
            garment: g.map(|g| g.db.name()).unwrap_or(""),
            garment_display_name: g.map(|g| g.db.display_name()).unwrap_or(""),
            garments: p.garments().len(),
            fps: p.stats().fps(now_ms),
            frame_p50_ms: frame.quantile_ms(0.5),
            frame_p99_ms: frame.quantile_ms(0.99),
            sessions: self.counters.sessions,
            frames_total: self.counters.frames,
            devices: &dev.devices,
            errors: &self.recent,
        };
        let r = f.write(&v);
        self.status_health.note(f.path(), r);
    }

    fn write_metrics(&mut self, p: &Pipeline, dev: &DeviceSide, now_ms: f64) {
        let Some(f) = self.metrics.as_ref() else {
            return;
        };
        let facts = ProcessFacts {
            version: env!("CARGO_PKG_VERSION"),
            start_unix_s: self.started_unix_ms as f64 / 1000.0,
            allocations: crate::util::alloc_count::allocations(),
            rss_bytes: crate::util::alloc_count::rss_bytes(),
            garments: p.garments().len(),
        };
        metrics::render(&mut self.text, &self.counters, dev, &facts, now_ms);
        self.counters.restart_window(now_ms);
        let r = match f.publish(self.text.as_bytes()) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => f
                .ensure_dir(0o755)
                .and_then(|()| f.publish(self.text.as_bytes())),
            r => r,
        };
        self.metrics_health.note(f.path(), r);
    }
}
