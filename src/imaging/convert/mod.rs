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
mod pack;
mod paths;
mod rows;
pub mod scalar;
#[cfg(target_arch = "x86_64")]
pub mod sse41;
#[cfg(test)]
mod tests;

use serde::Deserialize;

use super::RgbaView;
use super::pixfmt::FrameLayout;
use super::simd::SimdLevel;
use pack::{
    BAYER4, FILL_OPAQUE, FILL_ZERO, Pack16, Packing, bytes24_map, bytes32_map, field_max, quantize,
};
use paths::Over;

pub use pack::Pack16Lanes;
pub(crate) use rows::shuffle_mask;
pub use rows::{over_shuffle_row, over2_shuffle_row, shuffle_row};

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
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if ![0, 90, 180, 270].contains(&self.rotation_deg) {
            return Err(crate::util::param::ParamError::new(
                "display.rotation_deg",
                format!(
                    "display.rotation_deg = {}: must be 0, 90, 180 or 270",
                    self.rotation_deg
                ),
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
}
