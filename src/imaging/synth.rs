//! A synthetic garment frame (a striped, checked shirt with sleeves) with
//! the clothing model's 2D joints, for tests, examples and benches of the
//! rendering stages. Not a capture: `studio` owns realistic renders.

use super::RgbaImage;
use super::buffer::premultiply_in_place;
use super::warp::OccupancyMap;
use crate::imaging::garment_frame::GarmentFrame;
use crate::skeleton::{JOINT_COUNT, Joint, JointState, Skeleton};

/// An owned synthetic garment frame.
#[derive(Clone, Debug)]
pub struct SynthGarment {
    /// Premultiplied crop.
    pub image: RgbaImage,
    pub origin: [i32; 2],
    /// Model joints in capture pixels.
    pub joints_2d: [[f32; 2]; JOINT_COUNT],
    pub skeleton: Skeleton,
    /// The block occupancy of `image`, scanned at construction (call
    /// [`SynthGarment::rescan`] after editing `image`).
    pub occupancy: OccupancyMap,
}

impl SynthGarment {
    /// The borrowed view rendering consumes.
    pub fn frame(&self) -> GarmentFrame<'_> {
        GarmentFrame {
            pixels: self.image.view(),
            origin: self.origin,
            joints_2d: self.joints_2d,
            skeleton: self.skeleton,
            clip: 0,
            index_in_clip: 0,
            occupancy: Some(self.occupancy.view()),
        }
    }

    /// Recomputes `occupancy` from `image`.
    pub fn rescan(&mut self) {
        self.occupancy = OccupancyMap::scan(&self.image.view());
    }
}

fn seg_dist(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    ((p[0] - a[0] - t * dx).powi(2) + (p[1] - a[1] - t * dy).powi(2)).sqrt()
}

/// Model joints for a `w x h` crop, in crop pixels (arms down and slightly
/// out). Skeleton +x is image left, so the model's right side is on the left.
pub fn model_joints(w: u32, h: u32) -> [[f32; 2]; JOINT_COUNT] {
    let (w, h) = (w as f32, h as f32);
    let at = |fx: f32, fy: f32| [fx * w, fy * h];
    let mut j = [[0.0f32; 2]; JOINT_COUNT];
    j[Joint::HipCenter.index()] = at(0.5, 0.72);
    j[Joint::Spine.index()] = at(0.5, 0.45);
    j[Joint::ShoulderCenter.index()] = at(0.5, 0.1);
    j[Joint::Head.index()] = at(0.5, -0.08);
    j[Joint::ShoulderRight.index()] = at(0.25, 0.125);
    j[Joint::ElbowRight.index()] = at(0.16, 0.37);
    j[Joint::WristRight.index()] = at(0.11, 0.6);
    j[Joint::HandRight.index()] = at(0.1, 0.66);
    j[Joint::ShoulderLeft.index()] = at(0.75, 0.125);
    j[Joint::ElbowLeft.index()] = at(0.84, 0.37);
    j[Joint::WristLeft.index()] = at(0.89, 0.6);
    j[Joint::HandLeft.index()] = at(0.9, 0.66);
    j[Joint::HipRight.index()] = at(0.35, 0.75);
    j[Joint::KneeRight.index()] = at(0.36, 0.95);
    j[Joint::AnkleRight.index()] = at(0.37, 1.2);
    j[Joint::FootRight.index()] = at(0.37, 1.25);
    j[Joint::HipLeft.index()] = at(0.65, 0.75);
    j[Joint::KneeLeft.index()] = at(0.64, 0.95);
    j[Joint::AnkleLeft.index()] = at(0.63, 1.2);
    j[Joint::FootLeft.index()] = at(0.63, 1.25);
    j
}

/// A `w x h` shirt crop placed at `origin` in the capture image.
pub fn synth_garment(w: u32, h: u32, origin: [i32; 2]) -> SynthGarment {
    let jc = model_joints(w, h);
    let (wf, hf) = (w as f32, h as f32);
    let r_sleeve = 0.09 * wf;
    let j = |k: Joint| jc[k.index()];
    let mut data = vec![0u8; w as usize * h as usize * 4];
    for y in 0..h {
        for x in 0..w {
            let p = [x as f32, y as f32];
            // Torso: a rounded box between the shoulders and below the hips.
            let tx = (p[0] - 0.5 * wf).abs() - 0.22 * wf;
            let ty0 = 0.09 * hf - p[1];
            let ty1 = p[1] - 0.86 * hf;
            let torso = tx.max(ty0).max(ty1);
            let sleeve_r = seg_dist(p, j(Joint::ShoulderRight), j(Joint::ElbowRight)) - r_sleeve;
            let sleeve_l = seg_dist(p, j(Joint::ShoulderLeft), j(Joint::ElbowLeft)) - r_sleeve;
            let d = torso.min(sleeve_r).min(sleeve_l);
            let a = (0.5 - d).clamp(0.0, 1.0);
            let stripe = ((p[1] / 16.0) as i32) % 2 == 0;
            let check = (((p[0] / 24.0) as i32) + ((p[1] / 24.0) as i32)) % 2 == 0;
            let (mut r, mut g, mut b) = if stripe {
                (200u8, 40u8, 50u8)
            } else {
                (240, 230, 210)
            };
            if check {
                r = r.saturating_sub(40);
                g = g.saturating_add(30);
                b = b.saturating_add(60);
            }
            let i = (y as usize * w as usize + x as usize) * 4;
            data[i..i + 4].copy_from_slice(&[r, g, b, (a * 255.0).round() as u8]);
        }
    }
    premultiply_in_place(&mut data);
    let mut joints_2d = jc;
    for p in &mut joints_2d {
        p[0] += origin[0] as f32;
        p[1] += origin[1] as f32;
    }
    let image = RgbaImage {
        width: w,
        height: h,
        data,
    };
    SynthGarment {
        occupancy: OccupancyMap::scan(&image.view()),
        image,
        origin,
        joints_2d,
        skeleton: Skeleton {
            t_ms: 0.0,
            joints: [[0.0, 0.0, 2.0]; JOINT_COUNT],
            states: [JointState::Tracked; JOINT_COUNT],
        },
    }
}

/// The model's joints moved as a shopper with the arms raised by `lift`
/// radians about the shoulders (positive: out and up), after a similarity
/// `scale`, `shift` of the whole body.
pub fn posed_joints(
    model: &[[f32; 2]; JOINT_COUNT],
    scale: f32,
    shift: [f32; 2],
    lift: f32,
) -> [[f32; 2]; JOINT_COUNT] {
    let mut p = model.map(|q| [q[0] * scale + shift[0], q[1] * scale + shift[1]]);
    let arms = [
        (
            Joint::ShoulderRight,
            [Joint::ElbowRight, Joint::WristRight, Joint::HandRight],
            1.0f32,
        ),
        (
            Joint::ShoulderLeft,
            [Joint::ElbowLeft, Joint::WristLeft, Joint::HandLeft],
            -1.0,
        ),
    ];
    for (sh, chain, side) in arms {
        let c = p[sh.index()];
        let th = lift * side;
        let (s, co) = th.sin_cos();
        for k in chain {
            let q = p[k.index()];
            let d = [q[0] - c[0], q[1] - c[1]];
            p[k.index()] = [c[0] + co * d[0] - s * d[1], c[1] + s * d[0] + co * d[1]];
        }
    }
    p
}
