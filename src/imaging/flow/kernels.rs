//! The flow kernels, written lane-wise on fixed 8-wide patch rows so that
//! the compiler vectorises them. `scalar.rs`, `sse41.rs` and `avx2.rs`
//! compile these same bodies for their instruction set (no FMA contraction,
//! no reassociation of sums: the results agree across levels to float
//! rounding of the vector widths, see the tests' stated epsilon).

use super::Level;

/// Patch side, pixels.
pub const PS: usize = 8;
/// Replicated border around every padded `I1` level, pixels.
pub const BORDER: usize = 16;

type Patch = [[f32; PS]; PS];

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

/// Mean-normalised SSD of `I1` warped by `(u, v)` against the template.
#[inline(always)]
fn cost(lv: &Level, t: &Patch, px: usize, py: usize, u: f32, v: f32, w: &mut Patch) -> f32 {
    let (ox, oy) = clamp_origin(lv, px, py, u, v);
    warp_patch(&lv.i1p, lv.pstride, ox, oy, w);
    let mut d = [[0.0f32; PS]; PS];
    let mut d2 = [[0.0f32; PS]; PS];
    for r in 0..PS {
        for c in 0..PS {
            d[r][c] = w[r][c] - t[r][c];
            d2[r][c] = d[r][c] * d[r][c];
        }
    }
    let s = hsum(&d);
    hsum(&d2) - s * s / (PS * PS) as f32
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

/// Inverse-compositional Gauss-Newton search of every patch of a level
/// (Kroeger et al. 2016, Sec. 2.1), with mean normalisation. Each patch
/// starts from the best of: the coarser level's dense flow at its centre,
/// and the results of its left and upper neighbours (spatial propagation).
/// A patch whose final cost is worse than its start, or that moved further
/// than a patch size, keeps its start.
#[inline(always)]
pub fn search_level(lv: &mut Level, iterations: u32, min_step: f32) {
    let n = (PS * PS) as f32;
    let (nx, ny) = (lv.npx, lv.npy);
    let mut w = [[0.0f32; PS]; PS];
    for j in 0..ny {
        let py = lv.patch_y(j);
        for i in 0..nx {
            let px = lv.patch_x(i);
            let t = load(&lv.i0, lv.w, px, py);
            let gx = load(&lv.ix, lv.w, px, py);
            let gy = load(&lv.iy, lv.w, px, py);
            // Hessian of the mean-normalised template.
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
            let (sgx, sgy) = (hsum(&gx), hsum(&gy));
            let h11 = hsum(&hxx) - sgx * sgx / n;
            let h12 = hsum(&hxy) - sgx * sgy / n;
            let h22 = hsum(&hyy) - sgy * sgy / n;
            let det = h11 * h22 - h12 * h12;
            // Candidates: coarse init, left, up.
            let c0 = lv.dense_at(px + PS / 2, py + PS / 2);
            let mut best = c0;
            let mut best_cost = cost(lv, &t, px, py, c0[0], c0[1], &mut w);
            let k = j * nx + i;
            let mut cands = [[f32::NAN; 2]; 2];
            if i > 0 {
                cands[0] = [lv.pu[k - 1], lv.pv[k - 1]];
            }
            if j > 0 {
                cands[1] = [lv.pu[k - nx], lv.pv[k - nx]];
            }
            for c in cands {
                if c[0].is_nan() {
                    continue;
                }
                let cc = cost(lv, &t, px, py, c[0], c[1], &mut w);
                if cc < best_cost {
                    best_cost = cc;
                    best = c;
                }
            }
            let start = best;
            let (mut u, mut v) = (start[0], start[1]);
            if det.abs() > 1e-6 * (h11 * h22).abs().max(1e-12) && det > 0.0 {
                let (i11, i12, i22) = (h22 / det, -h12 / det, h11 / det);
                for _ in 0..iterations {
                    let (ox, oy) = clamp_origin(lv, px, py, u, v);
                    warp_patch(&lv.i1p, lv.pstride, ox, oy, &mut w);
                    let mut d = [[0.0f32; PS]; PS];
                    let mut bxm = [[0.0f32; PS]; PS];
                    let mut bym = [[0.0f32; PS]; PS];
                    for r in 0..PS {
                        for c in 0..PS {
                            d[r][c] = w[r][c] - t[r][c];
                            bxm[r][c] = gx[r][c] * d[r][c];
                            bym[r][c] = gy[r][c] * d[r][c];
                        }
                    }
                    let md = hsum(&d) / n;
                    let bx = hsum(&bxm) - sgx * md;
                    let by = hsum(&bym) - sgy * md;
                    let du = i11 * bx + i12 * by;
                    let dv = i12 * bx + i22 * by;
                    u -= du;
                    v -= dv;
                    if du * du + dv * dv < min_step * min_step {
                        break;
                    }
                }
                let moved = (u - start[0]).powi(2) + (v - start[1]).powi(2);
                let end_cost = cost(lv, &t, px, py, u, v, &mut w);
                let worse = end_cost.is_nan() || end_cost > best_cost;
                if worse || moved > (PS * PS) as f32 || !u.is_finite() || !v.is_finite() {
                    u = start[0];
                    v = start[1];
                }
            }
            lv.pu[k] = u;
            lv.pv[k] = v;
        }
    }
}

/// Densification (Sec. 2.2): every pixel's flow is the average of the
/// patches covering it, weighted by `1 / max(1, |I1(x + u_i) - I0(x)|)`.
#[inline(always)]
pub fn densify_level(lv: &mut Level) {
    let npix = lv.w * lv.h;
    lv.acc_u[..npix].fill(0.0);
    lv.acc_v[..npix].fill(0.0);
    lv.acc_w[..npix].fill(0.0);
    let mut w = [[0.0f32; PS]; PS];
    for j in 0..lv.npy {
        let py = lv.patch_y(j);
        for i in 0..lv.npx {
            let px = lv.patch_x(i);
            let k = j * lv.npx + i;
            let (u, v) = (lv.pu[k], lv.pv[k]);
            let (ox, oy) = clamp_origin(lv, px, py, u, v);
            warp_patch(&lv.i1p, lv.pstride, ox, oy, &mut w);
            for (r, wr) in w.iter().enumerate() {
                let o = (py + r) * lv.w + px;
                let t = &lv.i0[o..o + PS];
                let au = &mut lv.acc_u[o..o + PS];
                for c in 0..PS {
                    let e = 1.0 / (wr[c] - t[c]).abs().max(1.0);
                    au[c] += e * u;
                }
                let av = &mut lv.acc_v[o..o + PS];
                for c in 0..PS {
                    let e = 1.0 / (wr[c] - t[c]).abs().max(1.0);
                    av[c] += e * v;
                }
                let aw = &mut lv.acc_w[o..o + PS];
                for c in 0..PS {
                    aw[c] += 1.0 / (wr[c] - t[c]).abs().max(1.0);
                }
            }
        }
    }
    for p in 0..npix {
        let a = lv.acc_w[p];
        lv.u[p] = lv.acc_u[p] / a;
        lv.v[p] = lv.acc_v[p] / a;
    }
}

/// One SOR update of the total flow at `(x, y)` with bounds checks (border
/// rows), the same arithmetic as the interior loop of [`refine_level`].
#[inline(always)]
fn sor_pixel_checked(lv: &mut Level, x: usize, y: usize, keep: f32) {
    let w = lv.w;
    let q = y * w + x;
    let (mut su, mut sv) = (0.0f32, 0.0f32);
    if x > 0 {
        su += lv.psi_d[q - 1] * lv.du[q - 1];
        sv += lv.psi_d[q - 1] * lv.dv[q - 1];
    }
    if x + 1 < w {
        su += lv.psi_d[q] * lv.du[q + 1];
        sv += lv.psi_d[q] * lv.dv[q + 1];
    }
    if y > 0 {
        su += lv.psi_g[q - w] * lv.du[q - w];
        sv += lv.psi_g[q - w] * lv.dv[q - w];
    }
    if y + 1 < lv.h {
        su += lv.psi_g[q] * lv.du[q + w];
        sv += lv.psi_g[q] * lv.dv[q + w];
    }
    let a12 = lv.c_a12[q];
    let nu = keep * lv.du[q] + lv.c_inv1[q] * (lv.c_b1[q] - a12 * lv.dv[q] + su);
    lv.du[q] = nu;
    lv.dv[q] = keep * lv.dv[q] + lv.c_inv2[q] * (lv.c_b2[q] - a12 * nu + sv);
}

/// Variational refinement (Sec. 2.3, after Brox et al.): `outer` fixed-point
/// iterations of a linearised brightness-constancy plus gradient-constancy
/// data term with a total-variation smoothness term (Charbonnier
/// penalties), each solved for the flow increment by `inner` in-place SOR
/// sweeps.
#[inline(always)]
pub fn refine_level(lv: &mut Level, p: &super::VariationalParams) {
    let (w, h) = (lv.w, lv.h);
    if w < 3 || h < 3 {
        return;
    }
    let npix = w * h;
    // Warped I1 and its gradients; temporal differences.
    for y in 0..h {
        for x in 0..w {
            let q = y * w + x;
            let sx = (x + BORDER) as f32 + lv.u[q];
            let sy = (y + BORDER) as f32 + lv.v[q];
            let maxx = (w + 2 * BORDER - 2) as f32;
            let maxy = (h + 2 * BORDER - 2) as f32;
            let (sx, sy) = (sx.clamp(0.0, maxx), sy.clamp(0.0, maxy));
            let (x0, y0) = (sx.floor(), sy.floor());
            let (fx, fy) = (sx - x0, sy - y0);
            let b = y0 as usize * lv.pstride + x0 as usize;
            let i = &lv.i1p;
            lv.warped[q] = (1.0 - fy) * ((1.0 - fx) * i[b] + fx * i[b + 1])
                + fy * ((1.0 - fx) * i[b + lv.pstride] + fx * i[b + lv.pstride + 1]);
        }
    }
    for y in 0..h {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let q = y * w + x;
            let wx = 0.5 * (lv.warped[y * w + xp] - lv.warped[y * w + xm]);
            let wy = 0.5 * (lv.warped[yp * w + x] - lv.warped[ym * w + x]);
            // Average of the two images' gradients (a symmetric linearisation).
            lv.rx[q] = 0.5 * (wx + lv.ix[q]);
            lv.ry[q] = 0.5 * (wy + lv.iy[q]);
            lv.rt[q] = lv.warped[q] - lv.i0[q];
        }
    }
    // Gradient-constancy terms: derivatives of the gradients.
    for y in 0..h {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let q = y * w + x;
            lv.gxx[q] = 0.5 * (lv.rx[y * w + xp] - lv.rx[y * w + xm]);
            lv.gxy[q] = 0.5 * (lv.rx[yp * w + x] - lv.rx[ym * w + x]);
            lv.gyy[q] = 0.5 * (lv.ry[yp * w + x] - lv.ry[ym * w + x]);
            // Temporal change of the gradients: warped gradient minus I0's.
            let wx = 0.5 * (lv.warped[y * w + xp] - lv.warped[y * w + xm]);
            let wy = 0.5 * (lv.warped[yp * w + x] - lv.warped[ym * w + x]);
            lv.gxt[q] = wx - lv.ix[q];
            lv.gyt[q] = wy - lv.iy[q];
        }
    }
    lv.du[..npix].fill(0.0);
    lv.dv[..npix].fill(0.0);
    let eps2 = p.epsilon * p.epsilon;
    for _ in 0..p.outer {
        // Robust weights of the data terms and the smoothness term.
        for q in 0..npix {
            let (du, dv) = (lv.du[q], lv.dv[q]);
            let e = lv.rx[q] * du + lv.ry[q] * dv + lv.rt[q];
            let ex = lv.gxx[q] * du + lv.gxy[q] * dv + lv.gxt[q];
            let ey = lv.gxy[q] * du + lv.gyy[q] * dv + lv.gyt[q];
            lv.psi_d[q] = p.delta / (e * e + eps2).sqrt();
            lv.psi_g[q] = p.gamma / (ex * ex + ey * ey + eps2).sqrt();
        }
        for y in 0..h {
            for x in 0..w {
                let q = y * w + x;
                let xp = if x + 1 < w { q + 1 } else { q };
                let yp = if y + 1 < h { q + w } else { q };
                let ux = lv.u[xp] + lv.du[xp] - lv.u[q] - lv.du[q];
                let uy = lv.u[yp] + lv.du[yp] - lv.u[q] - lv.du[q];
                let vx = lv.v[xp] + lv.dv[xp] - lv.v[q] - lv.dv[q];
                let vy = lv.v[yp] + lv.dv[yp] - lv.v[q] - lv.dv[q];
                lv.psi_s[q] = p.alpha / (ux * ux + uy * uy + vx * vx + vy * vy + eps2).sqrt();
            }
        }
        // Per outer iteration: the 2x2 systems with their smoothness
        // diagonals folded in and inverted, stored over the data planes.
        // Nested loops, not q / w and q % w: an integer division per pixel
        // cost more than the rest of this loop.
        for (y, x) in (0..h).flat_map(|y| (0..w).map(move |x| (y, x))) {
            let q = y * w + x;
            let pd = lv.psi_d[q];
            let pg = lv.psi_g[q];
            let (ix, iy, it) = (lv.rx[q], lv.ry[q], lv.rt[q]);
            let (gxx, gxy, gyy) = (lv.gxx[q], lv.gxy[q], lv.gyy[q]);
            let (gxt, gyt) = (lv.gxt[q], lv.gyt[q]);
            let mut sw = 0.0f32;
            if x > 0 {
                sw += lv.psi_s[q - 1];
            }
            if x + 1 < w {
                sw += lv.psi_s[q];
            }
            if y > 0 {
                sw += lv.psi_s[q - w];
            }
            if y + 1 < h {
                sw += lv.psi_s[q];
            }
            let a11 = pd * ix * ix + pg * (gxx * gxx + gxy * gxy);
            let a12 = pd * ix * iy + pg * (gxx * gxy + gxy * gyy);
            let a22 = pd * iy * iy + pg * (gxy * gxy + gyy * gyy);
            let b1 = -(pd * ix * it + pg * (gxx * gxt + gxy * gyt));
            let b2 = -(pd * iy * it + pg * (gxy * gxt + gyy * gyt));
            // Sweeps work on the total flow t = u + du:
            //   t_new = (1 - omega) t + omega (E - a12 t_other + sum s_n t_n) / (a + sw)
            // with E1 = b1 + a11 u + a12 v and E2 = b2 + a22 v + a12 u.
            let (uq, vq) = (lv.u[q], lv.v[q]);
            lv.c_a12[q] = a12;
            lv.c_b1[q] = b1 + a11 * uq + a12 * vq;
            lv.c_b2[q] = b2 + a22 * vq + a12 * uq;
            lv.c_inv1[q] = p.omega / (a11 + sw).max(1e-9);
            lv.c_inv2[q] = p.omega / (a22 + sw).max(1e-9);
        }
        // Edge weights to the right and downwards, zero past the border
        // (stored over the data-term weights, no longer needed).
        for y in 0..h {
            for x in 0..w {
                let q = y * w + x;
                lv.psi_d[q] = if x + 1 < w { lv.psi_s[q] } else { 0.0 };
                lv.psi_g[q] = if y + 1 < h { lv.psi_s[q] } else { 0.0 };
            }
        }
        for q in 0..npix {
            lv.du[q] += lv.u[q];
            lv.dv[q] += lv.v[q];
        }
        let keep = 1.0 - p.omega;
        for _ in 0..p.inner {
            // First and last rows: neighbours checked one by one.
            for y in [0, h - 1] {
                for x in 0..w {
                    sor_pixel_checked(lv, x, y, keep);
                }
            }
            // Interior rows: every neighbour index exists; the weights of
            // the missing ones at the left and right ends are zero.
            for y in 1..h - 1 {
                let r = y * w;
                let (sr, sd) = (&lv.psi_d[..], &lv.psi_g[..]);
                let (tu, tv) = (&mut lv.du[..], &mut lv.dv[..]);
                for q in r..r + w {
                    let (wl, wr, wu, wd) = (sr[q - 1], sr[q], sd[q - w], sd[q]);
                    let su = wl * tu[q - 1] + wr * tu[q + 1] + wu * tu[q - w] + wd * tu[q + w];
                    let sv = wl * tv[q - 1] + wr * tv[q + 1] + wu * tv[q - w] + wd * tv[q + w];
                    let a12 = lv.c_a12[q];
                    let nu = keep * tu[q] + lv.c_inv1[q] * (lv.c_b1[q] - a12 * tv[q] + su);
                    tu[q] = nu;
                    tv[q] = keep * tv[q] + lv.c_inv2[q] * (lv.c_b2[q] - a12 * nu + sv);
                }
            }
        }
        for q in 0..npix {
            lv.du[q] -= lv.u[q];
            lv.dv[q] -= lv.v[q];
        }
    }
    for q in 0..npix {
        lv.u[q] += lv.du[q];
        lv.v[q] += lv.dv[q];
    }
}
