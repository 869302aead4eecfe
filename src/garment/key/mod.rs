//! Chroma keying: turns a capture frame shot against a blue or green
//! backdrop into a premultiplied RGBA image of the garment alone.
//!
//! Steps, per frame:
//! 1. Backdrop colour: the per-channel median of the border band's pixels
//!    whose dominant channel is the key (with [`KeyColour::Auto`], the key is
//!    the channel that dominates most border pixels).
//! 2. Raw alpha, a colour-difference key: with `k(c) = c[key] - max(other
//!    two)`, `alpha = 1 - k(c) / k(backdrop)`, clamped, with small values
//!    clipped to 0 (backdrop noise) and values near 1 to 1. A pixel of the
//!    backdrop's hue in shadow (darker, same hue: the bodysuit where the
//!    light does not reach) also gets the alpha of its strength relative
//!    to its own key-channel level, and the lower alpha wins
//!    ([`KeyParams::shadow_level`]).
//! 3. Edge refinement: for every pixel with a raw alpha strictly between 0
//!    and 1, the garment colour `F` is estimated as the mean of the nearby
//!    opaque "core" pixels (box window, integral images), and alpha is
//!    re-solved from the compositing equation `C = a F + (1 - a) B` using
//!    the two non-key channels only. Spill raises the key channel of
//!    garment pixels near the backdrop; ignoring that channel makes the
//!    matte robust to it (a spilled opaque pixel stays opaque). Faint
//!    pixels with no garment core nearby (the bodysuit's slightly different
//!    shade) are dropped.
//! 4. Colour: the backdrop's share is removed (`C - (1 - a) B`, which is
//!    the premultiplied colour), then spill suppression limits the key
//!    channel of rim pixels (within `spill_px` of the matte's edge) to what
//!    the same colour has in the nearby deep interior.
//! 5. Clean-up: connected components (4-neighbour) of non-zero alpha
//!    smaller than `min_speckle_px` are removed; background components that
//!    do not touch the border and are smaller than `max_hole_px` are filled
//!    (opaque, original colour).
//!
//! The clothing model wears a bodysuit, hood and gloves of the backdrop
//! colour, so everything that is not garment keys out. Written by hand:
//! no maintained Rust keying crate exists. Allocates per call (ingest only,
//! never on the kiosk's frame path). Never panics on any image content.

use crate::imaging::RgbaImage;
use crate::simd::SimdLevel;

mod nearest;

mod cleanup;

use cleanup::{Comp, Region, Run, clean_up, remove_thin_strands, suppress_spill};
#[cfg(test)]
use cleanup::{binary_square_filter, square_filter};

/// Which backdrop colour to key.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum KeyColour {
    /// Detect blue or green from the image borders.
    #[default]
    Auto,
    Blue,
    Green,
}

impl KeyColour {
    /// The key channel index (RGB order), `None` for `Auto`.
    pub const fn channel(self) -> Option<usize> {
        match self {
            KeyColour::Auto => None,
            KeyColour::Blue => Some(2),
            KeyColour::Green => Some(1),
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            KeyColour::Auto => "auto",
            KeyColour::Blue => "blue",
            KeyColour::Green => "green",
        }
    }
}

/// Revision of what the keying produces from the same frames and
/// parameters: raised whenever a change of this module changes its output,
/// so caches of built databases (the demo's, the evaluation's) are built
/// again. 2: the shadow key ([`KeyParams::shadow_level`]).
pub const KEY_REVISION: u32 = 2;

/// Keying parameters (the documented defaults are `Default`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeyParams {
    /// Backdrop colour to key (default auto).
    pub key: KeyColour,
    /// Width of the border band the backdrop is estimated from, pixels (8).
    pub border_px: u32,
    /// Minimum key strength of the backdrop, `key - max(others)` in 8-bit
    /// levels, below which the border is not a usable backdrop (40).
    pub min_backdrop_strength: u32,
    /// Raw alpha below this is backdrop noise and becomes 0 (0.06).
    pub black_clip: f32,
    /// Raw alpha above this becomes 1 (0.97).
    pub white_clip: f32,
    /// Radius of the window the garment colour of edge pixels is taken
    /// from, pixels (5).
    pub edge_radius_px: u32,
    /// Smallest garment-vs-backdrop distance in the non-key channels (8-bit
    /// levels) for which alpha is re-solved from the garment colour (24).
    pub min_colour_separation: f32,
    /// Semi-transparent pixels with no opaque garment within
    /// `edge_radius_px` are dropped below this alpha (0.35): the bodysuit's
    /// shade differs a little from the backdrop's and keys to a faint haze.
    /// Sheer fabric more opaque than this survives.
    pub isolated_min: f32,
    /// Width of the rim where spill is suppressed, pixels; 0 = off (4).
    pub spill_px: u32,
    /// Connected pieces of matte smaller than this are removed, pixels (64).
    pub min_speckle_px: u32,
    /// Connected pieces of matte smaller than this share of the largest
    /// piece are removed too (0.02; 0 = off): what keys beside the
    /// garment (a shadow on the bodysuit's hood by the head, a fold of the
    /// backdrop) is a patch of its own, larger than a speckle, that the
    /// warp would carry around the shopper's head.
    pub min_piece_share: f32,
    /// Enclosed holes smaller than this are filled, pixels (64).
    pub max_hole_px: u32,
    /// Margin added around the garment's bounding box when cropping (4).
    pub margin_px: u32,
    /// Pixels of the backdrop's hue in shadow key out by their hue (0.35;
    /// 0 = off): for a pixel whose key channel is at least this share of
    /// the backdrop's, alpha is also taken from its key strength relative
    /// to its own key-channel level, and the lower of the two alphas wins.
    /// The bodysuit where the light does not reach (a raised fist, the far
    /// side of the hood) is a darker shade of the backdrop: the plain key
    /// gave it 0.4-0.6 alpha and it showed as dark fragments on the
    /// shopper. Darker pixels (black fabric) keep the plain key.
    pub shadow_level: f32,
    /// Strands of matte at most about twice this wide that do not belong to
    /// the garment's body are removed, pixels; 0 = off (2). The bodysuit's
    /// silhouette rim, darkened by grazing light, keys to such thin dark
    /// outlines, which the warp would otherwise drag around the shopper.
    pub thin_px: u32,
}

impl Default for KeyParams {
    fn default() -> Self {
        KeyParams {
            key: KeyColour::Auto,
            border_px: 8,
            min_backdrop_strength: 40,
            black_clip: 0.06,
            white_clip: 0.97,
            edge_radius_px: 5,
            min_colour_separation: 24.0,
            isolated_min: 0.35,
            spill_px: 4,
            min_speckle_px: 64,
            min_piece_share: 0.02,
            max_hole_px: 64,
            margin_px: 4,
            thin_px: 2,
            shadow_level: 0.35,
        }
    }
}

impl KeyParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if self.thin_px > 16 {
            return Err(crate::util::param::ParamError::new(
                "thin_px",
                format!("thin_px = {} must be 0..=16", self.thin_px),
            ));
        }
        if !(0.0..=1.0).contains(&self.shadow_level) {
            return Err(crate::util::param::ParamError::new(
                "shadow_level",
                format!("shadow_level = {} must be 0..=1", self.shadow_level),
            ));
        }
        if !(0.0..=0.5).contains(&self.min_piece_share) {
            return Err(crate::util::param::ParamError::new(
                "min_piece_share",
                format!("min_piece_share = {} must be 0..=0.5", self.min_piece_share),
            ));
        }
        if !(1..=256).contains(&self.border_px) {
            return Err(crate::util::param::ParamError::new(
                "border_px",
                format!("border_px = {} must be 1..=256", self.border_px),
            ));
        }
        if !(1..=255).contains(&self.min_backdrop_strength) {
            return Err(crate::util::param::ParamError::new(
                "min_backdrop_strength",
                format!(
                    "min_backdrop_strength = {} must be 1..=255",
                    self.min_backdrop_strength
                ),
            ));
        }
        if !(0.0..0.5).contains(&self.black_clip) {
            return Err(crate::util::param::ParamError::new(
                "black_clip",
                format!("black_clip = {} must be in [0, 0.5)", self.black_clip),
            ));
        }
        if !(self.white_clip > 0.5 && self.white_clip <= 1.0) {
            return Err(crate::util::param::ParamError::new(
                "white_clip",
                format!("white_clip = {} must be in (0.5, 1]", self.white_clip),
            ));
        }
        if !(1..=64).contains(&self.edge_radius_px) {
            return Err(crate::util::param::ParamError::new(
                "edge_radius_px",
                format!("edge_radius_px = {} must be 1..=64", self.edge_radius_px),
            ));
        }
        if !(self.min_colour_separation >= 1.0 && self.min_colour_separation <= 255.0) {
            return Err(crate::util::param::ParamError::new(
                "min_colour_separation",
                format!(
                    "min_colour_separation = {} must be in [1, 255]",
                    self.min_colour_separation
                ),
            ));
        }
        if !(0.0..=1.0).contains(&self.isolated_min) {
            return Err(crate::util::param::ParamError::new(
                "isolated_min",
                format!("isolated_min = {} must be in [0, 1]", self.isolated_min),
            ));
        }
        if self.spill_px > 32 {
            return Err(crate::util::param::ParamError::new(
                "spill_px",
                format!("spill_px = {} must be at most 32", self.spill_px),
            ));
        }
        if self.margin_px > 1024 {
            return Err(crate::util::param::ParamError::new(
                "margin_px",
                format!("margin_px = {} must be at most 1024", self.margin_px),
            ));
        }
        Ok(())
    }
}

/// Why a frame could not be keyed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("no blue or green backdrop at the image borders (median border colour {0:?})")]
    NoBackdrop([u8; 3]),
    #[error("the image borders are not a {wanted} backdrop (median border colour {found:?})")]
    WrongBackdrop {
        wanted: &'static str,
        found: [u8; 3],
    },
    #[error(
        "image buffer of {len} bytes does not hold {width}x{height} pixels of {channels} channels"
    )]
    BadBuffer {
        width: u32,
        height: u32,
        channels: usize,
        len: usize,
    },
}

/// A keyed frame, at full capture size.
#[derive(Clone, Debug, PartialEq)]
pub struct Keyed {
    /// The key actually used (never `Auto`).
    pub key: KeyColour,
    /// The estimated backdrop colour.
    pub backdrop: [u8; 3],
    /// Premultiplied garment image, alpha 0 outside the garment.
    pub image: RgbaImage,
}

/// A borrowed 8-bit RGB or RGBA source image (straight alpha ignored:
/// capture frames are opaque).
#[derive(Clone, Copy, Debug)]
pub struct Source<'a> {
    pub width: u32,
    pub height: u32,
    /// 3 (RGB) or 4 (RGBA).
    pub channels: usize,
    /// Rows packed.
    pub data: &'a [u8],
}

impl Source<'_> {
    fn check(&self) -> Result<(), KeyError> {
        let need = self.width as usize * self.height as usize * self.channels;
        if !(self.channels == 3 || self.channels == 4) || self.data.len() != need {
            return Err(KeyError::BadBuffer {
                width: self.width,
                height: self.height,
                channels: self.channels,
                len: self.data.len(),
            });
        }
        Ok(())
    }

    #[inline]
    fn rgb(&self, i: usize) -> [u8; 3] {
        let s = i * self.channels;
        [self.data[s], self.data[s + 1], self.data[s + 2]]
    }
}

/// The key strength and key-channel level of a row of `C`-channel pixels
/// keyed on channel `K`, as `f32`.
fn strength_row<const C: usize, const K: usize>(row: &[u8], ks: &mut [f32], levels: &mut [f32]) {
    for ((k, l), c) in ks
        .iter_mut()
        .zip(levels.iter_mut())
        .zip(row.chunks_exact(C))
    {
        let c = [c[0], c[1], c[2]];
        *k = strength(c, K) as f32;
        *l = f32::from(c[K]);
    }
}

#[inline]
fn strength(c: [u8; 3], kc: usize) -> i32 {
    let (o1, o2) = others(kc);
    c[kc] as i32 - (c[o1] as i32).max(c[o2] as i32)
}

#[inline]
const fn others(kc: usize) -> (usize, usize) {
    match kc {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

fn median(v: &mut [u8]) -> u8 {
    if v.is_empty() {
        return 0;
    }
    let mid = v.len() / 2;
    *v.select_nth_unstable(mid).1
}

/// Estimates the key channel and the backdrop colour from the border band.
pub fn estimate_backdrop(src: &Source<'_>, p: &KeyParams) -> Result<(usize, [u8; 3]), KeyError> {
    estimate_backdrop_with(src, p, &mut KeyScratch::default())
}

/// [`estimate_backdrop`] with the border samples in `scratch`.
fn estimate_backdrop_with(
    src: &Source<'_>,
    p: &KeyParams,
    scratch: &mut KeyScratch,
) -> Result<(usize, [u8; 3]), KeyError> {
    src.check()?;
    let (w, h) = (src.width as usize, src.height as usize);
    let b = (p.border_px as usize).min(w / 2).min(h / 2).max(1);
    let KeyScratch {
        border,
        keyed,
        channel,
        ..
    } = scratch;
    border.clear();
    for y in 0..h {
        let edge_row = y < b || y + b >= h;
        let mut x = 0;
        while x < w {
            if edge_row || x < b || x + b >= w {
                border.push(src.rgb(y * w + x));
                x += 1;
            } else {
                x = w - b;
            }
        }
    }
    let mut all_median = |px: &[[u8; 3]]| {
        let mut out = [0u8; 3];
        for (c, o) in out.iter_mut().enumerate() {
            channel.clear();
            channel.extend(px.iter().map(|p| p[c]));
            *o = median(channel);
        }
        out
    };
    let min = p.min_backdrop_strength as i32;
    let kc = match p.key.channel() {
        Some(kc) => kc,
        None => {
            let green = border.iter().filter(|c| strength(**c, 1) >= min).count();
            let blue = border.iter().filter(|c| strength(**c, 2) >= min).count();
            if green.max(blue) * 4 < border.len() {
                return Err(KeyError::NoBackdrop(all_median(border)));
            }
            if blue >= green { 2 } else { 1 }
        }
    };
    keyed.clear();
    keyed.extend(border.iter().copied().filter(|c| strength(*c, kc) >= min));
    // At least a quarter of the border must be backdrop; the garment may
    // touch the border elsewhere.
    if keyed.len() * 4 < border.len() {
        let found = all_median(border);
        return Err(match p.key {
            KeyColour::Auto => KeyError::NoBackdrop(found),
            k => KeyError::WrongBackdrop {
                wanted: k.name(),
                found,
            },
        });
    }
    Ok((kc, all_median(keyed)))
}

/// Keys one frame. See the module doc for the method.
pub fn key_frame(src: &Source<'_>, p: &KeyParams) -> Result<Keyed, KeyError> {
    let mut image = RgbaImage::new(0, 0);
    let (key, backdrop) = key_frame_into(src, p, &mut KeyScratch::default(), &mut image)?;
    Ok(Keyed {
        key,
        backdrop,
        image,
    })
}

/// Working buffers of [`key_frame_into`], kept by a caller that keys many
/// frames (one per ingest worker) so that keying a frame allocates
/// nothing once they have grown to the frame's size.
#[derive(Clone, Debug, Default)]
pub struct KeyScratch {
    alpha: Vec<f32>,
    integ: Vec<[u32; 4]>,
    opaque: Vec<u32>,
    deep: Vec<bool>,
    deep_counts: Vec<u32>,
    /// The deep pixels' non-key channels (infinite elsewhere) and key
    /// channel, planar, for the spill search.
    near1: Vec<f32>,
    near2: Vec<f32>,
    near_key: Vec<u8>,
    /// The spill search's SIMD level (`None`: what the CPU has).
    simd: Option<SimdLevel>,
    masks: [Vec<u8>; 4],
    cols: Vec<u32>,
    border: Vec<[u8; 3]>,
    keyed: Vec<[u8; 3]>,
    channel: Vec<u8>,
    la: Vec<u8>,
    ks: Vec<f32>,
    levels: Vec<f32>,
    runs: Vec<Run>,
    parent: Vec<u32>,
    comps: Vec<Comp>,
    /// The keyed full frame of [`key_and_crop`], and the region outside
    /// which it is zero (`None`: not known, e.g. before the first frame).
    frame: RgbaImage,
    frame_dirty: Option<Region>,
}

impl KeyScratch {
    /// Forces the SIMD level of the keyer's kernels (tests, benches),
    /// lowered to what the CPU has. Every level keys the same output.
    pub fn set_simd(&mut self, level: SimdLevel) {
        self.simd = Some(level.clamp_to_cpu());
    }
}

/// `v` cleared and refilled with `n` copies of `x` (no allocation once
/// its capacity suffices).
fn refill<T: Clone>(v: &mut Vec<T>, n: usize, x: T) -> &mut [T] {
    v.clear();
    v.resize(n, x);
    v
}

/// `v` grown to at least `n` entries, its first `n` returned with
/// whatever they held (no clearing: for planes whose every entry the
/// caller writes before reading it; no allocation once its capacity
/// suffices).
fn grown<T: Copy>(v: &mut Vec<T>, n: usize, x: T) -> &mut [T] {
    if v.len() < n {
        v.resize(n, x);
    }
    &mut v[..n]
}

/// The integral image of `iw` columns and `rows` rows in `v`, with its
/// first row and first column zero and the rest left for the caller to
/// write.
fn integral_plane<T: Copy>(v: &mut Vec<T>, iw: usize, rows: usize, zero: T) -> &mut [T] {
    let plane = grown(v, iw * rows, zero);
    plane[..iw.min(iw * rows)].fill(zero);
    for r in plane.chunks_exact_mut(iw.max(1)) {
        r[0] = zero;
    }
    plane
}

/// As [`key_frame`], into `out` (resized to the source's size, every pixel
/// written) with the working buffers of `scratch`; returns the key used
/// and the backdrop colour.
pub fn key_frame_into(
    src: &Source<'_>,
    p: &KeyParams,
    scratch: &mut KeyScratch,
    out: &mut RgbaImage,
) -> Result<(KeyColour, [u8; 3]), KeyError> {
    key_into(src, p, scratch, out, None).map(|(kc, bg, _)| (kc, bg))
}

/// Keys `src` as [`key_frame_into`] into a full frame kept in `scratch`
/// and returns the key, the backdrop colour and the keyed garment cropped
/// as [`crop_to_garment`] with `margin` (origin, crop). Since only the
/// keyer writes that frame, each call clears only the region the previous
/// one wrote and the crop scans only the new region: the output is the
/// same as `key_frame_into` followed by `crop_to_garment`.
pub fn key_and_crop(
    src: &Source<'_>,
    p: &KeyParams,
    scratch: &mut KeyScratch,
    margin: u32,
) -> Result<(KeyColour, [u8; 3], [i32; 2], RgbaImage), KeyError> {
    let mut frame = std::mem::replace(&mut scratch.frame, RgbaImage::new(0, 0));
    let dirty = scratch.frame_dirty.take();
    let keyed = key_into(src, p, scratch, &mut frame, dirty);
    let out = keyed.map(|(kc, bg, reg)| {
        scratch.frame_dirty = Some(reg);
        let (origin, crop) = crop_within(&frame, margin, reg);
        (kc, bg, origin, crop)
    });
    scratch.frame = frame;
    out
}

/// [`key_frame_into`], with `dirty` the region outside which `out` is
/// already zero when it has the source's size (`None`: clear it all);
/// also returns the region outside which the output is zero.
fn key_into(
    src: &Source<'_>,
    p: &KeyParams,
    scratch: &mut KeyScratch,
    out: &mut RgbaImage,
    dirty: Option<Region>,
) -> Result<(KeyColour, [u8; 3], Region), KeyError> {
    let (kc, bg) = estimate_backdrop_with(src, p, scratch)?;
    let (w, h) = (src.width as usize, src.height as usize);
    let n = w * h;
    let kb = strength(bg, kc).max(1) as f32;
    // The backdrop's strength per level of its key channel, and the
    // darkest key channel the shadow key applies to.
    let kb_rel = kb / f32::from(bg[kc].max(1));
    let shadow_from = if p.shadow_level > 0.0 {
        (p.shadow_level * f32::from(bg[kc])).max(1.0)
    } else {
        f32::INFINITY
    };
    let (o1, o2) = others(kc);
    if out.width != src.width || out.height != src.height {
        *out = RgbaImage::new(src.width, src.height);
    } else if let Some(d) = dirty {
        for y in d.y0..d.y1.min(h) {
            let x1 = d.x1.min(w);
            if d.x0 < x1 {
                out.data[(y * w + d.x0) * 4..(y * w + x1) * 4].fill(0);
            }
        }
    } else {
        out.data.fill(0);
    }

    // 2. Raw alpha, and the region holding all of it (later passes only
    // visit that region, padded by the windows' reach).
    // Every entry is written below: no clearing.
    scratch.alpha.resize(n, 0f32);
    let alpha = &mut scratch.alpha[..n];
    let (mut bx0, mut by0, mut bx1, mut by1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    let KeyScratch { ks, levels, .. } = scratch;
    let ks = refill(ks, w, 0f32);
    let levels = refill(levels, w, 0f32);
    for (y, arow) in alpha.chunks_exact_mut(w.max(1)).enumerate() {
        // The row's key strength and key-channel level, then alpha in
        // branch-free lanes (the same operations, pixel by pixel).
        let srow = &src.data[y * w * src.channels..(y + 1) * w * src.channels];
        match (src.channels, kc) {
            (3, 2) => strength_row::<3, 2>(srow, ks, levels),
            (3, 1) => strength_row::<3, 1>(srow, ks, levels),
            (3, _) => strength_row::<3, 0>(srow, ks, levels),
            (_, 2) => strength_row::<4, 2>(srow, ks, levels),
            (_, 1) => strength_row::<4, 1>(srow, ks, levels),
            _ => strength_row::<4, 0>(srow, ks, levels),
        }
        for ((a, &k), &level) in arow.iter_mut().zip(ks.iter()).zip(levels.iter()) {
            let plain = (1.0 - k / kb).clamp(0.0, 1.0);
            let shadow = (1.0 - k / (level * kb_rel)).clamp(0.0, 1.0);
            let v = if level >= shadow_from && k > 0.0 {
                plain.min(shadow)
            } else {
                plain
            };
            *a = if v < p.black_clip {
                0.0
            } else if v > p.white_clip {
                1.0
            } else {
                v
            };
        }
        if let Some(first) = arow.iter().position(|&a| a > 0.0) {
            let last = arow.iter().rposition(|&a| a > 0.0).unwrap_or(first);
            bx0 = bx0.min(first);
            bx1 = bx1.max(last + 1);
            by0 = by0.min(y);
            by1 = by1.max(y + 1);
        }
    }
    let key = if kc == 2 {
        KeyColour::Blue
    } else {
        KeyColour::Green
    };
    if bx0 == usize::MAX {
        let none = Region {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0,
        };
        return Ok((key, bg, none));
    }
    let pad = (p.edge_radius_px.max(p.spill_px + 3) + 1) as usize;
    let reg = Region {
        x0: bx0.saturating_sub(pad),
        y0: by0.saturating_sub(pad),
        x1: (bx1 + pad).min(w),
        y1: (by1 + pad).min(h),
    };

    // 3. Integral images of the core (opaque) pixels' colours and count,
    // over the region (local coordinates).
    let (rw, rh) = (reg.x1 - reg.x0, reg.y1 - reg.y0);
    let iw = rw + 1;
    // Every entry past the first row and column is written below.
    let integ = integral_plane(&mut scratch.integ, iw, rh + 1, [0u32; 4]);
    for y in 0..rh {
        let mut row = [0u32; 4];
        for x in 0..rw {
            let i = (reg.y0 + y) * w + reg.x0 + x;
            if alpha[i] >= 1.0 {
                let c = src.rgb(i);
                row[0] += c[0] as u32;
                row[1] += c[1] as u32;
                row[2] += c[2] as u32;
                row[3] += 1;
            }
            let up = integ[y * iw + x + 1];
            integ[(y + 1) * iw + x + 1] = [
                up[0] + row[0],
                up[1] + row[1],
                up[2] + row[2],
                up[3] + row[3],
            ];
        }
    }
    let r = p.edge_radius_px as usize;
    // (x, y) in image coordinates inside the region.
    let core_mean = |x: usize, y: usize| -> Option<[f32; 3]> {
        let (x, y) = (x - reg.x0, y - reg.y0);
        let (x0, y0) = (x.saturating_sub(r), y.saturating_sub(r));
        let (x1, y1) = ((x + r + 1).min(rw), (y + r + 1).min(rh));
        let s = |xx: usize, yy: usize| integ[yy * iw + xx];
        let (a, b, c, d) = (s(x1, y1), s(x0, y1), s(x1, y0), s(x0, y0));
        let cnt = a[3] + d[3] - b[3] - c[3];
        if cnt == 0 {
            return None;
        }
        let m = |k: usize| (a[k] + d[k] - b[k] - c[k]) as f32 / cnt as f32;
        Some([m(0), m(1), m(2)])
    };

    // 3-4. Refine edge alpha, unmix the backdrop, suppress spill.
    let bgf = [bg[0] as f32, bg[1] as f32, bg[2] as f32];
    let min_sep2 = p.min_colour_separation * p.min_colour_separation;
    for y in reg.y0..reg.y1 {
        for x in reg.x0..reg.x1 {
            let i = y * w + x;
            let c = src.rgb(i);
            let mut a = alpha[i];
            if a <= 0.0 {
                continue;
            }
            let cf = [c[0] as f32, c[1] as f32, c[2] as f32];
            let px = &mut out.data[i * 4..i * 4 + 4];
            if a >= 1.0 {
                px.copy_from_slice(&[c[0], c[1], c[2], 255]);
                continue;
            }
            let f = core_mean(x, y);
            if f.is_none() && a < p.isolated_min {
                // Faint matte far from any opaque garment: a bodysuit or
                // backdrop shade, not a garment edge.
                alpha[i] = 0.0;
                continue;
            }
            if let Some(f) = f {
                let (d1, d2) = (f[o1] - bgf[o1], f[o2] - bgf[o2]);
                let sep2 = d1 * d1 + d2 * d2;
                if sep2 >= min_sep2 {
                    let num = (cf[o1] - bgf[o1]) * d1 + (cf[o2] - bgf[o2]) * d2;
                    a = (num / sep2).clamp(0.0, 1.0);
                    if a < p.black_clip {
                        a = 0.0;
                    } else if a > p.white_clip {
                        a = 1.0;
                    }
                }
            }
            alpha[i] = a;
            if a <= 0.0 {
                continue;
            }
            let a8 = (a * 255.0 + 0.5) as u8;
            for k in 0..3 {
                let pm = (cf[k] - (1.0 - a) * bgf[k]).clamp(0.0, 255.0 * a);
                px[k] = ((pm + 0.5) as u8).min(a8);
            }
            px[3] = a8;
        }
    }

    // 4b. Spill suppression on the rim.
    suppress_spill(out, kc, p.spill_px as usize, reg, scratch);

    // 5. Speckles and holes.
    remove_thin_strands(
        out,
        p.thin_px as usize,
        reg,
        &mut scratch.masks,
        &mut scratch.cols,
    );
    clean_up(out, src, p, reg, scratch);
    Ok((key, bg, reg))
}

/// Applies a mask (8-bit grey, 255 = garment) instead of keying:
/// premultiplies the source by it.
pub fn apply_mask(src: &Source<'_>, mask: &[u8]) -> Result<RgbaImage, KeyError> {
    src.check()?;
    let n = src.width as usize * src.height as usize;
    if mask.len() != n {
        return Err(KeyError::BadBuffer {
            width: src.width,
            height: src.height,
            channels: 1,
            len: mask.len(),
        });
    }
    let mut out = RgbaImage::new(src.width, src.height);
    for (i, &a) in mask.iter().enumerate() {
        let c = src.rgb(i);
        let m = |v: u8| ((v as u32 * a as u32 + 127) / 255) as u8;
        out.data[i * 4..i * 4 + 4].copy_from_slice(&[m(c[0]), m(c[1]), m(c[2]), a]);
    }
    Ok(out)
}

/// The bounding box of non-zero alpha grown by `margin` and clamped to the
/// image, as (origin, cropped copy). An all-transparent image gives an empty
/// crop at (0, 0).
pub fn crop_to_garment(img: &RgbaImage, margin: u32) -> ([i32; 2], RgbaImage) {
    let all = Region {
        x0: 0,
        y0: 0,
        x1: img.width as usize,
        y1: img.height as usize,
    };
    crop_within(img, margin, all)
}

/// [`crop_to_garment`] of an image whose alpha is zero outside `reg`
/// (only `reg` is scanned).
fn crop_within(img: &RgbaImage, margin: u32, reg: Region) -> ([i32; 2], RgbaImage) {
    let (w, h) = (img.width as usize, img.height as usize);
    let (rx0, rx1) = (reg.x0.min(w), reg.x1.min(w));
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for y in reg.y0..reg.y1.min(h) {
        if rx0 >= rx1 {
            break;
        }
        let row = &img.data[(y * w + rx0) * 4..(y * w + rx1) * 4];
        let first = row.chunks_exact(4).position(|p| p[3] != 0);
        if let Some(f) = first {
            let last = row.chunks_exact(4).rposition(|p| p[3] != 0).unwrap_or(f);
            x0 = x0.min(rx0 + f);
            x1 = x1.max(rx0 + last + 1);
            y0 = y0.min(y);
            y1 = y + 1;
        }
    }
    if x0 == usize::MAX {
        return ([0, 0], RgbaImage::new(0, 0));
    }
    let m = margin as usize;
    let (x0, y0) = (x0.saturating_sub(m), y0.saturating_sub(m));
    let (x1, y1) = ((x1 + m).min(w), (y1 + m).min(h));
    let (cw, ch) = (x1 - x0, y1 - y0);
    let mut out = RgbaImage::new(cw as u32, ch as u32);
    for y in 0..ch {
        let s = ((y0 + y) * w + x0) * 4;
        out.data[y * cw * 4..(y + 1) * cw * 4].copy_from_slice(&img.data[s..s + cw * 4]);
    }
    ([x0 as i32, y0 as i32], out)
}

#[cfg(test)]
mod tests;
