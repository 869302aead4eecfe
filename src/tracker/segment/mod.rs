//! Shopper segmentation in a depth frame: a background model of the empty
//! scene, foreground by depth difference, floor removal, connected
//! components and the choice of the shopper's blob, then the blob's point
//! cloud and the distance transform of its silhouette.
//!
//! No empty room is needed. The floor is a plane fitted to the frame
//! (deterministic RANSAC on a pixel grid of the image's lower half, on the
//! background where one is known); foreground within `floor_margin_m` of
//! it is dropped (shoes touching the floor do not differ from it in depth).
//! The remaining pixels are joined into components by depth, and each
//! component big enough is measured against a standing person
//! ([`Blob::person`]): its top 1.25-2.3 m above the floor, its bottom near
//! the floor, a head (the top 25 cm no wider than 0.42 m), a torso (at
//! 45-65 % of its height at least 0.22 m wide, its trunk there, the run of
//! pixels through the middle, at most 1.2 m wide), at most 1.2 m deep and
//! not cut by the image's top or sides. Walls, tables, chairs, boxes and
//! shelves fail one of these; a passer-by behind the shopper is a person
//! but outside the engagement zone.
//!
//! The background model is a help, not a requirement: a pixel whose
//! reading has held still for `stable_frames` frames outside any
//! person-like component becomes background (a moved chair fades in after
//! that long, the room behind a shopper who steps aside at once where it
//! is farther), and pixels matching the background are not foreground, so
//! a shopper touching furniture separates from it.
//!
//! Invariants: every buffer is sized in [`Segmenter::new`]; nothing
//! allocates afterwards. Bad depth (zeros, out of range) is "no reading",
//! never a panic.

use crate::skeleton::{Intrinsics, Vec3};
use crate::util::param::ParamError;

mod person;

/// Most blobs considered per frame.
pub const MAX_BLOBS: usize = 128;
/// Longest run of missing readings filled from its two ends, pixels.
pub const MAX_HOLE: usize = 3;
/// Components smaller than this are speckle and dropped, pixels.
pub const MIN_COMPONENT_PIXELS: u32 = 8;

/// One connected foreground region.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Blob {
    /// Component label in [`Segmenter::labels`].
    pub label: u32,
    pub pixels: u32,
    /// Mean of the blob's points, metres.
    pub centroid: Vec3,
    /// Highest and lowest point (y), metres.
    pub top_y: f32,
    pub bottom_y: f32,
    /// Pixel bounding box [x0, y0, x1, y1] (inclusive).
    pub bbox: [u32; 4],
    /// Highest and lowest point above the floor plane, metres (0 without
    /// a floor).
    pub top_h: f32,
    pub bottom_h: f32,
    /// Nearest and farthest depth, metres.
    pub z_min: f32,
    pub z_max: f32,
    /// Widths (metres) of the top 25 cm (the head) and of the band at
    /// 45-65 % of the height (the torso); 0 when not measured.
    pub head_w: f32,
    pub torso_w: f32,
    /// Shaped like a standing person (module docs).
    pub person: bool,
}

/// Segmentation parameters (part of [`super::TrackerParams`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentParams {
    /// Foreground: nearer than the background by this much, metres, or by
    /// `min_steps` disparity-sized steps where that is more.
    pub min_difference_m: f32,
    /// Foreground pixels this close to the floor plane are floor, metres.
    pub floor_margin_m: f32,
    /// Neighbours further apart than this in depth are not connected, metres.
    pub connect_m: f32,
    /// Background update rate while somebody is tracked (0..1 per frame).
    pub update_rate: f32,
    /// Smallest shopper blob, as a share of the image's pixels.
    pub min_blob_share: f32,
    /// Frames a reading must hold still (outside any person) before it
    /// becomes background: set from [`super::TrackerParams::learn_frames`].
    #[serde(skip)]
    pub stable_frames: u32,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            min_difference_m: 0.10,
            floor_margin_m: 0.035,
            connect_m: 0.08,
            update_rate: 0.01,
            min_blob_share: 0.01,
            stable_frames: 45,
        }
    }
}

impl SegmentParams {
    /// Checks the ranges; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(0.02..=1.0).contains(&self.min_difference_m) {
            return Err(ParamError::new(
                "min_difference_m",
                "min_difference_m must be 0.02..=1",
            ));
        }
        if !(0.0..=0.2).contains(&self.floor_margin_m) {
            return Err(ParamError::new(
                "floor_margin_m",
                "floor_margin_m must be 0..=0.2",
            ));
        }
        if !(0.01..=0.5).contains(&self.connect_m) {
            return Err(ParamError::new("connect_m", "connect_m must be 0.01..=0.5"));
        }
        if !(0.0..=1.0).contains(&self.update_rate) {
            return Err(ParamError::new("update_rate", "update_rate must be 0..=1"));
        }
        if !(0.0001..=0.5).contains(&self.min_blob_share) {
            return Err(ParamError::new(
                "min_blob_share",
                "min_blob_share must be 0.0001..=0.5",
            ));
        }
        if !(1..=10_000).contains(&self.stable_frames) {
            return Err(ParamError::new(
                "stable_frames",
                "stable_frames must be 1..=10000",
            ));
        }
        Ok(())
    }
}

/// Background model, foreground mask and components of one camera.
pub struct Segmenter {
    k: Intrinsics,
    p: SegmentParams,
    w: usize,
    h: usize,
    /// Background depth, metres (0: not seen yet).
    pub bg: Vec<f32>,
    /// A reading differing from the background and how many frames in a
    /// row it held (it becomes background at `stable_frames`).
    cand: Vec<f32>,
    cand_count: Vec<u16>,
    /// The current frame, metres (0: no reading).
    pub z: Vec<f32>,
    /// Component label per pixel (u32::MAX: background).
    pub labels: Vec<u32>,
    parent: Vec<u32>,
    /// Blob table slot of each component root (u16::MAX: none yet).
    slot: Vec<u16>,
    /// Pixels of each component root.
    count: Vec<u32>,
    blobs: [Blob; MAX_BLOBS],
    blob_count: usize,
    /// Floor plane (n, d): n . p + d = 0, n pointing up, metres.
    pub floor: Option<[f32; 4]>,
    floor_pts: Vec<Vec3>,
    /// Frames learned into the background so far.
    pub learned_frames: u32,
    /// Chamfer distance (pixels) to the chosen blob's silhouette.
    pub dt: Vec<f32>,
    /// Ray direction (z = 1) of each pixel.
    rays: Vec<[f32; 2]>,
}

const NONE: u32 = u32::MAX;

/// [`Segmenter::fill_holes`] along one line of `n` pixels of `z` from
/// `start`, `stride` apart.
fn fill_line(z: &mut [f32], start: usize, stride: usize, n: usize) {
    let at = |k: usize| start + k * stride;
    let mut last: Option<usize> = None;
    for k in 0..n {
        if z[at(k)] <= 0.0 {
            continue;
        }
        if let Some(l) = last
            && k - l > 1
            && k - l <= MAX_HOLE + 1
        {
            let (a, b) = (z[at(l)], z[at(k)]);
            if (a - b).abs() < 0.05 {
                for m in l + 1..k {
                    let t = (m - l) as f32 / (k - l) as f32;
                    z[at(m)] = a + (b - a) * t;
                }
            }
        }
        last = Some(k);
    }
}

impl Segmenter {
    /// Buffers for camera `k`.
    pub fn new(k: Intrinsics, p: SegmentParams) -> Segmenter {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut rays = vec![[0.0; 2]; w * h];
        for y in 0..h {
            for x in 0..w {
                let r = k.unproject([x as f32, y as f32], 1.0);
                rays[y * w + x] = [r[0], r[1]];
            }
        }
        Segmenter {
            k,
            p,
            w,
            h,
            bg: vec![0.0; w * h],
            cand: vec![0.0; w * h],
            cand_count: vec![0; w * h],
            z: vec![0.0; w * h],
            labels: vec![NONE; w * h],
            parent: vec![0; w * h],
            slot: vec![u16::MAX; w * h],
            count: vec![0; w * h],
            blobs: [Blob::default(); MAX_BLOBS],
            blob_count: 0,
            floor: None,
            floor_pts: Vec::with_capacity((w / 4 + 1) * (h / 4 + 1)),
            learned_frames: 0,
            dt: vec![0.0; w * h],
            rays,
        }
    }

    /// The camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.k
    }

    /// Loads a frame of millimetres (0 = no reading) into [`Segmenter::z`].
    /// Returns false when the frame has the wrong size.
    pub fn load(&mut self, depth_mm: &[u16]) -> bool {
        self.load_oriented(depth_mm, false)
    }

    /// As [`Segmenter::load`]; with `mirrored` the frame is a mirror image
    /// (`u = cx + f x / z`, as some recording tools write it) and each row
    /// is flipped back.
    pub fn load_oriented(&mut self, depth_mm: &[u16], mirrored: bool) -> bool {
        if depth_mm.len() != self.z.len() {
            return false;
        }
        let mm = |d: u16| {
            if (300..=9000).contains(&d) {
                f32::from(d) * 0.001
            } else {
                0.0
            }
        };
        let w = self.w;
        for (zr, dr) in self.z.chunks_exact_mut(w).zip(depth_mm.chunks_exact(w)) {
            if mirrored {
                for (z, &d) in zr.iter_mut().zip(dr.iter().rev()) {
                    *z = mm(d);
                }
            } else {
                for (z, &d) in zr.iter_mut().zip(dr) {
                    *z = mm(d);
                }
            }
        }
        self.fill_holes();
        true
    }

    /// Fills runs of up to [`MAX_HOLE`] missing readings along rows, then
    /// columns, where the readings on both sides agree within 5 cm (speckle,
    /// dark fabric, hair inside the head's outline), linearly between them.
    /// A hole between surfaces at different depths (the projector's shadow,
    /// an edge) stays a hole.
    fn fill_holes(&mut self) {
        let (w, h) = (self.w, self.h);
        for y in 0..h {
            fill_line(&mut self.z, y * w, 1, w);
        }
        for x in 0..w {
            fill_line(&mut self.z, x, w, h);
        }
    }

    /// The point seen at pixel `i` (its depth must be non-zero).
    #[inline]
    pub fn point(&self, i: usize) -> Vec3 {
        let z = self.z[i];
        let r = self.rays[i];
        [r[0] * z, r[1] * z, z]
    }

    fn tolerance(&self, z: f32) -> f32 {
        // Four disparity steps (the step is about 3 mm * z^2 per metre^2).
        self.p.min_difference_m.max(0.0125 * z * z)
    }

    /// Learns the loaded frame into the background: pixels of blob
    /// `skip_label` and of every person-like blob of the last
    /// [`Segmenter::segment`] are skipped; a reading matching the
    /// background averages in with weight `rate`, one differing from it
    /// becomes background once it has held for `stable_frames` frames (at
    /// once with `rate >= 1`: the frame is known to show the empty scene).
    pub fn learn(&mut self, skip_label: Option<u32>, rate: f32) {
        let stable = self.p.stable_frames.min(u32::from(u16::MAX)) as u16;
        for i in 0..self.z.len() {
            let z = self.z[i];
            let l = self.labels[i];
            if z <= 0.0 || (l != NONE && skip_label == Some(l)) {
                continue;
            }
            if l != NONE {
                let s = self.slot[l as usize];
                if s != u16::MAX && (s as usize) < self.blob_count && self.blobs[s as usize].person
                {
                    continue;
                }
            }
            let b = self.bg[i];
            if b > 0.0 && (z - b).abs() <= self.tolerance(b) {
                self.bg[i] = b + (z - b) * rate.min(1.0);
                self.cand_count[i] = 0;
                continue;
            }
            if rate >= 1.0 {
                self.bg[i] = z;
                self.cand_count[i] = 0;
                continue;
            }
            let c = self.cand[i];
            if self.cand_count[i] > 0 && (z - c).abs() <= self.tolerance(c) {
                self.cand[i] = c + (z - c) * 0.2;
                self.cand_count[i] = self.cand_count[i].saturating_add(1);
            } else {
                self.cand[i] = z;
                self.cand_count[i] = 1;
            }
            if self.cand_count[i] >= stable {
                self.bg[i] = self.cand[i];
                self.cand_count[i] = 0;
            }
        }
        self.learned_frames = self.learned_frames.saturating_add(1);
    }

    /// Height of `p` above the floor plane (0 without one).
    #[inline]
    pub fn height_of(&self, p: Vec3) -> f32 {
        self.floor
            .map_or(0.0, |f| f[0] * p[0] + f[1] * p[1] + f[2] * p[2] + f[3])
    }

    /// Fits the floor plane to the background where known, the loaded
    /// frame elsewhere; returns whether one was found.
    pub fn fit_floor(&mut self) -> bool {
        self.floor_pts.clear();
        for y in (self.h / 2..self.h).step_by(4) {
            for x in (0..self.w).step_by(4) {
                let i = y * self.w + x;
                let z = if self.bg[i] > 0.0 {
                    self.bg[i]
                } else {
                    self.z[i]
                };
                if z > 0.0 && self.floor_pts.len() < self.floor_pts.capacity() {
                    let r = self.rays[i];
                    self.floor_pts.push([r[0] * z, r[1] * z, z]);
                }
            }
        }
        let n = self.floor_pts.len();
        if n < 20 {
            return false;
        }
        let mut best: Option<([f32; 4], usize)> = None;
        let mut seed = 0x9E37_79B9u32;
        let mut next = |m: usize| {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed as usize % m
        };
        for _ in 0..96 {
            let (a, b, c) = (
                self.floor_pts[next(n)],
                self.floor_pts[next(n)],
                self.floor_pts[next(n)],
            );
            use crate::skeleton::math::*;
            let nn = cross(sub(b, a), sub(c, a));
            let l = len(nn);
            if l < 1e-6 {
                continue;
            }
            let mut nv = scale(nn, 1.0 / l);
            if nv[1] < 0.0 {
                nv = scale(nv, -1.0);
            }
            if nv[1] < 0.85 {
                continue; // not within ~30 degrees of level
            }
            let d = -dot(nv, a);
            let inl = self
                .floor_pts
                .iter()
                .filter(|p| (dot(nv, **p) + d).abs() < 0.02)
                .count();
            // Prefer the lowest plane among equally supported ones.
            if best.is_none_or(|(_, bi)| inl > bi) {
                best = Some(([nv[0], nv[1], nv[2], d], inl));
            }
        }
        match best {
            Some((pl, inl)) if inl >= n / 10 => {
                self.floor = Some(pl);
                true
            }
            _ => false,
        }
    }

    /// Labels the foreground of the loaded frame into connected components
    /// and returns their count (at most [`MAX_BLOBS`], the largest kept).
    pub fn segment(&mut self) -> usize {
        let (w, h) = (self.w, self.h);
        for i in 0..w * h {
            let z = self.z[i];
            let b = self.bg[i];
            let mut fg = z > 0.0 && (b <= 0.0 || b - z > self.tolerance(b));
            if fg && let Some(f) = self.floor {
                let p = self.point(i);
                fg = f[0] * p[0] + f[1] * p[1] + f[2] * p[2] + f[3] > self.p.floor_margin_m;
            }
            self.labels[i] = if fg { i as u32 } else { NONE };
            self.parent[i] = i as u32;
            self.slot[i] = u16::MAX;
            self.count[i] = 0;
        }
        let c = self.p.connect_m;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if self.labels[i] == NONE {
                    continue;
                }
                let zi = self.z[i];
                if x > 0 && self.labels[i - 1] != NONE && (self.z[i - 1] - zi).abs() < c {
                    self.union(i, i - 1);
                }
                if y > 0 && self.labels[i - w] != NONE && (self.z[i - w] - zi).abs() < c {
                    self.union(i, i - w);
                }
            }
        }
        // Resolve roots and count each component's pixels, then gather the
        // statistics of the components big enough into the blob table
        // (speckle never takes a slot from the shopper).
        for i in 0..w * h {
            if self.labels[i] != NONE {
                let r = self.find(i);
                self.labels[i] = r;
                self.count[r as usize] += 1;
            }
        }
        self.blob_count = 0;
        let mut sums = [[0.0f64; 3]; MAX_BLOBS];
        for i in 0..w * h {
            if self.labels[i] == NONE {
                continue;
            }
            let r = self.labels[i];
            if self.count[r as usize] < MIN_COMPONENT_PIXELS {
                self.labels[i] = NONE;
                continue;
            }
            let known = self.slot[r as usize];
            let slot = if known != u16::MAX {
                known as usize
            } else if self.blob_count < MAX_BLOBS {
                self.slot[r as usize] = self.blob_count as u16;
                let (x, y) = ((i % w) as u32, (i / w) as u32);
                self.blobs[self.blob_count] = Blob {
                    label: r,
                    pixels: 0,
                    centroid: [0.0; 3],
                    top_y: f32::NEG_INFINITY,
                    bottom_y: f32::INFINITY,
                    bbox: [x, y, x, y],
                    top_h: f32::NEG_INFINITY,
                    bottom_h: f32::INFINITY,
                    z_min: f32::INFINITY,
                    z_max: 0.0,
                    head_w: 0.0,
                    torso_w: 0.0,
                    person: false,
                };
                sums[self.blob_count] = [0.0; 3];
                self.blob_count += 1;
                self.blob_count - 1
            } else {
                self.labels[i] = NONE;
                continue;
            };
            let p = self.point(i);
            let hp = self.height_of(p);
            let b = &mut self.blobs[slot];
            b.pixels += 1;
            for a in 0..3 {
                sums[slot][a] += f64::from(p[a]);
            }
            b.top_y = b.top_y.max(p[1]);
            b.bottom_y = b.bottom_y.min(p[1]);
            b.top_h = b.top_h.max(hp);
            b.bottom_h = b.bottom_h.min(hp);
            b.z_min = b.z_min.min(p[2]);
            b.z_max = b.z_max.max(p[2]);
            let (x, y) = ((i % w) as u32, (i / w) as u32);
            b.bbox = [
                b.bbox[0].min(x),
                b.bbox[1].min(y),
                b.bbox[2].max(x),
                b.bbox[3].max(y),
            ];
        }
        for (b, s) in self.blobs[..self.blob_count].iter_mut().zip(&sums) {
            let n = f64::from(b.pixels.max(1));
            b.centroid = [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32];
        }
        let min_px = self.min_pixels();
        for k in 0..self.blob_count {
            if self.blobs[k].pixels >= min_px {
                self.measure_person(k);
            }
        }
        self.blob_count
    }

    fn min_pixels(&self) -> u32 {
        ((self.p.min_blob_share * (self.w * self.h) as f32) as u32).max(MIN_COMPONENT_PIXELS)
    }

    fn find(&mut self, mut i: usize) -> u32 {
        while self.parent[i] as usize != i {
            let p = self.parent[i] as usize;
            self.parent[i] = self.parent[p];
            i = p;
        }
        i as u32
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
        }
    }

    /// The blobs of the last [`Segmenter::segment`].
    pub fn blobs(&self) -> &[Blob] {
        &self.blobs[..self.blob_count]
    }

    /// The shopper's blob by the engagement rules: big enough, centroid
    /// inside the zone (distance range, lateral window; widened by
    /// `hysteresis_m` for the blob nearest `previous`); the blob continuing
    /// `previous` wins (whatever its shape: a shopper bending or raising
    /// the arms is still the shopper), otherwise the nearest person-like
    /// blob ([`Blob::person`]).
    pub fn choose(
        &self,
        zone: &crate::skeleton::zone::EngagementZone,
        previous: Option<Vec3>,
    ) -> Option<Blob> {
        let min_px = self.min_pixels();
        let in_zone = |c: Vec3, m: f32| {
            c[2] >= zone.min_distance_m - m
                && c[2] <= zone.max_distance_m + m
                && c[0].abs() <= zone.half_width_m + m
        };
        let big = self.blobs().iter().filter(|b| b.pixels >= min_px);
        if let Some(prev) = previous {
            let cont = big
                .clone()
                .filter(|b| in_zone(b.centroid, zone.hysteresis_m))
                .map(|b| (b, crate::skeleton::math::dist(b.centroid, prev)))
                .filter(|(_, d)| *d < 0.5)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((b, _)) = cont {
                return Some(*b);
            }
        }
        big.filter(|b| b.person && in_zone(b.centroid, 0.0))
            .min_by(|a, b| a.centroid[2].total_cmp(&b.centroid[2]))
            .copied()
    }

    /// Joins to `main` the smaller blobs that belong to the same person: a
    /// limb cut off at a depth step or a row of missing readings (shoulder,
    /// elbow). A blob joins when its pixel box touches `main`'s box grown
    /// by a fifth of its width and its centre is within `reach_m` of
    /// `main`'s centre (and within 0.6 m in depth). Relabels its pixels.
    pub fn merge_near(&mut self, main: &mut Blob, reach_m: f32) {
        let w = self.w;
        let grow = (main.bbox[2] - main.bbox[0]) / 5 + 2;
        let bb = [
            main.bbox[0].saturating_sub(grow),
            main.bbox[1].saturating_sub(grow),
            main.bbox[2] + grow,
            main.bbox[3] + grow,
        ];
        for k in 0..self.blob_count {
            let b = self.blobs[k];
            if b.label == main.label || b.pixels < 8 {
                continue;
            }
            // Something standing on the floor beside the shopper (a chair,
            // a box) is not a cut-off limb; small pieces (a foot) are.
            if self.floor.is_some() && b.bottom_h < 0.12 && b.pixels * 20 > main.pixels {
                continue;
            }
            let touches = b.bbox[0] <= bb[2]
                && b.bbox[2] >= bb[0]
                && b.bbox[1] <= bb[3]
                && b.bbox[3] >= bb[1];
            let near = crate::skeleton::math::dist(b.centroid, main.centroid) < reach_m
                && (b.centroid[2] - main.centroid[2]).abs() < 0.6;
            if !(touches && near) {
                continue;
            }
            for y in b.bbox[1] as usize..=b.bbox[3] as usize {
                for x in b.bbox[0] as usize..=b.bbox[2] as usize {
                    if self.labels[y * w + x] == b.label {
                        self.labels[y * w + x] = main.label;
                    }
                }
            }
            let n = (main.pixels + b.pixels) as f32;
            for a in 0..3 {
                main.centroid[a] =
                    (main.centroid[a] * main.pixels as f32 + b.centroid[a] * b.pixels as f32) / n;
            }
            main.pixels += b.pixels;
            main.top_y = main.top_y.max(b.top_y);
            main.bottom_y = main.bottom_y.min(b.bottom_y);
            main.bbox = [
                main.bbox[0].min(b.bbox[0]),
                main.bbox[1].min(b.bbox[1]),
                main.bbox[2].max(b.bbox[2]),
                main.bbox[3].max(b.bbox[3]),
            ];
            self.blobs[k].pixels = 0;
            self.blobs[k].label = main.label;
        }
    }

    /// Writes up to `out.capacity()` points of blob `b` into `out`, spread
    /// evenly (a pixel stride chosen from the blob's size).
    pub fn sample(&self, b: &Blob, out: &mut Vec<Vec3>) {
        out.clear();
        let cap = out.capacity().max(1);
        let stride = ((b.pixels as f32 / cap as f32).sqrt().ceil() as usize).max(1);
        let [x0, y0, x1, y1] = b.bbox.map(|v| v as usize);
        for y in (y0..=y1).step_by(stride) {
            for x in (x0..=x1).step_by(stride) {
                let i = y * self.w + x;
                if self.labels[i] == b.label && out.len() < cap {
                    out.push(self.point(i));
                }
            }
        }
    }

    /// Chamfer (3-4) distance transform of blob `b`'s silhouette into
    /// [`Segmenter::dt`], in pixels, within the blob's box grown by
    /// `margin` pixels (outside it: the distance to the box).
    pub fn distance_transform(&mut self, b: &Blob, margin: usize) {
        let (w, h) = (self.w, self.h);
        let x0 = (b.bbox[0] as usize).saturating_sub(margin);
        let y0 = (b.bbox[1] as usize).saturating_sub(margin);
        let x1 = (b.bbox[2] as usize + margin).min(w - 1);
        let y1 = (b.bbox[3] as usize + margin).min(h - 1);
        let big = 1e6f32;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                self.dt[i] = if self.labels[i] == b.label { 0.0 } else { big };
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                let i = y * w + x;
                let mut d = self.dt[i];
                if x > x0 {
                    d = d.min(self.dt[i - 1] + 3.0);
                }
                if y > y0 {
                    d = d.min(self.dt[i - w] + 3.0);
                    if x > x0 {
                        d = d.min(self.dt[i - w - 1] + 4.0);
                    }
                    if x < x1 {
                        d = d.min(self.dt[i - w + 1] + 4.0);
                    }
                }
                self.dt[i] = d;
            }
        }
        for y in (y0..=y1).rev() {
            for x in (x0..=x1).rev() {
                let i = y * w + x;
                let mut d = self.dt[i];
                if x < x1 {
                    d = d.min(self.dt[i + 1] + 3.0);
                }
                if y < y1 {
                    d = d.min(self.dt[i + w] + 3.0);
                    if x < x1 {
                        d = d.min(self.dt[i + w + 1] + 4.0);
                    }
                    if x > x0 {
                        d = d.min(self.dt[i + w - 1] + 4.0);
                    }
                }
                self.dt[i] = d;
            }
        }
        for y in y0..=y1 {
            for x in x0..=x1 {
                self.dt[y * w + x] /= 3.0;
            }
        }
    }

    /// Distance (pixels) from pixel position `uv` to the blob's silhouette,
    /// from [`Segmenter::dt`]; off-image positions count as inside (unseen).
    #[inline]
    pub fn silhouette_distance(&self, uv: [f32; 2]) -> f32 {
        let (w, h) = (self.w as f32, self.h as f32);
        if !(uv[0] >= 0.0 && uv[1] >= 0.0 && uv[0] < w - 1.0 && uv[1] < h - 1.0) {
            // Outside the field of view nothing is known: no penalty.
            return 0.0;
        }
        // Bilinear, so that the fit sees a slope between pixel centres.
        let (x0, y0) = (uv[0].floor(), uv[1].floor());
        let (fx, fy) = (uv[0] - x0, uv[1] - y0);
        let i = y0 as usize * self.w + x0 as usize;
        let d = |j: usize| self.dt[j].min(60.0);
        let top = d(i) * (1.0 - fx) + d(i + 1) * fx;
        let bot = d(i + self.w) * (1.0 - fx) + d(i + self.w + 1) * fx;
        top * (1.0 - fy) + bot * fy
    }

    /// Changes the update parameters (live reload).
    pub fn params(&self) -> &SegmentParams {
        &self.p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hw::kinect::depth_camera;
    use crate::skeleton::zone::EngagementZone;
    use crate::studio::body::BodyParams;
    use crate::studio::depth::{DepthNoise, DepthRenderer};
    use crate::studio::motion::Pose;

    #[test]
    fn rendered_shopper_is_one_blob_without_the_floor() {
        let k = depth_camera(160, 120);
        let mut r = DepthRenderer::new(k);
        let body = BodyParams::shopper(2);
        let rig = body.rig();
        let mut s = Segmenter::new(k, SegmentParams::default());
        for f in 0..5 {
            r.frame(None, &body, &DepthNoise::default(), 3, f);
            assert!(s.load(&r.mm));
            s.learn(None, 0.2);
        }
        assert!(s.fit_floor());
        let fl = s.floor.unwrap();
        assert!((fl[3] - 0.9).abs() < 0.03, "floor {fl:?}");
        let j = Pose::neutral(&rig).joints(&rig);
        r.frame(Some(&j), &body, &DepthNoise::default(), 3, 9);
        s.load(&r.mm);
        s.segment();
        let b = s
            .choose(&EngagementZone::default(), None)
            .expect("a shopper blob");
        // The blob centre lies on the body, a little in front of HipCenter.
        let hc = j[0];
        assert!((b.centroid[0] - hc[0]).abs() < 0.08, "{:?}", b.centroid);
        assert!((b.centroid[2] - hc[2]).abs() < 0.2, "{:?}", b.centroid);
        // Head to shoes, minus the floor margin.
        assert!(b.top_y > j[3][1], "top {} head {}", b.top_y, j[3][1]);
        assert!(
            b.bottom_y > -0.9 && b.bottom_y < -0.75,
            "bottom {}",
            b.bottom_y
        );
        // Almost every body pixel belongs to this blob, no wall pixel with a
        // reading does (a missing reading in a gap of up to MAX_HOLE pixels
        // between body parts is filled from them).
        let mut on = 0;
        let mut body_px = 0;
        for i in 0..160 * 120 {
            let ideal = r.z[i];
            if ideal < r.scene[i] - 0.1 && r.mm[i] != 0 && s.point(i)[1] > -0.82 {
                body_px += 1;
                on += usize::from(s.labels[i] == b.label);
            } else if ideal >= r.scene[i] - 1e-4 && r.mm[i] != 0 {
                assert_ne!(s.labels[i], b.label, "background pixel {i} in the blob");
            }
        }
        assert!(on as f32 > 0.9 * body_px as f32, "{on} of {body_px}");
    }

    #[test]
    fn arms_spread_below_the_horizontal_are_a_person() {
        // Both arms straight out, 30 and 40 degrees below the horizontal:
        // they cross the band where the person test measures the torso, so
        // the band's whole extent is the arm span (about 1.4 m).
        let k = depth_camera(320, 240);
        let mut r = DepthRenderer::new(k);
        let body = BodyParams::shopper(3);
        let rig = body.rig();
        for a in [1.05f32, 0.87] {
            let mut s = Segmenter::new(k, SegmentParams::default());
            r.frame(None, &body, &DepthNoise::default(), 1, 0);
            s.load(&r.mm);
            s.learn(None, 1.0);
            s.fit_floor();
            let mut p = Pose::neutral(&rig);
            for side in 0..2 {
                p.upper_arm[side][0] = a;
                p.forearm[side][0] = a;
            }
            r.frame(Some(&p.joints(&rig)), &body, &DepthNoise::default(), 1, 1);
            s.load(&r.mm);
            s.segment();
            let b = s
                .choose(&EngagementZone::default(), None)
                .unwrap_or_else(|| panic!("arms at {a} rad: not a person"));
            assert!(b.torso_w > 1.2, "the band spans the arms: {}", b.torso_w);
        }
    }
}
