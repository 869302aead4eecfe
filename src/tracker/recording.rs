//! Depth recordings on disk (the layout of [`crate::studio::depth`]:
//! `depth/NNNNNN.png` 16-bit millimetres, `depth.toml` with the
//! intrinsics and frame rate) and [`TrackerSource`], the skeleton source
//! that runs the tracker over such a recording (`[skeleton] source =
//! "tracker"`).
//!
//! Reading a frame decodes a PNG, which allocates inside the `image`
//! crate: the one per-frame allocation outside the tracker, as for the
//! colour replay. A frame that cannot be read is a [`RecordingError`]
//! naming the file; nothing panics on bad files.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::{Tracker, TrackerError, TrackerParams};
use crate::config::raw::EngagementSection;
use crate::hw::{Body, DeviceError, SkeletonFrame, SkeletonSource};
use crate::skeleton::Intrinsics;

/// What can go wrong with a depth recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: cannot read")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a depth recording description")]
    Toml {
        path: PathBuf,
        #[source]
        source: Box<toml::de::Error>,
    },
    #[error("{path}: cannot decode the depth image")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: {what}")]
    Bad { path: PathBuf, what: String },
    #[error("the tracker refused the recording")]
    Tracker(#[source] TrackerError),
}

#[derive(serde::Deserialize)]
struct DepthToml {
    depth: DepthHeader,
}

#[derive(serde::Deserialize)]
struct DepthHeader {
    width: u32,
    height: u32,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    fps: f64,
    #[serde(default)]
    empty_frames: usize,
}

/// A depth recording folder.
#[derive(Clone, Debug)]
pub struct DepthRecording {
    pub dir: PathBuf,
    pub intrinsics: Intrinsics,
    pub fps: f64,
    /// Frames of the empty scene at the start (as the studio wrote them).
    pub empty_frames: usize,
    frames: Vec<PathBuf>,
}

impl DepthRecording {
    /// Opens `dir` (reads `depth.toml` and lists `depth/*.png`).
    pub fn open(dir: &Path) -> Result<DepthRecording, RecordingError> {
        let tp = dir.join("depth.toml");
        let text = std::fs::read_to_string(&tp).map_err(|source| RecordingError::Io {
            path: tp.clone(),
            source,
        })?;
        let t: DepthToml = toml::from_str(&text).map_err(|e| RecordingError::Toml {
            path: tp.clone(),
            source: Box::new(e),
        })?;
        let d = t.depth;
        let bad = |what: String| RecordingError::Bad {
            path: tp.clone(),
            what,
        };
        if !(16..=4096).contains(&d.width) || !(16..=4096).contains(&d.height) {
            return Err(bad(format!("size {}x{} out of range", d.width, d.height)));
        }
        let finite = [d.fx, d.fy, d.cx, d.cy].iter().all(|v| v.is_finite());
        if !(d.fps > 0.0 && d.fps <= 240.0 && finite && d.fx > 0.0) {
            return Err(bad("fps or intrinsics out of range".into()));
        }
        let fd = dir.join("depth");
        let mut frames: Vec<PathBuf> = std::fs::read_dir(&fd)
            .map_err(|source| RecordingError::Io {
                path: fd.clone(),
                source,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "png"))
            .collect();
        frames.sort();
        if frames.is_empty() {
            return Err(RecordingError::Bad {
                path: fd,
                what: "no depth frames".into(),
            });
        }
        Ok(DepthRecording {
            dir: dir.to_path_buf(),
            intrinsics: Intrinsics {
                width: d.width,
                height: d.height,
                fx: d.fx,
                fy: d.fy,
                cx: d.cx,
                cy: d.cy,
            },
            fps: d.fps,
            empty_frames: d.empty_frames,
            frames,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True without frames (never: `open` refuses those).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Reads frame `i` (millimetres) into `out` (resized to the frame).
    pub fn read(&self, i: usize, out: &mut Vec<u16>) -> Result<(), RecordingError> {
        let p = self.frames.get(i).ok_or_else(|| RecordingError::Bad {
            path: self.dir.clone(),
            what: format!("no frame {i}"),
        })?;
        let img = image::open(p).map_err(|source| RecordingError::Image {
            path: p.clone(),
            source,
        })?;
        let k = &self.intrinsics;
        if img.width() != k.width || img.height() != k.height {
            return Err(RecordingError::Bad {
                path: p.clone(),
                what: format!(
                    "{}x{}, depth.toml says {}x{}",
                    img.width(),
                    img.height(),
                    k.width,
                    k.height
                ),
            });
        }
        let g = img.into_luma16();
        out.clear();
        out.extend_from_slice(g.as_raw());
        Ok(())
    }
}

/// The tracker over a depth recording, as a skeleton source: one skeleton
/// frame per depth frame, times from the recording's frame rate.
pub struct TrackerSource {
    rec: DepthRecording,
    tracker: Tracker,
    buf: Vec<u16>,
    next: usize,
    looping: bool,
    loops: u64,
    pub last_error: Option<String>,
}

/// Tracking id offset of tracker bodies (apart from replay and UDP ids).
pub const TRACKER_BODY_ID_BASE: u32 = 0x7400_0000;

impl TrackerSource {
    /// Opens the recording in `dir` and a tracker for it.
    pub fn open(
        dir: &Path,
        params: TrackerParams,
        zone: &EngagementSection,
        looping: bool,
    ) -> Result<TrackerSource, RecordingError> {
        let rec = DepthRecording::open(dir)?;
        let tracker =
            Tracker::new(rec.intrinsics, params, zone).map_err(RecordingError::Tracker)?;
        let n = rec.intrinsics.width as usize * rec.intrinsics.height as usize;
        Ok(TrackerSource {
            rec,
            tracker,
            buf: Vec::with_capacity(n),
            next: 0,
            looping,
            loops: 0,
            last_error: None,
        })
    }

    /// The tracker (counters, state).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }
}

impl SkeletonSource for TrackerSource {
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError> {
        if self.next >= self.rec.len() {
            if !self.looping {
                std::thread::sleep(timeout.min(Duration::from_millis(10)));
                return Ok(false);
            }
            self.next = 0;
            self.loops += 1;
        }
        let dev = || self.rec.dir.display().to_string();
        self.rec
            .read(self.next, &mut self.buf)
            .map_err(|e| DeviceError::Data {
                device: dev(),
                what: "depth frame",
                source: Box::new(e),
            })?;
        let t_ms = (self.next as f64 + (self.loops as f64) * self.rec.len() as f64) * 1000.0
            / self.rec.fps;
        let o = self
            .tracker
            .process(&self.buf, t_ms)
            .map_err(|e| DeviceError::Data {
                device: self.rec.dir.display().to_string(),
                what: "depth frame",
                source: Box::new(e),
            })?;
        out.t_ms = t_ms;
        out.seq = self.next as u64;
        out.count = 0;
        if let Some(s) = o.skeleton {
            out.push(Body {
                id: TRACKER_BODY_ID_BASE + o.id,
                skeleton: s,
            });
        }
        self.next += 1;
        Ok(true)
    }

    fn describe(&self) -> String {
        format!(
            "depth tracker on {} ({} frames, {}x{})",
            self.rec.dir.display(),
            self.rec.len(),
            self.rec.intrinsics.width,
            self.rec.intrinsics.height
        )
    }
}

/// The tracker on a live V4L2 depth camera (Kinect v1 `Y10B` or a `Z16`
/// camera). Frames of 640 pixels or wider are subsampled 2x (every other
/// pixel of every other row) so that the tracker works at 320x240; the
/// intrinsics are the Kinect v1 depth camera's
/// ([`crate::studio::depth::depth_camera`]).
pub struct LiveTrackerSource {
    cam: crate::hw::v4l2::V4l2Depth,
    tracker: Tracker,
    full: Vec<u16>,
    half: Vec<u16>,
    step: usize,
    seq: u64,
}

impl LiveTrackerSource {
    /// Opens `device` and a tracker for its frames.
    pub fn open(
        device: &Path,
        params: TrackerParams,
        zone: &EngagementSection,
    ) -> Result<LiveTrackerSource, DeviceError> {
        let cam = crate::hw::v4l2::V4l2Depth::open(&crate::hw::capture::DepthCaptureOptions {
            device: device.to_path_buf(),
            ..Default::default()
        })?;
        let (w, h) = cam.size();
        let step = if w >= 640 { 2 } else { 1 };
        let (tw, th) = (w / step as u32, h / step as u32);
        let k = crate::studio::depth::depth_camera(tw, th);
        let tracker = Tracker::new(k, params, zone).map_err(|e| DeviceError::Unsupported {
            device: device.display().to_string(),
            reason: e.to_string(),
        })?;
        Ok(LiveTrackerSource {
            cam,
            tracker,
            full: vec![0; w as usize * h as usize],
            half: vec![0; tw as usize * th as usize],
            step,
            seq: 0,
        })
    }
}

impl SkeletonSource for LiveTrackerSource {
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError> {
        let Some(meta) = self.cam.next_frame(&mut self.full, timeout)? else {
            return Ok(false);
        };
        let (w, _) = self.cam.size();
        let k = *self.tracker.segmenter().intrinsics();
        let tw = k.width as usize;
        for (y, row) in self.half.chunks_exact_mut(tw).enumerate() {
            for (x, v) in row.iter_mut().enumerate() {
                *v = self.full[y * self.step * w as usize + x * self.step];
            }
        }
        let o = self
            .tracker
            .process(&self.half, meta.t_ms)
            .map_err(|e| DeviceError::Data {
                device: self.cam.describe(),
                what: "depth frame",
                source: Box::new(e),
            })?;
        out.t_ms = meta.t_ms;
        out.seq = self.seq;
        out.count = 0;
        if let Some(s) = o.skeleton {
            out.push(Body {
                id: TRACKER_BODY_ID_BASE + o.id,
                skeleton: s,
            });
        }
        self.seq += 1;
        Ok(true)
    }

    fn describe(&self) -> String {
        format!("depth tracker on {}", self.cam.describe())
    }
}
