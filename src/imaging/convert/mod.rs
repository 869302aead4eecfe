//! Conversion of the composited RGBA frame into the display's framebuffer
//! layout: any [`FrameLayout`] (byte-aligned 32-bit orders such as XRGB8888,
//! ARGB8888 and the vfb's R,G,B,A; RGB565 with optional 4x4 ordered dither;
//! BGR24; any other bitfields at 8/16/24/32 bpp), any stride, rotation by
//! 0/90/180/270 degrees, horizontal mirroring and scaling from camera size
//! to screen size (cover, contain or stretch; nearest neighbour).
//!
//! Where the mirror flip happens: everything upstream (camera frame,
//! skeleton projection, placement, warp, composite) works in the camera's
//! own unmirrored view; the one horizontal flip is applied here, in camera
//! space before rotation, so that a shopper raising their right hand sees
//! the hand on the right of the screen whichever way the screen is mounted.
//! Text drawn on the RGBA frame before conversion must therefore be drawn
//! pre-mirrored (`super::text` does this when told the converter mirrors).
//!
//! Rotation `r` shows the camera image turned clockwise by `r` degrees (a
//! portrait screen mounted a quarter turn counter-clockwise uses 90).
//!
//! [`Converter::convert_over`] fuses the premultiplied "over" of the
//! garment layer (`super::blend`) with the conversion: one pass reads the
//! camera frame and the layer and writes the framebuffer, so the composited
//! frame is never stored (the same bytes as `blend::over` on a copy of the
//! frame, then `convert`). [`Converter::convert_layers`] does the same for
//! a second layer over the first: the kiosk's text, drawn pre-mirrored onto
//! a transparent layer (`super::text` says when that equals drawing on the
//! composited frame).
//!
//! Speed of the fused 0/180-degree 32-bit path (the kiosk's steady state):
//! rows are cut at the layers' boxes, so pixels outside every box take the
//! plain shuffle; inside, a block of 4 (SSE4.1) or 8 (AVX2) layer pixels
//! that is all transparent reads the camera only, one that is all opaque
//! never reads the camera, and only the garment's edges run the blend
//! arithmetic.
//!
//! Every other output (scaled, rotated, or packed through tables such as
//! RGB565 and BGR24) takes the line paths: at 0/180 degrees a destination
//! row is built from chunks of 64 camera pixels, composited with the
//! level's "over" and converted with its shuffle on a stack buffer, then
//! copied word by word to the columns that show them (a row that shows the
//! same camera row as the one above it, without dither, is a copy of that
//! row); at 90/270 degrees destination rows go in bands of 16 whose camera
//! columns share one 64-pixel chunk, so each camera row is read one cache
//! line at a time instead of one pixel per line, and the band is written
//! 16 columns at a time. Table rows that no layer covers read the camera
//! directly. Unscaled 0/180-degree rows of 16-bit layouts (RGB565 and kin,
//! dithered or not) are packed in SIMD `f32` lanes with the tables' exact
//! values (`Pack16`), those of byte-aligned 24-bit layouts (BGR24) with a
//! byte shuffle. [`Converter::convert_layers_reference`] is the per-pixel
//! reference of these paths.
//!
//! Invariant: [`Converter::new`] precomputes the per-row and per-column
//! source offset tables, the per-channel lookup tables and the shuffle
//! masks; [`Converter::convert`] and [`Converter::convert_over`] allocate
//! nothing (the line paths' buffers are on the stack). Every path is
//! bit-identical to the scalar reference.

#[cfg(target_arch = "x86_64")]
pub mod avx2;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
pub mod sse41;

use serde::Deserialize;

use super::RgbaView;
use super::pixfmt::{Bitfield, FrameLayout};
use super::simd::SimdLevel;

/// How camera size maps to screen size.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fit {
    /// Fill the screen, cropping the camera image (keeps aspect ratio).
    #[default]
    Cover,
    /// Show the whole camera image, bars of `background` (keeps aspect).
    Contain,
    /// Fill the screen exactly, distorting the aspect ratio.
    Stretch,
}

/// Conversion settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConvertParams {
    /// Clockwise rotation of the image on screen, degrees: 0, 90, 180, 270.
    pub rotation_deg: u16,
    /// Flip horizontally (a mirror). Default true.
    pub mirror: bool,
    /// Camera-to-screen scaling. Default cover.
    pub fit: Fit,
    /// Ordered (4x4 Bayer) dither for channels under 8 bits. Default true.
    pub dither: bool,
    /// RGB of the bars in contain mode. Default black.
    pub background: [u8; 3],
}

impl Default for ConvertParams {
    fn default() -> Self {
        ConvertParams {
            rotation_deg: 0,
            mirror: true,
            fit: Fit::Cover,
            dither: true,
            background: [0, 0, 0],
        }
    }
}

impl ConvertParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if ![0, 90, 180, 270].contains(&self.rotation_deg) {
            return Err(format!(
                "display.rotation_deg = {}: must be 0, 90, 180 or 270",
                self.rotation_deg
            ));
        }
        Ok(())
    }
}

/// Why a conversion cannot be set up or run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ConvertError {
    #[error("unsupported framebuffer depth {bits_per_pixel} bpp (need 8, 16, 24 or 32)")]
    Depth { bits_per_pixel: u32 },
    #[error(
        "framebuffer {channel} bitfield offset {offset} length {length} exceeds {bits_per_pixel} bpp"
    )]
    Bitfield {
        channel: &'static str,
        offset: u32,
        length: u32,
        bits_per_pixel: u32,
    },
    #[error("framebuffer stride {stride} is smaller than a row ({row} bytes)")]
    Stride { stride: usize, row: usize },
    #[error("rotation {0} degrees: must be 0, 90, 180 or 270")]
    Rotation(u16),
    #[error("empty size: source {src_w}x{src_h}, screen {dst_w}x{dst_h}")]
    Empty {
        src_w: u32,
        src_h: u32,
        dst_w: u32,
        dst_h: u32,
    },
    #[error(
        "source frame is {got_w}x{got_h} (stride {got_stride}), converter built for {want_w}x{want_h}"
    )]
    Source {
        got_w: u32,
        got_h: u32,
        got_stride: usize,
        want_w: u32,
        want_h: u32,
    },
    #[error("destination buffer has {got} bytes, the layout needs {need}")]
    Destination { got: usize, need: usize },
    #[error("{count} layers given; a fused conversion composites at most {max}")]
    Layers { count: usize, max: usize },
    #[error(
        "garment layer is {got_w}x{got_h} (stride {got_stride}), the camera frame {want_w}x{want_h}"
    )]
    Layer {
        got_w: u32,
        got_h: u32,
        got_stride: usize,
        want_w: u32,
        want_h: u32,
    },
}

/// A premultiplied RGBA layer for [`Converter::convert_layers`]: the camera
/// frame's size and stride, in camera coordinates, transparent outside
/// `bbox = [x0, y0, x1, y1)` (the box, not the content, limits the "over").
#[derive(Clone, Copy, Debug)]
pub struct Layer<'a> {
    pub image: RgbaView<'a>,
    pub bbox: [u32; 4],
}

/// Layers one fused conversion composites: the garment and the text.
pub const MAX_LAYERS: usize = 2;

/// Camera pixels composited and converted at once on the line and band
/// paths (a stack buffer of 256 bytes each).
const LINE_CHUNK: usize = 64;

/// Destination rows written per band at 90/270 degrees: a full-size band
/// reads one 64-byte line of each camera row it crosses.
const BAND_ROWS: usize = 16;

/// Destination columns a band gathers before writing them out, one
/// contiguous stretch per band row.
const TILE_COLS: usize = 16;

/// Which implementation `run` takes for rotated, scaled and table-packed
/// rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Path {
    /// Chunks of camera lines composited and converted at the converter's
    /// level (`line_row`, `quarter_bands`).
    Fast,
    /// One pixel at a time through the offset tables.
    Reference,
}

/// The low `B` bytes of `v` at `d[o..o + B]`, little-endian.
#[inline(always)]
fn put<const B: usize>(d: &mut [u8], o: usize, v: u32) {
    let b = v.to_le_bytes();
    d[o..o + B].copy_from_slice(&b[..B]);
}

/// The per-channel tables of one destination row (its dither phase row
/// chosen), for the line and band paths.
#[derive(Clone, Copy)]
struct Tables<'a> {
    r: &'a [u32],
    g: &'a [u32],
    b: &'a [u32],
    /// Dithering: phase-row offset and the first column's phase.
    dither: bool,
    dx0: usize,
    fixed: u32,
}

impl<'a> Tables<'a> {
    fn new(c: &'a Converter, dy: usize) -> Tables<'a> {
        let n = c.phases * 256;
        let (r, rest) = c.lut.split_at(n);
        let (g, b) = rest.split_at(n);
        let dither = c.phases == 16;
        let row = if dither { (dy & 3) * 4 * 256 } else { 0 };
        // Each channel keeps the four phases of its row (4 x 256 entries).
        let len = if dither { 4 * 256 } else { 256 };
        Tables {
            r: &r[row..row + len],
            g: &g[row..row + len],
            b: &b[row..row + len],
            dither,
            dx0: c.dx0 as usize,
            fixed: c.fixed,
        }
    }

    /// RGBA word `v` at inner column `j` through the tables.
    #[inline(always)]
    fn pack(&self, v: u32, j: usize) -> u32 {
        let ph = if self.dither {
            ((self.dx0 + j) & 3) * 256
        } else {
            0
        };
        let c = v.to_le_bytes();
        self.r[ph + c[0] as usize]
            | self.g[ph + c[1] as usize]
            | self.b[ph + c[2] as usize]
            | self.fixed
    }
}

/// How pixels are packed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Packing {
    /// 32 bpp, 8-bit channels at byte offsets: a byte shuffle. `map[j]` is
    /// the source byte for destination byte `j` (0..=2 for R, G, B) or
    /// `FILL_*`.
    Bytes32 { map: [u8; 4] },
    /// Anything else: per-channel lookup tables.
    Lut,
}

/// `Bytes32` destination byte that is 0xFF (the transparency channel: the
/// screen is opaque).
const FILL_OPAQUE: u8 = 0xFE;
/// `Bytes32` destination byte that is 0 (padding, the X of XRGB).
const FILL_ZERO: u8 = 0xFF;

/// A converter for one source size and one framebuffer layout.
#[derive(Clone, Debug)]
pub struct Converter {
    layout: FrameLayout,
    params: ConvertParams,
    level: SimdLevel,
    src_w: u32,
    src_h: u32,
    bytes_pp: usize,
    packing: Packing,
    /// Source byte offset contributed by the destination row / column (only
    /// inside the image area `[dx0, dx1) x [dy0, dy1)`).
    row_off: Vec<u32>,
    col_off: Vec<u32>,
    dx0: u32,
    dx1: u32,
    dy0: u32,
    dy1: u32,
    /// `Some(reverse)` when every row is a straight (or reversed) unscaled
    /// copy of one source row.
    straight: Option<bool>,
    /// The camera line each destination row shows (a camera row at 0/180
    /// degrees, a camera column at 90/270) and, per destination column,
    /// the pixel along that line (a camera column, resp. row).
    row_line: Vec<u32>,
    col_line: Vec<u32>,
    /// True when `col_line` decreases along the row (0/180 degrees).
    descending: bool,
    /// Per channel (R, G, B) 16 dither phases x 256 entries, already shifted
    /// into place; phase 0 only when not dithering.
    lut: Vec<u32>,
    phases: usize,
    /// Constant bits (transparency = opaque).
    fixed: u32,
    /// Packed background value.
    background: u32,
    /// `shuffle_mask(map, reverse)` for `reverse` false and true (zeros
    /// unless the packing is `Bytes32`).
    masks: [([i8; 16], [u8; 16]); 2],
    /// The arithmetic form of the tables for 16-bit layouts (RGB565 and
    /// kin), which the SIMD levels pack with.
    pack16: Option<Pack16>,
    /// For 24-bit layouts of three byte-aligned 8-bit channels (BGR24,
    /// RGB24): the source byte of each destination byte, a byte shuffle the
    /// SIMD levels run (the tables give the same bytes).
    bytes24: Option<[u8; 3]>,
    visible: [u32; 4],
}

/// 4x4 Bayer matrix, values 0..16.
const BAYER4: [[u32; 4]; 4] = [[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]];

fn quantize(c: u32, len: u32, phase: Option<u32>) -> u32 {
    let max = (1u32 << len) - 1;
    match phase {
        // floor(c * max / 255 + (2b + 1) / 32), b the Bayer value.
        Some(b) if len < 8 => ((c * max * 32 + (2 * b + 1) * 255) / (255 * 32)).min(max),
        _ => (c * max + 127) / 255,
    }
}

impl Converter {
    /// Builds a converter from `src_w x src_h` packed RGBA frames into
    /// `layout`, at `level` (lowered to what the CPU has).
    pub fn new(
        src_w: u32,
        src_h: u32,
        layout: &FrameLayout,
        params: &ConvertParams,
        level: SimdLevel,
    ) -> Result<Converter, ConvertError> {
        let bpp = layout.bits_per_pixel;
        if ![8, 16, 24, 32].contains(&bpp) {
            return Err(ConvertError::Depth {
                bits_per_pixel: bpp,
            });
        }
        let fields = [
            ("red", layout.red),
            ("green", layout.green),
            ("blue", layout.blue),
            ("transp", layout.transp),
        ];
        for (name, f) in fields {
            if f.length > 16 || (f.length > 0 && f.offset + f.length > bpp) {
                return Err(ConvertError::Bitfield {
                    channel: name,
                    offset: f.offset,
                    length: f.length,
                    bits_per_pixel: bpp,
                });
            }
        }
        let bytes_pp = bpp as usize / 8;
        let row = layout.width as usize * bytes_pp;
        if layout.stride < row {
            return Err(ConvertError::Stride {
                stride: layout.stride,
                row,
            });
        }
        let rot = params.rotation_deg;
        if ![0, 90, 180, 270].contains(&rot) {
            return Err(ConvertError::Rotation(rot));
        }
        if src_w == 0 || src_h == 0 || layout.width == 0 || layout.height == 0 {
            return Err(ConvertError::Empty {
                src_w,
                src_h,
                dst_w: layout.width,
                dst_h: layout.height,
            });
        }
        let (dw, dh) = (layout.width, layout.height);
        // Size of the rotated source.
        let (rw, rh) = if rot.is_multiple_of(180) {
            (src_w, src_h)
        } else {
            (src_h, src_w)
        };
        let (sx, sy) = {
            let (ax, ay) = (dw as f64 / rw as f64, dh as f64 / rh as f64);
            match params.fit {
                Fit::Cover => (ax.max(ay), ax.max(ay)),
                Fit::Contain => (ax.min(ay), ax.min(ay)),
                Fit::Stretch => (ax, ay),
            }
        };
        let off_x = (dw as f64 - rw as f64 * sx) / 2.0;
        let off_y = (dh as f64 - rh as f64 * sy) / 2.0;
        // Destination column/row -> rotated-source column/row (nearest).
        let map = |d: u32, off: f64, s: f64, n: u32| -> Option<u32> {
            let r = ((d as f64 + 0.5 - off) / s).floor();
            (r >= 0.0 && r < n as f64).then_some(r as u32)
        };
        let stride = src_w as usize * 4;
        // Rotated (rx, ry) -> camera pixel (x, y), mirror applied last
        // (the flip is in camera space, before rotation).
        let cam_x = |x: u32| if params.mirror { src_w - 1 - x } else { x };
        let mut col_off = vec![0u32; dw as usize];
        let mut row_off = vec![0u32; dh as usize];
        let (mut dx0, mut dx1, mut dy0, mut dy1) = (dw, 0, dh, 0);
        // Camera pixels reached, per axis: [min, max + 1).
        let (mut xr, mut yr) = ([u32::MAX, 0u32], [u32::MAX, 0u32]);
        let note = |r: &mut [u32; 2], v: u32| {
            r[0] = r[0].min(v);
            r[1] = r[1].max(v + 1);
        };
        for dx in 0..dw {
            if let Some(rx) = map(dx, off_x, sx, rw) {
                dx0 = dx0.min(dx);
                dx1 = dx1.max(dx + 1);
                let (off, axis_x, v) = match rot {
                    0 => (cam_x(rx) * 4, true, cam_x(rx)),
                    90 => ((src_h - 1 - rx) * stride as u32, false, src_h - 1 - rx),
                    180 => (cam_x(src_w - 1 - rx) * 4, true, cam_x(src_w - 1 - rx)),
                    _ => (rx * stride as u32, false, rx),
                };
                col_off[dx as usize] = off;
                note(if axis_x { &mut xr } else { &mut yr }, v);
            }
        }
        for dy in 0..dh {
            if let Some(ry) = map(dy, off_y, sy, rh) {
                dy0 = dy0.min(dy);
                dy1 = dy1.max(dy + 1);
                let (off, axis_x, v) = match rot {
                    0 => (ry * stride as u32, false, ry),
                    90 => (cam_x(ry) * 4, true, cam_x(ry)),
                    180 => ((src_h - 1 - ry) * stride as u32, false, src_h - 1 - ry),
                    _ => (cam_x(src_w - 1 - ry) * 4, true, cam_x(src_w - 1 - ry)),
                };
                row_off[dy as usize] = off;
                note(if axis_x { &mut xr } else { &mut yr }, v);
            }
        }
        let visible = [xr[0], yr[0], xr[1], yr[1]];
        let straight = if rot.is_multiple_of(180) && dx1 > dx0 {
            let n = (dx1 - dx0) as usize;
            let c = &col_off[dx0 as usize..dx1 as usize];
            let fwd = c.windows(2).all(|w| w[1] == w[0] + 4);
            let rev = c.windows(2).all(|w| w[0] == w[1] + 4);
            if n == 1 || fwd {
                Some(false)
            } else if rev {
                Some(true)
            } else {
                None
            }
        } else {
            None
        };
        let quarter = !rot.is_multiple_of(180);
        let row_line: Vec<u32> = row_off
            .iter()
            .map(|&o| if quarter { o / 4 } else { o / stride as u32 })
            .collect();
        let col_line: Vec<u32> = col_off
            .iter()
            .map(|&o| if quarter { o / stride as u32 } else { o / 4 })
            .collect();
        let descending =
            dx1 > dx0 + 1 && col_line[dx0 as usize] > col_line[dx1 as usize - 1] && !quarter;
        let packing = bytes32_map(layout).map_or(Packing::Lut, |map| Packing::Bytes32 { map });
        let phases = if params.dither
            && [layout.red, layout.green, layout.blue]
                .iter()
                .any(|f| f.length > 0 && f.length < 8)
        {
            16
        } else {
            1
        };
        let mut lut = vec![0u32; 3 * phases * 256];
        for (ch, f) in [layout.red, layout.green, layout.blue].iter().enumerate() {
            for ph in 0..phases {
                let b = (phases == 16).then(|| BAYER4[ph / 4][ph % 4]);
                for c in 0..256u32 {
                    let v = if f.length == 0 {
                        0
                    } else {
                        quantize(c, f.length, b) << f.offset
                    };
                    lut[(ch * phases + ph) * 256 + c as usize] = v;
                }
            }
        }
        let fixed = field_max(layout.transp);
        let bg = params.background;
        let background = [layout.red, layout.green, layout.blue]
            .iter()
            .zip(bg)
            .map(|(f, c)| {
                if f.length == 0 {
                    0
                } else {
                    quantize(c as u32, f.length, None) << f.offset
                }
            })
            .fold(fixed, |a, b| a | b);
        let pack16 = (bpp == 16 && packing == Packing::Lut)
            .then(|| Pack16::new(layout, phases == 16))
            .flatten();
        let bytes24 = bytes24_map(layout);
        let masks = match packing {
            Packing::Bytes32 { map } => [shuffle_mask(map, false), shuffle_mask(map, true)],
            Packing::Lut => [([0; 16], [0; 16]); 2],
        };
        Ok(Converter {
            masks,
            pack16,
            bytes24,
            layout: *layout,
            params: *params,
            level: level.min(SimdLevel::detect()),
            src_w,
            src_h,
            bytes_pp,
            packing,
            row_off,
            col_off,
            dx0,
            dx1,
            dy0,
            dy1,
            straight,
            row_line,
            col_line,
            descending,
            lut,
            phases,
            fixed,
            background,
            visible: if visible[0] == u32::MAX || visible[1] == u32::MAX {
                [0, 0, 0, 0]
            } else {
                visible
            },
        })
    }

    /// The layout this converter writes.
    pub fn layout(&self) -> &FrameLayout {
        &self.layout
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &ConvertParams {
        &self.params
    }

    /// The SIMD level it runs at.
    pub fn level(&self) -> SimdLevel {
        self.level
    }

    /// The part of the camera frame that reaches the screen,
    /// `[x0, y0, x1, y1)` in camera pixels (cover mode crops the rest):
    /// lay out text inside it.
    pub fn visible_rect(&self) -> [u32; 4] {
        self.visible
    }

    /// True when the screen shows the camera image mirrored.
    pub fn is_mirrored(&self) -> bool {
        self.params.mirror
    }

    /// Converts one packed RGBA frame of the size given to `new` into `dst`
    /// (at least `layout.frame_bytes()` bytes). Allocates nothing.
    pub fn convert(&self, src: &RgbaView<'_>, dst: &mut [u8]) -> Result<(), ConvertError> {
        self.run(src, &Over::default(), dst, Path::Fast)
    }

    /// Composites `layer` (premultiplied, the camera frame's size and
    /// layout) over `cam` inside `bbox` and converts the result into `dst`
    /// in one pass, without writing the composited frame anywhere: the same
    /// bytes as `blend::over` on a copy of `cam` followed by
    /// [`Converter::convert`]. Allocates nothing.
    pub fn convert_over(
        &self,
        cam: &RgbaView<'_>,
        layer: &RgbaView<'_>,
        bbox: [u32; 4],
        dst: &mut [u8],
    ) -> Result<(), ConvertError> {
        self.convert_layers(
            cam,
            &[Layer {
                image: *layer,
                bbox,
            }],
            dst,
        )
    }

    /// Composites up to [`MAX_LAYERS`] premultiplied layers over `cam`, in
    /// order (the first over the camera, the next over that), and converts
    /// the result into `dst` in one pass: the same bytes as `blend::over`
    /// of each layer in turn on a copy of `cam`, then
    /// [`Converter::convert`]. Allocates nothing.
    pub fn convert_layers(
        &self,
        cam: &RgbaView<'_>,
        layers: &[Layer<'_>],
        dst: &mut [u8],
    ) -> Result<(), ConvertError> {
        self.layers_with(cam, layers, dst, Path::Fast)
    }

    /// [`Converter::convert_layers`] one pixel at a time through the
    /// offset tables (unscaled 0/180-degree 32-bit rows excepted, which
    /// have their own references): the reference the line and band paths
    /// are tested against, and the "before" of their benchmarks. Slow on
    /// rotated and scaled outputs; allocates nothing.
    pub fn convert_layers_reference(
        &self,
        cam: &RgbaView<'_>,
        layers: &[Layer<'_>],
        dst: &mut [u8],
    ) -> Result<(), ConvertError> {
        self.layers_with(cam, layers, dst, Path::Reference)
    }

    fn layers_with(
        &self,
        cam: &RgbaView<'_>,
        layers: &[Layer<'_>],
        dst: &mut [u8],
        path: Path,
    ) -> Result<(), ConvertError> {
        if layers.len() > MAX_LAYERS {
            return Err(ConvertError::Layers {
                count: layers.len(),
                max: MAX_LAYERS,
            });
        }
        let mut over = Over::default();
        for l in layers {
            let v = &l.image;
            if v.width != cam.width
                || v.height != cam.height
                || v.stride != cam.stride
                || v.data.len() < v.stride * v.height as usize
            {
                return Err(ConvertError::Layer {
                    got_w: v.width,
                    got_h: v.height,
                    got_stride: v.stride,
                    want_w: cam.width,
                    want_h: cam.height,
                });
            }
            let b = [
                l.bbox[0],
                l.bbox[1],
                l.bbox[2].min(cam.width),
                l.bbox[3].min(cam.height),
            ];
            if b[0] < b[2] && b[1] < b[3] {
                over.layers[over.n] = Layer { image: *v, bbox: b };
                over.n += 1;
            }
        }
        self.run(cam, &over, dst, path)
    }

    fn run(
        &self,
        src: &RgbaView<'_>,
        over: &Over<'_>,
        dst: &mut [u8],
        path: Path,
    ) -> Result<(), ConvertError> {
        if src.width != self.src_w
            || src.height != self.src_h
            || src.stride != self.src_w as usize * 4
            || src.data.len() < src.stride * src.height as usize
        {
            return Err(ConvertError::Source {
                got_w: src.width,
                got_h: src.height,
                got_stride: src.stride,
                want_w: self.src_w,
                want_h: self.src_h,
            });
        }
        let need = self.layout.stride * (self.layout.height as usize - 1)
            + self.layout.width as usize * self.bytes_pp;
        if dst.len() < need {
            return Err(ConvertError::Destination {
                got: dst.len(),
                need,
            });
        }
        let bpp = self.bytes_pp;
        let (dw, dstride) = (self.layout.width as usize, self.layout.stride);
        let sstride = src.stride;
        let layers = over.active();
        let bands = path == Path::Fast && !self.params.rotation_deg.is_multiple_of(180);
        for dy in 0..self.layout.height {
            let start = dy as usize * dstride;
            let row = &mut dst[start..start + dw * bpp];
            if dy < self.dy0 || dy >= self.dy1 {
                scalar::fill(row, self.background, bpp);
                continue;
            }
            let (a, b) = (self.dx0 as usize * bpp, self.dx1 as usize * bpp);
            scalar::fill(&mut row[..a], self.background, bpp);
            scalar::fill(&mut row[b..], self.background, bpp);
            if bands {
                // Written band by band after this loop.
                continue;
            }
            let inner = &mut row[a..b];
            let base = self.row_off[dy as usize] as usize;
            let cols = &self.col_off[self.dx0 as usize..self.dx1 as usize];
            match (self.packing, self.straight) {
                (Packing::Bytes32 { map }, Some(reverse)) => {
                    let n = cols.len();
                    let first = base + cols[0].min(cols[n - 1]) as usize;
                    // The camera row and the columns [x0, x0 + n) it shows.
                    let (y, x0) = (first / sstride, (first % sstride) / 4);
                    self.straight_row(src, layers, first, y, x0, n, inner, map, reverse);
                }
                (Packing::Lut, Some(reverse))
                    if path == Path::Fast
                        && (self.pack16.is_some() || self.bytes24.is_some())
                        && self.level != SimdLevel::Scalar =>
                {
                    let n = cols.len();
                    let first = base + cols[0].min(cols[n - 1]) as usize;
                    let (y, x0) = (first / sstride, (first % sstride) / 4);
                    self.pack_row(src, layers, y, x0, n, dy, inner, reverse);
                }
                _ if path == Path::Fast => {
                    let line = self.row_line[dy as usize];
                    if dy > self.dy0 && self.phases == 1 && line == self.row_line[dy as usize - 1] {
                        // The row above shows the same camera row: copy it.
                        let prev = start - dstride;
                        dst.copy_within(prev + a..prev + b, start + a);
                    } else if self.packing == Packing::Lut
                        && !layers.iter().any(|l| l.bbox[1] <= line && line < l.bbox[3])
                    {
                        // Nothing to composite: the tables straight from
                        // the camera row (the chunks would only add a copy).
                        let ph =
                            (self.phases == 16).then(|| ((dy as usize & 3) * 4, self.dx0 as usize));
                        scalar::gather_lut(
                            src.data, base, cols, inner, &self.lut, ph, self.fixed, bpp,
                        );
                    } else {
                        self.line_row(src, layers, line as usize, dy, inner);
                    }
                }
                (Packing::Bytes32 { map }, None) => {
                    if layers.is_empty() {
                        scalar::gather_bytes32(src.data, base, cols, inner, map)
                    } else {
                        let m = scalar::ShiftMap::new(map);
                        let px = |o: usize| over_px(src, layers, o);
                        scalar::gather_with(cols, inner, 4, |j| {
                            m.apply(px(base + cols[j] as usize))
                        })
                    }
                }
                (Packing::Lut, _) => {
                    let ph = if self.phases == 16 {
                        Some((dy as usize & 3) * 4)
                    } else {
                        None
                    };
                    if layers.is_empty() {
                        scalar::gather_lut(
                            src.data,
                            base,
                            cols,
                            inner,
                            &self.lut,
                            ph.map(|p| (p, self.dx0 as usize)),
                            self.fixed,
                            bpp,
                        )
                    } else {
                        let tables = Tables::new(self, dy as usize);
                        scalar::gather_with(cols, inner, bpp, |j| {
                            tables.pack(over_px(src, layers, base + cols[j] as usize), j)
                        })
                    }
                }
            }
        }
        if bands {
            self.quarter_bands(src, layers, dst);
        }
        Ok(())
    }

    /// Camera pixels `[c0, c1)` of camera row `y` with the layers
    /// composited over them (`blend::over_row` at this level into `buf`,
    /// only where a layer's box covers them; the camera's own bytes when
    /// none does); `c1 - c0 <= LINE_CHUNK`.
    #[inline]
    fn composite_chunk<'b>(
        &self,
        src: &RgbaView<'b>,
        layers: &[Layer<'_>],
        y: usize,
        c0: usize,
        c1: usize,
        buf: &'b mut [u8; LINE_CHUNK * 4],
    ) -> &'b [u8] {
        let o = y * src.stride + c0 * 4;
        let k = (c1 - c0) * 4;
        let covered = |l: &Layer<'_>| {
            let bb = l.bbox;
            y >= bb[1] as usize
                && y < bb[3] as usize
                && c0.max(bb[0] as usize) < c1.min(bb[2] as usize)
        };
        if !layers.iter().any(covered) {
            return &src.data[o..o + k];
        }
        buf[..k].copy_from_slice(&src.data[o..o + k]);
        for l in layers.iter().filter(|l| covered(l)) {
            let bb = l.bbox;
            let (x0, x1) = (c0.max(bb[0] as usize), c1.min(bb[2] as usize));
            let lo = y * src.stride + x0 * 4;
            crate::imaging::blend::over_row(
                self.level,
                &mut buf[(x0 - c0) * 4..(x1 - c0) * 4],
                &l.image.data[lo..lo + (x1 - x0) * 4],
            );
        }
        &buf[..k]
    }

    /// `composite_chunk`, then into the destination format when it is a
    /// byte shuffle (`conv`); returns the pixels as RGBA words (table
    /// layouts) or finished words (shuffle layouts).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn chunk<'b>(
        &self,
        src: &RgbaView<'b>,
        layers: &[Layer<'_>],
        y: usize,
        c0: usize,
        c1: usize,
        buf: &'b mut [u8; LINE_CHUNK * 4],
        conv: &'b mut [u8; LINE_CHUNK * 4],
    ) -> &'b [u8] {
        let px = self.composite_chunk(src, layers, y, c0, c1, buf);
        match self.packing {
            Packing::Bytes32 { map } => {
                let k = px.len();
                self.shuffle(px, &mut conv[..k], map, false);
                &conv[..k]
            }
            Packing::Lut => px,
        }
    }

    /// An unscaled 0/180-degree row of a 16-bit layout (packed
    /// arithmetically, `Pack16`) or a byte-aligned 24-bit one (a byte
    /// shuffle) at a SIMD level: camera pixels `[x0, x0 + n)` of row `y`,
    /// composited in chunks, then packed; the same bytes as the tables.
    #[allow(clippy::too_many_arguments)]
    fn pack_row(
        &self,
        src: &RgbaView<'_>,
        layers: &[Layer<'_>],
        y: usize,
        x0: usize,
        n: usize,
        dy: u32,
        inner: &mut [u8],
        reverse: bool,
    ) {
        let mut buf = [0u8; LINE_CHUNK * 4];
        // The lanes of the row's first camera pixel; every chunk starts a
        // multiple of four pixels later, so the same lanes serve them all.
        let first = if reverse { n - 1 } else { 0 };
        let lanes = self
            .pack16
            .map(|p| p.lanes(dy as usize, self.dx0 as usize + first, reverse));
        let bpp = self.bytes_pp;
        let covered = layers.iter().any(|l| {
            let bb = l.bbox;
            y >= bb[1] as usize && y < bb[3] as usize && bb[0] < bb[2]
        });
        // Without a layer on the row the camera row is packed in one call.
        let step = if covered { LINE_CHUNK } else { n };
        let mut c = 0;
        while c < n {
            let e = (c + step).min(n);
            let px = if covered {
                self.composite_chunk(src, layers, y, x0 + c, x0 + e, &mut buf)
            } else {
                let o = y * src.stride + (x0 + c) * 4;
                &src.data[o..o + (e - c) * 4]
            };
            // Destination pixels of the chunk.
            let j0 = if reverse { n - e } else { c };
            let d = &mut inner[j0 * bpp..(j0 + e - c) * bpp];
            match (lanes, self.bytes24) {
                (Some(lanes), _) => self.pack16_chunk(px, d, &lanes, reverse),
                (None, Some(map)) => self.bytes24_chunk(px, d, map, reverse),
                (None, None) => {}
            }
            c = e;
        }
    }

    /// `scalar::pack16_row` at this converter's level.
    fn pack16_chunk(&self, px: &[u8], d: &mut [u8], lanes: &Pack16Lanes, reverse: bool) {
        match self.level {
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
                // SAFETY: AVX2 present; the kernel bounds itself by both lengths.
                unsafe { avx2::pack16_row(px, d, lanes, reverse) }
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
                // SAFETY: SSE4.1 present; as above.
                unsafe { sse41::pack16_row(px, d, lanes, reverse) }
            }
            _ => scalar::pack16_row(px, d, lanes, reverse),
        }
    }

    /// `scalar::bytes24_row` at this converter's level (one 128-bit kernel
    /// serves both SIMD levels: its 12-byte stores gain nothing from 256
    /// bits).
    fn bytes24_chunk(&self, px: &[u8], d: &mut [u8], map: [u8; 3], reverse: bool) {
        match self.level {
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("ssse3") => {
                // SAFETY: SSSE3 present; the kernel bounds itself by both lengths.
                unsafe { sse41::bytes24_row(px, d, map, reverse) }
            }
            _ => scalar::bytes24_row(px, d, map, reverse),
        }
    }

    /// A scaled or table-converted 0/180-degree row: camera row `y`,
    /// destination row `dy` (its inner part `inner`). The camera row is
    /// composited and converted in chunks of `LINE_CHUNK` pixels at this
    /// level, each destination pixel then copies its word.
    fn line_row(
        &self,
        src: &RgbaView<'_>,
        layers: &[Layer<'_>],
        y: usize,
        dy: u32,
        inner: &mut [u8],
    ) {
        match (self.packing, self.bytes_pp) {
            (Packing::Bytes32 { .. }, _) => self.line_row_n::<4, false>(src, layers, y, dy, inner),
            (Packing::Lut, 1) => self.line_row_n::<1, true>(src, layers, y, dy, inner),
            (Packing::Lut, 2) => self.line_row_n::<2, true>(src, layers, y, dy, inner),
            (Packing::Lut, 3) => self.line_row_n::<3, true>(src, layers, y, dy, inner),
            (Packing::Lut, _) => self.line_row_n::<4, true>(src, layers, y, dy, inner),
        }
    }

    /// `line_row` for `B`-byte pixels, through the tables when `LUT`.
    fn line_row_n<const B: usize, const LUT: bool>(
        &self,
        src: &RgbaView<'_>,
        layers: &[Layer<'_>],
        y: usize,
        dy: u32,
        inner: &mut [u8],
    ) {
        let cols = &self.col_line[self.dx0 as usize..self.dx1 as usize];
        let w = self.src_w as usize;
        let tables = Tables::new(self, dy as usize);
        let mut buf = [0u8; LINE_CHUNK * 4];
        let mut conv = [0u8; LINE_CHUNK * 4];
        let mut j = 0;
        let n = cols.len().min(inner.len() / B);
        while j < n {
            let sx = cols[j] as usize;
            let (c0, c1) = if self.descending {
                ((sx + 1).saturating_sub(LINE_CHUNK), sx + 1)
            } else {
                (sx, (sx + LINE_CHUNK).min(w))
            };
            let px = self.chunk(src, layers, y, c0, c1, &mut buf, &mut conv);
            while j < n {
                let sx = cols[j] as usize;
                if sx < c0 || sx >= c1 {
                    break;
                }
                let v = scalar::word(px, (sx - c0) * 4);
                let v = if LUT { tables.pack(v, j) } else { v };
                put::<B>(inner, j * B, v);
                j += 1;
            }
        }
    }

    /// The 90/270-degree outputs, where each destination row shows a camera
    /// column: destination rows are taken in bands of at most `BAND_ROWS`
    /// whose camera columns lie within one `LINE_CHUNK`; for each
    /// destination column the band's stretch of the camera row is
    /// composited and converted once (one cache line at full size) and
    /// written down the band. Reading the camera column by column instead
    /// misses the cache on every pixel.
    fn quarter_bands(&self, src: &RgbaView<'_>, layers: &[Layer<'_>], dst: &mut [u8]) {
        match (self.packing, self.bytes_pp) {
            (Packing::Bytes32 { .. }, _) => self.quarter_bands_n::<4, false>(src, layers, dst),
            (Packing::Lut, 1) => self.quarter_bands_n::<1, true>(src, layers, dst),
            (Packing::Lut, 2) => self.quarter_bands_n::<2, true>(src, layers, dst),
            (Packing::Lut, 3) => self.quarter_bands_n::<3, true>(src, layers, dst),
            (Packing::Lut, _) => self.quarter_bands_n::<4, true>(src, layers, dst),
        }
    }

    /// `quarter_bands` for `B`-byte pixels, through the tables when `LUT`.
    fn quarter_bands_n<const B: usize, const LUT: bool>(
        &self,
        src: &RgbaView<'_>,
        layers: &[Layer<'_>],
        dst: &mut [u8],
    ) {
        let dstride = self.layout.stride;
        let (dx0, dx1) = (self.dx0 as usize, self.dx1 as usize);
        let lines = &self.row_line;
        let cols = &self.col_line[dx0..dx1];
        let mut buf = [0u8; LINE_CHUNK * 4];
        let mut conv = [0u8; LINE_CHUNK * 4];
        let mut tile = [[0u8; TILE_COLS * 4]; BAND_ROWS];
        let mut r = self.dy0 as usize;
        while r < self.dy1 as usize {
            let (mut lo, mut hi) = (lines[r] as usize, lines[r] as usize);
            let mut e = r + 1;
            while e < self.dy1 as usize && e - r < BAND_ROWS {
                let x = lines[e] as usize;
                let (l2, h2) = (lo.min(x), hi.max(x));
                if h2 - l2 >= LINE_CHUNK {
                    break;
                }
                (lo, hi) = (l2, h2);
                e += 1;
            }
            // Per band row: its offset in the chunk and its dither tables.
            let mut at = [0usize; BAND_ROWS];
            let mut tables = [Tables::new(self, r); BAND_ROWS];
            for t in 0..e - r {
                at[t] = (lines[r + t] as usize - lo) * 4;
                tables[t] = Tables::new(self, r + t);
            }
            let mut prev_y = usize::MAX;
            let mut px: &[u8] = &[];
            // `TILE_COLS` destination columns at a time into `tile`, then
            // one contiguous copy per band row.
            let mut j0 = 0;
            while j0 < cols.len() {
                let m = (cols.len() - j0).min(TILE_COLS);
                for jj in 0..m {
                    let j = j0 + jj;
                    let y = cols[j] as usize;
                    if y != prev_y {
                        px = self.chunk(src, layers, y, lo, hi + 1, &mut buf, &mut conv);
                        prev_y = y;
                    }
                    for t in 0..e - r {
                        let v = scalar::word(px, at[t]);
                        let v = if LUT { tables[t].pack(v, j) } else { v };
                        put::<B>(&mut tile[t], jj * B, v);
                    }
                }
                for (t, row) in tile[..e - r].iter().enumerate() {
                    let d = (r + t) * dstride + (dx0 + j0) * B;
                    dst[d..d + m * B].copy_from_slice(&row[..m * B]);
                }
                j0 += m;
            }
            r = e;
        }
    }

    /// One unscaled 0/180-degree 32-bit row: camera pixels `[x0, x0 + n)`
    /// of row `y` (byte offset `first`) into `inner`, reversed when
    /// `reverse`. The row is cut where a layer's box starts or ends; each
    /// piece takes the kernel for the layers covering it (a plain shuffle
    /// where none does).
    #[allow(clippy::too_many_arguments)]
    fn straight_row(
        &self,
        src: &RgbaView<'_>,
        layers: &[Layer<'_>],
        first: usize,
        y: usize,
        x0: usize,
        n: usize,
        inner: &mut [u8],
        map: [u8; 4],
        reverse: bool,
    ) {
        let s = &src.data[first..first + n * 4];
        // Cut points (row-relative pixels) and, per layer, its span [p, q).
        let mut cuts = [0usize; 2 + 2 * MAX_LAYERS];
        let mut spans = [(0usize, 0usize); MAX_LAYERS];
        let mut nc = 0;
        for (i, l) in layers.iter().enumerate() {
            let bb = l.bbox;
            if y >= bb[1] as usize && y < bb[3] as usize {
                let p = (bb[0] as usize).clamp(x0, x0 + n) - x0;
                let q = (bb[2] as usize).clamp(x0, x0 + n) - x0;
                spans[i] = (p, q);
                cuts[nc] = p;
                cuts[nc + 1] = q;
                nc += 2;
            }
        }
        if nc == 0 {
            self.shuffle(s, inner, map, reverse);
            return;
        }
        cuts[nc] = 0;
        cuts[nc + 1] = n;
        nc += 2;
        let cuts = &mut cuts[..nc];
        cuts.sort_unstable();
        let seg = |u: usize, v: usize| {
            if reverse {
                (n - v) * 4..(n - u) * 4
            } else {
                u * 4..v * 4
            }
        };
        for w in cuts.windows(2) {
            let (u, v) = (w[0], w[1]);
            if u >= v {
                continue;
            }
            let d = &mut inner[seg(u, v)];
            let c = &s[u * 4..v * 4];
            let row = |i: usize| &layers[i].image.data[first + u * 4..first + v * 4];
            let covers = |i: usize| spans[i].0 <= u && v <= spans[i].1;
            match (
                !layers.is_empty() && covers(0),
                layers.len() > 1 && covers(1),
            ) {
                (false, false) => self.shuffle(c, d, map, reverse),
                (true, false) => self.over_shuffle(c, row(0), None, d, map, reverse),
                (false, true) => self.over_shuffle(c, row(1), None, d, map, reverse),
                (true, true) => self.over_shuffle(c, row(0), Some(row(1)), d, map, reverse),
            }
        }
    }

    /// `shuffle_row` at this converter's level with its precomputed mask.
    fn shuffle(&self, src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
        assert_eq!(src.len(), dst.len(), "rows of equal length");
        let (m, or) = &self.masks[reverse as usize];
        match self.level {
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
                // SAFETY: AVX2 present; equal lengths asserted; the mask is
                // `shuffle_mask(map, reverse)` (made in `new`).
                unsafe { avx2::shuffle_row_masked(src, dst, map, m, or, reverse) }
            }
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
                // SAFETY: SSE4.1/SSSE3 present; as above.
                unsafe { sse41::shuffle_row_masked(src, dst, map, m, or, reverse) }
            }
            _ => scalar::shuffle_row(src, dst, map, reverse),
        }
    }

    /// `over_shuffle_row` (or, with `top`, `over2_shuffle_row`) at this
    /// converter's level with its mask.
    fn over_shuffle(
        &self,
        cam: &[u8],
        layer: &[u8],
        top: Option<&[u8]>,
        dst: &mut [u8],
        map: [u8; 4],
        reverse: bool,
    ) {
        assert!(
            cam.len() == dst.len()
                && layer.len() == dst.len()
                && top.is_none_or(|t| t.len() == dst.len()),
            "rows of equal length"
        );
        let (m, or) = &self.masks[reverse as usize];
        match (self.level, top) {
            #[cfg(target_arch = "x86_64")]
            (SimdLevel::Avx2, None) if is_x86_feature_detected!("avx2") => {
                // SAFETY: AVX2 present; equal lengths asserted; the mask is
                // `shuffle_mask(map, reverse)`.
                unsafe { avx2::over_shuffle_row_masked(cam, layer, dst, map, m, or, reverse) }
            }
            #[cfg(target_arch = "x86_64")]
            (SimdLevel::Avx2, Some(top)) if is_x86_feature_detected!("avx2") => {
                // SAFETY: as above.
                unsafe { avx2::over2_shuffle_row_masked(cam, layer, top, dst, map, m, or, reverse) }
            }
            #[cfg(target_arch = "x86_64")]
            (SimdLevel::Sse41 | SimdLevel::Avx2, None) if is_x86_feature_detected!("sse4.1") => {
                // SAFETY: SSE4.1/SSSE3 present; as above.
                unsafe { sse41::over_shuffle_row_masked(cam, layer, dst, map, m, or, reverse) }
            }
            #[cfg(target_arch = "x86_64")]
            (SimdLevel::Sse41 | SimdLevel::Avx2, Some(top))
                if is_x86_feature_detected!("sse4.1") =>
            {
                // SAFETY: SSE4.1/SSSE3 present; as above.
                unsafe {
                    sse41::over2_shuffle_row_masked(cam, layer, top, dst, map, m, or, reverse)
                }
            }
            (_, None) => scalar::over_shuffle_row(cam, layer, dst, map, reverse),
            (_, Some(top)) => scalar::over2_shuffle_row(cam, layer, top, dst, map, reverse),
        }
    }
}

/// The layers of one fused conversion (boxes clipped, empty ones left
/// out): `layers[..n]`, in compositing order.
struct Over<'a> {
    layers: [Layer<'a>; MAX_LAYERS],
    n: usize,
}

impl Default for Over<'_> {
    fn default() -> Self {
        let none = Layer {
            image: RgbaView {
                width: 0,
                height: 0,
                stride: 0,
                data: &[],
            },
            bbox: [0; 4],
        };
        Over {
            layers: [none; MAX_LAYERS],
            n: 0,
        }
    }
}

impl<'a> Over<'a> {
    fn active(&self) -> &[Layer<'a>] {
        &self.layers[..self.n]
    }
}

/// The composited camera pixel at byte offset `o` (the scaled and rotated
/// paths): each layer's pixel at the same offset over it in turn when
/// inside the layer's box, as a little-endian RGBA word.
#[inline]
fn over_px(cam: &RgbaView<'_>, layers: &[Layer<'_>], o: usize) -> u32 {
    let mut c = [
        cam.data[o],
        cam.data[o + 1],
        cam.data[o + 2],
        cam.data[o + 3],
    ];
    for layer in layers {
        let l = &layer.image.data[o..o + 4];
        if l != [0, 0, 0, 0] {
            let bb = layer.bbox;
            let (y, x) = (o / cam.stride, (o % cam.stride) / 4);
            if x >= bb[0] as usize
                && x < bb[2] as usize
                && y >= bb[1] as usize
                && y < bb[3] as usize
            {
                crate::imaging::blend::scalar::over_row(&mut c, l);
            }
        }
    }
    u32::from_le_bytes(c)
}

/// The tables of a 16-bit layout as arithmetic, for SIMD packing: channel
/// `c` of a pixel becomes `min(floor((c * mul + add) * inv), max) << shift`
/// with `add = D + 0.5`, where `quantize` computes
/// `floor((c * mul + D) / div)` (`mul = 32 max`, `D = (2b + 1) 255`,
/// `div = 8160` when dithering with Bayer value `b`; `mul = max`,
/// `D = 127`, `div = 255` otherwise) and `inv = 1 / div` in `f32`. Exact:
/// every operand up to the product is an integer or half-integer below
/// 2^24, and the product's rounding error (under 3.1e-5 at channel value
/// 256) is below the 0.5 / div that separates `(u + 0.5) / div` from the
/// next integer; `pack16_equals_quantize` checks all inputs.
#[derive(Clone, Copy, Debug)]
struct Pack16 {
    mul: [f32; 3],
    inv: [f32; 3],
    max: [i32; 3],
    shift: [u32; 3],
    /// `D + 0.5` per channel and dither phase (row * 4 + column).
    add: [[f32; 16]; 3],
    fixed: u32,
}

/// `Pack16` for one row and one lane order: the per-lane `add` of four
/// consecutive camera pixels (the dither phase pattern repeats every four).
#[derive(Clone, Copy, Debug)]
pub struct Pack16Lanes {
    pub mul: [f32; 3],
    pub inv: [f32; 3],
    pub max: [i32; 3],
    pub shift: [u32; 3],
    pub add: [[f32; 4]; 3],
    pub fixed: u32,
}

impl Pack16 {
    /// `None` when a channel is wider than 8 bits or the layout is not a
    /// plain 16-bit one (the tables then stay).
    fn new(layout: &FrameLayout, dither: bool) -> Option<Pack16> {
        let chans = [layout.red, layout.green, layout.blue];
        if chans
            .iter()
            .any(|f| f.length > 8 || f.offset + f.length > 16)
        {
            return None;
        }
        let mut p = Pack16 {
            mul: [0.0; 3],
            inv: [0.0; 3],
            max: [0; 3],
            shift: [0; 3],
            add: [[0.5; 16]; 3],
            fixed: field_max(layout.transp),
        };
        for (ch, f) in chans.iter().enumerate() {
            if f.length == 0 {
                continue;
            }
            let max = (1u32 << f.length) - 1;
            // `quantize` dithers only channels under 8 bits.
            let dith = dither && f.length < 8;
            p.max[ch] = max as i32;
            p.shift[ch] = f.offset;
            p.mul[ch] = if dith { (max * 32) as f32 } else { max as f32 };
            p.inv[ch] = if dith { 1.0 / 8160.0 } else { 1.0 / 255.0 };
            for ph in 0..16 {
                let d = if dith {
                    (2 * BAYER4[ph / 4][ph % 4] + 1) * 255
                } else {
                    127
                };
                p.add[ch][ph] = d as f32 + 0.5;
            }
        }
        Some(p)
    }

    /// The lanes of destination row `dy` for a run of camera pixels whose
    /// first lands on absolute destination column `dx` (the following ones
    /// on `dx - 1, dx - 2, ...` when `reverse`).
    fn lanes(&self, dy: usize, dx: usize, reverse: bool) -> Pack16Lanes {
        let mut add = [[0.0; 4]; 3];
        for (ch, a) in add.iter_mut().enumerate() {
            for (i, v) in a.iter_mut().enumerate() {
                let col = if reverse {
                    (dx + 4 - i) & 3
                } else {
                    (dx + i) & 3
                };
                *v = self.add[ch][(dy & 3) * 4 + col];
            }
        }
        Pack16Lanes {
            mul: self.mul,
            inv: self.inv,
            max: self.max,
            shift: self.shift,
            add,
            fixed: self.fixed,
        }
    }
}

fn field_max(f: Bitfield) -> u32 {
    if f.length == 0 {
        0
    } else {
        (((1u64 << f.length) - 1) as u32) << f.offset
    }
}

/// The byte shuffle for 32-bit layouts with 8-bit byte-aligned channels.
fn bytes32_map(l: &FrameLayout) -> Option<[u8; 4]> {
    if l.bits_per_pixel != 32 {
        return None;
    }
    let mut map = [FILL_ZERO; 4];
    for (src, f) in [(0u8, l.red), (1, l.green), (2, l.blue)] {
        if f.length != 8 || f.offset % 8 != 0 {
            return None;
        }
        map[f.offset as usize / 8] = src;
    }
    match l.transp.length {
        0 => {}
        8 if l.transp.offset.is_multiple_of(8) => {
            let j = l.transp.offset as usize / 8;
            if map[j] != FILL_ZERO {
                return None;
            }
            map[j] = FILL_OPAQUE;
        }
        _ => return None,
    }
    // Overlapping channels are not a byte shuffle.
    let mut seen = [false; 3];
    for &m in &map {
        if m < 3 {
            if seen[m as usize] {
                return None;
            }
            seen[m as usize] = true;
        }
    }
    (seen == [true; 3]).then_some(map)
}

/// The byte shuffle of 24-bit layouts with three 8-bit byte-aligned
/// channels and no transparency bits: `map[j]` is the source byte (0..=2
/// for R, G, B) of destination byte `j`.
fn bytes24_map(l: &FrameLayout) -> Option<[u8; 3]> {
    if l.bits_per_pixel != 24 || l.transp.length != 0 {
        return None;
    }
    let mut map = [u8::MAX; 3];
    for (src, f) in [(0u8, l.red), (1, l.green), (2, l.blue)] {
        if f.length != 8 || f.offset % 8 != 0 || f.offset >= 24 {
            return None;
        }
        let j = f.offset as usize / 8;
        if map[j] != u8::MAX {
            return None;
        }
        map[j] = src;
    }
    Some(map)
}

/// One unscaled row of 32-bit pixels: `dst[j] = shuffle(src[j])` or of
/// `src[n - 1 - j]` when `reverse`.
pub fn shuffle_row(level: SimdLevel, src: &[u8], dst: &mut [u8], map: [u8; 4], reverse: bool) {
    assert_eq!(src.len(), dst.len(), "rows of equal length");
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 present; equal lengths asserted.
            unsafe { avx2::shuffle_row(src, dst, map, reverse) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1/SSSE3 present; equal lengths asserted.
            unsafe { sse41::shuffle_row(src, dst, map, reverse) }
        }
        _ => scalar::shuffle_row(src, dst, map, reverse),
    }
}

/// One unscaled row of 32-bit pixels with the garment composited first:
/// `dst[j] = shuffle(over(cam[k], layer[k]))`, `k = j` or `n - 1 - j` when
/// `reverse` (the same bytes as `blend::over_row` then `shuffle_row`).
pub fn over_shuffle_row(
    level: SimdLevel,
    cam: &[u8],
    layer: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    reverse: bool,
) {
    assert!(
        cam.len() == dst.len() && layer.len() == dst.len(),
        "rows of equal length"
    );
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 present; equal lengths asserted.
            unsafe { avx2::over_shuffle_row(cam, layer, dst, map, reverse) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1/SSSE3 present; equal lengths asserted.
            unsafe { sse41::over_shuffle_row(cam, layer, dst, map, reverse) }
        }
        _ => scalar::over_shuffle_row(cam, layer, dst, map, reverse),
    }
}

/// One unscaled row of 32-bit pixels with two layers composited first:
/// `dst[j] = shuffle(over(over(cam[k], layer[k]), top[k]))`, `k = j` or
/// `n - 1 - j` when `reverse` (the garment, then the text over it).
pub fn over2_shuffle_row(
    level: SimdLevel,
    cam: &[u8],
    layer: &[u8],
    top: &[u8],
    dst: &mut [u8],
    map: [u8; 4],
    reverse: bool,
) {
    assert!(
        cam.len() == dst.len() && layer.len() == dst.len() && top.len() == dst.len(),
        "rows of equal length"
    );
    let (m, or) = shuffle_mask(map, reverse);
    match level {
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Avx2 if is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 present; equal lengths asserted; the mask is
            // `shuffle_mask(map, reverse)`.
            unsafe { avx2::over2_shuffle_row_masked(cam, layer, top, dst, map, &m, &or, reverse) }
        }
        #[cfg(target_arch = "x86_64")]
        SimdLevel::Sse41 | SimdLevel::Avx2 if is_x86_feature_detected!("sse4.1") => {
            // SAFETY: SSE4.1/SSSE3 present; as above.
            unsafe { sse41::over2_shuffle_row_masked(cam, layer, top, dst, map, &m, &or, reverse) }
        }
        _ => scalar::over2_shuffle_row(cam, layer, top, dst, map, reverse),
    }
}

/// The pshufb mask and OR constant that implement `map` on four pixels.
#[inline]
pub(crate) fn shuffle_mask(map: [u8; 4], reverse: bool) -> ([i8; 16], [u8; 16]) {
    let mut m = [0i8; 16];
    let mut or = [0u8; 16];
    for p in 0..4 {
        let sp = if reverse { 3 - p } else { p };
        for (j, &s) in map.iter().enumerate() {
            let (idx, o) = match s {
                FILL_OPAQUE => (-128i8, 0xFF),
                FILL_ZERO => (-128i8, 0),
                s => ((sp * 4 + s as usize) as i8, 0),
            };
            m[p * 4 + j] = idx;
            or[p * 4 + j] = o;
        }
    }
    (m, or)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_maps_of_common_layouts() {
        assert_eq!(
            bytes32_map(&FrameLayout::xrgb8888(4, 4)),
            Some([2, 1, 0, FILL_ZERO])
        );
        assert_eq!(
            bytes32_map(&FrameLayout::rgba8888(4, 4)),
            Some([0, 1, 2, FILL_OPAQUE])
        );
        let mut l = FrameLayout::xrgb8888(4, 4);
        l.bits_per_pixel = 16;
        assert_eq!(bytes32_map(&l), None);
    }

    /// The arithmetic packing equals the tables for every channel value,
    /// channel width, dither phase and lane.
    #[test]
    fn pack16_equals_quantize() {
        for dither in [false, true] {
            for len in 1..=8u32 {
                let layout = FrameLayout {
                    red: Bitfield {
                        offset: 16 - len,
                        length: len,
                    },
                    ..FrameLayout::rgb565(8, 1)
                };
                let p = Pack16::new(&layout, dither).unwrap();
                for (row, bayer) in BAYER4.iter().enumerate() {
                    for (dx, &bv) in bayer.iter().enumerate() {
                        let lanes = p.lanes(row, dx, false);
                        for c in 0..256u32 {
                            let b = (dither && len < 8).then_some(bv);
                            let want = quantize(c, len, b);
                            let got = scalar::pack16_channel(c, 0, 0, &lanes);
                            assert_eq!(
                                got, want,
                                "len {len} dither {dither} phase {row},{dx} c {c}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn byte24_maps() {
        assert_eq!(bytes24_map(&FrameLayout::bgr24(4, 4)), Some([2, 1, 0]));
        let mut l = FrameLayout::bgr24(4, 4);
        l.red.length = 7;
        assert_eq!(bytes24_map(&l), None);
        assert_eq!(bytes24_map(&FrameLayout::xrgb8888(4, 4)), None);
    }

    #[test]
    fn quantize_known_values() {
        assert_eq!(quantize(255, 5, None), 31);
        assert_eq!(quantize(0, 5, None), 0);
        assert_eq!(quantize(128, 5, None), 16);
        assert_eq!(quantize(255, 6, Some(15)), 63);
        assert_eq!(quantize(0, 6, Some(15)), 0);
        assert_eq!(quantize(200, 8, Some(3)), 200);
        // Dithering preserves the mean: average over the 16 phases.
        let c = 100u32;
        let mean: f64 = (0..16).map(|b| quantize(c, 5, Some(b)) as f64).sum::<f64>() / 16.0;
        assert!((mean - c as f64 * 31.0 / 255.0).abs() < 1.0 / 16.0 + 1e-9);
    }
}
