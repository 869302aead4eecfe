//! Recording colour frames and skeletons from any [`ColourSource`] and
//! [`SkeletonSource`] into the capture layout that replays and the garment
//! database builder read: the technician captures a fault, the content
//! team a garment, with the same tool.
//!
//! # Capture layout
//!
//! ```text
//! DIR/frames/000000.png   colour frames, RGB8 PNG, numbered from 0
//! DIR/skeleton.csv        the project's track CSV: row i belongs to frame i
//! DIR/capture.toml        [camera] width height fx fy cx cy
//! ```
//!
//! Row i of `skeleton.csv` is the skeleton current when frame i arrived:
//! the newest skeleton frame whose time, counted from the first skeleton,
//! is not later than the colour frame's time counted from the first colour
//! frame (so two replays of equal rate pair one to one); its `t_ms` is the
//! colour frame's time. A frame without a skeleton yet, or whose skeleton
//! is older than [`STALE_SKELETON`] by the wall clock, gets a row of
//! not-tracked joints. With several bodies, the one with the most usable
//! joints is kept. Every row is in clip 0.
//!
//! Invariants: the output folder must be new or empty (a capture is never
//! mixed with another); `skeleton.csv` and `capture.toml` are written
//! atomically at the end, so a folder with both is complete. Recording is
//! not a kiosk hot path: PNG encoding allocates per frame.
//!
//! Must never: write a frame without its row or a row without its frame.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::{ColourSource, DeviceError, SkeletonFrame, SkeletonSource};
use crate::imaging::RgbaImage;
use crate::skeleton::{Intrinsics, Skeleton, Track, TrackError};

/// A skeleton older than this (wall clock) is not used for a frame.
pub const STALE_SKELETON: Duration = Duration::from_millis(250);
/// Recording stops when no colour frame arrived for this long (the source
/// ended or stalled).
pub const IDLE_STOP: Duration = Duration::from_secs(2);
/// Longest single wait for a colour frame.
const FRAME_WAIT: Duration = Duration::from_millis(20);

/// What went wrong recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {call} failed")]
    Io {
        path: PathBuf,
        call: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: output folder is not empty; refusing to mix captures")]
    NotEmpty { path: PathBuf },
    #[error("{path}: writing frame failed")]
    Png {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("colour source")]
    Colour(#[source] DeviceError),
    #[error("skeleton source")]
    Skeleton(#[source] DeviceError),
    #[error(transparent)]
    Track(#[from] TrackError),
    #[error("capture.toml")]
    Toml(#[source] toml::ser::Error),
    #[error("invalid record options: {0}")]
    Options(crate::util::param::ParamError),
}

/// How long and with which camera model to record.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordOptions {
    /// Recording length in seconds of source time.
    pub seconds: f64,
    /// Intrinsics of the colour camera; `None`: the Kinect v1 values scaled
    /// to the frame size.
    pub camera: Option<Intrinsics>,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            seconds: 10.0,
            camera: None,
        }
    }
}

impl RecordOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(self.seconds.is_finite() && self.seconds > 0.0 && self.seconds <= 24.0 * 3600.0) {
            return Err(crate::util::param::ParamError::new(
                "seconds",
                format!(
                    "seconds = {}: must be above 0 and at most a day",
                    self.seconds
                ),
            ));
        }
        Ok(())
    }
}

/// What a recording produced.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordSummary {
    pub frames: usize,
    /// Frames that had a current skeleton.
    pub frames_with_skeleton: usize,
    /// Source time covered, seconds.
    pub seconds: f64,
    /// True when the colour source stopped delivering before the time was up.
    pub ended_early: bool,
}

#[derive(serde::Serialize)]
struct CaptureToml {
    camera: Intrinsics,
}

/// Writes one capture folder.
pub struct Recorder {
    dir: PathBuf,
    opts: RecordOptions,
}

fn io<'a>(path: &'a Path, call: &'static str) -> impl FnOnce(std::io::Error) -> RecordError + 'a {
    move |source| RecordError::Io {
        path: path.to_path_buf(),
        call,
        source,
    }
}

impl Recorder {
    /// Prepares `dir` (created if absent; must be empty).
    pub fn new(dir: &Path, opts: RecordOptions) -> Result<Self, RecordError> {
        opts.validate().map_err(RecordError::Options)?;
        if dir.exists() {
            let mut rd = std::fs::read_dir(dir).map_err(io(dir, "read_dir"))?;
            if rd.next().is_some() {
                return Err(RecordError::NotEmpty {
                    path: dir.to_path_buf(),
                });
            }
        }
        let frames = dir.join("frames");
        std::fs::create_dir_all(&frames).map_err(io(&frames, "create_dir_all"))?;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            opts,
        })
    }

    /// Records until the source time reaches the configured length (or the
    /// colour source stops for [`IDLE_STOP`]).
    pub fn run(
        &mut self,
        colour: &mut dyn ColourSource,
        skeleton: &mut dyn SkeletonSource,
    ) -> Result<RecordSummary, RecordError> {
        let (w, h) = colour.size();
        let mut img = RgbaImage::new(w, h);
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        let mut track = Track::default();
        let limit_ms = self.opts.seconds * 1000.0;
        let mut first_colour: Option<f64> = None;
        let mut first_skel: Option<f64> = None;
        let mut pending: Option<SkeletonFrame> = None;
        let mut current: Option<(Skeleton, Instant)> = None;
        let mut sframe = SkeletonFrame::default();
        let mut last_frame_at = Instant::now();
        let mut with_skeleton = 0;
        let mut covered_ms = 0.0;
        let mut ended_early = false;
        // A source failing mid-way still leaves a complete capture of the
        // frames so far; the error is returned after the files are written.
        let mut record = || -> Result<(), RecordError> {
            loop {
                let Some(meta) = colour
                    .next_frame(&mut img, FRAME_WAIT)
                    .map_err(RecordError::Colour)?
                else {
                    if last_frame_at.elapsed() >= IDLE_STOP {
                        ended_early = true;
                        break;
                    }
                    continue;
                };
                last_frame_at = Instant::now();
                let t0 = *first_colour.get_or_insert(meta.t_ms);
                let rel = meta.t_ms - t0;
                if rel >= limit_ms {
                    break;
                }
                covered_ms = rel;
                // Take every skeleton not later than this frame.
                loop {
                    if pending.is_none() {
                        if skeleton
                            .poll(&mut sframe, Duration::ZERO)
                            .map_err(RecordError::Skeleton)?
                        {
                            pending = Some(sframe);
                        } else {
                            break;
                        }
                    }
                    let p = pending.as_ref().expect("pending is set");
                    let s0 = *first_skel.get_or_insert(p.t_ms);
                    if p.t_ms - s0 > rel + 1e-3 {
                        break;
                    }
                    current = best_body(p).map(|s| (s, Instant::now()));
                    pending = None;
                }
                let mut row = match &current {
                    Some((s, at)) if at.elapsed() <= STALE_SKELETON => {
                        with_skeleton += 1;
                        *s
                    }
                    _ => Skeleton::default(),
                };
                row.t_ms = rel;
                let index = track.len();
                let path = self.dir.join(format!("frames/{index:06}.png"));
                for (d, s) in rgb.chunks_exact_mut(3).zip(img.data.chunks_exact(4)) {
                    d.copy_from_slice(&s[..3]);
                }
                image::save_buffer(&path, &rgb, w, h, image::ColorType::Rgb8)
                    .map_err(|source| RecordError::Png { path, source })?;
                track.push(0, row);
            }
            Ok(())
        };
        let outcome = record();
        track.write_csv(&self.dir.join("skeleton.csv"))?;
        let camera = self
            .opts
            .camera
            .map(|c| {
                if (c.width, c.height) == (w, h) {
                    c
                } else {
                    c.scaled_to(w, h)
                }
            })
            .unwrap_or_else(|| Intrinsics::default().scaled_to(w, h));
        let text = format!(
            "# fitmirror capture: {} frames\n# colour: {}\n# skeleton: {}\n{}",
            track.len(),
            colour.describe().replace('\n', " "),
            skeleton.describe().replace('\n', " "),
            toml::to_string(&CaptureToml { camera }).map_err(RecordError::Toml)?
        );
        let toml_path = self.dir.join("capture.toml");
        crate::skeleton::track::write_atomic(&toml_path, text.as_bytes())
            .map_err(io(&toml_path, "write"))?;
        outcome?;
        Ok(RecordSummary {
            frames: track.len(),
            frames_with_skeleton: with_skeleton,
            seconds: covered_ms / 1000.0,
            ended_early,
        })
    }
}

/// The body with the most usable joints.
fn best_body(f: &SkeletonFrame) -> Option<Skeleton> {
    f.bodies()
        .iter()
        .max_by_key(|b| b.skeleton.states.iter().filter(|s| s.is_usable()).count())
        .map(|b| b.skeleton)
}
