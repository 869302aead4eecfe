//! The keyer's last steps (steps 4 and 5 of [`super`]): spill suppression
//! on the matte's rim, the square filters and thin-strand removal, and the
//! clean-up of speckles, holes and small pieces.

use super::{KeyParams, KeyScratch, Source, grown, integral_plane, nearest, others, refill};
use crate::imaging::RgbaImage;
use crate::simd::SimdLevel;

/// A rectangle of the image, `x0..x1` by `y0..y1`, outside which the matte
/// is zero and stays zero.
#[derive(Clone, Copy, Debug)]
pub(super) struct Region {
    pub(super) x0: usize,
    pub(super) y0: usize,
    pub(super) x1: usize,
    pub(super) y1: usize,
}

/// Limits the key channel of every garment pixel within `band` pixels of
/// the matte's edge to that of the best-matching "deep" garment pixel
/// nearby (opaque, farther than `band` from any non-opaque pixel; matched on
/// the two non-key channels), times alpha. Spill is backdrop light on the
/// garment's rim and raises the key channel only; the deep interior has
/// none, so the rim may not be more key-coloured than the same colour there.
/// Where no deep pixel of a matching colour is near (thin parts, colours
/// found only on the rim), the classic limit applies: the key channel may
/// not exceed the larger of the other two.
pub(super) fn suppress_spill(
    img: &mut RgbaImage,
    kc: usize,
    band: usize,
    reg: Region,
    s: &mut KeyScratch,
) {
    if band == 0 {
        return;
    }
    let stride = img.width as usize;
    // Local coordinates inside the region from here on.
    let (w, h) = (reg.x1 - reg.x0, reg.y1 - reg.y0);
    let at = |x: usize, y: usize| ((reg.y0 + y) * stride + reg.x0 + x) * 4;
    let iw = w + 1;
    // Every entry past the first row and column is written below.
    let opaque = integral_plane(&mut s.opaque, iw, h + 1, 0u32);
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += u32::from(img.data[at(x, y) + 3] == 255);
            opaque[(y + 1) * iw + x + 1] = opaque[y * iw + x + 1] + row;
        }
    }
    // Deep: the whole (2 band + 1)^2 window inside the region and opaque
    // (rows and columns within `band` of the region's edge never are).
    let deep = refill(&mut s.deep, w * h, false);
    let r = band;
    let area = ((2 * r + 1) * (2 * r + 1)) as u32;
    if w > 2 * r && h > 2 * r {
        for y in r..h - r {
            let (top, bot) = (&opaque[(y - r) * iw..], &opaque[(y + r + 1) * iw..]);
            let n = w - 2 * r;
            let d = &mut deep[y * w + r..y * w + r + n];
            let (tl, tr) = (&top[..n], &top[2 * r + 1..2 * r + 1 + n]);
            let (bl, br) = (&bot[..n], &bot[2 * r + 1..2 * r + 1 + n]);
            for i in 0..n {
                let s = br[i]
                    .wrapping_add(tl[i])
                    .wrapping_sub(tr[i])
                    .wrapping_sub(bl[i]);
                d[i] = s == area;
            }
        }
    }
    // Per row, the running count of deep pixels (`w + 1` entries a row):
    // window rows without one are skipped.
    // Every entry past each row's first is written below.
    let counts = grown(&mut s.deep_counts, (w + 1) * h, 0u32);
    for r in counts.chunks_exact_mut(w + 1) {
        r[0] = 0;
    }
    for y in 0..h {
        let mut c = 0u32;
        let row = &mut counts[y * (w + 1) + 1..(y + 1) * (w + 1)];
        for (o, &d) in row.iter_mut().zip(&deep[y * w..(y + 1) * w]) {
            c += u32::from(d);
            *o = c;
        }
    }
    let deep = &*deep;
    let counts = &*counts;
    let (o1, o2) = others(kc);
    let level = s.simd.unwrap_or_else(SimdLevel::detect);
    let near1 = refill(&mut s.near1, w * h, f32::INFINITY);
    let near2 = refill(&mut s.near2, w * h, f32::INFINITY);
    let near_key = refill(&mut s.near_key, w * h, 0u8);
    for y in 0..h {
        for x in 0..w {
            if deep[y * w + x] {
                let j = at(x, y);
                near1[y * w + x] = img.data[j + o1] as f32;
                near2[y * w + x] = img.data[j + o2] as f32;
                near_key[y * w + x] = img.data[j + kc];
            }
        }
    }
    let reach = band + 3;
    for y in 0..h {
        for x in 0..w {
            let i = at(x, y);
            let a = img.data[i + 3];
            if a == 0 || deep[y * w + x] {
                continue;
            }
            // The deep pixel whose non-key channels (which spill leaves
            // alone) match this pixel's best gives the key channel's limit.
            let af = a as f32 / 255.0;
            let (c1, c2) = (img.data[i + o1] as f32 / af, img.data[i + o2] as f32 / af);
            // The first smallest distance in row-major order, row by row.
            let (mut best, mut best_key) = (f32::INFINITY, 0u8);
            let (xa, xb) = (x.saturating_sub(reach), (x + reach + 1).min(w));
            for yy in y.saturating_sub(reach)..(y + reach + 1).min(h) {
                let cr = &counts[yy * (w + 1)..];
                if cr[xb] == cr[xa] {
                    continue;
                }
                let row = yy * w;
                let (d, k) = nearest::row_min(
                    level,
                    &near1[row + xa..row + xb],
                    &near2[row + xa..row + xb],
                    c1,
                    c2,
                );
                if d < best {
                    best = d;
                    best_key = near_key[row + xa + k];
                }
            }
            // A match farther than 20 levels per channel is another colour
            // (no deep pixel near: infinite).
            let limit = if best <= 800.0 {
                ((best_key as u32 * a as u32 + 127) / 255) as u8
            } else {
                img.data[i + o1].max(img.data[i + o2])
            };
            img.data[i + kc] = img.data[i + kc].min(limit);
        }
    }
}

/// [`square_filter`] for masks of 0 and 1 only, in time independent of
/// `r`: a pixel's window (outside the mask counting as 1 for min, 0 for
/// max, as there) is summed by a running count along the rows, then along
/// the columns (`cols` holds one count per column); min is "all ones",
/// max "any one". Gives the same mask as `square_filter` on such input.
#[allow(clippy::too_many_arguments)]
pub(super) fn binary_square_filter(
    m: &[u8],
    w: usize,
    h: usize,
    r: usize,
    grow: bool,
    tmp: &mut [u8],
    out: &mut [u8],
    cols: &mut Vec<u32>,
) {
    let full = (2 * r + 1) as u32;
    let edge = u32::from(!grow);
    let decide = |ones: u32| -> u8 {
        if grow {
            u8::from(ones > 0)
        } else {
            u8::from(ones == full)
        }
    };
    // Ones of `line[i]` for i in [c - r, c + r], the outside counting `edge`.
    let outside = |c: usize, len: usize| -> u32 {
        (r.saturating_sub(c) + (c + r + 1).saturating_sub(len)) as u32 * edge
    };
    // Rows: a prefix count of the row's ones; the window sum is a
    // difference of two of its entries (the edges add the outside).
    for y in 0..h {
        let row = &m[y * w..(y + 1) * w];
        cols.clear();
        cols.push(0);
        let mut acc = 0u32;
        cols.extend(row.iter().map(|&v| {
            acc += v as u32;
            acc
        }));
        let pre = &cols[..w + 1];
        let t = &mut tmp[y * w..(y + 1) * w];
        let general = |x: usize| {
            let (lo, hi) = (x.saturating_sub(r), (x + r + 1).min(w));
            decide(pre[hi] - pre[lo] + outside(x, w))
        };
        if w > 2 * r {
            for (x, o) in t[..r].iter_mut().enumerate() {
                *o = general(x);
            }
            for ((o, &hi), &lo) in t[r..w - r].iter_mut().zip(&pre[2 * r + 1..]).zip(pre) {
                *o = decide(hi - lo);
            }
            for (x, o) in t.iter_mut().enumerate().skip(w - r) {
                *o = general(x);
            }
        } else {
            for (x, o) in t.iter_mut().enumerate() {
                *o = general(x);
            }
        }
    }
    cols.clear();
    cols.resize(w, 0);
    for y in 0..(r + 1).min(h) {
        for (c, &v) in cols.iter_mut().zip(&tmp[y * w..(y + 1) * w]) {
            *c += v as u32;
        }
    }
    for y in 0..h {
        let o = outside(y, h);
        for (x, &c) in cols.iter().enumerate() {
            out[y * w + x] = decide(c + o);
        }
        if y + r + 1 < h {
            for (c, &v) in cols.iter_mut().zip(&tmp[(y + r + 1) * w..(y + r + 2) * w]) {
                *c += v as u32;
            }
        }
        if y >= r {
            for (c, &v) in cols.iter_mut().zip(&tmp[(y - r) * w..(y - r + 1) * w]) {
                *c -= v as u32;
            }
        }
    }
}

/// Square min (`grow = false`) or max filter of radius `r` over a `w x h`
/// mask, separable: rows into `tmp`, then columns back into `out` (the
/// reference of [`binary_square_filter`]).
#[cfg(test)]
pub(super) fn square_filter(
    m: &[u8],
    w: usize,
    h: usize,
    r: usize,
    grow: bool,
    tmp: &mut [u8],
    out: &mut [u8],
) {
    let pick = |a: u8, b: u8| if grow { a.max(b) } else { a.min(b) };
    let edge = if grow { 0 } else { 1 };
    for y in 0..h {
        for x in 0..w {
            let mut v = m[y * w + x];
            for d in 1..=r {
                let l = if x >= d { m[y * w + x - d] } else { edge };
                let rr = if x + d < w { m[y * w + x + d] } else { edge };
                v = pick(v, pick(l, rr));
            }
            tmp[y * w + x] = v;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut v = tmp[y * w + x];
            for d in 1..=r {
                let u = if y >= d { tmp[(y - d) * w + x] } else { edge };
                let dn = if y + d < h {
                    tmp[(y + d) * w + x]
                } else {
                    edge
                };
                v = pick(v, pick(u, dn));
            }
            out[y * w + x] = v;
        }
    }
}

/// Removes thin strands: the opaque matte is opened (eroded, then dilated,
/// by `r`), and every pixel farther than `r + 2` from the opened body is
/// cleared, soft edges near the body kept.
pub(super) fn remove_thin_strands(
    img: &mut RgbaImage,
    r: usize,
    reg: Region,
    masks: &mut [Vec<u8>; 4],
    cols: &mut Vec<u32>,
) {
    if r == 0 {
        return;
    }
    let stride = img.width as usize;
    let (w, h) = (reg.x1 - reg.x0, reg.y1 - reg.y0);
    let at = |x: usize, y: usize| (reg.y0 + y) * stride + reg.x0 + x;
    let [hard, tmp, a, b] = masks;
    let hard = refill(hard, w * h, 0u8);
    for y in 0..h {
        for x in 0..w {
            hard[y * w + x] = (img.data[at(x, y) * 4 + 3] >= 128) as u8;
        }
    }
    let tmp = refill(tmp, w * h, 0u8);
    let a = refill(a, w * h, 0u8);
    let b = refill(b, w * h, 0u8);
    binary_square_filter(hard, w, h, r, false, tmp, a, cols);
    binary_square_filter(a, w, h, r, true, tmp, b, cols);
    binary_square_filter(b, w, h, r + 2, true, tmp, a, cols);
    for y in 0..h {
        for x in 0..w {
            if a[y * w + x] == 0 {
                let i = at(x, y) * 4;
                img.data[i..i + 4].copy_from_slice(&[0, 0, 0, 0]);
            }
        }
    }
}

/// Removes small matte pieces and fills small enclosed holes, inside the
/// region (whose one-pixel rim is matte-free, so a background piece that
/// reaches the rim is connected to the backdrop outside).
pub(super) fn clean_up(
    img: &mut RgbaImage,
    src: &Source<'_>,
    p: &KeyParams,
    reg: Region,
    s: &mut KeyScratch,
) {
    let stride = img.width as usize;
    let (w, h) = (reg.x1 - reg.x0, reg.y1 - reg.y0);
    let at = |x: usize, y: usize| (reg.y0 + y) * stride + reg.x0 + x;
    // Local copy of the region's alpha: the labelling reads it directly.
    let KeyScratch {
        la,
        runs,
        parent,
        comps,
        ..
    } = s;
    let la = refill(la, w * h, 0u8);
    for y in 0..h {
        let row = &img.data[at(0, y) * 4..at(w, y) * 4];
        for (o, px) in la[y * w..(y + 1) * w].iter_mut().zip(row.chunks_exact(4)) {
            *o = px[3];
        }
    }
    // Pass 1: speckles (components of alpha > 0).
    // Pass 2: holes (components of alpha < 128 not touching the rim).
    for pass in 0..2 {
        let limit = if pass == 0 {
            p.min_speckle_px
        } else {
            p.max_hole_px
        } as usize;
        if limit == 0 {
            continue;
        }
        if pass == 0 {
            label_runs(la, w, h, |a| a > 0, runs, parent, comps);
        } else {
            label_runs(la, w, h, |a| a < 128, runs, parent, comps);
        }
        for r in runs.iter() {
            let c = comps[parent[r.id as usize] as usize];
            if c.size as usize >= limit || (pass == 1 && c.rim) {
                continue;
            }
            let (y, x0, x1) = (r.y as usize, r.x0 as usize, r.x1 as usize);
            if pass == 0 {
                img.data[at(x0, y) * 4..at(x1, y) * 4].fill(0);
                la[y * w + x0..y * w + x1].fill(0);
            } else {
                for x in x0..x1 {
                    let i = at(x, y);
                    let c = src.rgb(i);
                    img.data[i * 4..i * 4 + 4].copy_from_slice(&[c[0], c[1], c[2], 255]);
                }
                la[y * w + x0..y * w + x1].fill(255);
            }
        }
    }
    if p.min_piece_share > 0.0 {
        // The components of non-zero alpha smaller than the share of the
        // largest one go.
        label_runs(la, w, h, |a| a > 0, runs, parent, comps);
        let Some(largest) = runs
            .iter()
            .map(|r| comps[parent[r.id as usize] as usize].size)
            .max()
        else {
            return;
        };
        let min = (largest as f64 * f64::from(p.min_piece_share)).ceil() as usize;
        for r in runs.iter() {
            if (comps[parent[r.id as usize] as usize].size as usize) < min {
                let (y, x0, x1) = (r.y as usize, r.x0 as usize, r.x1 as usize);
                img.data[at(x0, y) * 4..at(x1, y) * 4].fill(0);
            }
        }
    }
}

/// A horizontal run of pixels `x0..x1` of row `y`, `id` its index.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Run {
    y: u32,
    x0: u32,
    x1: u32,
    id: u32,
}

/// A connected component: its pixel count and whether it touches the
/// region's rim.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Comp {
    size: u32,
    rim: bool,
}

fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let g = parent[parent[a as usize] as usize];
        parent[a as usize] = g;
        a = g;
    }
    a
}

/// The 4-neighbour connected components of the pixels of `la` (`w x h`,
/// rows packed) where `inside` holds, as row runs: `runs` in row order,
/// `parent[run.id]` the id of the component's root run after the call, and
/// `comps[root]` the component's size and rim contact.
fn label_runs(
    la: &[u8],
    w: usize,
    h: usize,
    inside: impl Fn(u8) -> bool,
    runs: &mut Vec<Run>,
    parent: &mut Vec<u32>,
    comps: &mut Vec<Comp>,
) {
    runs.clear();
    parent.clear();
    let mut prev = 0..0;
    for y in 0..h {
        let row = &la[y * w..(y + 1) * w];
        let start = runs.len();
        let mut x = 0;
        while x < w {
            if !inside(row[x]) {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && inside(row[x]) {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push(Run {
                y: y as u32,
                x0: x0 as u32,
                x1: x as u32,
                id,
            });
            parent.push(id);
        }
        // Runs of this row sharing a column with runs of the row above join
        // their components (both lists are sorted by x).
        let cur = start..runs.len();
        let (mut a, mut b) = (prev.start, cur.start);
        while a < prev.end && b < cur.end {
            let (ra, rb) = (runs[a], runs[b]);
            if ra.x0 < rb.x1 && rb.x0 < ra.x1 {
                let (pa, pb) = (find(parent, ra.id), find(parent, rb.id));
                if pa != pb {
                    let (lo, hi) = (pa.min(pb), pa.max(pb));
                    parent[hi as usize] = lo;
                }
            }
            if ra.x1 <= rb.x1 {
                a += 1;
            } else {
                b += 1;
            }
        }
        prev = cur;
    }
    comps.clear();
    comps.resize(runs.len(), Comp::default());
    for k in 0..runs.len() {
        let r = runs[k];
        let root = find(parent, r.id);
        parent[k] = root;
        let c = &mut comps[root as usize];
        c.size += r.x1 - r.x0;
        c.rim |= r.y == 0 || r.y as usize + 1 == h || r.x0 == 0 || r.x1 as usize == w;
    }
}
