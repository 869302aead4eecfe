//! The flow's settings ([`FlowParams`], [`VariationalParams`]) and their
//! checks.

use super::{PS, kernels};
use crate::imaging::simd::SimdLevel;
use crate::util::param::ParamError;
use serde::Deserialize;

/// Largest box-filter radius of [`FlowParams::smoothing`].
pub const MAX_SMOOTHING: u32 = 8;

/// Variational refinement settings.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VariationalParams {
    /// Fixed-point (outer) iterations; 0 (the default): no refinement.
    pub outer: u32,
    /// SOR sweeps per outer iteration.
    pub inner: u32,
    /// Smoothness weight.
    pub alpha: f32,
    /// Brightness-constancy weight.
    pub delta: f32,
    /// Gradient-constancy weight.
    pub gamma: f32,
    /// SOR relaxation factor (1..2).
    pub omega: f32,
    /// Charbonnier epsilon of the penalties.
    pub epsilon: f32,
    /// Normalisation floor of the data terms (`|grad I|^2 + zeta^2`), also
    /// a small damping of the increment (intensity units).
    pub zeta: f32,
}

impl Default for VariationalParams {
    fn default() -> Self {
        VariationalParams {
            outer: 0,
            inner: 5,
            alpha: 20.0,
            delta: 5.0,
            gamma: 10.0,
            omega: 1.6,
            epsilon: 0.001,
            zeta: 0.1,
        }
    }
}

/// Flow settings. The default is the accuracy preset the Sintel comparison
/// in `hardware-notes/benchmarks-x86_64.md` uses: full-resolution finest
/// level, non-overlapping patches there, one damped Gauss-Newton step per
/// sweep, no variational refinement.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowParams {
    /// Finest pyramid level searched (0 = full resolution; 1 = half, the
    /// result then upsampled). Default 0.
    pub finest_level: u32,
    /// Patch grid stride in pixels on the finest level (patch size is 8).
    /// Default 8.
    pub patch_stride: u32,
    /// Patch grid stride on the coarser levels (0: `patch_stride`).
    /// Default 0.
    pub coarse_stride: u32,
    /// Gauss-Newton iterations per patch, shared by the two sweeps (the
    /// first gets the odd one). Default 2.
    pub iterations: u32,
    /// Stop a patch's iterations when its update is below this (pixels).
    pub min_step: f32,
    /// Fraction of the Gauss-Newton step taken per iteration (0..=1).
    /// Default 0.2. OpenCV's DIS takes its Sobel gradients unnormalised,
    /// eight times the intensity derivative, which makes its step an eighth
    /// of the Gauss-Newton one; measured on Sintel alley_1 a damped step is
    /// markedly more accurate than the full one (half-resolution search
    /// alone, 12 iterations: 0.48 px EPE at 1.0, 0.42 at 0.125; 2
    /// iterations: 0.40 at 0.2), as the full step fits each 8x8 patch's
    /// noise.
    pub step_fraction: f32,
    /// Radius of the box filter applied to the dense flow of the finest
    /// level after densification (0: none). Default 4 (a 9x9 box). With
    /// non-overlapping patches the densified field is constant over each
    /// 8x8 patch; the box turns those steps into ramps (a linear field is
    /// then recovered between patch centres), and on Sintel alley_1 it
    /// lowered the default's EPE from 0.333 to 0.308 px for about 1 ms
    /// (measured before the coarse-level settings below).
    pub smoothing: u32,
    /// The first level, counted up from the finest, that the coarse
    /// settings below apply to (`coarse_stride` applies to every level
    /// above the finest); 0 and 1 both mean
    /// every level above the finest. Default 2: the level just above the
    /// finest (a quarter of its pixels, so still a fifth of the time)
    /// searches as the finest does.
    pub coarse_from: u32,
    /// Gauss-Newton iterations per patch on the coarse levels (0:
    /// `iterations`). Default 4. The finest level's two damped steps
    /// recover about a third of a patch's residual, enough when the
    /// coarser level left it below a pixel; but the residual a level
    /// leaves doubles on the next one, so on large motions the coarse
    /// levels must converge, not only start to.
    pub coarse_iterations: u32,
    /// Fraction of the Gauss-Newton step on the coarse levels (0:
    /// `step_fraction`). Default 0.5.
    pub coarse_step: f32,
    /// Radius of the box filter over the densified flow of the coarse
    /// levels (0: none). Default 2: the next level's patches start from a
    /// field with ramps rather than the steps of non-overlapping patches.
    pub coarse_smoothing: u32,
    /// Radius (pixels of that level) of an exhaustive integer search of
    /// every patch's start on the coarsest `search_levels` levels, before
    /// its Gauss-Newton steps (0: none). Ties keep the start, so a pair
    /// without motion stays at zero. Default 0: with the deep pyramid and
    /// the converged coarse levels it changed nothing on the Sintel-derived
    /// large-motion pairs (within 0.03 px, either way), and on a smooth
    /// quasi-periodic texture moved further than the radius reaches it
    /// picked an aliased match that the Gauss-Newton search from zero
    /// avoids.
    pub search_radius: u32,
    /// Levels, counted down from the coarsest, that run the exhaustive
    /// search. Default 2.
    pub search_levels: u32,
    /// Start the pyramid at the coarsest level whose smaller side still
    /// holds one patch, rather than by the DIS reference rule (the larger
    /// side about four patches). Default true: a 320x240 image then starts
    /// at 20x15 rather than 40x30, where a 60-pixel motion is under 4
    /// pixels rather than 7.5 (on 320x240 crops of Sintel alley_1 moved by
    /// 30 to 60 pixels, one of twelve failed without it, none with it).
    /// For Sintel's 1024x436 both rules give the same level.
    pub deep_pyramid: bool,
    /// Variational refinement, per level (default off: at the default
    /// levels one pass gained 0.002 px EPE for four times the time).
    pub variational: VariationalParams,
    /// Highest SIMD level to use (`None`: what the CPU has). Can only lower.
    pub max_simd: Option<SimdLevel>,
}

impl Default for FlowParams {
    fn default() -> Self {
        FlowParams {
            finest_level: 0,
            patch_stride: 8,
            coarse_stride: 0,
            iterations: 2,
            min_step: 0.01,
            step_fraction: 0.2,
            smoothing: 4,
            coarse_from: 2,
            coarse_iterations: 4,
            coarse_step: 0.5,
            coarse_smoothing: 2,
            search_radius: 0,
            search_levels: 2,
            deep_pyramid: true,
            variational: VariationalParams::default(),
            max_simd: None,
        }
    }
}

impl FlowParams {
    /// A faster, coarser setting for small images at runtime (garment
    /// transitions): quarter-resolution finest level, overlapping patches
    /// (stride 4), one step of half the Gauss-Newton step per sweep (the
    /// default's fifth leaves sub-pixel motions short at this coarse a
    /// level: 0.34 px EPE on a (0.4, 0.25) px shift), no variational
    /// refinement.
    pub fn fast() -> FlowParams {
        FlowParams {
            finest_level: 2,
            patch_stride: 4,
            step_fraction: 0.5,
            ..FlowParams::default()
        }
    }

    /// Half resolution with overlapping patches and five refinement passes
    /// per level (OpenCV medium's refinement schedule): three times the
    /// default's time and 0.03 px less accurate on Sintel alley_1 (0.327
    /// against 0.300 px), but its smoothness comes from the refinement's
    /// total-variation term rather than a box over 8x8 blocks, and on the
    /// rotating and zooming pair of `benches/flow_large_motion.py` it is
    /// the more accurate (1.12 against 1.43 px).
    pub fn refined() -> FlowParams {
        FlowParams {
            finest_level: 1,
            patch_stride: 4,
            variational: VariationalParams {
                outer: 5,
                ..VariationalParams::default()
            },
            ..FlowParams::default()
        }
    }

    /// Whether level `l` runs the coarse settings.
    fn is_coarse(&self, l: u32) -> bool {
        l >= self.finest_level + self.coarse_from.max(1)
    }

    /// The patch grid stride at pyramid level `l`.
    pub fn stride_at(&self, l: u32) -> u32 {
        if l == self.finest_level || self.coarse_stride == 0 {
            self.patch_stride
        } else {
            self.coarse_stride
        }
    }

    /// What level `l` runs, with `top` the coarsest level.
    pub(crate) fn settings_at(&self, l: u32, top: u32) -> kernels::LevelSettings {
        let fine = !self.is_coarse(l);
        let or = |v: u32, d: u32| if v == 0 { d } else { v };
        kernels::LevelSettings {
            iterations: if fine {
                self.iterations
            } else {
                or(self.coarse_iterations, self.iterations)
            },
            min_step: self.min_step,
            step: if fine || self.coarse_step == 0.0 {
                self.step_fraction
            } else {
                self.coarse_step
            },
            radius: if l + self.search_levels > top && l > self.finest_level {
                self.search_radius
            } else {
                0
            },
            smoothing: if l == self.finest_level {
                self.smoothing
            } else {
                self.coarse_smoothing
            },
        }
    }

    /// Checks ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=PS as u32).contains(&self.patch_stride) {
            return Err(ParamError::new(
                "patch_stride",
                format!("flow.patch_stride = {}: must be 1..=8", self.patch_stride),
            ));
        }
        if self.finest_level > 6 {
            return Err(ParamError::new(
                "finest_level",
                format!("flow.finest_level = {}: must be 0..=6", self.finest_level),
            ));
        }
        if self.coarse_stride > PS as u32 {
            return Err(ParamError::new(
                "coarse_stride",
                format!("flow.coarse_stride = {}: must be 0..=8", self.coarse_stride),
            ));
        }
        if !(self.step_fraction > 0.0 && self.step_fraction <= 1.0) {
            return Err(ParamError::new(
                "step_fraction",
                format!(
                    "flow.step_fraction = {}: must be in (0, 1]",
                    self.step_fraction
                ),
            ));
        }
        if self.smoothing > MAX_SMOOTHING {
            return Err(ParamError::new(
                "smoothing",
                format!(
                    "flow.smoothing = {}: must be 0..={MAX_SMOOTHING}",
                    self.smoothing
                ),
            ));
        }
        if self.coarse_smoothing > MAX_SMOOTHING {
            return Err(ParamError::new(
                "coarse_smoothing",
                format!(
                    "flow.coarse_smoothing = {}: must be 0..={MAX_SMOOTHING}",
                    self.coarse_smoothing
                ),
            ));
        }
        if !(self.coarse_step >= 0.0 && self.coarse_step <= 1.0) {
            return Err(ParamError::new(
                "coarse_step",
                format!("flow.coarse_step = {}: must be in [0, 1]", self.coarse_step),
            ));
        }
        if self.search_radius > 8 {
            return Err(ParamError::new(
                "search_radius",
                format!("flow.search_radius = {}: must be 0..=8", self.search_radius),
            ));
        }
        if self.coarse_iterations > 200 {
            return Err(ParamError::new(
                "coarse_iterations",
                format!(
                    "flow.coarse_iterations = {}: at most 200",
                    self.coarse_iterations
                ),
            ));
        }
        if self.iterations > 200 {
            return Err(ParamError::new(
                "iterations",
                format!("flow.iterations = {}: at most 200", self.iterations),
            ));
        }
        let v = &self.variational;
        if !(v.alpha > 0.0 && v.delta >= 0.0 && v.gamma >= 0.0 && v.epsilon > 0.0 && v.zeta > 0.0) {
            return Err(ParamError::new(
                "variational",
                "flow.variational: alpha, epsilon and zeta must be > 0, delta and gamma >= 0",
            ));
        }
        if !(1.0..2.0).contains(&v.omega) {
            return Err(ParamError::new(
                "variational.omega",
                format!("flow.variational.omega = {}: must be in [1, 2)", v.omega),
            ));
        }
        Ok(())
    }
}
