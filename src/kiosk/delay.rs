//! The delay line that holds the shopper's colour frames back by the DP's
//! look-ahead M, so that the garment chosen for frame i lands on frame i.
//!
//! A ring of M + 1 images allocated in `new`. [`DelayLine::push_swap`]
//! (the daemon's path) swaps the caller's frame buffer into the ring and
//! hands back the buffer of the frame that left it, so no pixel is copied
//! (the same hand-over as the camera mailbox); [`DelayLine::push`] copies
//! a frame the caller keeps; [`DelayLine::push_repeat`] stores the newest
//! frame again (a camera that delivered nothing new). Each returns the
//! frame M pushes older (or the oldest there is while filling).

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

    /// Stores a copy of `frame` (tagged with `tag`, e.g. its input index)
    /// and returns the frame `delay` pushes older with its tag; while the
    /// line fills, the oldest frame held.
    pub fn push(&mut self, frame: &RgbaImage, tag: u64) -> (&RgbaImage, u64) {
        let slot = &mut self.ring[self.head];
        if slot.width == frame.width && slot.height == frame.height {
            slot.data.copy_from_slice(&frame.data);
        } else {
            slot.clone_from(frame);
        }
        self.advance(tag)
    }

    /// As [`DelayLine::push`] without copying: `frame`'s buffer goes into
    /// the ring and `frame` gets the buffer of the frame that left it (its
    /// pixels are stale; the caller refills it, as the mailbox does).
    pub fn push_swap(&mut self, frame: &mut RgbaImage, tag: u64) -> (&RgbaImage, u64) {
        std::mem::swap(&mut self.ring[self.head], frame);
        self.advance(tag)
    }

    /// As [`DelayLine::push`] with the newest frame held (copied into the
    /// next slot): for a loop step without a fresh camera frame.
    pub fn push_repeat(&mut self, tag: u64) -> (&RgbaImage, u64) {
        let n = self.ring.len();
        let newest = (self.head + n - 1) % n;
        if newest != self.head {
            let (a, b) = if newest < self.head {
                let (l, r) = self.ring.split_at_mut(self.head);
                (&l[newest], &mut r[0])
            } else {
                let (l, r) = self.ring.split_at_mut(newest);
                (&r[0], &mut l[self.head])
            };
            if a.width == b.width && a.height == b.height {
                b.data.copy_from_slice(&a.data);
            } else {
                b.clone_from(a);
            }
        }
        self.advance(tag)
    }

    fn advance(&mut self, tag: u64) -> (&RgbaImage, u64) {
        let n = self.ring.len();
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
        // Swapping gives the same frames and tags, and hands back the
        // buffer of the frame that left the ring; repeating holds the newest.
        let mut d = DelayLine::new(3, 2, 2);
        let mut copy = DelayLine::new(3, 2, 2);
        let mut buf = RgbaImage::new(2, 2);
        for i in 0..8u8 {
            buf.fill([i, 0, 0, 255]);
            let f = buf.clone();
            let (o, tag) = d.push_swap(&mut buf, i as u64);
            let got = (o.pixel(0, 0)[0], tag);
            let (o2, tag2) = copy.push(&f, i as u64);
            assert_eq!(got, (o2.pixel(0, 0)[0], tag2), "push {i}");
            if i >= 4 {
                assert_eq!(buf.pixel(0, 0)[0], i - 4, "the buffer handed back");
            }
        }
        let (o, tag) = d.push_repeat(8);
        assert_eq!((o.pixel(0, 0)[0], tag), (5, 5));
        for t in 9..12 {
            d.push_repeat(t);
        }
        assert_eq!(d.shown().pixel(0, 0)[0], 7, "the newest frame, held");
        let mut z = DelayLine::new(0, 1, 1);
        let mut one = RgbaImage::filled(1, 1, [4, 0, 0, 255]);
        assert_eq!(z.push_swap(&mut one, 0).0.pixel(0, 0)[0], 4);
        assert_eq!(z.push_repeat(1).0.pixel(0, 0)[0], 4);
        let (o, _) = z.push(&RgbaImage::filled(1, 1, [9, 0, 0, 255]), 0);
        assert_eq!(o.pixel(0, 0)[0], 9);
    }
}
