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
//!
//! [`LiveTrackerSource`] runs the tracker on a V4L2 depth camera. A camera
//! that delivers nothing for [`DEPTH_STALL`] counts as failed (the daemon
//! shows the fault screen and reopens it), like one that is unplugged; the
//! tracker's state changes are logged; with `[skeleton] tracker_trace` every
//! processed frame is written as a [`TraceRow`] (diagnostics: the driver's
//! sequence number, the tracker state, the joints).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::{Tracker, TrackerError, TrackerParams, TrackerState};
use crate::hw::{Body, DeviceError, SkeletonFrame, SkeletonSource};
use crate::skeleton::zone::EngagementZone;
use crate::skeleton::{Intrinsics, JOINT_COUNT, Skeleton};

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
    /// Mirror-image frames (`u = cx + f x / z`); absent: not known.
    #[serde(default)]
    mirrored: Option<bool>,
}

/// A depth recording folder.
#[derive(Clone, Debug)]
pub struct DepthRecording {
    pub dir: PathBuf,
    pub intrinsics: Intrinsics,
    pub fps: f64,
    /// Frames of the empty scene at the start (as the studio wrote them).
    pub empty_frames: usize,
    /// The frames are mirror images (`depth.toml`'s `mirrored`; `None`:
    /// not said, the tracker's configuration decides).
    pub mirrored: Option<bool>,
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
            mirrored: d.mirrored,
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
    /// The last frame's output and its index and time (for the trace).
    last: Option<(super::TrackerOutput, u64, f64)>,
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
        zone: &EngagementZone,
        looping: bool,
    ) -> Result<TrackerSource, RecordingError> {
        let rec = DepthRecording::open(dir)?;
        let mut params = params;
        params.mirrored = rec.mirrored.unwrap_or(params.mirrored);
        let tracker =
            Tracker::new(rec.intrinsics, params, zone).map_err(RecordingError::Tracker)?;
        let n = rec.intrinsics.width as usize * rec.intrinsics.height as usize;
        Ok(TrackerSource {
            rec,
            tracker,
            last: None,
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
        self.last = Some((*o, self.next as u64, t_ms));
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

    fn tracker_trace(&self) -> Option<serde_json::Value> {
        let (o, frame, t_ms) = self.last.as_ref()?;
        Some(trace_json(o, *frame, *t_ms))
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

/// The JSON object of one tracker frame in a `replay --trace` file (the
/// `tracker` member of each line): the depth frame's index and time, the
/// state, the tracking id, the fit's inlier share, the arms lost, and with
/// a skeleton its 20 joints (metres, SDK order) and their states
/// (`tracked`, `inferred`). [`trace_track`] reads such a file back.
pub fn trace_json(o: &super::TrackerOutput, frame: u64, t_ms: f64) -> serde_json::Value {
    let mut v = serde_json::json!({
        "depth_frame": frame,
        "t_ms": t_ms,
        "state": o.state.name(),
        "id": o.id,
        "inlier_share": o.stats.inlier_share,
        "arm_lost": o.arm_lost,
        "joints": serde_json::Value::Null,
    });
    if let (Some(s), Some(m)) = (&o.skeleton, v.as_object_mut()) {
        let r = |x: f32| (f64::from(x) * 1e4).round() / 1e4;
        let joints: Vec<[f64; 3]> = s
            .joints
            .iter()
            .map(|j| [r(j[0]), r(j[1]), r(j[2])])
            .collect();
        let states: Vec<&str> = s
            .states
            .iter()
            .map(|st| match st {
                crate::skeleton::JointState::Tracked => "tracked",
                crate::skeleton::JointState::Inferred => "inferred",
                crate::skeleton::JointState::NotTracked => "not_tracked",
            })
            .collect();
        m.insert("joints".into(), serde_json::json!(joints));
        m.insert("joint_states".into(), serde_json::json!(states));
    }
    v
}

/// Reads the tracker's frames of a `replay --trace` file (JSON lines with
/// a `tracker` member, or the bare objects of [`trace_json`]) as a track:
/// one skeleton per depth frame, nobody (every joint not tracked) where
/// the tracker reported no skeleton. A line that is not such an object is
/// an error naming the line.
pub fn trace_track(path: &Path) -> Result<crate::skeleton::Track, RecordingError> {
    use crate::skeleton::JointState;
    let text = std::fs::read_to_string(path).map_err(|source| RecordingError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, what: &str| RecordingError::Bad {
        path: path.to_path_buf(),
        what: format!("line {line}: {what}"),
    };
    let mut t = crate::skeleton::Track::default();
    for (n, line) in text.lines().enumerate() {
        let n = n + 1;
        if line.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| bad(n, &format!("not JSON ({e})")))?;
        let o = v.get("tracker").unwrap_or(&v);
        let Some(t_ms) = o.get("t_ms").and_then(|x| x.as_f64()) else {
            return Err(bad(
                n,
                "no tracker frame (t_ms) on this line: was the replay run with --depth?",
            ));
        };
        let mut s = Skeleton {
            t_ms,
            ..Skeleton::default()
        };
        if let Some(js) = o.get("joints").and_then(|x| x.as_array()) {
            if js.len() != JOINT_COUNT {
                return Err(bad(
                    n,
                    &format!("{} joints, expected {JOINT_COUNT}", js.len()),
                ));
            }
            for (k, j) in js.iter().enumerate() {
                let c: Option<Vec<f64>> = j
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.as_f64()).collect());
                match c {
                    Some(c) if c.len() == 3 && c.iter().all(|x| x.is_finite()) => {
                        s.joints[k] = [c[0] as f32, c[1] as f32, c[2] as f32];
                    }
                    _ => return Err(bad(n, &format!("joint {k} is not [x, y, z]"))),
                }
                s.states[k] = JointState::Tracked;
            }
            if let Some(st) = o.get("joint_states").and_then(|x| x.as_array()) {
                for (k, v) in st.iter().enumerate().take(JOINT_COUNT) {
                    s.states[k] = match v.as_str() {
                        Some("tracked") => JointState::Tracked,
                        Some("inferred") => JointState::Inferred,
                        Some("not_tracked") => JointState::NotTracked,
                        _ => return Err(bad(n, &format!("joint state {k} unknown"))),
                    };
                }
            }
        }
        t.push(0, s);
    }
    if t.is_empty() {
        return Err(RecordingError::Bad {
            path: path.to_path_buf(),
            what: "no tracker frames".into(),
        });
    }
    Ok(t)
}

/// A live depth camera that delivers no frame for this long has failed
/// (a Kinect at 30 frames/s sends one every 33 ms; one second is thirty
/// missed frames, as the daemon's `COLOUR_STALE` for the colour camera).
pub const DEPTH_STALL: Duration = Duration::from_millis(1000);

/// One line of the tracker trace (`[skeleton] tracker_trace`): the depth
/// frame's sequence number from the driver, its time (ms, the driver's
/// clock), the tracker state, and the skeleton's 20 joints (metres, SDK
/// order) when the tracker reported one.
///
/// Text: `seq,t_ms,state` then, with a skeleton, `x,y,z` per joint (63
/// fields); [`TraceRow::parse`] reads what [`TraceRow::write`] writes.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceRow {
    pub seq: u64,
    pub t_ms: f64,
    /// [`TrackerState::name`].
    pub state: String,
    pub joints: Option<[[f32; 3]; JOINT_COUNT]>,
}

/// The first line of a tracker trace.
pub const TRACE_HEADER: &str = "# seq,t_ms,state[,x,y,z per joint in SDK order]";

impl TraceRow {
    /// Writes the line of one frame (formats straight into `w`).
    pub fn write(
        w: &mut impl std::io::Write,
        seq: u64,
        t_ms: f64,
        state: TrackerState,
        skeleton: Option<&Skeleton>,
    ) -> std::io::Result<()> {
        write!(w, "{seq},{t_ms:.3},{}", state.name())?;
        if let Some(s) = skeleton {
            for j in &s.joints {
                write!(w, ",{:.4},{:.4},{:.4}", j[0], j[1], j[2])?;
            }
        }
        writeln!(w)
    }

    /// Reads a line; `None` for the header, blank or malformed lines.
    pub fn parse(line: &str) -> Option<TraceRow> {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            return None;
        }
        let mut f = line.split(',');
        let seq = f.next()?.parse().ok()?;
        let t_ms = f.next()?.parse().ok()?;
        let state = f.next()?.to_owned();
        let rest: Vec<f32> = f.map(|v| v.parse().ok()).collect::<Option<_>>()?;
        let joints = match rest.len() {
            0 => None,
            n if n == 3 * JOINT_COUNT => {
                let mut j = [[0.0f32; 3]; JOINT_COUNT];
                for (k, c) in rest.chunks_exact(3).enumerate() {
                    j[k] = [c[0], c[1], c[2]];
                }
                Some(j)
            }
            _ => return None,
        };
        Some(TraceRow {
            seq,
            t_ms,
            state,
            joints,
        })
    }
}

/// The tracker on a live V4L2 depth camera (Kinect v1 `Y10B` or a `Z16`
/// camera). Frames of 640 pixels or wider are subsampled 2x (every other
/// pixel of every other row) so that the tracker works at 320x240; the
/// intrinsics are the Kinect v1 depth camera's
/// ([`crate::hw::kinect::depth_camera`]).
pub struct LiveTrackerSource {
    cam: crate::hw::v4l2::V4l2Depth,
    tracker: Tracker,
    full: Vec<u16>,
    half: Vec<u16>,
    step: usize,
    seq: u64,
    /// When the last frame arrived (or the camera was opened).
    last_frame: Instant,
    last_state: TrackerState,
    trace: Option<std::io::LineWriter<std::fs::File>>,
    trace_path: PathBuf,
}

impl LiveTrackerSource {
    /// Opens `device` and a tracker for its frames; with `trace` (a file,
    /// created or truncated) every processed frame is written there.
    pub fn open(
        device: &Path,
        params: TrackerParams,
        zone: &EngagementZone,
        trace: Option<&Path>,
    ) -> Result<LiveTrackerSource, DeviceError> {
        let cam = crate::hw::v4l2::V4l2Depth::open(&crate::hw::capture::DepthCaptureOptions {
            device: device.to_path_buf(),
            ..Default::default()
        })?;
        let (w, h) = cam.size();
        let step = if w >= 640 { 2 } else { 1 };
        let (tw, th) = (w / step as u32, h / step as u32);
        let k = crate::hw::kinect::depth_camera(tw, th);
        let tracker = Tracker::new(k, params, zone).map_err(|e| DeviceError::Refused {
            device: device.display().to_string(),
            source: Box::new(e),
        })?;
        let trace_err = |p: &Path, call, source| DeviceError::Io {
            device: p.display().to_string(),
            call,
            source,
        };
        let trace_writer = match trace {
            Some(p) => {
                let f = std::fs::File::create(p)
                    .map_err(|e| trace_err(p, "create tracker trace", e))?;
                let mut w = std::io::LineWriter::new(f);
                writeln!(w, "{TRACE_HEADER}")
                    .map_err(|e| trace_err(p, "write tracker trace", e))?;
                Some(w)
            }
            None => None,
        };
        Ok(LiveTrackerSource {
            cam,
            tracker,
            full: vec![0; w as usize * h as usize],
            half: vec![0; tw as usize * th as usize],
            step,
            seq: 0,
            last_frame: Instant::now(),
            last_state: TrackerState::Learning,
            trace: trace_writer,
            trace_path: trace.map(Path::to_path_buf).unwrap_or_default(),
        })
    }
}

/// The error of a camera silent for `idle` (at least [`DEPTH_STALL`]).
fn stalled(device: String, idle: Duration) -> DeviceError {
    DeviceError::Gone {
        device,
        reason: format!("no depth frame for {} ms", idle.as_millis()),
        source: None,
    }
}

impl SkeletonSource for LiveTrackerSource {
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError> {
        let Some(meta) = self.cam.next_frame(&mut self.full, timeout)? else {
            let idle = self.last_frame.elapsed();
            if idle >= DEPTH_STALL {
                return Err(stalled(self.cam.describe(), idle));
            }
            return Ok(false);
        };
        self.last_frame = Instant::now();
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
        if o.state != self.last_state {
            tracing::info!(
                "tracker: {} -> {} at depth frame {}",
                self.last_state.name(),
                o.state.name(),
                meta.seq
            );
            self.last_state = o.state;
        }
        if let Some(w) = self.trace.as_mut()
            && let Err(e) = TraceRow::write(w, meta.seq, meta.t_ms, o.state, o.skeleton.as_ref())
        {
            tracing::error!(path = %self.trace_path.display(), "tracker trace stopped: {e}");
            self.trace = None;
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_rows_round_trip() {
        let mut s = Skeleton::default();
        for (k, j) in s.joints.iter_mut().enumerate() {
            *j = [
                k as f32 * 0.01,
                -0.5 + k as f32 * 0.02,
                2.0 + k as f32 * 0.001,
            ];
        }
        let mut buf = Vec::new();
        TraceRow::write(&mut buf, 7, 233.25, TrackerState::Waiting, None).unwrap();
        TraceRow::write(&mut buf, 8, 266.5, TrackerState::Tracking, Some(&s)).unwrap();
        let text = format!("{TRACE_HEADER}\n{}", String::from_utf8(buf).unwrap());
        let rows: Vec<TraceRow> = text.lines().filter_map(TraceRow::parse).collect();
        assert_eq!(rows.len(), 2);
        assert_eq!((rows[0].seq, rows[0].state.as_str()), (7, "waiting"));
        assert_eq!(rows[0].joints, None);
        assert_eq!((rows[1].seq, rows[1].t_ms), (8, 266.5));
        let j = rows[1].joints.unwrap();
        for (a, b) in j.iter().zip(&s.joints) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-4, "{a:?} vs {b:?}");
            }
        }
        // Cut short or with a stray field: refused, not misread.
        let line = text.lines().nth(2).unwrap();
        assert_eq!(TraceRow::parse(&line[..line.len() - 7]), None);
        assert_eq!(TraceRow::parse(&format!("{line},1.0")), None);
        assert_eq!(TraceRow::parse("x,1,tracking"), None);
    }

    #[test]
    fn a_replay_trace_reads_back_as_a_track() {
        let mut s = Skeleton::default();
        for (k, j) in s.joints.iter_mut().enumerate() {
            *j = [k as f32 * 0.01, 0.5 - k as f32 * 0.02, 2.5];
        }
        s.states = [crate::skeleton::JointState::Tracked; JOINT_COUNT];
        s.states[7] = crate::skeleton::JointState::Inferred;
        let mut o = super::super::TrackerOutput {
            state: TrackerState::Waiting,
            skeleton: None,
            id: 0,
            recovered: false,
            lost: false,
            arm_lost: [false; 2],
            arm_redetected: [false; 2],
            stats: Default::default(),
        };
        let first = trace_json(&o, 0, 0.0);
        o.state = TrackerState::Tracking;
        o.skeleton = Some(s);
        let second = trace_json(&o, 1, 66.7);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.jsonl");
        // As replay writes them: the pipeline's fields and `tracker`.
        let text = format!(
            "{}\n{}\n",
            serde_json::json!({"frame": 0, "tracker": first}),
            serde_json::json!({"frame": 1, "tracker": second})
        );
        std::fs::write(&p, text).unwrap();
        let t = trace_track(&p).unwrap();
        assert_eq!(t.len(), 2);
        assert!(!t.frames[0].states.iter().any(|s| s.is_usable()));
        assert_eq!(t.frames[1].t_ms, 66.7);
        assert_eq!(t.frames[1].states[7], crate::skeleton::JointState::Inferred);
        for (a, b) in t.frames[1].joints.iter().zip(&s.joints) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-4, "{a:?} vs {b:?}");
            }
        }
        // A pipeline trace without the tracker is refused, naming the line.
        std::fs::write(&p, "{\"frame\": 0}\n").unwrap();
        let e = trace_track(&p).unwrap_err().to_string();
        assert!(e.contains("line 1") && e.contains("--depth"), "{e}");
    }

    #[test]
    fn a_stall_names_the_device_and_the_silence() {
        let e = stalled(
            "/dev/video9 Z16 640x480@30".into(),
            Duration::from_millis(1250),
        );
        assert!(matches!(e, DeviceError::Gone { .. }));
        assert_eq!(
            e.to_string(),
            "/dev/video9 Z16 640x480@30: device gone: no depth frame for 1250 ms"
        );
    }
}
