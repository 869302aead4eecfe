//! `fitmirror bench`: the whole kiosk pipeline on synthetic garment
//! databases of growing size, one thread, after warm-up, measured two ways
//! in the same run, interleaved (`--rounds`, medians reported):
//!
//! - **daemon**: the daemon's frame. Garment crops of the demo's size
//!   (`--crop`, 144x172 = 24,768 pixels by default, the mean of the demo
//!   dress's crops on its 640x480 captures), the camera frame handed over
//!   by swapping buffers as the daemon's mailbox does, the delay line,
//!   `Pipeline::step`, the text overlay and the display conversion
//!   (XRGB8888, mirrored, 640x480) of [`Pipeline::screen`] into a
//!   framebuffer-sized buffer. The frame's cost is this thread's CPU time
//!   (`CLOCK_THREAD_CPUTIME_ID`) from the hand-over to the converted
//!   screen, p50 and p99; user and system time per frame come from
//!   `getrusage(RUSAGE_THREAD)` over the measured frames.
//! - **old**: what this bench measured before: 64x80 crops (`--old-crop`),
//!   each frame's own pixels, `step` only (no display), the frame as the
//!   pipeline's own wall-clock `frame` stage. Kept so that figures stay
//!   comparable with earlier runs.
//!
//! Databases: the skeletons of [`SyntheticDb::standard`] (random gestures
//! at speeds 0.5 to 2 in clips of 100 to 300 frames, so every frame's
//! transfer features are distinct and move like a capture), projected into
//! a 640x480 capture camera. The garment writer stores every frame's pixels
//! and 100,000 crops of the demo's size would be 10 GB (and as much again
//! for the reader's private copy), so the daemon-style databases hold
//! [`DISTINCT_CROPS`] distinct crops (25 MB at the default size, more
//! than the last-level cache) and every other frame's record points at one
//! of them ([`GarmentWriter::push_sharing`]); the old-style databases store
//! every frame's crop as before. The files are cached under `--out` (they
//! are regenerated when their size, crop or kind differ) and only ever
//! written there.
//!
//! Jumps: the bench counts the decisions that start a new run (as the
//! pipeline's stats do) and splits them into jumps into, out of or between
//! out-of-repertoire fallback frames (the decision's distance above
//! `transfer.max_match_mm`, shown as the database's neutral frame; a cut)
//! and jumps between matched runs. The synthetic shopper performs gestures
//! of another seed than the database's, so some of its frames match
//! nothing within the limit.
//!
//! Also measured per database: open time (`GarmentDb::open`), pipeline
//! construction (the transfer engine's index), frames per second of the
//! steady-state loop, per-stage p50/p99 from [`crate::kiosk::stats`],
//! allocations per steady-state frame (the counting allocator of the
//! binary; `null` when it is not installed), resident set size.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::EvalError;
use crate::config::Config;
use crate::garment::{
    FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, WriteOptions,
};
use crate::hw::{Body, SkeletonFrame};
use crate::imaging::RgbaImage;
use crate::imaging::placement::project_joints;
use crate::kiosk::pipeline::{LoadedGarment, Pipeline};
use crate::kiosk::stats::Stage;
use crate::skeleton::{Extrinsics, Intrinsics, Joint};
use crate::transfer::synthetic::{Gesture, Rng, SyntheticDb, track};

/// What one run measures (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Style {
    Old,
    Daemon,
}

impl Style {
    pub fn name(self) -> &'static str {
        match self {
            Style::Old => "old",
            Style::Daemon => "daemon",
        }
    }
}

/// Latency of one stage.
#[derive(Clone, Debug, Serialize)]
pub struct StageLatency {
    pub stage: &'static str,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub mean_ms: f64,
}

/// Results for one database size and style (one round, or the medians).
#[derive(Clone, Debug, Serialize)]
pub struct SizeResult {
    pub style: Style,
    pub db_frames: usize,
    pub db_bytes: u64,
    pub crop: [u32; 2],
    pub open_ms: f64,
    pub pipeline_new_ms: f64,
    pub fps: f64,
    /// The measured frame (see the module doc): thread CPU time per frame
    /// for the daemon style, the pipeline's wall-clock `frame` stage for
    /// the old one.
    pub frame_p50_ms: f64,
    pub frame_p99_ms: f64,
    /// Thread CPU time per frame, p50 / p99 (both styles).
    pub cpu_p50_ms: f64,
    pub cpu_p99_ms: f64,
    /// Thread CPU p99 of the frames that neither jumped nor interpolated a
    /// transition (where the tail of `cpu_p99_ms` comes from).
    pub cpu_p99_no_jump_ms: f64,
    /// Thread CPU p50 / max of the frames that jumped (where a transition
    /// starts or the selection cuts), and p50 / max of the frames that
    /// interpolated a running transition without jumping.
    pub cpu_jump_p50_ms: f64,
    pub cpu_jump_max_ms: f64,
    pub cpu_transition_p50_ms: f64,
    pub cpu_transition_max_ms: f64,
    /// `getrusage(RUSAGE_THREAD)` over the measured frames, per frame.
    pub user_ms_per_frame: f64,
    pub sys_ms_per_frame: f64,
    pub allocations_per_frame: Option<f64>,
    /// `madvise` calls of the read-ahead hints per measured frame.
    pub advice_calls_per_frame: f64,
    pub rss_bytes: Option<u64>,
    pub jumps: u64,
    /// Jumps into, out of or between out-of-repertoire fallback frames.
    pub jumps_fallback: u64,
    /// Frames whose decision was a fallback (distance above the limit).
    pub fallback_frames: u64,
    pub transitions: u64,
    pub stages: Vec<StageLatency>,
}

/// The whole benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    pub machine: Machine,
    pub frames_measured: usize,
    pub warmup: usize,
    pub threads: usize,
    pub rounds: usize,
    pub output: [u32; 2],
    /// Per (size, style), the median of the rounds of every figure.
    pub results: Vec<SizeResult>,
    /// Every round, in the order run.
    pub runs: Vec<SizeResult>,
}

/// What the numbers were measured on.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    pub nproc: usize,
    pub cpu_model: String,
}

impl Machine {
    /// This machine (`available_parallelism`, `/proc/cpuinfo` model name).
    pub fn here() -> Machine {
        let cpu_model = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Machine {
            nproc: std::thread::available_parallelism().map_or(1, |n| n.get()),
            cpu_model,
        }
    }
}

pub const OUT_W: u32 = 640;
pub const OUT_H: u32 = 480;
/// Distinct crop shades of the old-style databases; every frame gets one
/// (the pixels themselves do not matter to the cost, only their size).
const SHADES: u32 = 16;
/// Distinct crops of a daemon-style database (see the module doc).
pub const DISTINCT_CROPS: usize = 256;

pub fn parse_crop(s: &str) -> Option<[u32; 2]> {
    let (w, h) = s.split_once('x')?;
    let (w, h) = (w.parse().ok()?, h.parse().ok()?);
    ((8..=320).contains(&w) && (8..=400).contains(&h)).then_some([w, h])
}

/// A premultiplied garment-like crop: a trapezoid (narrow shoulders, wide
/// hem) of one shade with a soft edge.
fn crop_pixels(w: u32, h: u32, shade: u32) -> RgbaImage {
    let mut img = RgbaImage::new(w, h);
    let c = [
        60 + (shade * 37 % 150) as u8,
        30 + (shade * 53 % 120) as u8,
        90 + (shade * 71 % 140) as u8,
    ];
    for y in 0..h {
        let t = y as f32 / h as f32;
        let half = w as f32 * (0.3 + 0.2 * t);
        for x in 0..w {
            let d = half - (x as f32 + 0.5 - w as f32 / 2.0).abs();
            let a = (d / 2.0).clamp(0.0, 1.0);
            let a8 = (a * 255.0) as u8;
            let pm = |v: u8| ((v as u32 * a8 as u32 + 127) / 255) as u8;
            img.set_pixel(x, y, [pm(c[0]), pm(c[1]), pm(c[2]), a8]);
        }
    }
    img
}

fn stamp_of(n: usize, crop: [u32; 2], style: Style) -> String {
    match style {
        Style::Old => format!(
            "synthetic standard({n}, seed 7), crop {}x{}\n",
            crop[0], crop[1]
        ),
        Style::Daemon => format!(
            "synthetic standard({n}, seed 7), crop {}x{}, {DISTINCT_CROPS} distinct crops\n",
            crop[0], crop[1]
        ),
    }
}

/// Writes (or reuses) the synthetic database of `n` frames: every frame
/// with its own crop (`Style::Old`), or [`DISTINCT_CROPS`] crops shared by
/// all frames (`Style::Daemon`).
pub fn synthetic_db(
    dir: &Path,
    n: usize,
    crop: [u32; 2],
    style: Style,
) -> Result<PathBuf, EvalError> {
    let stem = match style {
        Style::Old => format!("synthetic-{n}"),
        Style::Daemon => format!("synthetic-{n}-{}x{}", crop[0], crop[1]),
    };
    let path = dir.join(format!("{stem}.garment"));
    let stamp_path = dir.join(format!("{stem}.txt"));
    let stamp = stamp_of(n, crop, style);
    if path.is_file() && std::fs::read_to_string(&stamp_path).is_ok_and(|s| s == stamp) {
        return Ok(path);
    }
    let k = Intrinsics::default();
    let ext = Extrinsics::default();
    let db = SyntheticDb::standard(n, 7);
    let meta = GarmentMeta {
        name: format!("synthetic-{n}"),
        display_name: format!("Synthetic {n}"),
        intrinsics: k,
        matte: Matte::Blue,
        created_unix_s: 0,
    };
    let mut w = GarmentWriter::create(&path, meta, WriteOptions::default(), n as u32)
        .map_err(EvalError::Synthetic)?;
    let shades = match style {
        Style::Old => SHADES,
        Style::Daemon => DISTINCT_CROPS as u32,
    };
    let crops: Vec<RgbaImage> = (0..shades.min(n as u32))
        .map(|s| crop_pixels(crop[0], crop[1], s))
        .collect();
    for i in 0..db.len() {
        let s = db.skeletons[i];
        let (uv, _) = project_joints(&s, &k, &ext);
        let centre = uv[Joint::ShoulderCenter.index()];
        let ox = (centre[0] - crop[0] as f32 / 2.0).clamp(0.0, (k.width - crop[0]) as f32) as i32;
        let oy = (centre[1] - 4.0).clamp(0.0, (k.height - crop[1]) as f32) as i32;
        let f = FrameMeta {
            clip: db.clip[i],
            index_in_clip: db.index_in_clip[i],
            skeleton: s,
            joints_2d: uv,
            origin: [ox, oy],
            source_frame: i as u32,
        };
        let r = if style == Style::Daemon && i >= crops.len() {
            w.push_sharing(&f, i % crops.len())
        } else {
            w.push(&f, crops[i % crops.len()].view())
        };
        r.map_err(EvalError::Synthetic)?;
    }
    w.finish().map_err(EvalError::Synthetic)?;
    std::fs::write(&stamp_path, stamp).map_err(|source| EvalError::Io {
        path: stamp_path,
        op: "write",
        source,
    })?;
    Ok(path)
}

fn bench_config(db: &Path, transfer: &str) -> Result<Config, EvalError> {
    let text = format!(
        "[garments]\nfiles = [{:?}]\n\n[camera]\nsource = \"neutral\"\n\n[display]\nkind = \"none\"\nmirror = true\n\n[logging]\nlevel = \"warn\"\n\n[transfer]\n{}\n",
        db.display().to_string(),
        transfer.replace(';', "\n")
    );
    Config::from_str(&text, Path::new("<bench>"))
        .map(|(c, _)| c)
        .map_err(|e| EvalError::Config(Box::new(e)))
}

/// This thread's user and system CPU time, seconds (`getrusage(RUSAGE_THREAD)`;
/// zeros if unavailable).
pub fn thread_user_sys_s() -> (f64, f64) {
    // SAFETY: an all-zero rusage is a valid value of this plain C struct.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is valid and writable for the duration of the call.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) };
    if rc != 0 {
        return (0.0, 0.0);
    }
    let s = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (s(ru.ru_utime), s(ru.ru_stime))
}

/// The `q` quantile of `v` (sorted in place; nearest rank).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable_by(f64::total_cmp);
    let i = ((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// Benchmarks one database in one style.
pub fn bench_one(
    path: &Path,
    warmup: usize,
    frames: usize,
    style: Style,
    transfer: &str,
) -> Result<SizeResult, EvalError> {
    let cfg = bench_config(path, transfer)?;
    let t = Instant::now();
    let db = GarmentDb::open(path, &OpenOptions::default()).map_err(|source| EvalError::Db {
        path: path.to_path_buf(),
        source,
    })?;
    let open_ms = t.elapsed().as_secs_f64() * 1000.0;
    let db_frames = db.len();
    let db_bytes = db.file_len();
    let crop = db.crop_size(0).unwrap_or([0, 0]);
    let t = Instant::now();
    let garments = vec![LoadedGarment {
        path: path.to_path_buf(),
        display_name: db.display_name().to_string(),
        db,
    }];
    let mut p = Pipeline::new(&cfg, garments, 0.0).map_err(|e| EvalError::Pipeline(e.into()))?;
    let pipeline_new_ms = t.elapsed().as_secs_f64() * 1000.0;
    let level = cfg.kiosk.simd_level();
    let layout = crate::imaging::pixfmt::FrameLayout::xrgb8888(OUT_W, OUT_H);
    let conv = crate::imaging::convert::Converter::new(
        OUT_W,
        OUT_H,
        &layout,
        &crate::kiosk::output::convert_params(&cfg),
        level,
    )
    .map_err(|e| EvalError::Pipeline(anyhow::Error::new(e).context("display converter")))?;
    let mut fb = vec![0u8; (OUT_W * OUT_H * 4) as usize];
    // The shopper: gestures the database never saw (other seed), a slightly
    // larger body, then another gesture.
    let mut rng = Rng(99);
    let (g1, g2) = (Gesture::random(&mut rng), Gesture::random(&mut rng));
    let total = warmup + frames;
    let mut skels = track(&g1, 1.3, 3.0, total / 2, 1.06);
    skels.extend(track(&g2, 0.8, 7.0, total - total / 2, 1.06));
    // The camera's frame (the daemon's loop holds one and the mailbox swaps
    // a fresh one into it every frame).
    let colour = RgbaImage::filled(OUT_W, OUT_H, [120, 110, 100, 255]);
    let mut camera = colour.clone();
    let dt = 1000.0 / 30.0;
    let mut sf = SkeletonFrame::default();
    let mut allocs0 = None;
    let mut cpu = Vec::with_capacity(frames);
    let mut cpu_no_jump = Vec::with_capacity(frames);
    let mut cpu_jump = Vec::with_capacity(frames);
    let mut cpu_trans = Vec::with_capacity(frames);
    let (mut jumps_fallback, mut fallback_frames) = (0u64, 0u64);
    let mut last: Option<crate::transfer::Decision> = None;
    let mut t0 = Instant::now();
    let mut ru0 = (0.0, 0.0);
    let mut advice0 = 0;
    for (i, s) in skels.iter().enumerate() {
        if i == warmup {
            p.reset_stats(i as f64 * dt);
            allocs0 = crate::util::alloc_count::allocations();
            advice0 = p.advice_calls();
            ru0 = thread_user_sys_s();
            t0 = Instant::now();
        }
        let c0 = crate::util::clock::thread_cpu_s();
        let mut s = *s;
        s.t_ms = i as f64 * dt;
        sf.t_ms = s.t_ms;
        sf.seq = i as u64;
        sf.count = 0;
        sf.push(Body { id: 1, skeleton: s });
        let rep = match style {
            Style::Old => p.step(&colour, &sf, i as f64 * dt, true),
            Style::Daemon => {
                let rep = p.step_swap(&mut camera, &sf, i as f64 * dt, true);
                p.overlay();
                let t_show = Instant::now();
                if let Err(e) = p.screen().convert(&conv, &mut fb) {
                    return Err(EvalError::Pipeline(
                        anyhow::Error::new(e).context("display"),
                    ));
                }
                p.record_display(t_show.elapsed().as_secs_f64() * 1000.0);
                rep
            }
        };
        if i >= warmup {
            let c = (crate::util::clock::thread_cpu_s() - c0) * 1000.0;
            cpu.push(c);
            let jumped = rep.decision.is_some_and(|d| d.new_run && last.is_some());
            if jumped {
                cpu_jump.push(c);
            } else if rep.transition {
                cpu_trans.push(c);
            } else {
                cpu_no_jump.push(c);
            }
            if let Some(d) = rep.decision {
                fallback_frames += u64::from(d.fallback);
                if d.new_run && last.is_some_and(|l| l.fallback || d.fallback) {
                    jumps_fallback += 1;
                }
            }
        }
        if rep.decision.is_some() {
            last = rep.decision;
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    let ru1 = thread_user_sys_s();
    std::hint::black_box(&fb);
    let allocs = match (allocs0, crate::util::alloc_count::allocations()) {
        (Some(a), Some(b)) => Some((b - a) as f64 / frames as f64),
        _ => None,
    };
    let stages: Vec<StageLatency> = Stage::ALL
        .iter()
        .filter(|s| p.stats().stage(**s).count() > 0)
        .map(|&s| {
            let h = p.stats().stage(s);
            StageLatency {
                stage: s.name(),
                p50_ms: h.quantile_ms(0.5),
                p99_ms: h.quantile_ms(0.99),
                mean_ms: h.mean_ms(),
            }
        })
        .collect();
    let cpu_p50_ms = quantile(&mut cpu, 0.5);
    let cpu_p99_ms = quantile(&mut cpu, 0.99);
    let cpu_p99_no_jump_ms = quantile(&mut cpu_no_jump, 0.99);
    let cpu_jump_p50_ms = quantile(&mut cpu_jump, 0.5);
    let cpu_jump_max_ms = quantile(&mut cpu_jump, 1.0);
    let cpu_transition_p50_ms = quantile(&mut cpu_trans, 0.5);
    let cpu_transition_max_ms = quantile(&mut cpu_trans, 1.0);
    let (frame_p50_ms, frame_p99_ms) = match style {
        Style::Daemon => (cpu_p50_ms, cpu_p99_ms),
        Style::Old => stages
            .iter()
            .find(|s| s.stage == Stage::Frame.name())
            .map_or((0.0, 0.0), |s| (s.p50_ms, s.p99_ms)),
    };
    let per = |a: f64, b: f64| (b - a) * 1000.0 / frames as f64;
    Ok(SizeResult {
        style,
        db_frames,
        db_bytes,
        crop,
        open_ms,
        pipeline_new_ms,
        fps: frames as f64 / secs,
        frame_p50_ms,
        frame_p99_ms,
        cpu_p50_ms,
        cpu_p99_ms,
        cpu_p99_no_jump_ms,
        cpu_jump_p50_ms,
        cpu_jump_max_ms,
        cpu_transition_p50_ms,
        cpu_transition_max_ms,
        user_ms_per_frame: per(ru0.0, ru1.0),
        sys_ms_per_frame: per(ru0.1, ru1.1),
        allocations_per_frame: allocs,
        advice_calls_per_frame: (p.advice_calls() - advice0) as f64 / frames as f64,
        rss_bytes: crate::util::alloc_count::rss_bytes(),
        jumps: p.stats().jumps,
        jumps_fallback,
        fallback_frames,
        transitions: p.stats().transitions,
        stages,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_unstable_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The median of every figure over the rounds of one (size, style).
pub fn median_result(runs: &[&SizeResult]) -> SizeResult {
    let m = |f: &dyn Fn(&SizeResult) -> f64| median(runs.iter().map(|r| f(r)).collect());
    let mut out = runs[0].clone();
    out.open_ms = m(&|r| r.open_ms);
    out.pipeline_new_ms = m(&|r| r.pipeline_new_ms);
    out.fps = m(&|r| r.fps);
    out.frame_p50_ms = m(&|r| r.frame_p50_ms);
    out.frame_p99_ms = m(&|r| r.frame_p99_ms);
    out.cpu_p50_ms = m(&|r| r.cpu_p50_ms);
    out.cpu_p99_ms = m(&|r| r.cpu_p99_ms);
    out.cpu_p99_no_jump_ms = m(&|r| r.cpu_p99_no_jump_ms);
    out.cpu_jump_p50_ms = m(&|r| r.cpu_jump_p50_ms);
    out.cpu_jump_max_ms = m(&|r| r.cpu_jump_max_ms);
    out.cpu_transition_p50_ms = m(&|r| r.cpu_transition_p50_ms);
    out.cpu_transition_max_ms = m(&|r| r.cpu_transition_max_ms);
    out.transitions = median(runs.iter().map(|r| r.transitions as f64).collect()) as u64;
    out.user_ms_per_frame = m(&|r| r.user_ms_per_frame);
    out.sys_ms_per_frame = m(&|r| r.sys_ms_per_frame);
    out.advice_calls_per_frame = m(&|r| r.advice_calls_per_frame);
    for (k, st) in out.stages.iter_mut().enumerate() {
        let f = |r: &SizeResult, q: fn(&StageLatency) -> f64| r.stages.get(k).map_or(0.0, q);
        st.p50_ms = median(runs.iter().map(|r| f(r, |s| s.p50_ms)).collect());
        st.p99_ms = median(runs.iter().map(|r| f(r, |s| s.p99_ms)).collect());
        st.mean_ms = median(runs.iter().map(|r| f(r, |s| s.mean_ms)).collect());
    }
    out
}

/// The table of a report.
pub fn table(r: &BenchReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    s.push_str(
        "| style | DB frames | crop | file MB | open ms | new ms | fps | frame p50/p99 ms | CPU p50/p99 ms | CPU p99 w/o jumps | CPU jump frames p50/max | CPU transition frames p50/max | user/sys ms/frame | allocs/frame | madvise/frame | jumps (fallback) | transitions | RSS MB |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for x in &r.results {
        let _ = writeln!(
            s,
            "| {} | {} | {}x{} | {:.0} | {:.2} | {:.1} | {:.0} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {} | {:.3} | {} ({}) | {} | {} |",
            x.style.name(),
            x.db_frames,
            x.crop[0],
            x.crop[1],
            x.db_bytes as f64 / 1e6,
            x.open_ms,
            x.pipeline_new_ms,
            x.fps,
            x.frame_p50_ms,
            x.frame_p99_ms,
            x.cpu_p50_ms,
            x.cpu_p99_ms,
            x.cpu_p99_no_jump_ms,
            x.cpu_jump_p50_ms,
            x.cpu_jump_max_ms,
            x.cpu_transition_p50_ms,
            x.cpu_transition_max_ms,
            x.user_ms_per_frame,
            x.sys_ms_per_frame,
            x.allocations_per_frame
                .map_or("n/a".into(), |a| format!("{a:.2}")),
            x.advice_calls_per_frame,
            x.jumps,
            x.jumps_fallback,
            x.transitions,
            x.rss_bytes
                .map_or("n/a".into(), |b| format!("{:.0}", b as f64 / 1e6)),
        );
    }
    s.push_str(
        "\nStages, p50 / p99 ms (wall clock, the pipeline's histograms):\n\n| style | DB frames |",
    );
    let names: Vec<&str> = Stage::ALL.iter().map(|s| s.name()).collect();
    for n in &names {
        let _ = write!(s, " {n} |");
    }
    s.push_str("\n|---|---|");
    for _ in &names {
        s.push_str("---|");
    }
    s.push('\n');
    for x in &r.results {
        let _ = write!(s, "| {} | {} |", x.style.name(), x.db_frames);
        for n in &names {
            match x.stages.iter().find(|st| st.stage == *n) {
                Some(st) => {
                    let _ = write!(s, " {:.3} / {:.3} |", st.p50_ms, st.p99_ms);
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_parsing_and_pixels() {
        assert_eq!(parse_crop("64x80"), Some([64, 80]));
        assert_eq!(parse_crop("4x80"), None);
        assert_eq!(parse_crop("64"), None);
        let c = crop_pixels(32, 40, 3);
        // Opaque in the middle, transparent in the top corners, premultiplied.
        assert_eq!(c.pixel(16, 20)[3], 255);
        assert_eq!(c.pixel(0, 0)[3], 0);
        assert!(c.data.chunks_exact(4).all(|p| p[0] <= p[3] && p[2] <= p[3]));
    }
}
