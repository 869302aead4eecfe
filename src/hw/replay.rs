//! Replay sources: recorded colour frames and skeleton tracks played back
//! through the same [`ColourSource`] / [`SkeletonSource`] seams as the
//! devices, for tests, demos and fault analysis (rig C of the design).
//!
//! Owns: [`ReplayColour`] (a folder of PNG/JPEG frames in file-name order,
//! `DIR/frames/000000.png` ... as `record` writes them), [`ReplaySkeleton`]
//! (one body from a track file read with [`Track::read`]) and
//! [`NeutralColour`] (a plain backdrop for skeleton-only replays).
//!
//! Invariants: every file is listed and checked at `open`; the per-frame
//! calls allocate nothing for preloaded recordings (all frames decoded at
//! `open` when they fit in [`ReplayOptions::preload_limit_bytes`]), for
//! skeleton tracks and for the neutral backdrop. A recording too large to
//! preload is decoded frame by frame into reused buffers; the PNG/JPEG
//! decoders of the `image` crate allocate their internal state on each
//! frame, which is the one documented exception. Paced sources deliver every
//! frame at its recorded time, never skipping or repeating one; a source
//! that reached its end without looping reports timeouts (`Ok(None)` /
//! `Ok(false)`) and [`ReplayColour::is_finished`].
//!
//! Must never: panic on a bad file (every failure is a [`ReplayError`] at
//! `open` or a [`DeviceError`] per frame), or sleep longer than the timeout
//! the caller gave.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::{Body, ColourMeta, ColourSource, DeviceError, SkeletonFrame, SkeletonSource};
use crate::imaging::RgbaImage;
use crate::imaging::camera_formats::{self as convert, Compressed};
use crate::skeleton::resample::{DEFAULT_MAX_GAP_MS, PIPELINE_RATE_HZ, resample};
use crate::skeleton::track::PRECOG_FRAME_MS;
use crate::skeleton::{Track, TrackError};

/// Default frame rate of colour replays (the Kinect's and most webcams').
pub const DEFAULT_REPLAY_FPS: f64 = 30.0;
/// Decoded recordings up to this size are held in memory (256 MiB: about
/// 220 frames at 640x480).
pub const DEFAULT_PRELOAD_LIMIT_BYTES: u64 = 256 << 20;
/// Highest frame rate a replay accepts.
pub const MAX_REPLAY_FPS: f64 = 1000.0;
/// Tracking id of the one body a skeleton replay delivers.
pub const REPLAY_BODY_ID: u32 = 1;

/// What went wrong opening a replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{path}: {call} failed")]
    Io {
        path: PathBuf,
        call: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{dir}: no PNG or JPEG frames found")]
    NoFrames { dir: PathBuf },
    #[error("{path}: neither a PNG nor a JPEG file")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: frame is {got_w}x{got_h}, the first frame is {want_w}x{want_h}")]
    SizeMismatch {
        path: PathBuf,
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
    #[error("{path}")]
    Decode {
        path: PathBuf,
        #[source]
        source: convert::DecodeError,
    },
    #[error(transparent)]
    Track(#[from] TrackError),
    #[error("{path}: the track has no frames")]
    EmptyTrack { path: PathBuf },
    #[error("invalid replay options: {0}")]
    Options(String),
    #[error("invalid replay options: {0}")]
    Param(crate::util::param::ParamError),
}

/// How a colour replay plays.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayOptions {
    /// Frames per second of the recording (pacing and timestamps).
    pub fps: f64,
    /// Deliver frames at `fps` in real time; `false` delivers them as fast
    /// as the caller asks (tests, offline processing).
    pub paced: bool,
    /// Start again from the first frame after the last.
    pub looping: bool,
    /// Decode the whole recording at open when its RGBA size is at most this.
    pub preload_limit_bytes: u64,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            fps: DEFAULT_REPLAY_FPS,
            paced: true,
            looping: false,
            preload_limit_bytes: DEFAULT_PRELOAD_LIMIT_BYTES,
        }
    }
}

impl ReplayOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= MAX_REPLAY_FPS) {
            return Err(crate::util::param::ParamError::new(
                "fps",
                format!(
                    "fps = {}: must be above 0 and at most {MAX_REPLAY_FPS}",
                    self.fps
                ),
            ));
        }
        Ok(())
    }

    fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.fps)
    }
}

/// Waits until `due` but at most `timeout`; true when `due` was reached.
fn wait_until(due: Instant, timeout: Duration) -> bool {
    let now = Instant::now();
    if due <= now {
        return true;
    }
    let left = due - now;
    if left > timeout {
        std::thread::sleep(timeout);
        false
    } else {
        std::thread::sleep(left);
        true
    }
}

/// Where the frames of a recording live: `DIR/frames` when it exists, else `DIR`.
pub fn frames_dir(dir: &Path) -> PathBuf {
    let sub = dir.join("frames");
    if sub.is_dir() { sub } else { dir.to_path_buf() }
}

/// The PNG/JPEG files of a folder, sorted by name.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, ReplayError> {
    let io = |call| {
        move |source| ReplayError::Io {
            path: dir.to_path_buf(),
            call,
            source,
        }
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io("read_dir"))? {
        let entry = entry.map_err(io("read_dir"))?;
        let path = entry.path();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        if matches!(ext.as_deref(), Some("png" | "jpg" | "jpeg")) && path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(ReplayError::NoFrames {
            dir: dir.to_path_buf(),
        });
    }
    Ok(files)
}

fn read_into(path: &Path, buf: &mut Vec<u8>) -> std::io::Result<()> {
    buf.clear();
    std::fs::File::open(path)?.read_to_end(buf)?;
    Ok(())
}

/// Colour frames played from a folder of PNG/JPEG files.
pub struct ReplayColour {
    dir: PathBuf,
    files: Vec<PathBuf>,
    width: u32,
    height: u32,
    opts: ReplayOptions,
    /// All frames decoded back to back, when the recording was preloaded.
    preloaded: Option<Vec<u8>>,
    file_buf: Vec<u8>,
    scratch: Vec<u8>,
    /// Frames delivered so far (over all loops).
    delivered: u64,
    start: Option<Instant>,
    finished: bool,
}

impl ReplayColour {
    /// Opens a recording: `dir` is a capture folder (with `frames/`) or the
    /// frames folder itself. Every frame's header is checked for its size.
    pub fn open(dir: &Path, opts: ReplayOptions) -> Result<Self, ReplayError> {
        opts.validate().map_err(ReplayError::Param)?;
        let fdir = frames_dir(dir);
        let files = list_frames(&fdir)?;
        let mut file_buf = Vec::new();
        let mut size = None;
        for path in &files {
            read_into(path, &mut file_buf).map_err(|source| ReplayError::Io {
                path: path.clone(),
                call: "read",
                source,
            })?;
            let format = Compressed::sniff(&file_buf)
                .ok_or_else(|| ReplayError::UnknownFormat { path: path.clone() })?;
            let (w, h) = convert::compressed_dimensions(&file_buf, format).map_err(|source| {
                ReplayError::Decode {
                    path: path.clone(),
                    source,
                }
            })?;
            match size {
                None => size = Some((w, h)),
                Some((want_w, want_h)) if (w, h) != (want_w, want_h) => {
                    return Err(ReplayError::SizeMismatch {
                        path: path.clone(),
                        got_w: w,
                        got_h: h,
                        want_w,
                        want_h,
                    });
                }
                Some(_) => {}
            }
        }
        let (width, height) = size.unwrap_or((0, 0));
        let frame_bytes = width as usize * height as usize * 4;
        let mut scratch = Vec::new();
        let preloaded = if (frame_bytes as u64).saturating_mul(files.len() as u64)
            <= opts.preload_limit_bytes
        {
            let mut all = vec![0u8; frame_bytes * files.len()];
            for (path, out) in files.iter().zip(all.chunks_exact_mut(frame_bytes.max(1))) {
                decode_file(path, width, height, &mut file_buf, &mut scratch, out)?;
            }
            Some(all)
        } else {
            None
        };
        Ok(ReplayColour {
            dir: fdir,
            files,
            width,
            height,
            opts,
            preloaded,
            file_buf,
            scratch,
            delivered: 0,
            start: None,
            finished: false,
        })
    }

    /// Number of frames in the recording.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// True for a recording without frames (never: `open` refuses those).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// True once a non-looping replay delivered its last frame.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// True when the whole recording was decoded at open.
    pub fn is_preloaded(&self) -> bool {
        self.preloaded.is_some()
    }
}

fn decode_file(
    path: &Path,
    width: u32,
    height: u32,
    file_buf: &mut Vec<u8>,
    scratch: &mut Vec<u8>,
    out: &mut [u8],
) -> Result<(), ReplayError> {
    read_into(path, file_buf).map_err(|source| ReplayError::Io {
        path: path.to_path_buf(),
        call: "read",
        source,
    })?;
    let format = Compressed::sniff(file_buf).ok_or_else(|| ReplayError::UnknownFormat {
        path: path.to_path_buf(),
    })?;
    convert::decode_into_rgba(file_buf, format, width, height, scratch, out).map_err(|source| {
        ReplayError::Decode {
            path: path.to_path_buf(),
            source,
        }
    })
}

impl ColourSource for ReplayColour {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn next_frame(
        &mut self,
        out: &mut RgbaImage,
        timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        if self.finished {
            std::thread::sleep(timeout);
            return Ok(None);
        }
        let period = self.opts.period();
        let start = *self.start.get_or_insert_with(Instant::now);
        if self.opts.paced {
            let due = start + period.mul_f64(self.delivered as f64);
            if !wait_until(due, timeout) {
                return Ok(None);
            }
        }
        if (out.width, out.height) != (self.width, self.height) {
            return Err(DeviceError::Unsupported {
                device: self.dir.display().to_string(),
                reason: format!(
                    "output image is {}x{}, the recording is {}x{}",
                    out.width, out.height, self.width, self.height
                ),
            });
        }
        let n = self.files.len();
        let index = (self.delivered % n as u64) as usize;
        match &self.preloaded {
            Some(all) => {
                let fb = out.data.len();
                out.data.copy_from_slice(&all[index * fb..(index + 1) * fb]);
            }
            None => decode_file(
                &self.files[index],
                self.width,
                self.height,
                &mut self.file_buf,
                &mut self.scratch,
                &mut out.data,
            )
            .map_err(|e| DeviceError::Data {
                device: self.dir.display().to_string(),
                what: "replay frame",
                source: Box::new(e),
            })?,
        }
        let meta = ColourMeta {
            t_ms: self.delivered as f64 * 1000.0 / self.opts.fps,
            seq: self.delivered,
        };
        self.delivered += 1;
        if !self.opts.looping && index + 1 == n {
            self.finished = true;
        }
        Ok(Some(meta))
    }

    fn describe(&self) -> String {
        format!(
            "replay {} {}x{}@{} ({} frames{}{})",
            self.dir.display(),
            self.width,
            self.height,
            self.opts.fps,
            self.files.len(),
            if self.opts.looping { ", looping" } else { "" },
            if self.opts.paced { "" } else { ", unpaced" },
        )
    }
}

/// How a skeleton replay plays.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackReplayOptions {
    /// Deliver frames at their recorded times; `false`: as fast as asked.
    pub paced: bool,
    /// Start again after the last frame.
    pub looping: bool,
    /// Playback speed factor for paced replays (1 = real time).
    pub speed: f64,
    /// The rate the track is brought onto before it is played
    /// ([`crate::skeleton::resample`]); 0 plays it as recorded.
    pub rate_hz: f64,
    /// Longer gaps between recorded frames are played as missing frames,
    /// not interpolated (the engagement's `lost_after_ms` in the kiosk).
    pub max_gap_ms: f64,
}

impl Default for TrackReplayOptions {
    fn default() -> Self {
        TrackReplayOptions {
            paced: true,
            looping: false,
            speed: 1.0,
            rate_hz: PIPELINE_RATE_HZ,
            max_gap_ms: DEFAULT_MAX_GAP_MS,
        }
    }
}

impl TrackReplayOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= 100.0) {
            return Err(crate::util::param::ParamError::new(
                "speed",
                format!("speed = {}: must be above 0 and at most 100", self.speed),
            ));
        }
        if !(self.rate_hz.is_finite() && (0.0..=240.0).contains(&self.rate_hz)) {
            return Err(crate::util::param::ParamError::new(
                "rate_hz",
                format!("rate_hz = {}: must be 0 (as recorded) to 240", self.rate_hz),
            ));
        }
        if !(self.max_gap_ms.is_finite() && self.max_gap_ms > 0.0) {
            return Err(crate::util::param::ParamError::new(
                "max_gap_ms",
                format!("max_gap_ms = {}: must be above 0", self.max_gap_ms),
            ));
        }
        Ok(())
    }
}

/// One body played from a skeleton track.
pub struct ReplaySkeleton {
    path: PathBuf,
    track: Track,
    opts: TrackReplayOptions,
    /// Duration of one pass including one frame period, ms.
    loop_ms: f64,
    next: usize,
    loops: u64,
    seq: u64,
    start: Option<Instant>,
    finished: bool,
}

impl ReplaySkeleton {
    /// Reads a track file (any layout [`Track::read`] knows).
    pub fn open(path: &Path, opts: TrackReplayOptions) -> Result<Self, ReplayError> {
        let track = Track::read(path)?;
        Self::from_track(track, path, opts)
    }

    /// Plays an already loaded track; `path` names it in messages.
    pub fn from_track(
        track: Track,
        path: &Path,
        opts: TrackReplayOptions,
    ) -> Result<Self, ReplayError> {
        opts.validate().map_err(ReplayError::Param)?;
        if track.is_empty() {
            return Err(ReplayError::EmptyTrack {
                path: path.to_path_buf(),
            });
        }
        let track = if opts.rate_hz > 0.0 {
            let (resampled, rep) = resample(&track, opts.rate_hz, opts.max_gap_ms);
            if !rep.unchanged {
                tracing::info!(
                    track = %path.display(),
                    "track resampled from {:.1} ms steps ({:.1} Hz) to {} Hz: {} frames to {}, {} in gaps over {} ms",
                    rep.median_step_ms,
                    1000.0 / rep.median_step_ms.max(1e-9),
                    opts.rate_hz,
                    track.len(),
                    resampled.len(),
                    rep.gap_frames,
                    opts.max_gap_ms,
                );
            }
            resampled
        } else {
            track
        };
        let first = track.frames[0].t_ms;
        let last = track.frames[track.len() - 1].t_ms;
        let period = if track.len() > 1 {
            (last - first) / (track.len() - 1) as f64
        } else {
            PRECOG_FRAME_MS
        };
        let period = if period.is_finite() && period > 0.0 {
            period
        } else {
            PRECOG_FRAME_MS
        };
        Ok(ReplaySkeleton {
            path: path.to_path_buf(),
            loop_ms: last - first + period,
            track,
            opts,
            next: 0,
            loops: 0,
            seq: 0,
            start: None,
            finished: false,
        })
    }

    /// Number of frames in the track.
    pub fn len(&self) -> usize {
        self.track.len()
    }

    /// The track as played: after the resampling onto `rate_hz`.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// True for an empty track (never: `open` refuses those).
    pub fn is_empty(&self) -> bool {
        self.track.is_empty()
    }

    /// True once a non-looping replay delivered its last frame.
    pub fn is_finished(&self) -> bool {
        self.finished
    }
}

impl SkeletonSource for ReplaySkeleton {
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError> {
        if self.finished {
            std::thread::sleep(timeout);
            return Ok(false);
        }
        let t0 = self.track.frames[0].t_ms;
        let rel_ms = self.track.frames[self.next].t_ms - t0 + self.loops as f64 * self.loop_ms;
        if self.opts.paced {
            let start = *self.start.get_or_insert_with(Instant::now);
            let due = start + Duration::from_secs_f64((rel_ms / 1000.0 / self.opts.speed).max(0.0));
            if !wait_until(due, timeout) {
                return Ok(false);
            }
        }
        let mut skeleton = self.track.frames[self.next];
        skeleton.t_ms = rel_ms;
        skeleton.sanitize();
        out.t_ms = rel_ms;
        out.seq = self.seq;
        out.count = 0;
        if skeleton.states.iter().any(|s| s.is_usable()) {
            out.push(Body {
                id: REPLAY_BODY_ID,
                skeleton,
            });
        }
        self.seq += 1;
        self.next += 1;
        if self.next == self.track.len() {
            self.next = 0;
            self.loops += 1;
            if !self.opts.looping {
                self.finished = true;
            }
        }
        Ok(true)
    }

    fn describe(&self) -> String {
        format!(
            "replay {} ({} frames{}{})",
            self.path.display(),
            self.track.len(),
            if self.opts.looping { ", looping" } else { "" },
            if self.opts.paced { "" } else { ", unpaced" },
        )
    }
}

/// A plain backdrop colour standing in for a camera (skeleton-only replays).
pub struct NeutralColour {
    width: u32,
    height: u32,
    rgba: [u8; 4],
    opts: ReplayOptions,
    delivered: u64,
    start: Option<Instant>,
}

/// The backdrop of [`NeutralColour::grey`]: a mid grey, opaque.
pub const NEUTRAL_GREY: [u8; 4] = [128, 128, 128, 255];

impl NeutralColour {
    /// A backdrop of one opaque colour (alpha is forced to 255).
    pub fn new(
        width: u32,
        height: u32,
        rgb: [u8; 3],
        opts: ReplayOptions,
    ) -> Result<Self, ReplayError> {
        opts.validate().map_err(ReplayError::Param)?;
        if width == 0 || height == 0 {
            return Err(ReplayError::Options(format!(
                "width/height = {width}x{height}: must not be zero"
            )));
        }
        Ok(NeutralColour {
            width,
            height,
            rgba: [rgb[0], rgb[1], rgb[2], 255],
            opts,
            delivered: 0,
            start: None,
        })
    }

    /// A mid-grey backdrop.
    pub fn grey(width: u32, height: u32, opts: ReplayOptions) -> Result<Self, ReplayError> {
        let [r, g, b, _] = NEUTRAL_GREY;
        Self::new(width, height, [r, g, b], opts)
    }
}

impl ColourSource for NeutralColour {
    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn next_frame(
        &mut self,
        out: &mut RgbaImage,
        timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        if self.opts.paced {
            let start = *self.start.get_or_insert_with(Instant::now);
            let due = start + self.opts.period().mul_f64(self.delivered as f64);
            if !wait_until(due, timeout) {
                return Ok(None);
            }
        }
        if (out.width, out.height) != (self.width, self.height) {
            return Err(DeviceError::Unsupported {
                device: "neutral backdrop".into(),
                reason: format!(
                    "output image is {}x{}, the source is {}x{}",
                    out.width, out.height, self.width, self.height
                ),
            });
        }
        out.fill(self.rgba);
        let meta = ColourMeta {
            t_ms: self.delivered as f64 * 1000.0 / self.opts.fps,
            seq: self.delivered,
        };
        self.delivered += 1;
        Ok(Some(meta))
    }

    fn describe(&self) -> String {
        format!(
            "neutral backdrop {:?} {}x{}@{}",
            self.rgba, self.width, self.height, self.opts.fps
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Skeleton;

    fn unpaced() -> ReplayOptions {
        ReplayOptions {
            paced: false,
            ..ReplayOptions::default()
        }
    }

    fn write_frames(dir: &Path, n: u8, w: u32, h: u32) {
        std::fs::create_dir_all(dir.join("frames")).unwrap();
        for i in 0..n {
            let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([i * 10, x as u8, y as u8]));
            img.save(dir.join(format!("frames/{i:06}.png"))).unwrap();
        }
    }

    #[test]
    fn colour_replay_plays_in_name_order_and_stops() {
        let d = tempfile::tempdir().unwrap();
        write_frames(d.path(), 3, 4, 2);
        let mut src = ReplayColour::open(d.path(), unpaced()).unwrap();
        assert!(src.is_preloaded());
        assert_eq!(src.size(), (4, 2));
        let mut out = RgbaImage::new(4, 2);
        for i in 0..3u8 {
            let m = src.next_frame(&mut out, Duration::ZERO).unwrap().unwrap();
            assert_eq!(m.seq, i as u64);
            assert_eq!(out.pixel(3, 1), [i * 10, 3, 1, 255]);
        }
        assert!(src.is_finished());
        assert_eq!(src.next_frame(&mut out, Duration::ZERO).unwrap(), None);
    }

    #[test]
    fn streaming_decode_loops_like_preloaded() {
        let d = tempfile::tempdir().unwrap();
        write_frames(d.path(), 2, 3, 3);
        let opts = ReplayOptions {
            looping: true,
            preload_limit_bytes: 0,
            ..unpaced()
        };
        let mut src = ReplayColour::open(d.path(), opts).unwrap();
        assert!(!src.is_preloaded());
        let mut out = RgbaImage::new(3, 3);
        let mut reds = Vec::new();
        for _ in 0..5 {
            src.next_frame(&mut out, Duration::ZERO).unwrap().unwrap();
            reds.push(out.pixel(0, 0)[0]);
        }
        assert_eq!(reds, [0, 10, 0, 10, 0]);
        assert!(!src.is_finished());
    }

    #[test]
    fn mixed_sizes_and_empty_folders_are_refused() {
        let d = tempfile::tempdir().unwrap();
        assert!(matches!(
            ReplayColour::open(d.path(), unpaced()),
            Err(ReplayError::NoFrames { .. })
        ));
        write_frames(d.path(), 1, 4, 4);
        image::RgbImage::new(5, 4)
            .save(d.path().join("frames/000001.png"))
            .unwrap();
        assert!(matches!(
            ReplayColour::open(d.path(), unpaced()),
            Err(ReplayError::SizeMismatch { got_w: 5, .. })
        ));
        std::fs::write(d.path().join("frames/000001.png"), b"not a png").unwrap();
        assert!(ReplayColour::open(d.path(), unpaced()).is_err());
    }

    #[test]
    fn paced_replay_times_out_before_the_next_frame() {
        let d = tempfile::tempdir().unwrap();
        write_frames(d.path(), 2, 2, 2);
        let opts = ReplayOptions {
            fps: 2.0,
            ..ReplayOptions::default()
        };
        let mut src = ReplayColour::open(d.path(), opts).unwrap();
        let mut out = RgbaImage::new(2, 2);
        assert!(src.next_frame(&mut out, Duration::ZERO).unwrap().is_some());
        // The second frame is due 500 ms later: a 1 ms wait times out.
        assert_eq!(
            src.next_frame(&mut out, Duration::from_millis(1)).unwrap(),
            None
        );
    }

    #[test]
    fn skeleton_replay_offsets_time_across_loops() {
        let mut t = Track::default();
        for i in 0..3 {
            t.push(
                0,
                Skeleton::tracked(100.0 + i as f64 * 40.0, [[0.1, 0.2, 2.0]; 20]),
            );
        }
        let opts = TrackReplayOptions {
            paced: false,
            looping: true,
            rate_hz: 0.0,
            ..TrackReplayOptions::default()
        };
        let mut src = ReplaySkeleton::from_track(t, Path::new("mem"), opts).unwrap();
        let mut f = SkeletonFrame::default();
        let mut times = Vec::new();
        for _ in 0..4 {
            assert!(src.poll(&mut f, Duration::ZERO).unwrap());
            assert_eq!(f.count, 1);
            assert_eq!(f.bodies()[0].id, REPLAY_BODY_ID);
            times.push(f.t_ms);
        }
        assert_eq!(times, [0.0, 40.0, 80.0, 120.0]);
    }

    #[test]
    fn neutral_backdrop_is_opaque() {
        let mut src = NeutralColour::new(2, 1, [1, 2, 3], unpaced()).unwrap();
        let mut out = RgbaImage::new(2, 1);
        src.next_frame(&mut out, Duration::ZERO).unwrap().unwrap();
        assert_eq!(out.data, [1, 2, 3, 255, 1, 2, 3, 255]);
        assert!(NeutralColour::new(0, 1, [0; 3], unpaced()).is_err());
        let bad = ReplayOptions {
            fps: f64::NAN,
            ..unpaced()
        };
        assert!(bad.validate().unwrap_err().msg.contains("fps"));
    }
}
