//! The flow kernels, written lane-wise on fixed 8-wide patch rows so that
//! the compiler vectorises them. `scalar.rs`, `sse41.rs` and `avx2.rs`
//! compile these same bodies for their instruction set (no FMA contraction,
//! no reassociation of sums: the results agree across levels to float
//! rounding of the vector widths, see the tests' stated epsilon).

use super::Level;

/// What one pyramid level runs (see `FlowParams`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelSettings {
    /// Gauss-Newton iterations per patch over the two sweeps.
    pub iterations: u32,
    /// Stop a patch when its step is below this (pixels).
    pub min_step: f32,
    /// Fraction of the Gauss-Newton step taken.
    pub step: f32,
    /// Radius of the exhaustive integer search around each patch's start
    /// before the first sweep's Gauss-Newton steps (0: none).
    pub radius: u32,
    /// Box filter radius over the densified flow (0: none).
    pub smoothing: u32,
}

/// Patch side, pixels.
pub const PS: usize = 8;
/// Replicated border around every padded `I1` level, pixels.
pub const BORDER: usize = 16;

type Patch = [[f32; PS]; PS];

/// A propagation candidate this close to the current start (pixels, each
/// component) is not evaluated.
const SAME_CANDIDATE: f32 = 0.05;

/// Bilinear warp of an 8x8 patch whose top-left sits at `(ox, oy)` in the
/// padded image (caller keeps it at least one pixel inside the padding).
#[inline(always)]
fn warp_patch(img: &[f32], stride: usize, ox: f32, oy: f32, out: &mut Patch) {
    let (x0, y0) = (ox.floor(), oy.floor());
    let (fx, fy) = (ox - x0, oy - y0);
    let w00 = (1.0 - fx) * (1.0 - fy);
    let w10 = fx * (1.0 - fy);
    let w01 = (1.0 - fx) * fy;
    let w11 = fx * fy;
    let base = y0 as usize * stride + x0 as usize;
    for (r, o) in out.iter_mut().enumerate() {
        let a = &img[base + r * stride..base + r * stride + PS + 1];
        let b = &img[base + (r + 1) * stride..base + (r + 1) * stride + PS + 1];
        for c in 0..PS {
            o[c] = w00 * a[c] + w10 * a[c + 1] + w01 * b[c] + w11 * b[c + 1];
        }
    }
}

/// Sum of an 8x8 patch, lane-wise then across lanes (a fixed order).
#[inline(always)]
fn hsum(rows: &[[f32; PS]; PS]) -> f32 {
    let mut acc = [0.0f32; PS];
    for r in rows {
        for c in 0..PS {
            acc[c] += r[c];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

#[inline(always)]
fn load(img: &[f32], stride: usize, x: usize, y: usize) -> Patch {
    let mut p = [[0.0f32; PS]; PS];
    for (r, row) in p.iter_mut().enumerate() {
        row.copy_from_slice(&img[(y + r) * stride + x..(y + r) * stride + x + PS]);
    }
    p
}

#[inline(always)]
fn clamp_origin(lv: &Level, px: usize, py: usize, u: f32, v: f32) -> (f32, f32) {
    let b = BORDER as f32;
    let maxx = (lv.w + 2 * BORDER - PS - 2) as f32;
    let maxy = (lv.h + 2 * BORDER - PS - 2) as f32;
    let ox = (px as f32 + b + u).clamp(1.0, maxx);
    let oy = (py as f32 + b + v).clamp(1.0, maxy);
    (ox, oy)
}

/// Per-patch constants of the inverse-compositional search from the
/// patch's template gradients: the inverse of the template Hessian scaled
/// by the step fraction (`i11, i12, i22`, all zero when the patch has no
/// usable texture) and the template gradient sums.
#[inline(always)]
fn patch_constants(gx: &Patch, gy: &Patch, step: f32) -> [f32; 5] {
    let mut hxx = [[0.0f32; PS]; PS];
    let mut hxy = [[0.0f32; PS]; PS];
    let mut hyy = [[0.0f32; PS]; PS];
    for r in 0..PS {
        for c in 0..PS {
            hxx[r][c] = gx[r][c] * gx[r][c];
            hxy[r][c] = gx[r][c] * gy[r][c];
            hyy[r][c] = gy[r][c] * gy[r][c];
        }
    }
    let (sgx, sgy) = (hsum(gx), hsum(gy));
    // The plain structure tensor, not the mean-normalised one: the
    // reference code's choice, measured slightly more accurate here (its
    // steps are shorter where the patch has a mean gradient).
    let h11 = hsum(&hxx);
    let h12 = hsum(&hxy);
    let h22 = hsum(&hyy);
    let det = h11 * h22 - h12 * h12;
    let ok = det > 1e-6 * (h11 * h22).abs().max(1e-12);
    if ok {
        [
            step * h22 / det,
            -step * h12 / det,
            step * h11 / det,
            sgx,
            sgy,
        ]
    } else {
        [0.0; 5]
    }
}

/// One Gauss-Newton evaluation at `(u, v)`: the sums of the difference, of
/// its square and of its products with the template gradients, in a single
/// pass over the bilinearly warped patch (rows accumulated lane-wise, then
/// the lanes in the fixed order of [`hsum`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn gn_eval(
    lv: &Level,
    t: &Patch,
    gx: &Patch,
    gy: &Patch,
    px: usize,
    py: usize,
    u: f32,
    v: f32,
) -> [f32; 4] {
    let (ox, oy) = clamp_origin(lv, px, py, u, v);
    let mut w = [[0.0f32; PS]; PS];
    warp_patch(&lv.i1p, lv.pstride, ox, oy, &mut w);
    let mut sd = [0.0f32; PS];
    let mut sd2 = [0.0f32; PS];
    let mut sx = [0.0f32; PS];
    let mut sy = [0.0f32; PS];
    for r in 0..PS {
        for c in 0..PS {
            let d = w[r][c] - t[r][c];
            sd[c] += d;
            sd2[c] += d * d;
            sx[c] += gx[r][c] * d;
            sy[c] += gy[r][c] * d;
        }
    }
    [lanes(&sd), lanes(&sd2), lanes(&sx), lanes(&sy)]
}

#[inline(always)]
fn lanes(acc: &[f32; PS]) -> f32 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// Inverse-compositional Gauss-Newton search of every patch of a level
/// (Kroeger et al. 2016, Sec. 2.1), with mean normalisation, in two sweeps
/// as the paper's reference code does: the first in raster order starting
/// from the coarser level's dense flow and trying the left and upper
/// neighbours' results, the second in reverse order starting from the first
/// sweep's result and trying the right and lower neighbours'. Each sweep
/// runs half of `iterations` and stops a patch early when its cost stops
/// falling or the step is below `min_step`, and keeps its start if it
/// wandered further than a patch size.
#[inline(always)]
pub fn search_level(lv: &mut Level, s: &LevelSettings) {
    let (iterations, min_step, step) = (s.iterations, s.min_step, s.step);
    let n = (PS * PS) as f32;
    let (nx, ny) = (lv.npx, lv.npy);
    let first = iterations.div_ceil(2);
    for pass in 0..2 {
        let iters = if pass == 0 { first } else { iterations - first };
        for jj in 0..ny {
            let j = if pass == 0 { jj } else { ny - 1 - jj };
            let py = lv.patch_y(j);
            for ii in 0..nx {
                let i = if pass == 0 { ii } else { nx - 1 - ii };
                let px = lv.patch_x(i);
                let k = j * nx + i;
                let t = load(&lv.i0, lv.w, px, py);
                let gx = load(&lv.ix, lv.w, px, py);
                let gy = load(&lv.iy, lv.w, px, py);
                // The coarser level's flow (first sweep) or this level's
                // first result (second sweep).
                let mut start = [lv.pu[k], lv.pv[k]];
                let mut sums = gn_eval(lv, &t, &gx, &gy, px, py, start[0], start[1]);
                let ssd = |s: &[f32; 4]| s[1] - s[0] * s[0] / n;
                let mut start_cost = ssd(&sums);
                // Spatial propagation: the neighbours already visited in
                // this sweep.
                let (hn, vn) = if pass == 0 {
                    ((i > 0).then(|| k - 1), (j > 0).then(|| k - nx))
                } else {
                    ((i + 1 < nx).then(|| k + 1), (j + 1 < ny).then(|| k + nx))
                };
                for c in [hn, vn].into_iter().flatten() {
                    let cand = [lv.pu[c], lv.pv[c]];
                    if (cand[0] - start[0]).abs() <= SAME_CANDIDATE
                        && (cand[1] - start[1]).abs() <= SAME_CANDIDATE
                    {
                        continue;
                    }
                    let cs = gn_eval(lv, &t, &gx, &gy, px, py, cand[0], cand[1]);
                    // A NaN start cost gives way to any candidate.
                    if start_cost.is_nan() || ssd(&cs) < start_cost {
                        start_cost = ssd(&cs);
                        start = cand;
                        sums = cs;
                    }
                }
                if pass == 0 && s.radius > 0 {
                    // Exhaustive search of the integer offsets around the
                    // start (ties keep the start, so a pair without motion
                    // stays at zero).
                    let r = s.radius as i32;
                    let base = start;
                    for dy in -r..=r {
                        for dx in -r..=r {
                            if dx == 0 && dy == 0 {
                                continue;
                            }
                            let cand = [base[0] + dx as f32, base[1] + dy as f32];
                            let cs = gn_eval(lv, &t, &gx, &gy, px, py, cand[0], cand[1]);
                            if start_cost.is_nan() || ssd(&cs) < start_cost {
                                start_cost = ssd(&cs);
                                start = cand;
                                sums = cs;
                            }
                        }
                    }
                }
                if pass == 0 {
                    // First visit: the constants from the gradients just
                    // loaded (a separate pass would read them twice).
                    lv.pgeo[k] = patch_constants(&gx, &gy, step);
                }
                let [i11, i12, i22, sgx, sgy] = lv.pgeo[k];
                let mut best = start;
                if i11 != 0.0 || i22 != 0.0 {
                    // As in the reference code: every evaluated point takes
                    // its step, and the sweep ends after the first step from
                    // a point whose cost did not fall (measured better here
                    // than keeping the best point evaluated).
                    let mut prev = start_cost;
                    for it in 0..iters {
                        let md = sums[0] / n;
                        let bx = sums[2] - sgx * md;
                        let by = sums[3] - sgy * md;
                        let du = i11 * bx + i12 * by;
                        let dv = i12 * bx + i22 * by;
                        best = [best[0] - du, best[1] - dv];
                        if it + 1 == iters || du * du + dv * dv < min_step * min_step {
                            break;
                        }
                        sums = gn_eval(lv, &t, &gx, &gy, px, py, best[0], best[1]);
                        let c = ssd(&sums);
                        let rising = c.is_nan() || c >= prev;
                        prev = c;
                        if rising {
                            let md = sums[0] / n;
                            let bx = sums[2] - sgx * md;
                            let by = sums[3] - sgy * md;
                            best[0] -= i11 * bx + i12 * by;
                            best[1] -= i12 * bx + i22 * by;
                            break;
                        }
                    }
                    let moved = (best[0] - start[0]).powi(2) + (best[1] - start[1]).powi(2);
                    if moved > (PS * PS) as f32 || !best[0].is_finite() || !best[1].is_finite() {
                        best = start;
                    }
                }
                lv.pu[k] = best[0];
                lv.pv[k] = best[1];
            }
        }
    }
}

/// Densification (Sec. 2.2): every pixel's flow is the average of the
/// patches covering it, weighted by `1 / max(1, |I1(x + u_i) - I0(x)|)`.
#[inline(always)]
pub fn densify_level(lv: &mut Level) {
    let (w, h, ps) = (lv.w, lv.h, lv.pstride);
    // Pixel row by pixel row, each row taking the matching row of every
    // patch over it, summed in three row buffers that stay in cache, and
    // the dense planes written once (patch by patch, with whole-plane
    // sums, the rows 4 KiB apart at full width thrashed the cache and took
    // three times as long per pixel).
    let Level {
        u: du,
        v: dv,
        dense_rows,
        i0,
        i1p,
        pu,
        pv,
        ..
    } = lv;
    let (su, rest) = dense_rows[..3 * w].split_at_mut(w);
    let (sv, sw) = rest.split_at_mut(w);
    let (npx, npy) = (lv.npx, lv.npy);
    let patch_x = |i: usize| (i * lv.stride).min(w - PS);
    let patch_y = |j: usize| (j * lv.stride).min(h - PS);
    let (maxx, maxy) = (
        (w + 2 * BORDER - PS - 2) as f32,
        (h + 2 * BORDER - PS - 2) as f32,
    );
    let mut first = 0usize;
    for y in 0..h {
        let o = y * w;
        while first < npy && patch_y(first) + PS <= y {
            first += 1;
        }
        let mut last = first;
        while last < npy && patch_y(last) <= y {
            last += 1;
        }
        if last == first + 1 && lv.stride >= PS {
            // One patch row over this row and patches side by side: every
            // pixel has a single patch, whose weight cancels. (The flush
            // last patch overwrites the columns it shares with its
            // neighbour instead of averaging with it.)
            let (ru, rv) = (&mut du[o..o + w], &mut dv[o..o + w]);
            for i in 0..npx {
                let (px, k) = (patch_x(i), first * npx + i);
                ru[px..px + PS].fill(pu[k]);
                rv[px..px + PS].fill(pv[k]);
            }
            continue;
        }
        su.fill(0.0);
        sv.fill(0.0);
        sw.fill(0.0);
        for j in first..last {
            let py = patch_y(j);
            let r = y - py;
            for i in 0..npx {
                let px = patch_x(i);
                let k = j * npx + i;
                let (u, v) = (pu[k], pv[k]);
                // As `clamp_origin`.
                let ox = (px as f32 + BORDER as f32 + u).clamp(1.0, maxx);
                let oy = (py as f32 + BORDER as f32 + v).clamp(1.0, maxy);
                let (x0, y0) = (ox.floor(), oy.floor());
                let (fx, fy) = (ox - x0, oy - y0);
                let w00 = (1.0 - fx) * (1.0 - fy);
                let w10 = fx * (1.0 - fy);
                let w01 = (1.0 - fx) * fy;
                let w11 = fx * fy;
                let base = (y0 as usize + r) * ps + x0 as usize;
                let a = &i1p[base..base + PS + 1];
                let b = &i1p[base + ps..base + ps + PS + 1];
                let t = &i0[o + px..o + px + PS];
                let mut e = [0.0f32; PS];
                for c in 0..PS {
                    let wv = w00 * a[c] + w10 * a[c + 1] + w01 * b[c] + w11 * b[c + 1];
                    e[c] = 1.0 / (wv - t[c]).abs().max(1.0);
                }
                let au = &mut su[px..px + PS];
                for c in 0..PS {
                    au[c] += e[c] * u;
                }
                let av = &mut sv[px..px + PS];
                for c in 0..PS {
                    av[c] += e[c] * v;
                }
                let aw = &mut sw[px..px + PS];
                for c in 0..PS {
                    aw[c] += e[c];
                }
            }
        }
        let (ru, rv) = (&mut du[o..o + w], &mut dv[o..o + w]);
        for x in 0..w {
            let inv = 1.0 / sw[x];
            ru[x] = su[x] * inv;
            rv[x] = sv[x] * inv;
        }
    }
}

/// Box filter of radius `r` over both dense flow planes, edges replicated,
/// in place: each source row's horizontal sum of `2r + 1` (`box_sum`) goes
/// into a ring of `2r + 2` rows as the vertical window reaches it, and a
/// running column sum adds the row entering the window and drops the one
/// leaving it. The window only ever reads rows below the one written, so
/// the plane can be overwritten as it goes; the ring (rows padded off the
/// 4 KiB pitch) and the column sums stay in cache. Every output is the
/// same element-wise sequence of additions at every SIMD level.
#[inline(always)]
pub fn smooth_level(lv: &mut Level, r: usize) {
    let (w, h) = (lv.w, lv.h);
    let side = (2 * r + 1) as f32;
    let inv = 1.0 / (side * side);
    let slots = 2 * r + 2;
    let pitch = w + RING_PAD;
    let Level {
        u,
        v,
        box_ring,
        box_row,
        box_col,
        ..
    } = lv;
    for plane in [&mut u[..w * h], &mut v[..w * h]] {
        let pad = &mut box_row[..w + 2 * r];
        let ring = &mut box_ring[..slots * pitch];
        // The horizontal sum of source row `y` into its ring slot.
        let mut fill = |plane: &[f32], ring: &mut [f32], y: usize| {
            let row = &plane[y * w..(y + 1) * w];
            pad[..r].fill(row[0]);
            pad[r..r + w].copy_from_slice(row);
            pad[r + w..].fill(row[w - 1]);
            let o = (y % slots) * pitch;
            let out = &mut ring[o..o + w];
            match r {
                1 => box_sum::<1>(pad, out),
                2 => box_sum::<2>(pad, out),
                3 => box_sum::<3>(pad, out),
                4 => box_sum::<4>(pad, out),
                5 => box_sum::<5>(pad, out),
                6 => box_sum::<6>(pad, out),
                7 => box_sum::<7>(pad, out),
                _ => box_sum::<8>(pad, out),
            }
        };
        let clamp = |y: isize| y.clamp(0, h as isize - 1) as usize;
        for y in 0..=r.min(h - 1) {
            fill(plane, ring, y);
        }
        let col = &mut box_col[..w];
        let first = (clamp(-(r as isize)) % slots) * pitch;
        col.copy_from_slice(&ring[first..first + w]);
        for k in 1..=2 * r as isize {
            let o = (clamp(k - r as isize) % slots) * pitch;
            for (c, &p) in col.iter_mut().zip(&ring[o..o + w]) {
                *c += p;
            }
        }
        for y in 0..h {
            for (o, &c) in plane[y * w..(y + 1) * w].iter_mut().zip(col.iter()) {
                *o = c * inv;
            }
            let enter = y + r + 1;
            if enter < h {
                fill(plane, ring, enter);
            }
            let a = (clamp(enter as isize) % slots) * pitch;
            let b = (clamp(y as isize - r as isize) % slots) * pitch;
            for ((c, &add), &sub) in col.iter_mut().zip(&ring[a..a + w]).zip(&ring[b..b + w]) {
                *c += add - sub;
            }
        }
    }
}

/// Extra floats per ring row of [`smooth_level`], so that consecutive rows
/// of a power-of-two width do not share cache sets.
pub const RING_PAD: usize = 16;

/// `out[x] = pad[x] + pad[x + 1] + ... + pad[x + 2R]`, summed in that
/// order; `R` a constant so that the sum unrolls and the loop over `x`
/// vectorises (`smooth_level` checks `R <= MAX_SMOOTHING`).
#[inline(always)]
fn box_sum<const R: usize>(pad: &[f32], out: &mut [f32]) {
    let w = out.len();
    let pad = &pad[..w + 2 * R];
    for (x, o) in out.iter_mut().enumerate() {
        let win = &pad[x..x + 2 * R + 1];
        let mut s = win[0];
        for &p in &win[1..] {
            s += p;
        }
        *o = s;
    }
}

/// Unscaled central difference `f(i + 1) - f(i - 1)` along x and along y,
/// edges replicated (so `f(1) - f(0)` at the first column).
#[inline(always)]
fn diff_xy(f: &[f32], w: usize, h: usize, dx: &mut [f32], dy: &mut [f32]) {
    for y in 0..h {
        let r = y * w;
        let (ym, yp) = (y.saturating_sub(1) * w, (y + 1).min(h - 1) * w);
        for x in 0..w {
            dy[r + x] = f[yp + x] - f[ym + x];
        }
        dx[r] = f[r + 1] - f[r];
        for x in 1..w - 1 {
            dx[r + x] = f[r + x + 1] - f[r + x - 1];
        }
        dx[r + w - 1] = f[r + w - 1] - f[r + w - 2];
    }
}

/// The SOR update of pixel `q` (shared by the 8-lane and the one-pixel
/// paths so that both round alike): increments `(du, dv)` from the
/// neighbours' increments weighted by the edge weights `(l, r, u, d)`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn sor_update(
    du: f32,
    dv: f32,
    su: f32,
    sv: f32,
    b1: f32,
    b2: f32,
    a12: f32,
    inv1: f32,
    inv2: f32,
    keep: f32,
) -> (f32, f32) {
    let nu = keep * du + inv1 * (su + b1 - a12 * dv);
    let nv = keep * dv + inv2 * (sv + b2 - a12 * nu);
    (nu, nv)
}

/// The SOR update of pixel `(x, y)` with bounds checks (first and last
/// rows, row ends), not stored.
#[inline(always)]
fn sor_pixel_checked(lv: &Level, x: usize, y: usize, keep: f32) -> (f32, f32) {
    let (w, h) = (lv.w, lv.h);
    let q = y * w + x;
    let (mut su, mut sv) = (0.0f32, 0.0f32);
    if x > 0 {
        su += lv.er[q - 1] * lv.du[q - 1];
        sv += lv.er[q - 1] * lv.dv[q - 1];
    }
    if x + 1 < w {
        su += lv.er[q] * lv.du[q + 1];
        sv += lv.er[q] * lv.dv[q + 1];
    }
    if y > 0 {
        su += lv.ed[q - w] * lv.du[q - w];
        sv += lv.ed[q - w] * lv.dv[q - w];
    }
    if y + 1 < h {
        su += lv.ed[q] * lv.du[q + w];
        sv += lv.ed[q] * lv.dv[q + w];
    }
    sor_update(
        lv.du[q], lv.dv[q], su, sv, lv.b1[q], lv.b2[q], lv.a12[q], lv.a11[q], lv.a22[q], keep,
    )
}

/// Variational refinement (Sec. 2.3, after Brox et al. 2004, in the form of
/// the paper's reference implementation): the flow increment minimising a
/// brightness-constancy plus gradient-constancy data term, each normalised
/// by its local gradient magnitude, and a total-variation smoothness term,
/// all with Charbonnier penalties. `I1` is warped once by the level's flow;
/// `outer` fixed-point iterations re-weight the penalties, each solved by
/// `inner` red-black SOR sweeps (the red pixels, `x + y` even, depend only
/// on black ones and vice versa, so a sweep runs 8 pixels at a time).
#[inline(always)]
pub fn refine_level(lv: &mut Level, p: &super::VariationalParams) {
    let (w, h) = (lv.w, lv.h);
    if w < 3 || h < 3 || p.outer == 0 {
        return;
    }
    let npix = w * h;
    // Warped I1 (bilinear, clamped into the padded image).
    let maxx = (w + 2 * BORDER - 2) as f32;
    let maxy = (h + 2 * BORDER - 2) as f32;
    for y in 0..h {
        for x in 0..w {
            let q = y * w + x;
            let sx = ((x + BORDER) as f32 + lv.u[q]).clamp(0.0, maxx);
            let sy = ((y + BORDER) as f32 + lv.v[q]).clamp(0.0, maxy);
            let (x0, y0) = (sx.floor(), sy.floor());
            let (fx, fy) = (sx - x0, sy - y0);
            let b = y0 as usize * lv.pstride + x0 as usize;
            let i = &lv.i1p;
            lv.warped[q] = (1.0 - fy) * ((1.0 - fx) * i[b] + fx * i[b + 1])
                + fy * ((1.0 - fx) * i[b + lv.pstride] + fx * i[b + lv.pstride + 1]);
        }
    }
    // Derivatives of the average of I0 and warped I1 (kept in `warped`),
    // the temporal difference, and the second derivatives.
    for q in 0..npix {
        let (a, b) = (lv.i0[q], lv.warped[q]);
        lv.rt[q] = b - a;
        lv.warped[q] = 0.5 * (a + b);
    }
    diff_xy(&lv.warped, w, h, &mut lv.rx, &mut lv.ry);
    diff_xy(&lv.rx, w, h, &mut lv.gxx, &mut lv.gxy);
    diff_xy(&lv.ry, w, h, &mut lv.a11, &mut lv.gyy);
    diff_xy(&lv.rt, w, h, &mut lv.gxt, &mut lv.gyt);
    lv.du[..npix].fill(0.0);
    lv.dv[..npix].fill(0.0);
    let z2 = p.zeta * p.zeta;
    let e2 = p.epsilon * p.epsilon;
    let (d2, g2) = (0.5 * p.delta, 0.5 * p.gamma);
    let keep = 1.0 - p.omega;
    for _ in 0..p.outer {
        smoothness_weights(lv, p.alpha * 0.5, e2);
        // Data terms, linearised about the current increment.
        {
            let (rx, ry, rt) = (&lv.rx[..npix], &lv.ry[..npix], &lv.rt[..npix]);
            let (gxx, gxy, gyy) = (&lv.gxx[..npix], &lv.gxy[..npix], &lv.gyy[..npix]);
            let (gxt, gyt) = (&lv.gxt[..npix], &lv.gyt[..npix]);
            let (dus, dvs) = (&lv.du[..npix], &lv.dv[..npix]);
            let (a11, a12, a22) = (
                &mut lv.a11[..npix],
                &mut lv.a12[..npix],
                &mut lv.a22[..npix],
            );
            let (b1, b2) = (&mut lv.b1[..npix], &mut lv.b2[..npix]);
            for q in 0..npix {
                let (ix, iy, iz) = (rx[q], ry[q], rt[q]);
                let (du, dv) = (dus[q], dvs[q]);
                let nrm = ix * ix + iy * iy + z2;
                let e = iz + ix * du + iy * dv;
                let wd = d2 / (e * e / nrm + e2).sqrt() / nrm;
                let (ixx, ixy, iyy) = (gxx[q], gxy[q], gyy[q]);
                let (ixz, iyz) = (gxt[q], gyt[q]);
                let n1 = ixx * ixx + ixy * ixy + z2;
                let n2 = iyy * iyy + ixy * ixy + z2;
                let ex = ixz + ixx * du + ixy * dv;
                let ey = iyz + ixy * du + iyy * dv;
                let wg = g2 / (ex * ex / n1 + ey * ey / n2 + e2).sqrt();
                a11[q] = wd * ix * ix + z2 + wg * (ixx * ixx / n1 + ixy * ixy / n2);
                a12[q] = wd * ix * iy + wg * (ixx * ixy / n1 + ixy * iyy / n2);
                a22[q] = wd * iy * iy + z2 + wg * (ixy * ixy / n1 + iyy * iyy / n2);
                b1[q] = -(wd * iz * ix + wg * (ixx * ixz / n1 + ixy * iyz / n2));
                b2[q] = -(wd * iz * iy + wg * (ixy * ixz / n1 + iyy * iyz / n2));
            }
        }
        smoothness_system(lv, p.omega);
        for _ in 0..p.inner {
            for colour in 0..2 {
                sor_colour(lv, colour, keep);
            }
        }
    }
    for q in 0..npix {
        lv.u[q] += lv.du[q];
        lv.v[q] += lv.dv[q];
    }
}

/// Smoothness weights from forward differences of the current flow
/// `u + du`, one per pixel for its right edge (`er`) and its lower edge
/// (`ed`), zero for edges past the image.
#[inline(always)]
fn smoothness_weights(lv: &mut Level, a2: f32, e2: f32) {
    let (w, h) = (lv.w, lv.h);
    let npix = w * h;
    // The current flow, in two planes not needed until the data term.
    for q in 0..npix {
        lv.a11[q] = lv.u[q] + lv.du[q];
        lv.a12[q] = lv.v[q] + lv.dv[q];
    }
    for y in 0..h {
        let r = y * w;
        let (cu, cv) = (&lv.a11[r..r + w], &lv.a12[r..r + w]);
        let yn = if y + 1 < h { r + w } else { r };
        let (nu, nv) = (&lv.a11[yn..yn + w], &lv.a12[yn..yn + w]);
        let (er, ed) = (&mut lv.er[r..r + w], &mut lv.ed[r..r + w]);
        for x in 0..w - 1 {
            let (ux, vx) = (cu[x + 1] - cu[x], cv[x + 1] - cv[x]);
            let (uy, vy) = (nu[x] - cu[x], nv[x] - cv[x]);
            let s = a2 / (ux * ux + vx * vx + uy * uy + vy * vy + e2).sqrt();
            er[x] = s;
            ed[x] = s;
        }
        let x = w - 1;
        let (uy, vy) = (nu[x] - cu[x], nv[x] - cv[x]);
        er[x] = 0.0;
        ed[x] = a2 / (uy * uy + vy * vy + e2).sqrt();
        if y + 1 == h {
            ed.fill(0.0);
        }
    }
}

/// Adds the smoothness term's share to the system (about the flow before
/// refinement) and turns the diagonals into relaxed inverses
/// `omega / a`, stored over `a11` and `a22`.
#[inline(always)]
fn smoothness_system(lv: &mut Level, omega: f32) {
    let (w, h) = (lv.w, lv.h);
    // First and last rows: neighbours checked one by one.
    for y in [0, h - 1] {
        for x in 0..w {
            let q = y * w + x;
            let (uq, vq) = (lv.u[q], lv.v[q]);
            let (mut sw, mut bu, mut bv) = (0.0f32, 0.0f32, 0.0f32);
            let mut add = |wt: f32, n: usize| {
                sw += wt;
                bu += wt * (lv.u[n] - uq);
                bv += wt * (lv.v[n] - vq);
            };
            if x > 0 {
                add(lv.er[q - 1], q - 1);
            }
            if x + 1 < w {
                add(lv.er[q], q + 1);
            }
            if y > 0 {
                add(lv.ed[q - w], q - w);
            }
            if y + 1 < h {
                add(lv.ed[q], q + w);
            }
            lv.b1[q] += bu;
            lv.b2[q] += bv;
            lv.a11[q] = omega / (lv.a11[q] + sw);
            lv.a22[q] = omega / (lv.a22[q] + sw);
        }
    }
    // Interior rows: every neighbour index exists, and the weights of the
    // missing neighbours at the row ends are zero.
    if h < 3 {
        return;
    }
    let (u, v) = (&lv.u[..w * h], &lv.v[..w * h]);
    let (er, ed) = (&lv.er[..w * h], &lv.ed[..w * h]);
    for q in w..w * (h - 1) {
        let (uq, vq) = (u[q], v[q]);
        let (wl, wr, wu, wd) = (er[q - 1], er[q], ed[q - w], ed[q]);
        let sw = (wl + wr) + (wu + wd);
        let bu = wl * (u[q - 1] - uq)
            + wr * (u[q + 1] - uq)
            + wu * (u[q - w] - uq)
            + wd * (u[q + w] - uq);
        let bv = wl * (v[q - 1] - vq)
            + wr * (v[q + 1] - vq)
            + wu * (v[q - w] - vq)
            + wd * (v[q + w] - vq);
        lv.b1[q] += bu;
        lv.b2[q] += bv;
        lv.a11[q] = omega / (lv.a11[q] + sw);
        lv.a22[q] = omega / (lv.a22[q] + sw);
    }
}

/// One half-sweep of red-black SOR: every pixel with `(x + y) % 2 ==
/// colour`. Such a pixel depends only on pixels of the other colour, which
/// this half-sweep leaves alone, so each row is computed whole into
/// scratch (a plain loop the compiler vectorises; the other colour's half
/// is discarded), and then this colour's pixels are stored: no store is
/// read back within the row.
#[inline(always)]
fn sor_colour(lv: &mut Level, colour: usize, keep: f32) {
    let (w, h) = (lv.w, lv.h);
    for y in 0..h {
        let r = y * w;
        let interior = y > 0 && y + 1 < h;
        let x0 = if interior {
            fn row(p: &[f32], o: usize, w: usize) -> &[f32] {
                &p[o..o + w]
            }
            // Rows of the planes around this one, all of length `w`.
            let (du_u, du_c, du_d) = (
                row(&lv.du, r - w, w),
                row(&lv.du, r, w),
                row(&lv.du, r + w, w),
            );
            let (dv_u, dv_c, dv_d) = (
                row(&lv.dv, r - w, w),
                row(&lv.dv, r, w),
                row(&lv.dv, r + w, w),
            );
            let (er, ed_u, ed_d) = (row(&lv.er, r, w), row(&lv.ed, r - w, w), row(&lv.ed, r, w));
            let (b1, b2, a12) = (row(&lv.b1, r, w), row(&lv.b2, r, w), row(&lv.a12, r, w));
            let (i1, i2) = (row(&lv.a11, r, w), row(&lv.a22, r, w));
            let (tu, tv) = (&mut lv.row_u[..w], &mut lv.row_v[..w]);
            for x in 1..w - 1 {
                let su = er[x - 1] * du_c[x - 1]
                    + er[x] * du_c[x + 1]
                    + ed_u[x] * du_u[x]
                    + ed_d[x] * du_d[x];
                let sv = er[x - 1] * dv_c[x - 1]
                    + er[x] * dv_c[x + 1]
                    + ed_u[x] * dv_u[x]
                    + ed_d[x] * dv_d[x];
                let (a, b) = sor_update(
                    du_c[x], dv_c[x], su, sv, b1[x], b2[x], a12[x], i1[x], i2[x], keep,
                );
                tu[x] = a;
                tv[x] = b;
            }
            w - 1
        } else {
            0
        };
        // The rest of the row, and whole first and last rows, one by one.
        let mut x = x0 + (y + x0 + colour) % 2;
        while x < w {
            let (a, b) = sor_pixel_checked(lv, x, y, keep);
            lv.row_u[x] = a;
            lv.row_v[x] = b;
            x += 2;
        }
        if interior && (y + colour).is_multiple_of(2) {
            let (a, b) = sor_pixel_checked(lv, 0, y, keep);
            lv.row_u[0] = a;
            lv.row_v[0] = b;
        }
        let mut x = (y + colour) % 2;
        while x < w {
            lv.du[r + x] = lv.row_u[x];
            lv.dv[r + x] = lv.row_v[x];
            x += 2;
        }
    }
}
