//! Contact sheets: a grid of evenly spaced database frames, each composited
//! over a checkerboard at its place in the capture image, with the clothing
//! model's 2D skeleton drawn on it. For `fitmirror db inspect --sheet`.
//!
//! Reads frames through [`GarmentDb::frame`], so every frame drawn is
//! checksum-verified first. Allocates the sheet once per call.

use super::{DbError, GarmentDb};
use crate::skeleton::{JOINT_COUNT, Joint};

/// Layout of a contact sheet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SheetLayout {
    /// Frames shown (evenly spaced over the database, at most its length).
    pub frames: u32,
    /// Cells per row.
    pub columns: u32,
    /// Width of one cell in pixels (height follows the capture's aspect).
    pub cell_width: u32,
}

impl Default for SheetLayout {
    fn default() -> Self {
        SheetLayout {
            frames: 16,
            columns: 4,
            cell_width: 240,
        }
    }
}

/// The frames a sheet of `count` cells shows: evenly spaced, first and last
/// included.
pub fn sheet_frames(len: usize, count: u32) -> Vec<u32> {
    let count = (count as usize).min(len).max(1);
    if count == 1 {
        return vec![0];
    }
    (0..count)
        .map(|k| ((k * (len - 1)) as f64 / (count - 1) as f64).round() as u32)
        .collect()
}

fn blend(px: &mut [u8], c: [u8; 3], a: f32) {
    for k in 0..3 {
        px[k] = (px[k] as f32 * (1.0 - a) + c[k] as f32 * a + 0.5) as u8;
    }
}

fn dot(img: &mut image::RgbImage, x: f32, y: f32, r: f32, c: [u8; 3]) {
    let (w, h) = (img.width() as i32, img.height() as i32);
    let ri = r.ceil() as i32 + 1;
    for yy in (y as i32 - ri)..=(y as i32 + ri) {
        for xx in (x as i32 - ri)..=(x as i32 + ri) {
            if xx < 0 || yy < 0 || xx >= w || yy >= h {
                continue;
            }
            let d = ((xx as f32 + 0.5 - x).powi(2) + (yy as f32 + 0.5 - y).powi(2)).sqrt();
            let a = (r + 0.5 - d).clamp(0.0, 1.0);
            if a > 0.0 {
                blend(&mut img.get_pixel_mut(xx as u32, yy as u32).0, c, a);
            }
        }
    }
}

fn line(img: &mut image::RgbImage, a: [f32; 2], b: [f32; 2], c: [u8; 3]) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let steps = (len * 2.0).ceil().clamp(1.0, 4096.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        dot(
            img,
            a[0] + (b[0] - a[0]) * t,
            a[1] + (b[1] - a[1]) * t,
            1.0,
            c,
        );
    }
}

fn bone_colour(j: Joint) -> [u8; 3] {
    let n = j.name();
    if n.ends_with("Left") {
        [255, 80, 60]
    } else if n.ends_with("Right") {
        [60, 220, 90]
    } else {
        [255, 220, 40]
    }
}

/// Draws the contact sheet (opaque RGB).
pub fn contact_sheet(db: &GarmentDb, layout: &SheetLayout) -> Result<image::RgbImage, DbError> {
    let k = db.intrinsics();
    let picks = sheet_frames(db.len(), layout.frames);
    let cols = layout.columns.clamp(1, picks.len() as u32);
    let cw = layout.cell_width.clamp(16, 4096);
    let scale = cw as f32 / k.width as f32;
    let ch = ((k.height as f32 * scale).round() as u32).max(1);
    let rows = (picks.len() as u32).div_ceil(cols);
    let gap = 4u32;
    let (sw, sh) = (cols * (cw + gap) + gap, rows * (ch + gap) + gap);
    let mut sheet = image::RgbImage::from_pixel(sw, sh, image::Rgb([24, 24, 28]));
    for (n, &fi) in picks.iter().enumerate() {
        let f = db.frame(fi)?;
        let (ox, oy) = (
            gap + (n as u32 % cols) * (cw + gap),
            gap + (n as u32 / cols) * (ch + gap),
        );
        for cy in 0..ch {
            for cx in 0..cw {
                let checker = if ((cx / 8) + (cy / 8)) % 2 == 0 {
                    200.0
                } else {
                    150.0
                };
                // 2x2 supersampling of the premultiplied crop.
                let mut acc = [0f32; 4];
                for sy in 0..2 {
                    for sx in 0..2 {
                        let u = (cx as f32 + 0.25 + 0.5 * sx as f32) / scale;
                        let v = (cy as f32 + 0.25 + 0.5 * sy as f32) / scale;
                        let (px, py) =
                            (u as i64 - f.origin[0] as i64, v as i64 - f.origin[1] as i64);
                        if px >= 0
                            && py >= 0
                            && (px as u32) < f.pixels.width
                            && (py as u32) < f.pixels.height
                        {
                            let i = py as usize * f.pixels.stride + px as usize * 4;
                            for (a, &v) in acc.iter_mut().zip(&f.pixels.data[i..i + 4]) {
                                *a += v as f32 / 4.0;
                            }
                        }
                    }
                }
                let a = acc[3] / 255.0;
                let px = sheet.get_pixel_mut(ox + cx, oy + cy);
                for (o, &v) in px.0.iter_mut().zip(&acc) {
                    *o = (v + checker * (1.0 - a)).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
        let mut cell = image::RgbImage::new(cw, ch);
        for cy in 0..ch {
            for cx in 0..cw {
                cell.put_pixel(cx, cy, *sheet.get_pixel(ox + cx, oy + cy));
            }
        }
        let at = |j: usize| [f.joints_2d[j][0] * scale, f.joints_2d[j][1] * scale];
        for j in Joint::ALL {
            if let Some(p) = j.parent()
                && f.skeleton.states[j.index()].is_usable()
                && f.skeleton.states[p.index()].is_usable()
            {
                line(&mut cell, at(p.index()), at(j.index()), bone_colour(j));
            }
        }
        for j in 0..JOINT_COUNT {
            if f.skeleton.states[j].is_usable() {
                dot(&mut cell, at(j)[0], at(j)[1], 2.0, [255, 255, 255]);
            }
        }
        for cy in 0..ch {
            for cx in 0..cw {
                sheet.put_pixel(ox + cx, oy + cy, *cell.get_pixel(cx, cy));
            }
        }
    }
    Ok(sheet)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evenly_spaced_with_ends() {
        assert_eq!(sheet_frames(101, 5), vec![0, 25, 50, 75, 100]);
        assert_eq!(sheet_frames(3, 16), vec![0, 1, 2]);
        assert_eq!(sheet_frames(1, 4), vec![0]);
    }
}
