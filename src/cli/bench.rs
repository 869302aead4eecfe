//! `fitmirror bench`: whole-pipeline throughput and stage latencies on
//! synthetic databases ([`crate::eval::bench`]).

use std::path::PathBuf;
use std::time::Instant;

use crate::eval::EvalError;
use crate::eval::bench::{
    BenchReport, Machine, OUT_H, OUT_W, SizeResult, Style, bench_one, median_result, parse_crop,
    synthetic_db, table,
};

/// Arguments of `fitmirror bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Folder for the synthetic databases (cached between runs).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Database sizes in frames.
    #[arg(long, value_delimiter = ',', default_value = "5000,20000,100000")]
    pub sizes: Vec<usize>,
    /// Garment crop size WxH of the daemon-style databases.
    #[arg(long, allow_hyphen_values = true, default_value = "144x172")]
    pub crop: String,
    /// Garment crop size WxH of the old-style databases.
    #[arg(long, allow_hyphen_values = true, default_value = "64x80")]
    pub old_crop: String,
    /// Which measurements: "both" (old and daemon, interleaved), "daemon", "old".
    #[arg(long, default_value = "both")]
    pub styles: String,
    /// Rounds of every (size, style) run, interleaved; medians are reported.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Frames measured per database (after the warm-up).
    #[arg(long, default_value_t = 900)]
    pub frames: usize,
    /// Warm-up frames (engagement, look-ahead, page cache) before measuring.
    #[arg(long, default_value_t = 150)]
    pub warmup: usize,
    /// Extra keys of the configuration's `[transfer]` table, TOML, for
    /// experiments (e.g. "continuation_max_ratio = 1000.0").
    #[arg(long, default_value = "")]
    pub transfer: String,
}

/// Entry point of `fitmirror bench`.
pub fn run(a: &BenchArgs) -> anyhow::Result<()> {
    let crop_of = |flag: &str, v: &str| {
        parse_crop(v).ok_or_else(|| {
            crate::util::UsageError::new(format!("--{flag} {v}: expected WxH within 8x8..=320x400"))
        })
    };
    let crop = crop_of("crop", &a.crop)?;
    let old_crop = crop_of("old-crop", &a.old_crop)?;
    let styles: &[Style] = match a.styles.as_str() {
        "both" => &[Style::Old, Style::Daemon],
        "daemon" => &[Style::Daemon],
        "old" => &[Style::Old],
        other => {
            return Err(crate::util::UsageError::new(format!(
                "--styles {other}: expected both, daemon or old"
            ))
            .into());
        }
    };
    if a.sizes.is_empty() || a.sizes.iter().any(|&n| !(100..=1_000_000).contains(&n)) {
        return Err(crate::util::UsageError::new("--sizes: each must be 100..=1000000").into());
    }
    if a.frames == 0 || a.rounds == 0 {
        return Err(
            crate::util::UsageError::new("--frames and --rounds must be at least 1").into(),
        );
    }
    // One thread for everything the pipeline might hand to rayon.
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global();
    std::fs::create_dir_all(&a.out).map_err(|source| EvalError::Io {
        path: a.out.clone(),
        op: "create folder",
        source,
    })?;
    let out = a.out.canonicalize()?;
    let mut paths = Vec::new();
    for &n in &a.sizes {
        for &style in styles {
            let t = Instant::now();
            let c = if style == Style::Old { old_crop } else { crop };
            let path = synthetic_db(&out, n, c, style)?;
            eprintln!(
                "bench: {} database of {n} frames ready ({:.1} s)",
                style.name(),
                t.elapsed().as_secs_f64()
            );
            paths.push((n, style, path));
        }
    }
    let mut runs = Vec::new();
    for round in 0..a.rounds {
        for (n, style, path) in &paths {
            let r = bench_one(path, a.warmup, a.frames, *style, &a.transfer)?;
            eprintln!(
                "bench: round {} {n} frames {}: frame p50 {:.3} ms, p99 {:.3} ms",
                round + 1,
                style.name(),
                r.frame_p50_ms,
                r.frame_p99_ms
            );
            runs.push(r);
        }
    }
    let results = paths
        .iter()
        .map(|(n, style, _)| {
            let mine: Vec<&SizeResult> = runs
                .iter()
                .filter(|r| r.db_frames == *n && r.style == *style)
                .collect();
            median_result(&mine)
        })
        .collect();
    let report = BenchReport {
        machine: Machine::here(),
        frames_measured: a.frames,
        warmup: a.warmup,
        threads: 1,
        rounds: a.rounds,
        output: [OUT_W, OUT_H],
        results,
        runs,
    };
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        crate::out!("{}", table(&report));
        crate::outln!(
            "\n{} ({} CPUs), one thread, {}x{} output (XRGB8888 mirrored for the daemon style), {} frames after {} warm-up, medians of {} interleaved rounds; crops {}x{} (daemon), {}x{} (old).",
            report.machine.cpu_model,
            report.machine.nproc,
            OUT_W,
            OUT_H,
            a.frames,
            a.warmup,
            a.rounds,
            crop[0],
            crop[1],
            old_crop[0],
            old_crop[1]
        );
    }
    Ok(())
}
