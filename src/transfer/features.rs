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
