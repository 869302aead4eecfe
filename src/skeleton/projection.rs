//! Pinhole projection between Kinect skeleton space and image pixels.
//!
//! Skeleton space has +x towards the sensor's left and +y up; image space has
//! +u to the right and +v down, as a camera beside the depth sensor sees it
//! (not mirrored: the mirror flip happens once, at display time).

use crate::util::param::ParamError;
use serde::{Deserialize, Serialize};

use super::Vec3;

/// Pinhole intrinsics of a colour (or depth) camera, pixels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Default for Intrinsics {
    /// The values commonly used for the Kinect v1 colour camera at 640x480.
    fn default() -> Self {
        Intrinsics {
            width: 640,
            height: 480,
            fx: 525.0,
            fy: 525.0,
            cx: 319.5,
            cy: 239.5,
        }
    }
}

impl Intrinsics {
    /// Projects a point in skeleton space (metres) to pixel coordinates.
    /// Returns `None` for points at or behind the camera plane.
    #[inline]
    pub fn project(&self, p: Vec3) -> Option<[f32; 2]> {
        if p[2].is_nan() || p[2] <= 1e-3 {
            return None;
        }
        // Skeleton +x points to the sensor's left, i.e. to the image's left.
        let u = self.cx - self.fx * p[0] / p[2];
        let v = self.cy - self.fy * p[1] / p[2];
        Some([u, v])
    }

    /// Back-projects a pixel at depth `z` metres into skeleton space.
    #[inline]
    pub fn unproject(&self, uv: [f32; 2], z: f32) -> Vec3 {
        [
            -(uv[0] - self.cx) * z / self.fx,
            -(uv[1] - self.cy) * z / self.fy,
            z,
        ]
    }

    /// The same camera at another resolution (intrinsics scaled).
    pub fn scaled_to(&self, width: u32, height: u32) -> Intrinsics {
        let sx = width as f32 / self.width as f32;
        let sy = height as f32 / self.height as f32;
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }
}

/// Rigid transform from skeleton-sensor space to colour-camera space:
/// `p_colour = rotation * p_skeleton + translation_m`. Both spaces use the
/// skeleton's axis convention (+x towards the sensor's left, +y up, +z away),
/// so that [`Intrinsics::project`] applies unchanged afterwards. Identity by
/// default (a colour camera co-located with the skeleton sensor, as the
/// Kinect's own colour camera to within its factory registration).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Extrinsics {
    /// Row-major 3x3 rotation matrix.
    pub rotation: [[f32; 3]; 3],
    /// Translation in metres, in colour-camera space.
    pub translation_m: [f32; 3],
}

impl Default for Extrinsics {
    fn default() -> Self {
        Extrinsics {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [0.0; 3],
        }
    }
}

impl Extrinsics {
    /// Maps a point from skeleton-sensor space into colour-camera space.
    #[inline]
    pub fn apply(&self, p: Vec3) -> Vec3 {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// Checks that the values are finite and the rotation is orthonormal
    /// (to 1e-3); the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let r = &self.rotation;
        if !r
            .iter()
            .flatten()
            .chain(self.translation_m.iter())
            .all(|v| v.is_finite())
        {
            return Err(ParamError::new(
                "",
                "extrinsics: rotation and translation_m must be finite",
            ));
        }
        for i in 0..3 {
            for j in 0..3 {
                let d: f32 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (d - want).abs() > 1e-3 {
                    return Err(ParamError::new(
                        "rotation",
                        format!(
                            "extrinsics.rotation: rows {i} and {j} are not orthonormal (dot {d:.4})"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_round_trip() {
        let k = Intrinsics::default();
        let p = [0.3, -0.2, 2.5];
        let uv = k.project(p).unwrap();
        let q = k.unproject(uv, 2.5);
        for i in 0..3 {
            assert!((p[i] - q[i]).abs() < 1e-5);
        }
        // +x (sensor's left) lands left of centre; +y (up) lands above centre.
        assert!(uv[0] < k.cx && uv[1] > k.cy);
        assert!(k.project([0.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn extrinsics_apply_and_validate() {
        let e = Extrinsics::default();
        assert_eq!(e.apply([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0]);
        assert!(e.validate().is_ok());
        let t = Extrinsics {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [0.025, 0.0, 0.0],
        };
        assert!(t.validate().is_ok());
        let q = t.apply([1.0, 0.0, 2.0]);
        assert!((q[0] - 0.025).abs() < 1e-6 && (q[1] - 1.0).abs() < 1e-6 && q[2] == 2.0);
        let bad = Extrinsics {
            rotation: [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            ..Extrinsics::default()
        };
        assert!(bad.validate().unwrap_err().msg.contains("rotation"));
    }
}
