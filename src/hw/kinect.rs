//! The Kinect v1 depth sensor's fixed numbers: its depth camera's
//! intrinsics and the range and projector geometry of its 10-bit depth mode
//! (what the live depth source, the tracker and the studio's depth model
//! share).

use crate::skeleton::Intrinsics;

/// Projector to IR camera distance, metres (libfreenect `dcmos_emitter_dist`).
pub const PROJECTOR_BASELINE_M: f32 = 0.075;
/// Farthest reading of the 10-bit depth mode (disparity 1023), metres.
pub const MAX_RANGE_M: f32 = 5.3;
/// Nearest reading, metres.
pub const MIN_RANGE_M: f32 = 0.4;

/// The Kinect v1 depth camera at `width x height`: focal length 575.8157 px
/// at 640x480 (the default depth focal length OpenNI reports for the
/// sensor's VGA mode), principal point at the centre.
pub fn depth_camera(width: u32, height: u32) -> Intrinsics {
    let s = width as f32 / 640.0;
    Intrinsics {
        width,
        height,
        fx: 575.8157 * s,
        fy: 575.8157 * s,
        cx: (width as f32 - 1.0) * 0.5,
        cy: (height as f32 - 1.0) * 0.5,
    }
}
