//! `fitmirror eval real`: the mirror on real skeleton recordings, scored
//! without ground truth.
//!
//! Every track (by default every recording under `../shared/data/kinect`)
//! goes through the daemon's [`Pipeline`] with each of the demo's garments
//! over the neutral camera, and every frame that shows a garment is scored
//! against the shopper's own skeleton (what the garment was fitted to):
//!
//! - coverage: the share of the shopper's torso (the shoulders-hips
//!   quadrilateral projected into the image, shrunk 15 % towards its
//!   centre) covered by garment pixels (alpha at least one half);
//! - spill: the share of garment pixels farther than 0.6 shoulder widths
//!   from every bone of the shopper (the shoulder width is the track's
//!   median 3D width, in pixels at the shopper's depth, so a turned
//!   shopper does not shrink it);
//! - a frame is *good* with coverage >= 0.85 and spill <= 0.10;
//! - yaw error (the shown frame's torso yaw against the shopper's), the
//!   relative scale step between consecutive placed frames, grid cells
//!   mended by the fold fix-up and any left on screen, the hold rate
//!   while the shopper moves (the shown database frame repeats although
//!   the joints moved more than [`MOVING_MM`] in a frame), jumps per
//!   second, and the frames hidden because the torso was not tracked.
//!
//! Contact sheets (`OUT/sheet-<garment>-<track>.png`, one per track and
//! garment) show evenly spaced output frames with the shopper's skeleton
//! drawn over them and the frame's figures underneath. Judge those before
//! the numbers.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::Serialize;

use crate::config::Config;
use crate::hw::SkeletonSource;
use crate::hw::replay::{NeutralColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions};
use crate::hw::{ColourSource, SkeletonFrame};
use crate::imaging::RgbaImage;
use crate::imaging::garment_render::GarmentLayer;
use crate::imaging::text::{TextPainter, TextStyle};
use crate::kiosk::pipeline::{FrameReport, Pipeline, open_garments};
use crate::skeleton::{JOINT_COUNT, Joint, JointState, Skeleton};

/// Where the real recordings live, relative to the project root.
pub const DEFAULT_DATA: &str = "../shared/data/kinect";

/// A shopper moves in a frame when the mean displacement of their tracked
/// joints (relative to HipCenter) is above this, mm.
pub const MOVING_MM: f32 = 8.0;

/// Torso coverage a good frame reaches.
pub const GOOD_COVERAGE: f32 = 0.85;
/// Spill a good frame stays under.
pub const GOOD_SPILL: f32 = 0.10;

/// Arguments of `fitmirror eval real`.
#[derive(Debug, clap::Args)]
pub struct RealArgs {
    /// Skeleton tracks (any format `fitmirror track` reads); default:
    /// every track file under ../shared/data/kinect.
    pub tracks: Vec<PathBuf>,
    /// Print the JSON report on stdout instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Output folder: contact sheets and report.json.
    #[arg(long, default_value = "eval-out/real")]
    pub out: PathBuf,
    /// Configuration (default: the demo's, whose garments are rendered on
    /// first use).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Frames on each contact sheet (0: no sheets).
    #[arg(long, default_value_t = 12)]
    pub sheet_frames: usize,
    /// Also write the overall table as markdown into this file.
    #[arg(long)]
    pub publish: Option<PathBuf>,
}

/// Figures of one track with one garment (or of all, summed).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RealScore {
    pub track: String,
    pub garment: String,
    /// Frames read from the track.
    pub frames: u64,
    /// Frames that showed a garment.
    pub garment_frames: u64,
    /// Garment frames with coverage >= 0.85 and spill <= 0.10.
    pub good: u64,
    /// Frames whose torso quadrilateral was scored (not degenerate).
    pub scored: u64,
    pub coverage_mean: f64,
    pub spill_mean: f64,
    /// Frames with a decision hidden because the torso was not tracked.
    pub hidden: u64,
    /// Share of decisions with a yaw error <= 20 degrees.
    pub yaw_within_20: f64,
    pub yaw_err_p95_deg: f64,
    /// 99th percentile of |scale_i / scale_(i-1) - 1|.
    pub scale_step_p99: f64,
    /// Grid cells mended by the fold fix-up, and left folded on screen.
    pub folds_mended: u64,
    pub folds_left: u64,
    /// Moving frames whose database frame repeated the previous one, over
    /// moving frames.
    pub hold_rate_moving: f64,
    pub jumps_per_s: f64,
    /// Decisions that fell back to a neutral frame (out of repertoire).
    pub fallbacks: u64,
    /// Median and 95th percentile of D of the decisions, mm.
    pub d_median_mm: f64,
    pub d_p95_mm: f64,
    #[serde(skip)]
    yaw_errs: Vec<f32>,
    #[serde(skip)]
    steps: Vec<f32>,
    #[serde(skip)]
    ds: Vec<f32>,
    #[serde(skip)]
    moving: u64,
    #[serde(skip)]
    held_moving: u64,
    #[serde(skip)]
    jumps: u64,
    #[serde(skip)]
    cov_sum: f64,
    #[serde(skip)]
    spill_sum: f64,
}

impl RealScore {
    /// Share of garment frames that are good.
    pub fn good_share(&self) -> f64 {
        if self.garment_frames == 0 {
            0.0
        } else {
            self.good as f64 / self.garment_frames as f64
        }
    }

    fn absorb(&mut self, o: &RealScore) {
        self.frames += o.frames;
        self.garment_frames += o.garment_frames;
        self.good += o.good;
        self.scored += o.scored;
        self.hidden += o.hidden;
        self.folds_mended += o.folds_mended;
        self.folds_left += o.folds_left;
        self.fallbacks += o.fallbacks;
        self.yaw_errs.extend_from_slice(&o.yaw_errs);
        self.steps.extend_from_slice(&o.steps);
        self.ds.extend_from_slice(&o.ds);
        self.moving += o.moving;
        self.held_moving += o.held_moving;
        self.jumps += o.jumps;
        self.cov_sum += o.cov_sum;
        self.spill_sum += o.spill_sum;
    }

    fn finish(&mut self, fps: f64) {
        let q = |v: &mut Vec<f32>, p: f64| -> f64 {
            if v.is_empty() {
                return 0.0;
            }
            v.sort_by(f32::total_cmp);
            let i = ((v.len() - 1) as f64 * p).round() as usize;
            f64::from(v[i])
        };
        self.yaw_within_20 = if self.yaw_errs.is_empty() {
            0.0
        } else {
            self.yaw_errs.iter().filter(|&&e| e <= 20.0).count() as f64 / self.yaw_errs.len() as f64
        };
        self.yaw_err_p95_deg = q(&mut self.yaw_errs, 0.95);
        self.scale_step_p99 = q(&mut self.steps, 0.99);
        self.d_median_mm = q(&mut self.ds, 0.5);
        self.d_p95_mm = q(&mut self.ds, 0.95);
        self.hold_rate_moving = if self.moving == 0 {
            0.0
        } else {
            self.held_moving as f64 / self.moving as f64
        };
        self.jumps_per_s = if self.frames == 0 {
            0.0
        } else {
            self.jumps as f64 / (self.frames as f64 / fps)
        };
        if self.scored > 0 {
            self.coverage_mean = self.cov_sum / self.scored as f64;
            self.spill_mean = self.spill_sum / self.scored as f64;
        }
    }
}

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct RealReport {
    pub tracks: Vec<RealScore>,
    /// Per garment over every track, then everything.
    pub overall: Vec<RealScore>,
}

/// Every track file under `dir` ([`crate::skeleton::formats::is_track_file_name`]), sorted.
pub fn find_tracks(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("{}: cannot list", d.display()))? {
            let p = e
                .with_context(|| format!("{}: cannot list", d.display()))?
                .path();
            if p.is_dir() {
                stack.push(p);
            } else if crate::skeleton::formats::is_track_file_name(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Point-in-polygon (even-odd).
fn inside(poly: &[[f32; 2]], x: f32, y: f32) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + n - 1) % n]);
        if (a[1] > y) != (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0] {
            c = !c;
        }
    }
    c
}

fn seg_dist2(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (x, y) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    x * x + y * y
}

#[inline]
fn alpha_at(layer: &GarmentLayer, x: u32, y: u32) -> u8 {
    let img = &layer.image;
    img.data[(y as usize * img.width as usize + x as usize) * 4 + 3]
}

/// Coverage of the shrunk torso quadrilateral (`None` when degenerate).
pub fn torso_coverage(
    layer: &GarmentLayer,
    uv: &[[f32; 2]; JOINT_COUNT],
    st: &[JointState; JOINT_COUNT],
) -> Option<f32> {
    let quad_j = [
        Joint::ShoulderLeft,
        Joint::ShoulderRight,
        Joint::HipRight,
        Joint::HipLeft,
    ];
    if !quad_j.iter().all(|j| st[j.index()].is_usable()) {
        return None;
    }
    let mut q = quad_j.map(|j| uv[j.index()]);
    let c = [
        q.iter().map(|p| p[0]).sum::<f32>() / 4.0,
        q.iter().map(|p| p[1]).sum::<f32>() / 4.0,
    ];
    for p in q.iter_mut() {
        p[0] = c[0] + 0.85 * (p[0] - c[0]);
        p[1] = c[1] + 0.85 * (p[1] - c[1]);
    }
    let area = 0.5
        * (0..4)
            .map(|i| {
                let (a, b) = (q[i], q[(i + 1) % 4]);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum::<f32>()
            .abs();
    if area < 100.0 {
        return None;
    }
    let (w, h) = (layer.image.width, layer.image.height);
    let x0 = q
        .iter()
        .map(|p| p[0])
        .fold(f32::MAX, f32::min)
        .floor()
        .max(0.0) as u32;
    let x1 = (q.iter().map(|p| p[0]).fold(f32::MIN, f32::max).ceil() as u32).min(w);
    let y0 = q
        .iter()
        .map(|p| p[1])
        .fold(f32::MAX, f32::min)
        .floor()
        .max(0.0) as u32;
    let y1 = (q.iter().map(|p| p[1]).fold(f32::MIN, f32::max).ceil() as u32).min(h);
    let (mut n, mut covered) = (0u32, 0u32);
    for y in y0..y1 {
        for x in x0..x1 {
            if inside(&q, x as f32, y as f32) {
                n += 1;
                covered += (alpha_at(layer, x, y) >= 128) as u32;
            }
        }
    }
    (n > 0).then(|| covered as f32 / n as f32)
}

/// Bones drawn and used for spill: every parent-child pair.
fn bones() -> impl Iterator<Item = (usize, usize)> {
    Joint::ALL
        .iter()
        .filter_map(|j| j.parent().map(|p| (p.index(), j.index())))
}

/// Share of garment pixels (alpha >= 1/2) farther than `reach_px` from
/// every usable bone; `None` without garment pixels.
pub fn spill(
    layer: &GarmentLayer,
    uv: &[[f32; 2]; JOINT_COUNT],
    st: &[JointState; JOINT_COUNT],
    reach_px: f32,
) -> Option<f32> {
    if layer.is_empty() {
        return None;
    }
    let segs: Vec<([f32; 2], [f32; 2])> = bones()
        .filter(|&(a, b)| st[a].is_usable() && st[b].is_usable())
        .map(|(a, b)| (uv[a], uv[b]))
        .collect();
    let r2 = reach_px * reach_px;
    let b = layer.bbox;
    let (mut n, mut out) = (0u32, 0u32);
    // Every second pixel each way: the share, not the count, matters.
    for y in (b[1]..b[3].min(layer.image.height)).step_by(2) {
        for x in (b[0]..b[2].min(layer.image.width)).step_by(2) {
            if alpha_at(layer, x, y) < 128 {
                continue;
            }
            n += 1;
            let p = [x as f32, y as f32];
            if !segs.iter().any(|&(a, c)| seg_dist2(p, a, c) <= r2) {
                out += 1;
            }
        }
    }
    (n > 0).then(|| out as f32 / n as f32)
}

/// Median 3D shoulder width of a track, metres.
fn track_shoulder_m(frames: &[Skeleton]) -> f32 {
    let mut w: Vec<f32> = frames
        .iter()
        .filter(|s| {
            s.state(Joint::ShoulderLeft) == JointState::Tracked
                && s.state(Joint::ShoulderRight) == JointState::Tracked
        })
        .map(|s| s.distance(Joint::ShoulderLeft, Joint::ShoulderRight))
        .filter(|v| v.is_finite() && *v > 0.1)
        .collect();
    if w.is_empty() {
        return 0.35;
    }
    w.sort_by(f32::total_cmp);
    w[w.len() / 2]
}

fn mean_motion_mm(a: &Skeleton, b: &Skeleton) -> Option<f32> {
    let (ra, rb) = (a.joint(Joint::HipCenter), b.joint(Joint::HipCenter));
    let (mut s, mut n) = (0.0f32, 0);
    for j in 1..JOINT_COUNT {
        if a.states[j].is_usable() && b.states[j].is_usable() {
            let d: f32 = (0..3)
                .map(|k| ((a.joints[j][k] - ra[k]) - (b.joints[j][k] - rb[k])).powi(2))
                .sum::<f32>()
                .sqrt();
            s += d;
            n += 1;
        }
    }
    (n > 0).then(|| 1000.0 * s / n as f32)
}

fn f64s(p: [f32; 2]) -> [f64; 2] {
    [f64::from(p[0]), f64::from(p[1])]
}

/// The shopper's skeleton over a frame: tracked bones green, inferred
/// yellow, joints as white dots.
pub fn draw_skeleton(
    img: &mut RgbaImage,
    uv: &[[f32; 2]; JOINT_COUNT],
    st: &[JointState; JOINT_COUNT],
) {
    for (a, b) in bones() {
        if st[a].is_usable() && st[b].is_usable() {
            let c = if st[a] == JointState::Tracked && st[b] == JointState::Tracked {
                [40, 230, 60, 255]
            } else {
                [250, 220, 40, 255]
            };
            super::plot::line(img, f64s(uv[a]), f64s(uv[b]), c);
        }
    }
    for j in 0..JOINT_COUNT {
        if st[j].is_usable() {
            super::plot::line(img, f64s(uv[j]), f64s(uv[j]), [255, 255, 255, 255]);
        }
    }
}

/// One frame kept for a contact sheet.
struct SheetFrame {
    image: image::RgbaImage,
}

/// Tile size on a contact sheet (3:4, the shopper cropped out of the frame).
const TILE: (u32, u32) = (240, 320);

fn sheet_tile(pipeline: &mut Pipeline, rep: &FrameReport, frame: u64, caption: &str) -> SheetFrame {
    let mut img = pipeline.composed().clone();
    let (w, h) = (img.width, img.height);
    // The crop: the shopper's joints with a margin, 3:4, at least 180 px wide.
    let mut crop = [0u32, 0, w, h];
    if let Some((uv, st)) = &rep.shopper_2d {
        draw_skeleton(&mut img, uv, st);
        let pts: Vec<[f32; 2]> = (0..JOINT_COUNT)
            .filter(|&j| st[j].is_usable())
            .map(|j| uv[j])
            .collect();
        if !pts.is_empty() {
            let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
            for p in &pts {
                for a in 0..2 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
            let ch = ((hi[1] - lo[1]) * 1.3)
                .max((hi[0] - lo[0]) * 1.3 * 4.0 / 3.0)
                .max(240.0);
            let ch = ch.min(h as f32);
            let cw = (ch * 3.0 / 4.0).min(w as f32);
            let x0 = (c[0] - cw / 2.0).clamp(0.0, w as f32 - cw) as u32;
            let y0 = (c[1] - ch / 2.0).clamp(0.0, h as f32 - ch) as u32;
            crop = [x0, y0, x0 + cw as u32, y0 + ch as u32];
        }
    }
    let straight = img.to_straight_image();
    let part = image::imageops::crop_imm(
        &straight,
        crop[0],
        crop[1],
        crop[2] - crop[0],
        crop[3] - crop[1],
    )
    .to_image();
    let tile =
        image::imageops::resize(&part, TILE.0, TILE.1, image::imageops::FilterType::Triangle);
    let mut t = RgbaImage::from_straight_image(&tile);
    let style = TextStyle {
        scale: 1,
        padding: 3,
        line_gap: 2,
        ..TextStyle::default()
    };
    let text = format!("#{frame} {caption}");
    TextPainter::new(false).draw(&mut t, &text, 29, 2, 2, &style);
    SheetFrame {
        image: t.to_straight_image(),
    }
}

fn write_sheet(path: &Path, tiles: &[SheetFrame]) -> anyhow::Result<()> {
    if tiles.is_empty() {
        return Ok(());
    }
    let (tw, th) = (tiles[0].image.width(), tiles[0].image.height());
    let cols = 4u32.min(tiles.len() as u32);
    let rows = (tiles.len() as u32).div_ceil(cols);
    let mut sheet = image::RgbaImage::from_pixel(cols * tw, rows * th, image::Rgba([0, 0, 0, 255]));
    for (k, t) in tiles.iter().enumerate() {
        let (c, r) = (k as u32 % cols, k as u32 / cols);
        image::imageops::overlay(&mut sheet, &t.image, (c * tw) as i64, (r * th) as i64);
    }
    let tmp = path.with_extension("png.tmp");
    sheet
        .save_with_format(&tmp, image::ImageFormat::Png)
        .with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot rename", path.display()))?;
    Ok(())
}

/// Runs one track with one garment.
fn run_track(
    cfg: &Config,
    track: &Path,
    garment_file: &Path,
    sheet_frames: usize,
    sheet: Option<&Path>,
) -> anyhow::Result<RealScore> {
    let mut cfg = cfg.clone();
    cfg.garment_files = vec![garment_file.to_path_buf()];
    let garments = open_garments(&cfg);
    anyhow::ensure!(
        !garments.is_empty(),
        "{}: cannot open",
        garment_file.display()
    );
    let gname = garments[0].db.name().to_string();
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let k = cfg.camera.intrinsics;
    let ext = cfg.camera.extrinsics;
    let mut pipeline = Pipeline::new(&cfg, garments, 0.0)?;
    let opts = ReplayOptions {
        paced: false,
        looping: true,
        ..ReplayOptions::default()
    };
    let mut colour = NeutralColour::grey(w, h, opts)?;
    let mut skel = ReplaySkeleton::open(
        track,
        TrackReplayOptions {
            paced: false,
            max_gap_ms: cfg.engagement.lost_after_ms(),
            ..TrackReplayOptions::default()
        },
    )
    .with_context(|| format!("{}: cannot read", track.display()))?;
    // The track's own skeletons, for the shoulder width and the motion, as
    // the replay plays them (indices are pipeline frames).
    let skels: Vec<Skeleton> = skel.track().frames.clone();
    let shoulder_m = track_shoulder_m(&skels);
    let total = skels.len().max(1) as u64;
    let every = (total / sheet_frames.max(1) as u64).max(1);

    let mut img = RgbaImage::new(w, h);
    let mut frame = SkeletonFrame::default();
    let mut sc = RealScore {
        track: track
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default(),
        garment: gname,
        ..RealScore::default()
    };
    let mut prev_scale: Option<f32> = None;
    let mut prev_db: Option<u32> = None;
    let mut tiles = Vec::new();
    let mut t = 0u64;
    let wait = std::time::Duration::from_millis(0);
    while skel.poll(&mut frame, wait)? {
        if colour.next_frame(&mut img, wait)?.is_none() {
            break;
        }
        let rep = pipeline.step(&img, &frame, frame.t_ms, true);
        sc.frames += 1;
        if rep.hidden {
            sc.hidden += 1;
        }
        if let Some(d) = rep.decision {
            sc.yaw_errs.push(d.yaw_err_deg);
            sc.ds.push(d.d_mm);
            sc.fallbacks += d.fallback as u64;
            if d.new_run && prev_db.is_some() {
                sc.jumps += 1;
            }
            // The decision is for input frame `input_index` (M behind).
            let i = d.input_index as usize;
            if i >= 1
                && i < skels.len()
                && let Some(m) = mean_motion_mm(&skels[i], &skels[i - 1])
                && m > MOVING_MM
            {
                sc.moving += 1;
                sc.held_moving += (prev_db == Some(d.db_frame)) as u64;
            }
            prev_db = Some(d.db_frame);
        }
        if let Some(r) = rep.render {
            if r.placed {
                if let Some(p) = prev_scale {
                    sc.steps.push((r.scale / p - 1.0).abs());
                }
                prev_scale = Some(r.scale);
            }
            sc.folds_mended += u64::from(r.folds);
            sc.folds_left += u64::from(r.folds_left);
        }
        let layer = pipeline.shown_layer();
        let mut caption = String::new();
        if !layer.is_empty()
            && let Some((uv, st)) = &rep.shopper_2d
        {
            sc.garment_frames += 1;
            let idx = rep.decision.map_or(0, |d| d.input_index as usize);
            let z = skels
                .get(idx)
                .and_then(|s| {
                    let hc = s.joint(Joint::HipCenter);
                    s.state(Joint::HipCenter)
                        .is_usable()
                        .then(|| ext.apply(hc)[2])
                })
                .unwrap_or(2.5)
                .max(0.5);
            let reach = 0.6 * shoulder_m * k.fx / z;
            let cov = torso_coverage(layer, uv, st);
            let sp = spill(layer, uv, st, reach).unwrap_or(0.0);
            if let Some(c) = cov {
                sc.scored += 1;
                sc.cov_sum += f64::from(c);
                sc.spill_sum += f64::from(sp);
            }
            let good = cov.is_none_or(|c| c >= GOOD_COVERAGE) && sp <= GOOD_SPILL;
            sc.good += good as u64;
            caption = format!(
                "cov {} spill {:.2} yaw {:.0} s {:.2} db {}{}",
                cov.map_or("-".to_string(), |c| format!("{c:.2}")),
                sp,
                rep.decision.map_or(0.0, |d| d.yaw_err_deg),
                rep.render.map_or(0.0, |r| r.scale),
                rep.decision.map_or(0, |d| d.db_frame),
                if rep.decision.is_some_and(|d| d.fallback) {
                    " fb"
                } else {
                    ""
                },
            );
        }
        if sheet.is_some()
            && sheet_frames > 0
            && t % every == every / 2
            && tiles.len() < sheet_frames
        {
            let cap = if caption.is_empty() {
                "no garment".to_string()
            } else {
                caption
            };
            tiles.push(sheet_tile(&mut pipeline, &rep, t, &cap));
        }
        t += 1;
    }
    if let Some(p) = sheet {
        write_sheet(p, &tiles)?;
    }
    Ok(sc)
}

fn table(rows: &[RealScore]) -> String {
    let mut s = String::from(
        "| track | garment | frames | garment frames | good | coverage | spill | yaw <= 20 | yaw p95 | scale step p99 | folds mended / left | hold while moving | jumps/s | fallbacks | hidden | D median mm |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {:.1} % | {:.3} | {:.3} | {:.1} % | {:.1} | {:.2} % | {} / {} | {:.1} % | {:.2} | {} | {} | {:.0} |\n",
            r.track,
            r.garment,
            r.frames,
            r.garment_frames,
            100.0 * r.good_share(),
            r.coverage_mean,
            r.spill_mean,
            100.0 * r.yaw_within_20,
            r.yaw_err_p95_deg,
            100.0 * r.scale_step_p99,
            r.folds_mended,
            r.folds_left,
            100.0 * r.hold_rate_moving,
            r.jumps_per_s,
            r.fallbacks,
            r.hidden,
            r.d_median_mm,
        ));
    }
    s
}

/// Evaluates `tracks` with every garment of `cfg`; sheets into `out`.
pub fn evaluate(
    cfg: &Config,
    tracks: &[PathBuf],
    out: &Path,
    sheet_frames: usize,
) -> anyhow::Result<RealReport> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let fps = 30.0;
    let mut rows = Vec::new();
    let mut per_garment: Vec<RealScore> = Vec::new();
    let mut all = RealScore {
        track: "all".into(),
        garment: "all".into(),
        ..RealScore::default()
    };
    for g in &cfg.garment_files {
        let mut sum = RealScore {
            track: "all".into(),
            ..RealScore::default()
        };
        for t in tracks {
            let stem = t
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let gstem = g
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let sheet = out.join(format!("sheet-{gstem}-{stem}.png"));
            let mut sc = run_track(
                cfg,
                t,
                g,
                sheet_frames,
                (sheet_frames > 0).then_some(&*sheet),
            )?;
            sum.garment = sc.garment.clone();
            sum.absorb(&sc);
            all.absorb(&sc);
            sc.finish(fps);
            rows.push(sc);
        }
        sum.finish(fps);
        per_garment.push(sum);
    }
    all.finish(fps);
    per_garment.push(all);
    let report = RealReport {
        tracks: rows,
        overall: per_garment,
    };
    let json = serde_json::to_string_pretty(&report)?;
    crate::skeleton::track::write_atomic(&out.join("report.json"), json.as_bytes())
        .with_context(|| format!("{}: cannot write report.json", out.display()))?;
    Ok(report)
}

/// Entry point of `fitmirror eval real`.
pub fn run(a: &RealArgs) -> anyhow::Result<()> {
    let tracks = if a.tracks.is_empty() {
        let d = Path::new(DEFAULT_DATA);
        anyhow::ensure!(
            d.is_dir(),
            "{DEFAULT_DATA}: no real recordings here (run from the project root beside ../shared, or name the tracks)"
        );
        find_tracks(d)?
    } else {
        a.tracks.clone()
    };
    anyhow::ensure!(!tracks.is_empty(), "no track to evaluate");
    let cfg = crate::eval::demo::demo_garments(a.config.as_deref())?;
    let report = evaluate(&cfg, &tracks, &a.out, a.sheet_frames)?;
    let overall = table(&report.overall);
    if let Some(p) = &a.publish {
        crate::skeleton::track::write_atomic(p, overall.as_bytes())
            .with_context(|| format!("{}: cannot write", p.display()))?;
    }
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        crate::out!("{}\n{}", table(&report.tracks), overall);
        crate::outln!(
            "\n{} tracks x {} garments; contact sheets and report.json in {}",
            tracks.len(),
            cfg.garment_files.len(),
            a.out.display()
        );
    }
    Ok(())
}
