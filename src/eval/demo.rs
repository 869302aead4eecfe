//! The demo's material (`fitmirror demo`, `eval real`): the mirror on a bare
//! machine, no hardware, no data files.
//!
//! First run: the studio renders a blue-screen capture of a clothing model
//! in a flared dress and in a T-shirt, `db build` keys them into garment
//! databases, and the studio records a different shopper (other body, other
//! motions) in front of a room. Later runs reuse that cache. Then the
//! recording goes through exactly the daemon's pipeline
//! ([`crate::kiosk::pipeline::Pipeline`]) and outputs
//! ([`crate::kiosk::output::Output`]: png and file displays), with one
//! scripted "next garment" press, and the
//! demo writes the frames, a contact sheet, an animated preview and prints a
//! summary. It also writes `replay.toml` into its output folder: its
//! configuration with every path absolute, so the `fitmirror replay`
//! command it prints works from any folder.
//!
//! The demo creates only the folders it fills: the cache (`demo-cache/`
//! unless the configuration says otherwise) and the output folder.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::config::Config;
use crate::garment::build::{BuildInputs, BuildParams, build};
use crate::studio::capture::{CaptureSpec, ShopperSpec, render_capture, render_shopper};
use crate::studio::garments::GarmentKind;
use crate::studio::motion::{MotionSpec, Procedural};

/// The configuration the demo uses when `config/demo.toml` is not found
/// (a binary run outside the source tree): the same file, built in.
const EMBEDDED_DEMO_TOML: &str = include_str!("../../config/demo.toml");

/// The demo's garments: (file stem, studio garment, display name, capture
/// frames). The dress takes the first 80 s of the fitting session (every
/// motion the demo's shopper performs is in it), the T-shirt all of it
/// (its first 25 s hold only the arm motions, and a garment without turned
/// frames cannot face a turned shopper).
const GARMENTS: [(&str, GarmentKind, &str, usize); 2] = [
    ("dress", GarmentKind::Dress, "Flared summer dress", 2400),
    ("tshirt", GarmentKind::Tshirt, "Polka-dot T-shirt", 2750),
];

/// What the cached studio data was rendered from: a cache whose stamp
/// (`studio-output.txt` beside the garments folder) differs is rendered
/// again.
fn cache_stamp(frames: usize, capture_frames: Option<usize>) -> String {
    format!(
        "studio output v{}; keying revision {}; garments {:?}; shopper frames {frames}\n",
        crate::studio::OUTPUT_VERSION,
        crate::garment::key::KEY_REVISION,
        GARMENTS.map(|g| (g.0, capture_frames.unwrap_or(g.3)))
    )
}

/// The demo's configuration: `config`, or config/demo.toml, or the
/// built-in copy of it.
pub fn load_config(config: Option<&Path>) -> anyhow::Result<Config> {
    let (cfg, _warnings) = match config {
        Some(p) => Config::load(p),
        None if Path::new("config/demo.toml").is_file() => {
            Config::load(Path::new("config/demo.toml"))
        }
        None => Config::from_str(EMBEDDED_DEMO_TOML, Path::new("config/demo.toml")).map(
            |(mut cfg, w)| {
                // The file's paths climb out of config/ (`../demo-cache`).
                // Without a config/ folder here, `config/..` means this
                // folder: creating `config/../demo-cache` would leave an
                // empty config/ behind.
                cfg.for_each_path(|_, p| {
                    if let Ok(rest) = p.strip_prefix("config/..") {
                        *p = rest.to_path_buf();
                    }
                });
                (cfg, w)
            },
        ),
    }
    .map_err(crate::util::UsageError::of)?;
    Ok(cfg)
}

fn progress_line(what: &str) -> impl Fn(usize, usize) + Sync + '_ {
    move |done, total| {
        if done == total || done % 100 == 0 {
            eprintln!("  {what}: {done}/{total}");
        }
    }
}

/// The demo's default length of the shopper recording, frames.
pub const DEMO_FRAMES: usize = 300;

/// Makes sure the demo garments and the shopper recording exist under
/// `cache` (the parent of the configured garments folder).
pub fn ensure_data(
    garments_dir: &Path,
    cache: &Path,
    regenerate: bool,
    frames: usize,
    capture_frames: Option<usize>,
) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(garments_dir)
        .with_context(|| format!("{}: cannot create", garments_dir.display()))?;
    let stamp_path = cache.join("studio-output.txt");
    let stamp = cache_stamp(frames, capture_frames);
    let regenerate = regenerate || !std::fs::read_to_string(&stamp_path).is_ok_and(|s| s == stamp);
    for (stem, kind, display, n) in GARMENTS {
        let out = garments_dir.join(format!("{stem}.garment"));
        if out.is_file() && !regenerate {
            continue;
        }
        let cap = cache.join(format!("capture-{stem}"));
        eprintln!(
            "demo: rendering the {stem} capture (first run only) into {}",
            cap.display()
        );
        let mut spec = CaptureSpec::new(
            kind,
            vec![MotionSpec::procedural(Procedural::FittingSession)],
        );
        spec.frames = Some(capture_frames.unwrap_or(n));
        spec.seed = 7;
        render_capture(&spec, &cap, &progress_line("capture"))?;
        eprintln!("demo: keying the capture into {}", out.display());
        let inputs = BuildInputs {
            frames_dir: cap.join("frames"),
            skeleton: cap.join("skeleton.csv"),
            masks_dir: None,
            out: out.clone(),
            name: stem.to_string(),
            display_name: display.to_string(),
            intrinsics: Some(crate::studio::capture::camera(spec.width, spec.height)),
            created_unix_s: 0,
        };
        build(&inputs, &BuildParams::default(), false)?;
    }
    let shopper = cache.join("shopper");
    if !shopper.join("skeleton.csv").is_file() || regenerate {
        eprintln!(
            "demo: recording the demo shopper (first run only) into {}",
            shopper.display()
        );
        let motions = [
            "idle",
            "turn-fast",
            "wave",
            "spin-slow",
            "arms-raise:speed=1.3",
            "twist",
            "turn-slow",
        ]
        .iter()
        .map(|m| MotionSpec::parse(m).map_err(anyhow::Error::msg))
        .collect::<anyhow::Result<Vec<_>>>()?;
        let mut spec = ShopperSpec::new(motions);
        spec.frames = Some(frames);
        spec.seed = 11;
        spec.with_garment = Some(GarmentKind::Dress);
        render_shopper(&spec, &shopper, &progress_line("shopper"))?;
    }
    std::fs::write(&stamp_path, stamp)
        .with_context(|| format!("{}: cannot write", stamp_path.display()))?;
    Ok(shopper)
}

/// The demo's configuration (`config`, or config/demo.toml, or the
/// built-in copy) with its garments rendered and keyed (first call only,
/// cached like the demo's) and `garment_files` resolved: what `eval real`
/// dresses real recordings with.
pub fn demo_garments(config: Option<&Path>) -> anyhow::Result<Config> {
    let mut cfg = load_config(config)?;
    let garments_dir = cfg.garments.dir.clone();
    let cache = garments_dir
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    ensure_data(&garments_dir, &cache, false, DEMO_FRAMES, None)?;
    cfg.garment_files = cfg.garments.in_order()?;
    Ok(cfg)
}
