//! The streaming transfer engine: shopper skeletons in, one database frame
//! per shopper frame out, `M = lookahead_frames` frames behind.
//!
//! Per pushed skeleton: the query pose vector (missing joints hold their
//! last value, optional body-size normalisation), the candidate search
//! (exact or kd-tree, pose or motion), optional continuation candidates,
//! the N x N transition costs from the previous candidate set (computed
//! once, kept in a ring of `M + 2` sets for the windows that use them; in
//! motion mode by [`super::transitions`], which carries each pair's pose
//! terms along chains of consecutive candidates) and
//! the DP over the window `[i-1, i+M]`, whose first label is committed as
//! the decision for frame `i`.
//!
//! - Dead-end exclusion (`exclude_dead_ends`): the last `dead_end_frames`
//!   frames of every clip are never returned by the search, so the
//!   selection does not jump into a clip that is about to end and force a
//!   second jump. A run already in progress may still play into them
//!   through its continuation candidates.
//! - Continuation candidates (`continuation_candidates`): the successors
//!   `+0 ..= +max_skip_frames` (within the clip) of the previous frame's
//!   current best label (the committed label when `M = 0`, else the last
//!   window's optimum) are added to the newest candidate set with their
//!   exact distances, so a run does not break only because its next frame
//!   fell just outside the top N. Only successors whose D is at most
//!   `continuation_max_ratio` (1.25) times the worst searched candidate's
//!   are added: in motion mode a jump costs `lambda` times a motion
//!   distance in mm, so an uncapped continuation keeps a run alive however
//!   far it drifts from the shopper. Measured on three noisy synthetic
//!   shoppers whose motion is not in a 2,500-frame database (motion mode,
//!   exact, N = 75; `tests/it/transfer.rs`, `continuation_sweep`): 3.33
//!   jumps per 100 frames and mean D 855 mm without, 2.50 and 896 mm at the
//!   1.25 cap, 0.83 and 999 mm at 2, 0 and 1440 mm uncapped.
//!
//! - Canonical body (`retarget`, on by default): the database's poses and
//!   every shopper pose are retargeted onto one canonical body
//!   ([`super::features::canonical_pose`]) before any distance, so bone
//!   lengths drop out and facing is an explicit term. The engine keeps the
//!   retargeted copy of the database (60 floats a frame) and searches it
//!   instead of the stored raw poses; a stored PCA (fitted on raw poses)
//!   is then refitted.
//! - Facing (`max_yaw_error_deg`): a candidate whose torso yaw is more than
//!   the limit off the shopper's is dropped whenever one within it exists;
//!   when none of the searched ones is, up to [`YAW_FALLBACK_FRAMES`]
//!   database frames nearest in yaw within the limit are scored exactly
//!   and the best of them become the candidates.
//! - Out of repertoire (`max_match_mm`): a decision farther than the
//!   limit shows the database's most neutral frame of the shopper's facing
//!   instead ([`Decision::fallback`]); the DP's own chain goes on
//!   underneath, so the selection resumes as soon as a frame matches.
//!
//! The engine never holds a borrow of the database: every call takes a
//! [`DbView`], so the owner can keep a memory-mapped file beside it. The
//! view must describe the same database as the one given to
//! [`Engine::new`] (same length; checked, a mismatch yields no decision).
//!
//! Allocates only in [`Engine::new`]; `push`, `flush` and `reset` allocate
//! nothing.

use super::DbView;
use super::dp::{WindowDp, is_continuation};
use super::features::{
    POSE_DIM, canonical_database, canonical_pose, database_yaws, median_torso_mm, pose_vector,
    torso_mm, torso_yaw,
};
use super::kdtree::{KdError, KdSearcher, axes_needed, fit_pca};
use super::params::{FeatureMode, SearchMethod, TransferParams};
use super::pca::Pca;
use super::search::{CandidateSet, ExactSearch, Kernels, SimdLevel, TopK, eligible_frames};
use super::transitions::{JumpCost, MotionTransitions};
use crate::skeleton::{JOINT_COUNT, Joint, Skeleton};

/// The label chosen for one shopper frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Index of the shopper frame since the last reset (0-based).
    pub input_index: u64,
    /// Database frame shown for it.
    pub db_frame: u32,
    /// Its clip.
    pub clip: u32,
    /// D: weighted distance of the query to the frame, mm (pose or motion).
    pub d_mm: f32,
    /// True when this frame does not continue the previous decision's run
    /// (the first frame after a reset, or a jump).
    pub new_run: bool,
    /// Optimal cost of the window that decided it (mm).
    pub window_cost: f32,
    /// Torso yaw of the shown frame minus the shopper's at this frame,
    /// degrees (absolute, 0..=180).
    pub yaw_err_deg: f32,
    /// The DP's choice was farther than `max_match_mm`: `db_frame` is the
    /// database's most neutral frame of the shopper's facing instead.
    pub fallback: bool,
}

/// Why an engine could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TransferError {
    #[error("invalid transfer parameter: {0}")]
    Params(crate::util::param::ParamError),
    #[error("the garment database has no frames")]
    EmptyDatabase,
    #[error(
        "database view is inconsistent: {frames} frames, {pose_values} pose values, {index_values} clip indices (expected {POSE_DIM} pose values per frame)"
    )]
    DbShape {
        frames: usize,
        pose_values: usize,
        index_values: usize,
    },
    #[error("database clip structure is broken at frame {frame}: {rule}", rule = super::CLIP_RULE)]
    ClipStructure { frame: usize },
    #[error("kd-tree search could not be built")]
    KdTree(#[source] KdError),
}

enum Search {
    Exact(Box<ExactSearch>),
    Kd(Box<KdSearcher>),
}

/// Smoothing of the shopper's torso-length estimate per frame.
const TORSO_EMA: f32 = 0.1;
/// Body-size ratios beyond this are treated as tracking errors and clamped.
const TORSO_RATIO_LIMITS: (f32, f32) = (0.5, 2.0);

/// Most database frames the facing rule scores exactly when none of the
/// searched candidates faces like the shopper.
pub const YAW_FALLBACK_FRAMES: usize = 4096;

/// Width of the yaw bins of the out-of-repertoire frames, degrees.
const NEUTRAL_BIN_DEG: f32 = 10.0;
const NEUTRAL_BINS: usize = 36;

/// Signed difference of two angles, wrapped to [-pi, pi].
#[inline]
fn angle_diff(a: f32, b: f32) -> f32 {
    let d = (a - b).rem_euclid(std::f32::consts::TAU);
    if d > std::f32::consts::PI {
        d - std::f32::consts::TAU
    } else {
        d
    }
}

/// The engine; see the module documentation.
pub struct Engine {
    params: TransferParams,
    frames: usize,
    /// The retargeted database (`frames * POSE_DIM`), empty without
    /// `retarget`.
    canon: Vec<f32>,
    /// Torso yaw per database frame, radians.
    db_yaw: Vec<f32>,
    /// Database frames sorted by yaw (the facing rule's fallback).
    yaw_order: Vec<u32>,
    /// Per yaw bin the most neutral frame (out-of-repertoire decisions).
    neutral: [u32; NEUTRAL_BINS],
    /// Shopper yaw per ring slot, radians.
    slot_yaw: Vec<f32>,
    /// The newest shopper yaw (held while the torso is not seen).
    query_yaw: f32,
    /// 1 in pose mode, 1/sqrt(11) in motion mode: D as an RMS pose distance.
    d_scale: f32,
    gate_topk: TopK,
    /// The frame shown for the last decision (after any fallback).
    shown: Option<u32>,
    kernels: Kernels,
    search: Search,
    model_torso_mm: f32,
    shopper_torso_mm: Option<f32>,
    last_raw: [f32; POSE_DIM],
    have_raw: bool,
    query: [f32; POSE_DIM],
    cap: usize,
    ring: usize,
    sets: Vec<CandidateSet>,
    /// Transition costs into set `k` (from set `k - 1`), `cap x cap` per slot.
    trans: Vec<f32>,
    /// Motion-mode transition costs (terms carried between tables).
    motion: Option<Box<MotionTransitions>>,
    dp: WindowDp,
    path: Vec<u16>,
    counts: Vec<usize>,
    /// Frames pushed since the last reset.
    t: u64,
    /// First frame without a decision.
    next_decide: u64,
    /// The last decision: (db frame, position in its candidate set).
    committed: Option<(u32, u16)>,
    /// The newest frame's label in the last solved window.
    provisional: Option<u32>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("frames", &self.frames)
            .field("mode", &self.params.mode)
            .field("search", &self.params.search)
            .field("level", &self.simd_level())
            .field("t", &self.t)
            .finish()
    }
}

fn check_db(db: &DbView<'_>) -> Result<(), TransferError> {
    let n = db.len();
    if n == 0 {
        return Err(TransferError::EmptyDatabase);
    }
    if db.pose.len() != n * POSE_DIM || db.index_in_clip.len() != n {
        return Err(TransferError::DbShape {
            frames: n,
            pose_values: db.pose.len(),
            index_values: db.index_in_clip.len(),
        });
    }
    match db.clip_break() {
        Some(frame) => Err(TransferError::ClipStructure { frame }),
        None => Ok(()),
    }
}

impl Engine {
    /// Builds an engine for `db` with the best SIMD level of this CPU.
    /// `pca` is used by the kd-tree search (fitted here when `None`).
    pub fn new(
        db: DbView<'_>,
        params: &TransferParams,
        pca: Option<&Pca>,
    ) -> Result<Engine, TransferError> {
        Engine::with_simd_level(db, params, pca, SimdLevel::detect())
    }

    /// As [`Engine::new`] with the kernels forced to `level` (or the best
    /// supported level below it).
    pub fn with_simd_level(
        db: DbView<'_>,
        params: &TransferParams,
        pca: Option<&Pca>,
        level: SimdLevel,
    ) -> Result<Engine, TransferError> {
        params.validate().map_err(TransferError::Params)?;
        check_db(&db)?;
        let n = db.len();
        let weights = params.joint_weights.per_dim();
        let eligible = eligible_frames(&db, params.exclude_dead_ends, params.dead_end_frames);
        let raw_db = db;
        let db_yaw = database_yaws(&db);
        let canon = if params.retarget {
            canonical_database(&db, &db_yaw, params.yaw_radius_mm, params.twist_radius_mm)
        } else {
            Vec::new()
        };
        let db = if params.retarget {
            DbView { pose: &canon, ..db }
        } else {
            db
        };
        let mut yaw_order: Vec<u32> = (0..n as u32).collect();
        yaw_order.sort_unstable_by(|&a, &b| db_yaw[a as usize].total_cmp(&db_yaw[b as usize]));
        let neutral = neutral_frames(&db, &db_yaw, &weights, params.retarget);
        let pca = if params.retarget { None } else { pca };
        let search = match params.search {
            SearchMethod::Exact => Search::Exact(Box::new(ExactSearch::new(
                &db,
                params.mode,
                weights,
                eligible,
                params.candidates,
                level,
            ))),
            SearchMethod::Kdtree => {
                let pca = match pca {
                    Some(p) => p.clone(),
                    None => fit_pca(&db, &weights, axes_needed(params.kd_dim, params.mode)),
                };
                Search::Kd(Box::new(
                    KdSearcher::new(
                        params.kd_dim,
                        &db,
                        params.mode,
                        weights,
                        &eligible,
                        params.candidates,
                        params.kd_over_fetch,
                        pca,
                        level,
                    )
                    .map_err(TransferError::KdTree)?,
                ))
            }
        };
        let cap = params.set_capacity();
        let ring = params.lookahead_frames + 2;
        let d_scale = match params.mode {
            FeatureMode::Pose => 1.0,
            FeatureMode::Motion => 1.0 / (super::features::MOTION_FRAMES as f32).sqrt(),
        };
        Ok(Engine {
            params: params.clone(),
            frames: n,
            canon,
            db_yaw,
            yaw_order,
            neutral,
            slot_yaw: vec![0.0; ring],
            query_yaw: 0.0,
            d_scale,
            gate_topk: TopK::new(params.set_capacity()),
            shown: None,
            kernels: Kernels::new(level),
            search,
            model_torso_mm: median_torso_mm(&raw_db).unwrap_or(0.0),
            shopper_torso_mm: None,
            last_raw: [0.0; POSE_DIM],
            have_raw: false,
            query: [0.0; POSE_DIM],
            cap,
            ring,
            sets: (0..ring)
                .map(|_| CandidateSet::with_capacity(cap))
                .collect(),
            trans: vec![0.0; ring * cap * cap],
            motion: (params.mode == FeatureMode::Motion)
                .then(|| Box::new(MotionTransitions::new(n, cap, &weights))),
            dp: WindowDp::with_level(cap, params.lookahead_frames + 1, level),
            path: vec![0; params.lookahead_frames + 1],
            counts: vec![0; params.lookahead_frames + 1],
            t: 0,
            next_decide: 0,
            committed: None,
            provisional: None,
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &TransferParams {
        &self.params
    }

    /// The kernel level in use.
    pub fn simd_level(&self) -> SimdLevel {
        match &self.search {
            Search::Exact(s) => s.level(),
            Search::Kd(s) => s.level(),
        }
    }

    /// Forces the kernel level (clamped to what the CPU supports).
    pub fn set_simd_level(&mut self, level: SimdLevel) {
        self.kernels = Kernels::new(level);
        self.dp.set_level(level);
        match &mut self.search {
            Search::Exact(s) => s.set_level(level),
            Search::Kd(s) => s.set_level(level),
        }
    }

    /// The model's torso length (median over the database), mm.
    pub fn model_torso_mm(&self) -> f32 {
        self.model_torso_mm
    }

    /// The candidate frames of the newest pushed frame (empty before the
    /// first push): the frames about to be drawn, for read-ahead hints.
    pub fn candidates(&self) -> &[u32] {
        if self.t == 0 {
            return &[];
        }
        &self.sets[self.slot(self.t - 1)].frames
    }

    /// How the motion transition tables were obtained since construction
    /// (`None` in pose mode).
    pub fn transition_stats(&self) -> Option<super::transitions::TransitionStats> {
        self.motion.as_ref().map(|m| m.stats())
    }

    /// Frames pushed since the last reset.
    pub fn frames_pushed(&self) -> u64 {
        self.t
    }

    /// Forgets the shopper: history, pending frames, committed label.
    pub fn reset(&mut self) {
        self.t = 0;
        self.next_decide = 0;
        self.committed = None;
        self.provisional = None;
        self.shopper_torso_mm = None;
        self.have_raw = false;
        self.query_yaw = 0.0;
        self.shown = None;
        if let Some(m) = &mut self.motion {
            m.reset();
        }
        match &mut self.search {
            Search::Exact(s) => s.reset(),
            Search::Kd(s) => s.reset(),
        }
    }

    #[inline]
    fn slot(&self, frame: u64) -> usize {
        (frame % self.ring as u64) as usize
    }

    fn build_query(&mut self, skel: &Skeleton) {
        let mut raw = [0f32; POSE_DIM];
        if skel.state(Joint::HipCenter).is_usable() {
            pose_vector(skel, &mut raw);
            if self.have_raw {
                for j in 0..JOINT_COUNT {
                    if !skel.states[j].is_usable() {
                        raw[j * 3..j * 3 + 3].copy_from_slice(&self.last_raw[j * 3..j * 3 + 3]);
                    }
                }
            }
        } else if self.have_raw {
            raw = self.last_raw;
        }
        self.last_raw = raw;
        self.have_raw = true;
        if self.params.retarget {
            self.query_yaw = canonical_pose(
                &raw,
                self.params.yaw_radius_mm,
                self.params.twist_radius_mm,
                self.query_yaw,
                &mut self.query,
            );
            return;
        }
        self.query_yaw = torso_yaw(&raw).unwrap_or(self.query_yaw);
        let mut scale = 1.0;
        if self.params.body_size_normalisation && self.model_torso_mm > 0.0 {
            if let Some(l) = torso_mm(skel) {
                self.shopper_torso_mm = Some(match self.shopper_torso_mm {
                    None => l,
                    Some(e) => e + TORSO_EMA * (l - e),
                });
            }
            if let Some(e) = self.shopper_torso_mm {
                scale = (self.model_torso_mm / e).clamp(TORSO_RATIO_LIMITS.0, TORSO_RATIO_LIMITS.1);
            }
        }
        for (q, r) in self.query.iter_mut().zip(&raw) {
            *q = r * scale;
        }
    }

    /// Pushes the next shopper skeleton (filtered upstream). Returns the
    /// decision for the frame `M` behind once `M + 1` frames have arrived.
    pub fn push(&mut self, db: DbView<'_>, skel: &Skeleton) -> Option<Decision> {
        // The retargeted copy stands in for the stored poses; it is moved
        // out for the call (no copy) so the searcher can borrow it.
        let canon = std::mem::take(&mut self.canon);
        let out = if canon.is_empty() || db.pose.len() != canon.len() {
            self.push_view(db, skel)
        } else {
            self.push_view(DbView { pose: &canon, ..db }, skel)
        };
        self.canon = canon;
        out
    }

    fn push_view(&mut self, db: DbView<'_>, skel: &Skeleton) -> Option<Decision> {
        if db.len() != self.frames
            || db.pose.len() != self.frames * POSE_DIM
            || db.index_in_clip.len() != self.frames
        {
            return None;
        }
        self.build_query(skel);
        let t = self.t;
        let slot = self.slot(t);
        let mut set = std::mem::take(&mut self.sets[slot]);
        match &mut self.search {
            Search::Exact(s) => {
                s.push_query(&db, &self.query);
                s.top_n(&db, &mut set);
            }
            Search::Kd(s) => {
                s.push_query(&self.query);
                s.top_n(&db, &mut set);
            }
        }
        if self.params.continuation_candidates
            && let Some(p) = self.provisional
        {
            let ratio = self.params.continuation_max_ratio;
            let limit_sq = match set.sq_dist.last() {
                Some(&worst) if ratio.is_finite() => worst * ratio * ratio,
                _ => f32::INFINITY,
            };
            {
                for step in 0..=self.params.max_skip_frames {
                    let j = p as usize + step as usize;
                    if j >= self.frames
                        || !is_continuation(&db, p as usize, j, self.params.max_skip_frames)
                    {
                        break;
                    }
                    if set.len() < self.cap && !set.frames.contains(&(j as u32)) {
                        let d = match &self.search {
                            Search::Exact(s) => s.sq_distance(&db, j),
                            Search::Kd(s) => s.sq_distance(&db, j),
                        };
                        if d <= limit_sq {
                            set.push(j as u32, d);
                        }
                    }
                }
            }
        }
        if self.params.max_yaw_error_deg < 180.0 {
            self.facing_rule(&db, &mut set);
        }
        self.slot_yaw[slot] = self.query_yaw;
        self.sets[slot] = set;
        self.compute_transitions(&db, t);
        self.t += 1;
        let newest = t;
        if newest - self.next_decide >= self.params.lookahead_frames as u64 {
            self.decide(&db, newest)
        } else {
            // No decision yet: solve anyway for the provisional label.
            self.solve_window(newest);
            None
        }
    }

    fn compute_transitions(&mut self, db: &DbView<'_>, t: u64) {
        let cs = self.slot(t);
        let cap = self.cap;
        let lambda = self.params.lambda;
        let max_skip = self.params.max_skip_frames;
        let base = cs * cap * cap;
        if let Some(m) = &mut self.motion {
            // Every frame's set is registered (the first one too); a table
            // exists from the second frame on.
            let cost = JumpCost {
                base: lambda,
                per_mm: self.params.motion_jump_weight * self.d_scale,
            };
            m.push(
                db,
                &self.kernels,
                &self.sets[cs].frames,
                max_skip,
                cost,
                &mut self.trans[base..base + cap * cap],
            );
            return;
        }
        if t == 0 {
            return;
        }
        let ps = self.slot(t - 1);
        let (na, nb) = (self.sets[ps].len(), self.sets[cs].len());
        for a in 0..na {
            let fa = self.sets[ps].frames[a] as usize;
            let row = &mut self.trans[base + a * cap..base + a * cap + nb];
            for (b, o) in row.iter_mut().enumerate() {
                let fb = self.sets[cs].frames[b] as usize;
                *o = if is_continuation(db, fa, fb, max_skip) {
                    0.0
                } else {
                    lambda
                };
            }
        }
    }

    /// Solves the window `next_decide ..= newest`; returns its cost.
    fn solve_window(&mut self, newest: u64) -> Option<f32> {
        let first = self.next_decide;
        let frames = (newest - first + 1) as usize;
        for k in 0..frames {
            self.counts[k] = self.sets[self.slot(first + k as u64)].len();
        }
        let cap = self.cap;
        let ring = self.ring as u64;
        let sets = &self.sets;
        let trans = &self.trans;
        let committed = self.committed;
        let slot = |f: u64| (f % ring) as usize;
        let s0 = slot(first);
        let ds = self.d_scale;
        let cost = self.dp.solve(
            &self.counts[..frames],
            |k, b| sets[slot(first + k as u64)].sq_dist[b].max(0.0).sqrt() * ds,
            |b| match committed {
                Some((_, pos)) => trans[s0 * cap * cap + pos as usize * cap + b],
                None => 0.0,
            },
            |k| {
                let at = slot(first + k as u64) * cap * cap;
                (&trans[at..at + cap * cap], cap)
            },
            &mut self.path[..frames],
        )?;
        let last = self.path[frames - 1] as usize;
        self.provisional = Some(self.sets[slot(newest)].frames[last]);
        Some(cost)
    }

    fn decide(&mut self, db: &DbView<'_>, newest: u64) -> Option<Decision> {
        let cost = self.solve_window(newest)?;
        let i = self.next_decide;
        let set = &self.sets[self.slot(i)];
        let pos = self.path[0];
        let chosen = set.frames[pos as usize];
        let d_mm = set.sq_dist[pos as usize].max(0.0).sqrt() * self.d_scale;
        let qyaw = self.slot_yaw[self.slot(i)];
        let fallback = d_mm > self.params.max_match_mm;
        let frame = if fallback {
            self.neutral_for(qyaw)
        } else {
            chosen
        };
        let new_run = match self.shown {
            None => true,
            Some(prev) => !is_continuation(
                db,
                prev as usize,
                frame as usize,
                self.params.max_skip_frames,
            ),
        };
        let d = Decision {
            input_index: i,
            db_frame: frame,
            clip: db.clip[frame as usize],
            d_mm,
            new_run,
            window_cost: cost,
            yaw_err_deg: angle_diff(self.db_yaw[frame as usize], qyaw)
                .abs()
                .to_degrees(),
            fallback,
        };
        self.shown = Some(frame);
        self.committed = Some((chosen, pos));
        self.next_decide += 1;
        Some(d)
    }

    /// Decides every pending frame (the end of a track: the look-ahead
    /// shrinks to what has arrived), hands each decision to `out` in order,
    /// then resets the engine for the next track.
    pub fn flush(&mut self, db: DbView<'_>, out: &mut impl FnMut(Decision)) {
        let canon = std::mem::take(&mut self.canon);
        if canon.is_empty() || db.pose.len() != canon.len() {
            self.flush_view(db, out);
        } else {
            self.flush_view(DbView { pose: &canon, ..db }, out);
        }
        self.canon = canon;
    }

    fn flush_view(&mut self, db: DbView<'_>, out: &mut impl FnMut(Decision)) {
        if db.len() == self.frames && db.index_in_clip.len() == self.frames {
            while self.next_decide < self.t {
                match self.decide(&db, self.t - 1) {
                    Some(d) => out(d),
                    None => break,
                }
            }
        }
        self.reset();
    }
}

impl Engine {
    /// The facing rule (see the module documentation) on the newest set.
    fn facing_rule(&mut self, db: &DbView<'_>, set: &mut CandidateSet) {
        let limit = self.params.max_yaw_error_deg.to_radians();
        let q = self.query_yaw;
        let yaw = &self.db_yaw;
        let within = |f: u32| angle_diff(yaw[f as usize], q).abs() <= limit;
        if set.frames.iter().any(|&f| within(f)) {
            let mut k = 0;
            for i in 0..set.frames.len() {
                if within(set.frames[i]) {
                    set.frames[k] = set.frames[i];
                    set.sq_dist[k] = set.sq_dist[i];
                    k += 1;
                }
            }
            set.frames.truncate(k);
            set.sq_dist.truncate(k);
            return;
        }
        // None of the searched candidates faces like the shopper: score
        // the frames nearest in yaw (within the limit) exactly.
        let order = &self.yaw_order;
        let start = order.partition_point(|&f| yaw[f as usize] < q);
        let (mut lo, mut hi) = (start, start);
        let mut scored = 0;
        self.gate_topk.clear();
        while scored < YAW_FALLBACK_FRAMES {
            let left = (lo > 0).then(|| order[lo - 1]);
            let right = (hi < order.len()).then(|| order[hi]);
            let pick = match (left, right) {
                (Some(l), Some(r)) => {
                    if (yaw[l as usize] - q).abs() <= (yaw[r as usize] - q).abs() {
                        lo -= 1;
                        l
                    } else {
                        hi += 1;
                        r
                    }
                }
                (Some(l), None) => {
                    lo -= 1;
                    l
                }
                (None, Some(r)) => {
                    hi += 1;
                    r
                }
                (None, None) => break,
            };
            if !within(pick) {
                break;
            }
            let d = match &self.search {
                Search::Exact(s) => s.sq_distance(db, pick as usize),
                Search::Kd(s) => s.sq_distance(db, pick as usize),
            };
            self.gate_topk.offer(d, pick);
            scored += 1;
        }
        if scored == 0 {
            return; // nothing in the database faces that way: keep the set
        }
        set.clear();
        for &(d, f) in self.gate_topk.finish() {
            set.push(f, d);
        }
    }

    /// The most neutral frame of the bin of `yaw`.
    fn neutral_for(&self, yaw: f32) -> u32 {
        let deg = angle_diff(yaw, 0.0).to_degrees() + 180.0;
        let bin = ((deg / NEUTRAL_BIN_DEG) as usize).min(NEUTRAL_BINS - 1);
        self.neutral[bin]
    }
}

/// Per yaw bin, the frame nearest the canonical rest pose (arms and legs
/// hanging) among the frames facing within the bin, or the nearest bin's
/// when a bin is empty. `db` holds retargeted poses when `canonical`, raw
/// ones otherwise (then the rest pose is compared after retargeting each
/// frame, which costs a pass at start-up only).
fn neutral_frames(
    db: &DbView<'_>,
    db_yaw: &[f32],
    weights: &[f32; POSE_DIM],
    canonical: bool,
) -> [u32; NEUTRAL_BINS] {
    let mut rest = [0.0f32; POSE_DIM];
    canonical_pose(&[0.0; POSE_DIM], 0.0, 0.0, 0.0, &mut rest);
    let mut best = [(f32::INFINITY, u32::MAX); NEUTRAL_BINS];
    let mut pose = [0.0f32; POSE_DIM];
    for (j, &y) in db_yaw.iter().enumerate() {
        if canonical {
            pose.copy_from_slice(db.pose_of(j));
        } else {
            canonical_pose(db.pose_of(j), 0.0, 0.0, y, &mut pose);
        }
        // Joints only (the yaw coordinates are the bins' business).
        let d: f32 = (3..POSE_DIM)
            .map(|k| weights[k] * (pose[k] - rest[k]).powi(2))
            .sum();
        let deg = angle_diff(y, 0.0).to_degrees() + 180.0;
        let bin = ((deg / NEUTRAL_BIN_DEG) as usize).min(NEUTRAL_BINS - 1);
        if d < best[bin].0 {
            best[bin] = (d, j as u32);
        }
    }
    let mut out = [0u32; NEUTRAL_BINS];
    for (b, o) in out.iter_mut().enumerate() {
        // The nearest filled bin (going round the circle).
        *o = (0..=NEUTRAL_BINS / 2)
            .flat_map(|k| {
                [
                    (b + k) % NEUTRAL_BINS,
                    (b + NEUTRAL_BINS - k) % NEUTRAL_BINS,
                ]
            })
            .find_map(|c| (best[c].1 != u32::MAX).then_some(best[c].1))
            .unwrap_or(0);
    }
    out
}
