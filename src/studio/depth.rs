//! Depth recordings: what a Kinect v1 depth camera would see of a studio
//! shopper in an empty shop corner, with the sensor's faults, and the
//! ground-truth joints beside the frames.
//!
//! Layout (documented in `docs/capture-layout.md`, read by
//! [`crate::tracker::DepthRecording`] and `fitmirror replay --depth`):
//!
//! ```text
//! DIR/depth/000000.png     16-bit grey PNG, millimetres, 0 = no reading
//! DIR/depth.toml           [depth] intrinsics, fps, empty_frames, noise
//! DIR/truth_skeleton.csv   the noise-free joints, one row per depth frame
//!                          (all joints NOT_TRACKED while the room is empty)
//! ```
//!
//! The joints here are the body's anatomical ones (the tracker fits an
//! anatomical body and is scored against them), not the skeleton a Kinect
//! SDK would report that colour shoppers carry ([`super::sensor`]).
//!
//! The first `empty_frames` frames show the room without anybody (the
//! tracker learns its background from them), then the shopper's motion
//! plays. The scene: a floor at [`FLOOR_Y`], a back wall at [`WALL_Z`] and a
//! cabinet to one side, ray-cast exactly; the body is the studio's surface
//! ([`build_body`]) rasterised into a z-buffer at the output resolution.
//!
//! # The noise model (Kinect v1)
//!
//! * Depth is quantised in whole steps of the sensor's 11-bit disparity,
//!   `z = 1 / (d * -0.0030711016 + 3.3309495161)` m (the OpenKinect fit also
//!   used by [`crate::imaging::camera_formats`]), so the step grows with z squared
//!   (about 19 mm at 2.5 m). Gaussian noise of `disparity_sigma` steps is
//!   added before rounding: the depth noise therefore also grows with z².
//! * The projector sits [`PROJECTOR_BASELINE_M`] to one side of the IR
//!   camera (libfreenect's registration constant `dcmos_emitter_dist`,
//!   7.5 cm): background the projector cannot light behind a near object
//!   (its shadow, a band to the object's image-left here) has no reading.
//! * Pixels at depth discontinuities lose their reading with probability
//!   `edge_dropout`, any pixel with probability `speckle_dropout`, and
//!   nothing nearer than 0.4 m or farther than [`MAX_RANGE_M`] is read.
//! * Flying pixels: an edge pixel that keeps a reading gets, with
//!   probability `flying_pixels`, a depth between its own and its farthest
//!   neighbour's (the correlation window straddles both surfaces).
//! * Hair scatters the projector's pattern and dark fabric absorbs it:
//!   hair pixels lose their reading with probability `hair_dropout`, and
//!   body pixels of a dark material (luminance under 80 of 255) with up to
//!   `dark_dropout` (more the darker), in 3x3-pixel patches.
//!
//! The recording may also be taken with the sensor pitched down by
//! `tilt_deg` (the scene and the body seen through the rotated camera; the
//! ground truth is in the camera's frame, as a Kinect reports it), written
//! as a mirror image (`mirrored`, `u = cx + f x / z`; `depth.toml` says so),
//! in a furnished room ([`Room::Furnished`]: a side wall, a table, a chair,
//! stacked boxes, a tall shelf and a coat stand) and with a passer-by
//! walking across behind the shopper.
//!
//! Frames are rendered in parallel with one scratch set per worker; each
//! frame's randomness comes from the stream (seed, frame), so the bytes do
//! not depend on the thread count.

use std::path::Path;

use rayon::prelude::*;

use super::StudioError;
use super::body::{BodyLook, BodyParams, FLOOR_Y, build_body};
use super::mesh::MeshBuilder;
use super::motion::{MotionSpec, Performance};
use super::retarget::Travel;
pub use crate::hw::kinect::{MAX_RANGE_M, MIN_RANGE_M, PROJECTOR_BASELINE_M, depth_camera};
use crate::imaging::camera_formats::{DISPARITY_FIT_OFFSET, DISPARITY_FIT_SLOPE};
use crate::skeleton::{Intrinsics, JOINT_COUNT, Skeleton, Track, Vec3};
use crate::util::rng::Rng;

/// The back wall of the studio's shop corner, metres from the sensor.
pub const WALL_Z: f32 = 4.2;

/// The sensor faults of a depth recording.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthNoise {
    /// Gaussian noise before quantisation, in disparity steps (0..=3).
    pub disparity_sigma: f32,
    /// Chance that a pixel at a depth discontinuity has no reading (0..=1).
    pub edge_dropout: f32,
    /// Chance that any pixel has no reading (0..=0.2).
    pub speckle_dropout: f32,
    /// Simulate the projector's shadow.
    pub shadow: bool,
    /// Chance that an edge pixel with a reading reads between the two
    /// surfaces (0..=1).
    pub flying_pixels: f32,
    /// Chance that a hair pixel has no reading (0..=1).
    pub hair_dropout: f32,
    /// Chance that a patch of the darkest fabric has no reading (0..=1).
    pub dark_dropout: f32,
}

impl Default for DepthNoise {
    fn default() -> Self {
        DepthNoise {
            disparity_sigma: 0.5,
            edge_dropout: 0.5,
            speckle_dropout: 0.002,
            shadow: true,
            flying_pixels: 0.0,
            hair_dropout: 0.0,
            dark_dropout: 0.0,
        }
    }
}

impl DepthNoise {
    /// No faults at all (exact depth, still quantised to millimetres).
    pub fn none() -> DepthNoise {
        DepthNoise {
            disparity_sigma: 0.0,
            edge_dropout: 0.0,
            speckle_dropout: 0.0,
            shadow: false,
            flying_pixels: 0.0,
            hair_dropout: 0.0,
            dark_dropout: 0.0,
        }
    }

    /// Every Kinect v1 fault on: the default faults plus flying pixels at
    /// the edges, holes on hair and on dark clothes.
    pub fn kinect() -> DepthNoise {
        DepthNoise {
            flying_pixels: 0.3,
            hair_dropout: 0.6,
            dark_dropout: 0.5,
            ..DepthNoise::default()
        }
    }

    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(0.0..=3.0).contains(&self.disparity_sigma) {
            return Err(crate::util::param::ParamError::new(
                "disparity_sigma",
                format!(
                    "disparity_sigma = {} is outside 0..=3",
                    self.disparity_sigma
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.edge_dropout) {
            return Err(crate::util::param::ParamError::new(
                "edge_dropout",
                format!("edge_dropout = {} is outside 0..=1", self.edge_dropout),
            ));
        }
        if !(0.0..=0.2).contains(&self.speckle_dropout) {
            return Err(crate::util::param::ParamError::new(
                "speckle_dropout",
                format!(
                    "speckle_dropout = {} is outside 0..=0.2",
                    self.speckle_dropout
                ),
            ));
        }
        for (name, v) in [
            ("flying_pixels", self.flying_pixels),
            ("hair_dropout", self.hair_dropout),
            ("dark_dropout", self.dark_dropout),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(crate::util::param::ParamError::new(
                    name,
                    format!("{name} = {v} is outside 0..=1"),
                ));
            }
        }
        Ok(())
    }
}

/// A depth recording request.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthSpec {
    pub motions: Vec<MotionSpec>,
    /// Frames of motion (`None`: the motions once).
    pub frames: Option<usize>,
    /// Frames of the empty room before the shopper appears.
    pub empty_frames: usize,
    pub seed: u64,
    pub body: BodyParams,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    pub noise: DepthNoise,
    /// Shift of the shopper from the studio's standing spot, metres (x, z).
    pub offset_m: [f32; 2],
    /// BVH root travel (default: kept, fitted into the engagement zone).
    pub travel: Travel,
    /// The room around the shopper.
    pub room: Room,
    /// The sensor pitched down by this much, degrees (-15..=15).
    pub tilt_deg: f32,
    /// Write the frames as mirror images (`u = cx + f x / z`).
    pub mirrored: bool,
    /// Somebody walks across behind the shopper (about 4 m from the
    /// sensor), from the first frame on.
    pub passer_by: bool,
}

/// The room of a depth recording.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Room {
    /// The floor, the back wall and a cabinet.
    #[default]
    Plain,
    /// Also a side wall, a table, a chair, stacked boxes, a tall shelf and
    /// a coat stand (the boxes and the chair inside the engagement zone).
    Furnished,
}

/// The boxes (min, max corners, metres, the studio's frame) of `room`.
pub fn room_boxes(room: Room) -> &'static [([f32; 3], [f32; 3])] {
    const F: f32 = FLOOR_Y;
    const PLAIN: [([f32; 3], [f32; 3]); 1] = [([0.95, F, 3.3], [1.45, F + 1.05, WALL_Z])];
    const FURNISHED: [([f32; 3], [f32; 3]); 15] = [
        ([0.95, F, 3.3], [1.45, F + 1.05, WALL_Z]),
        // Side wall on the image's left (+x).
        ([1.9, F, 0.5], [2.1, F + 2.6, WALL_Z]),
        // Table: top and two leg panels.
        ([-1.5, F + 0.72, 2.1], [-0.85, F + 0.76, 2.9]),
        ([-1.48, F, 2.12], [-1.44, F + 0.72, 2.88]),
        ([-0.91, F, 2.12], [-0.87, F + 0.72, 2.88]),
        // Chair: seat, back, front legs.
        ([-1.25, F + 0.43, 1.6], [-0.85, F + 0.47, 2.0]),
        ([-1.25, F + 0.47, 1.96], [-0.85, F + 0.98, 2.0]),
        ([-1.25, F, 1.6], [-1.22, F + 0.43, 1.63]),
        ([-0.88, F, 1.6], [-0.85, F + 0.43, 1.63]),
        // Stacked boxes.
        ([0.8, F, 1.9], [1.25, F + 0.5, 2.35]),
        ([0.85, F + 0.5, 1.95], [1.2, F + 0.92, 2.3]),
        // Tall shelf.
        ([-1.9, F, 3.5], [-1.1, F + 1.95, 3.9]),
        // Coat stand: pole, hooks.
        ([1.05, F, 3.0], [1.09, F + 1.75, 3.04]),
        ([0.95, F + 1.6, 2.94], [1.19, F + 1.68, 3.1]),
        ([1.0, F, 2.95], [1.14, F + 0.03, 3.09]),
    ];
    match room {
        Room::Plain => &PLAIN,
        Room::Furnished => &FURNISHED,
    }
}

impl DepthSpec {
    /// Shopper preset 1 through `motions` at 320x240, 30 frames/s, after one
    /// second of empty room.
    pub fn new(motions: Vec<MotionSpec>) -> DepthSpec {
        DepthSpec {
            motions,
            frames: None,
            empty_frames: 30,
            seed: 1,
            body: BodyParams::shopper(1),
            width: 320,
            height: 240,
            fps: 30,
            noise: DepthNoise::default(),
            offset_m: [0.0, 0.0],
            travel: Travel::Zone,
            room: Room::Plain,
            tilt_deg: 0.0,
            mirrored: false,
            passer_by: false,
        }
    }
}

/// The direction in the studio's frame of the camera ray `d` of a sensor
/// pitched down by `tilt` radians.
#[inline]
fn camera_to_world(d: Vec3, tilt: f32) -> Vec3 {
    let (st, ct) = tilt.sin_cos();
    [d[0], d[1] * ct - d[2] * st, d[1] * st + d[2] * ct]
}

/// A point of the studio's frame in the frame of a sensor pitched down by
/// `tilt` radians (the inverse of `camera_to_world`).
#[inline]
pub fn world_to_camera(p: Vec3, tilt: f32) -> Vec3 {
    let (st, ct) = tilt.sin_cos();
    [p[0], p[1] * ct + p[2] * st, -p[1] * st + p[2] * ct]
}

/// Depth of the empty scene along the ray through pixel (u, v), metres.
fn scene_depth(k: &Intrinsics, u: f32, v: f32, room: Room, tilt: f32) -> f32 {
    // z = 1 along the camera ray: the ray parameter is the camera depth.
    let d = camera_to_world(k.unproject([u, v], 1.0), tilt);
    let mut z = if d[2] > 1e-6 { WALL_Z / d[2] } else { 1e3 };
    if d[1] < -1e-6 {
        z = z.min(FLOOR_Y / d[1]);
    }
    for (lo, hi) in room_boxes(room) {
        let mut t0 = 0.0f32;
        let mut t1 = f32::INFINITY;
        for a in 0..3 {
            if d[a].abs() < 1e-9 {
                if 0.0 < lo[a] || 0.0 > hi[a] {
                    t1 = -1.0;
                }
                continue;
            }
            let (ta, tb) = (lo[a] / d[a], hi[a] / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t1 >= t0 && t0 > 0.0 {
            z = z.min(t0);
        }
    }
    z
}

/// The depth of the empty scene, metres per pixel.
pub fn scene(k: &Intrinsics) -> Vec<f32> {
    scene_of(k, Room::Plain, 0.0)
}

/// The depth of the empty `room` seen by a sensor pitched down by
/// `tilt_deg`, metres per pixel.
pub fn scene_of(k: &Intrinsics, room: Room, tilt_deg: f32) -> Vec<f32> {
    let (w, h) = (k.width as usize, k.height as usize);
    let t = tilt_deg.to_radians();
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = scene_depth(k, x as f32, y as f32, room, t);
        }
    }
    out
}

/// Per-worker scratch of the depth renderer.
pub struct DepthRenderer {
    k: Intrinsics,
    mb: MeshBuilder,
    /// Ideal depth of the last frame, metres (scene where no body).
    pub z: Vec<f32>,
    /// The last frame as the sensor reports it, millimetres (0 = none).
    pub mm: Vec<u16>,
    /// Depth of the empty scene, metres.
    pub scene: Vec<f32>,
    /// What each pixel shows: 0 the room, 1 hair, 2 other body surface.
    kind: Vec<u8>,
    /// Luminance of the body surface at each pixel (0..255).
    lum: Vec<u8>,
}

impl DepthRenderer {
    /// Scratch for camera `k`.
    pub fn new(k: Intrinsics) -> DepthRenderer {
        DepthRenderer::with_room(k, Room::Plain, 0.0)
    }

    /// Scratch for camera `k` in `room`, the sensor pitched down by
    /// `tilt_deg` (joints given to [`DepthRenderer::frame`] are then in the
    /// camera's frame).
    pub fn with_room(k: Intrinsics, room: Room, tilt_deg: f32) -> DepthRenderer {
        let n = k.width as usize * k.height as usize;
        DepthRenderer {
            k,
            mb: MeshBuilder::default(),
            z: vec![0.0; n],
            mm: vec![0; n],
            scene: scene_of(&k, room, tilt_deg),
            kind: vec![0; n],
            lum: vec![0; n],
        }
    }

    /// The camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.k
    }

    /// Renders one frame: the body at `joints` (or nobody) with `noise`
    /// from the stream (`seed`, `frame`) into [`DepthRenderer::mm`].
    pub fn frame(
        &mut self,
        joints: Option<&[Vec3; JOINT_COUNT]>,
        body: &BodyParams,
        noise: &DepthNoise,
        seed: u64,
        frame: u64,
    ) {
        self.frame_with(joints, body, None, noise, seed, frame);
    }

    /// As [`DepthRenderer::frame`], with somebody else (`other`: joints
    /// and body) in the room too.
    pub fn frame_with(
        &mut self,
        joints: Option<&[Vec3; JOINT_COUNT]>,
        body: &BodyParams,
        other: Option<(&[Vec3; JOINT_COUNT], &BodyParams)>,
        noise: &DepthNoise,
        seed: u64,
        frame: u64,
    ) {
        self.z.copy_from_slice(&self.scene);
        self.kind.fill(0);
        let mut hairs = [None; 2];
        if joints.is_some() || other.is_some() {
            self.mb.clear();
            if let Some(j) = joints {
                build_body(&mut self.mb, j, &body.rig(), &BodyLook::plain(body));
                hairs[0] = Some(body.hair);
            }
            if let Some((j, b)) = other {
                build_body(&mut self.mb, j, &b.rig(), &BodyLook::plain(b));
                hairs[1] = Some(b.hair);
            }
            self.rasterise(hairs);
        }
        self.sensor(noise, seed, frame);
    }

    /// Z-buffers the mesh's triangles into `self.z` (nearest wins), with
    /// each pixel's kind (hair: a material of one of the `hairs` colours)
    /// and luminance.
    fn rasterise(&mut self, hairs: [Option<[u8; 3]>; 2]) {
        let k = self.k;
        let (w, h) = (k.width as i32, k.height as i32);
        for (ti, t) in self.mb.tris.iter().enumerate() {
            let m = self
                .mb
                .tri_mat
                .get(ti)
                .and_then(|&m| self.mb.materials.get(m as usize));
            let (kind, lum) = match m {
                Some(m) => {
                    let c = m.a;
                    let l = (0.299 * f32::from(c[0])
                        + 0.587 * f32::from(c[1])
                        + 0.114 * f32::from(c[2])) as u8;
                    (if hairs.contains(&Some(c)) { 1u8 } else { 2 }, l)
                }
                None => (2, 128),
            };
            let p = t.map(|i| self.mb.verts[i as usize].p);
            let (Some(a), Some(b), Some(c)) = (k.project(p[0]), k.project(p[1]), k.project(p[2]))
            else {
                continue;
            };
            let iz = [1.0 / p[0][2], 1.0 / p[1][2], 1.0 / p[2][2]];
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-9 {
                continue;
            }
            let x0 = (a[0].min(b[0]).min(c[0]).floor() as i32).max(0);
            let x1 = (a[0].max(b[0]).max(c[0]).ceil() as i32).min(w - 1);
            let y0 = (a[1].min(b[1]).min(c[1]).floor() as i32).max(0);
            let y1 = (a[1].max(b[1]).max(c[1]).ceil() as i32).min(h - 1);
            for y in y0..=y1 {
                for x in x0..=x1 {
                    let (px, py) = (x as f32, y as f32);
                    let w0 = ((b[0] - px) * (c[1] - py) - (b[1] - py) * (c[0] - px)) / area;
                    let w1 = ((c[0] - px) * (a[1] - py) - (c[1] - py) * (a[0] - px)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let inv = w0 * iz[0] + w1 * iz[1] + w2 * iz[2];
                    let i = (y * w + x) as usize;
                    if inv > 0.0 && 1.0 / inv < self.z[i] {
                        self.z[i] = 1.0 / inv;
                        self.kind[i] = kind;
                        self.lum[i] = lum;
                    }
                }
            }
        }
    }

    /// Applies the Kinect faults to `self.z` into `self.mm`.
    fn sensor(&mut self, noise: &DepthNoise, seed: u64, frame: u64) {
        let (w, h) = (self.k.width as usize, self.k.height as usize);
        let fb = self.k.fx * PROJECTOR_BASELINE_M;
        let mut rng = Rng::new(seed, 0xDE97, frame);
        for y in 0..h {
            let row = &self.z[y * w..(y + 1) * w];
            // Projector column of each pixel: u - f b / z. A pixel is in the
            // projector's shadow when a pixel to its right maps to a column
            // at or left of its own (that nearer surface takes the light).
            let mut min_up = f32::INFINITY;
            for x in (0..w).rev() {
                let z = row[x];
                let up = x as f32 - fb / z;
                let shadowed = noise.shadow && up > min_up + 0.5;
                min_up = min_up.min(up);
                let edge = {
                    let n = [
                        (x > 0).then(|| row[x - 1]),
                        (x + 1 < w).then(|| row[x + 1]),
                        (y > 0).then(|| self.z[(y - 1) * w + x]),
                        (y + 1 < h).then(|| self.z[(y + 1) * w + x]),
                    ];
                    n.iter().flatten().any(|&q| (q - z).abs() > 0.06 * z)
                };
                let r1 = rng.uniform();
                let r2 = rng.uniform();
                let g = rng.normal();
                // Draws for the optional faults only when they are on, so
                // that the default faults keep their random stream.
                let r3 = if noise.hair_dropout > 0.0 {
                    rng.uniform()
                } else {
                    1.0
                };
                let fly = noise.flying_pixels > 0.0 && edge && rng.uniform() < noise.flying_pixels;
                let i = y * w + x;
                let surface = match self.kind[i] {
                    1 => r3 < noise.hair_dropout,
                    2 if self.lum[i] < 80 => {
                        // Patches: one draw per 3x3 block and frame.
                        let mut pr = Rng::new(seed ^ 0xDA2C, frame, ((y / 3) * w + x / 3) as u64);
                        let dark = f32::from(80 - self.lum[i]) / 60.0;
                        pr.uniform() < noise.dark_dropout * dark.min(1.0)
                    }
                    _ => false,
                };
                let drop = shadowed
                    || surface
                    || (edge && r1 < noise.edge_dropout)
                    || r2 < noise.speckle_dropout
                    || !(MIN_RANGE_M..=MAX_RANGE_M).contains(&z);
                // A flying pixel: between this surface and the farthest
                // neighbour's.
                let z = if fly {
                    let n = [
                        (x > 0).then(|| row[x - 1]),
                        (x + 1 < w).then(|| row[x + 1]),
                        (y > 0).then(|| self.z[(y - 1) * w + x]),
                        (y + 1 < h).then(|| self.z[(y + 1) * w + x]),
                    ];
                    let far = n
                        .iter()
                        .flatten()
                        .copied()
                        .max_by(|a, b| (a - z).abs().total_cmp(&(b - z).abs()))
                        .unwrap_or(z);
                    z + (far - z) * rng.uniform()
                } else {
                    z
                };
                self.mm[i] = if drop {
                    0
                } else {
                    let d = (1.0 / f64::from(z) - DISPARITY_FIT_OFFSET) / DISPARITY_FIT_SLOPE;
                    let d = (d + f64::from(g * noise.disparity_sigma)).round();
                    let zq = if noise.disparity_sigma > 0.0 {
                        1.0 / (d * DISPARITY_FIT_SLOPE + DISPARITY_FIT_OFFSET)
                    } else {
                        f64::from(z)
                    };
                    (zq * 1000.0).round().clamp(0.0, 65535.0) as u16
                };
            }
        }
    }
}

/// What a depth run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthSummary {
    pub frames: usize,
    pub empty_frames: usize,
    pub wall_s: f64,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StudioError + '_ {
    move |source| StudioError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a 16-bit grey PNG.
pub fn write_png16(path: &Path, data: &[u16], w: u32, h: u32) -> Result<(), StudioError> {
    let img =
        image::ImageBuffer::<image::Luma<u16>, &[u16]>::from_raw(w, h, data).ok_or_else(|| {
            StudioError::Invalid(format!("{}: buffer does not match {w}x{h}", path.display()))
        })?;
    img.save(path).map_err(|source| StudioError::Image {
        path: path.to_path_buf(),
        source,
    })
}

/// The ground-truth joints of a depth recording: `empty_frames` rows of
/// nobody, then the motion (frame times from 0 at `fps`).
pub fn truth_track(
    joints: &[[Vec3; JOINT_COUNT]],
    clips: &[u32],
    empty_frames: usize,
    fps: u32,
) -> Track {
    let mut t = Track::default();
    let dt = 1000.0 / f64::from(fps);
    for k in 0..empty_frames {
        t.push(
            0,
            Skeleton {
                t_ms: k as f64 * dt,
                ..Skeleton::default()
            },
        );
    }
    for (k, (j, c)) in joints.iter().zip(clips).enumerate() {
        t.push(*c, Skeleton::tracked((k + empty_frames) as f64 * dt, *j));
    }
    t
}

/// Renders a depth recording into `out` (layout in the module docs).
pub fn render_depth(
    spec: &DepthSpec,
    out: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<DepthSummary, StudioError> {
    let inv = |m: String| StudioError::Invalid(m);
    if !(32..=1280).contains(&spec.width) || !(24..=1024).contains(&spec.height) {
        return Err(inv(format!(
            "size {}x{} is outside 32x24..=1280x1024",
            spec.width, spec.height
        )));
    }
    if !(1..=120).contains(&spec.fps) || spec.empty_frames > 100_000 {
        return Err(inv(
            "fps must be 1..=120, empty_frames at most 100000".into()
        ));
    }
    if spec
        .offset_m
        .iter()
        .any(|v| !v.is_finite() || v.abs() > 1.5)
    {
        return Err(inv("offset_m must be within +-1.5 m".into()));
    }
    if !(spec.tilt_deg.is_finite() && spec.tilt_deg.abs() <= 15.0) {
        return Err(inv("tilt_deg must be within +-15 degrees".into()));
    }
    spec.body.validate().map_err(StudioError::Param)?;
    spec.noise.validate().map_err(StudioError::Param)?;
    let t0 = std::time::Instant::now();
    let rig = spec.body.rig();
    let perf = Performance::with_travel(&spec.motions, &rig, spec.seed, spec.travel)?;
    let n = spec
        .frames
        .unwrap_or_else(|| perf.frame_count(f64::from(spec.fps)));
    let mut joints = Vec::with_capacity(n);
    let mut clips = Vec::with_capacity(n);
    let tilt = spec.tilt_deg.to_radians();
    for i in 0..n {
        let (mut j, c) = perf.sample(i as f64 / f64::from(spec.fps));
        for p in &mut j {
            p[0] += spec.offset_m[0];
            p[2] += spec.offset_m[1];
            *p = world_to_camera(*p, tilt);
        }
        joints.push(j);
        clips.push(c);
    }
    // The passer-by walks across at 4 m, 0.9 m/s, turned sideways, from
    // the image's one side to the other and back.
    let passer_body = BodyParams::shopper(spec.seed as u32 % 1000 + 500);
    let passer = if spec.passer_by {
        let walk = [MotionSpec::parse("walk-in-place").map_err(inv)?];
        let pp = Performance::new(&walk, &passer_body.rig(), spec.seed ^ 0x9A55)?;
        let total = spec.empty_frames + n;
        let mut v = Vec::with_capacity(total);
        for i in 0..total {
            let t = i as f64 / f64::from(spec.fps);
            let (mut j, _) = pp.sample(t % pp.duration().max(0.1));
            let span = 4.4;
            let s = (t * 0.9 / span) as f32;
            let phase = s - s.floor();
            let x = if (s as u32).is_multiple_of(2) {
                -2.2 + span as f32 * phase
            } else {
                2.2 - span as f32 * phase
            };
            let hc = j[0];
            for p in &mut j {
                // Turned a quarter: walking across the view.
                let (dx, dz) = (p[0] - hc[0], p[2] - hc[2]);
                p[0] = x + dz;
                p[2] = 4.0 - dx;
                *p = world_to_camera(*p, tilt);
            }
            v.push(j);
        }
        Some(v)
    } else {
        None
    };
    let dir = out.join("depth");
    std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
    for e in std::fs::read_dir(&dir).map_err(io_err(&dir))? {
        let e = e.map_err(io_err(&dir))?;
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.len() == 10
            && name.ends_with(".png")
            && name[..6].bytes().all(|b| b.is_ascii_digit())
        {
            std::fs::remove_file(e.path()).map_err(io_err(&e.path()))?;
        }
    }
    let k = depth_camera(spec.width, spec.height);
    let total = spec.empty_frames + n;
    let done = std::sync::atomic::AtomicUsize::new(0);
    (0..total).into_par_iter().try_for_each_init(
        || DepthRenderer::with_room(k, spec.room, spec.tilt_deg),
        |r, i| -> Result<(), StudioError> {
            let j = i.checked_sub(spec.empty_frames).map(|m| &joints[m]);
            let other = passer.as_ref().map(|v| (&v[i], &passer_body));
            r.frame_with(j, &spec.body, other, &spec.noise, spec.seed, i as u64);
            if spec.mirrored {
                for row in r.mm.chunks_exact_mut(k.width as usize) {
                    row.reverse();
                }
            }
            write_png16(&dir.join(format!("{i:06}.png")), &r.mm, k.width, k.height)?;
            progress(
                done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
                total,
            );
            Ok(())
        },
    )?;
    truth_track(&joints, &clips, spec.empty_frames, spec.fps)
        .write_csv(&out.join("truth_skeleton.csv"))?;
    let toml = format!(
        "# fitmirror synthetic depth recording (Kinect v1 model)\n[depth]\nwidth = {}\nheight = {}\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\nfps = {}\nempty_frames = {}\nseed = {}\nheight_m = {:?}\nmirrored = {}\ntilt_deg = {:?}\n\n[depth.noise]\n{}",
        k.width,
        k.height,
        k.fx,
        k.fy,
        k.cx,
        k.cy,
        spec.fps,
        spec.empty_frames,
        spec.seed,
        spec.body.height_m,
        spec.mirrored,
        spec.tilt_deg,
        toml::to_string(&spec.noise).unwrap_or_default()
    );
    let p = out.join("depth.toml");
    crate::skeleton::track::write_atomic(&p, toml.as_bytes()).map_err(io_err(&p))?;
    Ok(DepthSummary {
        frames: total,
        empty_frames: spec.empty_frames,
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::studio::motion::Pose;

    #[test]
    fn quantisation_step_grows_with_distance_squared() {
        let step = |z: f64| {
            let d = (1.0 / z - DISPARITY_FIT_OFFSET) / DISPARITY_FIT_SLOPE;
            1.0 / ((d.round() + 1.0) * DISPARITY_FIT_SLOPE + DISPARITY_FIT_OFFSET)
                - 1.0 / (d.round() * DISPARITY_FIT_SLOPE + DISPARITY_FIT_OFFSET)
        };
        let (a, b) = (step(1.25), step(2.5));
        assert!((b / a - 4.0).abs() < 0.4, "{a} {b}");
        assert!((0.012..0.025).contains(&b), "{b}");
    }

    #[test]
    fn body_is_nearer_than_the_room_and_casts_a_shadow() {
        let k = depth_camera(160, 120);
        let mut r = DepthRenderer::new(k);
        let body = BodyParams::shopper(1);
        let j = Pose::neutral(&body.rig()).joints(&body.rig());
        r.frame(Some(&j), &body, &DepthNoise::default(), 1, 0);
        let c = k.project(j[1]).unwrap();
        let i = c[1] as usize * 160 + c[0] as usize;
        let z = f32::from(r.mm[i]) / 1000.0;
        assert!((z - j[1][2]).abs() < 0.2, "spine depth {z}");
        // The shadow: holes just to the left of the torso on the wall row.
        let row = c[1] as usize;
        let mut x = c[0] as usize;
        while x > 0 && r.mm[row * 160 + x] != 0 && r.mm[row * 160 + x] < 3500 {
            x -= 1;
        }
        let holes = (x.saturating_sub(6)..=x)
            .filter(|&xx| r.mm[row * 160 + xx] == 0)
            .count();
        assert!(holes >= 2, "no shadow left of the body: {holes}");
        // Without noise the empty room is exact.
        r.frame(None, &body, &DepthNoise::none(), 1, 0);
        let wall = r.mm[60 * 160 + 80];
        assert!((i32::from(wall) - 4200).abs() <= 1, "{wall}");
    }
}
