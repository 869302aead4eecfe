//! Camera capture settings and the raw-to-pipeline conversion step, shared
//! by the V4L2 backend (feature `v4l2`) and the default build, so that
//! format choice and conversion are tested without a device.
//!
//! Owns: [`PixelFormat`] (the fourccs we read), [`CaptureOptions`] /
//! [`DepthCaptureOptions`] (what the configuration asks for), format
//! negotiation by preference ([`choose_format`]), device path resolution
//! (`/dev/v4l/by-id/...` links), and the converters that turn one raw
//! buffer into RGBA8 ([`ColourConverter`]) or millimetres
//! ([`DepthConverter`]).
//!
//! Invariants: converters allocate at construction only (MJPEG: see
//! [`crate::imaging::camera_formats`] for the decoder's own allocations); a raw buffer of
//! the wrong size is an error, never a panic or a partial frame.

use std::path::{Path, PathBuf};

use crate::imaging::RgbaImage;
use crate::imaging::camera_formats::{
    self as convert, DecodeError, DisparityBits, DisparityTable, FormatError,
};

/// Pixel formats the capture code reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum PixelFormat {
    /// `YUYV`, 4:2:2 packed (most UVC webcams).
    Yuyv,
    /// `MJPG`, one JPEG per frame.
    Mjpeg,
    /// `RGB3`.
    Rgb24,
    /// `BGR3`.
    Bgr24,
    /// `GRBG`, 8-bit Bayer (Kinect v1 colour through `gspca_kinect`).
    Grbg,
    /// `Y10B`, 10-bit packed (Kinect v1 depth through `gspca_kinect`, `depth_mode=1`).
    Y10b,
    /// `Z16 `, 16-bit depth in millimetres (UVC depth cameras).
    Z16,
}

impl PixelFormat {
    /// Every format, colour first.
    pub const ALL: [PixelFormat; 7] = [
        PixelFormat::Yuyv,
        PixelFormat::Mjpeg,
        PixelFormat::Rgb24,
        PixelFormat::Bgr24,
        PixelFormat::Grbg,
        PixelFormat::Y10b,
        PixelFormat::Z16,
    ];

    /// The V4L2 fourcc (`include/uapi/linux/videodev2.h`).
    pub const fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Rgb24 => *b"RGB3",
            PixelFormat::Bgr24 => *b"BGR3",
            PixelFormat::Grbg => *b"GRBG",
            PixelFormat::Y10b => *b"Y10B",
            PixelFormat::Z16 => *b"Z16 ",
        }
    }

    /// The format of a fourcc, if we read it.
    pub fn from_fourcc(f: [u8; 4]) -> Option<PixelFormat> {
        PixelFormat::ALL.into_iter().find(|p| p.fourcc() == f)
    }

    /// True for depth formats.
    pub const fn is_depth(self) -> bool {
        matches!(self, PixelFormat::Y10b | PixelFormat::Z16)
    }

    /// Bytes per row of an uncompressed frame (`None` for MJPEG).
    pub const fn min_stride(self, width: u32) -> Option<usize> {
        let w = width as usize;
        match self {
            PixelFormat::Yuyv | PixelFormat::Z16 => Some(w * 2),
            PixelFormat::Rgb24 | PixelFormat::Bgr24 => Some(w * 3),
            PixelFormat::Grbg => Some(w),
            PixelFormat::Y10b => Some(convert::y10b_row_bytes(width)),
            PixelFormat::Mjpeg => None,
        }
    }
}

/// A fourcc as text (non-printable bytes as `.`).
pub fn fourcc_str(f: [u8; 4]) -> String {
    f.iter()
        .map(|&b| {
            if b.is_ascii_graphic() || b == b' ' {
                b as char
            } else {
                '.'
            }
        })
        .collect()
}

/// Default capture device.
pub const DEFAULT_VIDEO_DEVICE: &str = "/dev/video0";
/// Default frame size and rate (the Kinect's and most webcams' VGA mode).
pub const DEFAULT_WIDTH: u32 = 640;
/// See [`DEFAULT_WIDTH`].
pub const DEFAULT_HEIGHT: u32 = 480;
/// See [`DEFAULT_WIDTH`].
pub const DEFAULT_FPS: u32 = 30;
/// Default number of mmap buffers (one in the pipeline, the rest queued).
pub const DEFAULT_BUFFERS: u32 = 4;

/// What the configuration asks of a colour camera.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaptureOptions {
    /// Device node or a `/dev/v4l/by-id/...` link.
    pub device: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// Formats to try, most preferred first.
    pub formats: Vec<PixelFormat>,
    /// mmap buffers to request.
    pub buffers: u32,
}

impl Default for CaptureOptions {
    fn default() -> Self {
        CaptureOptions {
            device: PathBuf::from(DEFAULT_VIDEO_DEVICE),
            width: DEFAULT_WIDTH,
            height: DEFAULT_HEIGHT,
            fps: DEFAULT_FPS,
            // Uncompressed first (no decode cost), then MJPEG, then Bayer.
            formats: vec![
                PixelFormat::Yuyv,
                PixelFormat::Rgb24,
                PixelFormat::Bgr24,
                PixelFormat::Mjpeg,
                PixelFormat::Grbg,
            ],
            buffers: DEFAULT_BUFFERS,
        }
    }
}

fn check_size(
    width: u32,
    height: u32,
    fps: u32,
    buffers: u32,
) -> Result<(), crate::util::param::ParamError> {
    if !(2..=8192).contains(&width) || !(2..=8192).contains(&height) {
        return Err(crate::util::param::ParamError::new(
            "width",
            format!("width/height = {width}x{height}: must be 2..=8192"),
        ));
    }
    if !(1..=240).contains(&fps) {
        return Err(crate::util::param::ParamError::new(
            "fps",
            format!("fps = {fps}: must be 1..=240"),
        ));
    }
    if !(2..=32).contains(&buffers) {
        return Err(crate::util::param::ParamError::new(
            "buffers",
            format!("buffers = {buffers}: must be 2..=32"),
        ));
    }
    Ok(())
}

impl CaptureOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        check_size(self.width, self.height, self.fps, self.buffers)?;
        if self.formats.is_empty() {
            return Err(crate::util::param::ParamError::new(
                "formats",
                "formats: must name at least one format",
            ));
        }
        if let Some(f) = self.formats.iter().find(|f| f.is_depth()) {
            return Err(crate::util::param::ParamError::new(
                "formats",
                format!("formats: {f:?} is a depth format"),
            ));
        }
        Ok(())
    }
}

/// What the configuration asks of a depth camera.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DepthCaptureOptions {
    pub device: PathBuf,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// Formats to try, most preferred first (`Y10B`, `Z16`).
    pub formats: Vec<PixelFormat>,
    pub buffers: u32,
}

impl Default for DepthCaptureOptions {
    fn default() -> Self {
        DepthCaptureOptions {
            device: PathBuf::from(DEFAULT_VIDEO_DEVICE),
            width: DEFAULT_WIDTH,
            height: DEFAULT_HEIGHT,
            fps: DEFAULT_FPS,
            formats: vec![PixelFormat::Y10b, PixelFormat::Z16],
            buffers: DEFAULT_BUFFERS,
        }
    }
}

impl DepthCaptureOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        check_size(self.width, self.height, self.fps, self.buffers)?;
        if self.formats.is_empty() {
            return Err(crate::util::param::ParamError::new(
                "formats",
                "formats: must name at least one format",
            ));
        }
        if let Some(f) = self.formats.iter().find(|f| !f.is_depth()) {
            return Err(crate::util::param::ParamError::new(
                "formats",
                format!("formats: {f:?} is not a depth format"),
            ));
        }
        Ok(())
    }
}

/// The first preferred format the device offers.
pub fn choose_format(offered: &[[u8; 4]], preferred: &[PixelFormat]) -> Option<PixelFormat> {
    preferred
        .iter()
        .copied()
        .find(|p| offered.contains(&p.fourcc()))
}

/// Follows `/dev/v4l/by-id/...` (or any) links to the device node.
pub fn resolve_device(path: &Path) -> std::io::Result<PathBuf> {
    std::fs::canonicalize(path)
}

/// One V4L2 device as the doctor reports it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct VideoDeviceInfo {
    pub path: PathBuf,
    pub driver: String,
    pub card: String,
    pub bus: String,
    /// Offers single-planar video capture with mmap streaming.
    pub can_capture: bool,
    pub formats: Vec<VideoFormatInfo>,
}

/// One format a device offers, with its frame sizes.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct VideoFormatInfo {
    pub fourcc: String,
    pub description: String,
    /// Whether this build can read the format.
    pub supported: bool,
    /// `640x480`, or `min-max/step` ranges for stepwise sizes.
    pub sizes: Vec<String>,
}

/// Turns one raw colour buffer into RGBA8.
#[derive(Debug)]
pub struct ColourConverter {
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: usize,
    scratch: Vec<u8>,
}

/// What a raw buffer failed on.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    #[error(transparent)]
    Convert(#[from] FormatError),
    #[error(transparent)]
    Decode(#[from] DecodeError),
    #[error("{0:?} is not a {1} format")]
    WrongKind(PixelFormat, &'static str),
}

impl ColourConverter {
    /// A converter for frames of this format and size; `stride` is the
    /// driver's `bytesperline` (0: the format's minimum).
    pub fn new(
        format: PixelFormat,
        width: u32,
        height: u32,
        stride: usize,
    ) -> Result<Self, FrameError> {
        if format.is_depth() {
            return Err(FrameError::WrongKind(format, "colour"));
        }
        let min = format.min_stride(width).unwrap_or(0);
        Ok(ColourConverter {
            format,
            width,
            height,
            stride: stride.max(min),
            scratch: Vec::new(),
        })
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// Converts `raw` (the used bytes of one buffer) into `out`.
    pub fn convert(&mut self, raw: &[u8], out: &mut RgbaImage) -> Result<(), FrameError> {
        let (w, h, s) = (self.width, self.height, self.stride);
        let o = &mut out.data;
        match self.format {
            PixelFormat::Yuyv => convert::yuyv_to_rgba(raw, s, w, h, o)?,
            PixelFormat::Rgb24 => convert::rgb24_to_rgba(raw, s, w, h, o)?,
            PixelFormat::Bgr24 => convert::bgr24_to_rgba(raw, s, w, h, o)?,
            PixelFormat::Grbg => convert::bayer_grbg_to_rgba(raw, s, w, h, o)?,
            PixelFormat::Mjpeg => convert::mjpeg_to_rgba(raw, w, h, &mut self.scratch, o)?,
            f @ (PixelFormat::Y10b | PixelFormat::Z16) => {
                return Err(FrameError::WrongKind(f, "colour"));
            }
        }
        Ok(())
    }
}

/// Turns one raw depth buffer into millimetres (0 = no reading).
#[derive(Debug)]
pub struct DepthConverter {
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: usize,
    table: DisparityTable,
}

impl DepthConverter {
    pub fn new(
        format: PixelFormat,
        width: u32,
        height: u32,
        stride: usize,
    ) -> Result<Self, FrameError> {
        if !format.is_depth() {
            return Err(FrameError::WrongKind(format, "depth"));
        }
        let min = format.min_stride(width).unwrap_or(0);
        Ok(DepthConverter {
            format,
            width,
            height,
            stride: stride.max(min),
            table: DisparityTable::new(DisparityBits::Ten),
        })
    }

    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// Converts `raw` into `out` (`width * height` samples).
    pub fn convert(&self, raw: &[u8], out: &mut [u16]) -> Result<(), FrameError> {
        let (w, h, s) = (self.width, self.height, self.stride);
        match self.format {
            PixelFormat::Y10b => convert::y10b_depth_to_mm(raw, s, w, h, &self.table, out)?,
            PixelFormat::Z16 => convert::z16_to_mm(raw, s, w, h, out)?,
            f => return Err(FrameError::WrongKind(f, "depth")),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourccs_round_trip() {
        for f in PixelFormat::ALL {
            assert_eq!(PixelFormat::from_fourcc(f.fourcc()), Some(f));
        }
        assert_eq!(PixelFormat::from_fourcc(*b"NV12"), None);
        assert_eq!(fourcc_str(*b"Z16 "), "Z16 ");
        assert_eq!(fourcc_str([0, b'A', 0xFF, b'B']), ".A.B");
    }

    #[test]
    fn negotiation_follows_preference() {
        let offered = [*b"MJPG", *b"YUYV"];
        let prefs = CaptureOptions::default().formats;
        assert_eq!(choose_format(&offered, &prefs), Some(PixelFormat::Yuyv));
        assert_eq!(
            choose_format(&[*b"GRBG", *b"UYVY"], &prefs),
            Some(PixelFormat::Grbg)
        );
        assert_eq!(choose_format(&[*b"NV12"], &prefs), None);
    }

    #[test]
    fn options_validate_names_fields() {
        assert!(CaptureOptions::default().validate().is_ok());
        assert!(DepthCaptureOptions::default().validate().is_ok());
        let bad = CaptureOptions {
            fps: 0,
            ..CaptureOptions::default()
        };
        assert!(bad.validate().unwrap_err().msg.starts_with("fps"));
        let bad = CaptureOptions {
            formats: vec![PixelFormat::Z16],
            ..CaptureOptions::default()
        };
        assert!(bad.validate().unwrap_err().msg.starts_with("formats"));
        let opts: CaptureOptions =
            toml::from_str("device = \"/dev/video2\"\nformats = [\"MJPEG\", \"GRBG\"]").unwrap();
        assert_eq!(opts.formats, [PixelFormat::Mjpeg, PixelFormat::Grbg]);
        assert!(toml::from_str::<CaptureOptions>("colour = 1").is_err());
    }

    #[test]
    fn converters_check_sizes() {
        let mut c = ColourConverter::new(PixelFormat::Rgb24, 2, 1, 0).unwrap();
        let mut out = RgbaImage::new(2, 1);
        c.convert(&[1, 2, 3, 4, 5, 6], &mut out).unwrap();
        assert_eq!(out.data, [1, 2, 3, 255, 4, 5, 6, 255]);
        assert!(c.convert(&[1, 2, 3], &mut out).is_err());
        assert!(ColourConverter::new(PixelFormat::Z16, 2, 1, 0).is_err());
        let d = DepthConverter::new(PixelFormat::Z16, 2, 1, 0).unwrap();
        let mut mm = [0u16; 2];
        d.convert(&[0xE8, 0x03, 0x10, 0x27], &mut mm).unwrap();
        assert_eq!(mm, [1000, 10000]);
    }
}
