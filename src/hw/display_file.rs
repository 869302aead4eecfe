//! Displays that are not screens: [`FileDisplay`] keeps the frame in a
//! memory-mapped file with the same [`FrameLayout`] a framebuffer would have
//! (tests, and a technician's live screenshot: copy the file, decode it with
//! [`FileFrame`]), [`PngDisplay`] writes every Nth frame into a folder as a
//! numbered PNG (demo and replay), and [`NullDisplay`] discards frames
//! (benchmarks).
//!
//! File format of [`FileDisplay`] (all little-endian, header
//! [`FILE_HEADER_LEN`] bytes, then `stride * height` pixel bytes):
//!
//! | offset | field |
//! |---|---|
//! | 0 | magic `FMFRAME\0` |
//! | 8 | u32 format version (1) |
//! | 12 | u32 header length (128) |
//! | 16 | u32 width, u32 height, u32 stride, u32 bits per pixel |
//! | 32 | u32 offset + u32 length for red, green, blue, transp (8 x u32) |
//! | 64 | u64 frames presented so far (updated after the pixels) |
//! | 72 | reserved, zero |
//!
//! Invariants: after construction `back_buffer` and `present` allocate
//! nothing, except [`PngDisplay::present`] on the frames it writes (PNG
//! encoding and the file name; those frames are I/O-bound anyway). PNGs
//! are published atomically (temp file, fsync, rename), so a reader never
//! sees half a frame. Nothing here ever writes outside the folder or file it
//! was given.

mod sys;

use std::fs::OpenOptions;
use std::io;
use std::path::{Path, PathBuf};

use memmap2::MmapMut;
use serde::Deserialize;

use super::{DeviceError, Display};
use crate::imaging::RgbaImage;
use crate::imaging::pixfmt::{Bitfield, FrameLayout};

/// Magic bytes at the start of a [`FileDisplay`] file.
pub const FILE_MAGIC: [u8; 8] = *b"FMFRAME\0";
/// Format version written by [`FileDisplay`].
pub const FILE_VERSION: u32 = 1;
/// Header length in bytes; the pixels start here.
pub const FILE_HEADER_LEN: usize = 128;
const COUNTER_OFFSET: usize = 64;

fn io_err(path: &Path, call: &'static str, source: io::Error) -> DeviceError {
    DeviceError::Io {
        device: path.display().to_string(),
        call,
        source,
    }
}

/// Checks that a layout is one a frame buffer can have: whole bytes per
/// pixel, channels inside the pixel, stride covering a row.
pub fn check_layout(l: &FrameLayout) -> Result<(), String> {
    if l.width == 0 || l.height == 0 {
        return Err(format!("empty frame {}x{}", l.width, l.height));
    }
    if !matches!(l.bits_per_pixel, 8 | 16 | 24 | 32) {
        return Err(format!("{} bits per pixel", l.bits_per_pixel));
    }
    let row = l.width as usize * (l.bits_per_pixel as usize / 8);
    if l.stride < row {
        return Err(format!(
            "stride {} is shorter than a row of {row} bytes",
            l.stride
        ));
    }
    for (name, b) in [
        ("red", l.red),
        ("green", l.green),
        ("blue", l.blue),
        ("transp", l.transp),
    ] {
        if b.length > 8 || b.offset.saturating_add(b.length) > l.bits_per_pixel {
            return Err(format!(
                "{name} channel (offset {}, length {}) does not fit",
                b.offset, b.length
            ));
        }
    }
    Ok(())
}

/// A frame kept in a memory-mapped file (see the module doc for the format).
///
/// Other processes may read the file at any time (they may see a frame
/// being drawn: compare the counter before and after); they must not
/// truncate it while the display lives.
pub struct FileDisplay {
    path: PathBuf,
    map: MmapMut,
    layout: FrameLayout,
    presented: u64,
}

impl FileDisplay {
    /// Creates (or truncates) `path`, sized for one frame of `layout`.
    pub fn create(path: &Path, layout: FrameLayout) -> Result<FileDisplay, DeviceError> {
        check_layout(&layout).map_err(|reason| DeviceError::Unsupported {
            device: path.display().to_string(),
            reason,
        })?;
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .map_err(|e| io_err(path, "open", e))?;
        let len = FILE_HEADER_LEN + layout.frame_bytes();
        file.set_len(len as u64)
            .map_err(|e| io_err(path, "set_len", e))?;
        let map = sys::map_file(&file, len).map_err(|e| io_err(path, "mmap", e))?;
        let mut d = FileDisplay {
            path: path.to_path_buf(),
            map,
            layout,
            presented: 0,
        };
        d.write_header();
        Ok(d)
    }

    fn write_header(&mut self) {
        let l = self.layout;
        let h = &mut self.map[..FILE_HEADER_LEN];
        h.fill(0);
        h[..8].copy_from_slice(&FILE_MAGIC);
        let words = [
            FILE_VERSION,
            FILE_HEADER_LEN as u32,
            l.width,
            l.height,
            l.stride as u32,
            l.bits_per_pixel,
            l.red.offset,
            l.red.length,
            l.green.offset,
            l.green.length,
            l.blue.offset,
            l.blue.length,
            l.transp.offset,
            l.transp.length,
        ];
        for (i, w) in words.iter().enumerate() {
            h[8 + 4 * i..12 + 4 * i].copy_from_slice(&w.to_le_bytes());
        }
    }

    /// Frames presented so far.
    pub fn presented(&self) -> u64 {
        self.presented
    }

    /// Flushes the mapping to the file (for a screenshot that must survive
    /// a power cut; not needed for other processes reading the file).
    pub fn flush(&self) -> Result<(), DeviceError> {
        self.map.flush().map_err(|e| io_err(&self.path, "msync", e))
    }
}

impl Display for FileDisplay {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn back_buffer(&mut self) -> &mut [u8] {
        &mut self.map[FILE_HEADER_LEN..]
    }

    fn present(&mut self) -> Result<(), DeviceError> {
        self.presented += 1;
        self.map[COUNTER_OFFSET..COUNTER_OFFSET + 8].copy_from_slice(&self.presented.to_le_bytes());
        Ok(())
    }

    fn describe(&self) -> String {
        let l = &self.layout;
        format!(
            "file {} {}x{} {}bpp stride {}",
            self.path.display(),
            l.width,
            l.height,
            l.bits_per_pixel,
            l.stride
        )
    }
}

/// Errors reading a [`FileDisplay`] file back.
#[derive(Debug, thiserror::Error)]
pub enum FileFrameError {
    #[error("{path}: read failed")]
    Read {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{path}: not a fitmirror frame file: {reason}")]
    Format { path: PathBuf, reason: String },
}

/// A frame read back from a [`FileDisplay`] file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileFrame {
    pub layout: FrameLayout,
    /// Frames the display had presented when the file was read.
    pub presented: u64,
    /// `stride * height` bytes in `layout`.
    pub pixels: Vec<u8>,
}

impl FileFrame {
    /// Reads and checks a frame file.
    pub fn read(path: &Path) -> Result<FileFrame, FileFrameError> {
        let bytes = std::fs::read(path).map_err(|source| FileFrameError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes).map_err(|reason| FileFrameError::Format {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses the bytes of a frame file.
    pub fn parse(bytes: &[u8]) -> Result<FileFrame, String> {
        if bytes.len() < FILE_HEADER_LEN {
            return Err(format!("{} bytes, shorter than the header", bytes.len()));
        }
        if bytes[..8] != FILE_MAGIC {
            return Err("bad magic".into());
        }
        let word = |i: usize| u32::from_le_bytes(bytes[8 + 4 * i..12 + 4 * i].try_into().unwrap());
        if word(0) != FILE_VERSION {
            return Err(format!(
                "format version {} (expected {FILE_VERSION})",
                word(0)
            ));
        }
        let header_len = word(1) as usize;
        if header_len != FILE_HEADER_LEN {
            return Err(format!("header length {header_len}"));
        }
        let bf = |i: usize| Bitfield {
            offset: word(i),
            length: word(i + 1),
        };
        let layout = FrameLayout {
            width: word(2),
            height: word(3),
            stride: word(4) as usize,
            bits_per_pixel: word(5),
            red: bf(6),
            green: bf(8),
            blue: bf(10),
            transp: bf(12),
        };
        check_layout(&layout)?;
        let need = FILE_HEADER_LEN + layout.frame_bytes();
        if bytes.len() < need {
            return Err(format!("{} bytes, the layout needs {need}", bytes.len()));
        }
        let presented = u64::from_le_bytes(
            bytes[COUNTER_OFFSET..COUNTER_OFFSET + 8]
                .try_into()
                .unwrap(),
        );
        Ok(FileFrame {
            layout,
            presented,
            pixels: bytes[FILE_HEADER_LEN..need].to_vec(),
        })
    }

    /// The colour of pixel (x, y), decoded through the layout's bitfields
    /// and scaled to 8 bits; alpha 255 when the layout has none. `None`
    /// outside the frame.
    pub fn pixel_rgba(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.layout.width || y >= self.layout.height {
            return None;
        }
        decode_pixel(&self.layout, &self.pixels, x, y)
    }

    /// Writes the frame as a PNG screenshot, atomically.
    pub fn write_png(&self, path: &Path) -> Result<(), DeviceError> {
        let img = self.to_rgba();
        write_png_rgba(path, img.width, img.height, &img.data)
    }

    /// The whole frame as straight RGBA8 (for a PNG screenshot).
    pub fn to_rgba(&self) -> RgbaImage {
        let mut img = RgbaImage::new(self.layout.width, self.layout.height);
        for y in 0..self.layout.height {
            for x in 0..self.layout.width {
                // `parse` checked that the pixels cover the layout.
                img.set_pixel(x, y, self.pixel_rgba(x, y).unwrap_or([0, 0, 0, 255]));
            }
        }
        img
    }
}

/// Decodes pixel (x, y) of `buf` in `layout` to RGBA8; `None` when the
/// pixel lies beyond `buf`.
pub fn decode_pixel(layout: &FrameLayout, buf: &[u8], x: u32, y: u32) -> Option<[u8; 4]> {
    let bytes = (layout.bits_per_pixel as usize / 8).min(4);
    let at = y as usize * layout.stride + x as usize * bytes;
    let px = buf.get(at..at + bytes)?;
    let mut v: u32 = 0;
    for (i, b) in px.iter().enumerate() {
        v |= u32::from(*b) << (8 * i);
    }
    let chan = |b: Bitfield, absent: u8| -> u8 {
        if b.length == 0 {
            return absent;
        }
        // Lengths beyond 16 bits cannot come from a checked layout; clamp
        // so that no shift or product can overflow.
        let max = (1u32 << b.length.min(16)) - 1;
        let c = v.checked_shr(b.offset).unwrap_or(0) & max;
        ((c * 255 + max / 2) / max) as u8
    };
    Some([
        chan(layout.red, 0),
        chan(layout.green, 0),
        chan(layout.blue, 0),
        chan(layout.transp, 255),
    ])
}

/// Options of [`PngDisplay`]. Config section `[display.png]`.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PngOptions {
    /// Write every Nth presented frame (frames 0, N, 2N, ...). Default 1.
    pub every: u32,
    /// File name prefix: `<prefix>-<frame:06>.png`. Default `frame`.
    pub prefix: String,
}

impl Default for PngOptions {
    fn default() -> Self {
        PngOptions {
            every: 1,
            prefix: "frame".into(),
        }
    }
}

impl PngOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if self.every == 0 {
            return Err(crate::util::param::ParamError::new(
                "every",
                "every must be at least 1",
            ));
        }
        if self.prefix.is_empty()
            || self.prefix.starts_with('.')
            || self.prefix.contains(['/', '\\', '\0'])
        {
            return Err(crate::util::param::ParamError::new(
                "prefix",
                "prefix must be a plain, non-empty file name part",
            ));
        }
        Ok(())
    }
}

/// Writes every Nth frame into a folder as `<prefix>-<frame:06>.png`.
///
/// The buffer is RGBA8 in byte order ([`FrameLayout::rgba8888`]); the PNG is
/// written as opaque RGB, because that is what a screen would show.
pub struct PngDisplay {
    dir: PathBuf,
    opts: PngOptions,
    layout: FrameLayout,
    buf: Vec<u8>,
    rgb: Vec<u8>,
    encoded: Vec<u8>,
    presented: u64,
    written: u64,
}

impl PngDisplay {
    /// Creates `dir` if needed; frames are `width` x `height`.
    pub fn new(
        dir: &Path,
        width: u32,
        height: u32,
        opts: &PngOptions,
    ) -> Result<PngDisplay, DeviceError> {
        let unsupported = |reason: String| DeviceError::Unsupported {
            device: dir.display().to_string(),
            reason,
        };
        opts.validate().map_err(|e| DeviceError::Refused {
            device: dir.display().to_string(),
            source: Box::new(e),
        })?;
        let layout = FrameLayout::rgba8888(width, height);
        check_layout(&layout).map_err(unsupported)?;
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, "create_dir_all", e))?;
        let px = width as usize * height as usize;
        Ok(PngDisplay {
            dir: dir.to_path_buf(),
            opts: opts.clone(),
            layout,
            buf: vec![0; px * 4],
            rgb: vec![0; px * 3],
            encoded: Vec::with_capacity(px * 3 / 2),
            presented: 0,
            written: 0,
        })
    }

    /// The file name frame `index` is written under.
    pub fn file_name(&self, index: u64) -> String {
        format!("{}-{index:06}.png", self.opts.prefix)
    }

    /// Frames presented so far.
    pub fn presented(&self) -> u64 {
        self.presented
    }

    /// PNG files written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Writes the current back buffer to `path` as a PNG, atomically (a
    /// snapshot: not counted as a presented frame).
    pub fn save_png(&mut self, path: &Path) -> Result<(), DeviceError> {
        let (w, h) = (self.layout.width, self.layout.height);
        encode_opaque_png(&self.buf, w, h, &mut self.rgb, &mut self.encoded)
            .map_err(|e| io_err(path, "png encode", io::Error::other(e)))?;
        crate::skeleton::track::write_atomic(path, &self.encoded)
            .map_err(|e| io_err(path, "write", e))
    }
}

/// Encodes tightly packed RGBA8 (`w * h * 4` bytes) as an opaque RGB PNG
/// into `out`, through the scratch `rgb` (both resized as needed).
fn encode_opaque_png(
    rgba: &[u8],
    w: u32,
    h: u32,
    rgb: &mut Vec<u8>,
    out: &mut Vec<u8>,
) -> Result<(), image::ImageError> {
    let px = w as usize * h as usize;
    rgb.resize(px * 3, 0);
    for (d, s) in rgb.chunks_exact_mut(3).zip(rgba.chunks_exact(4)) {
        d.copy_from_slice(&s[..3]);
    }
    out.clear();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut *out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    image::ImageEncoder::write_image(enc, rgb, w, h, image::ExtendedColorType::Rgb8)
}

/// Writes tightly packed RGBA8 pixels as an opaque PNG, atomically (a
/// snapshot of a composed frame; allocates its scratch).
pub fn write_png_rgba(
    path: &Path,
    width: u32,
    height: u32,
    rgba: &[u8],
) -> Result<(), DeviceError> {
    let need = width as usize * height as usize * 4;
    if width == 0 || height == 0 || rgba.len() != need {
        return Err(DeviceError::Unsupported {
            device: path.display().to_string(),
            reason: format!(
                "{} bytes of RGBA for a {width}x{height} image (need {need})",
                rgba.len()
            ),
        });
    }
    let (mut rgb, mut out) = (Vec::new(), Vec::new());
    encode_opaque_png(rgba, width, height, &mut rgb, &mut out)
        .map_err(|e| io_err(path, "png encode", io::Error::other(e)))?;
    crate::skeleton::track::write_atomic(path, &out).map_err(|e| io_err(path, "write", e))
}

impl Display for PngDisplay {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn back_buffer(&mut self) -> &mut [u8] {
        &mut self.buf
    }

    fn present(&mut self) -> Result<(), DeviceError> {
        let index = self.presented;
        self.presented += 1;
        if !index.is_multiple_of(u64::from(self.opts.every)) {
            return Ok(());
        }
        let path = self.dir.join(self.file_name(index));
        self.save_png(&path)?;
        self.written += 1;
        Ok(())
    }

    fn describe(&self) -> String {
        format!(
            "png {} every {} frame(s) {}x{}",
            self.dir.display(),
            self.opts.every,
            self.layout.width,
            self.layout.height
        )
    }
}

/// Discards every frame (benchmarks); counts them.
pub struct NullDisplay {
    layout: FrameLayout,
    buf: Vec<u8>,
    presented: u64,
}

impl NullDisplay {
    /// A display of `layout`.
    pub fn new(layout: FrameLayout) -> NullDisplay {
        NullDisplay {
            buf: vec![0; layout.frame_bytes()],
            layout,
            presented: 0,
        }
    }

    /// Frames presented so far.
    pub fn presented(&self) -> u64 {
        self.presented
    }
}

impl Display for NullDisplay {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn back_buffer(&mut self) -> &mut [u8] {
        &mut self.buf
    }

    fn present(&mut self) -> Result<(), DeviceError> {
        self.presented += 1;
        Ok(())
    }

    fn describe(&self) -> String {
        format!("null {}x{}", self.layout.width, self.layout.height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decode_xrgb_and_rgb565() {
        let l = FrameLayout::xrgb8888(2, 1);
        let buf = [0x30, 0x20, 0x10, 0x00, 0xff, 0x00, 0x00, 0x00];
        assert_eq!(decode_pixel(&l, &buf, 0, 0), Some([0x10, 0x20, 0x30, 255]));
        assert_eq!(decode_pixel(&l, &buf, 1, 0), Some([0, 0, 255, 255]));
        assert_eq!(decode_pixel(&l, &buf, 2, 0), None);
        let l = FrameLayout::rgb565(1, 1);
        // pure red in RGB565 = 0xF800
        assert_eq!(
            decode_pixel(&l, &[0x00, 0xf8], 0, 0),
            Some([255, 0, 0, 255])
        );
    }

    #[test]
    fn parse_rejects_garbage() {
        assert!(FileFrame::parse(b"short").is_err());
        assert!(FileFrame::parse(&[0u8; 200]).unwrap_err().contains("magic"));
    }

    #[test]
    fn png_options_validate() {
        assert!(PngOptions::default().validate().is_ok());
        let o = PngOptions {
            every: 0,
            ..Default::default()
        };
        assert!(o.validate().unwrap_err().msg.contains("every"));
        let o = PngOptions {
            prefix: "../x".into(),
            ..Default::default()
        };
        assert!(o.validate().unwrap_err().msg.contains("prefix"));
    }
}
