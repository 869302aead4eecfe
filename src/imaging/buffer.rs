//! Owned images and borrowed views of premultiplied RGBA8 pixels.

/// An owned premultiplied RGBA8 image, rows packed (`stride = width * 4`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RgbaImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

/// A borrowed read-only view with an explicit row stride in bytes.
#[derive(Clone, Copy, Debug)]
pub struct RgbaView<'a> {
    pub width: u32,
    pub height: u32,
    pub stride: usize,
    pub data: &'a [u8],
}

/// A borrowed mutable view with an explicit row stride in bytes.
#[derive(Debug)]
pub struct RgbaViewMut<'a> {
    pub width: u32,
    pub height: u32,
    pub stride: usize,
    pub data: &'a mut [u8],
}

impl RgbaImage {
    /// A transparent black image.
    pub fn new(width: u32, height: u32) -> Self {
        RgbaImage {
            width,
            height,
            data: vec![0; width as usize * height as usize * 4],
        }
    }

    /// An image filled with one colour.
    pub fn filled(width: u32, height: u32, rgba: [u8; 4]) -> Self {
        let mut img = RgbaImage::new(width, height);
        img.fill(rgba);
        img
    }

    /// Fills every pixel with `rgba`.
    pub fn fill(&mut self, rgba: [u8; 4]) {
        for px in self.data.chunks_exact_mut(4) {
            px.copy_from_slice(&rgba);
        }
    }

    /// Bytes per row.
    pub fn stride(&self) -> usize {
        self.width as usize * 4
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = (y as usize * self.width as usize + x as usize) * 4;
        [
            self.data[i],
            self.data[i + 1],
            self.data[i + 2],
            self.data[i + 3],
        ]
    }

    /// Sets the pixel at (x, y).
    pub fn set_pixel(&mut self, x: u32, y: u32, rgba: [u8; 4]) {
        let i = (y as usize * self.width as usize + x as usize) * 4;
        self.data[i..i + 4].copy_from_slice(&rgba);
    }

    /// A read-only view of the whole image.
    pub fn view(&self) -> RgbaView<'_> {
        RgbaView {
            width: self.width,
            height: self.height,
            stride: self.stride(),
            data: &self.data,
        }
    }

    /// A mutable view of the whole image.
    pub fn view_mut(&mut self) -> RgbaViewMut<'_> {
        let stride = self.stride();
        RgbaViewMut {
            width: self.width,
            height: self.height,
            stride,
            data: &mut self.data,
        }
    }

    /// Resizes the buffer (reallocating only when it grows), contents unspecified.
    pub fn resize(&mut self, width: u32, height: u32) {
        self.width = width;
        self.height = height;
        self.data.resize(width as usize * height as usize * 4, 0);
    }

    /// Converts to an `image` crate buffer with straight (un-premultiplied) alpha.
    pub fn to_straight_image(&self) -> image::RgbaImage {
        let mut out = self.data.clone();
        for px in out.chunks_exact_mut(4) {
            let a = px[3] as u32;
            if a != 0 && a != 255 {
                for c in &mut px[..3] {
                    *c = ((*c as u32 * 255 + a / 2) / a).min(255) as u8;
                }
            }
        }
        image::RgbaImage::from_raw(self.width, self.height, out).expect("buffer size matches")
    }

    /// Builds a premultiplied image from an `image` crate buffer with straight alpha.
    pub fn from_straight_image(img: &image::RgbaImage) -> Self {
        let mut data = img.as_raw().clone();
        premultiply_in_place(&mut data);
        RgbaImage {
            width: img.width(),
            height: img.height(),
            data,
        }
    }
}

/// Premultiplies straight RGBA8 pixels in place, rounding to nearest.
pub fn premultiply_in_place(data: &mut [u8]) {
    for px in data.chunks_exact_mut(4) {
        let a = px[3] as u32;
        if a != 255 {
            for c in &mut px[..3] {
                *c = ((*c as u32 * a + 127) / 255) as u8;
            }
        }
    }
}

impl<'a> RgbaView<'a> {
    /// One row of pixels (`width * 4` bytes).
    pub fn row(&self, y: u32) -> &'a [u8] {
        let s = y as usize * self.stride;
        &self.data[s..s + self.width as usize * 4]
    }
}

impl RgbaViewMut<'_> {
    /// One mutable row of pixels (`width * 4` bytes).
    pub fn row_mut(&mut self, y: u32) -> &mut [u8] {
        let s = y as usize * self.stride;
        let w = self.width as usize * 4;
        &mut self.data[s..s + w]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn premultiply_round_trip_is_close() {
        let mut straight = image::RgbaImage::new(4, 1);
        straight.put_pixel(0, 0, image::Rgba([200, 100, 50, 128]));
        straight.put_pixel(1, 0, image::Rgba([10, 20, 30, 255]));
        straight.put_pixel(2, 0, image::Rgba([99, 99, 99, 0]));
        let p = RgbaImage::from_straight_image(&straight);
        assert_eq!(p.pixel(0, 0), [100, 50, 25, 128]);
        assert_eq!(p.pixel(2, 0), [0, 0, 0, 0]);
        let back = p.to_straight_image();
        let px = back.get_pixel(0, 0).0;
        assert!((px[0] as i32 - 200).abs() <= 2 && (px[2] as i32 - 50).abs() <= 2);
        assert_eq!(back.get_pixel(1, 0).0, [10, 20, 30, 255]);
    }
}
