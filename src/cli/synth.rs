//! `fitmirror synth ...`: garment captures, shopper recordings and contact
//! sheets from the command line. Bad requests (unknown motion or garment,
//! malformed BVH, out-of-range parameters) are [`UsageError`]s (exit 1);
//! failures while rendering or writing are other errors (exit 2).

use std::path::PathBuf;

use crate::studio::StudioError;
use crate::studio::body::BodyParams;
use crate::studio::capture::{self, CaptureSpec, CaptureSummary, Key, ShopperSpec};
use crate::studio::garments::GarmentKind;
use crate::studio::motion::MotionSpec;
use crate::studio::retarget::Travel;
use crate::util::{UsageError, parse_size};

/// Arguments of `fitmirror synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    #[command(subcommand)]
    pub command: SynthCommand,
}

#[derive(Debug, clap::Subcommand)]
pub enum SynthCommand {
    /// Render a garment capture: the clothing model in a chroma-key bodysuit
    /// wearing a garment before a blue or green screen.
    Capture(CaptureArgs),
    /// Render a shopper recording (room background, noisy skeleton) and,
    /// with --with-garment, its ground truth.
    Shopper(ShopperArgs),
    /// Write a contact sheet of a capture or shopper folder.
    Sheet(SheetArgs),
    /// Render a Kinect v1 depth recording of a shopper (16-bit PNG
    /// millimetres, sensor noise, ground-truth joints) for the tracker.
    Depth(DepthArgs),
    /// Measure skeleton proportions (bone lengths, torso offsets) of
    /// recorded tracks against the studio's skeletons, before and after its
    /// sensor mapping; prints a Markdown table.
    Proportions(ProportionsArgs),
}

/// Arguments of `fitmirror synth proportions`.
#[derive(Debug, clap::Args)]
pub struct ProportionsArgs {
    /// Track files (project CSV or PRECOG CSV) or folders of them
    /// (every `*.csv` inside); each one is a recording.
    pub tracks: Vec<PathBuf>,
    /// Height of the studio body, metres.
    #[arg(long, default_value_t = 1.72)]
    pub height: f32,
    /// Width factor of the studio body.
    #[arg(long, default_value_t = 1.0)]
    pub build: f32,
}

/// Arguments of `fitmirror synth depth`.
#[derive(Debug, clap::Args)]
pub struct DepthArgs {
    /// Body preset number.
    #[arg(long, default_value_t = 1)]
    pub body: u32,
    /// Frames of the empty room before the shopper appears (the tracker
    /// learns its background from them).
    #[arg(long, default_value_t = 30)]
    pub empty_frames: usize,
    /// Exact depth: no quantisation, holes or noise.
    #[arg(long)]
    pub no_noise: bool,
    /// Shift of the shopper from the standing spot, metres: X,Z.
    #[arg(long, allow_hyphen_values = true, default_value = "0,0")]
    pub offset: String,
    /// Every Kinect v1 fault: also flying pixels at edges and holes on hair
    /// and dark clothes (docs/capture-layout.md).
    #[arg(long, conflicts_with = "no_noise")]
    pub kinect: bool,
    /// A furnished room: side wall, table, chair, boxes, shelf, coat stand.
    #[arg(long)]
    pub furnished: bool,
    /// Somebody walks across behind the shopper.
    #[arg(long)]
    pub passer_by: bool,
    /// Write mirror-image frames (u = cx + f x / z).
    #[arg(long)]
    pub mirrored: bool,
    /// The sensor pitched down by this many degrees (-15..=15).
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.0)]
    pub tilt: f32,
    /// Frames per second (15 or 30 for a Kinect v1).
    #[arg(long, default_value_t = 30)]
    pub fps: u32,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Options shared by captures and shoppers.
#[derive(Debug, clap::Args)]
pub struct CommonArgs {
    /// Motion: a procedural name (idle, turn-slow, turn-fast, spin-slow,
    /// spin-fast, arms-raise, wave, walk-in-place, twist, bow,
    /// arms-forward, arm-directions, hands-on-hips, reach,
    /// look-over-shoulder, side-steps, half-turn-left, half-turn-right,
    /// fitting-session) or a .bvh file; options as NAME:speed=1.5:amp=0.8,
    /// FILE.bvh:map=MAP.toml. Repeat to string motions together.
    #[arg(long = "motion", required = true)]
    pub motions: Vec<String>,
    /// Number of frames (default: the motions once; more repeats them).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Image size WxH (the camera scales from fx = fy = 525 at 640x480).
    #[arg(long, allow_hyphen_values = true, default_value = "640x480")]
    pub size: String,
    /// What happens to the horizontal root travel of BVH motions (walks,
    /// dances): in-place (dropped; the hips stay on the standing spot,
    /// vertical motion kept) or zone (kept, fitted into the mirror's
    /// engagement zone, never within 1 m of the sensor). Default: in-place
    /// for captures, zone for shoppers and depth recordings.
    #[arg(long)]
    pub travel: Option<String>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Arguments of `fitmirror synth capture`.
#[derive(Debug, clap::Args)]
pub struct CaptureArgs {
    /// Garment: dress, jacket or tshirt.
    #[arg(long)]
    pub garment: String,
    /// Backdrop colour: blue or green.
    #[arg(long, default_value = "blue")]
    pub key: String,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Arguments of `fitmirror synth shopper`.
#[derive(Debug, clap::Args)]
pub struct ShopperArgs {
    /// Render the ground truth wearing this garment (dress, jacket, tshirt).
    #[arg(long)]
    pub with_garment: Option<String>,
    /// Body preset number (height and width within +-10 % of the model's,
    /// skin, hair and clothes varied).
    #[arg(long, default_value_t = 1)]
    pub body: u32,
    /// Override the preset's height, metres.
    #[arg(long)]
    pub height: Option<f32>,
    /// Override the preset's width factor (1 = average build).
    #[arg(long)]
    pub build: Option<f32>,
    /// Override the skin colour, RRGGBB.
    #[arg(long)]
    pub skin: Option<String>,
    /// Override the hair colour, RRGGBB.
    #[arg(long)]
    pub hair: Option<String>,
    /// Write a clean skeleton.csv (no Kinect-like noise).
    #[arg(long)]
    pub no_noise: bool,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Arguments of `fitmirror synth sheet`.
#[derive(Debug, clap::Args)]
pub struct SheetArgs {
    /// A capture or shopper folder.
    pub dir: PathBuf,
    /// The PNG to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Frames on the sheet.
    #[arg(long, default_value_t = 12)]
    pub count: usize,
    /// Tiles per row.
    #[arg(long, default_value_t = 4)]
    pub cols: u32,
    /// Tile width, pixels.
    #[arg(long, default_value_t = 200)]
    pub tile: u32,
    /// Draw the bones of the folder's skeleton.csv over the frames.
    #[arg(long)]
    pub skeleton: bool,
}

fn usage(msg: impl Into<String>) -> anyhow::Error {
    UsageError::new(msg.into()).into()
}

fn studio_err(e: StudioError) -> anyhow::Error {
    if e.is_input_error() {
        // Keep the message and its chain, but mark it as a usage error.
        let mut msg = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(s) = src {
            msg.push_str(": ");
            msg.push_str(&s.to_string());
            src = s.source();
        }
        usage(msg)
    } else {
        anyhow::Error::new(e)
    }
}

fn parse_rgb(s: &str, what: &str) -> Result<[u8; 3], String> {
    let t = s.trim_start_matches('#');
    let v = (t.len() == 6)
        .then(|| u32::from_str_radix(t, 16).ok())
        .flatten();
    v.map(|v| [(v >> 16) as u8, (v >> 8) as u8, v as u8])
        .ok_or_else(|| format!("--{what} `{s}`: expected RRGGBB"))
}

fn garment(s: &str) -> Result<GarmentKind, anyhow::Error> {
    GarmentKind::from_name(s).ok_or_else(|| {
        usage(format!(
            "unknown garment `{s}`: expected dress, jacket or tshirt"
        ))
    })
}

fn motions(c: &CommonArgs) -> Result<Vec<MotionSpec>, anyhow::Error> {
    c.motions
        .iter()
        .map(|m| MotionSpec::parse(m).map_err(usage))
        .collect()
}

/// `--travel`, or `default` without it.
fn travel(c: &CommonArgs, default: Travel) -> Result<Travel, anyhow::Error> {
    match &c.travel {
        None => Ok(default),
        Some(s) => Travel::from_name(s)
            .ok_or_else(|| usage(format!("--travel `{s}`: expected in-place or zone"))),
    }
}

fn bar(quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(0);
    b.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} frames {per_sec} eta {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
}

fn report(s: &CaptureSummary) {
    crate::outln!(
        "wrote {}: {} frames ({:.1} s, {} clips); cloth {:.2} s; render {:.2} ms + PNG {:.2} ms CPU per frame; wall {:.2} s ({:.1} frames/s on {} threads)",
        s.dir.display(),
        s.frames,
        s.duration_s,
        s.clips,
        s.simulate_s,
        s.render_ms_per_frame,
        s.encode_ms_per_frame,
        s.render_wall_s,
        s.frames as f64 / s.render_wall_s.max(1e-9),
        rayon::current_num_threads()
    );
    if !s.hem_radius_m.is_empty() {
        let max = s.hem_radius_m.iter().copied().fold(0.0f32, f32::max);
        let min = s.hem_radius_m.iter().copied().fold(f32::INFINITY, f32::min);
        crate::outln!("hem radius {min:.3} .. {max:.3} m");
    }
}

/// Runs `fitmirror synth ...`.
pub fn run(a: &SynthArgs) -> anyhow::Result<()> {
    match &a.command {
        SynthCommand::Capture(c) => {
            let (width, height) = parse_size(&c.common.size).map_err(usage)?;
            let key = Key::from_name(&c.key)
                .ok_or_else(|| usage(format!("--key `{}`: expected blue or green", c.key)))?;
            let mut spec = CaptureSpec::new(garment(&c.garment)?, motions(&c.common)?);
            spec.frames = c.common.frames;
            spec.seed = c.common.seed;
            spec.key = key;
            spec.travel = travel(&c.common, spec.travel)?;
            spec.width = width;
            spec.height = height;
            let b = bar(c.common.quiet);
            let s = capture::render_capture(&spec, &c.common.out, &|d, n| {
                b.set_length(n as u64);
                b.set_position(d as u64);
            })
            .map_err(studio_err)?;
            b.finish_and_clear();
            report(&s);
            Ok(())
        }
        SynthCommand::Shopper(c) => {
            let (width, height) = parse_size(&c.common.size).map_err(usage)?;
            let mut body = BodyParams::shopper(c.body);
            if let Some(h) = c.height {
                body.height_m = h;
            }
            if let Some(w) = c.build {
                body.width = w;
            }
            if let Some(s) = &c.skin {
                body.skin = parse_rgb(s, "skin").map_err(usage)?;
            }
            if let Some(s) = &c.hair {
                body.hair = parse_rgb(s, "hair").map_err(usage)?;
            }
            body.validate().map_err(UsageError::of)?;
            let mut spec = ShopperSpec::new(motions(&c.common)?);
            spec.travel = travel(&c.common, spec.travel)?;
            spec.body = body;
            spec.frames = c.common.frames;
            spec.seed = c.common.seed;
            spec.width = width;
            spec.height = height;
            spec.with_garment = c.with_garment.as_deref().map(garment).transpose()?;
            if c.no_noise {
                spec.noise.jitter_m = 0.0;
                spec.noise.inferred_rate = 0.0;
                spec.noise.lost_rate = 0.0;
            }
            let b = bar(c.common.quiet);
            let s = capture::render_shopper(&spec, &c.common.out, &|d, n| {
                b.set_length(n as u64);
                b.set_position(d as u64);
            })
            .map_err(studio_err)?;
            b.finish_and_clear();
            report(&s);
            Ok(())
        }
        SynthCommand::Depth(d) => {
            let (width, height) = parse_size(&d.common.size).map_err(usage)?;
            let mut spec = crate::studio::depth::DepthSpec::new(motions(&d.common)?);
            spec.body = BodyParams::shopper(d.body);
            spec.frames = d.common.frames;
            spec.seed = d.common.seed;
            spec.width = width;
            spec.height = height;
            spec.empty_frames = d.empty_frames;
            spec.travel = travel(&d.common, spec.travel)?;
            if d.no_noise {
                spec.noise = crate::studio::depth::DepthNoise::none();
            }
            if d.kinect {
                spec.noise = crate::studio::depth::DepthNoise::kinect();
            }
            if d.furnished {
                spec.room = crate::studio::depth::Room::Furnished;
            }
            spec.passer_by = d.passer_by;
            spec.mirrored = d.mirrored;
            spec.tilt_deg = d.tilt;
            spec.fps = d.fps;
            let off: Vec<f32> = d
                .offset
                .split(',')
                .map(|v| v.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .map_err(|_| usage(format!("--offset `{}`: expected X,Z in metres", d.offset)))?;
            let [x, z] = off[..] else {
                return Err(usage(format!(
                    "--offset `{}`: expected X,Z in metres",
                    d.offset
                )));
            };
            spec.offset_m = [x, z];
            let b = bar(d.common.quiet);
            let s = crate::studio::depth::render_depth(&spec, &d.common.out, &|done, n| {
                b.set_length(n as u64);
                b.set_position(done as u64);
            })
            .map_err(studio_err)?;
            b.finish_and_clear();
            crate::outln!(
                "wrote {}: {} depth frames ({} empty) in {:.1} s",
                d.common.out.display(),
                s.frames,
                s.empty_frames,
                s.wall_s
            );
            Ok(())
        }
        SynthCommand::Proportions(p) => proportions(p),
        SynthCommand::Sheet(s) => {
            if !s.dir.join("frames").is_dir() {
                return Err(usage(format!("{}: no frames/ folder", s.dir.display())));
            }
            capture::contact_sheet(&s.dir, &s.out, s.count, s.cols, s.tile, s.skeleton)
                .map_err(studio_err)?;
            crate::outln!("wrote {}", s.out.display());
            Ok(())
        }
    }
}

fn proportions(p: &ProportionsArgs) -> anyhow::Result<()> {
    use crate::studio::sensor::{self, MEASURES};
    let mut files = Vec::new();
    for t in &p.tracks {
        if t.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(t)
                .map_err(|e| anyhow::Error::new(UsageError::caused(t.display().to_string(), e)))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| crate::skeleton::formats::is_track_file_name(f))
                .collect();
            v.sort();
            files.extend(v);
        } else {
            files.push(t.clone());
        }
    }
    let mut real = Vec::new();
    for f in &files {
        let track = crate::skeleton::Track::read(f)
            .map_err(|e| anyhow::Error::new(UsageError::caused(f.display().to_string(), e)))?;
        real.push(sensor::measure(&track.frames));
    }
    let real = sensor::median_over(&real);
    let body = BodyParams {
        height_m: p.height,
        width: p.build,
        ..BodyParams::default()
    };
    body.validate().map_err(UsageError::of)?;
    let motions = sensor::FRONT_FACING_MOTIONS
        .iter()
        .map(|m| MotionSpec::parse(m).map_err(usage))
        .collect::<Result<Vec<_>, _>>()?;
    let (before, after) = sensor::measure_studio(&body, &motions, 1).map_err(studio_err)?;
    crate::outln!(
        "| measure, metres | recorded ({} tracks) | studio before (h = {:.2}) | studio after |",
        files.len(),
        p.height
    );
    crate::outln!("|---|---|---|---|");
    let cell = |v: f32| {
        if v.is_finite() {
            format!("{v:.3}")
        } else {
            "-".to_string()
        }
    };
    for (i, (name, what)) in MEASURES.iter().enumerate() {
        crate::outln!(
            "| {name} ({what}) | {} | {} | {} |",
            cell(real[i]),
            cell(before[i]),
            cell(after[i])
        );
    }
    Ok(())
}
