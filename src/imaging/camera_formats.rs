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
//! wrong size is a [`FormatError`]. The compressed path ([`decode_into_rgba`],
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
pub enum FormatError {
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
    Convert(#[from] FormatError),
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

fn check_dst(out: &[u8], width: u32, height: u32) -> Result<usize, FormatError> {
    let needed = width as usize * height as usize * 4;
    if out.len() != needed {
        return Err(FormatError::DestinationSize {
            needed,
            got: out.len(),
        });
    }
    Ok(needed)
}

fn check_src(src: &[u8], stride: usize, row: usize, height: u32) -> Result<(), FormatError> {
    if stride < row {
        return Err(FormatError::StrideTooSmall { stride, row });
    }
    // The last row need not carry the stride's padding.
    let needed = if height == 0 {
        0
    } else {
        stride * (height as usize - 1) + row
    };
    if src.len() < needed {
        return Err(FormatError::SourceTooSmall {
            needed,
            got: src.len(),
        });
    }
    Ok(())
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

/// Decodes one MJPEG frame (a JPEG, possibly without Huffman tables: the
/// decoder fills in the standard ones, as UVC cameras expect) into `out`.
pub fn mjpeg_to_rgba(
    src: &[u8],
    width: u32,
    height: u32,
    scratch: &mut Vec<u8>,
    out: &mut [u8],
) -> Result<(), DecodeError> {
    decode_into_rgba(src, Compressed::Jpeg, width, height, scratch, out)
}

#[inline]
fn clamp_u8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// One BT.601 limited-range YUV sample to RGBA (8.8 fixed point).
#[inline]
fn yuv_to_rgba(y: u8, u: u8, v: u8) -> [u8; 4] {
    let c = 298 * (y as i32 - 16);
    let d = u as i32 - 128;
    let e = v as i32 - 128;
    [
        clamp_u8((c + 409 * e + 128) >> 8),
        clamp_u8((c - 100 * d - 208 * e + 128) >> 8),
        clamp_u8((c + 516 * d + 128) >> 8),
        255,
    ]
}

/// `YUYV` (`Y0 U Y1 V` per two pixels) to RGBA8. `stride` is the source row
/// length in bytes (`bytesperline`, at least `width * 2`); `width` must be even.
pub fn yuyv_to_rgba(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u8],
) -> Result<(), FormatError> {
    if !width.is_multiple_of(2) {
        return Err(FormatError::BadSize {
            format: "YUYV",
            width,
            height,
        });
    }
    check_dst(out, width, height)?;
    let row = width as usize * 2;
    check_src(src, stride, row, height)?;
    for (y, orow) in out.chunks_exact_mut(width as usize * 4).enumerate() {
        let srow = &src[y * stride..y * stride + row];
        for (o, s) in orow.chunks_exact_mut(8).zip(srow.chunks_exact(4)) {
            o[..4].copy_from_slice(&yuv_to_rgba(s[0], s[1], s[3]));
            o[4..].copy_from_slice(&yuv_to_rgba(s[2], s[1], s[3]));
        }
    }
    Ok(())
}

fn packed_to_rgba<const R: usize, const B: usize>(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u8],
) -> Result<(), FormatError> {
    check_dst(out, width, height)?;
    let row = width as usize * 3;
    check_src(src, stride, row, height)?;
    for (y, orow) in out.chunks_exact_mut(width as usize * 4).enumerate() {
        let srow = &src[y * stride..y * stride + row];
        for (o, s) in orow.chunks_exact_mut(4).zip(srow.chunks_exact(3)) {
            o.copy_from_slice(&[s[R], s[1], s[B], 255]);
        }
    }
    Ok(())
}

/// `RGB3` (R, G, B bytes per pixel) to RGBA8.
pub fn rgb24_to_rgba(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u8],
) -> Result<(), FormatError> {
    packed_to_rgba::<0, 2>(src, stride, width, height, out)
}

/// `BGR3` (B, G, R bytes per pixel) to RGBA8.
pub fn bgr24_to_rgba(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u8],
) -> Result<(), FormatError> {
    packed_to_rgba::<2, 0>(src, stride, width, height, out)
}

/// Mirrors an index into `0..n` without repeating the edge sample
/// (-1 -> 1, n -> n - 2), which keeps the Bayer colour parity.
#[inline]
fn mirror(i: isize, n: usize) -> usize {
    if i < 0 {
        (-i) as usize
    } else if i as usize >= n {
        2 * (n - 1) - i as usize
    } else {
        i as usize
    }
}

#[inline]
fn avg2(a: u8, b: u8) -> u8 {
    ((a as u16 + b as u16 + 1) >> 1) as u8
}

#[inline]
fn avg4(a: u8, b: u8, c: u8, d: u8) -> u8 {
    ((a as u16 + b as u16 + c as u16 + d as u16 + 2) >> 2) as u8
}

/// Bilinear demosaic of one pixel of a GRBG mosaic; `at(dx, dy)` reads the
/// raw sample at a neighbour.
#[inline]
fn grbg_pixel(x: usize, y: usize, at: impl Fn(isize, isize) -> u8) -> [u8; 4] {
    let c = at(0, 0);
    let cross = || avg4(at(-1, 0), at(1, 0), at(0, -1), at(0, 1));
    let diag = || avg4(at(-1, -1), at(1, -1), at(-1, 1), at(1, 1));
    let horiz = || avg2(at(-1, 0), at(1, 0));
    let vert = || avg2(at(0, -1), at(0, 1));
    match (y & 1, x & 1) {
        // Even row: G R G R ...
        (0, 0) => [horiz(), c, vert(), 255],
        (0, _) => [c, cross(), diag(), 255],
        // Odd row: B G B G ...
        (_, 0) => [diag(), cross(), c, 255],
        (_, _) => [vert(), c, horiz(), 255],
    }
}

/// 8-bit Bayer `GRBG` (even rows `G R`, odd rows `B G`; the Kinect v1 colour
/// camera) to RGBA8 with bilinear demosaicing: a missing colour is the mean
/// of the nearest 2 or 4 samples of that colour, borders mirrored. Needs at
/// least 2x2 pixels.
pub fn bayer_grbg_to_rgba(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u8],
) -> Result<(), FormatError> {
    if width < 2 || height < 2 {
        return Err(FormatError::BadSize {
            format: "GRBG",
            width,
            height,
        });
    }
    check_dst(out, width, height)?;
    let (w, h) = (width as usize, height as usize);
    check_src(src, stride, w, height)?;
    let edge = |x: usize, y: usize| {
        grbg_pixel(x, y, |dx, dy| {
            src[mirror(y as isize + dy, h) * stride + mirror(x as isize + dx, w)]
        })
    };
    for y in 0..h {
        let orow = &mut out[y * w * 4..(y + 1) * w * 4];
        if y == 0 || y == h - 1 || w < 3 {
            for x in 0..w {
                orow[x * 4..x * 4 + 4].copy_from_slice(&edge(x, y));
            }
            continue;
        }
        let up = &src[(y - 1) * stride..(y - 1) * stride + w];
        let mid = &src[y * stride..y * stride + w];
        let down = &src[(y + 1) * stride..(y + 1) * stride + w];
        orow[..4].copy_from_slice(&edge(0, y));
        orow[(w - 1) * 4..].copy_from_slice(&edge(w - 1, y));
        let rows = [up, mid, down];
        for x in 1..w - 1 {
            let px = grbg_pixel(x, y, |dx, dy| {
                rows[(1 + dy) as usize][(x as isize + dx) as usize]
            });
            orow[x * 4..x * 4 + 4].copy_from_slice(&px);
        }
    }
    Ok(())
}

/// Bytes of one Y10B row of `width` pixels (10 bits each).
pub const fn y10b_row_bytes(width: u32) -> usize {
    width as usize * 10 / 8
}

/// Unpacks `Y10B` (`V4L2_PIX_FMT_Y10BPACK`, MSB-first 10-bit bit stream) into
/// one `u16` per pixel (0..=1023). `width` must be a multiple of 4 so each
/// row is whole 5-byte groups (the Kinect's 640 and 1280 are); `stride` is
/// the row length in bytes (`bytesperline`).
pub fn unpack_y10b(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u16],
) -> Result<(), FormatError> {
    if !width.is_multiple_of(4) {
        return Err(FormatError::BadSize {
            format: "Y10B",
            width,
            height,
        });
    }
    let needed = width as usize * height as usize;
    if out.len() != needed {
        return Err(FormatError::DestinationSize {
            needed,
            got: out.len(),
        });
    }
    let row = y10b_row_bytes(width);
    check_src(src, stride, row, height)?;
    for (y, orow) in out.chunks_exact_mut(width.max(1) as usize).enumerate() {
        let srow = &src[y * stride..y * stride + row];
        for (o, b) in orow.chunks_exact_mut(4).zip(srow.chunks_exact(5)) {
            let b = [
                b[0] as u16,
                b[1] as u16,
                b[2] as u16,
                b[3] as u16,
                b[4] as u16,
            ];
            o[0] = (b[0] << 2) | (b[1] >> 6);
            o[1] = ((b[1] & 0x3F) << 4) | (b[2] >> 4);
            o[2] = ((b[2] & 0x0F) << 6) | (b[3] >> 2);
            o[3] = ((b[3] & 0x03) << 8) | b[4];
        }
    }
    Ok(())
}

/// Packs 10-bit samples into `Y10B` (the inverse of [`unpack_y10b`]; for
/// tests and synthetic depth streams). `out` must hold `len * 10 / 8` bytes.
pub fn pack_y10b(samples: &[u16], out: &mut [u8]) -> Result<(), FormatError> {
    if !samples.len().is_multiple_of(4) {
        return Err(FormatError::BadSize {
            format: "Y10B",
            width: samples.len() as u32,
            height: 1,
        });
    }
    let needed = samples.len() * 10 / 8;
    if out.len() != needed {
        return Err(FormatError::DestinationSize {
            needed,
            got: out.len(),
        });
    }
    for (p, o) in samples.chunks_exact(4).zip(out.chunks_exact_mut(5)) {
        let p = [p[0] & 0x3FF, p[1] & 0x3FF, p[2] & 0x3FF, p[3] & 0x3FF];
        o[0] = (p[0] >> 2) as u8;
        o[1] = (((p[0] & 0x03) << 6) | (p[1] >> 4)) as u8;
        o[2] = (((p[1] & 0x0F) << 4) | (p[2] >> 6)) as u8;
        o[3] = (((p[2] & 0x3F) << 2) | (p[3] >> 8)) as u8;
        o[4] = (p[3] & 0xFF) as u8;
    }
    Ok(())
}

/// Width of the Kinect's raw disparity samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DisparityBits {
    /// `gspca_kinect`'s depth mode (`Y10B`): 1023 means no reading.
    Ten,
    /// libfreenect's default 11-bit mode: 2047 means no reading.
    Eleven,
}

impl DisparityBits {
    /// The sample value that means "no reading".
    pub const fn no_reading(self) -> u16 {
        match self {
            DisparityBits::Ten => 1023,
            DisparityBits::Eleven => 2047,
        }
    }
}

/// Depths beyond this are reported as no reading: the Kinect v1's
/// disparity fit diverges past about 8 m (OpenKinect wiki).
pub const MAX_KINECT_DEPTH_MM: u16 = 10_000;
/// Slope and offset of the OpenKinect disparity fit, 1/m per disparity unit
/// and 1/m (`z = 1 / (d * SLOPE + OFFSET)`).
pub const DISPARITY_FIT_SLOPE: f64 = -0.003_071_101_6;
/// See [`DISPARITY_FIT_SLOPE`].
pub const DISPARITY_FIT_OFFSET: f64 = 3.330_949_516_1;

/// Kinect v1 raw disparity to millimetres (0 = no reading), rounded to the
/// nearest millimetre.
pub fn disparity_to_mm(d: u16, bits: DisparityBits) -> u16 {
    if d >= bits.no_reading() {
        return 0;
    }
    let inv = d as f64 * DISPARITY_FIT_SLOPE + DISPARITY_FIT_OFFSET;
    if inv <= 0.0 {
        return 0;
    }
    let mm = 1000.0 / inv;
    if mm > MAX_KINECT_DEPTH_MM as f64 {
        0
    } else {
        mm.round() as u16
    }
}

/// [`disparity_to_mm`] for every 11-bit value, built once; per frame a
/// table look-up per pixel.
#[derive(Clone)]
pub struct DisparityTable {
    mm: Box<[u16; 2048]>,
}

impl std::fmt::Debug for DisparityTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DisparityTable").finish_non_exhaustive()
    }
}

impl DisparityTable {
    /// The table for samples of `bits` width.
    pub fn new(bits: DisparityBits) -> Self {
        let mut mm = Box::new([0u16; 2048]);
        for (d, v) in mm.iter_mut().enumerate() {
            *v = disparity_to_mm(d as u16, bits);
        }
        DisparityTable { mm }
    }

    /// Millimetres of one sample (values above 2047 are no reading).
    #[inline]
    pub fn mm(&self, d: u16) -> u16 {
        self.mm.get(d as usize).copied().unwrap_or(0)
    }

    /// Converts unpacked disparity samples in place to millimetres.
    pub fn apply(&self, samples: &mut [u16]) {
        for s in samples {
            *s = self.mm(*s);
        }
    }
}

/// A `Y10B` depth frame from `gspca_kinect` straight to millimetres
/// (0 = no reading): [`unpack_y10b`] then the table.
pub fn y10b_depth_to_mm(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    table: &DisparityTable,
    out: &mut [u16],
) -> Result<(), FormatError> {
    unpack_y10b(src, stride, width, height, out)?;
    table.apply(out);
    Ok(())
}

/// `Z16` (16-bit little-endian millimetres, UVC depth cameras) to `u16`
/// millimetres (0 = no reading). `stride` is the row length in bytes.
pub fn z16_to_mm(
    src: &[u8],
    stride: usize,
    width: u32,
    height: u32,
    out: &mut [u16],
) -> Result<(), FormatError> {
    let needed = width as usize * height as usize;
    if out.len() != needed {
        return Err(FormatError::DestinationSize {
            needed,
            got: out.len(),
        });
    }
    let row = width as usize * 2;
    check_src(src, stride, row, height)?;
    for (y, orow) in out.chunks_exact_mut(width.max(1) as usize).enumerate() {
        let srow = &src[y * stride..y * stride + row];
        for (o, b) in orow.iter_mut().zip(srow.chunks_exact(2)) {
            *o = u16::from_le_bytes([b[0], b[1]]);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_hand_computed() {
        // Black, white, grey, then BT.601 red (Y 81, U 90, V 240).
        let src = [16, 128, 235, 128, 126, 128, 126, 128, 81, 90, 81, 240];
        let mut out = [0u8; 6 * 4];
        yuyv_to_rgba(&src, 12, 6, 1, &mut out).unwrap();
        assert_eq!(out[..4], [0, 0, 0, 255]);
        assert_eq!(out[4..8], [255, 255, 255, 255]);
        assert_eq!(out[8..12], [128, 128, 128, 255]);
        assert_eq!(out[12..16], [128, 128, 128, 255]);
        // R = (298*65 + 409*112 + 128) >> 8 = 255, G = (19370 + 3800 - 23296 + 128) >> 8 = 0,
        // B = (19370 - 19608 + 128) >> 8 < 0 -> 0.
        assert_eq!(out[16..20], [255, 0, 0, 255]);
        assert_eq!(
            yuyv_to_rgba(&src, 12, 5, 1, &mut out[..20]),
            Err(FormatError::BadSize {
                format: "YUYV",
                width: 5,
                height: 1
            })
        );
    }

    #[test]
    fn yuyv_honours_stride_and_sizes() {
        // Two rows of 2 pixels, 6-byte stride (2 bytes padding).
        let src = [16, 128, 16, 128, 9, 9, 235, 128, 235, 128];
        let mut out = [0u8; 16];
        yuyv_to_rgba(&src, 6, 2, 2, &mut out).unwrap();
        assert_eq!(out[..8], [0, 0, 0, 255, 0, 0, 0, 255]);
        assert_eq!(out[8..], [255, 255, 255, 255, 255, 255, 255, 255]);
        assert_eq!(
            yuyv_to_rgba(&src[..9], 6, 2, 2, &mut out),
            Err(FormatError::SourceTooSmall { needed: 10, got: 9 })
        );
        assert!(matches!(
            yuyv_to_rgba(&src, 6, 2, 2, &mut out[..15]),
            Err(FormatError::DestinationSize { .. })
        ));
        assert!(matches!(
            yuyv_to_rgba(&src, 3, 2, 2, &mut out),
            Err(FormatError::StrideTooSmall { .. })
        ));
    }

    #[test]
    fn rgb24_and_bgr24() {
        let src = [1, 2, 3, 4, 5, 6];
        let mut out = [0u8; 8];
        rgb24_to_rgba(&src, 6, 2, 1, &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 255, 4, 5, 6, 255]);
        bgr24_to_rgba(&src, 6, 2, 1, &mut out).unwrap();
        assert_eq!(out, [3, 2, 1, 255, 6, 5, 4, 255]);
    }

    /// A GRBG mosaic sampled from a smooth field of known colours.
    fn mosaic(w: usize, h: usize, f: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        let mut m = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                let c = f(x, y);
                m[y * w + x] = match (y % 2, x % 2) {
                    (0, 0) | (1, 1) => c[1],
                    (0, 1) => c[0],
                    _ => c[2],
                };
            }
        }
        m
    }

    #[test]
    fn bayer_flat_colour_is_exact() {
        let (w, h) = (6, 4);
        let m = mosaic(w, h, |_, _| [200, 100, 50]);
        let mut out = vec![0u8; w * h * 4];
        bayer_grbg_to_rgba(&m, w, w as u32, h as u32, &mut out).unwrap();
        for px in out.chunks_exact(4) {
            assert_eq!(px, [200, 100, 50, 255]);
        }
    }

    #[test]
    fn bayer_bilinear_hand_computed() {
        // 4x4 mosaic with distinct samples:
        //   y0: G00=10 R01=20 G02=30 R03=40
        //   y1: B10=50 G11=60 B12=70 G13=80
        //   y2: G20=90 R21=100 G22=110 R23=120
        //   y3: B30=130 G31=140 B32=150 G33=160
        let m: Vec<u8> = (1..=16).map(|v| v * 10).collect();
        let mut out = vec![0u8; 64];
        bayer_grbg_to_rgba(&m, 4, 4, 4, &mut out).unwrap();
        let px = |x: usize, y: usize| &out[(y * 4 + x) * 4..(y * 4 + x) * 4 + 4];
        // G at (1,1) on a B row: B = (50+70)/2, R = (20+100)/2.
        assert_eq!(px(1, 1), [60, 60, 60, 255]);
        // B at (2,1): G = (60+80+30+110)/4 = 70, R = (20+40+100+120)/4 = 70.
        assert_eq!(px(2, 1), [70, 70, 70, 255]);
        // R at (1,2): G = (90+110+60+140)/4 = 100, B = (50+70+130+150)/4 = 100.
        assert_eq!(px(1, 2), [100, 100, 100, 255]);
        // G at (2,2) on an R row: R = (100+120)/2 = 110, B = (70+150)/2 = 110.
        assert_eq!(px(2, 2), [110, 110, 110, 255]);
        // Corner G at (0,0), mirrored: R = (R01+R01)/2 = 20, B = (B10+B10)/2 = 50.
        assert_eq!(px(0, 0), [20, 10, 50, 255]);
        // Corner G at (3,3) on a B row: B = (B32+B32)/2 = 150, R = (R23+R23)/2 = 120.
        assert_eq!(px(3, 3), [120, 160, 150, 255]);
        // Rounding: the mean of 2 rounds half up.
        let m = [10u8, 20, 30, 41, 50, 60, 70, 80];
        let mut out = vec![0u8; 32];
        bayer_grbg_to_rgba(&m, 4, 4, 2, &mut out).unwrap();
        // G at (2,0): R = (20+41)/2 = 30.5 -> 31, B mirrored = B12 = 70.
        assert_eq!(out[8..12], [31, 30, 70, 255]);
        assert!(bayer_grbg_to_rgba(&m, 4, 1, 2, &mut out[..8]).is_err());
    }

    #[test]
    fn y10b_bit_packing_hand_computed() {
        // Pixels 0x3FF, 0x000, 0x2AA, 0x155:
        // bits 1111111111 0000000000 1010101010 0101010101
        // bytes 11111111 11000000 00001010 10101001 01010101
        let src = [0xFF, 0xC0, 0x0A, 0xA9, 0x55];
        let mut out = [0u16; 4];
        unpack_y10b(&src, 5, 4, 1, &mut out).unwrap();
        assert_eq!(out, [0x3FF, 0x000, 0x2AA, 0x155]);
        // Pixel 0 = 1 sits in the two top bits of byte 1.
        unpack_y10b(&[0x00, 0x40, 0, 0, 0], 5, 4, 1, &mut out).unwrap();
        assert_eq!(out, [1, 0, 0, 0]);
        let mut back = [0u8; 5];
        pack_y10b(&[0x3FF, 0x000, 0x2AA, 0x155], &mut back).unwrap();
        assert_eq!(back, src);
        assert!(unpack_y10b(&src, 5, 3, 1, &mut out[..3]).is_err());
    }

    #[test]
    fn y10b_round_trips_a_ramp_with_row_padding() {
        let (w, h) = (8u32, 3u32);
        let samples: Vec<u16> = (0..w * h).map(|i| (i * 37 % 1024) as u16).collect();
        let row = y10b_row_bytes(w);
        let stride = row + 3;
        let mut raw = vec![0xEEu8; stride * h as usize];
        for y in 0..h as usize {
            pack_y10b(
                &samples[y * w as usize..(y + 1) * w as usize],
                &mut raw[y * stride..y * stride + row],
            )
            .unwrap();
        }
        let mut out = vec![0u16; (w * h) as usize];
        unpack_y10b(&raw, stride, w, h, &mut out).unwrap();
        assert_eq!(out, samples);
    }

    #[test]
    fn disparity_to_mm_hand_computed() {
        // 1 / (500 * -0.0030711016 + 3.3309495161) = 1 / 1.7953987161 m = 556.98 mm.
        assert_eq!(disparity_to_mm(500, DisparityBits::Eleven), 557);
        // 1 / (800 * -0.0030711016 + 3.3309495161) = 1 / 0.8740682361 m = 1144.07 mm.
        assert_eq!(disparity_to_mm(800, DisparityBits::Ten), 1144);
        // 1 / (1000 * -0.0030711016 + 3.3309495161) = 1 / 0.2598479161 m = 3848.41 mm.
        assert_eq!(disparity_to_mm(1000, DisparityBits::Eleven), 3848);
        assert_eq!(disparity_to_mm(1023, DisparityBits::Ten), 0);
        assert_eq!(disparity_to_mm(2047, DisparityBits::Eleven), 0);
        // Past the fit's pole (d > 1084) and beyond 10 m: no reading.
        assert_eq!(disparity_to_mm(1090, DisparityBits::Eleven), 0);
        assert_eq!(disparity_to_mm(1080, DisparityBits::Eleven), 0);
        let t = DisparityTable::new(DisparityBits::Ten);
        assert_eq!(t.mm(800), 1144);
        assert_eq!(t.mm(1023), 0);
        assert_eq!(t.mm(4000), 0);
    }

    #[test]
    fn y10b_depth_frame_to_mm() {
        let mut raw = [0u8; 5];
        pack_y10b(&[500, 800, 1000, 1023], &mut raw).unwrap();
        let t = DisparityTable::new(DisparityBits::Ten);
        let mut out = [0u16; 4];
        y10b_depth_to_mm(&raw, 5, 4, 1, &t, &mut out).unwrap();
        assert_eq!(out, [557, 1144, 3848, 0]);
    }

    #[test]
    fn z16_little_endian_with_stride() {
        // 1000 mm = 0x03E8, 65535 mm, 0 = no reading; second row after padding.
        let src = [0xE8, 0x03, 0xFF, 0xFF, 0xAA, 0x00, 0x00, 0x01, 0x02];
        let mut out = [0u16; 4];
        z16_to_mm(&src, 5, 2, 2, &mut out).unwrap();
        assert_eq!(out, [1000, 65535, 0, 0x0201]);
        assert!(z16_to_mm(&src[..8], 5, 2, 2, &mut out).is_err());
    }

    #[test]
    fn mjpeg_decodes_a_jpeg_frame() {
        let img = image::RgbImage::from_pixel(16, 8, image::Rgb([200, 40, 40]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
            .encode_image(&img)
            .unwrap();
        let mut scratch = Vec::new();
        let mut out = vec![0u8; 16 * 8 * 4];
        mjpeg_to_rgba(&jpeg, 16, 8, &mut scratch, &mut out).unwrap();
        let px = &out[(4 * 16 + 8) * 4..(4 * 16 + 8) * 4 + 4];
        assert!((px[0] as i32 - 200).abs() <= 4, "{px:?}");
        assert!((px[1] as i32 - 40).abs() <= 4, "{px:?}");
        assert_eq!(px[3], 255);
        assert!(matches!(
            mjpeg_to_rgba(&jpeg, 8, 8, &mut scratch, &mut out[..256]),
            Err(DecodeError::SizeMismatch { .. })
        ));
        assert!(mjpeg_to_rgba(&jpeg[..20], 16, 8, &mut scratch, &mut out).is_err());
    }
}
