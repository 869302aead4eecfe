//! The person test of a blob ([`Blob::person`]): a head, a torso, a
//! standing height (the module docs of [`super`]).

use super::{Blob, Segmenter};

impl Segmenter {
    /// Measures the head and torso widths of blob `k` and decides whether
    /// it is shaped like a standing person (module docs).
    pub(super) fn measure_person(&mut self, k: usize) {
        let b = self.blobs[k];
        if self.floor.is_none() {
            return;
        }
        let tall = b.top_h;
        let (mut head, mut torso) = (
            [f32::INFINITY, f32::NEG_INFINITY],
            [f32::INFINITY, f32::NEG_INFINITY],
        );
        let (t0, t1) = (0.45 * tall, 0.65 * tall);
        for y in b.bbox[1] as usize..=b.bbox[3] as usize {
            for x in b.bbox[0] as usize..=b.bbox[2] as usize {
                let i = y * self.w + x;
                if self.labels[i] != b.label {
                    continue;
                }
                let p = self.point(i);
                let hp = self.height_of(p);
                if hp > tall - 0.25 {
                    head = [head[0].min(p[0]), head[1].max(p[0])];
                } else if hp > t0 && hp < t1 {
                    torso = [torso[0].min(p[0]), torso[1].max(p[0])];
                }
            }
        }
        let wdt = |r: [f32; 2]| if r[1] >= r[0] { r[1] - r[0] } else { 0.0 };
        let (hw, tw) = (wdt(head), wdt(torso));
        let bb = b.bbox;
        let person = (1.25..=2.3).contains(&tall)
            && b.bottom_h <= 0.35
            && (0.08..=0.42).contains(&hw)
            && tw >= 0.22
            && self.trunk_width(&b, t0, t1) <= 1.2
            && b.z_max - b.z_min <= 1.2
            && bb[1] > 0
            && bb[0] > 0
            && (bb[2] as usize) < self.w - 1;
        let m = &mut self.blobs[k];
        m.head_w = hw;
        m.torso_w = tw;
        m.person = person;
    }

    /// The widest run of `b`'s pixels, between heights `t0` and `t1` above
    /// the floor, that holds the column of its box's centre: the trunk
    /// without arms held away from it (arms spread a little below the
    /// horizontal cross that band, and a band's full extent would then be
    /// the arm span).
    fn trunk_width(&self, b: &Blob, t0: f32, t1: f32) -> f32 {
        let cx = (b.bbox[0] as usize + b.bbox[2] as usize) / 2;
        let (x0, x1) = (b.bbox[0] as usize, b.bbox[2] as usize);
        let mut widest = 0.0f32;
        for y in b.bbox[1] as usize..=b.bbox[3] as usize {
            let row = y * self.w;
            if self.labels[row + cx] != b.label {
                continue;
            }
            let hp = self.height_of(self.point(row + cx));
            if hp <= t0 || hp >= t1 {
                continue;
            }
            let (mut l, mut r) = (cx, cx);
            while l > x0 && self.labels[row + l - 1] == b.label {
                l -= 1;
            }
            while r < x1 && self.labels[row + r + 1] == b.label {
                r += 1;
            }
            widest = widest.max(self.point(row + r)[0] - self.point(row + l)[0]);
        }
        widest
    }
}
