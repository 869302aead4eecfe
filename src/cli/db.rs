//! `fitmirror db build|inspect|verify|catalogue|sync`: the garment database
//! tools.
//!
//! Wrong requests (missing or conflicting options, a malformed
//! `capture.toml`, invalid names) are [`UsageError`]s (exit 1); bad capture
//! data and damaged databases are runtime failures (exit 2).

use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::garment::build::{BuildInputs, BuildParams, build};
use crate::garment::catalogue::MANIFEST;
use crate::garment::key::KeyColour;
use crate::garment::sheet::{SheetLayout, contact_sheet};
use crate::garment::sync::{Change, SyncError, SyncOptions, make_manifest, sync};
use crate::garment::{GarmentDb, OpenOptions};
use crate::skeleton::Intrinsics;
use crate::util::UsageError;

/// Arguments of `fitmirror db`.
#[derive(Debug, clap::Args)]
pub struct DbArgs {
    #[command(subcommand)]
    pub command: DbCommand,
}

/// The `db` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum DbCommand {
    /// Build a `.garment` file from a capture folder (frames, skeleton track,
    /// capture.toml; see docs/capture-layout.md).
    Build(BuildArgs),
    /// Print a database's summary; optionally draw a contact sheet.
    Inspect(InspectArgs),
    /// Check every checksum of one or more databases (exit 0 when all are good).
    Verify(VerifyArgs),
    /// Write or update DIR/catalogue.toml from the garments in DIR (digests
    /// filled in; see docs/garment-catalogue.md).
    Catalogue(CatalogueArgs),
    /// Install the catalogue in SRC into the garments folder DEST: checked,
    /// copied by rename, pruned (see docs/garment-catalogue.md).
    Sync(SyncArgs),
}

/// Arguments of `fitmirror db build`.
#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// Capture folder holding frames/, skeleton.csv, capture.toml and
    /// optionally masks/.
    #[arg(long, conflicts_with_all = ["frames", "skeleton"])]
    pub capture: Option<PathBuf>,
    /// Folder of frame images (PNG or JPEG, taken in name order).
    #[arg(long, requires = "skeleton")]
    pub frames: Option<PathBuf>,
    /// Skeleton track, one row per frame, with clip ids.
    #[arg(long, requires = "frames")]
    pub skeleton: Option<PathBuf>,
    /// Output `.garment` file.
    #[arg(long)]
    pub out: PathBuf,
    /// Backdrop colour (default: capture.toml's, else auto).
    #[arg(long, value_enum)]
    pub key: Option<KeyColour>,
    /// Short garment name, [a-z0-9._-] (default: capture.toml's, else the
    /// output file's stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Name shown to shoppers (default: capture.toml's, else the name).
    #[arg(long)]
    pub display_name: Option<String>,
    /// Capture camera focal length x, pixels.
    #[arg(long)]
    pub fx: Option<f32>,
    /// Capture camera focal length y, pixels.
    #[arg(long)]
    pub fy: Option<f32>,
    /// Capture camera principal point x, pixels.
    #[arg(long)]
    pub cx: Option<f32>,
    /// Capture camera principal point y, pixels.
    #[arg(long)]
    pub cy: Option<f32>,
    /// Per-frame masks (8-bit grey, 255 = garment) used instead of keying.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Leave bad frames out and report them instead of failing; a clip is
    /// split at each frame left out.
    #[arg(long)]
    pub skip_bad: bool,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    pub jobs: Option<u32>,
    /// Dimensions of the PCA payload (0 = none).
    #[arg(long, default_value_t = 16)]
    pub pca_dims: u32,
}

/// Arguments of `fitmirror db inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    pub file: PathBuf,
    /// Write a contact sheet of evenly spaced frames with their skeletons.
    #[arg(long)]
    pub sheet: Option<PathBuf>,
    /// Frames on the sheet.
    #[arg(long, default_value_t = 16)]
    pub sheet_frames: u32,
    /// Width of one sheet cell, pixels.
    #[arg(long, default_value_t = 240)]
    pub sheet_cell_width: u32,
}

/// Arguments of `fitmirror db verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// Arguments of `fitmirror db catalogue`.
#[derive(Debug, clap::Args)]
pub struct CatalogueArgs {
    /// Folder of `.garment` files; its catalogue.toml is created or updated.
    pub dir: PathBuf,
    /// Print the manifest instead of writing it.
    #[arg(long)]
    pub stdout: bool,
}

/// Arguments of `fitmirror db sync`.
#[derive(Debug, clap::Args)]
pub struct SyncArgs {
    /// Folder holding catalogue.toml and the garments it lists.
    pub src: PathBuf,
    /// The kiosk's garments folder.
    pub dest: PathBuf,
    /// Check everything and print what would change; change nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Also remove `.garment` files no sync installed (placed by hand).
    #[arg(long)]
    pub prune_all: bool,
}

/// `capture.toml`: every key optional; command-line options override.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureToml {
    pub camera: CameraToml,
    pub capture: CaptureSection,
}

/// `[camera]` of `capture.toml`.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraToml {
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub fx: Option<f32>,
    pub fy: Option<f32>,
    pub cx: Option<f32>,
    pub cy: Option<f32>,
}

/// `[capture]` of `capture.toml`.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureSection {
    pub key: Option<KeyColour>,
    pub garment: Option<String>,
    pub display_name: Option<String>,
    /// The studio's random seed (docs/capture-layout.md); provenance only.
    pub seed: Option<u64>,
    /// Frame rate of the capture (docs/capture-layout.md); the database
    /// takes its timing from the skeleton track, so it is not used here.
    pub fps: Option<f32>,
}

/// Reads `capture.toml`; an absent file is an empty one.
pub fn read_capture_toml(path: &Path) -> anyhow::Result<CaptureToml> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(CaptureToml::default()),
        Err(e) => return Err(e).with_context(|| format!("{}: read", path.display())),
    };
    toml::from_str(&text).map_err(|e| UsageError::caused(path.display().to_string(), e).into())
}

fn slug(stem: &str) -> String {
    let s: String = stem
        .to_ascii_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect();
    let s = s.trim_start_matches(['.', '_', '-']).to_string();
    if s.is_empty() {
        "garment".to_string()
    } else {
        s.chars().take(63).collect()
    }
}

fn run_build(a: &BuildArgs) -> anyhow::Result<()> {
    let (frames_dir, skeleton, toml_path, masks) = match (&a.capture, &a.frames, &a.skeleton) {
        (Some(c), _, _) => {
            let m = c.join("masks");
            (
                c.join("frames"),
                c.join("skeleton.csv"),
                c.join("capture.toml"),
                a.masks.clone().or(m.is_dir().then_some(m)),
            )
        }
        (None, Some(f), Some(s)) => {
            let beside = f.parent().map(|p| p.join("capture.toml"));
            let toml = match beside {
                Some(b) if b.is_file() => b,
                _ => f.join("capture.toml"),
            };
            (f.clone(), s.clone(), toml, a.masks.clone())
        }
        _ => {
            return Err(UsageError::new(
                "db build needs --capture DIR, or --frames DIR and --skeleton TRACK",
            )
            .into());
        }
    };
    let ct = read_capture_toml(&toml_path)?;
    let mut params = BuildParams {
        pca_dims: a.pca_dims,
        jobs: a.jobs.unwrap_or(0),
        skip_bad: a.skip_bad,
        ..BuildParams::default()
    };
    params.key.key = a.key.or(ct.capture.key).unwrap_or(KeyColour::Auto);
    params.validate().map_err(UsageError::of)?;
    let name = a
        .name
        .clone()
        .or(ct.capture.garment.clone())
        .unwrap_or_else(|| slug(&a.out.file_stem().unwrap_or_default().to_string_lossy()));
    if !crate::garment::format::is_valid_name(&name) {
        return Err(UsageError::new(format!(
            "garment name `{name}`: use 1-63 of a-z, 0-9, `.`, `_`, `-`, starting with a letter or digit"
        ))
        .into());
    }
    let display_name = a
        .display_name
        .clone()
        .or(ct.capture.display_name.clone())
        .unwrap_or_else(|| name.clone());
    let cam = &ct.camera;
    let any_cam = [cam.fx, cam.fy, cam.cx, cam.cy, a.fx, a.fy, a.cx, a.cy]
        .iter()
        .any(Option::is_some)
        || cam.width.is_some()
        || cam.height.is_some();
    let intrinsics = if any_cam {
        let (w, h) = match (cam.width, cam.height) {
            (Some(w), Some(h)) => (w, h),
            (None, None) => {
                let first = crate::garment::build::list_frames(&frames_dir)?;
                image::image_dimensions(&first[0])
                    .with_context(|| format!("{}: read image size", first[0].display()))?
            }
            _ => {
                return Err(UsageError::new(format!(
                    "{}: [camera] needs both width and height, or neither",
                    toml_path.display()
                ))
                .into());
            }
        };
        let base = Intrinsics::default().scaled_to(w, h);
        Some(Intrinsics {
            width: w,
            height: h,
            fx: a.fx.or(cam.fx).unwrap_or(base.fx),
            fy: a.fy.or(cam.fy).unwrap_or(base.fy),
            cx: a.cx.or(cam.cx).unwrap_or(base.cx),
            cy: a.cy.or(cam.cy).unwrap_or(base.cy),
        })
    } else {
        None
    };
    let inputs = BuildInputs {
        frames_dir,
        skeleton,
        masks_dir: masks,
        out: a.out.clone(),
        name,
        display_name,
        intrinsics,
        created_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs() as i64),
    };
    let report = build(&inputs, &params, true)?;
    for s in &report.skipped {
        eprintln!(
            "db build: skipped frame {} ({}): {}",
            s.index,
            s.path.display(),
            chain(&s.error)
        );
    }
    let sum = &report.summary;
    crate::outln!(
        "{}: {} frames ({} skipped), {} clips, {:.1} MB, key {}, {:.1} s, {:.1} frames/s",
        a.out.display(),
        sum.frames,
        report.skipped.len(),
        sum.clips,
        sum.bytes as f64 / 1e6,
        report.key.map_or("masks", KeyColour::name),
        report.seconds,
        report.fps
    );
    Ok(())
}

/// An error and its sources, `a: b: c`, as `{:#}` prints an anyhow chain.
fn chain(e: &dyn std::error::Error) -> String {
    crate::util::error_chain::ErrorChain(e).to_string()
}

fn run_inspect(a: &InspectArgs) -> anyhow::Result<()> {
    let db = GarmentDb::open(&a.file, &OpenOptions::default())?;
    let k = db.intrinsics();
    crate::outln!("{}", a.file.display());
    crate::outln!("  name          {} ({})", db.name(), db.display_name());
    crate::outln!("  id            {:016x}", db.id());
    crate::outln!("  created       {} (unix s)", db.created_unix_s());
    crate::outln!("  frames        {} in {} clips", db.len(), db.clip_count());
    crate::outln!(
        "  capture       {}x{}, fx {} fy {} cx {} cy {}",
        k.width,
        k.height,
        k.fx,
        k.fy,
        k.cx,
        k.cy
    );
    crate::outln!("  matte         {}", db.matte().name());
    let (mut min, mut max, mut sum) = (u64::MAX, 0u64, 0u64);
    let view = db.view();
    for i in 0..db.len() {
        // Crop sizes come from the records, so no pixel is read here.
        let px = db
            .crop_size(i as u32)
            .map_or(0, |[w, h]| w as u64 * h as u64);
        min = min.min(px);
        max = max.max(px);
        sum += px;
    }
    crate::outln!(
        "  crops         {:.0} px mean, {} .. {} px",
        sum as f64 / db.len() as f64,
        min,
        max
    );
    crate::outln!(
        "  features      pose {}-D f32 (mm, relative to HipCenter), {} frames; PCA {}",
        crate::transfer::POSE_DIM,
        view.len(),
        db.pca().map_or("none".to_string(), |p| format!(
            "{} -> {}",
            p.dim_in, p.dim_out
        ))
    );
    crate::outln!(
        "  size          {:.1} MB ({:.1} MB pixels, {:.2} MB metadata and features)",
        db.file_len() as f64 / 1e6,
        db.pixel_bytes() as f64 / 1e6,
        db.feature_bytes() as f64 / 1e6
    );
    crate::outln!(
        "  resident      {:.1} MB",
        db.resident_bytes()? as f64 / 1e6
    );
    if let Some(out) = &a.sheet {
        let layout = SheetLayout {
            frames: a.sheet_frames.max(1),
            cell_width: a.sheet_cell_width,
            ..SheetLayout::default()
        };
        let sheet = contact_sheet(&db, &layout)?;
        let mut png = Vec::new();
        sheet
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .context("encode contact sheet")?;
        crate::skeleton::track::write_atomic(out, &png)
            .with_context(|| format!("{}: write", out.display()))?;
        crate::outln!("  sheet         {}", out.display());
    }
    Ok(())
}

fn run_verify(a: &VerifyArgs) -> anyhow::Result<()> {
    let mut first: Option<crate::garment::DbError> = None;
    let mut bad = 0;
    for f in &a.files {
        let r = GarmentDb::open(f, &OpenOptions::default()).and_then(|db| {
            db.verify()?;
            Ok(db.len())
        });
        match r {
            Ok(n) => crate::outln!("{}: ok ({n} frames)", f.display()),
            Err(e) => {
                crate::outln!("{}: BAD: {}", f.display(), chain(&e));
                bad += 1;
                first.get_or_insert(e);
            }
        }
    }
    match first {
        None => Ok(()),
        Some(e) => Err(anyhow::Error::from(e).context(format!(
            "{bad} of {} garment files failed verification; first",
            a.files.len()
        ))),
    }
}

/// A malformed manifest is a wrong request (exit 1); a missing, damaged or
/// mismatched garment and I/O failures are runtime failures (exit 2).
fn sync_error(e: SyncError) -> anyhow::Error {
    match e {
        SyncError::Catalogue(_) | SyncError::Record { .. } => UsageError::of(e).into(),
        other => other.into(),
    }
}

fn run_catalogue(a: &CatalogueArgs) -> anyhow::Result<()> {
    let (cat, steps) = make_manifest(&a.dir).map_err(sync_error)?;
    let text = cat.to_toml();
    if a.stdout {
        crate::out!("{text}");
        return Ok(());
    }
    let out = a.dir.join(MANIFEST);
    crate::skeleton::track::write_atomic(&out, text.as_bytes())
        .with_context(|| format!("{}: write", out.display()))?;
    for s in &steps {
        crate::outln!("{:<15} {}", s.what, s.file);
    }
    crate::outln!("{}: {} garments", out.display(), cat.entries.len());
    Ok(())
}

fn run_sync(a: &SyncArgs) -> anyhow::Result<()> {
    let opts = SyncOptions {
        dry_run: a.dry_run,
        prune_all: a.prune_all,
    };
    let report = sync(&a.src, &a.dest, opts).map_err(sync_error)?;
    for s in &report.steps {
        crate::outln!("{:<10} {}  ({})", s.change.name(), s.file, s.note);
    }
    let n = |c| report.count(c);
    crate::outln!(
        "{}{} added, {} changed, {} removed, {} unchanged, {} kept{}",
        if a.dry_run {
            "dry run, nothing changed: "
        } else {
            ""
        },
        n(Change::Added),
        n(Change::Changed),
        n(Change::Removed),
        n(Change::Unchanged),
        n(Change::Kept),
        match (report.manifest_written, a.dry_run) {
            (true, true) => "; the installed catalogue would be updated",
            (true, false) => "; installed catalogue updated",
            (false, _) => "",
        }
    );
    Ok(())
}

/// Runs `fitmirror db ...`.
pub fn run(a: &DbArgs) -> anyhow::Result<()> {
    match &a.command {
        DbCommand::Build(b) => run_build(b),
        DbCommand::Inspect(i) => run_inspect(i),
        DbCommand::Verify(v) => run_verify(v),
        DbCommand::Catalogue(c) => run_catalogue(c),
        DbCommand::Sync(s) => run_sync(s),
    }
}

#[cfg(test)]
mod capture_toml_tests {
    use super::*;

    #[test]
    fn the_documented_garment_capture_toml_parses() {
        // The example of docs/capture-layout.md, as `synth capture` writes it.
        let text = "[camera]\nwidth = 640\nheight = 480\nfx = 525.0\nfy = 525.0\ncx = 319.5\ncy = 239.5\n\n\
                    [capture]\nkey = \"blue\"\ngarment = \"dress\"\ndisplay_name = \"Flared dress\"\nseed = 1\nfps = 30\n";
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("capture.toml");
        std::fs::write(&p, text).unwrap();
        let t = read_capture_toml(&p).unwrap();
        assert_eq!(t.capture.display_name.as_deref(), Some("Flared dress"));
        assert_eq!(t.capture.seed, Some(1));
        assert_eq!(t.camera.fx, Some(525.0));
        std::fs::write(&p, "[capture]\nsede = 1\n").unwrap();
        assert!(read_capture_toml(&p).is_err(), "unknown keys stay errors");
    }
}
