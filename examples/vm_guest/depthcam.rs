//! The depth camera of scenario 6: a v4l2loopback device (built out of tree
//! by the harness, with Z16 in its format table) that a feeder thread
//! writes the studio's depth recording into, 640x480 Z16 at 30 frames/s,
//! the way a Z16 depth camera would deliver it to the daemon.
//!
//! The feeder is the device's writer: `VIDIOC_S_FMT` on the output side,
//! then one `write()` per frame. v4l2loopback numbers the written frames
//! from 0 (`v4l2_buffer.sequence` of the reader's buffer is the writer's
//! count), so the feeder's list of what it wrote maps a sequence number the
//! daemon saw back to a recording frame and its ground truth. Stopping the
//! feeder closes the device: to a reader the camera falls silent. The pure
//! analysis of the daemon's tracker trace against the ground truth is at
//! the end ([`analyse`]) and unit-tested.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use fitmirror::skeleton::{JOINT_COUNT, Joint, Track};
use fitmirror::tracker::DepthRecording;
use fitmirror::tracker::recording::TraceRow;

use crate::report::{CheckError, fail};
use crate::util;

/// The label the module gives the node (`card_label`): found by it, never by number.
pub const CARD_LABEL: &str = "fitmirror-depth";
/// Frame rate of the feeder (a Kinect's, and a Z16 camera's usual one).
pub const FEED_FPS: f64 = 30.0;

/// Loads v4l2loopback with one device labelled [`CARD_LABEL`]; `exclusive_caps=0`
/// announces capture and output at once (the daemon wants a capture
/// device), `max_buffers=4` lets the reader queue the daemon's four buffers.
pub fn load_module() -> Result<PathBuf, CheckError> {
    let out = std::process::Command::new("modprobe")
        .args([
            "v4l2loopback",
            "devices=1",
            "exclusive_caps=0",
            "max_buffers=4",
            &format!("card_label={CARD_LABEL}"),
        ])
        .output()
        .map_err(CheckError::io("spawn", "modprobe"))?;
    if !out.status.success() {
        return fail(format!(
            "modprobe v4l2loopback: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    util::wait_until("the v4l2loopback node", Duration::from_secs(5), || {
        find_node().filter(|p| p.exists())
    })
}

/// Removes the module, retrying while a reader still holds the device.
pub fn unload_module(timeout: Duration) -> Result<Duration, CheckError> {
    let t = Instant::now();
    let mut last = String::new();
    let ok = util::wait_for(timeout, Duration::from_millis(100), || {
        let out = std::process::Command::new("rmmod")
            .arg("v4l2loopback")
            .output()
            .ok()?;
        if out.status.success() {
            return Some(());
        }
        last = String::from_utf8_lossy(&out.stderr).trim().to_owned();
        None
    });
    match ok {
        Some(()) => Ok(t.elapsed()),
        None => fail(format!("rmmod v4l2loopback kept failing: {last}")),
    }
}

/// The node whose name is [`CARD_LABEL`].
pub fn find_node() -> Option<PathBuf> {
    util::find_class_device("/sys/class/video4linux", "video", CARD_LABEL)
}

/// The feed files `vm_guest prepare-depth` writes on the host: every frame
/// of the recording as raw little-endian millimetres in one file (decoding
/// PNGs in the guest would take the emulated CPU from the daemon), its
/// size and empty frames, and the ground truth.
const FEED_FRAMES: &str = "frames.z16";
const FEED_META: &str = "feed.toml";
const FEED_TRUTH: &str = "truth_skeleton.csv";

#[derive(serde::Serialize, serde::Deserialize)]
struct FeedMeta {
    width: u32,
    height: u32,
    frames: usize,
    empty_frames: usize,
    fps: f64,
}

/// On the host: turns the studio's depth recording `rec_dir` (the layout
/// of `docs/capture-layout.md`) into the feed files in `out`.
pub fn prepare(rec_dir: &Path, out: &Path) -> Result<usize, CheckError> {
    let rec = DepthRecording::open(rec_dir)
        .map_err(|e| CheckError::Failed(format!("{}: {e}", rec_dir.display())))?;
    std::fs::create_dir_all(out).map_err(CheckError::io("mkdir", out))?;
    let fp = out.join(FEED_FRAMES);
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(&fp).map_err(CheckError::io("create", &fp))?);
    let mut f = Vec::new();
    for i in 0..rec.len() {
        rec.read(i, &mut f)
            .map_err(|e| CheckError::Failed(format!("{}: frame {i}: {e}", rec_dir.display())))?;
        for v in &f {
            w.write_all(&v.to_le_bytes())
                .map_err(CheckError::io("write", &fp))?;
        }
    }
    w.flush().map_err(CheckError::io("write", &fp))?;
    let meta = FeedMeta {
        width: rec.intrinsics.width,
        height: rec.intrinsics.height,
        frames: rec.len(),
        empty_frames: rec.empty_frames,
        fps: rec.fps,
    };
    let mp = out.join(FEED_META);
    let text =
        toml::to_string(&meta).map_err(|e| CheckError::Failed(format!("{}: {e}", mp.display())))?;
    std::fs::write(&mp, text).map_err(CheckError::io("write", &mp))?;
    let tp = out.join(FEED_TRUTH);
    std::fs::copy(rec_dir.join(FEED_TRUTH), &tp).map_err(CheckError::io("copy", &tp))?;
    Ok(rec.len())
}

/// The recording in memory, as the feeder plays it. The device carries it
/// at twice its size, every pixel doubled: a Kinect-sized 640x480 Z16
/// stream for a 320x240 recording, of which the daemon's 2x subsampling
/// (every other pixel of every other row) gives the tracker exactly the
/// recording's pixels, at the intrinsics it was rendered with.
pub struct Recording {
    pub width: u32,
    pub height: u32,
    pub empty_frames: usize,
    frames: Vec<u16>,
    /// Every frame as the device carries it ([`Recording::device_frame`]),
    /// made once at load: the feeder then costs one `write()` a frame.
    device: Vec<Vec<u8>>,
    pub truth: Track,
}

impl Recording {
    pub fn load(dir: &Path) -> Result<Recording, CheckError> {
        let mp = dir.join(FEED_META);
        let text = std::fs::read_to_string(&mp).map_err(CheckError::io("read", &mp))?;
        let m: FeedMeta = toml::from_str(&text)
            .map_err(|e| CheckError::Failed(format!("{}: {e}", mp.display())))?;
        let fp = dir.join(FEED_FRAMES);
        let bytes = std::fs::read(&fp).map_err(CheckError::io("read", &fp))?;
        let n = m.width as usize * m.height as usize;
        if n == 0
            || bytes.len() != 2 * n * m.frames
            || m.empty_frames == 0
            || m.empty_frames >= m.frames
        {
            return fail(format!(
                "{}: {} bytes for {} frames of {}x{} ({} empty)",
                fp.display(),
                bytes.len(),
                m.frames,
                m.width,
                m.height,
                m.empty_frames
            ));
        }
        if m.fps != FEED_FPS {
            return fail(format!(
                "{}: recorded at {} frames/s, the feeder plays {FEED_FPS}",
                mp.display(),
                m.fps
            ));
        }
        let frames: Vec<u16> = bytes
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        let tp = dir.join(FEED_TRUTH);
        let truth = Track::read(&tp).map_err(|source| CheckError::Track {
            path: tp.clone(),
            source,
        })?;
        if truth.len() < m.frames {
            return fail(format!(
                "{}: {} rows for {} frames",
                tp.display(),
                truth.len(),
                m.frames
            ));
        }
        let mut rec = Recording {
            width: m.width,
            height: m.height,
            empty_frames: m.empty_frames,
            frames,
            device: Vec::new(),
            truth,
        };
        rec.device = (0..rec.len())
            .map(|i| {
                let mut b = Vec::new();
                rec.device_frame(i, &mut b);
                b
            })
            .collect();
        Ok(rec)
    }

    /// Frame `i` as the device carries it, made at load.
    pub fn device_bytes(&self, i: usize) -> &[u8] {
        &self.device[i]
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len() / (self.width as usize * self.height as usize)
    }

    /// The size of the frames on the device.
    pub fn device_size(&self) -> (u32, u32) {
        (2 * self.width, 2 * self.height)
    }

    /// Frame `i` as the device carries it: Z16 (little-endian millimetres)
    /// at [`Recording::device_size`], every pixel doubled.
    pub fn device_frame(&self, i: usize, out: &mut Vec<u8>) {
        let (w, h) = (self.width as usize, self.height as usize);
        let f = &self.frames[i * w * h..(i + 1) * w * h];
        // Two device rows (4 bytes a source pixel each) per source row; the
        // second is a copy of the first (cheap: the feeder runs at 30
        // frames/s on the emulated CPU beside the daemon).
        let line = 4 * w;
        out.resize(2 * line * h, 0);
        for (row, dst) in f.chunks_exact(w).zip(out.chunks_exact_mut(2 * line)) {
            let (first, second) = dst.split_at_mut(line);
            for (v, px) in row.iter().zip(first.chunks_exact_mut(4)) {
                let [lo, hi] = v.to_le_bytes();
                px.copy_from_slice(&[lo, hi, lo, hi]);
            }
            second.copy_from_slice(first);
        }
    }
}

/// What the feeder plays.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Mode {
    /// The empty room over and over (the tracker learns its background).
    HoldEmpty = 0,
    /// The shopper's part once, then its last frame over and over; a frame
    /// set with [`Feeder::hold_at`] is repeated when reached until released.
    Play = 1,
}

/// No frame held ([`Feeder::hold_at`]).
const NO_HOLD: usize = usize::MAX;

struct Shared {
    mode: AtomicU8,
    hold: AtomicUsize,
    /// In [`Mode::Play`], each recording frame is written this many times.
    repeat: AtomicUsize,
    stop: AtomicBool,
    /// `played[k]`: the recording frame written as the device's frame `k`.
    played: Mutex<Vec<u32>>,
    error: Mutex<Option<String>>,
}

/// The writer thread.
pub struct Feeder {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Feeder {
    /// Opens `node` as the writer, sets Z16 at the recording's size and
    /// starts writing (in [`Mode::HoldEmpty`]).
    pub fn start(node: &Path, rec: Arc<Recording>) -> Result<Feeder, CheckError> {
        let dev = v4l::Device::with_path(node).map_err(|source| CheckError::V4l2 {
            call: "open (writer)",
            path: node.to_owned(),
            source,
        })?;
        // Or the daemon, started later, would inherit it and keep the device open.
        crate::sys::set_cloexec(dev.handle().fd())
            .map_err(CheckError::io("fcntl FD_CLOEXEC", node))?;
        let (dw, dh) = rec.device_size();
        let want = v4l::Format::new(dw, dh, v4l::FourCC::new(b"Z16 "));
        let got =
            v4l::video::Output::set_format(&dev, &want).map_err(|source| CheckError::V4l2 {
                call: "VIDIOC_S_FMT (output)",
                path: node.to_owned(),
                source,
            })?;
        if (got.width, got.height, &got.fourcc.repr) != (dw, dh, b"Z16 ") {
            return fail(format!(
                "{}: asked for {dw}x{dh} Z16, the driver set {}x{} {}",
                node.display(),
                got.width,
                got.height,
                got.fourcc
            ));
        }
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(node)
            .map_err(CheckError::io("open (writer)", node))?;
        let shared = Arc::new(Shared {
            mode: AtomicU8::new(Mode::HoldEmpty as u8),
            hold: AtomicUsize::new(NO_HOLD),
            repeat: AtomicUsize::new(1),
            stop: AtomicBool::new(false),
            played: Mutex::new(Vec::new()),
            error: Mutex::new(None),
        });
        let sh = shared.clone();
        let path = node.to_owned();
        let thread = std::thread::Builder::new()
            .name("depth-feeder".into())
            .spawn(move || {
                let _format_holder = dev;
                let period = Duration::from_secs_f64(1.0 / FEED_FPS);
                let t0 = Instant::now();
                let (mut k, mut empty_i, mut play_i) = (0u32, 0usize, rec.empty_frames);
                let mut written_same = 0usize;
                while !sh.stop.load(Ordering::Relaxed) {
                    let i = if sh.mode.load(Ordering::Relaxed) == Mode::Play as u8 {
                        let i = play_i;
                        written_same += 1;
                        if i != sh.hold.load(Ordering::Relaxed)
                            && written_same >= sh.repeat.load(Ordering::Relaxed)
                        {
                            play_i = (play_i + 1).min(rec.len() - 1);
                            written_same = 0;
                        }
                        i
                    } else {
                        let i = empty_i;
                        empty_i = (empty_i + 1) % rec.empty_frames;
                        i
                    };
                    if let Err(e) = file.write_all(rec.device_bytes(i)) {
                        *sh.error.lock().unwrap() =
                            Some(format!("write {}: frame {k}: {e}", path.display()));
                        break;
                    }
                    sh.played.lock().unwrap().push(i as u32);
                    k += 1;
                    // An even 30 frames/s on the wall clock, without drift.
                    let next = t0 + period * k;
                    if let Some(d) = next.checked_duration_since(Instant::now()) {
                        std::thread::sleep(d);
                    }
                }
            })
            .map_err(CheckError::io("spawn", "depth feeder"))?;
        Ok(Feeder {
            shared,
            thread: Some(thread),
        })
    }

    pub fn set_mode(&self, m: Mode) {
        self.shared.mode.store(m as u8, Ordering::Relaxed);
    }

    /// In [`Mode::Play`], write every recording frame `n` times (a shopper
    /// moving `n` times slower; still 30 frames/s on the device).
    pub fn slow_down(&self, n: usize) {
        self.shared.repeat.store(n.max(1), Ordering::Relaxed);
    }

    /// In [`Mode::Play`], stop at recording frame `frame` and repeat it
    /// (the shopper holding a pose) until called with `None`.
    pub fn hold_at(&self, frame: Option<usize>) {
        self.shared
            .hold
            .store(frame.unwrap_or(NO_HOLD), Ordering::Relaxed);
    }

    /// Frames written so far.
    pub fn written(&self) -> usize {
        self.shared.played.lock().unwrap().len()
    }

    /// A copy of the map from device sequence number to recording frame.
    pub fn played(&self) -> Vec<u32> {
        self.shared.played.lock().unwrap().clone()
    }

    /// The write error that stopped the thread, if one did.
    pub fn error(&self) -> Option<String> {
        self.shared.error.lock().unwrap().clone()
    }

    /// Stops writing and closes the device (the camera falls silent).
    pub fn stop(mut self) -> Vec<u32> {
        self.halt();
        self.played()
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Feeder {
    fn drop(&mut self) {
        self.halt();
    }
}

/// Reads the daemon's tracker trace (missing file: no rows yet).
pub fn read_trace(path: &Path) -> Vec<TraceRow> {
    std::fs::read_to_string(path)
        .map(|t| t.lines().filter_map(TraceRow::parse).collect())
        .unwrap_or_default()
}

/// The first truth row of the calibration gesture: the studio's shopper
/// with both hands 5 cm above the head (the criterion of `fitmirror eval
/// tracker`).
pub fn gesture_frame(truth: &Track) -> Option<usize> {
    truth.frames.iter().position(|s| {
        let present = s.states.iter().all(|st| st.is_usable());
        let (l, r, h) = (
            s.joint(Joint::HandLeft),
            s.joint(Joint::HandRight),
            s.joint(Joint::Head),
        );
        present && l[1] > h[1] + 0.05 && r[1] > h[1] + 0.05
    })
}

/// The frame of the gesture with the hands highest above the head (the
/// lower hand counts).
pub fn gesture_peak(truth: &Track) -> Option<usize> {
    let start = gesture_frame(truth)?;
    let lift = |s: &fitmirror::skeleton::Skeleton| {
        s.joint(Joint::HandLeft)[1].min(s.joint(Joint::HandRight)[1]) - s.joint(Joint::Head)[1]
    };
    (start..truth.len())
        .filter(|&i| truth.frames[i].states.iter().all(|st| st.is_usable()))
        .max_by(|&a, &b| lift(&truth.frames[a]).total_cmp(&lift(&truth.frames[b])))
}

/// The trunk's centre line: hip centre, spine, shoulder centre, head (the
/// joints every fit places first; see `depth.rs`).
pub fn is_core(j: Joint) -> bool {
    matches!(
        j,
        Joint::HipCenter | Joint::Spine | Joint::ShoulderCenter | Joint::Head
    )
}

/// The daemon's tracking measured against the ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Analysis {
    /// Trace rows of the played part (frames the daemon's tracker processed).
    pub processed: usize,
    /// Of those, rows with a skeleton and a present shopper in the truth.
    pub compared: usize,
    /// Recording frames from the gesture's first frame to the first skeleton.
    pub lock_frames: Option<i64>,
    /// Frames the daemon's tracker processed from the gesture's first
    /// frame on, up to and including the first skeleton.
    pub lock_processed: Option<usize>,
    /// Mean joint error over the compared rows, cm.
    pub mean_cm: f64,
    /// Share of compared joints within 10 cm.
    pub within_10cm: f64,
    /// Frames written from the start of the play to its end (30 per second).
    pub played_frames: usize,
    /// Mean error (cm) and share within 10 cm of the trunk's centre line
    /// ([`is_core`]).
    pub core_mean_cm: f64,
    pub core_within_10cm: f64,
    /// Per compared row: sequence number, recording frame, mean joint error (cm).
    pub per_row: Vec<(u64, u32, f64)>,
    /// Mean error per joint (cm), SDK order.
    pub per_joint_cm: [f64; JOINT_COUNT],
}

/// Maps each trace row to the recording frame the feeder wrote as that
/// sequence number and compares the skeletons with the ground truth.
/// Rows before `play_from` (a sequence number: the feeder's first frame in
/// [`Mode::Play`]) are the empty room and are not compared.
pub fn analyse(rows: &[TraceRow], played: &[u32], play_from: usize, truth: &Track) -> Analysis {
    let gesture = gesture_frame(truth);
    let mut a = Analysis {
        processed: 0,
        compared: 0,
        lock_frames: None,
        lock_processed: None,
        mean_cm: 0.0,
        within_10cm: 0.0,
        played_frames: played.len().saturating_sub(play_from),
        per_row: Vec::new(),
        per_joint_cm: [0.0; JOINT_COUNT],
        core_mean_cm: 0.0,
        core_within_10cm: 0.0,
    };
    let (mut core_sum, mut core_within, mut core_n) = (0.0f64, 0u64, 0u64);
    let (mut sum, mut within) = (0.0f64, 0u64);
    let mut since_gesture = 0usize;
    for r in rows {
        let seq = r.seq as usize;
        if seq < play_from {
            continue;
        }
        let Some(&frame) = played.get(seq) else {
            continue;
        };
        a.processed += 1;
        if gesture.is_some_and(|g| frame as usize >= g) {
            since_gesture += 1;
        }
        let Some(j) = r.joints else {
            continue;
        };
        if a.lock_frames.is_none()
            && let Some(g) = gesture
        {
            a.lock_frames = Some(frame as i64 - g as i64);
            a.lock_processed = Some(since_gesture);
        }
        let Some(gt) = truth.frames.get(frame as usize) else {
            continue;
        };
        if !gt.states.iter().all(|s| s.is_usable()) {
            continue;
        }
        a.compared += 1;
        let mut row_sum = 0.0;
        for (k, (p, q)) in j.iter().zip(&gt.joints).enumerate() {
            let e = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            let e = f64::from(e);
            sum += e;
            row_sum += e;
            a.per_joint_cm[k] += e * 100.0;
            within += u64::from(e < 0.10);
            if is_core(Joint::ALL[k]) {
                core_sum += e;
                core_within += u64::from(e < 0.10);
                core_n += 1;
            }
        }
        a.per_row
            .push((r.seq, frame, row_sum / JOINT_COUNT as f64 * 100.0));
    }
    for v in a.per_joint_cm.iter_mut() {
        *v /= a.compared.max(1) as f64;
    }
    let n = (a.compared * JOINT_COUNT).max(1) as f64;
    a.mean_cm = sum / n * 100.0;
    a.within_10cm = within as f64 / n;
    a.core_mean_cm = core_sum / core_n.max(1) as f64 * 100.0;
    a.core_within_10cm = core_within as f64 / core_n.max(1) as f64;
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use fitmirror::skeleton::{JointState, Skeleton};

    fn standing(t: f64, hands_up: bool) -> Skeleton {
        let mut j = [[0.0f32, 0.0, 2.5]; JOINT_COUNT];
        j[Joint::Head.index()] = [0.0, 0.6, 2.5];
        let hy = if hands_up { 0.8 } else { -0.2 };
        j[Joint::HandLeft.index()] = [-0.3, hy, 2.5];
        j[Joint::HandRight.index()] = [0.3, hy, 2.5];
        Skeleton::tracked(t, j)
    }

    fn truth() -> Track {
        // Frames 0-1 nobody, 2-3 standing, 4-5 hands up, 6 standing.
        let mut t = Track::default();
        for i in 0..7 {
            let mut s = standing(i as f64 * 33.3, (4..=5).contains(&i));
            if i < 2 {
                s.states = [JointState::NotTracked; JOINT_COUNT];
            }
            t.push(0, s);
        }
        t
    }

    fn row(seq: u64, joints: Option<[[f32; 3]; JOINT_COUNT]>) -> TraceRow {
        TraceRow {
            seq,
            t_ms: seq as f64 * 33.3,
            state: if joints.is_some() {
                "tracking"
            } else {
                "waiting"
            }
            .into(),
            joints,
        }
    }

    #[test]
    fn device_frames_double_every_pixel() {
        let rec = Recording {
            width: 2,
            height: 1,
            empty_frames: 1,
            frames: vec![1000, 0x0102, 7, 8],
            device: Vec::new(),
            truth: Track::default(),
        };
        assert_eq!((rec.len(), rec.device_size()), (2, (4, 2)));
        let mut out = Vec::new();
        rec.device_frame(0, &mut out);
        let row = [0xE8, 0x03, 0xE8, 0x03, 0x02, 0x01, 0x02, 0x01];
        assert_eq!(out, [row, row].concat());
        // The daemon's 2x subsampling gives the recording's pixels back.
        let mm: Vec<u16> = out
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        assert_eq!([mm[0], mm[2]], [1000, 0x0102]);
        rec.device_frame(1, &mut out);
        assert_eq!(&out[..4], &[7, 0, 7, 0]);
    }

    #[test]
    fn the_gesture_is_both_hands_above_the_head() {
        assert_eq!(gesture_frame(&truth()), Some(4));
        assert!(matches!(gesture_peak(&truth()), Some(4 | 5)));
        let mut t = Track::default();
        t.push(0, standing(0.0, false));
        assert_eq!(gesture_frame(&t), None);
    }

    #[test]
    fn analysis_maps_sequence_numbers_to_recording_frames() {
        let tr = truth();
        // The device's frames 0-2 were the empty room (recording frame 0,
        // 1, 0), then the play from recording frame 2 on.
        let played = [0, 1, 0, 2, 3, 4, 5, 6, 6];
        let exact = |f: usize| Some(tr.frames[f].joints);
        let mut off = tr.frames[6].joints;
        for j in off.iter_mut() {
            j[0] += 0.2; // 20 cm off on every joint
        }
        let rows = [
            row(1, None),
            row(3, None),
            row(5, None),
            row(6, exact(5)),
            row(8, Some(off)),
        ];
        let a = analyse(&rows, &played, 3, &tr);
        assert_eq!(a.processed, 4);
        assert_eq!(a.compared, 2);
        // The first skeleton is recording frame 5, the gesture starts at 4.
        assert_eq!(a.lock_frames, Some(1));
        // Rows 5 (recording frame 4, the gesture) and 6: the second one locked.
        assert_eq!(a.lock_processed, Some(2));
        assert!((a.mean_cm - 10.0).abs() < 1e-3, "{a:?}");
        assert!((a.within_10cm - 0.5).abs() < 1e-9);
        assert!((a.core_mean_cm - 10.0).abs() < 1e-3);
        assert!((a.core_within_10cm - 0.5).abs() < 1e-9);
        assert_eq!(a.played_frames, 6);
    }

    #[test]
    fn no_skeleton_no_lock_and_no_error() {
        let tr = truth();
        let a = analyse(&[row(4, None)], &[0, 1, 2, 3, 4], 2, &tr);
        assert_eq!((a.processed, a.compared, a.lock_frames), (1, 0, None));
        assert_eq!(a.mean_cm, 0.0);
    }
}
