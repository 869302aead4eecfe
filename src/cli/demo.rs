//! `fitmirror demo`: arguments and entry point. The material (garments,
//! shopper recording, configuration) comes from [`crate::eval::demo`]; the
//! recording goes through exactly the daemon's pipeline and outputs, with
//! one scripted "next garment" press, and the demo writes the frames, a
//! contact sheet, an animated preview and prints a summary.

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::config::Config;
use crate::config::DisplayKind;
use crate::eval::demo::{DEMO_FRAMES, ensure_data, load_config};
use crate::hw::display_file::FileDisplay;
use crate::hw::replay::{ReplayColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions};
use crate::imaging::pixfmt::FrameLayout;
use crate::imaging::simd::SimdLevel;
use crate::kiosk::offline::{self, Scripted};
use crate::kiosk::output::Output;
use crate::kiosk::pipeline::{Pipeline, open_garments};

/// Arguments of `fitmirror demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Output folder: frames/, screen.fb, contact-sheet.png, preview.gif.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Configuration (default: config/demo.toml, or a built-in copy of it).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Render the studio data again even when cached.
    #[arg(long)]
    pub regenerate: bool,
    /// Frames of the shopper recording.
    #[arg(long, default_value_t = DEMO_FRAMES)]
    pub frames: usize,
    /// Frames of each garment capture (default: 2400 for the dress, 2750
    /// for the T-shirt). Fewer render faster, but the garments then hold
    /// only the start of the fitting session (a quick check, not a demo).
    #[arg(long)]
    pub capture_frames: Option<usize>,
}

/// Runs the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let mut cfg = load_config(args.config.as_deref())?;
    let garments_dir = cfg.garments.dir.clone();
    let cache = garments_dir
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let shopper = ensure_data(
        &garments_dir,
        &cache,
        args.regenerate,
        args.frames,
        args.capture_frames,
    )?;
    cfg.garment_files = cfg.garments.in_order()?;
    let prepared_s = t0.elapsed().as_secs_f64();

    let frames_dir = args.out.join("frames");
    if frames_dir.is_dir() {
        for e in std::fs::read_dir(&frames_dir)?.flatten() {
            if e.path().extension().is_some_and(|x| x == "png") {
                std::fs::remove_file(e.path())?;
            }
        }
    }
    cfg.display.kind = DisplayKind::Png;
    cfg.display.path = frames_dir.clone();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let level = SimdLevel::detect();
    let mut outputs = vec![Output::open(&cfg, w, h, level)?];
    let fb = FileDisplay::create(&args.out.join("screen.fb"), FrameLayout::xrgb8888(w, h))?;
    outputs.push(Output::with_display(Box::new(fb), &cfg, w, h, level)?);

    let garments = open_garments(&cfg);
    anyhow::ensure!(
        !garments.is_empty(),
        "no demo garment could be opened from {}",
        garments_dir.display()
    );
    let names: Vec<String> = garments.iter().map(|g| g.display_name.clone()).collect();
    let mut pipeline = Pipeline::new(&cfg, garments, 0.0)?;
    let mut colour = ReplayColour::open(
        &shopper.join("frames"),
        ReplayOptions {
            paced: false,
            ..ReplayOptions::default()
        },
    )?;
    let mut skel = ReplaySkeleton::open(
        &shopper.join("skeleton.csv"),
        TrackReplayOptions {
            paced: false,
            ..TrackReplayOptions::default()
        },
    )?;
    let switch_at = (args.frames as u64 * 3) / 5;
    let summary = offline::run(
        &cfg,
        &mut pipeline,
        &mut colour,
        &mut skel,
        &mut outputs,
        None,
        &[(switch_at, Scripted::NextGarment)],
        None,
    )?;
    drop(outputs);
    let replay = write_replay_config(&cfg, &args.out, &shopper)?;
    let sheet = args.out.join("contact-sheet.png");
    let gif = args.out.join("preview.gif");
    preview::write_sheet_and_gif(&frames_dir, &sheet, &gif)?;
    crate::outln!(
        "fitmirror demo: garments {}; garment switched at frame {switch_at}",
        names.join(", ")
    );
    crate::outln!("{}", summary.describe());
    crate::outln!(
        "data ready in {prepared_s:.1} s; output in {} (frames/, screen.fb, {}, {})",
        args.out.display(),
        sheet.file_name().unwrap_or_default().to_string_lossy(),
        gif.file_name().unwrap_or_default().to_string_lossy()
    );
    crate::outln!("replay it from any folder with:\n  {replay}");
    Ok(())
}

/// `p` made absolute: the real path when it exists, else joined to the
/// working folder.
fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::fs::canonicalize(p)
        .or_else(|_| std::path::absolute(p))
        .with_context(|| format!("{}: cannot make absolute", p.display()))
}

/// `p` as one shell word.
fn shell_word(p: &Path) -> String {
    let s = p.to_string_lossy();
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+,:=@".contains(c))
    {
        s.into_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Writes `out/replay.toml` (the configuration `cfg` came from, with every
/// path key set to its resolved value made absolute, so that the file means
/// the same from any folder) and returns a `fitmirror replay` command, all
/// paths absolute, that replays the demo's shopper through it into
/// `out/replay/`.
fn write_replay_config(cfg: &Config, out: &Path, shopper: &Path) -> anyhow::Result<String> {
    let mut table: toml::Table =
        toml::from_str(&cfg.text).context("the demo configuration is not a TOML table")?;
    let mut raw = cfg.clone();
    let mut files = Vec::new();
    let mut problem = None;
    raw.for_each_path(|key, p| {
        let (section, name) = key.split_once('.').unwrap_or(("", key));
        let in_file = table
            .get(section)
            .and_then(toml::Value::as_table)
            .is_some_and(|t| t.contains_key(name));
        // An absolute default means the same from anywhere: left out.
        if p.as_os_str().is_empty() || problem.is_some() || (!in_file && p.is_absolute()) {
            return;
        }
        let abs = match absolute(p) {
            Ok(a) => a.to_string_lossy().into_owned(),
            Err(e) => {
                problem = Some(e);
                return;
            }
        };
        if key == "garments.files" {
            files.push(toml::Value::String(abs));
            return;
        }
        if let Some(t) = table
            .entry(section)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
        {
            t.insert(name.to_string(), toml::Value::String(abs));
        }
    });
    if let Some(e) = problem {
        return Err(e);
    }
    if !files.is_empty()
        && let Some(g) = table
            .get_mut("garments")
            .and_then(toml::Value::as_table_mut)
    {
        g.insert("files".into(), toml::Value::Array(files));
    }
    let path = out.join("replay.toml");
    let out_abs = absolute(out)?;
    let command = format!(
        "fitmirror replay --config {} --skeleton {} --video {} --out {}",
        shell_word(&out_abs.join("replay.toml")),
        shell_word(&absolute(&shopper.join("skeleton.csv"))?),
        shell_word(&absolute(shopper)?),
        shell_word(&out_abs.join("replay")),
    );
    let text = format!(
        "# The configuration `fitmirror demo` ran with, every path absolute.\n\
         # Replay the demo's shopper through it (from any folder):\n\
         #   {command}\n\n{}",
        toml::to_string(&table).context("writing replay.toml")?
    );
    std::fs::write(&path, text).with_context(|| format!("{}: cannot write", path.display()))?;
    Ok(command)
}

mod preview {
    //! Contact sheet and animated preview of a folder of output frames.

    use std::path::Path;

    use anyhow::Context as _;
    use image::imageops::FilterType;
    use image::{Delay, Frame, RgbaImage};

    pub fn write_sheet_and_gif(frames_dir: &Path, sheet: &Path, gif: &Path) -> anyhow::Result<()> {
        let mut files: Vec<_> = std::fs::read_dir(frames_dir)
            .with_context(|| frames_dir.display().to_string())?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        files.sort();
        anyhow::ensure!(
            !files.is_empty(),
            "{}: no frames were written",
            frames_dir.display()
        );
        // Contact sheet: 12 evenly spaced frames, 4 per row, 320 px wide tiles.
        let picks: Vec<_> = (0..12)
            .map(|i| &files[i * (files.len() - 1) / 11])
            .collect();
        let (tw, th) = (320u32, 240u32);
        let mut sheet_img = RgbaImage::from_pixel(
            tw * 4 + 5 * 4,
            th * 3 + 4 * 4,
            image::Rgba([24, 24, 24, 255]),
        );
        for (i, f) in picks.iter().enumerate() {
            let img = image::open(f)
                .with_context(|| f.display().to_string())?
                .to_rgba8();
            let t = image::imageops::resize(&img, tw, th, FilterType::Triangle);
            let (x, y) = (4 + (i as u32 % 4) * (tw + 4), 4 + (i as u32 / 4) * (th + 4));
            image::imageops::overlay(&mut sheet_img, &t, x as i64, y as i64);
        }
        sheet_img
            .save(sheet)
            .with_context(|| sheet.display().to_string())?;
        // Animated preview: every second frame at 240 px wide, 15 frames/s.
        let file = std::fs::File::create(gif).with_context(|| gif.display().to_string())?;
        let mut enc =
            image::codecs::gif::GifEncoder::new_with_speed(std::io::BufWriter::new(file), 20);
        enc.set_repeat(image::codecs::gif::Repeat::Infinite)?;
        for f in files.iter().step_by(2) {
            let img = image::open(f)
                .with_context(|| f.display().to_string())?
                .to_rgba8();
            let small = image::imageops::resize(&img, 240, 180, FilterType::Triangle);
            enc.encode_frame(Frame::from_parts(
                small,
                0,
                0,
                Delay::from_numer_denom_ms(1000, 15),
            ))?;
        }
        Ok(())
    }
}
