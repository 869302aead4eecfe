//! The per-frame pipeline the daemon, `demo` and `replay` share.
//!
//! ```text
//! skeletons -> engagement -> Holt filter -> transfer engine (search + DP, M ahead)
//! colour ----> delay line (M) --------------------------+
//!                                 decision for frame i-M |
//!            garment frame (mmap) -> renderer (placement + MLS + resample)
//!                                 -> transition (flow / cross-fade at jumps)
//!                                 -> opacity (lost fade, garment switch)
//!                                 -> composite over the delayed frame -> text
//! ```
//!
//! The steady state (fitting or lost, the garment at full opacity, no
//! garment switch fading) stores no composed frame: [`Pipeline::screen`]
//! hands the delayed camera frame, the garment layer and a text layer (the
//! garment's name, drawn once per garment) to the display converter, which
//! composites them on the way into the framebuffer
//! (`Converter::convert_layers`). Every other frame (fades, cross-fades,
//! attract and fault screens) is composed into an RGBA frame with the text
//! drawn on it, as before. Both give the same screen bytes;
//! [`Pipeline::composed`] builds the RGBA frame on demand in the steady
//! state (snapshots, `fitmirror render`'s settle test, evaluation).
//!
//! `Pipeline::new` allocates every buffer; `step` allocates nothing (the
//! allocation test drives it for hundreds of frames). A garment switch
//! builds a new transfer engine (allocation allowed then: it is not the
//! steady state).
//!
//! Time: what the pipeline does never depends on a clock. Callers pass
//! `now_ms` (the daemon's monotonic clock, replay's recorded timestamps),
//! so replay and tests are deterministic; the monotonic clock is read only
//! to time the stages for [`Pipeline::stats`].
//!
//! A step's [`FrameReport::screen`] says what the screen shows
//! ([`Screen::Fused`] or [`Screen::Composed`]); [`Pipeline::overlay`] adds
//! the state's text to it, [`Pipeline::screen`] hands it to a converter.

use std::path::PathBuf;
use std::time::Instant;

use crate::config::Config;
use crate::garment::{GarmentDb, ReadAhead};
use crate::hw::SkeletonFrame;
use crate::imaging::RgbaImage;
use crate::imaging::blend;
use crate::imaging::convert::{ConvertError, Converter, Layer, MAX_LAYERS};
use crate::imaging::garment_render::{GarmentLayer, GarmentRenderer, RenderInfo, RenderParams};
use crate::imaging::placement::{BodySize, ModelPose, Placer, project_joints};
use crate::imaging::simd::SimdLevel;
use crate::imaging::text::TextPainter;
use crate::imaging::transition::{Transition, TransitionKind, TransitionParams};
use crate::kiosk::delay::DelayLine;
use crate::kiosk::engagement::{Choice, Engagement};
use crate::kiosk::state::{Observation, State, StateMachine};
use crate::kiosk::state_text::{draw_state_text, garment_name};
use crate::kiosk::stats::{Stage, Stats};
use crate::skeleton::filter::HoltFilter;
use crate::skeleton::resample::LiveClock;
use crate::skeleton::{JOINT_COUNT, Joint, JointState, Skeleton};
use crate::transfer::{Decision, Engine, TransferError};

/// Frames of skeleton history kept to warm a new engine at a garment switch
/// (the motion window needs 11 frames; the look-ahead adds M).
const WARM_FRAMES: usize = 11;

/// One opened garment database and the name the selector shows for it
/// (the installed catalogue's, else the file's own).
pub struct LoadedGarment {
    pub path: PathBuf,
    pub db: GarmentDb,
    pub display_name: String,
}

pub use super::garment_set::{
    garment_copy_dir, no_usable_garment, open_garments, open_garments_reporting,
    open_garments_reusing,
};

/// One shopper frame remembered until its decision arrives M frames later.
#[derive(Clone, Copy, Debug, Default)]
struct Pending {
    input_index: u64,
    joints_2d: [[f32; 2]; JOINT_COUNT],
    states: [JointState; JOINT_COUNT],
    skeleton: Skeleton,
}

/// What one `step` did, for traces, stats and tests.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameReport {
    pub state: Option<State>,
    /// A state change this frame: (old, new).
    pub changed: Option<(State, State)>,
    /// The decision shown this frame.
    pub decision: Option<Decision>,
    pub render: Option<RenderInfo>,
    /// A transition is being interpolated this frame.
    pub transition: bool,
    pub shopper: bool,
    /// What the screen shows this frame.
    pub screen: Screen,
    /// Index (0-based count of `step` calls) of the colour frame shown this
    /// frame: `M` behind the newest while the delay line is full.
    pub shown_frame: u64,
    /// Per-stage milliseconds (Stage order).
    pub stage_ms: [f64; Stage::COUNT],
    /// The shopper's joints (output pixels) and states at the shown
    /// decision's frame: what the garment was fitted to.
    pub shopper_2d: Option<([[f32; 2]; JOINT_COUNT], [JointState; JOINT_COUNT])>,
    /// The garment was hidden because the shopper's torso was not tracked.
    pub hidden: bool,
}

/// What the screen shows after a [`Pipeline::step`], and so what
/// [`Pipeline::screen`] hands the converter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Screen {
    /// The steady state: the delayed camera frame with the garment layer
    /// over it (when `garment`) and the text layer (after
    /// [`Pipeline::overlay`]), composited by the converter.
    Fused { garment: bool },
    /// The frame the pipeline composed (fades, garment switches, attract
    /// and fault screens), the text drawn on it by [`Pipeline::overlay`].
    #[default]
    Composed,
}

/// The pipeline.
pub struct Pipeline {
    width: u32,
    cfg: Config,
    garments: Vec<LoadedGarment>,
    active: usize,
    engine: Option<Engine>,
    filter: HoltFilter,
    /// A feed slower than the loop extrapolated onto its frames.
    clock: LiveClock,
    engagement: Engagement,
    machine: StateMachine,
    delay: DelayLine,
    /// Ring of the last `WARM_FRAMES + M + 1` shopper frames, by input index.
    pending: Vec<Pending>,
    /// Shopper frames seen (a global index into `pending`).
    pushed: u64,
    /// `pending` index of the engine's input 0 (the engine counts from its reset).
    engine_offset: u64,
    /// Colour frames through the delay line.
    frames: u64,
    /// Database frames that failed their checksum.
    bad_frames: u64,
    painter: TextPainter,
    renderer: GarmentRenderer,
    transition: Transition,
    /// The garment as rendered for the current decision.
    layer: GarmentLayer,
    /// The garment as shown (after transition), kept for the lost hold.
    shown: GarmentLayer,
    /// The previous garment during a switch cross-fade.
    outgoing: GarmentLayer,
    switch_started_ms: Option<f64>,
    composed: RgbaImage,
    /// What the screen shows this frame. When fused, `composed` holds the
    /// frame only once `materialized`.
    screen: Screen,
    /// The state's text is on this frame (`overlay` ran since `step`).
    text_on: bool,
    materialized: bool,
    /// The name block of garment `text_for` on a transparent layer (a
    /// premultiplied layer with its box, like the garment's).
    text: GarmentLayer,
    text_for: Option<usize>,
    level: SimdLevel,
    last_decision: Option<Decision>,
    /// Steady placement from the shopper's own body.
    placer: Placer,
    /// The active garment's model: body size and capture focal length.
    model_body: BodySize,
    capture_fx: f32,
    /// Read-ahead hints for the active garment's candidates (one system
    /// call per newly reached block of frames, none in the steady state).
    read_ahead: ReadAhead,
    stats: Stats,
}

/// Why a pipeline could not be built, or a garment switch failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The transfer engine refused the garment's database.
    #[error("{}: transfer engine", garment.display())]
    Engine {
        garment: PathBuf,
        #[source]
        source: TransferError,
    },
}

impl Pipeline {
    /// Builds the pipeline for `cfg` with the garments already opened
    /// (see [`open_garments`]). Allocates every buffer.
    pub fn new(
        cfg: &Config,
        garments: Vec<LoadedGarment>,
        now_ms: f64,
    ) -> Result<Self, PipelineError> {
        let c = cfg;
        let (w, h) = (c.camera.width, c.camera.height);
        let m = c.transfer.lookahead_frames;
        let level = c.kiosk.simd_level();
        let mut p = Pipeline {
            width: w,
            cfg: cfg.clone(),
            active: (c.garments.start as usize).min(garments.len().saturating_sub(1)),
            garments,
            engine: None,
            filter: HoltFilter::new(c.filter),
            clock: LiveClock::new(c.engagement.lost_after_ms()),
            engagement: Engagement::new(&c.engagement),
            machine: StateMachine::new(c.kiosk.lost_hold, c.kiosk.lost_fade, now_ms),
            delay: DelayLine::new(m, w, h),
            pending: vec![Pending::default(); WARM_FRAMES + m + 1],
            pushed: 0,
            engine_offset: 0,
            frames: 0,
            bad_frames: 0,
            painter: TextPainter::new(c.display.mirror),
            // `kiosk.simd` caps every stage; a stage's own `max_simd` can
            // only lower it further.
            renderer: GarmentRenderer::new(
                w,
                h,
                &RenderParams {
                    max_simd: lowered(c.render.max_simd, level),
                    ..c.render
                },
            ),
            transition: Transition::new(
                w,
                h,
                &TransitionParams {
                    max_simd: lowered(c.transition.max_simd, level),
                    ..c.transition
                },
            ),
            layer: GarmentLayer::new(w, h),
            shown: GarmentLayer::new(w, h),
            outgoing: GarmentLayer::new(w, h),
            switch_started_ms: None,
            composed: RgbaImage::new(w, h),
            screen: Screen::Composed,
            text_on: false,
            materialized: false,
            text: GarmentLayer::new(w, h),
            text_for: None,
            level,
            last_decision: None,
            placer: Placer::default(),
            model_body: BodySize {
                torso_m: 0.0,
                shoulder_m: 0.0,
            },
            capture_fx: 0.0,
            read_ahead: ReadAhead::new(0),
            stats: Stats::default(),
        };
        p.stats.reset(now_ms);
        if !p.garments.is_empty() {
            p.build_engine()?;
        }
        Ok(p)
    }
}

/// The SIMD level each stage runs at; every one is at most
/// `kiosk.simd` (and each stage's own `max_simd`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StageLevels {
    /// Composite and display conversion.
    pub composite: SimdLevel,
    /// The transfer engine's search and DP (`None` without a garment).
    pub search: Option<SimdLevel>,
    /// The warp's resampling.
    pub render: SimdLevel,
    /// The transition's sampling and its optical flow.
    pub transition: SimdLevel,
    pub flow: SimdLevel,
}

/// A stage's own SIMD cap lowered to the kiosk's `level`.
fn lowered(own: Option<SimdLevel>, level: SimdLevel) -> Option<SimdLevel> {
    Some(own.map_or(level, |o| o.min(level)))
}

impl Pipeline {
    /// The SIMD level of every stage (see [`StageLevels`]).
    pub fn simd_levels(&self) -> StageLevels {
        let (transition, flow) = self.transition.levels();
        StageLevels {
            composite: self.level,
            search: self.engine.as_ref().map(Engine::simd_level),
            render: self.renderer.level(),
            transition,
            flow,
        }
    }

    fn build_engine(&mut self) -> Result<(), PipelineError> {
        let g = &self.garments[self.active];
        let pca = g.db.pca();
        let engine =
            Engine::with_simd_level(g.db.view(), &self.cfg.transfer, pca.as_ref(), self.level)
                .map_err(|source| PipelineError::Engine {
                    garment: g.path.clone(),
                    source,
                })?;
        self.engine = Some(engine);
        self.read_ahead = ReadAhead::new(g.db.len());
        let view = g.db.view();
        self.model_body = BodySize {
            torso_m: crate::transfer::features::median_torso_mm(&view).unwrap_or(0.0) / 1000.0,
            shoulder_m: crate::transfer::features::median_shoulder_mm(&view).unwrap_or(0.0)
                / 1000.0,
        };
        self.capture_fx = g.db.intrinsics().fx;
        // Which limbs the garment covers (64 frames spread over the
        // database): only those pull it (see `mls::ControlMask`).
        let n = g.db.len();
        let step = (n / 64).max(1);
        let coverage = crate::imaging::garment_render::median_coverage(
            (0..n)
                .step_by(step)
                .filter_map(|i| g.db.frame(i as u32).ok()),
        );
        let mask = crate::imaging::mls::ControlMask::from_coverage(&coverage);
        tracing::debug!(garment = g.db.name(), ?coverage, ?mask, "limb coverage");
        self.renderer.set_control_mask(mask);
        Ok(())
    }

    /// Camera-size frame last composed, text included once `overlay` ran.
    /// In the steady state (see the module doc) it is built here, on the
    /// first call after a `step` or `overlay`: the frame loop itself shows
    /// [`Pipeline::screen`] and never needs it.
    pub fn composed(&mut self) -> &RgbaImage {
        if let Screen::Fused { garment } = self.screen
            && !self.materialized
        {
            self.composed.data.copy_from_slice(&self.delay.shown().data);
            if garment {
                blend_layer(self.level, &mut self.composed, &self.shown, 1.0);
            }
            if self.text_on {
                self.draw_text_on_composed();
            }
            self.materialized = true;
        }
        &self.composed
    }

    /// What the screen shows this frame, for a converter: the composed
    /// frame, or in the steady state the delayed camera frame with the
    /// garment and text layers on it.
    pub fn screen(&self) -> ScreenFrame<'_> {
        let none = Layer {
            image: self.text.image.view(),
            bbox: [0; 4],
        };
        let mut f = ScreenFrame {
            base: &self.composed,
            layers: [none; MAX_LAYERS],
            n: 0,
        };
        if let Screen::Fused { garment } = self.screen {
            f.base = self.delay.shown();
            if garment {
                f.layers[f.n] = Layer {
                    image: self.shown.image.view(),
                    bbox: self.shown.bbox,
                };
                f.n += 1;
            }
            if self.text_on && !self.text.is_empty() {
                f.layers[f.n] = Layer {
                    image: self.text.image.view(),
                    bbox: self.text.bbox,
                };
                f.n += 1;
            }
        }
        f
    }

    /// The frame statistics since the last [`Pipeline::reset_stats`].
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// Starts a new statistics interval at `now_ms` (the caller's clock).
    pub fn reset_stats(&mut self, now_ms: f64) {
        self.stats.reset(now_ms);
    }

    /// Records how long the caller took to show this frame (the display
    /// stage, which runs outside the pipeline).
    pub fn record_display(&mut self, ms: f64) {
        self.stats.record(Stage::Display, ms);
    }

    /// The garment layer shown with the last composed frame (before fades).
    pub fn shown_layer(&self) -> &GarmentLayer {
        &self.shown
    }

    /// The engaged shopper's latest filtered skeleton (for gestures).
    pub fn shopper_skeleton(&self) -> Option<&Skeleton> {
        (self.machine.state() == State::Fitting && self.pushed > self.engine_offset).then(|| {
            &self.pending[((self.pushed - 1) % self.pending.len() as u64) as usize].skeleton
        })
    }

    /// `madvise` calls of the read-ahead hints since the garment was opened.
    pub fn advice_calls(&self) -> u64 {
        self.read_ahead.calls()
    }

    /// The look-ahead M in frames (the delay of the shown colour frame).
    pub fn delay_frames(&self) -> usize {
        self.delay.delay()
    }

    pub fn state(&self) -> State {
        self.machine.state()
    }

    pub fn garments(&self) -> &[LoadedGarment] {
        &self.garments
    }

    pub fn active_garment(&self) -> Option<&LoadedGarment> {
        self.garments.get(self.active)
    }

    pub fn active_index(&self) -> usize {
        self.active
    }

    /// Switches to garment `index` (wrapping), cross-fading from the current one.
    /// Builds a new transfer engine (allocates) and warms it with the recent
    /// skeleton history so the new garment follows at once.
    pub fn switch_to(&mut self, index: usize, now_ms: f64) -> Result<(), PipelineError> {
        if self.garments.is_empty() {
            return Ok(());
        }
        let index = index % self.garments.len();
        if index == self.active && self.engine.is_some() {
            return Ok(());
        }
        let old = self.active;
        self.active = index;
        if let Err(e) = self.build_engine() {
            self.active = old;
            return Err(e);
        }
        std::mem::swap(&mut self.outgoing, &mut self.shown);
        self.shown.clear();
        self.switch_started_ms = Some(now_ms);
        self.transition.cancel();
        self.last_decision = None;
        // Warm the new engine with the frames since the shopper engaged.
        let n = (self.pushed - self.engine_offset).min(self.pending.len() as u64 - 1);
        let first = self.pushed - n;
        self.engine_offset = first;
        let db = self.garments[self.active].db.view();
        let engine = self.engine.as_mut().expect("built above");
        for k in first..self.pushed {
            let p = &self.pending[(k % self.pending.len() as u64) as usize];
            let _ = engine.push(db, &p.skeleton);
        }
        tracing::info!(
            garment = self.garments[index].db.name(),
            "garment={}",
            self.garments[index].db.name()
        );
        Ok(())
    }

    pub fn next_garment(&mut self, now_ms: f64) -> Result<(), PipelineError> {
        self.switch_to(self.active + 1, now_ms)
    }

    pub fn previous_garment(&mut self, now_ms: f64) -> Result<(), PipelineError> {
        let n = self.garments.len().max(1);
        self.switch_to(self.active + n - 1, now_ms)
    }
}

/// How [`Pipeline`] takes the newest camera frame into its delay line.
enum Colour<'a> {
    /// Copied (the caller keeps its frame).
    Copy(&'a RgbaImage),
    /// Swapped with a buffer of the delay line (no copy).
    Swap(&'a mut RgbaImage),
    /// The newest frame held again (no fresh camera frame).
    Repeat,
}

impl Pipeline {
    /// Runs one frame: `colour` is the newest camera frame, `skel` the newest
    /// skeleton frame, `now_ms` the caller's clock, `sensors_ok` false while a
    /// device is being reopened. The result is in [`Pipeline::composed`].
    /// The camera frame is copied into the delay line; the daemon uses
    /// [`Pipeline::step_swap`], which does not copy.
    pub fn step(
        &mut self,
        colour: &RgbaImage,
        skel: &SkeletonFrame,
        now_ms: f64,
        sensors_ok: bool,
    ) -> FrameReport {
        self.step_with(Colour::Copy(colour), skel, now_ms, sensors_ok)
    }

    /// As [`Pipeline::step`], swapping `colour`'s buffer into the delay
    /// line instead of copying it: `colour` comes back holding the buffer
    /// of a frame that left the line (stale pixels, the right size for
    /// the camera to refill; the mailbox hand-over does exactly that).
    pub fn step_swap(
        &mut self,
        colour: &mut RgbaImage,
        skel: &SkeletonFrame,
        now_ms: f64,
        sensors_ok: bool,
    ) -> FrameReport {
        self.step_with(Colour::Swap(colour), skel, now_ms, sensors_ok)
    }

    /// As [`Pipeline::step`] for a loop step without a fresh camera frame:
    /// the newest frame in the delay line is held (copied) again.
    pub fn step_repeat(
        &mut self,
        skel: &SkeletonFrame,
        now_ms: f64,
        sensors_ok: bool,
    ) -> FrameReport {
        self.step_with(Colour::Repeat, skel, now_ms, sensors_ok)
    }

    fn step_with(
        &mut self,
        colour: Colour<'_>,
        skel: &SkeletonFrame,
        now_ms: f64,
        sensors_ok: bool,
    ) -> FrameReport {
        let t_frame = Instant::now();
        let mut rep = FrameReport::default();
        let t = Instant::now();
        let choice = self.engagement.update(skel, now_ms);
        let garments_ok = self.engine.is_some();
        let obs = Observation {
            shopper: matches!(choice, Choice::Shopper { .. }),
            shopper_missing: choice == Choice::Missing,
            sensors_ok,
            garments_ok,
        };
        rep.changed = self.machine.update(obs, now_ms);
        rep.shopper = obs.shopper;
        let state = self.machine.state();
        rep.state = Some(state);

        // Transfer: one engine push per frame while a shopper is engaged (the
        // last skeleton repeated while they are briefly missing, so that engine
        // frames and delayed colour frames stay in step).
        let mut decision = None;
        if state == State::Fitting && garments_ok {
            let body = match choice {
                Choice::Shopper { index, is_new, .. } => {
                    if is_new {
                        self.filter.reset();
                        self.clock.reset();
                        self.placer.reset();
                        if let Some(e) = self.engine.as_mut() {
                            e.reset();
                        }
                        self.read_ahead.reset();
                        self.engine_offset = self.pushed;
                        self.last_decision = None;
                        self.transition.cancel();
                    }
                    let mut s = self.clock.at(&skel.bodies()[index].skeleton, now_ms);
                    self.filter.apply(&mut s);
                    self.placer.observe(&s);
                    Some(s)
                }
                _ => (self.pushed > self.engine_offset).then(|| {
                    self.pending[((self.pushed - 1) % self.pending.len() as u64) as usize].skeleton
                }),
            };
            if let Some(s) = body {
                let (uv, st) =
                    project_joints(&s, &self.cfg.camera.intrinsics, &self.cfg.camera.extrinsics);
                let len = self.pending.len() as u64;
                self.pending[(self.pushed % len) as usize] = Pending {
                    input_index: self.pushed,
                    joints_2d: uv,
                    states: st,
                    skeleton: s,
                };
                self.pushed += 1;
                let g = &self.garments[self.active];
                let engine = self.engine.as_mut().expect("garments_ok");
                decision = engine.push(g.db.view(), &s);
                self.read_ahead.advise(&g.db, engine.candidates());
            }
        }
        rep.stage_ms[Stage::Transfer as usize] = ms(t);

        // Colour: delayed by M frames so the decision for frame i lands on frame i.
        let t = Instant::now();
        let (_, shown_frame) = match colour {
            Colour::Copy(c) => self.delay.push(c, self.frames),
            Colour::Swap(c) => self.delay.push_swap(c, self.frames),
            Colour::Repeat => self.delay.push_repeat(self.frames),
        };
        rep.shown_frame = shown_frame;
        self.frames += 1;
        rep.stage_ms[Stage::Capture as usize] = ms(t);

        // Render the decided frame onto the shopper as they were at that frame.
        if let Some(d) = decision {
            let t = Instant::now();
            let len = self.pending.len() as u64;
            let idx = d.input_index + self.engine_offset;
            let pend = self.pending[(idx % len) as usize];
            debug_assert_eq!(pend.input_index, idx);
            let g = &self.garments[self.active];
            rep.shopper_2d = Some((pend.joints_2d, pend.states));
            match g.db.frame(d.db_frame) {
                Ok(frame) => {
                    // No torso, no garment: a broken drawing is worse than none.
                    let torso = [
                        Joint::HipCenter,
                        Joint::ShoulderCenter,
                        Joint::ShoulderLeft,
                        Joint::ShoulderRight,
                    ]
                    .iter()
                    .all(|j| pend.states[j.index()].is_usable());
                    let placement = if torso {
                        let model = ModelPose {
                            joints_2d: &frame.joints_2d,
                            skeleton: &frame.skeleton,
                            capture_fx: self.capture_fx,
                            body: self.model_body,
                        };
                        self.placer.place(
                            &model,
                            &pend.joints_2d,
                            &pend.states,
                            &pend.skeleton,
                            &self.cfg.camera.intrinsics,
                            &self.cfg.camera.extrinsics,
                        )
                    } else {
                        rep.hidden = true;
                        None
                    };
                    let info = self.renderer.render_placed(
                        &frame,
                        placement,
                        &pend.joints_2d,
                        &pend.states,
                        &mut self.layer,
                    );
                    rep.render = Some(info);
                }
                Err(e) => {
                    self.bad_frames += 1;
                    if self.bad_frames.is_power_of_two() {
                        tracing::error!(
                            garment = g.db.name(),
                            count = self.bad_frames,
                            "garment frame unusable: {e}"
                        );
                    }
                }
            }
            rep.stage_ms[Stage::Render as usize] = ms(t);
            let t = Instant::now();
            let jump = d.new_run && self.last_decision.is_some();
            // A jump into, out of or between out-of-repertoire fallback
            // frames joins unrelated poses: a cut, never an interpolation
            // between them (which shows as a blurred double garment).
            let fallback_edge = self.last_decision.is_some_and(|l| l.fallback || d.fallback);
            if jump {
                self.stats.jumps += 1;
                if fallback_edge {
                    self.transition.cancel();
                } else if self.transition.begin(&self.shown, &self.layer).kind
                    != TransitionKind::Cut
                {
                    self.stats.transitions += 1;
                }
            }
            if self.transition.is_active() {
                self.transition.step(&self.layer, &mut self.shown);
                rep.transition = true;
            } else {
                std::mem::swap(&mut self.layer, &mut self.shown);
            }
            rep.stage_ms[Stage::Transition as usize] = ms(t);
            self.last_decision = Some(d);
            rep.decision = Some(d);
        }

        // Composite: the garment (fading when lost, cross-fading at a switch).
        let t = Instant::now();
        let mut opacity = self.machine.garment_opacity(now_ms);
        let mut switch_k = None;
        if let Some(t0) = self.switch_started_ms {
            let fade = self.cfg.kiosk.switch_fade.as_millis() as f64;
            let k = if fade <= 0.0 {
                1.0
            } else {
                ((now_ms - t0) / fade).clamp(0.0, 1.0) as f32
            };
            if k >= 1.0 {
                self.switch_started_ms = None;
                self.outgoing.clear();
            } else {
                switch_k = Some(k);
            }
        }
        if state == State::Attract || state == State::Fault {
            self.shown.clear();
        }
        let drawn = !self.shown.is_empty() && opacity > 0.0;
        // The steady state: the converter composites (see the module doc).
        self.screen = if matches!(state, State::Fitting | State::Lost)
            && switch_k.is_none()
            && (!drawn || opacity >= 1.0)
        {
            Screen::Fused { garment: drawn }
        } else {
            Screen::Composed
        };
        rep.screen = self.screen;
        self.text_on = false;
        self.materialized = false;
        if self.screen == Screen::Composed {
            self.composed.data.copy_from_slice(&self.delay.shown().data);
            if let Some(k) = switch_k {
                // A garment switch dips through the bare shopper: the old
                // garment fades out over the first half, the new one in
                // over the second, so two garments are never seen at once
                // (a cross-fade showed both, a ghosted double exposure).
                blend_layer(
                    self.level,
                    &mut self.composed,
                    &self.outgoing,
                    opacity * (1.0 - 2.0 * k).max(0.0),
                );
                opacity *= (2.0 * k - 1.0).max(0.0);
            }
            blend_layer(self.level, &mut self.composed, &self.shown, opacity);
        }
        rep.stage_ms[Stage::Composite as usize] = ms(t);
        rep.stage_ms[Stage::Frame as usize] = ms(t_frame);
        self.stats.frames += 1;
        self.stats.frames_with_shopper += rep.shopper as u64;
        for s in Stage::ALL {
            if rep.stage_ms[s as usize] > 0.0 {
                self.stats.record(s, rep.stage_ms[s as usize]);
            }
        }
        rep
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1000.0
}

/// Composites `layer` over `dst` at `opacity` (0..=1).
fn blend_layer(level: SimdLevel, dst: &mut RgbaImage, layer: &GarmentLayer, opacity: f32) {
    if layer.is_empty() || opacity <= 0.0 {
        return;
    }
    let mut d = dst.view_mut();
    if opacity >= 1.0 {
        blend::over(level, &mut d, &layer.image.view(), layer.bbox);
    } else {
        fade_over(dst, &layer.image, layer.bbox, opacity);
    }
}

/// Premultiplied "over" at a reduced opacity, for the short fades (shopper
/// lost, garment switch). Scalar on purpose: it runs for a fraction of a
/// second at a time; the steady state uses the SIMD `blend::over`.
fn fade_over(dst: &mut RgbaImage, layer: &RgbaImage, bbox: [u32; 4], opacity: f32) {
    let k = (opacity.clamp(0.0, 1.0) * 256.0) as u32;
    let w = dst.width as usize;
    for y in bbox[1]..bbox[3].min(dst.height) {
        let s = (y as usize * w + bbox[0] as usize) * 4;
        let e = (y as usize * w + bbox[2].min(dst.width) as usize) * 4;
        for (d, l) in dst.data[s..e]
            .chunks_exact_mut(4)
            .zip(layer.data[s..e].chunks_exact(4))
        {
            let a = (l[3] as u32 * k) >> 8;
            if a == 0 {
                continue;
            }
            let inv = 255 - a;
            for c in 0..4 {
                let src = (l[c] as u32 * k) >> 8;
                d[c] = (src + (d[c] as u32 * inv + 127) / 255).min(255) as u8;
            }
        }
    }
}

impl Pipeline {
    /// Draws the state's text: the invitation and the garment's name while
    /// nobody is engaged, the garment's name while fitting, the "please
    /// call staff" screen on a fault. Text is drawn pre-flipped when the
    /// display mirrors, so it reads correctly on screen. In the steady
    /// state the name goes onto the text layer, redrawn only when the
    /// garment changes; otherwise onto the composed frame.
    pub fn overlay(&mut self) {
        self.text_on = true;
        self.materialized = false;
        if self.screen == Screen::Composed {
            self.draw_text_on_composed();
            return;
        }
        if self.text_for == Some(self.active) {
            return;
        }
        self.text.clear();
        let painter = self.painter;
        let name = garment_name(&self.garments, self.active);
        let b = draw_state_text(
            &painter,
            &mut self.text.image,
            self.machine.state(),
            name,
            self.garments.is_empty(),
            &self.cfg,
        );
        self.text.bbox = painter.frame_box(b, self.width);
        self.text_for = Some(self.active);
    }

    /// The state's text drawn straight onto the composed frame.
    fn draw_text_on_composed(&mut self) {
        let painter = self.painter;
        let name = garment_name(&self.garments, self.active);
        draw_state_text(
            &painter,
            &mut self.composed,
            self.machine.state(),
            name,
            self.garments.is_empty(),
            &self.cfg,
        );
    }
}

/// A screen frame for a converter: `base` with `layers[..n]` composited
/// over it in order (none when `base` is the composed frame).
#[derive(Clone, Copy, Debug)]
pub struct ScreenFrame<'a> {
    pub base: &'a RgbaImage,
    layers: [Layer<'a>; MAX_LAYERS],
    n: usize,
}

impl<'a> ScreenFrame<'a> {
    /// The layers to composite over `base`, in order.
    pub fn layers(&self) -> &[Layer<'a>] {
        &self.layers[..self.n]
    }

    /// Converts the frame into `dst` with `conv` (the fused pass when
    /// there are layers). Allocates nothing.
    pub fn convert(&self, conv: &Converter, dst: &mut [u8]) -> Result<(), ConvertError> {
        conv.convert_layers(&self.base.view(), self.layers(), dst)
    }
}
