//! Framebuffer pixel layouts, described the way `FBIOGET_VSCREENINFO`
//! reports them (bit offset and length per channel), so that a display never
//! assumes a channel order.

/// One colour channel inside a pixel: bit offset from the least significant
/// bit of the pixel value (little-endian) and bit length; length 0 = absent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Bitfield {
    pub offset: u32,
    pub length: u32,
}

/// The memory layout of a frame a display shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameLayout {
    pub width: u32,
    pub height: u32,
    /// Bytes per row (at least `width * bits_per_pixel / 8`).
    pub stride: usize,
    pub bits_per_pixel: u32,
    pub red: Bitfield,
    pub green: Bitfield,
    pub blue: Bitfield,
    pub transp: Bitfield,
}

impl FrameLayout {
    /// 32-bit XRGB8888 (the common real framebuffer: blue in the lowest byte).
    pub fn xrgb8888(width: u32, height: u32) -> Self {
        FrameLayout {
            width,
            height,
            stride: width as usize * 4,
            bits_per_pixel: 32,
            red: Bitfield {
                offset: 16,
                length: 8,
            },
            green: Bitfield {
                offset: 8,
                length: 8,
            },
            blue: Bitfield {
                offset: 0,
                length: 8,
            },
            transp: Bitfield::default(),
        }
    }

    /// 32-bit R,G,B,A in byte order (the kernel's vfb; also plain RGBA8).
    pub fn rgba8888(width: u32, height: u32) -> Self {
        FrameLayout {
            width,
            height,
            stride: width as usize * 4,
            bits_per_pixel: 32,
            red: Bitfield {
                offset: 0,
                length: 8,
            },
            green: Bitfield {
                offset: 8,
                length: 8,
            },
            blue: Bitfield {
                offset: 16,
                length: 8,
            },
            transp: Bitfield {
                offset: 24,
                length: 8,
            },
        }
    }

    /// 16-bit RGB565 (red in the top five bits), the usual small-panel
    /// framebuffer.
    pub fn rgb565(width: u32, height: u32) -> Self {
        FrameLayout {
            width,
            height,
            stride: width as usize * 2,
            bits_per_pixel: 16,
            red: Bitfield {
                offset: 11,
                length: 5,
            },
            green: Bitfield {
                offset: 5,
                length: 6,
            },
            blue: Bitfield {
                offset: 0,
                length: 5,
            },
            transp: Bitfield::default(),
        }
    }

    /// 24-bit B,G,R in byte order (red in the third byte).
    pub fn bgr24(width: u32, height: u32) -> Self {
        FrameLayout {
            stride: width as usize * 3,
            bits_per_pixel: 24,
            ..FrameLayout::xrgb8888(width, height)
        }
    }

    /// Size in bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.stride * self.height as usize
    }
}
