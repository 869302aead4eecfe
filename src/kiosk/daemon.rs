//! `fitmirror run`: the kiosk daemon's frame loop and its supervision.
//!
//! Threads: one per device source (colour, skeleton) hands frames to the
//! loop through a [`Mailbox`] (drop oldest, counted); selector inputs put
//! actions into a bounded [`ActionQueue`]; the loop never waits on a device
//! longer than two frame periods. A source whose device fails is reopened by
//! its own thread with back-off ([`Reopener`]) while the loop shows the
//! fault screen; nothing about a device is fatal except a display that
//! cannot be opened at start (exit 2: systemd restarts the unit).
//!
//! Supervision: READY=1 once garments and display are up; WATCHDOG=1 from
//! the frame loop only (a wedged loop starves the watchdog); STATUS= a
//! one-line dashboard every second; SIGHUP reloads the configuration (an
//! invalid file is refused, logged, and the old one kept); SIGUSR1 logs a
//! stats snapshot; SIGTERM/SIGINT stop within a frame or two with exit 0 and
//! a cleared screen. A change in the garment folder (inotify, read without
//! blocking by the loop, [`GarmentWatch`]) re-opens the garment set as a
//! reload does. A start or reload that would leave no usable garment is
//! refused (a start exits 1; a reload keeps the running set).
//!
//! Telemetry ([`Telemetry`]): counters and the shopper session tracker are
//! fed every frame; the status file (once a second) and the metrics file
//! (every `metrics.interval_s`) are published from the loop; one summary
//! event per shopper session.
//!
//! Steady state: the loop reuses its buffers; the per-frame path allocates
//! nothing (the stats line reports allocations since start).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context as _;

use crate::config::Config;
use crate::config::{CameraKind, SkeletonKind};
use crate::hw::capture::{CaptureOptions, PixelFormat};
use crate::hw::evdev_keys::KeySelector;
use crate::hw::gpio::GpioSelector;
use crate::hw::kinect_usb::{KinectMotor, KioskLight};
use crate::hw::reopen::Reopener;
use crate::hw::replay::{
    NeutralColour, ReplayColour, ReplayError, ReplayOptions, ReplaySkeleton, TrackReplayOptions,
    frames_dir,
};
use crate::hw::selector::gesture::GestureDetector;
use crate::hw::selector::queue::ActionQueue;
use crate::hw::udp::{FeedCounters, UdpOptions, UdpSkeletonSource};
use crate::hw::{
    ColourMeta, ColourSource, DeviceError, SelectorAction, SkeletonFrame, SkeletonSource,
};
use crate::imaging::RgbaImage;
use crate::util::error_chain::ErrorChain;

use crate::kiosk::logging;
use crate::kiosk::mailbox::{Mailbox, Take};
use crate::kiosk::metrics::{DeviceReport, DeviceSide};
use crate::kiosk::notify::Notifier;
use crate::kiosk::output::Output;
use crate::kiosk::pipeline::{
    Pipeline, no_usable_garment, open_garments_reporting, open_garments_reusing,
};
use crate::kiosk::signals::Signals;
use crate::kiosk::state::State;
use crate::kiosk::stats::Stage;
use crate::kiosk::telemetry::Telemetry;
use crate::kiosk::watch::GarmentWatch;
use crate::util::UsageError;

/// Default configuration path of the installed daemon.
pub const DEFAULT_CONFIG: &str = "/etc/fitmirror/fitmirror.toml";
/// Without a colour frame for this long the sensors count as failed.
pub const COLOUR_STALE: Duration = Duration::from_millis(1000);
/// A skeleton frame older than this is replaced by "nobody".
pub const SKELETON_STALE: Duration = Duration::from_millis(500);
/// How long a source thread waits for one frame before checking its stop flag.
const SOURCE_POLL: Duration = Duration::from_millis(100);
/// STATUS= period.
const STATUS_PERIOD: Duration = Duration::from_secs(1);
/// Capacity of the selector action queue.
const ACTION_QUEUE: usize = 16;

/// Health of a device source, shared between its thread and the loop.
/// Until its thread has made the first open attempt a source is pending:
/// neither ok nor failed (a kiosk starting up is not a fault).
#[derive(Debug, Default)]
pub struct SourceHealth {
    ok: AtomicBool,
    /// An open attempt has finished (set by [`SourceHealth::set`]).
    known: AtomicBool,
    failures: AtomicU64,
    reopens: AtomicU64,
}

impl SourceHealth {
    pub fn is_ok(&self) -> bool {
        self.ok.load(Ordering::Relaxed)
    }
    /// True once the source failed to open or failed while running, until
    /// it is open again; false while the first attempt is pending.
    pub fn is_failed(&self) -> bool {
        self.known.load(Ordering::Relaxed) && !self.is_ok()
    }
    fn set(&self, ok: bool) {
        if !ok && self.is_ok() {
            self.failures.fetch_add(1, Ordering::Relaxed);
        }
        if ok && self.is_failed() {
            self.reopens.fetch_add(1, Ordering::Relaxed);
        }
        self.ok.store(ok, Ordering::Relaxed);
        self.known.store(true, Ordering::Relaxed);
    }
    pub fn failures(&self) -> u64 {
        self.failures.load(Ordering::Relaxed)
    }
    /// Times the source was opened after a failed attempt or a failure.
    pub fn reopens(&self) -> u64 {
        self.reopens.load(Ordering::Relaxed)
    }
}

/// The formats to ask the camera for: the configured one, or (auto) every
/// format the capture code reads.
fn pixel_formats(format: Option<PixelFormat>) -> Vec<PixelFormat> {
    match format {
        Some(f) => vec![f],
        None => CaptureOptions::default().formats,
    }
}

/// Opens the configured colour source.
pub fn open_colour(cfg: &Config) -> Result<Box<dyn ColourSource>, DeviceError> {
    let c = &cfg.camera;
    let paced = ReplayOptions {
        fps: c.fps as f64,
        paced: true,
        looping: c.replay_loop,
        ..ReplayOptions::default()
    };
    let gone = |e: ReplayError, dev: &Path| DeviceError::Gone {
        device: dev.display().to_string(),
        reason: "open".into(),
        source: Some(Box::new(e)),
    };
    Ok(match c.source {
        CameraKind::V4l2 => Box::new(crate::hw::v4l2::V4l2Colour::open(&CaptureOptions {
            device: c.device.clone(),
            width: c.width,
            height: c.height,
            fps: c.fps.round() as u32,
            formats: pixel_formats(c.format),
            ..CaptureOptions::default()
        })?),
        CameraKind::Replay => Box::new(
            ReplayColour::open(&frames_dir(&c.replay_dir), paced)
                .map_err(|e| gone(e, &c.replay_dir))?,
        ),
        CameraKind::Neutral => Box::new(
            NeutralColour::grey(c.width, c.height, paced)
                .map_err(|e| gone(e, Path::new("neutral")))?,
        ),
    })
}

/// Opens the configured skeleton source.
/// Opens the configured skeleton source; a UDP feed counts into `feed`.
pub fn open_skeletons(
    cfg: &Config,
    feed: &Arc<FeedCounters>,
) -> Result<Box<dyn SkeletonSource>, DeviceError> {
    let s = &cfg.skeleton;
    Ok(match s.source {
        SkeletonKind::Udp => {
            // Loading fills `udp` for this source.
            let Some(udp) = &s.udp else {
                return Err(DeviceError::Unsupported {
                    device: "skeleton.udp_listen".into(),
                    reason: "no address configured".into(),
                });
            };
            let bind = udp.listen;
            let opts = UdpOptions {
                bind,
                allow: udp.allow.clone(),
                ..UdpOptions::default()
            };
            match crate::hw::activation::inherited_udp().map_err(|e| DeviceError::Refused {
                device: bind.to_string(),
                source: Box::new(e),
            })? {
                Some((socket, local)) => {
                    if local == bind {
                        tracing::info!("skeleton feed: listening on {local}, passed by systemd");
                    } else {
                        tracing::warn!(
                            "skeleton feed: listening on {local}, the socket passed by systemd \
                             (fitmirror.socket), not on skeleton.udp_listen {bind}: change \
                             ListenDatagram= in a drop-in of fitmirror.socket to move it"
                        );
                    }
                    Box::new(UdpSkeletonSource::from_socket(socket, opts, feed.clone())?)
                }
                None => Box::new(UdpSkeletonSource::bind_counted(opts, feed.clone())?),
            }
        }
        SkeletonKind::Replay => Box::new(
            ReplaySkeleton::open(
                &s.replay_track,
                TrackReplayOptions {
                    paced: true,
                    looping: s.replay_loop,
                    max_gap_ms: cfg.engagement.lost_after_ms(),
                    ..TrackReplayOptions::default()
                },
            )
            .map_err(|e| DeviceError::Gone {
                device: s.replay_track.display().to_string(),
                reason: "open".into(),
                source: Some(Box::new(e)),
            })?,
        ),
        SkeletonKind::Tracker if !s.depth_dir.as_os_str().is_empty() => Box::new(
            crate::tracker::TrackerSource::open(
                &s.depth_dir,
                cfg.tracker.clone(),
                &cfg.engagement,
                s.replay_loop,
            )
            .map_err(|e| DeviceError::Gone {
                device: s.depth_dir.display().to_string(),
                reason: "open".into(),
                source: Some(Box::new(e)),
            })?,
        ),
        SkeletonKind::Tracker => Box::new(crate::tracker::recording::LiveTrackerSource::open(
            &s.depth_device,
            cfg.tracker.clone(),
            &cfg.engagement,
            (!s.tracker_trace.as_os_str().is_empty()).then_some(s.tracker_trace.as_path()),
        )?),
    })
}

/// A device thread: opens its source (with back-off), moves frames into the
/// mailbox, reopens on failure, until `stop`.
fn spawn_source<T: Send + 'static, S: ?Sized + Send + 'static>(
    name: &'static str,
    mut open: impl FnMut() -> Result<Box<S>, DeviceError> + Send + 'static,
    mut read: impl FnMut(&mut S, &mut T) -> Result<bool, DeviceError> + Send + 'static,
    mut buf: T,
    mailbox: Arc<Mailbox<T>>,
    health: Arc<SourceHealth>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("fitmirror-{name}"))
        .spawn(move || {
            let mut reopen = Reopener::default();
            let mut src: Option<Box<S>> = None;
            let mut logged = false;
            while !stop.load(Ordering::Relaxed) {
                let Some(s) = src.as_mut() else {
                    match reopen.attempt(Instant::now(), &mut open) {
                        Some(Ok(s)) => {
                            tracing::info!(source = name, "{name} source opened");
                            logged = false;
                            health.set(true);
                            src = Some(s);
                        }
                        Some(Err(e)) => {
                            health.set(false);
                            if !logged {
                                tracing::error!(
                                    source = name,
                                    "{name} source unavailable, retrying with back-off: {}",
                                    ErrorChain(&e)
                                );
                                logged = true;
                            }
                        }
                        None => std::thread::sleep(SOURCE_POLL.min(reopen.next_delay())),
                    }
                    continue;
                };
                match read(s, &mut buf) {
                    Ok(true) => mailbox.put(&mut buf),
                    Ok(false) => {}
                    Err(e) => {
                        tracing::error!(
                            source = name,
                            "{name} source failed, reopening: {}",
                            ErrorChain(&e)
                        );
                        health.set(false);
                        src = None;
                        reopen.failed(Instant::now());
                    }
                }
            }
            mailbox.close();
        })
}

struct Sources {
    colour: Arc<Mailbox<(RgbaImage, ColourMeta)>>,
    colour_health: Arc<SourceHealth>,
    skeletons: Arc<Mailbox<SkeletonFrame>>,
    skeleton_health: Arc<SourceHealth>,
    /// The UDP feed's counters (zero for other skeleton sources).
    feed: Arc<FeedCounters>,
    is_udp: bool,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Sources {
    fn start(cfg: &Config) -> anyhow::Result<Sources> {
        let (w, h) = (cfg.camera.width, cfg.camera.height);
        let stop = Arc::new(AtomicBool::new(false));
        let colour = Arc::new(Mailbox::new((RgbaImage::new(w, h), ColourMeta::default())));
        let skeletons = Arc::new(Mailbox::new(SkeletonFrame::default()));
        let colour_health = Arc::new(SourceHealth::default());
        let skeleton_health = Arc::new(SourceHealth::default());
        let c = cfg.clone();
        let t1 = spawn_source(
            "camera",
            move || open_colour(&c),
            |s: &mut (dyn ColourSource + 'static), buf: &mut (RgbaImage, ColourMeta)| {
                let (img, meta) = buf;
                match s.next_frame(img, SOURCE_POLL)? {
                    Some(m) => {
                        *meta = m;
                        Ok(true)
                    }
                    None => Ok(false),
                }
            },
            (RgbaImage::new(w, h), ColourMeta::default()),
            colour.clone(),
            colour_health.clone(),
            stop.clone(),
        )?;
        let c = cfg.clone();
        let feed = Arc::new(FeedCounters::default());
        let f = feed.clone();
        let t2 = spawn_source(
            "skeleton",
            move || open_skeletons(&c, &f),
            |s: &mut (dyn SkeletonSource + 'static), buf: &mut SkeletonFrame| {
                s.poll(buf, SOURCE_POLL)
            },
            SkeletonFrame::default(),
            skeletons.clone(),
            skeleton_health.clone(),
            stop.clone(),
        )?;
        Ok(Sources {
            colour,
            colour_health,
            skeletons,
            skeleton_health,
            feed,
            is_udp: cfg.skeleton.source == SkeletonKind::Udp,
            stop,
            threads: vec![t1, t2],
        })
    }

    /// The sources as the metrics and the status file show them.
    fn report(&self, display_errors: u64) -> DeviceSide {
        let dev = |name, h: &SourceHealth, dropped| DeviceReport {
            name,
            up: h.is_ok(),
            failed: h.is_failed(),
            failures: h.failures(),
            reopens: h.reopens(),
            dropped,
        };
        DeviceSide {
            devices: [
                dev("camera", &self.colour_health, self.colour.dropped()),
                dev("skeleton", &self.skeleton_health, self.skeletons.dropped()),
            ],
            feed: self.is_udp.then(|| self.feed.snapshot()),
            display_errors,
        }
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
    }
}

fn now_ms(t0: Instant) -> f64 {
    t0.elapsed().as_secs_f64() * 1000.0
}

fn light_of(state: State) -> KioskLight {
    match state {
        State::Attract => KioskLight::Attract,
        State::Fitting | State::Lost => KioskLight::Fitting,
        State::Fault => KioskLight::Fault,
    }
}

/// Runs the daemon until SIGTERM/SIGINT.
/// Runs the daemon on the configuration file `config` until it is told to
/// stop.
pub fn run(config: &Path) -> anyhow::Result<()> {
    let (cfg, warnings) = Config::load(config).map_err(UsageError::of)?;
    let log = logging::init(&cfg.logging.level).context("logging")?;
    for w in warnings {
        tracing::warn!("{w}");
    }
    let signals = Signals::install().context("signal handlers")?;
    let mut notifier = match Notifier::from_env() {
        Ok((n, None)) => n,
        Ok((n, Some(e))) => {
            tracing::warn!(
                "systemd watchdog: {e}; pinging every {} ms instead",
                crate::kiosk::notify::FALLBACK_PING.as_millis()
            );
            n
        }
        Err(e) => {
            tracing::warn!("systemd notification disabled: {e}");
            Notifier::disabled()
        }
    };
    let _ = notifier.extend_timeout(Duration::from_secs(60));
    let t0 = Instant::now();
    let level = cfg.kiosk.simd_level();
    tracing::info!(simd = level.name(), config = %config.display(), "fitmirror {} starting", env!("CARGO_PKG_VERSION"));
    // A start that would show no garment is a configuration problem
    // (exit 1: systemd does not restart into the same failure).
    let (garments, skipped) = open_garments_reporting(&cfg, true);
    if garments.is_empty() {
        return Err(UsageError::new(no_usable_garment(&cfg, &skipped).to_string()).into());
    }
    tracing::info!("garments in order: {}", display_order(&garments));
    let mut telemetry = Telemetry::new(&cfg, log.recent(), now_ms(t0));
    telemetry.on_garment_load_failures(skipped.len());
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let mut output = Output::open(&cfg, w, h, level).context("display")?;
    tracing::info!(display = %output.describe(), "display open");
    let mut pipeline = Pipeline::new(&cfg, garments, now_ms(t0))?;
    let mut cfg = cfg;
    let sources = Sources::start(&cfg)?;
    let actions = Arc::new(ActionQueue::new(ACTION_QUEUE));
    let _gpio = GpioSelector::spawn(&cfg.selector.gpio, actions.clone())
        .map_err(|e| tracing::error!("GPIO buttons disabled: {e}"))
        .ok();
    let _keys = KeySelector::spawn(&cfg.selector.keys, actions.clone())
        .map_err(|e| tracing::error!("key inputs disabled: {e}"))
        .ok();
    let mut gestures = GestureDetector::new(cfg.selector.gestures.clone());
    let mut kinect = cfg
        .kinect
        .enabled
        .then(|| KinectMotor::open(cfg.kinect.clone()));

    // The loop's own camera buffer, swapped with the source thread's.
    let mut colour = (RgbaImage::new(w, h), ColourMeta::default());
    let mut skel = SkeletonFrame::default();
    let empty = SkeletonFrame::default();
    let mut last_colour = Instant::now();
    let mut last_skel = Instant::now();
    let mut last_status = Instant::now();
    let mut last_stats = Instant::now();
    let mut display_errors = 0u64;
    let mut state = pipeline.state();
    let period = Duration::from_secs_f64(1.0 / cfg.kiosk.fps.max(1.0) as f64);
    if let Some(k) = kinect.as_mut() {
        k.set_light(light_of(state));
    }
    let mut watch = watch_garments(&cfg);
    let _ = notifier.ready();
    tracing::info!("ready: state={state}");

    while !signals.is_stop_requested() {
        if signals.take_reload() {
            let dir = cfg.garments.dir.clone();
            let hooks = (&mut notifier, &mut telemetry);
            reload(config, &mut cfg, &mut pipeline, hooks, &log, t0);
            gestures = GestureDetector::new(cfg.selector.gestures.clone());
            if cfg.garments.dir != dir || watch.is_none() {
                watch = watch_garments(&cfg);
            }
        }
        if watch.as_mut().is_some_and(|w| w.poll(Instant::now())) {
            reload_garments(&mut cfg, &mut pipeline, &mut telemetry, t0);
        }
        if signals.take_stats() {
            log_stats(&pipeline, &sources, now_ms(t0));
        }
        // A fresh frame is swapped into the delay line (no copy); `colour`
        // then holds a spent buffer, which the next `take` hands back to
        // the camera thread. Without one, the line holds its newest frame.
        let fresh_colour = sources.colour.take(&mut colour, period * 2) == Take::Fresh;
        if fresh_colour {
            last_colour = Instant::now();
        }
        if sources.skeletons.take(&mut skel, Duration::ZERO) == Take::Fresh {
            last_skel = Instant::now();
        }
        // A source still opening is not a fault (no fault screen and red
        // LED at every start); one that takes longer than COLOUR_STALE is.
        let sensors_ok = !sources.colour_health.is_failed()
            && !sources.skeleton_health.is_failed()
            && last_colour.elapsed() < COLOUR_STALE;
        let now = now_ms(t0);
        while let Some(act) = actions.try_pop() {
            if apply_action(act, &mut pipeline, &cfg, now) {
                telemetry.on_selection(&pipeline);
            }
        }
        if let Some(g) = pipeline
            .shopper_skeleton()
            .and_then(|s| gestures.update(s))
            .and_then(|g| g.action())
            && apply_action(g, &mut pipeline, &cfg, now)
        {
            telemetry.on_selection(&pipeline);
        }
        let skeletons = if last_skel.elapsed() < SKELETON_STALE {
            &skel
        } else {
            &empty
        };
        let rep = if fresh_colour {
            pipeline.step_swap(&mut colour.0, skeletons, now, sensors_ok)
        } else {
            pipeline.step_repeat(skeletons, now, sensors_ok)
        };
        if let Some((old, new)) = rep.changed {
            tracing::info!(state = new.name(), previous = old.name(), "state={new}");
            state = new;
        }
        // Every frame, not only on a state change: the motor handle checks
        // for an unplug now and then and restores tilt and LED on a replug.
        if let Some(k) = kinect.as_mut() {
            k.set_light(light_of(state));
        }
        pipeline.overlay();
        let t_show = Instant::now();
        if let Err(e) = output.show_screen(&pipeline.screen()) {
            display_errors += 1;
            if display_errors.is_power_of_two() {
                tracing::error!(count = display_errors, "display: {}", ErrorChain(&e));
            }
        }
        let show_ms = t_show.elapsed().as_secs_f64() * 1000.0;
        pipeline.record_display(show_ms);
        telemetry.on_frame(&rep, &pipeline, show_ms, now);
        telemetry.tick(&pipeline, &sources.report(display_errors), now);
        let _ = notifier.watchdog_tick(Instant::now());
        if last_status.elapsed() >= STATUS_PERIOD {
            last_status = Instant::now();
            let g = pipeline
                .active_garment()
                .map(|g| g.db.name())
                .unwrap_or("none");
            let _ = notifier.status_fmt(format_args!(
                "{state} | {:.1} fps | garment {g} | camera {} | skeleton {}",
                pipeline.stats().fps(now),
                if sources.colour_health.is_ok() {
                    "ok"
                } else {
                    "FAULT"
                },
                if sources.skeleton_health.is_ok() {
                    "ok"
                } else {
                    "FAULT"
                },
            ));
        }
        if last_stats.elapsed() >= cfg.kiosk.stats_interval {
            last_stats = Instant::now();
            log_stats(&pipeline, &sources, now);
            pipeline.reset_stats(now);
        }
    }
    tracing::info!("stopping");
    let _ = notifier.stopping();
    telemetry.stop(&pipeline, &sources.report(display_errors), now_ms(t0));
    sources.stop();
    if let Err(e) = output.clear() {
        tracing::warn!("display: cannot clear: {e}");
    }
    if let Some(k) = kinect.as_mut() {
        k.set_light(KioskLight::Off);
    }
    Ok(())
}

/// Applies a selector action; true when it changed the garment shown.
fn apply_action(a: SelectorAction, p: &mut Pipeline, cfg: &Config, now: f64) -> bool {
    let before = p.active_index();
    let r = match a {
        SelectorAction::Next => p.next_garment(now),
        SelectorAction::Previous => p.previous_garment(now),
        SelectorAction::Select(i) => p.switch_to(i as usize, now),
        SelectorAction::Snapshot => {
            if cfg.kiosk.snapshots {
                snapshot(p, &cfg.kiosk.snapshot_dir);
            } else {
                tracing::info!("snapshot requested but kiosk.snapshots is off");
            }
            Ok(())
        }
    };
    if let Err(e) = r {
        tracing::error!("garment switch failed: {e:#}");
        return false;
    }
    p.active_index() != before
}

fn snapshot(p: &mut Pipeline, dir: &Path) {
    let img = p.composed();
    let name = format!(
        "snapshot-{}.png",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_millis())
            .unwrap_or(0)
    );
    let path = dir.join(name);
    let r = std::fs::create_dir_all(dir)
        .map_err(|e| e.to_string())
        .and_then(|_| {
            crate::hw::display_file::write_png_rgba(&path, img.width, img.height, &img.data)
                .map_err(|e| e.to_string())
        });
    match r {
        Ok(()) => tracing::info!(path = %path.display(), "snapshot written"),
        Err(e) => tracing::error!(path = %path.display(), "snapshot failed: {e}"),
    }
}

fn log_stats(p: &Pipeline, s: &Sources, now: f64) {
    let st = p.stats();
    let q = |stage: Stage| {
        let h = st.stage(stage);
        (h.quantile_ms(0.5), h.quantile_ms(0.99))
    };
    let (f50, f99) = q(Stage::Frame);
    let (t50, t99) = q(Stage::Transfer);
    let (r50, r99) = q(Stage::Render);
    let (c50, c99) = q(Stage::Composite);
    // In the steady state the converter composites: "display" holds it.
    let (d50, d99) = q(Stage::Display);
    let feed = s.feed.snapshot().to_string();
    let resident: u64 = p
        .garments()
        .iter()
        .filter_map(|g| g.db.resident_bytes().ok())
        .sum();
    tracing::info!(
        fps = st.fps(now),
        frame_p50_ms = f50,
        frame_p99_ms = f99,
        dropped_colour = s.colour.dropped(),
        dropped_skeleton = s.skeletons.dropped(),
        shopper_pct = st.shopper_percent(),
        garment = p.active_garment().map(|g| g.db.name()).unwrap_or("none"),
        allocations = crate::util::alloc_count::allocations().unwrap_or(0),
        rss_bytes = crate::util::alloc_count::rss_bytes().unwrap_or(0),
        db_resident_bytes = resident,
        skeleton_feed = %feed,
        "stats: {:.1} fps, frame {f50:.2}/{f99:.2} ms, transfer {t50:.2}/{t99:.2}, render {r50:.2}/{r99:.2}, composite {c50:.2}/{c99:.2}, display {d50:.2}/{d99:.2} (p50/p99), dropped {}+{}, shopper {:.0}%, jumps {}, transitions {}, allocations {}, rss {} MB, garments resident {} MB{}{}",
        st.fps(now),
        s.colour.dropped(),
        s.skeletons.dropped(),
        st.shopper_percent(),
        st.jumps,
        st.transitions,
        crate::util::alloc_count::allocations().unwrap_or(0),
        crate::util::alloc_count::rss_bytes().unwrap_or(0) >> 20,
        resident >> 20,
        if s.is_udp { ", skeleton feed: " } else { "" },
        if s.is_udp { feed.as_str() } else { "" },
    );
}

/// An inotify watch of `garments.dir` (none when `garments.files` lists
/// the garments, or when the folder cannot be watched: logged, SIGHUP
/// still reloads).
fn watch_garments(cfg: &Config) -> Option<GarmentWatch> {
    if !cfg.garments.files.is_empty() {
        return None;
    }
    let dir = &cfg.garments.dir;
    GarmentWatch::new(dir)
        .map_err(|e| {
            tracing::warn!(
                "garment folder {} not watched ({e}): changes need a reload",
                dir.display()
            )
        })
        .ok()
}

/// The garment folder changed: re-open the set with the running
/// configuration and swap it in whole, or keep the shown set when nothing
/// usable would be left (as a reload does).
fn reload_garments(cfg: &mut Config, pipeline: &mut Pipeline, tel: &mut Telemetry, t0: Instant) {
    let mut applied = cfg.clone();
    match applied.garments.in_order() {
        Ok(files) => applied.garment_files = files,
        Err(p) => {
            tracing::error!("garment folder change ignored: {p}");
            return;
        }
    }
    let (garments, skipped) = open_garments_reusing(&applied, true, pipeline.garments());
    tel.on_garment_load_failures(skipped.len());
    if garments.is_empty() {
        tracing::error!(
            "garment folder change refused, keeping the shown garments: {}",
            no_usable_garment(&applied, &skipped)
        );
        return;
    }
    let n = garments.len();
    let order = display_order(&garments);
    match Pipeline::new(&applied, garments, now_ms(t0)) {
        Ok(p) => {
            swap_pipeline(pipeline, p, t0);
            tel.on_pipeline_rebuilt(pipeline, now_ms(t0));
            *cfg = applied;
            tracing::info!(
                garments = n,
                "garment folder changed: garments reloaded, in order: {order}"
            );
        }
        Err(e) => tracing::error!("garment folder change refused: {e:#}"),
    }
}

/// The selector's garment names, in order, for the log.
fn display_order(garments: &[crate::kiosk::pipeline::LoadedGarment]) -> String {
    let names: Vec<&str> = garments.iter().map(|g| g.display_name.as_str()).collect();
    names.join(" | ")
}

/// Replaces the pipeline, staying on the garment shown (by name) when the
/// new set still has it.
fn swap_pipeline(pipeline: &mut Pipeline, next: Pipeline, t0: Instant) {
    let shown = pipeline.active_garment().map(|g| g.db.name().to_string());
    let at = shown
        .and_then(|name| next.garments().iter().position(|g| g.db.name() == name))
        .unwrap_or(next.active_index());
    *pipeline = next;
    let _ = pipeline.switch_to(at, now_ms(t0));
}

/// SIGHUP: re-read the file; refuse it (keeping everything) when invalid or
/// when it would leave no usable garment; otherwise rebuild the pipeline
/// with the new settings and garments.
/// Camera, skeleton and display settings need a restart (logged).
fn reload(
    path: &Path,
    cfg: &mut Config,
    pipeline: &mut Pipeline,
    (n, tel): (&mut Notifier, &mut Telemetry),
    log: &logging::LogHandle,
    t0: Instant,
) {
    let _ = n.reloading();
    match Config::load(path) {
        Err(e) => tracing::error!(
            "reload refused, keeping the running configuration: {}",
            ErrorChain(&e)
        ),
        Ok((new, warnings)) => {
            for w in warnings {
                tracing::warn!("{w}");
            }
            let restart: Vec<&str> = [
                ("camera", new.camera != cfg.camera),
                ("skeleton", new.skeleton != cfg.skeleton),
                ("display", new.display != cfg.display),
                (
                    "selector",
                    new.selector.gpio != cfg.selector.gpio
                        || new.selector.keys != cfg.selector.keys,
                ),
            ]
            .into_iter()
            .filter_map(|(k, changed)| changed.then_some(k))
            .collect();
            if !restart.is_empty() {
                tracing::warn!(
                    "reload: changes to [{}] take effect after a restart",
                    restart.join("], [")
                );
            }
            let mut applied = new.clone();
            applied.camera = cfg.camera.clone();
            applied.skeleton = cfg.skeleton.clone();
            applied.display = cfg.display.clone();
            let (garments, skipped) = open_garments_reusing(&applied, true, pipeline.garments());
            tel.on_garment_load_failures(skipped.len());
            let next = if garments.is_empty() {
                Err(anyhow::Error::new(no_usable_garment(&applied, &skipped)))
            } else {
                Pipeline::new(&applied, garments, now_ms(t0)).map_err(anyhow::Error::new)
            };
            match next {
                Ok(p) => {
                    swap_pipeline(pipeline, p, t0);
                    tel.on_pipeline_rebuilt(pipeline, now_ms(t0));
                    tel.configure(&applied);
                    if let Err(e) = log.set_level(&applied.logging.level) {
                        tracing::warn!("reload: log level: {e}");
                    }
                    *cfg = applied;
                    tracing::info!("configuration reloaded from {}", path.display());
                }
                Err(e) => {
                    tracing::error!("reload refused, keeping the running configuration: {e:#}")
                }
            }
        }
    }
    let _ = n.ready();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_source_is_pending_until_its_first_open_attempt() {
        let h = SourceHealth::default();
        assert!(!h.is_ok());
        assert!(!h.is_failed(), "starting up is not a fault");
        h.set(false);
        assert!(h.is_failed());
        assert_eq!(h.failures(), 0, "never worked: not a lost source");
        h.set(true);
        assert!(h.is_ok() && !h.is_failed());
        h.set(false);
        assert!(h.is_failed());
        assert_eq!(h.failures(), 1);
    }
}
