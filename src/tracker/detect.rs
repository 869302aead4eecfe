//! Re-detection from the silhouette: the body's extremities (head, hands,
//! feet) as the points geodesically farthest from the blob's centre, over
//! a graph of the blob's pixels (a grid about 160 nodes wide, edges between
//! 8-neighbours no further apart in depth than 10 cm, weighted by their 3D
//! distance). Each new extremity becomes a source too (accumulative
//! geodesic extrema), so the next one lies on another limb.
//!
//! From the labelled extremities [`initial_pose`] builds a pose to start
//! the fit from: the root under the head (or above the feet), each arm and
//! leg pointing at its extremity. The calibration gesture (both hands
//! above the head) is recognised from the same extremities.
//!
//! Invariants: the graph, distances and heap are sized in [`Geodesic::new`]
//! (the heap holds at most one entry per edge relaxation, bounded by eight
//! per node); nothing allocates per frame.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::model::*;
use super::segment::{Blob, Segmenter};
use crate::skeleton::math::*;
use crate::skeleton::{Joint, Vec3};

/// Extremities found per frame at most.
pub const MAX_EXTREMITIES: usize = 5;

/// The labelled extremities of one blob.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Extremities {
    pub centre: Vec3,
    pub head: Option<Vec3>,
    /// Left, right (the shopper's, assuming they face the sensor).
    pub hands: [Option<Vec3>; 2],
    pub feet: [Option<Vec3>; 2],
    /// All extremities in the order found and their geodesic distances.
    pub raw: [Vec3; MAX_EXTREMITIES],
    pub raw_dist: [f32; MAX_EXTREMITIES],
    pub count: usize,
}

impl Extremities {
    /// Both hands above the head: the calibration gesture.
    pub fn is_calibration_pose(&self) -> bool {
        let (Some(l), Some(r)) = (self.hands[0], self.hands[1]) else {
            return false;
        };
        let above = self.head.map_or(self.centre[1] + 0.6, |h| h[1] - 0.05);
        l[1] > above && r[1] > above && l[0] < self.centre[0] - 0.1 && r[0] > self.centre[0] + 0.1
    }
}

/// Geodesic distance machinery for one camera size.
pub struct Geodesic {
    step: usize,
    gw: usize,
    gh: usize,
    pts: Vec<Vec3>,
    valid: Vec<bool>,
    dist: Vec<f32>,
    heap: BinaryHeap<Reverse<(u32, u32)>>,
}

impl Geodesic {
    /// Buffers for images of `width x height`.
    pub fn new(width: u32, height: u32) -> Geodesic {
        let step = (width as usize / 160).max(1);
        let gw = (width as usize).div_ceil(step);
        let gh = (height as usize).div_ceil(step);
        let n = gw * gh;
        Geodesic {
            step,
            gw,
            gh,
            pts: vec![[0.0; 3]; n],
            valid: vec![false; n],
            dist: vec![f32::INFINITY; n],
            heap: BinaryHeap::with_capacity(9 * n + 16),
        }
    }

    fn dijkstra(&mut self, src: usize) {
        self.dist[src] = 0.0;
        self.heap.clear();
        self.heap.push(Reverse((0, src as u32)));
        while let Some(Reverse((dbits, i))) = self.heap.pop() {
            let i = i as usize;
            let d = f32::from_bits(dbits);
            if d > self.dist[i] {
                continue;
            }
            let (x, y) = ((i % self.gw) as isize, (i / self.gw) as isize);
            for (dx, dy) in [
                (-1, 0),
                (1, 0),
                (0, -1),
                (0, 1),
                (-1, -1),
                (1, -1),
                (-1, 1),
                (1, 1),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= self.gw as isize || ny >= self.gh as isize {
                    continue;
                }
                let j = ny as usize * self.gw + nx as usize;
                if !self.valid[j] || (self.pts[j][2] - self.pts[i][2]).abs() > 0.1 {
                    continue;
                }
                let nd = d + dist(self.pts[i], self.pts[j]);
                if nd < self.dist[j] && self.heap.len() < self.heap.capacity() {
                    self.dist[j] = nd;
                    self.heap.push(Reverse((nd.to_bits(), j as u32)));
                }
            }
        }
    }

    /// Finds and labels the extremities of `blob`.
    pub fn extremities(&mut self, seg: &Segmenter, blob: &Blob) -> Extremities {
        let w = seg.intrinsics().width as usize;
        let mut best = (f32::INFINITY, usize::MAX);
        for gy in 0..self.gh {
            for gx in 0..self.gw {
                let g = gy * self.gw + gx;
                let i = gy * self.step * w + gx * self.step;
                let ok = i < seg.labels.len() && seg.labels[i] == blob.label;
                self.valid[g] = ok;
                self.dist[g] = f32::INFINITY;
                if ok {
                    self.pts[g] = seg.point(i);
                    let d = dist(self.pts[g], blob.centroid);
                    if d < best.0 {
                        best = (d, g);
                    }
                }
            }
        }
        let mut ex = Extremities {
            centre: blob.centroid,
            ..Extremities::default()
        };
        if best.1 == usize::MAX {
            return ex;
        }
        self.dijkstra(best.1);
        while ex.count < MAX_EXTREMITIES {
            let mut far = (0.0f32, usize::MAX);
            for g in 0..self.dist.len() {
                if self.valid[g] && self.dist[g].is_finite() && self.dist[g] > far.0 {
                    far = (self.dist[g], g);
                }
            }
            if far.1 == usize::MAX || far.0 < 0.25 {
                break;
            }
            ex.raw[ex.count] = self.pts[far.1];
            ex.raw_dist[ex.count] = far.0;
            ex.count += 1;
            // The last extremity needs no distances from it.
            if ex.count < MAX_EXTREMITIES {
                self.dijkstra(far.1);
            }
        }
        label(&mut ex);
        ex
    }
}

fn label(ex: &mut Extremities) {
    let c = ex.centre;
    let mut used = [false; MAX_EXTREMITIES];
    // Feet: the lowest two well below the centre.
    for f in 0..2 {
        let low = (0..ex.count)
            .filter(|&i| !used[i] && ex.raw[i][1] < c[1] - 0.45)
            .min_by(|&a, &b| ex.raw[a][1].total_cmp(&ex.raw[b][1]));
        if let Some(i) = low {
            used[i] = true;
            ex.feet[f] = Some(ex.raw[i]);
        }
    }
    if let (Some(a), Some(b)) = (ex.feet[0], ex.feet[1])
        && a[0] > b[0]
    {
        ex.feet = [Some(b), Some(a)];
    }
    // Head: above the centre, nearest the body's axis.
    let head = (0..ex.count)
        .filter(|&i| !used[i] && ex.raw[i][1] > c[1] + 0.25 && (ex.raw[i][0] - c[0]).abs() < 0.2)
        .min_by(|&a, &b| {
            (ex.raw[a][0] - c[0])
                .abs()
                .total_cmp(&(ex.raw[b][0] - c[0]).abs())
        });
    if let Some(i) = head {
        used[i] = true;
        ex.head = Some(ex.raw[i]);
    }
    let mut hands = [None; 2];
    let mut n = 0;
    for (i, &u) in used.iter().enumerate().take(ex.count) {
        if !u && n < 2 {
            hands[n] = Some(ex.raw[i]);
            n += 1;
        }
    }
    ex.hands = match hands {
        [Some(a), Some(b)] if a[0] > b[0] => [Some(b), Some(a)],
        [Some(a), None] if a[0] > c[0] => [None, Some(a)],
        h => h,
    };
}

/// A pose to start fitting from: the root placed from the head (or the
/// feet, or the centre), turned by `yaw`, limbs pointing at the
/// extremities found (their sides swapped when `yaw` turns the shopper's
/// back to the sensor); limbs without one hang in the neutral pose.
pub fn initial_pose(ex: &Extremities, shape: &Shape, yaw: f32, floor_y: Option<f32>) -> PoseVector {
    let k = shape.height / 1.70;
    let above_root = shape.spine1 + shape.spine2 + shape.neck + 0.13 * k;
    let y = match (ex.head, floor_y) {
        (Some(h), _) => h[1] - above_root,
        (None, Some(f)) => f + shape.hip_height(),
        (None, None) => ex.centre[1] - 0.05,
    };
    let mut p = neutral([ex.centre[0], y, ex.centre[2] + 0.08 * k]);
    p[YAW] = yaw;
    let j = joints(&p, shape);
    let (pel, _) = frames(&p);
    let inv = |m: &Mat3, v: Vec3| -> Vec3 {
        // The frames are rotations: the transpose inverts them.
        [
            m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
            m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
            m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
        ]
    };
    // The extremities are labelled as if the shopper faced the sensor; from
    // behind, their left is on the image's other side.
    let away = yaw.cos() < 0.0;
    let side = |s: usize| if away { 1 - s } else { s };
    for s in 0..2 {
        if let Some(h) = ex.hands[side(s)] {
            aim_arm(&mut p, shape, s, h);
        }
    }
    for (s, (sg, hip)) in [(1.0, Joint::HipLeft), (-1.0, Joint::HipRight)]
        .into_iter()
        .enumerate()
    {
        if let Some(f) = ex.feet[side(s)] {
            let d = norm_or(sub(f, j[hip.index()]), [0.0, -1.0, 0.0]);
            let (a, fl) = limb_angles(inv(&pel, d), sg);
            p[LEG + 3 * s] = fl.clamp(-0.6, 1.5);
            p[LEG + 3 * s + 1] = a.clamp(-0.3, 0.8);
            p[LEG + 3 * s + 2] = 0.0;
        }
    }
    p
}

/// Points arm `s` (0 left, 1 right) of `p` straight at `target` from its
/// shoulder (upper arm and forearm along the same direction, the angles
/// with the most room to the joint limits).
pub fn aim_arm(p: &mut PoseVector, shape: &Shape, s: usize, target: Vec3) {
    let j = joints(p, shape);
    let (_, chest) = frames(p);
    let sh = if s == 0 {
        Joint::ShoulderLeft
    } else {
        Joint::ShoulderRight
    };
    let sg = if s == 0 { 1.0 } else { -1.0 };
    let d = norm_or(sub(target, j[sh.index()]), [0.0, -1.0, 0.0]);
    // The frame is a rotation: its transpose inverts it.
    let m = &chest;
    let local = [
        m[0][0] * d[0] + m[1][0] * d[1] + m[2][0] * d[2],
        m[0][1] * d[0] + m[1][1] * d[1] + m[2][1] * d[2],
        m[0][2] * d[0] + m[1][2] * d[1] + m[2][2] * d[2],
    ];
    let lim = limits();
    let ua = UPPER_ARM + 2 * s;
    let (a, f) = limb_angles_within(local, sg, lim[ua], lim[ua + 1]);
    p[ua] = a;
    p[ua + 1] = f;
    let fa = FOREARM + 2 * s;
    let (a, f) = limb_angles_within(local, sg, lim[fa], lim[fa + 1]);
    p[fa] = a;
    p[fa + 1] = f;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn initial_pose_from_behind_swaps_the_sides() {
        let shape = Shape::average(1.7);
        let mut ex = Extremities {
            centre: [0.0, 0.0, 2.5],
            head: Some([0.0, 0.75, 2.5]),
            ..Extremities::default()
        };
        // Image-left hand raised sideways (up and out), image-right down.
        ex.hands = [Some([-0.7, 0.45, 2.5]), Some([0.25, -0.3, 2.5])];
        for yaw in [0.0f32, std::f32::consts::PI, 3.0 * std::f32::consts::PI] {
            let p = initial_pose(&ex, &shape, yaw, Some(-0.9));
            let j = joints(&p, &shape);
            // The raised hand hangs from the shoulder on the image's left
            // (no arm reaches across the chest).
            let (l, r) = (Joint::HandLeft.index(), Joint::HandRight.index());
            let (hand, shoulder) = if j[l][1] > j[r][1] {
                (l, Joint::ShoulderLeft.index())
            } else {
                (r, Joint::ShoulderRight.index())
            };
            assert!(
                j[shoulder][0] < 0.0,
                "yaw {yaw}: shoulder {:?}",
                j[shoulder]
            );
            assert!(
                j[hand][0] < -0.3 && j[hand][1] > 0.2,
                "yaw {yaw}: {:?}",
                j[hand]
            );
        }
    }
}
