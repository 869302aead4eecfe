//! Scalar reference kernels: the readable definition every SIMD level is
//! tested against. Always compiled, on every architecture.

/// Weighted squared distance `sum_d w[d] * (a[d] - b[d])^2` over the common
/// length of the three slices, summed in index order.
#[inline]
pub fn weighted_sq_dist(a: &[f32], b: &[f32], w: &[f32]) -> f32 {
    let mut acc = 0f32;
    for ((&x, &y), &wd) in a.iter().zip(b).zip(w) {
        let d = x - y;
        acc += wd * d * d;
    }
    acc
}

/// For each row of `rows` (`q.len()` values each), writes its weighted
/// squared distance to `q` into `out` (as many rows as `out` holds).
pub fn scan(q: &[f32], w: &[f32], rows: &[f32], out: &mut [f32]) {
    let dim = q.len();
    if dim == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(dim)) {
        *o = weighted_sq_dist(q, row, w);
    }
}

/// Dot product over the common length, summed in index order.
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = 0f32;
    for (&x, &y) in a.iter().zip(b) {
        acc += x * y;
    }
    acc
}

/// Dot product of `a` with each `a.len()`-value row of `rows`, into `out`.
pub fn dots(a: &[f32], rows: &[f32], out: &mut [f32]) {
    let dim = a.len();
    if dim == 0 {
        out.iter_mut().for_each(|o| *o = 0.0);
        return;
    }
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(dim)) {
        *o = dot(a, row);
    }
}
