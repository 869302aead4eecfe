//! Transitions between garment runs (the paper's Section 4, last step):
//! where the frame selection jumps from run A (..., A_n) to run B
//! (B_1, B_2, ...), the first K = 5 shown frames are interpolated:
//! `B'_k` from `B'_{k-1}` and `B_k`, with `B'_0 = A_n`, moving along the
//! optical flow from `A_n` to `B_1` (both already placed and warped to the
//! current shopper pose, so the residual motion is small), alpha included.
//!
//! With `t_k = k / K` the share of the way done after step k, step k covers
//! `s_k = (t_k - t_{k-1}) / (1 - t_{k-1}) = 1 / (K - k + 1)` of what is left,
//! `R = (1 - t_{k-1}) F` (F the flow A_n -> B_1, sampled at the output pixel):
//!
//! ```text
//! B'_k(x) = (1 - s_k) B'_{k-1}(x - s_k R(x)) + s_k B_k(x + (1 - s_k) R(x))
//! ```
//!
//! so `s_K = 1` and the K-th frame is exactly `B_K`. The cross-fade is the
//! same recursion with `F = 0`.
//!
//! The flow is computed at the flow settings' finest level only: `begin`
//! reduces the two layers' box straight to that resolution (luma averaged
//! over blocks of `2^finest_level` pixels, one pass over the layers) and
//! runs the pyramid from there, so no full-resolution grey image, pyramid
//! level or upsampled field is built to decide. The full-resolution flow
//! the steps sample is interpolated only once the flow is trusted.
//!
//! When is the flow trusted? At `begin`, the photometric residual of the
//! premultiplied RGBA layers (mean absolute difference over pixels where
//! either layer is not transparent, on a lattice of the flow's sample
//! spacing, `2^finest_level` pixels and at least 2) is measured with
//! the flow (bilinear from the coarse field), `|A(x) - B(x + F(x))|`, and
//! without, `|A(x) - B(x)|`. The
//! flow is used when it explains the change: the flow residual is at most
//! `max_residual_ratio` times the plain one, or below `residual_floor`
//! (levels out of 255; the layers already agree). Otherwise (a jump to a
//! pose the flow cannot follow, large occlusions) the transition falls back
//! to the cross-fade. One flow per transition, so the cost is bounded.
//!
//! Invariant: [`Transition::new`] allocates the flow, both ping-pong layers
//! and the row scratch for the output size; `begin` and `step` allocate
//! nothing.

use crate::util::param::ParamError;
use serde::Deserialize;

use super::flow::{DisFlow, FlowField, FlowParams, GrayView};
use super::garment_render::{GarmentLayer, union_box};
use super::simd::SimdLevel;
use super::warp::{self, COORD_FRAC_BITS, scalar as wscalar};
use super::{RgbaImage, RgbaView};

/// What transitions do.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransitionMode {
    /// Cut straight to the new run.
    Off,
    /// Blend without motion.
    Crossfade,
    /// Interpolate along optical flow (when it is unreliable: a cut, or a
    /// cross-fade with `untrusted_crossfade`).
    #[default]
    Flow,
}

/// Transition settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransitionParams {
    pub mode: TransitionMode,
    /// Interpolated frames K. Default 5 (the paper's).
    pub frames: u32,
    /// Flow settings (default: [`FlowParams::fast`]).
    pub flow: FlowParams,
    /// Flow is trusted when its residual is at most this share of the
    /// residual without motion. Default 0.7.
    pub max_residual_ratio: f32,
    /// ... or below this many levels (of 255). Default 2.
    pub residual_floor: f32,
    /// Pixels added around the two layers' boxes for the flow. Default 8.
    pub margin_px: u32,
    /// Flow mode, when the flow does not explain the change: cross-fade
    /// (true) or cut (false, the default). On real shoppers the unexplained
    /// jumps are between poses far apart, and their cross-fade is a
    /// translucent double image of two garments; a cut is one clean step.
    pub untrusted_crossfade: bool,
    /// Highest SIMD level (`None`: what the CPU has). Can only lower.
    pub max_simd: Option<SimdLevel>,
}

impl Default for TransitionParams {
    fn default() -> Self {
        TransitionParams {
            mode: TransitionMode::Flow,
            frames: 5,
            flow: FlowParams::fast(),
            max_residual_ratio: 0.7,
            residual_floor: 2.0,
            margin_px: 8,
            untrusted_crossfade: false,
            max_simd: None,
        }
    }
}

impl TransitionParams {
    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=60).contains(&self.frames) {
            return Err(ParamError::new(
                "frames",
                format!("transition.frames = {}: must be 1..=60", self.frames),
            ));
        }
        if !(self.max_residual_ratio.is_finite() && self.max_residual_ratio > 0.0) {
            return Err(ParamError::new(
                "max_residual_ratio",
                "transition.max_residual_ratio must be > 0",
            ));
        }
        if !(self.residual_floor.is_finite() && self.residual_floor >= 0.0) {
            return Err(ParamError::new(
                "residual_floor",
                "transition.residual_floor must be >= 0",
            ));
        }
        self.flow.validate().map_err(|e| e.within("flow"))
    }
}

/// How a transition was started.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransitionKind {
    /// No transition (mode off, or both layers empty).
    Cut,
    Crossfade,
    Flow,
}

/// What `begin` measured and decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransitionStart {
    pub kind: TransitionKind,
    /// Mean residual with the flow and without motion (levels of 255);
    /// zero when no flow was computed.
    pub residual_flow: f32,
    pub residual_still: f32,
}

/// A running (or idle) transition.
#[derive(Debug)]
pub struct Transition {
    params: TransitionParams,
    width: u32,
    height: u32,
    level: SimdLevel,
    /// The flow runs on the layers reduced by `2^shift` (the flow settings'
    /// finest level), from its own level 0.
    shift: u32,
    flow: DisFlow,
    /// The two layers' boxes reduced to grey at the flow's resolution.
    gray_a: Vec<u8>,
    gray_b: Vec<u8>,
    /// Per reduced column, the luma sum of one block row; one row's luma.
    sums: Vec<u32>,
    luma: Vec<u16>,
    /// Per full-resolution column, the coarse field's bilinear taps.
    taps: Vec<(u32, u32, f32)>,
    /// Largest displacement of the trusted flow, whole pixels, plus the
    /// sampler's one-pixel reach: output pixels farther than this from
    /// every opaque-ish pixel of both layers stay transparent.
    reach: u32,
    /// Per row, the `[first, last + 1)` columns of non-zero pixels of the
    /// two layers a step samples (empty: `[u32::MAX, 0]`).
    spans: Vec<[u32; 2]>,
    /// `B'_{k-1}` and the buffer `B'_k` is written into.
    prev: GarmentLayer,
    next: GarmentLayer,
    /// Box the flow was computed on (`[x0, y0, x1, y1)`), empty for none.
    flow_box: [u32; 4],
    kind: TransitionKind,
    /// Steps done (k - 1 before step k).
    done: u32,
    /// The flow over `flow_box` in 1/256 px.
    fu: Vec<i32>,
    fv: Vec<i32>,
    coords_a: Vec<i32>,
    coords_b: Vec<i32>,
    row_a: Vec<u8>,
    row_b: Vec<u8>,
}

impl Transition {
    /// A transition engine for `w x h` layers.
    pub fn new(w: u32, h: u32, params: &TransitionParams) -> Transition {
        let mut fp = params.flow;
        fp.max_simd = match (fp.max_simd, params.max_simd) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let shift = fp.finest_level.min(31);
        fp.finest_level = 0;
        let (lw, lh) = ((w >> shift).max(1), (h >> shift).max(1));
        Transition {
            params: *params,
            width: w,
            height: h,
            level: SimdLevel::capped(params.max_simd),
            shift,
            flow: DisFlow::new(lw, lh, &fp),
            gray_a: vec![0; lw as usize * lh as usize],
            gray_b: vec![0; lw as usize * lh as usize],
            sums: vec![0; lw as usize],
            luma: vec![0; w as usize],
            taps: vec![(0, 0, 0.0); w as usize],
            reach: 0,
            spans: vec![[u32::MAX, 0]; h as usize],
            prev: GarmentLayer::new(w, h),
            next: GarmentLayer::new(w, h),
            flow_box: [0; 4],
            kind: TransitionKind::Cut,
            done: 0,
            fu: vec![0; w as usize * h as usize],
            fv: vec![0; w as usize * h as usize],
            coords_a: vec![0; w as usize * 2],
            coords_b: vec![0; w as usize * 2],
            row_a: vec![0; w as usize * 4],
            row_b: vec![0; w as usize * 4],
        }
    }

    /// The SIMD levels of the sampling and of the optical flow.
    pub fn levels(&self) -> (SimdLevel, SimdLevel) {
        (self.level, self.flow.level())
    }

    /// Forces a SIMD level for the sampling (tests, benches).
    pub fn set_level(&mut self, level: SimdLevel) {
        self.level = level.min(SimdLevel::detect());
        self.flow.set_level(level);
    }

    /// True while interpolated frames remain.
    pub fn is_active(&self) -> bool {
        self.kind != TransitionKind::Cut && self.done < self.params.frames
    }

    /// The kind of the current (or last) transition.
    pub fn kind(&self) -> TransitionKind {
        self.kind
    }

    /// Abandons a running transition (e.g. on a garment switch).
    pub fn cancel(&mut self) {
        self.kind = TransitionKind::Cut;
    }

    /// Starts a transition from `outgoing` (A_n) to `incoming` (B_1), both
    /// rendered at the current pose. Layers of another size than `new`'s
    /// cut straight to the new run.
    pub fn begin(&mut self, outgoing: &GarmentLayer, incoming: &GarmentLayer) -> TransitionStart {
        let cut = TransitionStart {
            kind: TransitionKind::Cut,
            residual_flow: 0.0,
            residual_still: 0.0,
        };
        self.done = 0;
        self.kind = TransitionKind::Cut;
        self.flow_box = [0; 4];
        let sized = |l: &GarmentLayer| l.image.width == self.width && l.image.height == self.height;
        if self.params.mode == TransitionMode::Off || !sized(outgoing) || !sized(incoming) {
            return cut;
        }
        let work = union_box(outgoing.bbox, incoming.bbox);
        if work[0] >= work[2] || work[1] >= work[3] {
            return cut;
        }
        // B'_0 = A_n.
        self.prev.clear();
        copy_box(&outgoing.image, &mut self.prev.image, outgoing.bbox);
        self.prev.bbox = outgoing.bbox;
        self.kind = TransitionKind::Crossfade;
        let mut start = TransitionStart {
            kind: TransitionKind::Crossfade,
            residual_flow: 0.0,
            residual_still: 0.0,
        };
        if self.params.mode != TransitionMode::Flow {
            return start;
        }
        let m = self.params.margin_px;
        let fb = [
            work[0].saturating_sub(m),
            work[1].saturating_sub(m),
            (work[2] + m).min(self.width),
            (work[3] + m).min(self.height),
        ];
        let sh = self.shift;
        let (lw, lh) = ((fb[2] - fb[0]) >> sh, (fb[3] - fb[1]) >> sh);
        if lw < 8 || lh < 8 {
            // Too small a box for the pyramid: no motion to follow.
            return self.untrusted(start);
        }
        let nl = lw as usize * lh as usize;
        let (sums, luma) = (&mut self.sums, &mut self.luma);
        reduce_gray(&outgoing.image, fb, sh, sums, luma, &mut self.gray_a[..nl]);
        reduce_gray(&incoming.image, fb, sh, sums, luma, &mut self.gray_b[..nl]);
        let ga = GrayView {
            width: lw,
            height: lh,
            stride: lw as usize,
            data: &self.gray_a[..nl],
        };
        let gb = GrayView {
            data: &self.gray_b[..nl],
            ..ga
        };
        if self.flow.compute(&ga, &gb).is_err() {
            return self.untrusted(start);
        }
        self.flow_box = fb;
        let a = sub_view(&outgoing.image, fb);
        let b = sub_view(&incoming.image, fb);
        let f = self.flow.flow();
        fill_taps(sh, f.width as usize, &mut self.taps[..a.width as usize]);
        let (rf, rs) = residuals(f, sh, &self.taps, &a, &b);
        start.residual_flow = rf;
        start.residual_still = rs;
        if rf <= self.params.max_residual_ratio * rs || rf <= self.params.residual_floor {
            self.kind = TransitionKind::Flow;
            start.kind = TransitionKind::Flow;
            let (fw, fh) = (a.width as usize, a.height as usize);
            let most = upsample_fixed(f, sh, &self.taps, fw, fh, &mut self.fu, &mut self.fv);
            self.reach = (most as u32).div_ceil(256) + 1;
            start
        } else {
            self.flow_box = [0; 4];
            self.untrusted(start)
        }
    }

    /// The flow did not explain the change: cross-fade or cut.
    fn untrusted(&mut self, start: TransitionStart) -> TransitionStart {
        if self.params.untrusted_crossfade {
            return start;
        }
        self.kind = TransitionKind::Cut;
        TransitionStart {
            kind: TransitionKind::Cut,
            ..start
        }
    }

    /// Produces the next shown frame from `incoming_k` (B_k rendered at the
    /// current pose) into `out`. Returns true while more interpolated frames
    /// follow; after the K-th step (and whenever no transition runs) `out`
    /// is a copy of `incoming_k`.
    pub fn step(&mut self, incoming_k: &GarmentLayer, out: &mut GarmentLayer) -> bool {
        if out.image.width != self.width || out.image.height != self.height {
            out.image.resize(self.width, self.height);
            out.image.data.fill(0);
            out.bbox = [0; 4];
        }
        let sized = incoming_k.image.width == self.width && incoming_k.image.height == self.height;
        if !self.is_active() || !sized {
            self.kind = TransitionKind::Cut;
            out.clear();
            if sized {
                copy_box(&incoming_k.image, &mut out.image, incoming_k.bbox);
                out.bbox = incoming_k.bbox;
            }
            return false;
        }
        let k = self.done + 1;
        let kk = self.params.frames;
        let t_prev = (k - 1) as f32 / kk as f32;
        let s = 1.0 / (kk - k + 1) as f32;
        let s8 = (s * 256.0).round() as u32;
        let rem = 1.0 - t_prev;
        let work = union_box(self.prev.bbox, incoming_k.bbox);
        // Only what lies outside the new box is cleared up front; inside it,
        // each row is written whole (samples or zeros), into `next` and,
        // while it is in cache, into `out`.
        clear_outside(&mut self.next.image, self.next.bbox, work);
        clear_outside(&mut out.image, out.bbox, work);
        let (w0, w1) = (work[0], work[2]);
        let fb = self.flow_box;
        let fbw = (fb[2] - fb[0]) as usize;
        let ka = (s * rem * 65536.0 + 0.5) as i64;
        let kb = ((1.0 - s) * rem * 65536.0 + 0.5) as i64;
        let prev_view = self.prev.image.view();
        let inc_view = incoming_k.image.view();
        let stride = self.next.image.stride();
        let is_flow = self.kind == TransitionKind::Flow;
        let last = s8 >= 256;
        if is_flow && !last {
            let (prev, inc) = (&self.prev, incoming_k);
            for y in work[1]..work[3] {
                let a = alpha_span(&prev.image, prev.bbox, y);
                let b = alpha_span(&inc.image, inc.bbox, y);
                self.spans[y as usize] = [a[0].min(b[0]), a[1].max(b[1])];
            }
        }
        let reach = self.reach;
        for y in work[1]..work[3] {
            let o = y as usize * stride;
            let (ws, we) = (o + w0 as usize * 4, o + w1 as usize * 4);
            let next_row = &mut self.next.image.data[ws..we];
            if last {
                // `s = 1`: the incoming layer sampled at pixel centres,
                // weighted 1 (the mix gives it exactly): a copy.
                next_row.copy_from_slice(&inc_view.data[ws..we]);
                out.image.data[ws..we].copy_from_slice(next_row);
                continue;
            }
            if !is_flow {
                // Zero motion: sampling at pixel centres is the identity.
                mix_row(
                    &prev_view.data[ws..we],
                    &inc_view.data[ws..we],
                    s8,
                    next_row,
                );
                out.image.data[ws..we].copy_from_slice(next_row);
                continue;
            }
            // The columns whose samples can reach a non-transparent pixel
            // of either layer; the rest of the row stays transparent.
            let (r0, r1) = (
                y.saturating_sub(reach).max(work[1]),
                (y + reach + 1).min(work[3]),
            );
            let mut span = [u32::MAX, 0u32];
            for sp in &self.spans[r0 as usize..r1 as usize] {
                span = [span[0].min(sp[0]), span[1].max(sp[1])];
            }
            let (x0, x1) = (
                span[0].saturating_sub(reach).max(w0),
                (span[1] + reach).min(w1),
            );
            if span[0] >= span[1] || x0 >= x1 {
                next_row.fill(0);
                out.image.data[ws..we].fill(0);
                continue;
            }
            let n = (x1 - x0) as usize;
            let yf = (y as i32) << COORD_FRAC_BITS;
            let flow_row = y >= fb[1] && y < fb[3];
            let (lo, hi) = if flow_row {
                (x0.max(fb[0]), x1.min(fb[2]))
            } else {
                (x1, x1)
            };
            let row = (y.max(fb[1]) - fb[1]) as usize * fbw;
            for (j, x) in (x0..x1).enumerate() {
                let xf = (x as i32) << COORD_FRAC_BITS;
                let (mut ax, mut ay, mut bx, mut by) = (xf, yf, xf, yf);
                if x >= lo && x < hi {
                    // Flow in 1/256 px times a 16-bit factor, >> 8: 16.16.
                    let q = row + (x - fb[0]) as usize;
                    let (u, v) = (self.fu[q] as i64, self.fv[q] as i64);
                    ax -= ((u * ka) >> 8) as i32;
                    ay -= ((v * ka) >> 8) as i32;
                    bx += ((u * kb) >> 8) as i32;
                    by += ((v * kb) >> 8) as i32;
                }
                self.coords_a[2 * j] = ax;
                self.coords_a[2 * j + 1] = ay;
                self.coords_b[2 * j] = bx;
                self.coords_b[2 * j + 1] = by;
            }
            warp::sample_row(
                self.level,
                &prev_view,
                &self.coords_a[..2 * n],
                &mut self.row_a[..4 * n],
            );
            warp::sample_row(
                self.level,
                &inc_view,
                &self.coords_b[..2 * n],
                &mut self.row_b[..4 * n],
            );
            let (a, b) = (((x0 - w0) * 4) as usize, ((x1 - w0) * 4) as usize);
            next_row[..a].fill(0);
            next_row[b..].fill(0);
            mix_row(
                &self.row_a[..4 * n],
                &self.row_b[..4 * n],
                s8,
                &mut next_row[a..b],
            );
            out.image.data[ws..we].copy_from_slice(next_row);
        }
        self.next.bbox = work;
        std::mem::swap(&mut self.prev, &mut self.next);
        self.done = k;
        out.bbox = work;
        self.is_active()
    }
}

/// For each full-resolution column `x` of `taps`, where it sits on an
/// axis of `n` samples of a field reduced by `2^shift`: the two samples
/// around it and the weight of the second (clamped to the edge samples).
fn fill_taps(shift: u32, n: usize, taps: &mut [(u32, u32, f32)]) {
    for (p, t) in taps.iter_mut().enumerate() {
        *t = tap(p as u32, shift, n);
    }
}

#[inline(always)]
fn tap(p: u32, shift: u32, n: usize) -> (u32, u32, f32) {
    let inv = 1.0 / (1u32 << shift) as f32;
    let c = ((p as f32 + 0.5) * inv - 0.5).clamp(0.0, (n - 1) as f32);
    let i0 = (c as usize).min(n.saturating_sub(2));
    (i0 as u32, (i0 + 1).min(n - 1) as u32, c - i0 as f32)
}

/// One row of the coarse field `f`, interpolated at full-resolution row
/// `y`: the two source rows and the weight of the second.
#[inline(always)]
fn row_taps(f: &FlowField, shift: u32, y: u32) -> ([&[f32]; 4], f32) {
    let fw = f.width as usize;
    let (y0, y1, ty) = tap(y, shift, f.height as usize);
    let (y0, y1) = (y0 as usize * fw, y1 as usize * fw);
    (
        [
            &f.u[y0..y0 + fw],
            &f.u[y1..y1 + fw],
            &f.v[y0..y0 + fw],
            &f.v[y1..y1 + fw],
        ],
        ty,
    )
}

/// The field at a column of `taps`, from the rows of [`row_taps`], in
/// full-resolution pixels.
#[inline(always)]
fn flow_at(rows: &[&[f32]; 4], ty: f32, t: (u32, u32, f32), k: f32) -> [f32; 2] {
    let (x0, x1, tx) = (t.0 as usize, t.1 as usize, t.2);
    let bil = |r0: &[f32], r1: &[f32]| {
        let a = r0[x0] + tx * (r0[x1] - r0[x0]);
        let b = r1[x0] + tx * (r1[x1] - r1[x0]);
        k * (a + ty * (b - a))
    };
    [bil(rows[0], rows[1]), bil(rows[2], rows[3])]
}

/// Mean absolute residual of `a` against `b` moved by the flow and
/// unmoved, over the pixels of a lattice of the flow's sample spacing
/// (`2^shift` pixels, at least 2) where either layer is not transparent
/// (levels of 255; zero when there are none).
fn residuals(
    f: &FlowField,
    shift: u32,
    taps: &[(u32, u32, f32)],
    a: &RgbaView<'_>,
    b: &RgbaView<'_>,
) -> (f32, f32) {
    let (mut rf, mut rs, mut n) = (0u64, 0u64, 0u64);
    let one = (1i32 << COORD_FRAC_BITS) as f32;
    let k = (1u32 << shift) as f32;
    let every = (1usize << shift).max(2);
    for y in (0..a.height).step_by(every) {
        let (rows, ty) = row_taps(f, shift, y);
        let o = y as usize * a.stride;
        let ra = &a.data[o..o + a.width as usize * 4];
        let rb = &b.data[o..o + a.width as usize * 4];
        for x in (0..a.width as usize).step_by(every) {
            let (pa, pb) = (&ra[x * 4..x * 4 + 4], &rb[x * 4..x * 4 + 4]);
            if pa[3] == 0 && pb[3] == 0 {
                continue;
            }
            let [u, v] = flow_at(&rows, ty, taps[x], k);
            let q = wscalar::sample_px(b, fixed(x as f32 + u, one), fixed(y as f32 + v, one));
            for c in 0..4 {
                rf += (pa[c] as i32 - q[c] as i32).unsigned_abs() as u64;
                rs += (pa[c] as i32 - pb[c] as i32).unsigned_abs() as u64;
            }
            n += 4;
        }
    }
    if n == 0 {
        return (0.0, 0.0);
    }
    (rf as f32 / n as f32, rs as f32 / n as f32)
}

/// The coarse field `f` interpolated to `w x h` full-resolution pixels in
/// 1/256 px (rows packed), clamped to the sampler's coordinate range;
/// returns the largest magnitude of a component written.
fn upsample_fixed(
    f: &FlowField,
    shift: u32,
    taps: &[(u32, u32, f32)],
    w: usize,
    h: usize,
    fu: &mut [i32],
    fv: &mut [i32],
) -> i32 {
    let to = |v: f32| (v.clamp(-warp::COORD_LIMIT_PX, warp::COORD_LIMIT_PX) * 256.0) as i32;
    let k = (1u32 << shift) as f32;
    let mut most = 0i32;
    for y in 0..h {
        let (rows, ty) = row_taps(f, shift, y as u32);
        let (ou, ov) = (&mut fu[y * w..(y + 1) * w], &mut fv[y * w..(y + 1) * w]);
        for ((u, v), &t) in ou.iter_mut().zip(ov.iter_mut()).zip(&taps[..w]) {
            let [a, b] = flow_at(&rows, ty, t, k);
            *u = to(a);
            *v = to(b);
            most = most.max(u.abs()).max(v.abs());
        }
    }
    most
}

/// The box `b` of `img` reduced to grey at `2^shift` times less resolution:
/// the integer luma of `flow::rgba_to_gray` averaged over each whole block
/// (rounded), `out` rows packed, partial blocks at the right and bottom
/// dropped (as the flow's pyramid drops odd rows and columns).
fn reduce_gray(
    img: &RgbaImage,
    b: [u32; 4],
    shift: u32,
    sums: &mut [u32],
    luma: &mut [u16],
    out: &mut [u8],
) {
    let stride = img.stride();
    let n = 1usize << shift;
    let (lw, lh) = (
        ((b[2] - b[0]) >> shift) as usize,
        ((b[3] - b[1]) >> shift) as usize,
    );
    let sums = &mut sums[..lw];
    let luma = &mut luma[..lw * n];
    let half = (n * n / 2) as u32;
    for y in 0..lh {
        sums.fill(0);
        for dy in 0..n {
            let s = (b[1] as usize + y * n + dy) * stride + b[0] as usize * 4;
            let row = &img.data[s..s + lw * n * 4];
            for (l, p) in luma.iter_mut().zip(row.chunks_exact(4)) {
                *l = ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32 + 128) >> 8) as u16;
            }
            for (sum, block) in sums.iter_mut().zip(luma.chunks_exact(n)) {
                *sum += block.iter().map(|&v| u32::from(v)).sum::<u32>();
            }
        }
        for (o, &sum) in out[y * lw..(y + 1) * lw].iter_mut().zip(sums.iter()) {
            *o = ((sum + half) >> (2 * shift)) as u8;
        }
    }
}

/// The `[first, last + 1)` columns of row `y` with a non-zero pixel, inside
/// the layer's box (`[u32::MAX, 0]` for none).
fn alpha_span(img: &RgbaImage, bbox: [u32; 4], y: u32) -> [u32; 2] {
    if y < bbox[1] || y >= bbox[3] || bbox[0] >= bbox[2] {
        return [u32::MAX, 0];
    }
    let o = y as usize * img.stride();
    let row = &img.data[o + bbox[0] as usize * 4..o + bbox[2] as usize * 4];
    let lit = |p: &[u8]| p != [0, 0, 0, 0];
    match row.chunks_exact(4).position(lit) {
        None => [u32::MAX, 0],
        Some(f) => {
            let l = row.chunks_exact(4).rposition(lit).unwrap_or(f);
            [bbox[0] + f as u32, bbox[0] + l as u32 + 1]
        }
    }
}

/// A pixel coordinate in 16.16 fixed point, clamped so that it cannot
/// overflow; `+ 0.5` and truncation instead of `f32::round` (a libm call on
/// the baseline target), at most 1/65536 px off.
#[inline(always)]
fn fixed(v: f32, one: f32) -> i32 {
    let v = if v.is_finite() {
        v
    } else {
        -warp::COORD_LIMIT_PX
    };
    (v.clamp(-warp::COORD_LIMIT_PX, warp::COORD_LIMIT_PX) * one + 0.5) as i32
}

/// `out = ((256 - s) a + s b + 128) >> 8`: `s = 256` gives `b` exactly.
/// The sum is at most `256 * 255 + 128`, so it is computed in 16 bits
/// (eight lanes a 128-bit vector where the compiler vectorises).
fn mix_row(a: &[u8], b: &[u8], s: u32, out: &mut [u8]) {
    let s = s.min(256) as u16;
    let r = 256 - s;
    for ((o, &pa), &pb) in out.iter_mut().zip(a).zip(b) {
        *o = ((r.wrapping_mul(pa as u16))
            .wrapping_add(s.wrapping_mul(pb as u16))
            .wrapping_add(128)
            >> 8) as u8;
    }
}

/// Clears the part of box `old` of `img` outside box `keep`.
fn clear_outside(img: &mut RgbaImage, old: [u32; 4], keep: [u32; 4]) {
    let x1 = old[2].min(img.width);
    let y1 = old[3].min(img.height);
    if old[0] >= x1 || old[1] >= y1 {
        return;
    }
    let stride = img.stride();
    for y in old[1]..y1 {
        let s = y as usize * stride;
        let row = &mut img.data[s + old[0] as usize * 4..s + x1 as usize * 4];
        if y < keep[1] || y >= keep[3] || keep[0] >= keep[2] {
            row.fill(0);
            continue;
        }
        let a = keep[0].clamp(old[0], x1) - old[0];
        let b = keep[2].clamp(old[0], x1) - old[0];
        row[..a as usize * 4].fill(0);
        row[b as usize * 4..].fill(0);
    }
}

fn sub_view(img: &RgbaImage, b: [u32; 4]) -> RgbaView<'_> {
    let stride = img.stride();
    let start = b[1] as usize * stride + b[0] as usize * 4;
    RgbaView {
        width: b[2] - b[0],
        height: b[3] - b[1],
        stride,
        data: &img.data[start..],
    }
}

fn copy_box(src: &RgbaImage, dst: &mut RgbaImage, b: [u32; 4]) {
    let x1 = b[2].min(src.width).min(dst.width);
    let y1 = b[3].min(src.height).min(dst.height);
    if b[0] >= x1 || b[1] >= y1 {
        return;
    }
    let stride = src.stride();
    for y in b[1]..y1 {
        let s = y as usize * stride + b[0] as usize * 4;
        let e = y as usize * stride + x1 as usize * 4;
        dst.data[s..e].copy_from_slice(&src.data[s..e]);
    }
}
