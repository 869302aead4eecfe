//! Camera pixel-format conversions: raw frames as V4L2 drivers deliver them
//! into the pipeline's RGBA8 (alpha 255) or into depth in millimetres.
//!
//! Owns: pure functions over caller-provided buffers, compiled in every
//! build (only the device code needs the `v4l2` feature), so each packing is
//! tested on synthetic frames without a camera.
//!
//! Invariants: the uncompressed kernels ([`yuyv_to_rgba`], [`bayer_grbg_to_rgba`],
//! [`rgb24_to_rgba`], [`bgr24_to_rgba`], [`unpack_y10b`], [`z16_to_mm`],
//! [`disparity_to_mm`]) allocate nothing and never panic: a buffer of the
//! wrong size is a [`ConvertError`]. The compressed path ([`decode_into_rgba`],
//! used for MJPEG and for PNG/JPEG recordings) decodes into a caller-owned
//! scratch buffer that is reused from frame to frame; the decoders of the
//! `image` crate still allocate their own internal state per frame, which is
//! the one documented exception to the per-frame allocation rule.
//!
//! Must never: guess a size from the data length, or read past a row.
//!
//! # Formats and their sources
//!
//! * `YUYV` (`V4L2_PIX_FMT_YUYV`): 4 bytes per 2 pixels, `Y0 U Y1 V`;
//!   converted with BT.601 limited-range coefficients in 8.8 fixed point
//!   (what UVC webcams send).
//! * `GRBG` (`V4L2_PIX_FMT_SGRBG8`): 8-bit Bayer mosaic whose even rows are
//!   `G R G R ...` and odd rows `B G B G ...`; the Kinect v1 colour camera's
//!   format in the kernel's `gspca_kinect` driver
//!   (`drivers/media/usb/gspca/kinect.c`, `video_camera_mode`). Demosaiced
//!   bilinearly, with mirrored borders.
//! * `RGB3` / `BGR3` (`V4L2_PIX_FMT_RGB24` / `BGR24`): 3 bytes per pixel.
//! * `MJPG`: one JPEG per frame, decoded by the `image` crate (zune-jpeg).
//! * `Y10B` (`V4L2_PIX_FMT_Y10BPACK`, fourcc `'Y','1','0','B'`): the depth
//!   stream of `gspca_kinect` when the module is loaded with `depth_mode=1`
//!   (`depth_camera_mode`: 640x480, `bytesperline = 640 * 10 / 8`, the sensor
//!   told to send 10-bit depth with register 0x12 = 0x02 in `sd_start_depth`).
//!   The kernel's format documentation (`pixfmt-y10b.rst`) defines the
//!   packing: a big-endian bit stream, 10 bits a pixel, most significant bit
//!   first, no padding, so 4 pixels take 5 bytes:
//!   byte 0 = `p0[9:2]`, byte 1 = `p0[1:0] p1[9:4]`, byte 2 = `p1[3:0] p2[9:6]`,
//!   byte 3 = `p2[5:0] p3[9:8]`, byte 4 = `p3[7:0]`. (In video mode the same
//!   fourcc at 640x488 and 1280x1024 is the infrared image, not depth.)
//! * Raw disparity to millimetres: the OpenKinect community's fit of the
//!   Kinect v1 11-bit disparity `d`, `z = 1 / (d * -0.0030711016 + 3.3309495161)`
//!   metres (OpenKinect wiki, "Imaging Information"; also used by
//!   libfreenect's examples). The 10-bit mode carries the same disparity
//!   scale clipped to 10 bits: every disparity of a surface nearer than about
//!   5.3 m is below 1023, which is the mode's "no reading" code, as 2047 is in
//!   11-bit mode. Whether the 10-bit values are the 11-bit ones unshifted is
//!   not documented by the driver; the hardware test in
//!   `hardware-notes/kinect-v1.md` checks it against a tape measure.
//! * `Z16` (`V4L2_PIX_FMT_Z16`): 16-bit little-endian depth in millimetres
//!   (UVC depth cameras), 0 = no reading.

/// What is wrong with the buffers handed to a conversion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    /// The source holds fewer bytes than the format needs for this size.
    #[error("source buffer holds {got} bytes, the frame needs {needed}")]
    SourceTooSmall { needed: usize, got: usize },
    /// The destination holds a different number of bytes than the size needs.
    #[error("destination buffer holds {got} bytes, the frame needs {needed}")]
    DestinationSize { needed: usize, got: usize },
    /// The format cannot represent this size (odd width for YUYV, Bayer
    /// smaller than 2x2, a Y10B row that is not a whole number of bytes).
    #[error("{width}x{height} is not a valid size for {format}")]
    BadSize {
        format: &'static str,
        width: u32,
        height: u32,
    },
    /// The row stride is shorter than one row of the format.
    #[error("stride {stride} is shorter than a row of {row} bytes")]
    StrideTooSmall { stride: usize, row: usize },
}

/// Decoding a compressed frame failed.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("decoding a {format} frame failed")]
    Image {
        format: &'static str,
        #[source]
        source: image::ImageError,
    },
    #[error("decoded {format} frame is {got_w}x{got_h}, expected {want_w}x{want_h}")]
    SizeMismatch {
        format: &'static str,
        got_w: u32,
        got_h: u32,
        want_w: u32,
        want_h: u32,
    },
    #[error(transparent)]
    Convert(#[from] ConvertError),
}

/// Compressed container of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compressed {
    Png,
    Jpeg,
}

impl Compressed {
    /// Name for messages.
    pub const fn name(self) -> &'static str {
        match self {
            Compressed::Png => "PNG",
            Compressed::Jpeg => "JPEG",
        }
    }

    /// Picks the container from the first bytes (PNG signature or JPEG SOI).
    pub fn sniff(bytes: &[u8]) -> Option<Compressed> {
        if bytes.starts_with(&[0x89, b'P', b'N', b'G']) {
            Some(Compressed::Png)
        } else if bytes.starts_with(&[0xFF, 0xD8]) {
            Some(Compressed::Jpeg)
        } else {
            None
        }
    }
}

fn check_dst(out: &[u8], width: u32, height: u32) -> Result<usize, ConvertError> {
    let needed = width as usize * height as usize * 4;
    if out.len() != needed {
        return Err(ConvertError::DestinationSize {
            needed,
            got: out.len(),
        });
    }
    Ok(needed)
}

/// Decodes one PNG or JPEG frame of exactly `width` x `height` into `out`
/// (RGBA8, alpha forced to 255: camera frames are opaque). `scratch` holds
/// the decoder's output between calls and only grows.
pub fn decode_into_rgba(
    bytes: &[u8],
    format: Compressed,
    width: u32,
    height: u32,
    scratch: &mut Vec<u8>,
    out: &mut [u8],
) -> Result<(), DecodeError> {
    check_dst(out, width, height)?;
    let cursor = std::io::Cursor::new(bytes);
    let err = |source| DecodeError::Image {
        format: format.name(),
        source,
    };
    match format {
        Compressed::Png => {
            let d = image::codecs::png::PngDecoder::new(cursor).map_err(err)?;
            decode_with(d, format, width, height, scratch, out)
        }
        Compressed::Jpeg => {
            let d = image::codecs::jpeg::JpegDecoder::new(cursor).map_err(err)?;
            decode_with(d, format, width, height, scratch, out)
        }
    }
}

/// Size of a PNG or JPEG frame without decoding its pixels.
pub fn compressed_dimensions(bytes: &[u8], format: Compressed) -> Result<(u32, u32), DecodeError> {
    use image::ImageDecoder;
    let cursor = std::io::Cursor::new(bytes);
    let err = |source| DecodeError::Image {
        format: format.name(),
        source,
    };
    Ok(match format {
        Compressed::Png => image::codecs::png::PngDecoder::new(cursor)
            .map_err(err)?
            .dimensions(),
        Compressed::Jpeg => image::codecs::jpeg::JpegDecoder::new(cursor)
            .map_err(err)?
            .dimensions(),
    })
}

fn decode_with<D: image::ImageDecoder>(
    d: D,
    format: Compressed,
    width: u32,
    height: u32,
    scratch: &mut Vec<u8>,
    out: &mut [u8],
) -> Result<(), DecodeError> {
    use image::ColorType;
    let (w, h) = d.dimensions();
    if (w, h) != (width, height) {
        return Err(DecodeError::SizeMismatch {
            format: format.name(),
            got_w: w,
            got_h: h,
            want_w: width,
            want_h: height,
        });
    }
    let colour = d.color_type();
    let total = usize::try_from(d.total_bytes()).unwrap_or(usize::MAX);
    if scratch.len() < total {
        scratch.resize(total, 0);
    }
    let buf = &mut scratch[..total];
    d.read_image(buf).map_err(|source| DecodeError::Image {
        format: format.name(),
        source,
    })?;
    let px = width as usize * height as usize;
    // 16-bit samples come in native byte order: keep the high byte.
    let hi = |s: &[u8], i: usize| u16::from_ne_bytes([s[2 * i], s[2 * i + 1]]).to_be_bytes()[0];
    let o = out.chunks_exact_mut(4).take(px);
    match colour {
        ColorType::Rgba8 => o.zip(buf.chunks_exact(4)).for_each(|(d, s)| {
            d.copy_from_slice(&[s[0], s[1], s[2], 255]);
        }),
        ColorType::Rgb8 => o.zip(buf.chunks_exact(3)).for_each(|(d, s)| {
            d.copy_from_slice(&[s[0], s[1], s[2], 255]);
        }),
        ColorType::L8 => o.zip(buf.iter()).for_each(|(d, &s)| {
            d.copy_from_slice(&[s, s, s, 255]);
        }),
        ColorType::La8 => o.zip(buf.chunks_exact(2)).for_each(|(d, s)| {
            d.copy_from_slice(&[s[0], s[0], s[0], 255]);
        }),
        ColorType::L16 => o.zip(buf.chunks_exact(2)).for_each(|(d, s)| {
            let v = hi(s, 0);
            d.copy_from_slice(&[v, v, v, 255]);
        }),
        ColorType::La16 => o.zip(buf.chunks_exact(4)).for_each(|(d, s)| {
            let v = hi(s, 0);
            d.copy_from_slice(&[v, v, v, 255]);
        }),
        ColorType::Rgb16 => o.zip(buf.chunks_exact(6)).for_each(|(d, s)| {
            d.copy_from_slice(&[hi(s, 0), hi(s, 1), hi(s, 2), 255]);
        }),
        ColorType::Rgba16 => o.zip(buf.chunks_exact(8)).for_each(|(d, s)| {
            d.copy_from_slice(&[hi(s, 0), hi(s, 1), hi(s, 2), 255]);
        }),
        _ => {
            return Err(DecodeError::Image {
                format: format.name(),
                source: image::ImageError::Unsupported(
                    image::error::UnsupportedError::from_format_and_kind(
                        image::error::ImageFormatHint::Name(format.name().into()),
                        image::error::UnsupportedErrorKind::Color(colour.into()),
                    ),
                ),
            });
        }
    }
    Ok(())
}
