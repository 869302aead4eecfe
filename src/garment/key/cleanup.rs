//! The keyer's last steps (steps 4 and 5 of [`super`]): spill suppression
//! on the matte's rim, the square filters and thin-strand removal, and the
//! clean-up of speckles, holes and small pieces.

use super::{KeyParams, KeyScratch, Source, others, refill};
use crate::imaging::RgbaImage;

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
    let opaque = refill(&mut s.opaque, iw * (h + 1), 0u32);
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += u32::from(img.data[at(x, y) + 3] == 255);
            opaque[(y + 1) * iw + x + 1] = opaque[y * iw + x + 1] + row;
        }
    }
    let full = |x: usize, y: usize, r: usize| -> bool {
        if x < r || y < r || x + r >= w || y + r >= h {
            return false;
        }
        let (x0, y0, x1, y1) = (x - r, y - r, x + r + 1, y + r + 1);
        let s = opaque[y1 * iw + x1] + opaque[y0 * iw + x0]
            - opaque[y0 * iw + x1]
            - opaque[y1 * iw + x0];
        s as usize == (2 * r + 1) * (2 * r + 1)
    };
    let deep = refill(&mut s.deep, w * h, false);
    for (i, d) in deep.iter_mut().enumerate() {
        *d = full(i % w, i / w, band);
    }
    let deep = &*deep;
    let (o1, o2) = others(kc);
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
            let mut best: Option<(f32, u8)> = None;
            for yy in y.saturating_sub(reach)..(y + reach + 1).min(h) {
                for xx in x.saturating_sub(reach)..(x + reach + 1).min(w) {
                    if deep[yy * w + xx] {
                        let j = at(xx, yy);
                        let d = (img.data[j + o1] as f32 - c1).powi(2)
                            + (img.data[j + o2] as f32 - c2).powi(2);
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, img.data[j + kc]));
                        }
                    }
                }
            }
            // A match farther than 20 levels per channel is another colour.
            let limit = match best.filter(|(d, _)| *d <= 800.0) {
                Some((_, m)) => ((m as u32 * a as u32 + 127) / 255) as u8,
                None => img.data[i + o1].max(img.data[i + o2]),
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
    for y in 0..h {
        let row = &m[y * w..(y + 1) * w];
        let mut sum: u32 = row[..(r + 1).min(w)].iter().map(|&v| v as u32).sum();
        for x in 0..w {
            tmp[y * w + x] = decide(sum + outside(x, w));
            if x + r + 1 < w {
                sum += row[x + r + 1] as u32;
            }
            if x >= r {
                sum -= row[x - r] as u32;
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
    // Local copy of the region's alpha: the flood fills index it directly.
    let KeyScratch {
        la,
        seen,
        label,
        stack,
        members,
        sizes,
        ..
    } = s;
    let la = refill(la, w * h, 0u8);
    for y in 0..h {
        for x in 0..w {
            la[y * w + x] = img.data[at(x, y) * 4 + 3];
        }
    }
    let seen = refill(seen, w * h, false);
    // Pass 1: speckles (components of alpha > 0).
    // Pass 2: holes (components of alpha < 128 not touching the rim).
    for pass in 0..2 {
        seen.iter_mut().for_each(|s| *s = false);
        let inside = |a: u8| if pass == 0 { a > 0 } else { a < 128 };
        let limit = if pass == 0 {
            p.min_speckle_px
        } else {
            p.max_hole_px
        } as usize;
        if limit == 0 {
            continue;
        }
        for start in 0..w * h {
            if seen[start] || !inside(la[start]) {
                continue;
            }
            seen[start] = true;
            stack.clear();
            members.clear();
            stack.push(start as u32);
            let mut touches_rim = false;
            while let Some(l) = stack.pop() {
                let l = l as usize;
                if members.len() <= limit {
                    members.push(l as u32);
                }
                let (x, y) = (l % w, l / w);
                if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                    touches_rim = true;
                }
                for (ok, j) in [
                    (x > 0, l.wrapping_sub(1)),
                    (x + 1 < w, l + 1),
                    (y > 0, l.wrapping_sub(w)),
                    (y + 1 < h, l + w),
                ] {
                    if ok && !seen[j] && inside(la[j]) {
                        seen[j] = true;
                        stack.push(j as u32);
                    }
                }
            }
            if members.len() >= limit {
                continue;
            }
            for &l in members.iter() {
                let l = l as usize;
                let i = at(l % w, l / w);
                let px = &mut img.data[i * 4..i * 4 + 4];
                if pass == 0 {
                    px.copy_from_slice(&[0, 0, 0, 0]);
                    la[l] = 0;
                } else if !touches_rim {
                    let c = src.rgb(i);
                    px.copy_from_slice(&[c[0], c[1], c[2], 255]);
                    la[l] = 255;
                }
            }
        }
    }
    if p.min_piece_share > 0.0 {
        let bufs = (label, sizes, stack);
        drop_small_pieces(img, la, w, h, p.min_piece_share, &at, bufs);
    }
}

/// Removes the components of non-zero alpha (4-neighbour) smaller than
/// `share` times the largest one.
pub(super) fn drop_small_pieces(
    img: &mut RgbaImage,
    la: &[u8],
    w: usize,
    h: usize,
    share: f32,
    at: &dyn Fn(usize, usize) -> usize,
    (label, sizes, stack): (&mut Vec<u32>, &mut Vec<usize>, &mut Vec<u32>),
) {
    let label = refill(label, w * h, u32::MAX);
    sizes.clear();
    stack.clear();
    for start in 0..w * h {
        if la[start] == 0 || label[start] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut n = 0usize;
        label[start] = id;
        stack.push(start as u32);
        while let Some(l) = stack.pop() {
            let l = l as usize;
            n += 1;
            let (x, y) = (l % w, l / w);
            for (ok, j) in [
                (x > 0, l.wrapping_sub(1)),
                (x + 1 < w, l + 1),
                (y > 0, l.wrapping_sub(w)),
                (y + 1 < h, l + w),
            ] {
                if ok && la[j] != 0 && label[j] == u32::MAX {
                    label[j] = id;
                    stack.push(j as u32);
                }
            }
        }
        sizes.push(n);
    }
    let Some(&largest) = sizes.iter().max() else {
        return;
    };
    let min = (largest as f64 * f64::from(share)).ceil() as usize;
    for (l, &id) in label.iter().enumerate() {
        if id != u32::MAX && sizes[id as usize] < min {
            let i = at(l % w, l / w);
            img.data[i * 4..i * 4 + 4].copy_from_slice(&[0, 0, 0, 0]);
        }
    }
}
