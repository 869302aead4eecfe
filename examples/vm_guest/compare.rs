//! Frames as the tests see them (packed RGB, 8 bits a channel), the
//! conversion from and to a framebuffer's pixel layout, and the comparison
//! of a screen read back against an expected composed frame.
//!
//! The framebuffer conversion honours the bit offsets and lengths that
//! `FBIOGET_VSCREENINFO` reports and assumes nothing else (the kernel's vfb
//! is R,G,B,A in byte order, most real screens X,R,G,B in a little-endian
//! word). Pixels are little-endian words of `bits_per_pixel` bits, as on
//! every x86 and ARM fbdev.

/// A packed RGB frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbFrame {
    pub width: u32,
    pub height: u32,
    /// `width * height * 3` bytes, rows top to bottom.
    pub rgb: Vec<u8>,
}

impl RgbFrame {
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    pub fn px(&self, i: usize) -> [u8; 3] {
        [self.rgb[3 * i], self.rgb[3 * i + 1], self.rgb[3 * i + 2]]
    }

    /// Number of distinct colours (a colour-bar pattern has at least 8).
    pub fn distinct_colours(&self) -> usize {
        let mut seen: Vec<[u8; 3]> = (0..self.pixels()).map(|i| self.px(i)).collect();
        seen.sort_unstable();
        seen.dedup();
        seen.len()
    }

    /// Fraction of pixels that differ (any channel) between two frames of one size.
    pub fn differing_fraction(&self, other: &RgbFrame) -> f64 {
        if self.pixels() == 0 || self.pixels() != other.pixels() {
            return 1.0;
        }
        let n = (0..self.pixels())
            .filter(|&i| self.px(i) != other.px(i))
            .count();
        n as f64 / self.pixels() as f64
    }
}

/// One channel's place in a pixel word (`struct fb_bitfield`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel {
    pub offset: u32,
    pub length: u32,
}

/// Where a framebuffer's visible page is and how its pixels are laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FbLayout {
    pub width: u32,
    pub height: u32,
    pub bits_per_pixel: u32,
    pub line_length: u32,
    pub red: Channel,
    pub green: Channel,
    pub blue: Channel,
}

impl FbLayout {
    pub fn bytes_per_pixel(&self) -> usize {
        self.bits_per_pixel.div_ceil(8) as usize
    }

    /// Bytes of one visible page.
    pub fn page_bytes(&self) -> usize {
        self.line_length as usize * self.height as usize
    }

    /// Whether every channel fits in the pixel word (a layout the
    /// conversion can handle: 8 to 32 bits a pixel, channels of 1 to 8 bits).
    pub fn is_supported(&self) -> bool {
        let fits = |c: Channel| {
            c.length >= 1 && c.length <= 8 && c.offset + c.length <= self.bits_per_pixel
        };
        (8..=32).contains(&self.bits_per_pixel)
            && fits(self.red)
            && fits(self.green)
            && fits(self.blue)
            && self.line_length as usize >= self.width as usize * self.bytes_per_pixel()
    }
}

fn expand(v: u32, c: Channel) -> u8 {
    let max = (1u32 << c.length) - 1;
    let x = (v >> c.offset) & max;
    ((x * 255 + max / 2) / max) as u8
}

fn shrink(v: u8, c: Channel) -> u32 {
    let max = (1u32 << c.length) - 1;
    ((u32::from(v) * max + 127) / 255) << c.offset
}

/// Decodes a visible page (`layout.page_bytes()` bytes) into RGB.
pub fn decode(page: &[u8], layout: &FbLayout) -> RgbFrame {
    let bpp = layout.bytes_per_pixel();
    let mut rgb = Vec::with_capacity(layout.width as usize * layout.height as usize * 3);
    for y in 0..layout.height as usize {
        let row = &page[y * layout.line_length as usize..];
        for x in 0..layout.width as usize {
            let mut w = [0u8; 4];
            w[..bpp].copy_from_slice(&row[x * bpp..x * bpp + bpp]);
            let v = u32::from_le_bytes(w);
            rgb.extend_from_slice(&[
                expand(v, layout.red),
                expand(v, layout.green),
                expand(v, layout.blue),
            ]);
        }
    }
    RgbFrame {
        width: layout.width,
        height: layout.height,
        rgb,
    }
}

/// Encodes an RGB frame of the layout's size into a page (other bits zero).
pub fn encode(frame: &RgbFrame, layout: &FbLayout) -> Vec<u8> {
    let bpp = layout.bytes_per_pixel();
    let mut page = vec![0u8; layout.page_bytes()];
    for y in 0..layout.height as usize {
        for x in 0..layout.width as usize {
            let [r, g, b] = frame.px(y * frame.width as usize + x);
            let v = shrink(r, layout.red) | shrink(g, layout.green) | shrink(b, layout.blue);
            let at = y * layout.line_length as usize + x * bpp;
            page[at..at + bpp].copy_from_slice(&v.to_le_bytes()[..bpp]);
        }
    }
    page
}

/// Tolerances of the composed-frame comparison (documented in
/// `hardware-notes/vm-tests.md`, "Scenario 1").
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// The garment region (pixels where the expected frame differs from the
    /// camera frame) is grown by this many pixels before the outside is
    /// required to equal the camera frame exactly.
    pub edge_px: u32,
    /// Largest mean absolute difference (0..255, over the three channels of
    /// every garment pixel) between the screen and the expected frame.
    pub inside_mean_abs: f64,
    /// The garment must cover at least / at most this fraction of the frame.
    pub min_coverage: f64,
    pub max_coverage: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance {
            edge_px: 2,
            inside_mean_abs: 8.0,
            min_coverage: 0.005,
            max_coverage: 0.6,
        }
    }
}

/// What the comparison found.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub garment_pixels: usize,
    pub coverage: f64,
    /// Pixels outside the grown garment region.
    pub outside_pixels: usize,
    /// Of those, pixels where the screen differs from the camera frame.
    pub outside_mismatches: usize,
    /// First mismatching outside pixel: (x, y, screen, camera).
    pub first_mismatch: Option<(u32, u32, [u8; 3], [u8; 3])>,
    pub inside_mean_abs: f64,
}

impl Comparison {
    /// The verdict under `tol`: `Err` names the first violated bound.
    pub fn verdict(&self, tol: &Tolerance) -> Result<(), String> {
        if self.coverage < tol.min_coverage || self.coverage > tol.max_coverage {
            return Err(format!(
                "expected frame's garment covers {:.2}% of the screen, outside [{:.2}%, {:.0}%]",
                100.0 * self.coverage,
                100.0 * tol.min_coverage,
                100.0 * tol.max_coverage
            ));
        }
        if self.outside_mismatches > 0 {
            let (x, y, s, c) = self.first_mismatch.unwrap_or((0, 0, [0; 3], [0; 3]));
            return Err(format!(
                "{} of {} pixels outside the garment differ from the camera frame (first at {x},{y}: screen {s:?}, camera {c:?})",
                self.outside_mismatches, self.outside_pixels
            ));
        }
        if self.inside_mean_abs > tol.inside_mean_abs {
            return Err(format!(
                "garment region differs from the expected frame by {:.2} on average (bound {:.2})",
                self.inside_mean_abs, tol.inside_mean_abs
            ));
        }
        Ok(())
    }
}

/// Compares `screen` with `expected` (the composed frame rendered offline)
/// given the `camera` frame both were composed from. All three have one size.
pub fn compare(
    screen: &RgbFrame,
    expected: &RgbFrame,
    camera: &RgbFrame,
    tol: &Tolerance,
) -> Comparison {
    let (w, h) = (camera.width as i64, camera.height as i64);
    let n = camera.pixels();
    let garment: Vec<bool> = (0..n).map(|i| expected.px(i) != camera.px(i)).collect();
    let garment_pixels = garment.iter().filter(|&&g| g).count();
    // Grow the garment region by `edge_px` (a square neighbourhood).
    let r = i64::from(tol.edge_px);
    let mut grown = garment.clone();
    for y in 0..h {
        for x in 0..w {
            if !garment[(y * w + x) as usize] {
                continue;
            }
            for yy in (y - r).max(0)..=(y + r).min(h - 1) {
                for xx in (x - r).max(0)..=(x + r).min(w - 1) {
                    grown[(yy * w + xx) as usize] = true;
                }
            }
        }
    }
    let mut outside_pixels = 0;
    let mut outside_mismatches = 0;
    let mut first_mismatch = None;
    let mut inside_sum = 0u64;
    for i in 0..n {
        if grown[i] {
            if garment[i] {
                let (s, e) = (screen.px(i), expected.px(i));
                inside_sum += (0..3).map(|c| u64::from(s[c].abs_diff(e[c]))).sum::<u64>();
            }
            continue;
        }
        outside_pixels += 1;
        if screen.px(i) != camera.px(i) {
            outside_mismatches += 1;
            if first_mismatch.is_none() {
                first_mismatch = Some((
                    (i as i64 % w) as u32,
                    (i as i64 / w) as u32,
                    screen.px(i),
                    camera.px(i),
                ));
            }
        }
    }
    Comparison {
        garment_pixels,
        coverage: garment_pixels as f64 / n.max(1) as f64,
        outside_pixels,
        outside_mismatches,
        first_mismatch,
        inside_mean_abs: if garment_pixels == 0 {
            0.0
        } else {
            inside_sum as f64 / (3 * garment_pixels) as f64
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout_rgba() -> FbLayout {
        FbLayout {
            width: 3,
            height: 2,
            bits_per_pixel: 32,
            line_length: 16,
            red: Channel {
                offset: 0,
                length: 8,
            },
            green: Channel {
                offset: 8,
                length: 8,
            },
            blue: Channel {
                offset: 16,
                length: 8,
            },
        }
    }

    fn frame(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> RgbFrame {
        let mut rgb = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgb.extend_from_slice(&f(x, y));
            }
        }
        RgbFrame {
            width: w,
            height: h,
            rgb,
        }
    }

    #[test]
    fn vfb_byte_order_is_r_g_b() {
        let l = layout_rgba();
        let f = frame(3, 2, |x, y| [10 + x as u8, 20 + y as u8, 30]);
        let page = encode(&f, &l);
        assert_eq!(&page[..4], &[10, 20, 30, 0]);
        assert_eq!(page.len(), 32, "line_length padding kept");
        assert_eq!(decode(&page, &l), f);
    }

    #[test]
    fn xrgb_and_rgb565_round_trip() {
        let mut l = layout_rgba();
        l.red.offset = 16;
        l.blue.offset = 0;
        let f = frame(3, 2, |x, y| [200, 100 + x as u8, 50 + y as u8]);
        let page = encode(&f, &l);
        assert_eq!(
            &page[..4],
            &[50, 100, 200, 0],
            "XRGB8888 is B,G,R,X in memory"
        );
        assert_eq!(decode(&page, &l), f);
        let l565 = FbLayout {
            bits_per_pixel: 16,
            line_length: 6,
            red: Channel {
                offset: 11,
                length: 5,
            },
            green: Channel {
                offset: 5,
                length: 6,
            },
            blue: Channel {
                offset: 0,
                length: 5,
            },
            ..l
        };
        let white = frame(3, 2, |_, _| [255, 255, 255]);
        assert_eq!(decode(&encode(&white, &l565), &l565), white);
        assert!(l565.is_supported());
    }

    #[test]
    fn comparison_catches_swapped_channels_outside_the_garment() {
        let cam = frame(20, 10, |x, _| [x as u8 * 10, 5, 200]);
        let mut expected = cam.clone();
        for y in 4..6 {
            for x in 8..12 {
                let i = (y * 20 + x) * 3;
                expected.rgb[i..i + 3].copy_from_slice(&[0, 255, 0]);
            }
        }
        let tol = Tolerance {
            max_coverage: 0.9,
            ..Tolerance::default()
        };
        let same = compare(&expected, &expected, &cam, &tol);
        assert_eq!(same.garment_pixels, 8);
        assert_eq!(same.outside_mismatches, 0);
        assert!(same.verdict(&tol).is_ok());
        // The screen shows red and blue swapped everywhere: must fail.
        let mut swapped = expected.clone();
        for p in swapped.rgb.chunks_exact_mut(3) {
            p.swap(0, 2);
        }
        let c = compare(&swapped, &expected, &cam, &tol);
        assert!(c.outside_mismatches > 0);
        assert!(c.verdict(&tol).is_err());
        // A garment missing from the screen: inside differs a lot.
        let c = compare(&cam, &expected, &cam, &tol);
        assert!(c.inside_mean_abs > 100.0);
        assert!(c.verdict(&tol).is_err());
    }
}
