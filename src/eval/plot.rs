//! PNG plots of the evaluation, drawn directly into an [`RgbaImage`] with
//! the kiosk's 8x8 bitmap text.
//!
//! Written by hand on purpose: `plotters` draws text only through a font
//! backend (system fonts via font-kit, or a bundled TTF), and the plots
//! need no more than bars, polylines and labels. Nothing here reads
//! fonts or anything else from the system.

use std::path::Path;

use super::EvalError;
use crate::imaging::RgbaImage;
use crate::imaging::text::{TextPainter, TextStyle};

const BG: [u8; 4] = [255, 255, 255, 255];
const AXIS: [u8; 4] = [60, 60, 60, 255];
const GRID: [u8; 4] = [225, 225, 225, 255];
/// Series colours (colour-blind-safe Okabe-Ito palette).
pub const PALETTE: [[u8; 4]; 6] = [
    [0, 114, 178, 255],
    [213, 94, 0, 255],
    [0, 158, 115, 255],
    [204, 121, 167, 255],
    [230, 159, 0, 255],
    [86, 180, 233, 255],
];

fn style(color: [u8; 4]) -> TextStyle {
    TextStyle {
        scale: 1,
        color,
        background: [0, 0, 0, 0],
        padding: 0,
        line_gap: 0,
    }
}

fn rect(img: &mut RgbaImage, x0: i64, y0: i64, x1: i64, y1: i64, c: [u8; 4]) {
    let (w, h) = (img.width as i64, img.height as i64);
    for y in y0.max(0)..y1.min(h) {
        for x in x0.max(0)..x1.min(w) {
            img.set_pixel(x as u32, y as u32, c);
        }
    }
}

/// A 2-pixel line onto an RGBA image (clipped).
pub(super) fn line(img: &mut RgbaImage, a: [f64; 2], b: [f64; 2], c: [u8; 4]) {
    let n = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let x = (a[0] + (b[0] - a[0]) * t).round() as i64;
        let y = (a[1] + (b[1] - a[1]) * t).round() as i64;
        rect(img, x, y, x + 2, y + 2, c);
    }
}

fn text(img: &mut RgbaImage, s: &str, x: i64, y: i64, c: [u8; 4]) {
    if x < 0 || y < 0 {
        return;
    }
    TextPainter::new(false).draw(img, s, 200, x as u32, y as u32, &style(c));
}

/// "Nice" axis range covering `lo..hi`.
fn nice_range(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = if (hi - lo).abs() < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    };
    let pad = (hi - lo) * 0.08;
    (lo - pad, hi + pad)
}

fn fmt(v: f64) -> String {
    let a = v.abs();
    if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// One panel of horizontal bars: `labels[i]` with `values[i]`.
struct BarPanel<'a> {
    title: &'a str,
    values: &'a [f64],
}

/// Draws panels of horizontal bars side by side, one row per label, and
/// writes the PNG.
pub fn bar_panels(
    path: &Path,
    labels: &[String],
    panels: &[(&str, Vec<f64>)],
) -> Result<(), EvalError> {
    let label_w = 8 * labels.iter().map(|l| l.len()).max().unwrap_or(4) as u32 + 12;
    let panel_w = 210u32;
    let row_h = 16u32;
    let top = 34u32;
    let h = top + row_h * labels.len() as u32 + 28;
    let w = label_w + panel_w * panels.len() as u32 + 10;
    let mut img = RgbaImage::filled(w, h, BG);
    for (i, l) in labels.iter().enumerate() {
        text(&mut img, l, 4, (top + row_h * i as u32 + 4) as i64, AXIS);
    }
    for (pi, (title, values)) in panels.iter().enumerate() {
        let p = BarPanel { title, values };
        let x0 = (label_w + panel_w * pi as u32) as i64 + 6;
        let x1 = x0 + panel_w as i64 - 24;
        text(&mut img, p.title, x0, 8, AXIS);
        let finite: Vec<f64> = p.values.iter().copied().filter(|v| v.is_finite()).collect();
        let lo = finite
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .min(0.0);
        let hi = finite
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(0.0);
        let (lo, hi) = if finite.is_empty() {
            (0.0, 1.0)
        } else {
            nice_range(lo, hi)
        };
        let xs = |v: f64| x0 as f64 + (v - lo) / (hi - lo) * (x1 - x0) as f64;
        let zero = xs(0.0);
        let y_end = (top + row_h * labels.len() as u32) as i64;
        rect(
            &mut img,
            zero as i64,
            top as i64 - 4,
            zero as i64 + 1,
            y_end,
            AXIS,
        );
        for (i, &v) in p.values.iter().enumerate() {
            let y = (top + row_h * i as u32) as i64;
            if i % 2 == 0 {
                rect(&mut img, x0, y, x1, y + row_h as i64, [246, 246, 246, 255]);
            }
            if !v.is_finite() {
                continue;
            }
            let xv = xs(v);
            let (a, b) = if xv < zero { (xv, zero) } else { (zero, xv) };
            rect(
                &mut img,
                a as i64,
                y + 3,
                b.ceil() as i64,
                y + row_h as i64 - 3,
                PALETTE[if i == 0 { 1 } else { 0 }],
            );
        }
        rect(
            &mut img,
            zero as i64,
            top as i64 - 4,
            zero as i64 + 1,
            y_end,
            AXIS,
        );
        text(&mut img, &fmt(lo), x0, y_end + 6, AXIS);
        let hs = fmt(hi);
        text(&mut img, &hs, x1 - 8 * hs.len() as i64, y_end + 6, AXIS);
    }
    save(&img, path)
}

/// A line plot of several series over a shared x axis.
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[(&str, Vec<[f64; 2]>)],
) -> Result<(), EvalError> {
    let (w, h) = (720u32, 320u32);
    let (l, r, t, b) = (56i64, 12i64, 30i64, 44i64);
    let mut img = RgbaImage::filled(w, h, BG);
    let pts = series
        .iter()
        .flat_map(|(_, s)| s.iter())
        .filter(|p| p[1].is_finite());
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts {
        xmin = xmin.min(p[0]);
        xmax = xmax.max(p[0]);
        ymin = ymin.min(p[1]);
        ymax = ymax.max(p[1]);
    }
    if !xmin.is_finite() {
        (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
    }
    if xmax <= xmin {
        xmax = xmin + 1.0;
    }
    let (ymin, ymax) = nice_range(ymin, ymax);
    let px = |x: f64| l as f64 + (x - xmin) / (xmax - xmin) * (w as i64 - l - r) as f64;
    let py =
        |y: f64| (h as i64 - b) as f64 - (y - ymin) / (ymax - ymin) * (h as i64 - t - b) as f64;
    for k in 0..=4 {
        let y = ymin + (ymax - ymin) * k as f64 / 4.0;
        let yy = py(y) as i64;
        rect(&mut img, l, yy, w as i64 - r, yy + 1, GRID);
        text(&mut img, &fmt(y), 2, yy - 4, AXIS);
    }
    rect(&mut img, l, t, l + 1, h as i64 - b, AXIS);
    rect(
        &mut img,
        l,
        h as i64 - b,
        w as i64 - r,
        h as i64 - b + 1,
        AXIS,
    );
    text(&mut img, title, l, 8, AXIS);
    text(&mut img, &fmt(xmin), l, h as i64 - b + 6, AXIS);
    let xs = fmt(xmax);
    text(
        &mut img,
        &xs,
        w as i64 - r - 8 * xs.len() as i64,
        h as i64 - b + 6,
        AXIS,
    );
    text(
        &mut img,
        x_label,
        (w as i64 - 8 * x_label.len() as i64) / 2,
        h as i64 - b + 6,
        AXIS,
    );
    // Series are drawn last to first, so the first (the reference) is on top.
    for (si, (_, s)) in series.iter().enumerate().rev() {
        let c = PALETTE[si % PALETTE.len()];
        for wdw in s.windows(2) {
            if wdw[0][1].is_finite() && wdw[1][1].is_finite() {
                line(
                    &mut img,
                    [px(wdw[0][0]), py(wdw[0][1])],
                    [px(wdw[1][0]), py(wdw[1][1])],
                    c,
                );
            }
        }
        if s.len() <= 12 {
            for q in s.iter().filter(|q| q[1].is_finite()) {
                let (x, y) = (px(q[0]) as i64, py(q[1]) as i64);
                rect(&mut img, x - 3, y - 3, x + 4, y + 4, c);
            }
        }
    }
    let mut lx = l + 8;
    for (si, (name, _)) in series.iter().enumerate() {
        let c = PALETTE[si % PALETTE.len()];
        let ly = h as i64 - 16;
        rect(&mut img, lx, ly + 2, lx + 14, ly + 6, c);
        text(&mut img, name, lx + 18, ly, AXIS);
        lx += 18 + 8 * name.len() as i64 + 20;
    }
    save(&img, path)
}

fn save(img: &RgbaImage, path: &Path) -> Result<(), EvalError> {
    image::save_buffer(
        path,
        &img.data,
        img.width,
        img.height,
        image::ExtendedColorType::Rgba8,
    )
    .map_err(|source| EvalError::Image {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_and_numbers() {
        let (lo, hi) = nice_range(0.0, 10.0);
        assert!(lo < 0.0 && hi > 10.0);
        let (lo, hi) = nice_range(3.0, 3.0);
        assert!(lo < 3.0 && hi > 3.0);
        assert_eq!(fmt(123.4), "123");
        assert_eq!(fmt(0.12345), "0.123");
    }
}
