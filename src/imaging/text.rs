//! Text for the kiosk screen: garment names, instructions, error and
//! "please call staff" screens, drawn with the public-domain 8x8 bitmap
//! font of the `font8x8` crate (ASCII and Latin-1; anything else shows as
//! `?`), scaled by an integer factor, on an optional background box.
//!
//! Text is drawn onto the RGBA frame *before* the framebuffer conversion.
//! The converter mirrors the frame (see `super::convert`), so a
//! [`TextPainter`] built with `mirrored = true` draws each box at the
//! mirrored place with mirrored glyphs: after the flip it reads correctly.
//! Coordinates given here are always those of the screen as seen (before
//! rotation, which the converter applies to text and image alike).
//!
//! Text can also be drawn onto a transparent layer and composited later
//! (the kiosk's fused composite + conversion, `super::convert`): the
//! result is the same bytes as drawing on the frame itself as long as every
//! pixel receives at most one translucent colour followed only by opaque
//! ones (a block's translucent box, then its opaque glyphs): "over" of a
//! colour onto transparent is that colour, and an opaque colour hides
//! whatever is below. Two translucent colours on one pixel (overlapping
//! boxes) would round differently; the kiosk composites a single block
//! this way.
//!
//! Drawing and word wrapping allocate nothing.

use super::RgbaImage;

/// Glyph cell side in font pixels.
pub const GLYPH: u32 = 8;

/// Looks of a text block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextStyle {
    /// Screen pixels per font pixel (1 = 8 px glyphs).
    pub scale: u32,
    /// Straight (not premultiplied) RGBA of the glyphs.
    pub color: [u8; 4],
    /// Straight RGBA of the box behind the text; alpha 0 for none.
    pub background: [u8; 4],
    /// Space between the text and the box edge, screen pixels.
    pub padding: u32,
    /// Extra space between lines, screen pixels.
    pub line_gap: u32,
}

impl Default for TextStyle {
    fn default() -> Self {
        TextStyle {
            scale: 3,
            color: [255, 255, 255, 255],
            background: [0, 0, 0, 160],
            padding: 8,
            line_gap: 4,
        }
    }
}

/// Where a block sits inside an area.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Anchor {
    TopLeft,
    TopCenter,
    Center,
    BottomCenter,
    BottomLeft,
}

/// The kiosk's full-screen messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KioskScreen<'a> {
    /// A camera or sensor is gone: ask for help.
    CallStaff,
    /// Any other error, with a short reason for the technician.
    Error(&'a str),
    /// Idle / instructions.
    Message { title: &'a str, body: &'a str },
}

/// Draws text onto frames (see the module doc for mirroring).
#[derive(Clone, Copy, Debug)]
pub struct TextPainter {
    mirrored: bool,
}

fn glyph(c: char) -> &'static [u8; 8] {
    let u = c as u32;
    match u {
        0x20..=0x7E => &font8x8::legacy::BASIC_LEGACY[u as usize],
        0xA0..=0xFF => &font8x8::legacy::LATIN_LEGACY[(u - 0xA0) as usize],
        _ => &font8x8::legacy::BASIC_LEGACY[b'?' as usize],
    }
}

/// Lines of `text` wrapped at `max_chars` columns (breaking at spaces, or
/// inside a word longer than a line), honouring `\n`. Yields sub-slices.
pub fn wrap(text: &str, max_chars: usize) -> impl Iterator<Item = &str> {
    let max = max_chars.max(1);
    text.split('\n').flat_map(move |para| {
        let mut rest = para;
        std::iter::from_fn(move || {
            if rest.is_empty() {
                return None;
            }
            let n = rest.chars().count();
            if n <= max {
                let l = rest;
                rest = "";
                return Some(l);
            }
            // Byte index of the char after `max` chars.
            let cut = rest.char_indices().nth(max).map_or(rest.len(), |(i, _)| i);
            let (line, next) = match rest[..cut].rfind(' ') {
                Some(sp) if sp > 0 => (&rest[..sp], &rest[sp + 1..]),
                _ => (&rest[..cut], &rest[cut..]),
            };
            rest = next.trim_start_matches(' ');
            Some(line)
        })
    })
}

fn over(dst: &mut [u8], rgba: [u8; 4]) {
    // Straight colour -> premultiplied, then "over".
    let a = rgba[3] as u32;
    for c in 0..3 {
        let s = (rgba[c] as u32 * a + 127) / 255;
        let t = dst[c] as u32 * (255 - a) + 128;
        dst[c] = (s + ((t + (t >> 8)) >> 8)).min(255) as u8;
    }
    let t = dst[3] as u32 * (255 - a) + 128;
    dst[3] = (a + ((t + (t >> 8)) >> 8)).min(255) as u8;
}

impl TextPainter {
    /// A painter; `mirrored` when the converter mirrors the frame.
    pub fn new(mirrored: bool) -> TextPainter {
        TextPainter { mirrored }
    }

    /// Where the screen box `b` (as `draw` returns it) lies in a frame
    /// `width` pixels wide: mirrored when this painter mirrors.
    pub fn frame_box(&self, b: [u32; 4], width: u32) -> [u32; 4] {
        if self.mirrored {
            [width - b[2].min(width), b[1], width - b[0].min(width), b[3]]
        } else {
            b
        }
    }

    /// Size of a block (box included) of the given lines.
    pub fn measure<'a>(lines: impl Iterator<Item = &'a str>, style: &TextStyle) -> (u32, u32) {
        let (mut w, mut n) = (0u32, 0u32);
        for l in lines {
            w = w.max(l.chars().count() as u32);
            n += 1;
        }
        let s = style.scale.max(1);
        let h = n * GLYPH * s + n.saturating_sub(1) * style.line_gap;
        (w * GLYPH * s + 2 * style.padding, h + 2 * style.padding)
    }

    /// Blends one screen pixel.
    fn put(&self, img: &mut RgbaImage, x: u32, y: u32, rgba: [u8; 4]) {
        if x >= img.width || y >= img.height {
            return;
        }
        let x = if self.mirrored { img.width - 1 - x } else { x };
        let i = (y as usize * img.width as usize + x as usize) * 4;
        over(&mut img.data[i..i + 4], rgba);
    }

    /// Draws `text` (wrapped to `max_chars` columns) with its box's top-left
    /// corner at screen `(x, y)`. Returns the box `[x0, y0, x1, y1)` in
    /// screen coordinates (clipped to the image).
    pub fn draw(
        &self,
        img: &mut RgbaImage,
        text: &str,
        max_chars: usize,
        x: u32,
        y: u32,
        style: &TextStyle,
    ) -> [u32; 4] {
        let (bw, bh) = Self::measure(wrap(text, max_chars), style);
        let b = [
            x.min(img.width),
            y.min(img.height),
            (x + bw).min(img.width),
            (y + bh).min(img.height),
        ];
        if style.background[3] > 0 {
            for yy in b[1]..b[3] {
                for xx in b[0]..b[2] {
                    self.put(img, xx, yy, style.background);
                }
            }
        }
        let s = style.scale.max(1);
        let mut ly = y + style.padding;
        for line in wrap(text, max_chars) {
            let mut lx = x + style.padding;
            for ch in line.chars() {
                let g = glyph(ch);
                for (gy, bits) in g.iter().enumerate() {
                    for gx in 0..GLYPH {
                        // font8x8: bit 0 is the leftmost pixel.
                        if bits & (1 << gx) == 0 {
                            continue;
                        }
                        for dy in 0..s {
                            for dx in 0..s {
                                let px = lx + gx * s + dx;
                                let py = ly + gy as u32 * s + dy;
                                self.put(img, px, py, style.color);
                            }
                        }
                    }
                }
                lx += GLYPH * s;
            }
            ly += GLYPH * s + style.line_gap;
        }
        b
    }

    /// Draws `text` anchored inside `area = [x0, y0, x1, y1)` (screen
    /// coordinates; e.g. the converter's visible rectangle), wrapped to
    /// the area's width.
    pub fn draw_in(
        &self,
        img: &mut RgbaImage,
        text: &str,
        area: [u32; 4],
        anchor: Anchor,
        style: &TextStyle,
    ) -> [u32; 4] {
        let aw = area[2].saturating_sub(area[0]);
        let ah = area[3].saturating_sub(area[1]);
        let cell = GLYPH * style.scale.max(1);
        let max_chars = (aw.saturating_sub(2 * style.padding) / cell).max(1) as usize;
        let (bw, bh) = Self::measure(wrap(text, max_chars), style);
        let margin = cell / 2;
        let cx = area[0] + aw.saturating_sub(bw) / 2;
        let (x, y) = match anchor {
            Anchor::TopLeft => (area[0] + margin, area[1] + margin),
            Anchor::TopCenter => (cx, area[1] + margin),
            Anchor::Center => (cx, area[1] + ah.saturating_sub(bh) / 2),
            Anchor::BottomCenter => (cx, (area[3].saturating_sub(bh + margin)).max(area[1])),
            Anchor::BottomLeft => (
                area[0] + margin,
                (area[3].saturating_sub(bh + margin)).max(area[1]),
            ),
        };
        self.draw(img, text, max_chars, x, y, style)
    }

    /// Paints a full-screen kiosk message over `img` (inside `area`).
    pub fn draw_screen(&self, img: &mut RgbaImage, screen: KioskScreen<'_>, area: [u32; 4]) {
        let (bg, title, body) = match screen {
            KioskScreen::CallStaff => (
                [120, 20, 20, 255],
                "Please call staff",
                "This mirror needs a hand. A member of staff will be with you shortly.",
            ),
            KioskScreen::Error(reason) => ([40, 40, 48, 255], "Out of order", reason),
            KioskScreen::Message { title, body } => ([20, 30, 50, 255], title, body),
        };
        for y in area[1]..area[3].min(img.height) {
            for x in area[0]..area[2].min(img.width) {
                self.put(img, x, y, bg);
            }
        }
        let aw = area[2].saturating_sub(area[0]);
        let big = (aw / (GLYPH * 20)).clamp(2, 8);
        let title_style = TextStyle {
            scale: big,
            background: [0, 0, 0, 0],
            ..TextStyle::default()
        };
        let body_style = TextStyle {
            scale: (big / 2).max(1),
            background: [0, 0, 0, 0],
            color: [230, 230, 230, 255],
            ..TextStyle::default()
        };
        let ah = area[3].saturating_sub(area[1]);
        let mid = area[1] + ah / 2;
        let t = self.draw_in(
            img,
            title,
            [area[0], area[1], area[2], mid],
            Anchor::BottomCenter,
            &title_style,
        );
        let _ = t;
        self.draw_in(
            img,
            body,
            [area[0], mid, area[2], area[3]],
            Anchor::TopCenter,
            &body_style,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_at_spaces_and_long_words() {
        let v: Vec<&str> = wrap("one two three four", 9).collect();
        assert_eq!(v, ["one two", "three", "four"]);
        let v: Vec<&str> = wrap("abcdefghij\nxy", 4).collect();
        assert_eq!(v, ["abcd", "efgh", "ij", "xy"]);
        assert_eq!(wrap("", 5).count(), 0);
    }

    #[test]
    fn glyphs_land_where_expected_and_mirror() {
        let style = TextStyle {
            scale: 2,
            background: [0, 0, 0, 0],
            padding: 0,
            ..TextStyle::default()
        };
        let mut a = RgbaImage::new(64, 32);
        TextPainter::new(false).draw(&mut a, "T", 10, 4, 4, &style);
        let mut b = RgbaImage::new(64, 32);
        TextPainter::new(true).draw(&mut b, "T", 10, 4, 4, &style);
        let lit = |img: &RgbaImage| img.data.chunks_exact(4).filter(|p| p[3] == 255).count();
        assert!(lit(&a) > 20);
        assert_eq!(lit(&a), lit(&b));
        // Mirrored drawing is the plain drawing flipped.
        for y in 0..32 {
            for x in 0..64 {
                assert_eq!(a.pixel(x, y), b.pixel(63 - x, y));
            }
        }
        // Everything inside the 16x16 cell at (4, 4).
        for y in 0..32 {
            for x in 0..64 {
                if a.pixel(x, y)[3] > 0 {
                    assert!((4..20).contains(&x) && (4..20).contains(&y));
                }
            }
        }
        // The top bar of a T is lit across the cell.
        assert_eq!(a.pixel(6, 4)[3], 255);
    }
}
