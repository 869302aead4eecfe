//! Ingest: turns a capture folder (frames, skeleton track, optional masks,
//! `capture.toml`; layout in docs/capture-layout.md) into a `.garment` file.
//!
//! Frames are decoded, keyed (or masked), cropped and their skeletons
//! projected in parallel on a rayon pool of `jobs` threads, in chunks, and
//! written in capture order by one [`GarmentWriter`]. Every bad input (a
//! missing or unreadable frame, a frame of another size, a non-finite or
//! unprojectable joint, frame and track counts that differ) is an error
//! naming the frame; with `skip_bad` the frame is dropped and reported
//! instead, and the clip it was in is split there: the frames after it
//! start a new database clip (a fresh id above every track clip id) at
//! `index_in_clip` 0. The database's clip rule
//! ([`is_clip_step`](crate::transfer::is_clip_step)) has no gaps, because
//! the motion features and the DP count frames back through a clip by
//! its indices; a gap would make them read a frame that is not there.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;

use super::key::{self, KeyColour, KeyError, KeyParams, Source};
use super::{DbError, FrameMeta, GarmentMeta, GarmentWriter, Matte, WriteOptions, WriteSummary};
use crate::skeleton::{Intrinsics, JOINT_COUNT, Joint, Skeleton, Track, TrackError};

/// Ingest parameters (defaults documented on each field).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BuildParams {
    /// Keying parameters.
    pub key: KeyParams,
    /// Dimensions of the PCA payload; 0 = none (16).
    pub pca_dims: u32,
    /// Worker threads; 0 = one per CPU (0).
    pub jobs: u32,
    /// Drop bad frames and report them instead of failing (false).
    pub skip_bad: bool,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            key: KeyParams::default(),
            pca_dims: 16,
            jobs: 0,
            skip_bad: false,
        }
    }
}

impl BuildParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        self.key
            .validate()
            .map_err(|e| crate::util::param::ParamError {
                msg: format!("key.{}", e.msg),
                ..e.within("key")
            })?;
        if self.pca_dims > crate::transfer::POSE_DIM as u32 {
            return Err(crate::util::param::ParamError::new(
                "pca_dims",
                format!(
                    "pca_dims = {} must be at most {}",
                    self.pca_dims,
                    crate::transfer::POSE_DIM
                ),
            ));
        }
        if self.jobs > 256 {
            return Err(crate::util::param::ParamError::new(
                "jobs",
                format!("jobs = {} must be at most 256", self.jobs),
            ));
        }
        Ok(())
    }
}

/// What to build from and where to.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildInputs {
    /// Folder of frame images (PNG or JPEG), taken in name order.
    pub frames_dir: PathBuf,
    /// The skeleton track (one row per frame).
    pub skeleton: PathBuf,
    /// Optional folder of per-frame masks named like the frames (`.png`).
    pub masks_dir: Option<PathBuf>,
    pub out: PathBuf,
    pub name: String,
    pub display_name: String,
    /// Capture intrinsics; `None` = Kinect v1 defaults scaled to the frames.
    pub intrinsics: Option<Intrinsics>,
    /// Creation time written into the file.
    pub created_unix_s: i64,
}

/// What is wrong with one frame.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error("cannot read")]
    Read(#[source] image::ImageError),
    #[error("is {got_w}x{got_h}, the capture is {want_w}x{want_h}")]
    Size {
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
    #[error("has no skeleton row (the track has {rows} rows)")]
    NoSkeleton { rows: usize },
    #[error("image is missing (the track has a row for it)")]
    NoImage,
    #[error("joint {joint} has a non-finite coordinate ({file}:{line})")]
    NonFinite {
        joint: &'static str,
        file: PathBuf,
        line: usize,
    },
    #[error("joint {joint} is at or behind the camera plane")]
    BehindCamera { joint: &'static str },
    #[error("keying failed")]
    Key(#[source] KeyError),
    #[error("mask {}: cannot read", path.display())]
    MaskRead {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("mask {} is {got_w}x{got_h}, the frame is {want_w}x{want_h}", path.display())]
    MaskSize {
        path: PathBuf,
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
}

/// Why a build failed.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("{}: {op}", path.display())]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: no PNG or JPEG frames", dir.display())]
    NoFrames { dir: PathBuf },
    #[error("skeleton track")]
    Track(#[source] TrackError),
    #[error("frame {index} ({})", path.display())]
    Frame {
        index: usize,
        path: PathBuf,
        #[source]
        source: FrameError,
    },
    #[error("every frame was bad ({skipped} skipped); nothing to write")]
    AllSkipped { skipped: usize },
    #[error("invalid build parameters: {0}")]
    Params(crate::util::param::ParamError),
    #[error("build threads")]
    Jobs(#[source] rayon::ThreadPoolBuildError),
    #[error("writing the database")]
    Db(#[source] DbError),
}

/// A frame left out by `skip_bad`, with why.
#[derive(Debug)]
pub struct Skipped {
    pub index: usize,
    pub path: PathBuf,
    pub error: FrameError,
}

/// What a build did.
#[derive(Debug)]
pub struct BuildReport {
    pub summary: WriteSummary,
    pub skipped: Vec<Skipped>,
    pub key: Option<KeyColour>,
    pub seconds: f64,
    /// Frames ingested per second (written and skipped, over the whole run).
    pub fps: f64,
}

/// The frame image of each capture position: when every file name's stem
/// is a number (`000123.png`), the number is the position, so a missing
/// file is a gap that names its frame; otherwise name order.
pub fn frame_slots(files: Vec<PathBuf>) -> Vec<Option<PathBuf>> {
    let nums: Option<Vec<u64>> = files
        .iter()
        .map(|p| p.file_stem()?.to_str()?.parse::<u64>().ok())
        .collect();
    match nums {
        Some(nums) if nums.iter().all(|&n| n < 10 * files.len() as u64 + 1000) => {
            let len = nums.iter().max().map_or(0, |&m| m as usize + 1);
            let mut slots = vec![None; len];
            for (p, n) in files.into_iter().zip(nums) {
                slots[n as usize] = Some(p);
            }
            slots
        }
        _ => files.into_iter().map(Some).collect(),
    }
}

/// Lists frame images (`.png`, `.jpg`, `.jpeg`, any case) in name order.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, BuildError> {
    let rd = std::fs::read_dir(dir).map_err(|source| BuildError::Io {
        path: dir.to_path_buf(),
        op: "read frame folder",
        source,
    })?;
    let mut v = Vec::new();
    for e in rd {
        let e = e.map_err(|source| BuildError::Io {
            path: dir.to_path_buf(),
            op: "read frame folder",
            source,
        })?;
        let p = e.path();
        let ext = p
            .extension()
            .and_then(|x| x.to_str())
            .map(|x| x.to_ascii_lowercase());
        if matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) {
            v.push(p);
        }
    }
    v.sort();
    if v.is_empty() {
        return Err(BuildError::NoFrames {
            dir: dir.to_path_buf(),
        });
    }
    Ok(v)
}

/// Track rows with a non-finite coordinate: (row, joint, line). The track
/// reader turns those joints into not-tracked ones; ingest refuses them
/// instead, since a capture should never have them.
fn non_finite_rows(text: &str) -> Vec<(usize, &'static str, usize)> {
    let mut out = Vec::new();
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((_, header)) = lines.next() else {
        return out;
    };
    let cols: Vec<Option<&'static str>> = header
        .split(',')
        .map(|c| {
            let c = c.trim();
            let (j, comp) = c.rsplit_once('.')?;
            if comp == "state" {
                return None;
            }
            Joint::from_name(j).map(|j| j.name())
        })
        .collect();
    for (row, (li, line)) in lines.enumerate() {
        for (f, col) in line.split(',').zip(&cols) {
            if let (Some(j), Ok(v)) = (col, f.trim().parse::<f64>())
                && !v.is_finite()
            {
                out.push((row, *j, li + 1));
                break;
            }
        }
    }
    out
}

struct Prepared {
    meta: FrameMeta,
    crop: crate::imaging::RgbaImage,
    key: Option<KeyColour>,
}

/// Decodes `path` into `buf` (reused: no allocation once it has grown to
/// a frame's size, for 8-bit RGB and RGBA images); returns width, height
/// and channels (3 or 4).
fn load_rgb_into(path: &Path, buf: &mut Vec<u8>) -> Result<(u32, u32, usize), image::ImageError> {
    use image::ImageDecoder as _;
    let dec = image::ImageReader::open(path)
        .map_err(image::ImageError::IoError)?
        .with_guessed_format()
        .map_err(image::ImageError::IoError)?
        .into_decoder()?;
    let (w, h) = dec.dimensions();
    let channels = match dec.color_type() {
        image::ColorType::Rgb8 => 3,
        image::ColorType::Rgba8 => 4,
        _ => {
            let rgb = image::DynamicImage::from_decoder(dec)?.into_rgb8();
            buf.clear();
            buf.extend_from_slice(rgb.as_raw());
            return Ok((w, h, 3));
        }
    };
    let len = usize::try_from(dec.total_bytes()).unwrap_or(usize::MAX);
    buf.clear();
    buf.resize(len, 0);
    dec.read_image(buf)?;
    Ok((w, h, channels))
}

/// One ingest worker's reusable buffers: the decoded frame, the keyer's
/// working buffers, which hold the keyed full frame (so that a frame
/// allocates only its crop).
struct Scratch {
    rgb: Vec<u8>,
    key: key::KeyScratch,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch {
        rgb: Vec::new(),
        key: key::KeyScratch::default(),
    });
}

#[allow(clippy::too_many_arguments)]
fn prepare(
    index: usize,
    path: &Path,
    skel: (&Skeleton, u32, u32),
    bad_joint: Option<FrameError>,
    mask: Option<PathBuf>,
    k: &Intrinsics,
    params: &BuildParams,
) -> Result<Prepared, FrameError> {
    let (s, clip, index_in_clip) = skel;
    if let Some(e) = bad_joint {
        return Err(e);
    }
    let mut j2 = [[0f32; 2]; JOINT_COUNT];
    for (j, (o, p)) in j2.iter_mut().zip(&s.joints).enumerate() {
        if s.states[j].is_usable() {
            *o = k.project(*p).ok_or(FrameError::BehindCamera {
                joint: Joint::ALL[j].name(),
            })?;
        }
    }
    SCRATCH.with(|cell| {
        let mut guard = cell.borrow_mut();
        let scratch = &mut *guard;
        prepare_with(
            index,
            path,
            (s, clip, index_in_clip),
            j2,
            mask,
            k,
            params,
            scratch,
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn prepare_with(
    index: usize,
    path: &Path,
    (s, clip, index_in_clip): (&Skeleton, u32, u32),
    j2: [[f32; 2]; JOINT_COUNT],
    mask: Option<PathBuf>,
    k: &Intrinsics,
    params: &BuildParams,
    scratch: &mut Scratch,
) -> Result<Prepared, FrameError> {
    let Scratch {
        rgb: data,
        key: key_scratch,
    } = scratch;
    let (w, h, channels) = load_rgb_into(path, data).map_err(FrameError::Read)?;
    if (w, h) != (k.width, k.height) {
        return Err(FrameError::Size {
            got_w: w,
            got_h: h,
            want_w: k.width,
            want_h: k.height,
        });
    }
    let src = Source {
        width: w,
        height: h,
        channels,
        data: &data[..],
    };
    let (origin, crop, key) = match mask {
        Some(mp) => {
            let m = image::ImageReader::open(&mp)
                .map_err(image::ImageError::IoError)
                .and_then(|r| r.with_guessed_format().map_err(image::ImageError::IoError))
                .and_then(|r| r.decode())
                .map_err(|source| FrameError::MaskRead {
                    path: mp.clone(),
                    source,
                })?
                .into_luma8();
            if m.dimensions() != (w, h) {
                return Err(FrameError::MaskSize {
                    path: mp,
                    got_w: m.width(),
                    got_h: m.height(),
                    want_w: w,
                    want_h: h,
                });
            }
            let full = key::apply_mask(&src, m.as_raw()).map_err(FrameError::Key)?;
            let (origin, crop) = key::crop_to_garment(&full, params.key.margin_px);
            (origin, crop, None)
        }
        None => {
            let (kc, _, origin, crop) =
                key::key_and_crop(&src, &params.key, key_scratch, params.key.margin_px)
                    .map_err(FrameError::Key)?;
            (origin, crop, Some(kc))
        }
    };
    Ok(Prepared {
        meta: FrameMeta {
            clip,
            index_in_clip,
            skeleton: *s,
            joints_2d: j2,
            origin,
            source_frame: index as u32,
        },
        crop,
        key,
    })
}

/// Database clip and index of each written frame: the track's clip runs,
/// split wherever a frame of a run was not written.
struct ClipSplitter<'a> {
    track_clips: &'a [u32],
    track_index: &'a [u32],
    /// The last written frame: (track row, database clip, database index).
    last: Option<(usize, u32, u32)>,
    /// The next fresh clip id (above every track clip id).
    fresh: u32,
}

impl<'a> ClipSplitter<'a> {
    fn new(track_clips: &'a [u32], track_index: &'a [u32]) -> Self {
        ClipSplitter {
            track_clips,
            track_index,
            last: None,
            fresh: track_clips.iter().max().map_or(0, |&c| c.saturating_add(1)),
        }
    }

    /// True when track rows `a < b` are in the same run of the track.
    fn same_run(&self, a: usize, b: usize) -> bool {
        self.track_clips[a] == self.track_clips[b]
            && (a + 1..=b)
                .all(|r| self.track_index[r] != 0 && self.track_clips[r] == self.track_clips[a])
    }

    /// Places track row `row` (rows are placed in increasing order, only
    /// those written): (clip, index_in_clip).
    fn place(&mut self, row: usize) -> (u32, u32) {
        let placed = match self.last {
            Some((r, c, i)) if r + 1 == row && self.same_run(r, row) => (c, i + 1),
            Some((r, _, _)) if self.same_run(r, row) => {
                // Frames between r and row were skipped: split the run.
                let c = self.fresh;
                self.fresh = self.fresh.saturating_add(1);
                (c, 0)
            }
            _ => (self.track_clips[row], 0),
        };
        self.last = Some((row, placed.0, placed.1));
        placed
    }
}

enum Progress {
    Bar(indicatif::ProgressBar),
    Lines { total: usize, next: usize },
    Quiet,
}

impl Progress {
    fn new(total: usize, show: bool) -> Progress {
        if !show {
            Progress::Quiet
        } else if std::io::stderr().is_terminal() {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} frames {per_sec} eta {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            Progress::Bar(bar)
        } else {
            Progress::Lines { total, next: 0 }
        }
    }

    fn set(&mut self, done: usize) {
        match self {
            Progress::Bar(b) => b.set_position(done as u64),
            Progress::Lines { total, next } => {
                if done >= *next {
                    eprintln!("db build: {done}/{total} frames");
                    *next = done + (*total / 20).max(1);
                }
            }
            Progress::Quiet => {}
        }
    }

    fn finish(&mut self) {
        if let Progress::Bar(b) = self {
            b.finish_and_clear();
        }
    }
}

/// Builds a garment file. `progress` shows a bar on a terminal and plain
/// lines otherwise.
pub fn build(
    inputs: &BuildInputs,
    params: &BuildParams,
    progress: bool,
) -> Result<BuildReport, BuildError> {
    params.validate().map_err(BuildError::Params)?;
    let t0 = Instant::now();
    let frames = frame_slots(list_frames(&inputs.frames_dir)?);
    let text = std::fs::read_to_string(&inputs.skeleton).map_err(|source| BuildError::Io {
        path: inputs.skeleton.clone(),
        op: "read skeleton track",
        source,
    })?;
    let track = Track::parse_at(&text, &inputs.skeleton).map_err(BuildError::Track)?;
    let mut bad_rows: Vec<Option<(&'static str, usize)>> = vec![None; track.len()];
    for (row, joint, line) in non_finite_rows(&text) {
        if let Some(slot) = bad_rows.get_mut(row) {
            *slot = Some((joint, line));
        }
    }
    // Index within the clip, counted over the whole track.
    let mut index_in_clip = Vec::with_capacity(track.len());
    for (i, c) in track.clips.iter().enumerate() {
        let idx = if i > 0 && track.clips[i - 1] == *c {
            index_in_clip[i - 1] + 1
        } else {
            0
        };
        index_in_clip.push(idx);
    }
    let k = match inputs.intrinsics {
        Some(k) => k,
        None => {
            let (index, first) = frames
                .iter()
                .enumerate()
                .find_map(|(i, p)| Some((i, p.as_ref()?)))
                .ok_or(BuildError::NoFrames {
                    dir: inputs.frames_dir.clone(),
                })?;
            let d = image::image_dimensions(first).map_err(|source| BuildError::Frame {
                index,
                path: first.clone(),
                source: FrameError::Read(source),
            })?;
            Intrinsics::default().scaled_to(d.0, d.1)
        }
    };
    let total = frames.len().max(track.len());
    let matte = if inputs.masks_dir.is_some() {
        Matte::Masks
    } else {
        match params.key.key {
            KeyColour::Green => Matte::Green,
            _ => Matte::Blue,
        }
    };
    let meta = GarmentMeta {
        name: inputs.name.clone(),
        display_name: inputs.display_name.clone(),
        intrinsics: k,
        matte,
        created_unix_s: inputs.created_unix_s,
    };
    let mut writer = GarmentWriter::create(
        &inputs.out,
        meta,
        WriteOptions {
            pca_dims: params.pca_dims,
        },
        total.min(u32::MAX as usize / 2) as u32,
    )
    .map_err(BuildError::Db)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(params.jobs as usize)
        .build()
        .map_err(BuildError::Jobs)?;
    let mut clips = ClipSplitter::new(&track.clips, &index_in_clip);
    let chunk = 8 * pool.current_num_threads().max(1);
    let mut skipped = Vec::new();
    let mut key_used: Option<KeyColour> = None;
    let mut bar = Progress::new(total, progress);
    let mut start = 0;
    while start < total {
        let end = (start + chunk).min(total);
        let results: Vec<(usize, Result<Prepared, FrameError>)> = pool.install(|| {
            (start..end)
                .into_par_iter()
                .map(|i| {
                    let r = match frames.get(i).and_then(Option::as_ref) {
                        None => Err(FrameError::NoImage),
                        Some(_) if i >= track.len() => {
                            Err(FrameError::NoSkeleton { rows: track.len() })
                        }
                        Some(p) => {
                            let mask = inputs.masks_dir.as_ref().map(|d| {
                                let stem = p.file_stem().unwrap_or_default();
                                d.join(stem).with_extension("png")
                            });
                            let bad = bad_rows[i].map(|(joint, line)| FrameError::NonFinite {
                                joint,
                                file: inputs.skeleton.clone(),
                                line,
                            });
                            prepare(
                                i,
                                p,
                                (&track.frames[i], track.clips[i], index_in_clip[i]),
                                bad,
                                mask,
                                &k,
                                params,
                            )
                        }
                    };
                    (i, r)
                })
                .collect()
        });
        for (i, r) in results {
            let path = frames
                .get(i)
                .cloned()
                .flatten()
                .unwrap_or_else(|| inputs.frames_dir.join(format!("{i:06}.png")));
            match r {
                Ok(mut p) => {
                    if key_used.is_none() {
                        key_used = p.key;
                    }
                    (p.meta.clip, p.meta.index_in_clip) = clips.place(i);
                    writer
                        .push(&p.meta, p.crop.view())
                        .map_err(BuildError::Db)?;
                }
                Err(error) if params.skip_bad => skipped.push(Skipped {
                    index: i,
                    path,
                    error,
                }),
                Err(source) => {
                    bar.finish();
                    return Err(BuildError::Frame {
                        index: i,
                        path,
                        source,
                    });
                }
            }
        }
        start = end;
        bar.set(start);
    }
    bar.finish();
    if writer.is_empty() {
        return Err(BuildError::AllSkipped {
            skipped: skipped.len(),
        });
    }
    let summary = writer.finish().map_err(BuildError::Db)?;
    let seconds = t0.elapsed().as_secs_f64();
    Ok(BuildReport {
        summary,
        skipped,
        key: key_used,
        seconds,
        fps: total as f64 / seconds.max(1e-9),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbered_frames_keep_their_positions() {
        let p = |s: &str| PathBuf::from(format!("f/{s}"));
        let slots = frame_slots(vec![p("000000.png"), p("000002.png"), p("000003.jpg")]);
        assert_eq!(
            slots,
            vec![
                Some(p("000000.png")),
                None,
                Some(p("000002.png")),
                Some(p("000003.jpg"))
            ]
        );
        let named = frame_slots(vec![p("a.png"), p("b.png")]);
        assert_eq!(named, vec![Some(p("a.png")), Some(p("b.png"))]);
        // An absurd number falls back to name order instead of a huge table.
        let odd = frame_slots(vec![p("0.png"), p("99999999.png")]);
        assert_eq!(odd.len(), 2);
    }

    #[test]
    fn finds_non_finite_rows() {
        let mut t = Track::default();
        for i in 0..3 {
            t.push(
                0,
                Skeleton::tracked(i as f64, [[0.1, 0.2, 2.0]; JOINT_COUNT]),
            );
        }
        let csv = t.to_csv();
        let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
        lines[2] = lines[2].replacen(",0.200000,", ",nan,", 1);
        let text = format!("# comment\n{}", lines.join("\n"));
        let bad = non_finite_rows(&text);
        assert_eq!(bad, vec![(1, "HipCenter", 4)]);
        assert!(non_finite_rows(&csv).is_empty());
        assert!(BuildParams::default().validate().is_ok());
        let p = BuildParams {
            pca_dims: 99,
            ..BuildParams::default()
        };
        assert!(p.validate().unwrap_err().msg.contains("pca_dims"));
    }
}
