//! The evaluation's studio data: one garment capture (the dress, the
//! garment whose motion matters most), the database built from it, and
//! shopper recordings with their ground truth, all cached under the output
//! folder.
//!
//! Held-out by construction: the capture is one set of motions by the
//! studio's model (seed 1); each shopper has another body preset, another
//! seed and other motions at other speeds. A cached folder is reused only
//! when the stamp written after it completed (`spec.txt`: the studio's
//! [`crate::studio::OUTPUT_VERSION`] and the Debug form of its request) matches the request exactly; otherwise it is rendered
//! again. Never deletes anything but the studio's own numbered frames.

use std::path::{Path, PathBuf};

use crate::garment::build::{BuildInputs, BuildParams};
use crate::garment::key::KeyColour;
use crate::imaging::RgbaImage;
use crate::skeleton::{Intrinsics, Track};
use crate::studio::body::BodyParams;
use crate::studio::capture::{self, CaptureSpec, ShopperSpec};
use crate::studio::{GarmentKind, MotionSpec};

use super::EvalError;

/// What the evaluation renders.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    pub capture: CaptureSpec,
    pub shoppers: Vec<(String, ShopperSpec)>,
}

fn motions(list: &[&str]) -> Vec<MotionSpec> {
    list.iter()
        .map(|m| MotionSpec::parse(m).expect("built-in motion names parse"))
        .collect()
}

impl Scenario {
    /// The full run: 320x240 at 30 fps, a fitting session captured (about
    /// 2,760 frames), four held-out shoppers of 450 frames each (other
    /// bodies and seeds; three with other motions and speeds, one with the
    /// motions the capture holds at two speeds, at those speeds).
    pub fn full() -> Scenario {
        Scenario::build(
            320,
            240,
            motions(&["fitting-session"]),
            None,
            vec![
                (
                    "shopper-a",
                    2,
                    11,
                    &[
                        "turn-fast:speed=1.25",
                        "spin-slow:speed=0.8",
                        "wave:speed=1.2",
                    ][..],
                    450,
                ),
                (
                    "shopper-b",
                    3,
                    12,
                    &[
                        "arms-raise:speed=0.8",
                        "twist:speed=1.3",
                        "spin-fast:speed=0.9",
                    ][..],
                    450,
                ),
                (
                    "shopper-c",
                    4,
                    13,
                    &[
                        "walk-in-place:speed=1.1",
                        "turn-slow:speed=1.4",
                        "bow:speed=0.9",
                    ][..],
                    450,
                ),
                // The motions the capture holds at two speeds, at both of
                // them: the same poses, told apart only by their speed.
                (
                    "shopper-d",
                    5,
                    14,
                    &[
                        "side-steps:speed=1.6",
                        "arms-raise",
                        "side-steps",
                        "arms-raise:speed=1.6",
                    ][..],
                    450,
                ),
            ],
        )
    }

    /// A tiny run for tests and smoke checks: 128x96, a short capture, one
    /// short shopper.
    pub fn quick() -> Scenario {
        Scenario::build(
            128,
            96,
            motions(&["turn-slow", "spin-fast"]),
            Some(150),
            vec![("shopper-a", 2, 11, &["turn-fast:speed=1.25"][..], 60)],
        )
    }

    fn build(
        width: u32,
        height: u32,
        capture_motions: Vec<MotionSpec>,
        capture_frames: Option<usize>,
        shoppers: Vec<(&str, u32, u64, &[&str], usize)>,
    ) -> Scenario {
        let fps = 30;
        let mut c = CaptureSpec::new(GarmentKind::Dress, capture_motions);
        c.width = width;
        c.height = height;
        c.fps = fps;
        c.frames = capture_frames;
        c.seed = 1;
        let shoppers = shoppers
            .into_iter()
            .map(|(name, body, seed, ms, frames)| {
                let mut s = ShopperSpec::new(motions(ms));
                s.body = BodyParams::shopper(body);
                s.seed = seed;
                s.with_garment = Some(GarmentKind::Dress);
                s.width = width;
                s.height = height;
                s.fps = fps;
                s.frames = Some(frames);
                (name.to_string(), s)
            })
            .collect();
        Scenario {
            width,
            height,
            fps,
            capture: c,
            shoppers,
        }
    }

    /// The camera of every image of the scenario.
    pub fn intrinsics(&self) -> Intrinsics {
        capture::camera(self.width, self.height)
    }
}

/// One shopper recording in memory.
pub struct Shopper {
    pub name: String,
    /// Colour frames the mirror sees.
    pub frames: Vec<RgbaImage>,
    /// The noisy skeleton the mirror sees.
    pub track: Track,
    /// The exact skeleton.
    pub truth_track: Track,
    /// Ground truth: the shopper wearing the simulated garment.
    pub truth: Vec<RgbaImage>,
    /// The garment's alpha in the ground truth.
    pub truth_alpha: Vec<Vec<u8>>,
}

/// Everything the ablations need.
pub struct Prepared {
    pub db_path: PathBuf,
    pub shoppers: Vec<Shopper>,
    /// Seconds spent rendering and building (0 when all was cached).
    pub generate_s: f64,
    pub capture_frames: usize,
}

/// True when the stamp file `p` holds `stamp` (what the cached output
/// was made from).
fn is_cached(p: &Path, stamp: &str) -> bool {
    std::fs::read_to_string(p).is_ok_and(|s| s == stamp)
}

fn write_stamp(p: &Path, stamp: &str) -> Result<(), EvalError> {
    std::fs::write(p, stamp).map_err(|source| EvalError::Io {
        path: p.to_path_buf(),
        op: "write cache stamp",
        source,
    })
}

fn quiet(_: usize, _: usize) {}

/// Renders (or reuses) the capture, the database and the shoppers under
/// `root` and loads the shoppers.
pub fn prepare(sc: &Scenario, root: &Path) -> Result<Prepared, EvalError> {
    let t0 = std::time::Instant::now();
    let mut generated = false;
    let cap_dir = root.join("capture-dress");
    let cap_stamp = format!(
        "studio output v{} {:?}",
        crate::studio::OUTPUT_VERSION,
        sc.capture
    );
    let db_path = root.join("dress.garment");
    if !is_cached(&cap_dir.join("spec.txt"), &cap_stamp) {
        generated = true;
        std::fs::create_dir_all(&cap_dir).map_err(|source| EvalError::Io {
            path: cap_dir.clone(),
            op: "create folder",
            source,
        })?;
        eprintln!(
            "eval: rendering the dress capture into {}",
            cap_dir.display()
        );
        capture::render_capture(&sc.capture, &cap_dir, &quiet).map_err(EvalError::Studio)?;
        write_stamp(&cap_dir.join("spec.txt"), &cap_stamp)?;
    }
    // The database is built again when the capture or the keying changed.
    let mut params = BuildParams::default();
    params.key.key = KeyColour::Blue;
    let db_stamp = format!(
        "{cap_stamp}\nkeying revision {} {:?}",
        crate::garment::key::KEY_REVISION,
        params
    );
    let db_stamp_path = root.join("dress.garment.stamp");
    if !(db_path.is_file() && is_cached(&db_stamp_path, &db_stamp)) {
        generated = true;
        let inputs = BuildInputs {
            frames_dir: cap_dir.join("frames"),
            skeleton: cap_dir.join("skeleton.csv"),
            masks_dir: None,
            out: db_path.clone(),
            name: "dress".into(),
            display_name: "Flared dress".into(),
            intrinsics: Some(sc.intrinsics()),
            created_unix_s: 0,
        };
        eprintln!("eval: building {}", db_path.display());
        crate::garment::build::build(&inputs, &params, false).map_err(EvalError::Build)?;
        write_stamp(&db_stamp_path, &db_stamp)?;
    }
    let capture_frames = crate::garment::build::list_frames(&cap_dir.join("frames"))
        .map_err(EvalError::Build)?
        .len();
    let mut shoppers = Vec::new();
    for (name, spec) in &sc.shoppers {
        let dir = root.join(name);
        let stamp = format!("studio output v{} {spec:?}", crate::studio::OUTPUT_VERSION);
        if !is_cached(&dir.join("spec.txt"), &stamp) {
            generated = true;
            std::fs::create_dir_all(&dir).map_err(|source| EvalError::Io {
                path: dir.clone(),
                op: "create folder",
                source,
            })?;
            eprintln!("eval: rendering {name} into {}", dir.display());
            capture::render_shopper(spec, &dir, &quiet).map_err(EvalError::Studio)?;
            write_stamp(&dir.join("spec.txt"), &stamp)?;
        }
        shoppers.push(load_shopper(name, &dir)?);
    }
    Ok(Prepared {
        db_path,
        shoppers,
        generate_s: if generated {
            t0.elapsed().as_secs_f64()
        } else {
            0.0
        },
        capture_frames,
    })
}

fn numbered(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    crate::garment::build::list_frames(dir).map_err(EvalError::Build)
}

fn read_rgba(p: &Path) -> Result<RgbaImage, EvalError> {
    let img = image::open(p)
        .map_err(|source| EvalError::Image {
            path: p.to_path_buf(),
            source,
        })?
        .to_rgba8();
    let (w, h) = img.dimensions();
    Ok(RgbaImage {
        width: w,
        height: h,
        data: img.into_raw(),
    })
}

fn read_grey(p: &Path) -> Result<Vec<u8>, EvalError> {
    Ok(image::open(p)
        .map_err(|source| EvalError::Image {
            path: p.to_path_buf(),
            source,
        })?
        .to_luma8()
        .into_raw())
}

fn read_track(p: &Path) -> Result<Track, EvalError> {
    Track::read(p).map_err(|source| EvalError::Track {
        path: p.to_path_buf(),
        source,
    })
}

/// Loads a shopper folder written with `--with-garment`.
pub fn load_shopper(name: &str, dir: &Path) -> Result<Shopper, EvalError> {
    let frames = numbered(&dir.join("frames"))?
        .iter()
        .map(|p| read_rgba(p))
        .collect::<Result<Vec<_>, _>>()?;
    let truth = numbered(&dir.join("truth"))?
        .iter()
        .map(|p| read_rgba(p))
        .collect::<Result<Vec<_>, _>>()?;
    let truth_alpha = numbered(&dir.join("truth_alpha"))?
        .iter()
        .map(|p| read_grey(p))
        .collect::<Result<Vec<_>, _>>()?;
    let track = read_track(&dir.join("skeleton.csv"))?;
    let truth_track = read_track(&dir.join("truth_skeleton.csv"))?;
    let n = frames.len();
    if truth.len() != n || truth_alpha.len() != n || track.len() != n || truth_track.len() != n {
        return Err(EvalError::Inconsistent {
            path: dir.to_path_buf(),
            what: format!(
                "{n} frames, {} truth, {} truth_alpha, {} skeleton rows, {} truth rows",
                truth.len(),
                truth_alpha.len(),
                track.len(),
                truth_track.len()
            ),
        });
    }
    Ok(Shopper {
        name: name.to_string(),
        frames,
        track,
        truth_track,
        truth,
        truth_alpha,
    })
}
