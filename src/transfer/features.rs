//! Pose features: the 20 joints relative to HipCenter, in millimetres.
//!
//! Millimetres, not metres: the paper's lambda = 100 only makes sense when a
//! jump costs as much as a sizeable pose difference (DESIGN.md section 2).

use crate::skeleton::{JOINT_COUNT, Joint, Skeleton};

/// Length of a pose vector: 20 joints x 3 coordinates.
pub const POSE_DIM: usize = JOINT_COUNT * 3;

/// Writes the unweighted pose vector of `s` into `out`: each joint minus
/// HipCenter, times 1000 (mm). Not-tracked joints contribute zeros; the
/// search's per-joint weights decide how much they count.
pub fn pose_vector(s: &Skeleton, out: &mut [f32; POSE_DIM]) {
    let root = s.joint(Joint::HipCenter);
    for j in 0..JOINT_COUNT {
        let p = s.joints[j];
        let usable = s.states[j].is_usable();
        for k in 0..3 {
            out[j * 3 + k] = if usable {
                (p[k] - root[k]) * 1000.0
            } else {
                0.0
            };
        }
    }
}

/// Frames in a motion window: t-10 .. t.
pub const MOTION_FRAMES: usize = 11;

/// Length of a motion vector: 11 pose vectors.
pub const MOTION_DIM: usize = MOTION_FRAMES * POSE_DIM;

/// The database frame that stands for `t - k` in the motion window of frame
/// `j`: `j - k`, clamped at the start of `j`'s clip (`index_in_clip` is
/// `j`'s index within its clip).
#[inline]
pub fn motion_source_frame(j: usize, index_in_clip: u32, k: usize) -> usize {
    // Also clamped at frame 0: `index_in_clip` comes from the file and may
    // exceed `j` (a clip whose first captured frames were dropped at ingest).
    j - k.min(index_in_clip as usize).min(j)
}

/// Writes the motion vector of database frame `j`: block `k` (of
/// [`MOTION_FRAMES`], `POSE_DIM` values each) holds the pose of frame
/// `j - k`, clamped at the clip's start. Newest first.
pub fn db_motion_vector(db: &super::DbView<'_>, j: usize, out: &mut [f32]) {
    let idx = db.index_in_clip[j];
    for (k, block) in out
        .chunks_exact_mut(POSE_DIM)
        .take(MOTION_FRAMES)
        .enumerate()
    {
        block.copy_from_slice(db.pose_of(motion_source_frame(j, idx, k)));
    }
}

/// The shopper's last [`MOTION_FRAMES`] pose vectors, for the query's motion
/// vector. Before 11 frames have arrived, the window is clamped at the
/// stream's start (frame 0 stands for every earlier frame), the same rule
/// as the database's clamp at a clip's start. Allocates nothing.
#[derive(Clone, Debug)]
pub struct MotionHistory {
    ring: [[f32; POSE_DIM]; MOTION_FRAMES],
    /// Frames pushed since the last reset.
    frames: u64,
}

impl Default for MotionHistory {
    fn default() -> Self {
        MotionHistory {
            ring: [[0.0; POSE_DIM]; MOTION_FRAMES],
            frames: 0,
        }
    }
}

impl MotionHistory {
    /// Appends the newest pose vector.
    pub fn push(&mut self, pose: &[f32; POSE_DIM]) {
        self.ring[(self.frames % MOTION_FRAMES as u64) as usize] = *pose;
        self.frames += 1;
    }

    /// Frames pushed since the last reset.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Forgets everything (a new shopper).
    pub fn reset(&mut self) {
        self.frames = 0;
    }

    /// The pose vector standing for `t - k` (t the newest frame), clamped at
    /// the stream's start. Requires at least one pushed frame.
    pub fn back(&self, k: usize) -> &[f32; POSE_DIM] {
        debug_assert!(self.frames > 0);
        let t = self.frames.saturating_sub(1);
        let src = t.saturating_sub(k as u64);
        &self.ring[(src % MOTION_FRAMES as u64) as usize]
    }

    /// Writes the motion vector (newest first, as [`db_motion_vector`]).
    pub fn motion_vector(&self, out: &mut [f32]) {
        for (k, block) in out
            .chunks_exact_mut(POSE_DIM)
            .take(MOTION_FRAMES)
            .enumerate()
        {
            block.copy_from_slice(self.back(k));
        }
    }
}

/// The model's torso length in mm (HipCenter to ShoulderCenter), the median
/// over the database's frames; `None` for an empty database or one whose
/// torsos are all zero. Allocates a scratch copy (call at start-up).
pub fn median_torso_mm(db: &super::DbView<'_>) -> Option<f32> {
    let sc = Joint::ShoulderCenter.index() * 3;
    let mut lengths: Vec<f32> = (0..db.len())
        .map(|i| {
            let p = &db.pose_of(i)[sc..sc + 3];
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()
        })
        .filter(|l| l.is_finite() && *l > 0.0)
        .collect();
    if lengths.is_empty() {
        return None;
    }
    let mid = lengths.len() / 2;
    let (_, m, _) = lengths.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

/// The shopper's torso length in mm, when HipCenter and ShoulderCenter are
/// both usable.
pub fn torso_mm(s: &Skeleton) -> Option<f32> {
    if s.state(Joint::HipCenter).is_usable() && s.state(Joint::ShoulderCenter).is_usable() {
        let l = s.distance(Joint::HipCenter, Joint::ShoulderCenter) * 1000.0;
        (l.is_finite() && l > 0.0).then_some(l)
    } else {
        None
    }
}
