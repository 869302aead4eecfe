//! Image metrics of the evaluation: garment-mask IoU, PSNR inside the
//! garment region, temporal flicker, and aggregation helpers.
//!
//! Masks are alpha channels (0..=255) thresholded at 50%; images are RGBA8.

/// Alpha at or above this counts as garment.
pub const MASK_THRESHOLD: u8 = 128;

/// Intersection over union of two alpha masks (same size). 1 when both empty.
pub fn mask_iou(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let (mut inter, mut uni) = (0u64, 0u64);
    for (&x, &y) in a.iter().zip(b) {
        let (p, q) = (x >= MASK_THRESHOLD, y >= MASK_THRESHOLD);
        inter += (p && q) as u64;
        uni += (p || q) as u64;
    }
    if uni == 0 {
        1.0
    } else {
        inter as f64 / uni as f64
    }
}

/// PSNR (dB) of the RGB channels of two RGBA8 images over the pixels where
/// `region` (an alpha mask) is set; `None` for an empty region. Identical
/// images give `f64::INFINITY`.
pub fn psnr_in(a: &[u8], b: &[u8], region: &[u8]) -> Option<f64> {
    assert_eq!(a.len(), b.len());
    assert_eq!(a.len(), region.len() * 4);
    let (mut se, mut n) = (0f64, 0u64);
    for ((pa, pb), &m) in a.chunks_exact(4).zip(b.chunks_exact(4)).zip(region) {
        if m >= MASK_THRESHOLD {
            for c in 0..3 {
                let d = pa[c] as f64 - pb[c] as f64;
                se += d * d;
            }
            n += 3;
        }
    }
    if n == 0 {
        return None;
    }
    let mse = se / n as f64;
    Some(if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    })
}

/// Mean absolute RGB difference of two RGBA8 images over `region` (or all
/// pixels when `region` is `None`).
pub fn mean_abs_diff(a: &[u8], b: &[u8], region: Option<&[u8]>) -> f64 {
    let (mut s, mut n) = (0f64, 0u64);
    for (i, (pa, pb)) in a.chunks_exact(4).zip(b.chunks_exact(4)).enumerate() {
        if region.is_some_and(|r| r[i] < MASK_THRESHOLD) {
            continue;
        }
        for c in 0..3 {
            s += (pa[c] as f64 - pb[c] as f64).abs();
        }
        n += 3;
    }
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// Extracts the alpha channel of an RGBA8 buffer into `out`.
pub fn alpha_of(rgba: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend(rgba.chunks_exact(4).map(|p| p[3]));
}

/// Median of a list (NaNs ignored); 0 when empty.
pub fn median(v: &[f64]) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return 0.0;
    }
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// Mean of a list (non-finite values ignored); 0 when empty.
pub fn mean(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        0.0
    } else {
        f.iter().sum::<f64>() / f.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_and_psnr_known_values() {
        let a = [255, 255, 0, 0];
        let b = [255, 0, 255, 0];
        assert!((mask_iou(&a, &b) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(mask_iou(&[0, 0], &[0, 0]), 1.0);
        let x = [10u8, 20, 30, 255, 0, 0, 0, 255];
        let mut y = x;
        assert_eq!(psnr_in(&x, &y, &[255, 255]), Some(f64::INFINITY));
        y[0] = 20; // one channel off by 10 over 6 samples: mse = 100 / 6
        let p = psnr_in(&x, &y, &[255, 255]).unwrap();
        assert!((p - 10.0 * (255.0f64.powi(2) * 6.0 / 100.0).log10()).abs() < 1e-9);
        assert_eq!(psnr_in(&x, &y, &[0, 0]), None);
        assert!((mean_abs_diff(&x, &y, None) - 10.0 / 6.0).abs() < 1e-12);
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
