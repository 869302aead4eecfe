//! The delay line that holds the shopper's colour frames back by the DP's
//! look-ahead M, so that the garment chosen for frame i lands on frame i.
//!
//! A ring of M + 1 images allocated in `new`; `push` copies a frame in and
//! returns the one M frames older (or the oldest there is while filling).

use crate::imaging::RgbaImage;

#[derive(Debug)]
pub struct DelayLine {
    ring: Vec<RgbaImage>,
    meta: Vec<u64>,
    head: usize,
    filled: usize,
    /// Slot of the frame the last `push` returned.
    shown: usize,
}

impl DelayLine {
    /// A line delaying by `delay` frames of `width` x `height`.
    pub fn new(delay: usize, width: u32, height: u32) -> Self {
        DelayLine {
            ring: (0..=delay).map(|_| RgbaImage::new(width, height)).collect(),
            meta: vec![0; delay + 1],
            head: 0,
            filled: 0,
            shown: 0,
        }
    }

    /// Delay in frames.
    pub fn delay(&self) -> usize {
        self.ring.len() - 1
    }

    /// Forgets the frames held (a new shopper, a new garment).
    pub fn clear(&mut self) {
        self.filled = 0;
    }

    /// Stores `frame` (tagged with `tag`, e.g. its input index) and returns
    /// the frame `delay` pushes older with its tag; while the line fills,
    /// the oldest frame held.
    pub fn push(&mut self, frame: &RgbaImage, tag: u64) -> (&RgbaImage, u64) {
        let n = self.ring.len();
        let slot = &mut self.ring[self.head];
        if slot.width == frame.width && slot.height == frame.height {
            slot.data.copy_from_slice(&frame.data);
        } else {
            slot.clone_from(frame);
        }
        self.meta[self.head] = tag;
        self.head = (self.head + 1) % n;
        self.filled = (self.filled + 1).min(n);
        let oldest = (self.head + n - self.filled) % n;
        self.shown = oldest;
        (&self.ring[oldest], self.meta[oldest])
    }

    /// The frame the last `push` returned (held until the next `push`).
    pub fn shown(&self) -> &RgbaImage {
        &self.ring[self.shown]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delays_by_m() {
        let mut d = DelayLine::new(3, 2, 2);
        let mut out = Vec::new();
        for i in 0..8u8 {
            let f = RgbaImage::filled(2, 2, [i, 0, 0, 255]);
            let (o, tag) = d.push(&f, i as u64);
            out.push((o.pixel(0, 0)[0], tag));
            assert_eq!(d.shown().pixel(0, 0)[0] as u64, tag);
        }
        assert_eq!(
            out.iter().map(|p| p.0).collect::<Vec<_>>(),
            vec![0, 0, 0, 0, 1, 2, 3, 4]
        );
        assert!(out.iter().all(|(v, t)| *v as u64 == *t));
        let mut z = DelayLine::new(0, 1, 1);
        let (o, _) = z.push(&RgbaImage::filled(1, 1, [9, 0, 0, 255]), 0);
        assert_eq!(o.pixel(0, 0)[0], 9);
    }
}
