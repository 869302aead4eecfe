//! The garment renderer the pipeline calls once per frame: placement, MLS
//! grid and one resampling pass from a database frame into an output-size
//! garment layer.
//!
//! ```text
//! frame.joints_2d --Placement::fit--> scale, translate
//!        + shopper_2d --ControlPoints--> MLS backward grid (output -> crop)
//!        --Resampler--> GarmentLayer (output size, transparent outside bbox)
//! ```
//!
//! Invariants: [`GarmentRenderer::new`] allocates the grid and the row
//! scratch for the output size; [`GarmentRenderer::render`] allocates
//! nothing (unless handed a layer of another size, which it resizes once).
//! A layer is transparent everywhere outside its `bbox`, which is the
//! resampler's ink box (the grid cells that can reach a non-zero garment
//! byte), usually well inside the resampling box ([`RenderInfo::sampled`]),
//! so compositing touches fewer pixels. `render` writes only the new ink
//! box ([`Resampler::resample_ink`]) and clears the part of the previous
//! one outside it, so a layer can be reused frame after frame and the
//! zeros around the garment are not rewritten every frame. The crop's
//! block occupancy comes with the frame (`GarmentFrame::occupancy`, kept
//! by the database per frame) instead of a scan of the crop per render.
//! Bad joints (NaN, not tracked, no shoulders)
//! never panic: the layer comes back empty and [`RenderInfo::placed`] is
//! false.

use crate::util::param::ParamError;
use serde::Deserialize;

use super::mls::{ControlMask, ControlPoints, GridMap, LIMB_BONES, MlsParams, deform};
use super::placement::Placement;
use super::simd::SimdLevel;
use super::warp::{Resampler, preferred_level};
use super::{RgbaImage, RgbaView};
use crate::imaging::garment_frame::GarmentFrame;
use crate::skeleton::{JOINT_COUNT, JointState};

/// Renderer settings.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderParams {
    pub mls: MlsParams,
    /// Highest SIMD level to use (`None`: what the CPU has). Can only lower.
    pub max_simd: Option<SimdLevel>,
}

impl RenderParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.mls.validate().map_err(|e| e.within("mls"))
    }
}

/// An output-size premultiplied garment layer and the box it occupies;
/// every pixel outside `bbox` is transparent.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GarmentLayer {
    pub image: RgbaImage,
    /// `[x0, y0, x1, y1)` in output pixels; empty when `x0 >= x1`.
    pub bbox: [u32; 4],
}

impl GarmentLayer {
    /// A transparent layer.
    pub fn new(width: u32, height: u32) -> GarmentLayer {
        GarmentLayer {
            image: RgbaImage::new(width, height),
            bbox: [0; 4],
        }
    }

    /// True when nothing is drawn.
    pub fn is_empty(&self) -> bool {
        self.bbox[0] >= self.bbox[2] || self.bbox[1] >= self.bbox[3]
    }

    /// Makes the layer transparent (clears only its box).
    pub fn clear(&mut self) {
        clear_box(&mut self.image, self.bbox);
        self.bbox = [0; 4];
    }
}

/// Union of two boxes (an empty box is ignored).
pub fn union_box(a: [u32; 4], b: [u32; 4]) -> [u32; 4] {
    let empty = |r: [u32; 4]| r[0] >= r[2] || r[1] >= r[3];
    match (empty(a), empty(b)) {
        (true, _) => b,
        (_, true) => a,
        _ => [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[2].max(b[2]),
            a[3].max(b[3]),
        ],
    }
}

fn clear_box(img: &mut RgbaImage, b: [u32; 4]) {
    let x1 = b[2].min(img.width);
    let y1 = b[3].min(img.height);
    if b[0] >= x1 || b[1] >= y1 {
        return;
    }
    let stride = img.stride();
    for y in b[1]..y1 {
        let s = y as usize * stride;
        img.data[s + b[0] as usize * 4..s + x1 as usize * 4].fill(0);
    }
}

/// Clears the part of box `old` outside box `keep`.
fn clear_outside(img: &mut RgbaImage, old: [u32; 4], keep: [u32; 4]) {
    let x1 = old[2].min(img.width);
    let y1 = old[3].min(img.height);
    if old[0] >= x1 || old[1] >= y1 {
        return;
    }
    if keep[0] >= keep[2] || keep[1] >= keep[3] {
        clear_box(img, old);
        return;
    }
    let stride = img.stride();
    for y in old[1]..y1 {
        let s = y as usize * stride;
        let row = &mut img.data[s + old[0] as usize * 4..s + x1 as usize * 4];
        if y < keep[1] || y >= keep[3] {
            row.fill(0);
            continue;
        }
        // Columns of `old` left of and right of `keep`.
        let a = keep[0].clamp(old[0], x1) - old[0];
        let b = keep[2].clamp(old[0], x1) - old[0];
        row[..a as usize * 4].fill(0);
        row[b as usize * 4..].fill(0);
    }
}

/// What one `render` did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RenderInfo {
    /// False when the placement failed (no usable shoulders, implausible
    /// scale): the layer is empty.
    pub placed: bool,
    /// Placement: output = scale * capture + translate.
    pub translate: [f32; 2],
    pub scale: f32,
    /// The layer's box `[x0, y0, x1, y1)`: outside it the layer is
    /// transparent (the cells that can reach a non-zero garment byte).
    pub bbox: [u32; 4],
    /// The box the resampler filled (`bbox` lies inside it; empty when
    /// nothing was drawn).
    pub sampled: [u32; 4],
    /// Control points the MLS used.
    pub control_points: u32,
    /// Grid evaluations needed (more than 1 when the garment reached the
    /// edge of the first box estimate).
    pub grid_builds: u32,
    /// Grid cells the MLS map folded and the fix-up mended (the last
    /// grid build's; see `mls::fold`): the screen never shows a fold.
    pub folds: u32,
    /// Folded cells left after the fix-up (0 unless the placement is
    /// degenerate).
    pub folds_left: u32,
}

/// Places and warps garment frames onto the shopper.
#[derive(Clone, Debug)]
pub struct GarmentRenderer {
    width: u32,
    height: u32,
    params: RenderParams,
    mask: ControlMask,
    grid: GridMap,
    resampler: Resampler,
}

/// Samples per side of the crop outline for the forward box estimate.
const OUTLINE_SAMPLES: u32 = 8;

/// Padding of the forward box estimate, in grid cells and as a fraction of
/// its size. Too little costs a second grid build (the box grows where the
/// garment touches it), too much grid nodes that are never sampled: with
/// two cells and 15 % the renderer evaluated 46 % more nodes than it
/// resampled on the bench pose.
const PAD_CELLS: f32 = 1.0;
const PAD: f32 = 0.05;

impl GarmentRenderer {
    /// A renderer for `out_w x out_h` layers. Allocates all scratch.
    pub fn new(out_w: u32, out_h: u32, params: &RenderParams) -> GarmentRenderer {
        let grid = GridMap::with_level(
            out_w,
            out_h,
            params.mls.grid_px,
            SimdLevel::capped(params.max_simd),
        );
        GarmentRenderer {
            width: out_w,
            height: out_h,
            params: *params,
            mask: ControlMask::default(),
            grid,
            resampler: Resampler::for_output(
                out_w,
                out_h,
                params.mls.grid_px,
                preferred_level(SimdLevel::capped(params.max_simd)),
            ),
        }
    }

    /// Output size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The SIMD level of the resampling pass: the detected one lowered by
    /// `max_simd`, then by [`preferred_level`] (SSE4.1 rather than AVX2 on
    /// CPUs with 128-bit vector units), unless forced with `set_level`.
    pub fn level(&self) -> SimdLevel {
        self.resampler.level()
    }

    /// Forces a SIMD level (tests and benches); lowered to what the CPU has,
    /// not to [`preferred_level`].
    pub fn set_level(&mut self, level: SimdLevel) {
        self.grid.set_level(level);
        self.resampler =
            Resampler::for_output(self.width, self.height, self.params.mls.grid_px, level);
    }

    /// The control points the garment uses (see [`ControlMask`]; the
    /// pipeline sets it from [`limb_coverage`] at each garment load).
    pub fn set_control_mask(&mut self, mask: ControlMask) {
        self.mask = mask;
    }

    /// The control mask in use.
    pub fn control_mask(&self) -> ControlMask {
        self.mask
    }

    /// The grid of the last render (output pixel -> crop pixel).
    pub fn grid(&self) -> &GridMap {
        &self.grid
    }

    /// Renders `frame` onto the shopper whose joints, projected into the
    /// output image, are `shopper_2d` (see `placement::project_joints`),
    /// placed by the paper's fit of this frame alone.
    pub fn render(
        &mut self,
        frame: &GarmentFrame<'_>,
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
        layer: &mut GarmentLayer,
    ) -> RenderInfo {
        let pl = Placement::fit(
            &frame.joints_2d,
            &frame.skeleton.states,
            shopper_2d,
            shopper_states,
        );
        self.render_placed(frame, pl, shopper_2d, shopper_states, layer)
    }

    /// As [`GarmentRenderer::render`] with the placement given (the
    /// pipeline's steady [`super::placement::Placer`]); `None` draws
    /// nothing.
    pub fn render_placed(
        &mut self,
        frame: &GarmentFrame<'_>,
        placement: Option<Placement>,
        shopper_2d: &[[f32; 2]; JOINT_COUNT],
        shopper_states: &[JointState; JOINT_COUNT],
        layer: &mut GarmentLayer,
    ) -> RenderInfo {
        if layer.image.width != self.width || layer.image.height != self.height {
            layer.image.resize(self.width, self.height);
            layer.image.data.fill(0);
            layer.bbox = [0; 4];
        }
        // The previous drawing is cleared where the new one does not
        // overwrite it (the resampler writes its whole box).
        let old = layer.bbox;
        let src = &frame.pixels;
        if src.width == 0 || src.height == 0 {
            layer.clear();
            return RenderInfo::default();
        }
        let model_states = &frame.skeleton.states;
        let Some(pl) = placement else {
            layer.clear();
            return RenderInfo::default();
        };
        let mls = &self.params.mls;
        let cp = ControlPoints::from_joints_masked(
            shopper_2d,
            shopper_states,
            &frame.joints_2d,
            model_states,
            &pl,
            mls,
            &self.mask,
        );
        let mut est = self.forward_box(&cp, &pl, frame);
        let mut bbox = [0; 4];
        let mut sampled = [0; 4];
        let mut builds = 0;
        let mut folds = 0;
        let mut folds_left = 0;
        for _ in 0..3 {
            builds += 1;
            self.grid.build(est, &cp, mls, &pl, frame.origin);
            (folds, folds_left) = self.grid.unfold(&pl, frame.origin);
            bbox = self.tight_box(src, est);
            // Grow the estimate where the garment touches an edge that is
            // not the output's own border, and try again.
            let (w, h) = (est[2] - est[0], est[3] - est[1]);
            let grow = [
                bbox[0] == est[0] && est[0] > 0,
                bbox[1] == est[1] && est[1] > 0,
                bbox[2] == est[2] && est[2] < self.width,
                bbox[3] == est[3] && est[3] < self.height,
            ];
            if bbox[0] >= bbox[2] || !grow.iter().any(|&g| g) {
                break;
            }
            let (gw, gh) = (w / 4 + self.grid.cell, h / 4 + self.grid.cell);
            est = [
                if grow[0] {
                    est[0].saturating_sub(gw)
                } else {
                    est[0]
                },
                if grow[1] {
                    est[1].saturating_sub(gh)
                } else {
                    est[1]
                },
                if grow[2] {
                    (est[2] + gw).min(self.width)
                } else {
                    est[2]
                },
                if grow[3] {
                    (est[3] + gh).min(self.height)
                } else {
                    est[3]
                },
            ];
        }
        if bbox[0] < bbox[2] && bbox[1] < bbox[3] {
            let mut dst = layer.image.view_mut();
            let ink = self
                .resampler
                .resample_ink(src, frame.occupancy, &self.grid, bbox, &mut dst);
            // Outside the old ink box the layer is transparent already.
            clear_outside(&mut layer.image, old, ink);
            sampled = bbox;
            // Inside `bbox` but outside `ink` every pixel is transparent.
            bbox = ink;
            layer.bbox = ink;
        } else {
            layer.clear();
            bbox = [0; 4];
        }
        RenderInfo {
            placed: true,
            translate: pl.translate,
            scale: pl.scale,
            bbox,
            sampled,
            control_points: cp.n as u32,
            grid_builds: builds,
            folds,
            folds_left,
        }
    }

    /// Box estimate: the crop outline pushed through the placement and the
    /// forward MLS, padded, clipped to the output.
    fn forward_box(
        &self,
        cp: &ControlPoints,
        pl: &Placement,
        frame: &GarmentFrame<'_>,
    ) -> [u32; 4] {
        let fwd = cp.swapped();
        let (w, h) = (frame.pixels.width as f32, frame.pixels.height as f32);
        let o = [frame.origin[0] as f32 - 0.5, frame.origin[1] as f32 - 0.5];
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        let n = OUTLINE_SAMPLES;
        for k in 0..=n {
            let t = k as f32 / n as f32;
            for p in [
                [o[0] + t * w, o[1]],
                [o[0] + t * w, o[1] + h],
                [o[0], o[1] + t * h],
                [o[0] + w, o[1] + t * h],
            ] {
                let q = deform(
                    &fwd,
                    pl.apply(p),
                    self.params.mls.mode,
                    self.params.mls.alpha,
                );
                if q[0].is_finite() && q[1].is_finite() {
                    for a in 0..2 {
                        lo[a] = lo[a].min(q[a]);
                        hi[a] = hi[a].max(q[a]);
                    }
                }
            }
        }
        if lo[0] > hi[0] {
            return [0; 4];
        }
        // The forward map only approximates the inverse of the backward one
        // (they differ most far from the control points): pad so that one
        // grid evaluation usually suffices.
        let c = PAD_CELLS * self.grid.cell as f32;
        let (mx, my) = (c + PAD * (hi[0] - lo[0]), c + PAD * (hi[1] - lo[1]));
        let clip = |v: f32, max: u32| v.clamp(0.0, max as f32) as u32;
        [
            clip((lo[0] - mx).floor(), self.width),
            clip((lo[1] - my).floor(), self.height),
            clip((hi[0] + mx).ceil() + 1.0, self.width),
            clip((hi[1] + my).ceil() + 1.0, self.height),
        ]
    }

    /// The smallest union of grid cells inside `est` that can sample the
    /// crop: a cell whose four corners all lie beyond one edge of the crop
    /// cannot (bilinear interpolation stays inside their convex hull).
    fn tight_box(&self, src: &RgbaView<'_>, est: [u32; 4]) -> [u32; 4] {
        let g = &self.grid;
        let (w, h) = (src.width as f32, src.height as f32);
        let (mut b, mut any) = ([u32::MAX, u32::MAX, 0, 0], false);
        for j in 0..g.rows.saturating_sub(1) {
            for i in 0..g.cols.saturating_sub(1) {
                let c = [
                    g.node(i, j),
                    g.node(i + 1, j),
                    g.node(i, j + 1),
                    g.node(i + 1, j + 1),
                ];
                let out = c.iter().all(|p| p[0] <= -1.0)
                    || c.iter().all(|p| p[1] <= -1.0)
                    || c.iter().all(|p| p[0] >= w)
                    || c.iter().all(|p| p[1] >= h)
                    || c.iter().any(|p| !p[0].is_finite() || !p[1].is_finite());
                if out {
                    continue;
                }
                any = true;
                let x0 = g.x0 as u32 + i * g.cell;
                let y0 = g.y0 as u32 + j * g.cell;
                b[0] = b[0].min(x0);
                b[1] = b[1].min(y0);
                b[2] = b[2].max(x0 + g.cell + 1);
                b[3] = b[3].max(y0 + g.cell + 1);
            }
        }
        if !any {
            return [0; 4];
        }
        [
            b[0].max(est[0]),
            b[1].max(est[1]),
            b[2].min(est[2]),
            b[3].min(est[3]),
        ]
    }
}

/// Share of each [`LIMB_BONES`] bone of the model that lies on the
/// garment in `frame` (alpha at least one half at 9 points along the
/// bone), `None` when a joint of the bone is not usable.
pub fn limb_coverage(frame: &GarmentFrame<'_>) -> [Option<f32>; LIMB_BONES.len()] {
    let mut out = [None; LIMB_BONES.len()];
    let px = &frame.pixels;
    for (k, (a, b)) in LIMB_BONES.iter().enumerate() {
        let (ia, ib) = (a.index(), b.index());
        if !frame.skeleton.states[ia].is_usable() || !frame.skeleton.states[ib].is_usable() {
            continue;
        }
        let (pa, pb) = (frame.joints_2d[ia], frame.joints_2d[ib]);
        let mut on = 0;
        for t in 1..=9 {
            let t = t as f32 / 10.0;
            let x = pa[0] + t * (pb[0] - pa[0]) - frame.origin[0] as f32;
            let y = pa[1] + t * (pb[1] - pa[1]) - frame.origin[1] as f32;
            if x >= 0.0 && y >= 0.0 && (x as u32) < px.width && (y as u32) < px.height {
                let row = px.row(y as u32);
                on += (row[x as usize * 4 + 3] >= 128) as u32;
            }
        }
        out[k] = Some(on as f32 / 9.0);
    }
    out
}

/// The median of [`limb_coverage`] over `frames`, per bone.
pub fn median_coverage<'a>(
    frames: impl Iterator<Item = GarmentFrame<'a>>,
) -> [Option<f32>; LIMB_BONES.len()] {
    let mut all: Vec<[Option<f32>; LIMB_BONES.len()]> = frames.map(|f| limb_coverage(&f)).collect();
    let mut out = [None; LIMB_BONES.len()];
    for (k, o) in out.iter_mut().enumerate() {
        let mut v: Vec<f32> = all.iter_mut().filter_map(|c| c[k]).collect();
        if v.is_empty() {
            continue;
        }
        v.sort_by(f32::total_cmp);
        *o = Some(v[v.len() / 2]);
    }
    out
}
