//! Output folders: garment captures (the clothing model in a chroma-key
//! bodysuit wearing a garment before a blue or green screen), shopper
//! recordings (a body in plain clothes in a room, with a noisy skeleton) and
//! their ground truth (the same shopper wearing the simulated garment).
//!
//! The layout is documented in `docs/capture-layout.md` and read by
//! `fitmirror db build` and `fitmirror replay`:
//!
//! ```text
//! DIR/frames/000000.png       colour frames (RGB PNG), name order = frame order
//! DIR/skeleton.csv            the project's track CSV, one row per frame, clip ids:
//!                             the skeleton a Kinect SDK reports ([`super::sensor`])
//! DIR/capture.toml            [camera] and [capture] (captures) or [shopper] (shoppers)
//! DIR/alpha/000000.png        capture only: exact garment alpha (8-bit grey)
//! DIR/truth/000000.png        shopper with a garment: ground-truth composite
//! DIR/truth_alpha/000000.png  shopper with a garment: the garment's alpha in it
//! DIR/truth_skeleton.csv      shopper: the same skeleton without noise
//! ```
//!
//! The motion and the cloth are computed first, sequentially; frames are
//! then rendered and written in parallel (rayon), one renderer per worker,
//! each frame's randomness drawn from a stream of (seed, frame index), so the
//! bytes do not depend on the thread count. A capture has the faults of a
//! real one: uneven light on screen and subject, sensor noise, and key-colour
//! spill on the garment near its edges. Before writing, numbered PNGs left
//! in the output's image folders by an earlier run are removed; nothing else
//! in the folder is touched.

use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use rayon::prelude::*;
use serde::Deserialize;

use super::StudioError;
use super::body::{BodyLook, BodyParams, FLOOR_Y, Rig, build_body};
use super::cloth::{Cloth, simulate};
use super::garments::{GarmentKind, build_garment};
use super::mesh::MeshBuilder;
use super::motion::{MotionSpec, Performance};
use super::noise::NoiseParams;
use super::raster::{RasterParams, Renderer};
use super::retarget::Travel;
use crate::imaging::RgbaImage;
use crate::skeleton::{Intrinsics, JOINT_COUNT, Track, Vec3};
use crate::util::clock::thread_cpu_s;
use crate::util::rng::Rng;

mod scene;
mod sheet;
pub use scene::{backdrop, light_map, room};
pub use sheet::contact_sheet;

/// The backdrop colour of a garment capture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Key {
    Blue,
    Green,
}

impl Key {
    /// The name written to `capture.toml`.
    pub const fn name(self) -> &'static str {
        match self {
            Key::Blue => "blue",
            Key::Green => "green",
        }
    }

    /// Parses `blue` or `green`.
    pub fn from_name(s: &str) -> Option<Key> {
        match s {
            "blue" => Some(Key::Blue),
            "green" => Some(Key::Green),
            _ => None,
        }
    }

    /// The screen's (and the bodysuit's) colour under even light, sRGB.
    pub const fn rgb(self) -> [u8; 3] {
        match self {
            Key::Blue => [28, 70, 196],
            Key::Green => [40, 178, 72],
        }
    }
}

/// The faults of a real capture.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultParams {
    /// Depth of the light fall-off away from the hot spot (0 = even light).
    pub light_falloff: f32,
    /// Sensor noise standard deviation, 8-bit levels.
    pub noise_sigma: f32,
    /// Strength of key-colour spill at the garment's edges (0..=1).
    pub spill: f32,
    /// Reach of the spill inside the garment, pixels (at 640x480).
    pub spill_radius_px: u32,
}

impl Default for FaultParams {
    fn default() -> Self {
        FaultParams {
            light_falloff: 0.32,
            noise_sigma: 2.5,
            spill: 0.35,
            spill_radius_px: 4,
        }
    }
}

impl FaultParams {
    /// No faults: even light, no noise, no spill.
    pub fn none() -> FaultParams {
        FaultParams {
            light_falloff: 0.0,
            noise_sigma: 0.0,
            spill: 0.0,
            spill_radius_px: 0,
        }
    }

    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(0.0..=0.9).contains(&self.light_falloff) {
            return Err(crate::util::param::ParamError::new(
                "light_falloff",
                format!("light_falloff = {} is outside 0..=0.9", self.light_falloff),
            ));
        }
        if !(0.0..=40.0).contains(&self.noise_sigma) {
            return Err(crate::util::param::ParamError::new(
                "noise_sigma",
                format!("noise_sigma = {} is outside 0..=40", self.noise_sigma),
            ));
        }
        if !(0.0..=1.0).contains(&self.spill) {
            return Err(crate::util::param::ParamError::new(
                "spill",
                format!("spill = {} is outside 0..=1", self.spill),
            ));
        }
        if self.spill_radius_px > 32 {
            return Err(crate::util::param::ParamError::new(
                "spill_radius_px",
                format!("spill_radius_px = {} is above 32", self.spill_radius_px),
            ));
        }
        Ok(())
    }
}

/// A garment capture request.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureSpec {
    pub garment: GarmentKind,
    pub motions: Vec<MotionSpec>,
    /// Frame count (`None`: the whole performance once; more repeats it).
    pub frames: Option<usize>,
    pub seed: u64,
    pub key: Key,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    pub body: BodyParams,
    pub render: RasterParams,
    pub faults: FaultParams,
    /// BVH root travel (default: in place, the model stands on its mark).
    pub travel: Travel,
}

impl CaptureSpec {
    /// A capture of `garment` through `motions` with the defaults: blue
    /// screen, 640x480 at 30 frames/s, the studio's model, seed 1.
    pub fn new(garment: GarmentKind, motions: Vec<MotionSpec>) -> CaptureSpec {
        CaptureSpec {
            garment,
            motions,
            frames: None,
            seed: 1,
            key: Key::Blue,
            width: 640,
            height: 480,
            fps: 30,
            body: BodyParams::model(),
            render: RasterParams::default(),
            faults: FaultParams::default(),
            travel: Travel::InPlace,
        }
    }
}

/// A shopper recording request.
#[derive(Clone, Debug, PartialEq)]
pub struct ShopperSpec {
    pub motions: Vec<MotionSpec>,
    pub frames: Option<usize>,
    pub seed: u64,
    pub body: BodyParams,
    /// Also render the ground truth wearing this garment.
    pub with_garment: Option<GarmentKind>,
    pub noise: NoiseParams,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    pub render: RasterParams,
    /// Camera noise of the shopper's colour frames, 8-bit levels.
    pub camera_noise_sigma: f32,
    /// BVH root travel (default: kept, fitted into the engagement zone).
    pub travel: Travel,
}

impl ShopperSpec {
    /// A shopper (body preset 1) through `motions` with the defaults.
    pub fn new(motions: Vec<MotionSpec>) -> ShopperSpec {
        ShopperSpec {
            motions,
            frames: None,
            seed: 1,
            body: BodyParams::shopper(1),
            with_garment: None,
            noise: NoiseParams::default(),
            width: 640,
            height: 480,
            fps: 30,
            render: RasterParams::default(),
            camera_noise_sigma: 2.0,
            travel: Travel::Zone,
        }
    }
}

/// What a run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureSummary {
    pub dir: PathBuf,
    pub frames: usize,
    pub clips: u32,
    /// Seconds of motion covered.
    pub duration_s: f64,
    /// Cloth simulation, wall-clock seconds.
    pub simulate_s: f64,
    /// Wall-clock seconds of rendering and writing the frames.
    pub render_wall_s: f64,
    /// Mean CPU time (of the rendering thread) per frame spent rendering
    /// (meshes, rasterising, resolving, faults), milliseconds; PNG encoding
    /// and writing excluded.
    pub render_ms_per_frame: f64,
    /// Mean CPU time per frame spent encoding and writing PNGs, milliseconds.
    pub encode_ms_per_frame: f64,
    /// Fraction of the image the garment covers, per frame (alpha mean).
    pub garment_coverage: Vec<f32>,
    /// Mean hem distance from the body axis per frame, metres (garments
    /// with cloth only).
    pub hem_radius_m: Vec<f32>,
}

fn check(cond: bool, msg: impl FnOnce() -> String) -> Result<(), StudioError> {
    if cond {
        Ok(())
    } else {
        Err(StudioError::Invalid(msg()))
    }
}

fn check_size(width: u32, height: u32, fps: u32, frames: Option<usize>) -> Result<(), StudioError> {
    check(
        (32..=4096).contains(&width) && (24..=4096).contains(&height),
        || format!("size {width}x{height} is outside 32x24..=4096x4096"),
    )?;
    check((1..=240).contains(&fps), || {
        format!("fps = {fps} is outside 1..=240")
    })?;
    check(frames.is_none_or(|n| (1..=1_000_000).contains(&n)), || {
        "frames must be 1..=1000000".into()
    })
}

/// The camera of a capture of `width x height`: fx = fy = 525 at 640x480,
/// scaled.
pub fn camera(width: u32, height: u32) -> Intrinsics {
    let k = Intrinsics::default();
    let s = width as f32 / 640.0;
    Intrinsics {
        width,
        height,
        fx: k.fx * s,
        fy: k.fy * s,
        cx: (width as f32 - 1.0) * 0.5,
        cy: (height as f32 - 1.0) * 0.5,
    }
}

/// The motion of a run sampled at its frames, and its simulated cloth.
pub struct Prepared {
    pub perf: Performance,
    pub joints: Vec<[Vec3; JOINT_COUNT]>,
    pub clips: Vec<u32>,
    pub cloth: Option<(Cloth, Vec<Vec<Vec3>>)>,
    pub simulate_s: f64,
}

/// Samples `perf` at `frames` frames and simulates `garment`'s cloth on it.
pub fn prepare(
    perf: Performance,
    garment: Option<GarmentKind>,
    frames: usize,
    fps: u32,
) -> Prepared {
    let fps_f = f64::from(fps);
    let mut joints = Vec::with_capacity(frames);
    let mut clips = Vec::with_capacity(frames);
    for k in 0..frames {
        let (j, c) = perf.sample(k as f64 / fps_f);
        joints.push(j);
        clips.push(c);
    }
    let t0 = Instant::now();
    let cloth = garment
        .and_then(|g| g.cloth_params())
        .map(|p| simulate(&p, perf.rig(), frames, fps_f, |t| perf.sample(t)));
    Prepared {
        perf,
        joints,
        clips,
        cloth,
        simulate_s: t0.elapsed().as_secs_f64(),
    }
}

/// A simulated cloth and its particle positions at one frame.
pub type ClothSnapshot<'a> = Option<(&'a Cloth, &'a [Vec3])>;

/// Per-worker rendering state: renderer, mesh and image scratch.
pub struct FrameRenderer {
    pub renderer: Renderer,
    mb: MeshBuilder,
    fg: RgbaImage,
    /// Garment alpha of the last frame, one byte per pixel.
    pub garment_alpha: Vec<u8>,
    /// Output RGB of the last frame.
    pub rgb: Vec<u8>,
    blur_a: Vec<u16>,
    blur_b: Vec<u16>,
}

impl FrameRenderer {
    /// Scratch for camera `k`.
    pub fn new(k: Intrinsics, p: RasterParams) -> FrameRenderer {
        let n = k.width as usize * k.height as usize;
        FrameRenderer {
            renderer: Renderer::new(k, p),
            mb: MeshBuilder::default(),
            fg: RgbaImage::new(k.width, k.height),
            garment_alpha: vec![0; n],
            rgb: vec![0; n * 3],
            blur_a: vec![0; n],
            blur_b: vec![0; n],
        }
    }

    /// Renders a body (and optionally a garment) over `background` (RGB,
    /// f32 0..=255 per channel, already lit) into `self.rgb`; the subject is
    /// lit by `light` (one factor per pixel, or empty for even light);
    /// `spill` = (key colour, amount, radius) bleeds the key into the
    /// garment's edges; sensor noise comes from the stream (`seed`, `frame`).
    #[allow(clippy::too_many_arguments)]
    pub fn frame(
        &mut self,
        joints: &[Vec3; JOINT_COUNT],
        body: &BodyParams,
        look: &BodyLook,
        garment: Option<(GarmentKind, ClothSnapshot<'_>)>,
        background: &[f32],
        light: &[f32],
        spill: Option<([u8; 3], f32, u32)>,
        noise_sigma: f32,
        seed: u64,
        frame: u64,
    ) {
        let rig = body.rig();
        self.mb.clear();
        build_body(&mut self.mb, joints, &rig, look);
        if let Some((g, cloth)) = garment {
            build_garment(&mut self.mb, g, joints, &rig, cloth);
        }
        self.renderer.draw(&self.mb);
        let bbox = self.renderer.resolve(&mut self.fg, &mut self.garment_alpha);
        let k = *self.renderer.intrinsics();
        let (w, h) = (k.width as usize, k.height as usize);
        if let Some((key, amount, radius)) = spill {
            self.spill(bbox, key, amount, radius);
        }
        let sigma = noise_sigma / 147.8;
        let mut rng = Rng::new(seed, 0xC0DE, frame);
        let mut bits = 0u64;
        let mut nbits = 0;
        let mut noise = || {
            if nbits == 0 {
                bits = rng.next_u64();
                nbits = 2;
            }
            nbits -= 1;
            let v = (bits & 0xFFFF_FFFF) as u32;
            bits >>= 32;
            let s = (v & 0xFF) + ((v >> 8) & 0xFF) + ((v >> 16) & 0xFF) + (v >> 24);
            (s as f32 - 510.0) * sigma
        };
        let lit = |i: usize| if light.is_empty() { 1.0 } else { light[i] };
        for i in 0..w * h {
            let f = &self.fg.data[i * 4..i * 4 + 4];
            let bgp = &background[i * 3..i * 3 + 3];
            let out = &mut self.rgb[i * 3..i * 3 + 3];
            if f[3] == 0 {
                for c in 0..3 {
                    let v = bgp[c] + if sigma > 0.0 { noise() } else { 0.0 };
                    out[c] = (v.clamp(0.0, 255.0) + 0.5) as u8;
                }
            } else {
                let inv = 1.0 - f32::from(f[3]) / 255.0;
                let l = lit(i);
                for c in 0..3 {
                    let v = f32::from(f[c]) * l
                        + inv * bgp[c]
                        + if sigma > 0.0 { noise() } else { 0.0 };
                    out[c] = (v.clamp(0.0, 255.0) + 0.5) as u8;
                }
            }
        }
    }

    /// Blends the key colour into garment pixels near the garment's edge:
    /// the amount is `amount` times the local mean of "not garment" over a
    /// box of `radius` pixels.
    fn spill(&mut self, bbox: [u32; 4], key: [u8; 3], amount: f32, radius: u32) {
        let k = self.renderer.intrinsics();
        let (w, h) = (k.width as usize, k.height as usize);
        let r = ((radius as f32 * w as f32 / 640.0).round() as usize).max(1);
        if bbox[0] >= bbox[2] || amount <= 0.0 {
            return;
        }
        let x0 = (bbox[0] as usize).saturating_sub(r);
        let y0 = (bbox[1] as usize).saturating_sub(r);
        let x1 = (bbox[2] as usize + r).min(w);
        let y1 = (bbox[3] as usize + r).min(h);
        // Horizontal box sums of (255 - alpha), then vertical.
        for y in y0..y1 {
            for x in x0..x1 {
                let a = x.saturating_sub(r);
                let b = (x + r + 1).min(w);
                let mut s = 0u32;
                for xx in a..b {
                    s += 255 - u32::from(self.garment_alpha[y * w + xx]);
                }
                // Pixels outside the image count as "not garment".
                s += 255 * (2 * r as u32 + 1 - (b - a) as u32);
                self.blur_a[y * w + x] = (s / (2 * r as u32 + 1)) as u16;
            }
        }
        for y in y0..y1 {
            for x in x0..x1 {
                let ga = self.garment_alpha[y * w + x];
                if ga == 0 {
                    continue;
                }
                let a = y.saturating_sub(r);
                let b = (y + r + 1).min(h);
                let mut s = 0u32;
                for yy in a..b {
                    s += u32::from(self.blur_a[yy * w + x]);
                }
                s += 255 * (2 * r as u32 + 1 - (b - a) as u32);
                self.blur_b[y * w + x] = (s / (2 * r as u32 + 1)) as u16;
                let t = amount * f32::from(self.blur_b[y * w + x]) / 255.0;
                let px = &mut self.fg.data[(y * w + x) * 4..(y * w + x) * 4 + 4];
                let alpha = f32::from(px[3]) / 255.0;
                for c in 0..3 {
                    let v = f32::from(px[c]) * (1.0 - t) + f32::from(key[c]) * alpha * t;
                    px[c] = v.round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }
}

const IMAGE_DIRS: [&str; 4] = ["frames", "alpha", "truth", "truth_alpha"];

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StudioError + '_ {
    move |source| StudioError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Creates `dir` and the image folders in `subdirs`, removing numbered PNGs
/// an earlier run left in any of the studio's image folders.
fn prepare_dir(dir: &Path, subdirs: &[&str]) -> Result<(), StudioError> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    for sub in IMAGE_DIRS {
        let d = dir.join(sub);
        if d.is_dir() {
            for e in std::fs::read_dir(&d).map_err(io_err(&d))? {
                let e = e.map_err(io_err(&d))?;
                let name = e.file_name();
                let name = name.to_string_lossy();
                let is_ours = name.len() == 10
                    && name.ends_with(".png")
                    && name[..6].bytes().all(|b| b.is_ascii_digit());
                if is_ours {
                    std::fs::remove_file(e.path()).map_err(io_err(&e.path()))?;
                }
            }
        }
    }
    for sub in subdirs {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).map_err(io_err(&d))?;
    }
    Ok(())
}

/// Writes an 8-bit PNG (RGB or grey) quickly (fast deflate).
pub fn write_png(path: &Path, data: &[u8], w: u32, h: u32, rgb: bool) -> Result<(), StudioError> {
    use image::ImageEncoder as _;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let f = std::fs::File::create(path).map_err(io_err(path))?;
    let mut bw = BufWriter::new(f);
    let enc = PngEncoder::new_with_quality(&mut bw, CompressionType::Fast, FilterType::Sub);
    let ct = if rgb {
        image::ExtendedColorType::Rgb8
    } else {
        image::ExtendedColorType::L8
    };
    enc.write_image(data, w, h, ct)
        .map_err(|source| StudioError::Image {
            path: path.to_path_buf(),
            source,
        })?;
    bw.flush().map_err(io_err(path))
}

fn frame_name(k: usize) -> String {
    format!("{k:06}.png")
}

/// The track the sensor reports for the anatomical `joints` of a body
/// with rig `rig` ([`super::sensor::report`]: Kinect SDK proportions,
/// sides swapped when turned away, hidden joints INFERRED).
pub fn track_of(joints: &[[Vec3; JOINT_COUNT]], clips: &[u32], fps: u32, rig: &Rig) -> Track {
    let mut t = Track::default();
    for (k, (j, c)) in joints.iter().zip(clips).enumerate() {
        t.push(
            *c,
            super::sensor::report(k as f64 * 1000.0 / f64::from(fps), j, rig),
        );
    }
    t
}

fn camera_toml(k: &Intrinsics) -> String {
    format!(
        "[camera]\nwidth = {}\nheight = {}\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\n",
        k.width, k.height, k.fx, k.fy, k.cx, k.cy
    )
}

fn toml_str(s: &str) -> String {
    let mut o = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if c.is_control() => o.push_str(&format!("\\u{:04X}", c as u32)),
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn write_text(path: &Path, text: &str) -> Result<(), StudioError> {
    crate::skeleton::track::write_atomic(path, text.as_bytes()).map_err(io_err(path))
}

struct FrameStats {
    coverage: f32,
    render_s: f64,
    encode_s: f64,
}

fn hem_radii(prep: &Prepared) -> Vec<f32> {
    match &prep.cloth {
        Some((c, snaps)) => snaps
            .iter()
            .zip(&prep.joints)
            .map(|(s, j)| c.hem_radius(s, j))
            .collect(),
        None => Vec::new(),
    }
}

/// Renders a garment capture into `out` (layout in the module docs).
/// `progress(done, total)` is called from worker threads as frames finish.
pub fn render_capture(
    spec: &CaptureSpec,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CaptureSummary, StudioError> {
    check_size(spec.width, spec.height, spec.fps, spec.frames)?;
    spec.body.validate().map_err(StudioError::Param)?;
    spec.render.validate().map_err(StudioError::Param)?;
    spec.faults.validate().map_err(StudioError::Param)?;
    let rig = spec.body.rig();
    let perf = Performance::with_travel(&spec.motions, &rig, spec.seed, spec.travel)?;
    let n = spec
        .frames
        .unwrap_or_else(|| perf.frame_count(f64::from(spec.fps)));
    let prep = prepare(perf, Some(spec.garment), n, spec.fps);
    prepare_dir(out, &["frames", "alpha"])?;
    let k = camera(spec.width, spec.height);
    let bg = backdrop(&k, spec.key, spec.seed);
    let light = light_map(&k, spec.faults.light_falloff, spec.seed);
    let bg: Vec<f32> = bg
        .iter()
        .enumerate()
        .map(|(i, v)| v * light[i / 3])
        .collect();
    let look = BodyLook::suit(spec.key.rgb());
    let done = AtomicUsize::new(0);
    let t0 = Instant::now();
    let spill = (spec.faults.spill > 0.0 && spec.faults.spill_radius_px > 0).then_some((
        spec.key.rgb(),
        spec.faults.spill,
        spec.faults.spill_radius_px,
    ));
    let stats: Vec<FrameStats> = (0..n)
        .into_par_iter()
        .map_init(
            || FrameRenderer::new(k, spec.render.clone()),
            |fr, i| -> Result<FrameStats, StudioError> {
                let t = thread_cpu_s();
                let cloth = prep.cloth.as_ref().map(|(c, s)| (c, s[i].as_slice()));
                fr.frame(
                    &prep.joints[i],
                    &spec.body,
                    &look,
                    Some((spec.garment, cloth)),
                    &bg,
                    &light,
                    spill,
                    spec.faults.noise_sigma,
                    spec.seed,
                    i as u64,
                );
                let render_s = thread_cpu_s() - t;
                let t = thread_cpu_s();
                let name = frame_name(i);
                write_png(
                    &out.join("frames").join(&name),
                    &fr.rgb,
                    k.width,
                    k.height,
                    true,
                )?;
                write_png(
                    &out.join("alpha").join(&name),
                    &fr.garment_alpha,
                    k.width,
                    k.height,
                    false,
                )?;
                let cov = fr.garment_alpha.iter().map(|&a| u64::from(a)).sum::<u64>() as f32
                    / (255.0 * fr.garment_alpha.len() as f32);
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, n);
                Ok(FrameStats {
                    coverage: cov,
                    render_s,
                    encode_s: thread_cpu_s() - t,
                })
            },
        )
        .collect::<Result<_, _>>()?;
    let render_wall_s = t0.elapsed().as_secs_f64();
    track_of(&prep.joints, &prep.clips, spec.fps, &rig).write_csv(&out.join("skeleton.csv"))?;
    let toml = format!(
        "# fitmirror synthetic garment capture\n{}\n[capture]\nkey = {}\ngarment = {}\ndisplay_name = {}\nseed = {}\nfps = {}\n",
        camera_toml(&k),
        toml_str(spec.key.name()),
        toml_str(spec.garment.name()),
        toml_str(spec.garment.display_name()),
        spec.seed,
        spec.fps
    );
    write_text(&out.join("capture.toml"), &toml)?;
    Ok(summary(out, &prep, &stats, render_wall_s, spec.fps))
}

fn summary(
    out: &Path,
    prep: &Prepared,
    stats: &[FrameStats],
    render_wall_s: f64,
    fps: u32,
) -> CaptureSummary {
    let n = stats.len().max(1) as f64;
    CaptureSummary {
        dir: out.to_path_buf(),
        frames: stats.len(),
        clips: prep.clips.iter().copied().max().map_or(0, |c| c + 1),
        duration_s: stats.len() as f64 / f64::from(fps),
        simulate_s: prep.simulate_s,
        render_wall_s,
        render_ms_per_frame: stats.iter().map(|s| s.render_s).sum::<f64>() * 1000.0 / n,
        encode_ms_per_frame: stats.iter().map(|s| s.encode_s).sum::<f64>() * 1000.0 / n,
        garment_coverage: stats.iter().map(|s| s.coverage).collect(),
        hem_radius_m: hem_radii(prep),
    }
}

/// Renders a shopper recording into `out` (layout in the module docs):
/// frames of the shopper in plain clothes, the noisy skeleton, the clean
/// one, and with `with_garment` the ground truth.
pub fn render_shopper(
    spec: &ShopperSpec,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<CaptureSummary, StudioError> {
    check_size(spec.width, spec.height, spec.fps, spec.frames)?;
    spec.body.validate().map_err(StudioError::Param)?;
    spec.render.validate().map_err(StudioError::Param)?;
    spec.noise.validate().map_err(StudioError::Param)?;
    check((0.0..=40.0).contains(&spec.camera_noise_sigma), || {
        format!(
            "camera_noise_sigma = {} is outside 0..=40",
            spec.camera_noise_sigma
        )
    })?;
    let rig = spec.body.rig();
    let perf = Performance::with_travel(&spec.motions, &rig, spec.seed, spec.travel)?;
    let n = spec
        .frames
        .unwrap_or_else(|| perf.frame_count(f64::from(spec.fps)));
    let prep = prepare(perf, spec.with_garment, n, spec.fps);
    let mut dirs = vec!["frames"];
    if spec.with_garment.is_some() {
        dirs.extend(["truth", "truth_alpha"]);
    }
    prepare_dir(out, &dirs)?;
    let k = camera(spec.width, spec.height);
    let bg = room(&k, spec.seed);
    let look = BodyLook::plain(&spec.body);
    let done = AtomicUsize::new(0);
    let t0 = Instant::now();
    let stats: Vec<FrameStats> = (0..n)
        .into_par_iter()
        .map_init(
            || FrameRenderer::new(k, spec.render.clone()),
            |fr, i| -> Result<FrameStats, StudioError> {
                let name = frame_name(i);
                let t = thread_cpu_s();
                fr.frame(
                    &prep.joints[i],
                    &spec.body,
                    &look,
                    None,
                    &bg,
                    &[],
                    None,
                    spec.camera_noise_sigma,
                    spec.seed,
                    i as u64,
                );
                let mut render_s = thread_cpu_s() - t;
                let t = thread_cpu_s();
                write_png(
                    &out.join("frames").join(&name),
                    &fr.rgb,
                    k.width,
                    k.height,
                    true,
                )?;
                let mut encode_s = thread_cpu_s() - t;
                let mut cov = 0.0;
                if let Some(g) = spec.with_garment {
                    let t = thread_cpu_s();
                    let cloth = prep.cloth.as_ref().map(|(c, s)| (c, s[i].as_slice()));
                    fr.frame(
                        &prep.joints[i],
                        &spec.body,
                        &look,
                        Some((g, cloth)),
                        &bg,
                        &[],
                        None,
                        spec.camera_noise_sigma,
                        spec.seed,
                        i as u64,
                    );
                    render_s += thread_cpu_s() - t;
                    let t = thread_cpu_s();
                    write_png(
                        &out.join("truth").join(&name),
                        &fr.rgb,
                        k.width,
                        k.height,
                        true,
                    )?;
                    write_png(
                        &out.join("truth_alpha").join(&name),
                        &fr.garment_alpha,
                        k.width,
                        k.height,
                        false,
                    )?;
                    encode_s += thread_cpu_s() - t;
                    cov = fr.garment_alpha.iter().map(|&a| u64::from(a)).sum::<u64>() as f32
                        / (255.0 * fr.garment_alpha.len() as f32);
                }
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, n);
                Ok(FrameStats {
                    coverage: cov,
                    render_s,
                    encode_s,
                })
            },
        )
        .collect::<Result<_, _>>()?;
    let render_wall_s = t0.elapsed().as_secs_f64();
    let clean = track_of(&prep.joints, &prep.clips, spec.fps, &rig);
    clean.write_csv(&out.join("truth_skeleton.csv"))?;
    let mut noisy = clean;
    super::noise::apply(&mut noisy.frames, &spec.noise, spec.seed);
    noisy.write_csv(&out.join("skeleton.csv"))?;
    let mut toml = format!(
        "# fitmirror synthetic shopper recording\n{}\n[shopper]\nseed = {}\nfps = {}\nheight_m = {:?}\nwidth = {:?}\n",
        camera_toml(&k),
        spec.seed,
        spec.fps,
        spec.body.height_m,
        spec.body.width
    );
    if let Some(g) = spec.with_garment {
        toml.push_str(&format!(
            "garment = {}\ndisplay_name = {}\n",
            toml_str(g.name()),
            toml_str(g.display_name())
        ));
    }
    write_text(&out.join("capture.toml"), &toml)?;
    Ok(summary(out, &prep, &stats, render_wall_s, spec.fps))
}
