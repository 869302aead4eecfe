//! V4L2 capture through the `v4l` crate (cargo feature `v4l2`): colour
//! ([`V4l2Colour`](crate::hw::v4l2::V4l2Colour), a [`ColourSource`](crate::hw::ColourSource)) and depth ([`V4l2Depth`](crate::hw::v4l2::V4l2Depth)) from a
//! device node or a `/dev/v4l/by-id/...` link, plus the device listing the
//! doctor prints.
//!
//! Owns: opening, format negotiation (the first of the preferred
//! [`PixelFormat`](crate::hw::capture::PixelFormat)s the device offers; the driver may adjust the size, and
//! the adjusted size is what [`ColourSource::size`](crate::hw::ColourSource::size) reports), the frame
//! rate request (`VIDIOC_S_PARM`, best effort: some drivers have none),
//! mmap streaming with a fixed set of buffers, timeouts, driver timestamps
//! and sequence numbers, and conversion through [`crate::hw::capture`].
//!
//! Invariants: after the first frame, a frame costs one `poll`, one
//! `VIDIOC_QBUF`/`VIDIOC_DQBUF` pair and the conversion; nothing allocates
//! except the MJPEG decoder (see [`crate::imaging::camera_formats`]). `ENODEV` (unplugged,
//! driver unbound) becomes [`DeviceError::Gone`](crate::hw::DeviceError::Gone); the caller reopens with
//! [`crate::hw::reopen::Reopener`].
//!
//! Two quirks of `v4l` 0.14 shape the code. Its `Stream::next` re-queues
//! the previous buffer before waiting, so a timeout inside it would leave
//! the queue inconsistent: we `poll` the device ourselves first and only
//! call `next` when a buffer is ready; a timeout before the very first
//! frame drops the stream, which is rebuilt on the next call. And its
//! `Stream` panics in `Drop` if `VIDIOC_STREAMOFF` fails for a reason other
//! than `ENODEV`; that cannot be caught here.

use std::path::{Path, PathBuf};
use std::time::Duration;

use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::CaptureStream;
use v4l::video::Capture;

use super::capture::{
    CaptureOptions, ColourConverter, DepthCaptureOptions, DepthConverter, PixelFormat,
    VideoDeviceInfo, VideoFormatInfo, choose_format, fourcc_str, resolve_device,
};
use super::{ColourMeta, ColourSource, DeviceError};
use crate::imaging::RgbaImage;

/// This build has V4L2 capture.
pub const BUILT: bool = true;

/// Longest single wait handed to the driver (v4l takes an i32 of ms).
const MAX_WAIT: Duration = Duration::from_secs(60);

fn io_err(path: &Path, call: &'static str, source: std::io::Error) -> DeviceError {
    if source.raw_os_error() == Some(libc::ENODEV) {
        DeviceError::Gone {
            device: path.display().to_string(),
            reason: call.to_string(),
            source: Some(Box::new(source)),
        }
    } else {
        DeviceError::Io {
            device: path.display().to_string(),
            call,
            source,
        }
    }
}

/// An open, negotiated capture device and its stream.
struct RawStream {
    path: PathBuf,
    dev: v4l::Device,
    stream: Option<Stream<'static>>,
    buffers: u32,
    started: bool,
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: usize,
    fps: Option<f64>,
}

impl RawStream {
    fn open(
        path: &Path,
        preferred: &[PixelFormat],
        width: u32,
        height: u32,
        fps: u32,
        buffers: u32,
    ) -> Result<Self, DeviceError> {
        let node = resolve_device(path).map_err(|e| io_err(path, "open", e))?;
        let dev = v4l::Device::with_path(&node).map_err(|e| io_err(path, "open", e))?;
        let caps = dev
            .query_caps()
            .map_err(|e| io_err(path, "VIDIOC_QUERYCAP", e))?;
        use v4l::capability::Flags;
        if !caps
            .capabilities
            .contains(Flags::VIDEO_CAPTURE | Flags::STREAMING)
        {
            return Err(DeviceError::Unsupported {
                device: path.display().to_string(),
                reason: format!(
                    "{} ({}) offers no single-planar streaming capture",
                    caps.card, caps.driver
                ),
            });
        }
        let offered: Vec<[u8; 4]> = dev
            .enum_formats()
            .map_err(|e| io_err(path, "VIDIOC_ENUM_FMT", e))?
            .iter()
            .map(|f| f.fourcc.repr)
            .collect();
        let format =
            choose_format(&offered, preferred).ok_or_else(|| DeviceError::Unsupported {
                device: path.display().to_string(),
                reason: format!(
                    "offers {}, none of the wanted {}",
                    offered
                        .iter()
                        .map(|f| fourcc_str(*f))
                        .collect::<Vec<_>>()
                        .join(", "),
                    preferred
                        .iter()
                        .map(|f| fourcc_str(f.fourcc()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })?;
        let want = v4l::Format::new(width, height, v4l::FourCC::new(&format.fourcc()));
        let got = dev
            .set_format(&want)
            .map_err(|e| io_err(path, "VIDIOC_S_FMT", e))?;
        if got.fourcc.repr != format.fourcc() {
            return Err(DeviceError::Unsupported {
                device: path.display().to_string(),
                reason: format!(
                    "asked for {}, the driver set {}",
                    fourcc_str(format.fourcc()),
                    fourcc_str(got.fourcc.repr)
                ),
            });
        }
        if (got.width, got.height) != (width, height) {
            tracing::info!(
                device = %path.display(),
                "asked for {width}x{height}, the driver chose {}x{}",
                got.width,
                got.height
            );
        }
        let fps = match dev.set_params(&v4l::video::capture::Parameters::with_fps(fps)) {
            Ok(p) if p.interval.numerator > 0 => {
                Some(p.interval.denominator as f64 / p.interval.numerator as f64)
            }
            Ok(_) => None,
            Err(e) => {
                tracing::debug!(device = %path.display(), error = %e, "VIDIOC_S_PARM not supported");
                None
            }
        };
        let mut s = RawStream {
            path: path.to_path_buf(),
            dev,
            stream: None,
            buffers,
            started: false,
            format,
            width: got.width,
            height: got.height,
            stride: got.stride as usize,
            fps,
        };
        s.make_stream()?;
        Ok(s)
    }

    fn make_stream(&mut self) -> Result<(), DeviceError> {
        let stream = Stream::with_buffers(&self.dev, Type::VideoCapture, self.buffers)
            .map_err(|e| io_err(&self.path, "VIDIOC_REQBUFS/mmap", e))?;
        self.stream = Some(stream);
        self.started = false;
        Ok(())
    }

    fn describe(&self) -> String {
        format!(
            "{} {} {}x{}@{}",
            self.path.display(),
            fourcc_str(self.format.fourcc()),
            self.width,
            self.height,
            self.fps.map_or("?".to_string(), |f| format!("{f:.0}"))
        )
    }

    /// Waits up to `timeout` for a buffer and hands its used bytes to `f`.
    fn next<R>(
        &mut self,
        timeout: Duration,
        f: impl FnOnce(&[u8], ColourMeta, &Path) -> Result<R, DeviceError>,
    ) -> Result<Option<R>, DeviceError> {
        if self.stream.is_none() {
            self.make_stream()?;
        }
        let wait = timeout.min(MAX_WAIT);
        let stream = self.stream.as_mut().expect("stream exists");
        if self.started {
            let ready = stream
                .handle()
                .poll(libc::POLLIN, wait.as_millis() as i32)
                .map_err(|e| io_err(&self.path, "poll", e))?;
            if ready == 0 {
                return Ok(None);
            }
        } else {
            stream.set_timeout(wait);
        }
        let r = CaptureStream::next(stream);
        let (buf, meta) = match r {
            Ok(x) => x,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut && !self.started => {
                // All buffers are queued and streaming is on, but `v4l`
                // would re-queue buffer 0 next time: start over.
                self.stream = None;
                return Ok(None);
            }
            Err(e) => return Err(io_err(&self.path, "VIDIOC_DQBUF", e)),
        };
        self.started = true;
        let used = (meta.bytesused as usize).min(buf.len());
        let fm = ColourMeta {
            t_ms: meta.timestamp.sec as f64 * 1000.0 + meta.timestamp.usec as f64 / 1000.0,
            seq: meta.sequence as u64,
        };
        f(&buf[..used], fm, &self.path).map(Some)
    }
}

/// A V4L2 colour camera.
pub struct V4l2Colour {
    stream: RawStream,
    conv: ColourConverter,
}

impl V4l2Colour {
    /// Opens and negotiates the device; streaming starts with the first frame.
    pub fn open(opts: &CaptureOptions) -> Result<Self, DeviceError> {
        opts.validate().map_err(|e| DeviceError::Refused {
            device: opts.device.display().to_string(),
            source: Box::new(e),
        })?;
        let raw = RawStream::open(
            &opts.device,
            &opts.formats,
            opts.width,
            opts.height,
            opts.fps,
            opts.buffers,
        )?;
        let conv =
            ColourConverter::new(raw.format, raw.width, raw.height, raw.stride).map_err(|e| {
                DeviceError::Data {
                    device: opts.device.display().to_string(),
                    what: "converter",
                    source: Box::new(e),
                }
            })?;
        tracing::info!(camera = %raw.describe(), "colour camera open");
        Ok(V4l2Colour { stream: raw, conv })
    }

    /// The negotiated format.
    pub fn format(&self) -> PixelFormat {
        self.stream.format
    }
}

impl ColourSource for V4l2Colour {
    fn size(&self) -> (u32, u32) {
        (self.stream.width, self.stream.height)
    }

    fn next_frame(
        &mut self,
        out: &mut RgbaImage,
        timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        let conv = &mut self.conv;
        self.stream.next(timeout, |raw, meta, path| {
            conv.convert(raw, out).map_err(|e| DeviceError::Data {
                device: path.display().to_string(),
                what: "frame conversion",
                source: Box::new(e),
            })?;
            Ok(meta)
        })
    }

    fn describe(&self) -> String {
        self.stream.describe()
    }
}

/// A V4L2 depth camera (Kinect v1 via `gspca_kinect depth_mode=1`, or Z16).
pub struct V4l2Depth {
    stream: RawStream,
    conv: DepthConverter,
}

impl V4l2Depth {
    /// Opens and negotiates the device.
    pub fn open(opts: &DepthCaptureOptions) -> Result<Self, DeviceError> {
        opts.validate().map_err(|e| DeviceError::Refused {
            device: opts.device.display().to_string(),
            source: Box::new(e),
        })?;
        let raw = RawStream::open(
            &opts.device,
            &opts.formats,
            opts.width,
            opts.height,
            opts.fps,
            opts.buffers,
        )?;
        let conv =
            DepthConverter::new(raw.format, raw.width, raw.height, raw.stride).map_err(|e| {
                DeviceError::Data {
                    device: opts.device.display().to_string(),
                    what: "converter",
                    source: Box::new(e),
                }
            })?;
        tracing::info!(camera = %raw.describe(), "depth camera open");
        Ok(V4l2Depth { stream: raw, conv })
    }

    /// Frame size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.stream.width, self.stream.height)
    }

    /// The negotiated format.
    pub fn format(&self) -> PixelFormat {
        self.stream.format
    }

    /// Waits up to `timeout` for a frame and writes millimetres (0 = no
    /// reading) into `out` (`width * height` samples).
    pub fn next_frame(
        &mut self,
        out: &mut [u16],
        timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        let conv = &self.conv;
        self.stream.next(timeout, |raw, meta, path| {
            conv.convert(raw, out).map_err(|e| DeviceError::Data {
                device: path.display().to_string(),
                what: "depth conversion",
                source: Box::new(e),
            })?;
            Ok(meta)
        })
    }

    /// A one-line description for logs.
    pub fn describe(&self) -> String {
        self.stream.describe()
    }
}

fn sizes(dev: &v4l::Device, fourcc: v4l::FourCC) -> Vec<String> {
    use v4l::framesize::FrameSizeEnum;
    match dev.enum_framesizes(fourcc) {
        Ok(list) => list
            .into_iter()
            .map(|s| match s.size {
                FrameSizeEnum::Discrete(d) => format!("{}x{}", d.width, d.height),
                FrameSizeEnum::Stepwise(s) => format!(
                    "{}x{}-{}x{}/{}x{}",
                    s.min_width,
                    s.min_height,
                    s.max_width,
                    s.max_height,
                    s.step_width,
                    s.step_height
                ),
            })
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// Every `/dev/video*` node with its driver, card and formats.
pub fn list_devices() -> Result<Vec<VideoDeviceInfo>, DeviceError> {
    let mut out = Vec::new();
    let mut nodes: Vec<PathBuf> = v4l::context::enum_devices()
        .iter()
        .map(|n| n.path().to_path_buf())
        .collect();
    nodes.sort();
    for path in nodes {
        let dev = match v4l::Device::with_path(&path) {
            Ok(d) => d,
            Err(e) => {
                out.push(VideoDeviceInfo {
                    path: path.clone(),
                    driver: String::new(),
                    card: format!("cannot open: {e}"),
                    bus: String::new(),
                    can_capture: false,
                    formats: Vec::new(),
                });
                continue;
            }
        };
        let Ok(caps) = dev.query_caps() else {
            continue;
        };
        use v4l::capability::Flags;
        let can_capture = caps
            .capabilities
            .contains(Flags::VIDEO_CAPTURE | Flags::STREAMING);
        let formats = dev
            .enum_formats()
            .unwrap_or_default()
            .into_iter()
            .map(|f| VideoFormatInfo {
                fourcc: fourcc_str(f.fourcc.repr),
                description: f.description.clone(),
                supported: PixelFormat::from_fourcc(f.fourcc.repr).is_some(),
                sizes: sizes(&dev, f.fourcc),
            })
            .collect();
        out.push(VideoDeviceInfo {
            path,
            driver: caps.driver,
            card: caps.card,
            bus: caps.bus,
            can_capture,
            formats,
        });
    }
    Ok(out)
}
