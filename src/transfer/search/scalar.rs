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

/// Rows of the table that `min_plus_cols` may read: `cost.len()` rows of
/// `stride` values, the last needing only `nb`; fewer when `table` is
/// shorter.
#[inline]
pub fn min_plus_rows(cost: &[f32], table: &[f32], stride: usize, nb: usize) -> usize {
    if nb == 0 || table.len() < nb || stride < nb {
        return 0;
    }
    cost.len().min((table.len() - nb) / stride + 1)
}

/// One frame of the DP's min-plus sweep: for each column `b < nb` (`nb` the
/// common length of `next` and `back`), the minimum over rows `a` (of
/// [`min_plus_rows`]) of `cost[a] + table[a * stride + b]` into `next[b]`
/// and its `a` into `back[b]`. Rows are taken in ascending `a` with a
/// strict `<` (false for NaN), from `next[b] = inf`, `back[b] = 0`: ties
/// keep the lowest `a`.
pub fn min_plus_cols(
    cost: &[f32],
    table: &[f32],
    stride: usize,
    next: &mut [f32],
    back: &mut [u32],
) {
    let nb = next.len().min(back.len());
    let na = min_plus_rows(cost, table, stride, nb);
    for b in 0..nb {
        let (mut m, mut arg) = (f32::INFINITY, 0u32);
        for (a, &ca) in cost[..na].iter().enumerate() {
            let c = ca + table[a * stride + b];
            if c < m {
                m = c;
                arg = a as u32;
            }
        }
        next[b] = m;
        back[b] = arg;
    }
}

/// For each `(i, j)` of `pairs` (row start offsets into `rows`), writes
/// `weighted_sq_dist(rows[i..i + dim], rows[j..j + dim], w)` into `out` (as
/// many as `out` holds); a row that does not fit gives NaN.
pub fn weighted_sq_dist_rows(
    rows: &[f32],
    dim: usize,
    w: &[f32],
    pairs: &[(u32, u32)],
    out: &mut [f32],
) {
    for (o, &(i, j)) in out.iter_mut().zip(pairs) {
        let (i, j) = (i as usize, j as usize);
        *o = match (rows.get(i..i + dim), rows.get(j..j + dim)) {
            (Some(x), Some(y)) => weighted_sq_dist(x, y, w),
            _ => f32::NAN,
        };
    }
}

/// Values per row of the compact `i16` store (60 used, zero padded).
pub const COMPACT_STRIDE: usize = 64;

/// Largest magnitude of a compact store value (rows and query): the
/// difference of two values fits an `i16`, a pair of squared differences
/// (`pmaddwd`) an `i32`, and a row's 60 squared differences sum to at most
/// `60 * 8190^2 < 2^32`: every level's sum is exact as a `u32`, whatever
/// its order (integer adds modulo `2^32`).
pub const COMPACT_MAX: i16 = 4_095;

/// Values per row of the lower-bound store: the database poses projected
/// onto their leading principal axes (see `ExactSearch`).
pub const BOUND_STRIDE: usize = 16;

/// For each `BOUND_STRIDE`-value `i16` row of `rows`, writes
/// `sum_d (q[d] - row[d])^2` into `out` (as many rows as `out` and `rows`
/// hold). Integers, exact for values within `COMPACT_MAX` (16 squared
/// differences of at most 8190 sum below `2^31`); written so that the
/// compiler vectorizes it (`pmaddwd`) at any target level.
pub fn scan_i16_bound(q: &[i16; BOUND_STRIDE], rows: &[i16], out: &mut [u32]) {
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(BOUND_STRIDE)) {
        let mut acc = 0i32;
        for (&x, &qd) in row.iter().zip(q) {
            let d = qd.wrapping_sub(x) as i32;
            acc = acc.wrapping_add(d * d);
        }
        *o = acc as u32;
    }
}

/// For each `COMPACT_STRIDE`-value `i16` row of `rows`, writes
/// `sum_d (q[d] - row[d])^2` (in the rows' integer units; the weights are
/// folded into both) into `out` (as many rows as `out` and `rows` hold).
/// Computed in integers, so every level gives the same value; exact for
/// values within `COMPACT_MAX` (wrapping, the same on every level, beyond).
pub fn scan_i16(q: &[i16; COMPACT_STRIDE], rows: &[i16], out: &mut [u32]) {
    for (o, row) in out.iter_mut().zip(rows.chunks_exact(COMPACT_STRIDE)) {
        let mut acc = 0u32;
        for (&x, &qd) in row.iter().zip(q) {
            let d = qd.wrapping_sub(x) as i32;
            acc = acc.wrapping_add((d * d) as u32);
        }
        *o = acc;
    }
}
