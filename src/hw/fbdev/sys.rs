//! The Linux framebuffer ioctls, as raw `libc::ioctl` calls on a file
//! descriptor. Struct layouts and request numbers follow
//! `include/uapi/linux/fb.h` (struct `fb_bitfield`, `fb_var_screeninfo`,
//! `fb_fix_screeninfo`; `FBIOGET_VSCREENINFO` 0x4600, `FBIOPUT_VSCREENINFO`
//! 0x4601, `FBIOGET_FSCREENINFO` 0x4602, `FBIOPAN_DISPLAY` 0x4606,
//! `FBIO_WAITFORVSYNC` `_IOW('F', 0x20, __u32)`), and the `_IOW` encoding
//! of `include/uapi/asm-generic/ioctl.h` (with the powerpc/mips/sparc
//! variants of their `asm/ioctl.h`).
//!
//! This is the only file of the framebuffer backend with `unsafe`; every
//! ioctl wrapper here is safe to call with any open descriptor: the kernel
//! rejects a descriptor that is not a framebuffer with `ENOTTY`.

use std::io;
use std::os::fd::{AsRawFd, BorrowedFd};

/// `struct fb_bitfield` (linux/fb.h).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FbBitfield {
    /// Beginning of the bitfield, bits from the least significant bit.
    pub offset: u32,
    /// Length of the bitfield in bits.
    pub length: u32,
    /// Non-zero when the most significant bit is on the right.
    pub msb_right: u32,
}

/// `struct fb_var_screeninfo` (linux/fb.h): the variable screen information.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FbVarScreeninfo {
    pub xres: u32,
    pub yres: u32,
    pub xres_virtual: u32,
    pub yres_virtual: u32,
    pub xoffset: u32,
    pub yoffset: u32,
    pub bits_per_pixel: u32,
    /// 0 = colour, 1 = greyscale, > 1 = a FOURCC code.
    pub grayscale: u32,
    pub red: FbBitfield,
    pub green: FbBitfield,
    pub blue: FbBitfield,
    pub transp: FbBitfield,
    /// Non-zero: a non-standard pixel format.
    pub nonstd: u32,
    /// `FB_ACTIVATE_*`.
    pub activate: u32,
    /// Height of the picture in mm.
    pub height: u32,
    /// Width of the picture in mm.
    pub width: u32,
    pub accel_flags: u32,
    pub pixclock: u32,
    pub left_margin: u32,
    pub right_margin: u32,
    pub upper_margin: u32,
    pub lower_margin: u32,
    pub hsync_len: u32,
    pub vsync_len: u32,
    pub sync: u32,
    pub vmode: u32,
    pub rotate: u32,
    pub colorspace: u32,
    pub reserved: [u32; 4],
}

/// `struct fb_fix_screeninfo` (linux/fb.h): the fixed screen information.
/// `smem_start` and `mmio_start` are `unsigned long` in the header, which
/// is `c_ulong` here, so the size follows the platform (80 bytes on LP64).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FbFixScreeninfo {
    /// Identification string, NUL-padded.
    pub id: [u8; 16],
    pub smem_start: libc::c_ulong,
    /// Length of the frame buffer memory in bytes.
    pub smem_len: u32,
    /// `FB_TYPE_*`.
    pub type_: u32,
    pub type_aux: u32,
    /// `FB_VISUAL_*`.
    pub visual: u32,
    /// Zero when the hardware cannot pan horizontally.
    pub xpanstep: u16,
    /// Zero when the hardware cannot pan vertically.
    pub ypanstep: u16,
    pub ywrapstep: u16,
    /// Bytes per line.
    pub line_length: u32,
    pub mmio_start: libc::c_ulong,
    pub mmio_len: u32,
    pub accel: u32,
    pub capabilities: u16,
    pub reserved: [u16; 2],
}

/// `FB_TYPE_PACKED_PIXELS` (linux/fb.h).
pub const FB_TYPE_PACKED_PIXELS: u32 = 0;
/// `FB_VISUAL_MONO01` (linux/fb.h).
pub const FB_VISUAL_MONO01: u32 = 0;
/// `FB_VISUAL_MONO10` (linux/fb.h).
pub const FB_VISUAL_MONO10: u32 = 1;
/// `FB_VISUAL_TRUECOLOR` (linux/fb.h).
pub const FB_VISUAL_TRUECOLOR: u32 = 2;
/// `FB_VISUAL_PSEUDOCOLOR` (linux/fb.h).
pub const FB_VISUAL_PSEUDOCOLOR: u32 = 3;
/// `FB_VISUAL_DIRECTCOLOR` (linux/fb.h).
pub const FB_VISUAL_DIRECTCOLOR: u32 = 4;
/// `FB_VISUAL_STATIC_PSEUDOCOLOR` (linux/fb.h).
pub const FB_VISUAL_STATIC_PSEUDOCOLOR: u32 = 5;
/// `FB_ACTIVATE_NOW` (linux/fb.h): set the values immediately.
pub const FB_ACTIVATE_NOW: u32 = 0;

/// `FBIOGET_VSCREENINFO` (linux/fb.h).
pub const FBIOGET_VSCREENINFO: libc::c_ulong = 0x4600;
/// `FBIOPUT_VSCREENINFO` (linux/fb.h).
pub const FBIOPUT_VSCREENINFO: libc::c_ulong = 0x4601;
/// `FBIOGET_FSCREENINFO` (linux/fb.h).
pub const FBIOGET_FSCREENINFO: libc::c_ulong = 0x4602;
/// `FBIOPAN_DISPLAY` (linux/fb.h).
pub const FBIOPAN_DISPLAY: libc::c_ulong = 0x4606;
/// `FBIO_WAITFORVSYNC` = `_IOW('F', 0x20, __u32)` (linux/fb.h).
pub const FBIO_WAITFORVSYNC: libc::c_ulong = iow(b'F', 0x20, std::mem::size_of::<u32>());

// `_IOC` field layout: asm-generic/ioctl.h, except the architectures whose
// asm/ioctl.h widens the direction field to 3 bits and writes as 4.
#[cfg(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
))]
const IOC_WRITE: libc::c_ulong = 4;
#[cfg(not(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
)))]
const IOC_WRITE: libc::c_ulong = 1;
#[cfg(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
))]
const IOC_DIRSHIFT: u32 = 29;
#[cfg(not(any(
    target_arch = "powerpc",
    target_arch = "powerpc64",
    target_arch = "mips",
    target_arch = "mips64",
    target_arch = "sparc",
    target_arch = "sparc64"
)))]
const IOC_DIRSHIFT: u32 = 30;
const IOC_SIZESHIFT: u32 = 16;
const IOC_TYPESHIFT: u32 = 8;

/// `_IOW(type, nr, size)`.
const fn iow(ty: u8, nr: u8, size: usize) -> libc::c_ulong {
    (IOC_WRITE << IOC_DIRSHIFT)
        | ((size as libc::c_ulong) << IOC_SIZESHIFT)
        | ((ty as libc::c_ulong) << IOC_TYPESHIFT)
        | nr as libc::c_ulong
}

/// Issues `request` with a pointer to `arg`.
///
/// # Safety
/// `request` must be an ioctl whose argument is a pointer to a `T` that the
/// kernel reads and/or writes (and nothing beyond it), so that `arg` is a
/// valid, exclusively borrowed object of the size the kernel expects.
unsafe fn ioctl_ptr<T>(fd: BorrowedFd<'_>, request: libc::c_ulong, arg: &mut T) -> io::Result<()> {
    // SAFETY: the caller guarantees that `request` takes a `*mut T`; `arg`
    // is a live exclusive reference, and `fd` is an open descriptor for the
    // duration of the call (BorrowedFd).
    let rc = unsafe { libc::ioctl(fd.as_raw_fd(), request as _, arg as *mut T) };
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// `FBIOGET_VSCREENINFO`.
pub fn get_var(fd: BorrowedFd<'_>) -> io::Result<FbVarScreeninfo> {
    let mut v = FbVarScreeninfo::default();
    // SAFETY: FBIOGET_VSCREENINFO writes one `struct fb_var_screeninfo`,
    // whose layout FbVarScreeninfo reproduces (size checked in tests).
    unsafe { ioctl_ptr(fd, FBIOGET_VSCREENINFO, &mut v) }?;
    Ok(v)
}

/// `FBIOPUT_VSCREENINFO`; the kernel writes back the mode it chose.
pub fn put_var(fd: BorrowedFd<'_>, var: &mut FbVarScreeninfo) -> io::Result<()> {
    // SAFETY: FBIOPUT_VSCREENINFO reads and writes back one
    // `struct fb_var_screeninfo`.
    unsafe { ioctl_ptr(fd, FBIOPUT_VSCREENINFO, var) }
}

/// `FBIOGET_FSCREENINFO`.
pub fn get_fix(fd: BorrowedFd<'_>) -> io::Result<FbFixScreeninfo> {
    let mut f = FbFixScreeninfo::default();
    // SAFETY: FBIOGET_FSCREENINFO writes one `struct fb_fix_screeninfo`,
    // whose layout FbFixScreeninfo reproduces (size checked in tests).
    unsafe { ioctl_ptr(fd, FBIOGET_FSCREENINFO, &mut f) }?;
    Ok(f)
}

/// `FBIOPAN_DISPLAY`: the kernel reads `xoffset`, `yoffset` and `vmode`.
pub fn pan(fd: BorrowedFd<'_>, var: &mut FbVarScreeninfo) -> io::Result<()> {
    // SAFETY: FBIOPAN_DISPLAY reads one `struct fb_var_screeninfo`.
    unsafe { ioctl_ptr(fd, FBIOPAN_DISPLAY, var) }
}

/// `FBIO_WAITFORVSYNC` on CRTC 0: blocks until the next vertical blank.
pub fn wait_for_vsync(fd: BorrowedFd<'_>) -> io::Result<()> {
    let mut crtc: u32 = 0;
    // SAFETY: FBIO_WAITFORVSYNC reads one `__u32` (the CRTC index).
    unsafe { ioctl_ptr(fd, FBIO_WAITFORVSYNC, &mut crtc) }
}

/// Maps the first `len` bytes of the framebuffer memory, shared and
/// writable.
pub fn map_shared(file: &std::fs::File, len: usize) -> io::Result<memmap2::MmapMut> {
    // SAFETY: memmap2 requires that the mapped object is not truncated
    // underneath the mapping. Framebuffer memory is not a file: the driver
    // allocates `smem_len` bytes for the device's lifetime and `len` is
    // checked against it by the caller (BufferPlan). Other writers (a
    // console) only change pixel bytes, which are plain `u8`s to us.
    unsafe { memmap2::MmapOptions::new().len(len).map_mut(file) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn struct_sizes_match_the_kernel() {
        // linux/fb.h: 3 x u32; 28 x u32 + 4 bitfields; LP64 fix is 80 bytes
        // (68 on ILP32).
        assert_eq!(size_of::<FbBitfield>(), 12);
        assert_eq!(size_of::<FbVarScreeninfo>(), 160);
        assert_eq!(offset_of!(FbVarScreeninfo, red), 32);
        assert_eq!(offset_of!(FbVarScreeninfo, nonstd), 80);
        assert_eq!(offset_of!(FbVarScreeninfo, reserved), 144);
        #[cfg(target_pointer_width = "64")]
        {
            assert_eq!(size_of::<FbFixScreeninfo>(), 80);
            assert_eq!(offset_of!(FbFixScreeninfo, smem_len), 24);
            assert_eq!(offset_of!(FbFixScreeninfo, line_length), 48);
            assert_eq!(offset_of!(FbFixScreeninfo, mmio_start), 56);
            assert_eq!(offset_of!(FbFixScreeninfo, capabilities), 72);
        }
        #[cfg(target_pointer_width = "32")]
        assert_eq!(size_of::<FbFixScreeninfo>(), 68);
    }

    #[test]
    fn request_numbers() {
        assert_eq!(FBIOGET_VSCREENINFO, 0x4600);
        #[cfg(any(target_arch = "x86_64", target_arch = "aarch64", target_arch = "arm"))]
        assert_eq!(FBIO_WAITFORVSYNC, 0x4004_4620);
    }

    #[test]
    fn a_regular_file_is_not_a_framebuffer() {
        use std::os::fd::AsFd;
        let f = std::fs::File::open("/proc/self/stat").unwrap();
        let e = get_var(f.as_fd()).unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::ENOTTY));
    }
}
