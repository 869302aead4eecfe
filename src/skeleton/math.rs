//! Small 3-vector and 3x3-matrix helpers for skeleton geometry (the studio's
//! bodies, the tracker's fits).
//!
//! Plain arrays (`[f32; 3]`, the skeleton's [`Vec3`]) so that joints pass in
//! and out without conversion. Pure functions, no allocation, no panics.

use crate::skeleton::Vec3;

/// A row-major 3x3 matrix.
pub type Mat3 = [[f32; 3]; 3];

#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn scale(a: Vec3, s: f32) -> Vec3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// `a + b * s`.
#[inline]
pub fn madd(a: Vec3, b: Vec3, s: f32) -> Vec3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
pub fn len(a: Vec3) -> f32 {
    dot(a, a).sqrt()
}
#[inline]
pub fn dist(a: Vec3, b: Vec3) -> f32 {
    len(sub(a, b))
}
/// Unit vector along `a`, or `fallback` when `a` is (nearly) zero.
#[inline]
pub fn norm_or(a: Vec3, fallback: Vec3) -> Vec3 {
    let l = len(a);
    if l > 1e-8 {
        scale(a, 1.0 / l)
    } else {
        fallback
    }
}
#[inline]
pub fn lerp(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// `m * v`.
#[inline]
pub fn mul_mv(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `a * b`.
pub fn mul_mm(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Rotation by `angle` radians about the unit vector `axis` (right-handed).
pub fn rot_axis(axis: Vec3, angle: f32) -> Mat3 {
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    let [x, y, z] = axis;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// The matrix whose columns are `a`, `b`, `c`.
pub fn from_cols(a: Vec3, b: Vec3, c: Vec3) -> Mat3 {
    [[a[0], b[0], c[0]], [a[1], b[1], c[1]], [a[2], b[2], c[2]]]
}

/// Fractional part in [0, 1] of `x` (for |x| < 2^24; cheaper than
/// `rem_euclid`, which calls `fmodf`).
#[inline]
pub fn frac(x: f32) -> f32 {
    let f = x - (x as i32) as f32;
    if f < 0.0 { f + 1.0 } else { f }
}

/// Smoothstep-like ease from 0 to 1 with zero velocity and acceleration at
/// both ends (quintic).
#[inline]
pub fn smoother(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_right_handed_and_orthonormal() {
        let r = rot_axis([0.0, 1.0, 0.0], std::f32::consts::FRAC_PI_2);
        let v = mul_mv(&r, [0.0, 0.0, 1.0]);
        assert!((v[0] - 1.0).abs() < 1e-6 && v[2].abs() < 1e-6);
        let m = mul_mm(&r, &rot_axis([1.0, 0.0, 0.0], 0.3));
        for (i, _) in m.iter().enumerate() {
            let col = [m[0][i], m[1][i], m[2][i]];
            assert!((len(col) - 1.0).abs() < 1e-5);
        }
        assert!((smoother(0.5) - 0.5).abs() < 1e-6 && smoother(2.0) == 1.0);
    }
}
