//! Pinhole projection between Kinect skeleton space and image pixels.
//!
//! Skeleton space has +x towards the sensor's left and +y up; image space has
//! +u to the right and +v down, as a camera beside the depth sensor sees it
//! (not mirrored: the mirror flip happens once, at display time).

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
}
