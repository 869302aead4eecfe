//! Middlebury `.flo` files and the Middlebury colour coding of flow fields
//! (Baker et al., "A Database and Evaluation Methodology for Optical Flow",
//! IJCV 2011: the 55-hue colour wheel RY 15, YG 6, GC 4, CB 11, BM 13, MR 6).
//!
//! `.flo` layout: the float 202021.25 (bytes `PIEH`), width and height as
//! little-endian i32, then `width * height` little-endian f32 pairs (u, v),
//! row-major. Values above 1e9 mark unknown flow (Sintel's convention).
//! Reading allocates (it is a tool path, never per frame).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::FlowField;

/// The tag at the start of a `.flo` file.
pub const FLO_TAG: f32 = 202021.25;
/// Flow components above this are unknown.
pub const UNKNOWN_FLOW: f32 = 1e9;

/// Errors reading or writing flow files.
#[derive(Debug, thiserror::Error)]
pub enum FlowIoError {
    #[error("{path}: {op} failed")]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a .flo file (tag {tag})")]
    Tag { path: PathBuf, tag: f32 },
    #[error("{path}: implausible size {width}x{height}")]
    Size {
        path: PathBuf,
        width: i32,
        height: i32,
    },
}

/// Writes `flow` as a Middlebury `.flo` file.
pub fn write_flo(path: &Path, flow: &FlowField) -> Result<(), FlowIoError> {
    let io = |op, source| FlowIoError::Io {
        path: path.to_path_buf(),
        op,
        source,
    };
    let n = flow.width as usize * flow.height as usize;
    let mut buf = Vec::with_capacity(12 + n * 8);
    buf.extend_from_slice(&FLO_TAG.to_le_bytes());
    buf.extend_from_slice(&(flow.width as i32).to_le_bytes());
    buf.extend_from_slice(&(flow.height as i32).to_le_bytes());
    for q in 0..n {
        buf.extend_from_slice(&flow.u[q].to_le_bytes());
        buf.extend_from_slice(&flow.v[q].to_le_bytes());
    }
    let mut f = std::fs::File::create(path).map_err(|e| io("create", e))?;
    f.write_all(&buf).map_err(|e| io("write", e))
}

/// Reads a Middlebury `.flo` file.
pub fn read_flo(path: &Path) -> Result<FlowField, FlowIoError> {
    let io = |op, source| FlowIoError::Io {
        path: path.to_path_buf(),
        op,
        source,
    };
    let mut f = std::fs::File::open(path).map_err(|e| io("open", e))?;
    let mut head = [0u8; 12];
    f.read_exact(&mut head).map_err(|e| io("read header", e))?;
    let tag = f32::from_le_bytes(head[0..4].try_into().expect("4 bytes"));
    if tag != FLO_TAG {
        return Err(FlowIoError::Tag {
            path: path.to_path_buf(),
            tag,
        });
    }
    let w = i32::from_le_bytes(head[4..8].try_into().expect("4 bytes"));
    let h = i32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
    if !(1..=1 << 14).contains(&w) || !(1..=1 << 14).contains(&h) {
        return Err(FlowIoError::Size {
            path: path.to_path_buf(),
            width: w,
            height: h,
        });
    }
    let n = w as usize * h as usize;
    let mut data = vec![0u8; n * 8];
    f.read_exact(&mut data).map_err(|e| io("read data", e))?;
    let mut flow = FlowField::new(w as u32, h as u32);
    for (q, c) in data.chunks_exact(8).enumerate() {
        flow.u[q] = f32::from_le_bytes(c[0..4].try_into().expect("4 bytes"));
        flow.v[q] = f32::from_le_bytes(c[4..8].try_into().expect("4 bytes"));
    }
    Ok(flow)
}

fn color_wheel() -> [[f32; 3]; 55] {
    let (ry, yg, gc, cb, bm, mr) = (15, 6, 4, 11, 13, 6);
    let mut w = [[0.0f32; 3]; 55];
    let mut k = 0;
    let mut push = |n: usize, f: &dyn Fn(f32) -> [f32; 3]| {
        for i in 0..n {
            w[k] = f(i as f32 / n as f32);
            k += 1;
        }
    };
    push(ry, &|t| [255.0, 255.0 * t, 0.0]);
    push(yg, &|t| [255.0 - 255.0 * t, 255.0, 0.0]);
    push(gc, &|t| [0.0, 255.0, 255.0 * t]);
    push(cb, &|t| [0.0, 255.0 - 255.0 * t, 255.0]);
    push(bm, &|t| [255.0 * t, 0.0, 255.0]);
    push(mr, &|t| [255.0, 0.0, 255.0 - 255.0 * t]);
    w
}

/// The Middlebury colour coding: hue = direction, saturation = magnitude
/// relative to `max_mag` (the field's largest known magnitude when `None`).
/// Unknown flow is black.
pub fn flow_to_color(flow: &FlowField, max_mag: Option<f32>) -> image::RgbImage {
    let wheel = color_wheel();
    let n = flow.width as usize * flow.height as usize;
    let known = |q: usize| flow.u[q].abs() < UNKNOWN_FLOW && flow.v[q].abs() < UNKNOWN_FLOW;
    let max = max_mag.unwrap_or_else(|| {
        (0..n)
            .filter(|&q| known(q))
            .map(|q| flow.u[q].hypot(flow.v[q]))
            .fold(0.0f32, f32::max)
    });
    let max = if max > 0.0 { max } else { 1.0 };
    let mut img = image::RgbImage::new(flow.width, flow.height);
    for (q, px) in img.pixels_mut().enumerate() {
        if !known(q) {
            continue;
        }
        let (u, v) = (flow.u[q] / max, flow.v[q] / max);
        let rad = u.hypot(v);
        let a = (-v).atan2(-u) / std::f32::consts::PI;
        let fk = (a + 1.0) / 2.0 * 54.0;
        let k0 = fk.floor() as usize % 55;
        let k1 = (k0 + 1) % 55;
        let f = fk - fk.floor();
        let mut out = [0u8; 3];
        for (c, o) in out.iter_mut().enumerate() {
            let col = ((1.0 - f) * wheel[k0][c] + f * wheel[k1][c]) / 255.0;
            let col = if rad <= 1.0 {
                1.0 - rad * (1.0 - col)
            } else {
                col * 0.75
            };
            *o = (255.0 * col).round().clamp(0.0, 255.0) as u8;
        }
        *px = image::Rgb(out);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_of_zero_flow_is_white_and_directions_differ() {
        let mut f = FlowField::new(3, 1);
        f.u[1] = 1.0;
        f.v[2] = 1.0;
        let img = flow_to_color(&f, Some(1.0));
        assert_eq!(img.get_pixel(0, 0).0, [255, 255, 255]);
        assert_ne!(img.get_pixel(1, 0).0, img.get_pixel(2, 0).0);
    }
}
