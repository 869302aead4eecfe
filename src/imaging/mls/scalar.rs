//! Scalar reference of the MLS grid: the paper's closed forms evaluated one
//! node at a time. Every SIMD level is tested against this file; the SIMD
//! kernels also call [`node`] for the nodes that (nearly) coincide with a
//! control point, so that those come out exactly as here.

use super::{ControlPoints, MAX_CONTROL, MlsMode, NodeJob};

#[allow(clippy::needless_range_loop)] // parallel arrays indexed together
/// Evaluates the MLS deformation of `v` (from the `p` configuration to the
/// `q` configuration). With no control point it is the identity.
pub fn deform(cp: &ControlPoints, v: [f32; 2], mode: MlsMode, alpha: f32) -> [f32; 2] {
    if cp.n == 0 {
        return v;
    }
    // Fixed-size lanes (unused ones carry weight 0) so that the per-point
    // arithmetic vectorises; sums keep a fixed order. The `p` side works
    // relative to `v` (`pv = p - v`): near a dominant control point
    // `p^ = p - p*` is then a difference of small numbers, rounded to their
    // precision rather than to that of image coordinates (in image
    // coordinates, at alpha 3.3 two pixels from a control point, the
    // similarity fit was off by 3e-3 px against an f64 evaluation).
    let mut w = [0.0f32; MAX_CONTROL];
    let mut pv = [[0.0f32; 2]; MAX_CONTROL];
    for i in 0..MAX_CONTROL {
        let dx = cp.p[i][0] - v[0];
        let dy = cp.p[i][1] - v[1];
        pv[i] = [dx, dy];
        w[i] = dx * dx + dy * dy;
    }
    for i in 0..cp.n {
        if w[i] < 1e-10 {
            return cp.q[i];
        }
    }
    for i in 0..MAX_CONTROL {
        let c = if i < cp.n { cp.c[i] } else { 0.0 };
        let d2 = w[i].max(1e-10);
        w[i] = if alpha == 1.0 {
            c / d2
        } else {
            c / d2.powf(alpha)
        };
    }
    let (mut sw, mut ps, mut qs) = (0.0f32, [0.0f32; 2], [0.0f32; 2]);
    for i in 0..MAX_CONTROL {
        let wi = w[i];
        sw += wi;
        ps[0] += wi * pv[i][0];
        ps[1] += wi * pv[i][1];
        qs[0] += wi * cp.q[i][0];
        qs[1] += wi * cp.q[i][1];
    }
    // `ps` is `p* - v`.
    ps = [ps[0] / sw, ps[1] / sw];
    qs = [qs[0] / sw, qs[1] / sw];
    let d = [-ps[0], -ps[1]];
    // mu = sum w q^ conj(p^) (complex), plus the moments affine needs.
    let (mut re, mut im, mut pp) = (0.0f32, 0.0f32, 0.0f32);
    let (mut a11, mut a12, mut a22) = (0.0f32, 0.0f32, 0.0f32);
    let (mut b11, mut b12, mut b21, mut b22) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for i in 0..MAX_CONTROL {
        let ph = [pv[i][0] - ps[0], pv[i][1] - ps[1]];
        let qh = [cp.q[i][0] - qs[0], cp.q[i][1] - qs[1]];
        let wi = w[i];
        re += wi * (qh[0] * ph[0] + qh[1] * ph[1]);
        im += wi * (qh[1] * ph[0] - qh[0] * ph[1]);
        pp += wi * (ph[0] * ph[0] + ph[1] * ph[1]);
        if mode == MlsMode::Affine {
            a11 += wi * ph[0] * ph[0];
            a12 += wi * ph[0] * ph[1];
            a22 += wi * ph[1] * ph[1];
            b11 += wi * ph[0] * qh[0];
            b12 += wi * ph[0] * qh[1];
            b21 += wi * ph[1] * qh[0];
            b22 += wi * ph[1] * qh[1];
        }
    }
    let rotate = |re: f32, im: f32| [re * d[0] - im * d[1], im * d[0] + re * d[1]];
    let similarity = || {
        if pp > 1e-12 {
            rotate(re / pp, im / pp)
        } else {
            d
        }
    };
    let off = match mode {
        MlsMode::Rigid => {
            let m = (re * re + im * im).sqrt();
            if m > 1e-12 { rotate(re / m, im / m) } else { d }
        }
        MlsMode::Similarity => similarity(),
        MlsMode::Affine => {
            let det = a11 * a22 - a12 * a12;
            if det.abs() > 1e-6 * (a11 * a22).abs().max(1e-12) {
                // M = A^-1 B, f = d^T M.
                let (i11, i12, i22) = (a22 / det, -a12 / det, a11 / det);
                let m11 = i11 * b11 + i12 * b21;
                let m12 = i11 * b12 + i12 * b22;
                let m21 = i12 * b11 + i22 * b21;
                let m22 = i12 * b12 + i22 * b22;
                [d[0] * m11 + d[1] * m21, d[0] * m12 + d[1] * m22]
            } else {
                // Collinear control points: the affine fit is undetermined.
                similarity()
            }
        }
    };
    [off[0] + qs[0], off[1] + qs[1]]
}

/// One grid node: `placement^-1(mls(v)) - origin` at output pixel `v`.
#[inline]
pub fn node(job: &NodeJob<'_>, v: [f32; 2]) -> [f32; 2] {
    let m = job.placement.invert(deform(job.cp, v, job.mode, job.alpha));
    [m[0] - job.origin[0], m[1] - job.origin[1]]
}

/// Fills `out` (the grid's nodes, row-major, `job.cols` per row) one node
/// at a time.
pub fn fill_nodes(job: &NodeJob<'_>, out: &mut [[f32; 2]]) {
    let cols = job.cols.max(1) as usize;
    for (j, row) in out.chunks_mut(cols).enumerate() {
        for (i, o) in row.iter_mut().enumerate() {
            *o = node(job, job.position(i as u32, j as u32));
        }
    }
}
