//! Linux framebuffer (`/dev/fbN`) display on memmap2: reads the mode the
//! kernel reports, exposes it as a [`FrameLayout`] (the channel offsets and
//! lengths of `FBIOGET_VSCREENINFO`, `line_length` as the stride), and shows
//! frames by panning between two buffers when the virtual height holds two,
//! or by copying a RAM shadow into the visible buffer otherwise.
//!
//! Invariants: after [`FbDisplay::open`] nothing allocates ([`Display::back_buffer`]
//! and [`Display::present`] only index the mapping and issue ioctls); the
//! pixel format is never assumed (the kernel's `vfb` is R,G,B,A in byte order,
//! most real framebuffers XRGB8888), and modes the layout cannot describe
//! (palette, greyscale, FOURCC, planar, non-standard) are refused at open with
//! a message saying why. This module never writes outside the mapped frame
//! buffers and never panics on what the driver reports.
//!
//! Double buffering: buffer 0 is the first `yres` lines of the virtual
//! screen, buffer 1 the next `yres` lines. `present` pans (`FBIOPAN_DISPLAY`)
//! to the back buffer and then waits for the vertical blank
//! (`FBIO_WAITFORVSYNC`) so that the buffer just hidden is no longer scanned
//! out when drawing into it starts. Drivers without vsync answer `ENOTTY`;
//! waiting is then switched off and logged once. When the virtual height is
//! too small, `FBIOPUT_VSCREENINFO` is tried once to double it (the original
//! mode is restored on drop).
//!
//! All `unsafe` (the ioctls and the mapping) is in [`sys`].

pub mod sys;

use std::fs::{File, OpenOptions};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};

use memmap2::MmapMut;
use serde::Deserialize;

use super::{DeviceError, Display};
use crate::imaging::pixfmt::{Bitfield, FrameLayout};
use sys::{FbFixScreeninfo, FbVarScreeninfo};

/// How the framebuffer display is driven. Config section `[display.fbdev]`.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FbOptions {
    /// Frame buffers to use: 2 = pan between two (when the virtual height
    /// allows, else falls back to 1), 1 = draw into RAM and copy. Default 2.
    pub buffers: u32,
    /// Try `FBIOPUT_VSCREENINFO` to double the virtual height when it holds
    /// only one frame. Default true.
    pub enlarge_virtual: bool,
    /// Wait for the vertical blank after each frame when the driver supports
    /// it. Default true.
    pub vsync: bool,
    /// Clear the screen to black when the display is dropped. Default true.
    pub clear_on_close: bool,
}

impl Default for FbOptions {
    fn default() -> Self {
        FbOptions {
            buffers: 2,
            enlarge_virtual: true,
            vsync: true,
            clear_on_close: true,
        }
    }
}

impl FbOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        if !(1..=2).contains(&self.buffers) {
            return Err(crate::util::param::ParamError::new(
                "buffers",
                "buffers must be 1 or 2",
            ));
        }
        Ok(())
    }
}

/// Turns the kernel's mode description into a [`FrameLayout`], or says why
/// the mode cannot be drawn into.
pub fn layout_from_screeninfo(
    var: &FbVarScreeninfo,
    fix: &FbFixScreeninfo,
) -> Result<FrameLayout, String> {
    if fix.type_ != sys::FB_TYPE_PACKED_PIXELS {
        return Err(format!(
            "framebuffer type {} is not packed pixels (planar and interleaved layouts are not supported)",
            fix.type_
        ));
    }
    match fix.visual {
        sys::FB_VISUAL_TRUECOLOR => {}
        sys::FB_VISUAL_PSEUDOCOLOR | sys::FB_VISUAL_STATIC_PSEUDOCOLOR => {
            return Err(format!(
                "{}-bit palette (pseudocolour) mode is not supported: set a 16, 24 or 32-bit true-colour mode (e.g. `fbset -depth 32`)",
                var.bits_per_pixel
            ));
        }
        sys::FB_VISUAL_MONO01 | sys::FB_VISUAL_MONO10 => {
            return Err("monochrome mode is not supported".into());
        }
        sys::FB_VISUAL_DIRECTCOLOR => {
            return Err(
                "direct-colour mode (channels through a colour map) is not supported: set a true-colour mode"
                    .into(),
            );
        }
        v => return Err(format!("unknown visual {v}")),
    }
    if var.grayscale != 0 {
        return Err(format!(
            "greyscale / FOURCC mode ({:#x}) is not supported",
            var.grayscale
        ));
    }
    if var.nonstd != 0 {
        return Err(format!(
            "non-standard pixel format {:#x} is not supported",
            var.nonstd
        ));
    }
    if !matches!(var.bits_per_pixel, 16 | 24 | 32) {
        return Err(format!(
            "{} bits per pixel is not supported (16, 24 or 32)",
            var.bits_per_pixel
        ));
    }
    if var.xres == 0 || var.yres == 0 {
        return Err(format!("empty mode {}x{}", var.xres, var.yres));
    }
    let bpp = var.bits_per_pixel;
    let mut used = 0u64;
    for (name, b, required) in [
        ("red", var.red, true),
        ("green", var.green, true),
        ("blue", var.blue, true),
        ("transp", var.transp, false),
    ] {
        if b.msb_right != 0 {
            return Err(format!("{name} channel has msb_right set (not supported)"));
        }
        if b.length == 0 {
            if required {
                return Err(format!("{name} channel has length 0"));
            }
            continue;
        }
        if b.length > 8 {
            return Err(format!(
                "{name} channel is {} bits (at most 8 supported)",
                b.length
            ));
        }
        if b.offset.checked_add(b.length).is_none_or(|end| end > bpp) {
            return Err(format!(
                "{name} channel (offset {}, length {}) does not fit in {bpp} bits",
                b.offset, b.length
            ));
        }
        let mask = ((1u64 << b.length) - 1) << b.offset;
        if used & mask != 0 {
            return Err(format!("{name} channel overlaps another channel"));
        }
        used |= mask;
    }
    let row_bytes = var.xres as usize * (bpp as usize / 8);
    // A few drivers report line_length 0; the virtual width is the row then.
    let stride = if fix.line_length == 0 {
        var.xres_virtual.max(var.xres) as usize * (bpp as usize / 8)
    } else {
        fix.line_length as usize
    };
    if stride < row_bytes {
        return Err(format!(
            "line_length {stride} is shorter than a row of {row_bytes} bytes"
        ));
    }
    let bf = |b: sys::FbBitfield| Bitfield {
        offset: b.offset,
        length: b.length,
    };
    Ok(FrameLayout {
        width: var.xres,
        height: var.yres,
        stride,
        bits_per_pixel: bpp,
        red: bf(var.red),
        green: bf(var.green),
        blue: bf(var.blue),
        transp: bf(var.transp),
    })
}

/// Where the frame buffers lie in the device memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferPlan {
    /// 1 or 2.
    pub count: usize,
    /// Bytes of one frame (`stride * yres`).
    pub frame_bytes: usize,
    /// `yoffset` to pan to for each buffer.
    pub yoffsets: [u32; 2],
    /// Byte offset of each buffer in the mapping.
    pub byte_offsets: [usize; 2],
    /// Bytes to map from the start of the device memory.
    pub map_len: usize,
}

impl BufferPlan {
    /// Plans `wanted` (1 or 2) buffers for a validated `layout`; falls back
    /// to one buffer (with the reason) when panning cannot give two.
    pub fn new(
        layout: &FrameLayout,
        var: &FbVarScreeninfo,
        fix: &FbFixScreeninfo,
        wanted: u32,
    ) -> Result<(BufferPlan, Option<String>), String> {
        let frame_bytes = layout.frame_bytes();
        let smem = fix.smem_len as usize;
        if smem < frame_bytes {
            return Err(format!(
                "framebuffer memory ({smem} bytes) is smaller than one frame ({frame_bytes} bytes)"
            ));
        }
        let single = BufferPlan {
            count: 1,
            frame_bytes,
            yoffsets: [0, 0],
            byte_offsets: [0, 0],
            map_len: frame_bytes,
        };
        if wanted < 2 {
            return Ok((single, None));
        }
        let why = if var.yres_virtual < var.yres.saturating_mul(2) {
            Some(format!(
                "virtual height {} is below 2 x {}",
                var.yres_virtual, var.yres
            ))
        } else if fix.ypanstep == 0 {
            Some("the driver cannot pan vertically (ypanstep 0)".to_string())
        } else if !var.yres.is_multiple_of(u32::from(fix.ypanstep)) {
            Some(format!(
                "yres {} is not a multiple of ypanstep {}",
                var.yres, fix.ypanstep
            ))
        } else if smem < 2 * frame_bytes {
            Some(format!(
                "framebuffer memory ({smem} bytes) holds less than two frames"
            ))
        } else {
            None
        };
        if let Some(reason) = why {
            return Ok((single, Some(reason)));
        }
        Ok((
            BufferPlan {
                count: 2,
                frame_bytes,
                yoffsets: [0, var.yres],
                byte_offsets: [0, var.yres as usize * layout.stride],
                map_len: 2 * frame_bytes,
            },
            None,
        ))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Vsync {
    On,
    Off,
}

/// A framebuffer device as a [`Display`].
pub struct FbDisplay {
    path: PathBuf,
    file: File,
    map: MmapMut,
    /// Current mode; `yoffset` is the displayed buffer's.
    var: FbVarScreeninfo,
    /// The mode found at open, when `FBIOPUT_VSCREENINFO` changed it.
    original_var: Option<FbVarScreeninfo>,
    id: String,
    layout: FrameLayout,
    plan: BufferPlan,
    /// Index of the buffer being shown.
    front: usize,
    /// Drawing buffer in single-buffer mode (empty when double-buffered).
    shadow: Vec<u8>,
    vsync: Vsync,
    clear_on_close: bool,
}

fn io_err(path: &Path, call: &'static str, source: std::io::Error) -> DeviceError {
    match source.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => DeviceError::Gone {
            device: path.display().to_string(),
            reason: call.to_string(),
            source: Some(Box::new(source)),
        },
        _ => DeviceError::Io {
            device: path.display().to_string(),
            call,
            source,
        },
    }
}

impl FbDisplay {
    /// Opens `path` (e.g. `/dev/fb0`), reads its mode and maps its memory.
    pub fn open(path: &Path, opts: &FbOptions) -> Result<FbDisplay, DeviceError> {
        let unsupported = |reason: String| DeviceError::Unsupported {
            device: path.display().to_string(),
            reason,
        };
        opts.validate().map_err(|e| DeviceError::Refused {
            device: path.display().to_string(),
            source: Box::new(e),
        })?;
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|e| io_err(path, "open", e))?;
        let fd = file.as_fd();
        let mut var = sys::get_var(fd).map_err(|e| {
            if e.raw_os_error() == Some(libc::ENOTTY) {
                unsupported("not a framebuffer device (FBIOGET_VSCREENINFO: ENOTTY)".into())
            } else {
                io_err(path, "FBIOGET_VSCREENINFO", e)
            }
        })?;
        let mut fix = sys::get_fix(fd).map_err(|e| io_err(path, "FBIOGET_FSCREENINFO", e))?;
        let mut layout = layout_from_screeninfo(&var, &fix).map_err(unsupported)?;
        let mut original_var = None;
        if opts.buffers == 2
            && opts.enlarge_virtual
            && var.yres_virtual < var.yres.saturating_mul(2)
        {
            let mut want = var;
            want.yres_virtual = var.yres.saturating_mul(2);
            want.xres_virtual = var.xres_virtual.max(var.xres);
            want.xoffset = 0;
            want.yoffset = 0;
            want.activate = sys::FB_ACTIVATE_NOW;
            match sys::put_var(fd, &mut want) {
                Ok(()) => {
                    let new_var =
                        sys::get_var(fd).map_err(|e| io_err(path, "FBIOGET_VSCREENINFO", e))?;
                    let new_fix =
                        sys::get_fix(fd).map_err(|e| io_err(path, "FBIOGET_FSCREENINFO", e))?;
                    original_var = Some(var);
                    tracing::info!(
                        device = %path.display(),
                        yres_virtual = new_var.yres_virtual,
                        "enlarged the virtual height for double buffering"
                    );
                    var = new_var;
                    fix = new_fix;
                    layout = layout_from_screeninfo(&var, &fix).map_err(unsupported)?;
                }
                Err(e) => tracing::info!(
                    device = %path.display(),
                    error = %e,
                    "cannot enlarge the virtual height (FBIOPUT_VSCREENINFO); single buffer"
                ),
            }
        }
        let (plan, fallback) =
            BufferPlan::new(&layout, &var, &fix, opts.buffers).map_err(unsupported)?;
        if let Some(reason) = fallback {
            tracing::info!(device = %path.display(), %reason, "framebuffer: single buffer");
        }
        let map = sys::map_shared(&file, plan.map_len).map_err(|e| io_err(path, "mmap", e))?;
        let id_len = fix.id.iter().position(|&b| b == 0).unwrap_or(fix.id.len());
        let id = String::from_utf8_lossy(&fix.id[..id_len]).into_owned();
        let shadow = if plan.count == 1 {
            vec![0u8; plan.frame_bytes]
        } else {
            Vec::new()
        };
        let mut d = FbDisplay {
            path: path.to_path_buf(),
            file,
            map,
            var,
            original_var,
            id,
            layout,
            plan,
            front: 0,
            shadow,
            vsync: if opts.vsync { Vsync::On } else { Vsync::Off },
            clear_on_close: opts.clear_on_close,
        };
        if d.plan.count == 2 && (d.var.yoffset != 0 || d.var.xoffset != 0) {
            d.pan_to(0)?;
        }
        tracing::info!(display = %d.describe(), "framebuffer open");
        Ok(d)
    }

    /// The buffer plan in use (1 or 2 buffers, offsets).
    pub fn plan(&self) -> &BufferPlan {
        &self.plan
    }

    /// True while vsync waiting is on.
    pub fn is_vsync_on(&self) -> bool {
        self.vsync == Vsync::On
    }

    /// Clears every buffer to black (all bits zero) and shows buffer 0.
    pub fn clear(&mut self) -> Result<(), DeviceError> {
        self.map[..self.plan.map_len].fill(0);
        self.shadow.fill(0);
        if self.plan.count == 2 && self.front != 0 {
            self.pan_to(0)?;
        }
        Ok(())
    }

    fn pan_to(&mut self, buffer: usize) -> Result<(), DeviceError> {
        self.var.xoffset = 0;
        self.var.yoffset = self.plan.yoffsets[buffer];
        sys::pan(self.file.as_fd(), &mut self.var)
            .map_err(|e| io_err(&self.path, "FBIOPAN_DISPLAY", e))?;
        self.front = buffer;
        Ok(())
    }

    fn wait_vsync(&mut self) -> Result<(), DeviceError> {
        if self.vsync == Vsync::Off {
            return Ok(());
        }
        match sys::wait_for_vsync(self.file.as_fd()) {
            Ok(()) => Ok(()),
            Err(e) if matches!(e.raw_os_error(), Some(libc::ENODEV) | Some(libc::ENXIO)) => {
                Err(io_err(&self.path, "FBIO_WAITFORVSYNC", e))
            }
            Err(e) => {
                self.vsync = Vsync::Off;
                if e.raw_os_error() == Some(libc::ENOTTY) {
                    tracing::info!(device = %self.path.display(), "driver has no FBIO_WAITFORVSYNC; vsync off");
                } else {
                    tracing::warn!(device = %self.path.display(), error = %e, "FBIO_WAITFORVSYNC failed; vsync off");
                }
                Ok(())
            }
        }
    }
}

impl Display for FbDisplay {
    fn layout(&self) -> FrameLayout {
        self.layout
    }

    fn back_buffer(&mut self) -> &mut [u8] {
        if self.plan.count == 2 {
            let back = 1 - self.front;
            let start = self.plan.byte_offsets[back];
            &mut self.map[start..start + self.plan.frame_bytes]
        } else {
            &mut self.shadow
        }
    }

    fn present(&mut self) -> Result<(), DeviceError> {
        if self.plan.count == 2 {
            self.pan_to(1 - self.front)?;
            self.wait_vsync()
        } else {
            self.wait_vsync()?;
            self.map[..self.plan.frame_bytes].copy_from_slice(&self.shadow);
            Ok(())
        }
    }

    fn describe(&self) -> String {
        let l = &self.layout;
        format!(
            "{} ({:?}) {}x{} {}bpp R{}:{} G{}:{} B{}:{} A{}:{} stride {}, {} buffer{}, vsync {}",
            self.path.display(),
            self.id,
            l.width,
            l.height,
            l.bits_per_pixel,
            l.red.offset,
            l.red.length,
            l.green.offset,
            l.green.length,
            l.blue.offset,
            l.blue.length,
            l.transp.offset,
            l.transp.length,
            l.stride,
            self.plan.count,
            if self.plan.count == 2 { "s (pan)" } else { "" },
            if self.vsync == Vsync::On { "on" } else { "off" },
        )
    }
}

impl Drop for FbDisplay {
    fn drop(&mut self) {
        if self.clear_on_close
            && let Err(e) = self.clear()
        {
            tracing::warn!(device = %self.path.display(), error = %e, "could not clear the screen");
        }
        if let Some(mut v) = self.original_var.take() {
            v.activate = sys::FB_ACTIVATE_NOW;
            if let Err(e) = sys::put_var(self.file.as_fd(), &mut v) {
                tracing::debug!(device = %self.path.display(), error = %e, "could not restore the original mode");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::sys::{FbBitfield, FbFixScreeninfo, FbVarScreeninfo};
    use super::*;

    fn bf(offset: u32, length: u32) -> FbBitfield {
        FbBitfield {
            offset,
            length,
            msb_right: 0,
        }
    }

    /// The kernel's vfb at 32 bpp: R,G,B,A in byte order.
    fn vfb32(w: u32, h: u32, vh: u32) -> (FbVarScreeninfo, FbFixScreeninfo) {
        let var = FbVarScreeninfo {
            xres: w,
            yres: h,
            xres_virtual: w,
            yres_virtual: vh,
            bits_per_pixel: 32,
            red: bf(0, 8),
            green: bf(8, 8),
            blue: bf(16, 8),
            transp: bf(24, 8),
            ..Default::default()
        };
        let fix = FbFixScreeninfo {
            smem_len: w * vh * 4,
            type_: sys::FB_TYPE_PACKED_PIXELS,
            visual: sys::FB_VISUAL_TRUECOLOR,
            ypanstep: 1,
            line_length: w * 4,
            ..Default::default()
        };
        (var, fix)
    }

    #[test]
    fn vfb_layout_is_rgba_in_byte_order() {
        let (var, fix) = vfb32(640, 480, 480);
        let l = layout_from_screeninfo(&var, &fix).unwrap();
        assert_eq!(l, FrameLayout::rgba8888(640, 480));
    }

    #[test]
    fn xrgb_with_padded_stride() {
        let (mut var, mut fix) = vfb32(1366, 768, 768);
        var.red = bf(16, 8);
        var.green = bf(8, 8);
        var.blue = bf(0, 8);
        var.transp = bf(0, 0);
        fix.line_length = 5504; // 1376 px: rows padded to 64 bytes
        fix.smem_len = 5504 * 768;
        let l = layout_from_screeninfo(&var, &fix).unwrap();
        let mut want = FrameLayout::xrgb8888(1366, 768);
        want.stride = 5504;
        assert_eq!(l, want);
        assert_eq!(l.frame_bytes(), 5504 * 768);
    }

    #[test]
    fn rgb565_is_described() {
        let (mut var, mut fix) = vfb32(320, 240, 240);
        var.bits_per_pixel = 16;
        var.red = bf(11, 5);
        var.green = bf(5, 6);
        var.blue = bf(0, 5);
        var.transp = bf(0, 0);
        fix.line_length = 640;
        let l = layout_from_screeninfo(&var, &fix).unwrap();
        assert_eq!((l.bits_per_pixel, l.stride), (16, 640));
        assert_eq!((l.red.offset, l.red.length), (11, 5));
        assert_eq!((l.green.offset, l.green.length), (5, 6));
    }

    #[test]
    fn unsupported_modes_say_why() {
        let (mut var, mut fix) = vfb32(640, 480, 480);
        var.bits_per_pixel = 8;
        fix.visual = sys::FB_VISUAL_PSEUDOCOLOR;
        let e = layout_from_screeninfo(&var, &fix).unwrap_err();
        assert!(e.contains("palette"), "{e}");

        let (mut var, fix) = vfb32(640, 480, 480);
        var.green = bf(4, 8); // overlaps red
        assert!(
            layout_from_screeninfo(&var, &fix)
                .unwrap_err()
                .contains("overlaps")
        );

        let (mut var, fix) = vfb32(640, 480, 480);
        var.grayscale = 0x3231_564e; // NV12 FOURCC
        assert!(
            layout_from_screeninfo(&var, &fix)
                .unwrap_err()
                .contains("FOURCC")
        );

        let (var, mut fix) = vfb32(640, 480, 480);
        fix.line_length = 100;
        assert!(
            layout_from_screeninfo(&var, &fix)
                .unwrap_err()
                .contains("line_length")
        );

        let (mut var, fix) = vfb32(640, 480, 480);
        var.blue = bf(28, 8);
        assert!(
            layout_from_screeninfo(&var, &fix)
                .unwrap_err()
                .contains("does not fit")
        );
    }

    #[test]
    fn double_buffer_pan_offsets() {
        let (var, fix) = vfb32(640, 480, 960);
        let l = layout_from_screeninfo(&var, &fix).unwrap();
        let (p, why) = BufferPlan::new(&l, &var, &fix, 2).unwrap();
        assert_eq!(why, None);
        assert_eq!(p.count, 2);
        assert_eq!(p.yoffsets, [0, 480]);
        assert_eq!(p.byte_offsets, [0, 480 * 640 * 4]);
        assert_eq!(p.map_len, 2 * 640 * 480 * 4);
    }

    #[test]
    fn single_buffer_fallbacks() {
        let (var, fix) = vfb32(640, 480, 480);
        let l = layout_from_screeninfo(&var, &fix).unwrap();
        let (p, why) = BufferPlan::new(&l, &var, &fix, 2).unwrap();
        assert_eq!(p.count, 1);
        assert!(why.unwrap().contains("virtual height"));

        let (var, mut fix) = vfb32(640, 480, 960);
        fix.ypanstep = 0;
        let (p, why) = BufferPlan::new(&l, &var, &fix, 2).unwrap();
        assert_eq!(p.count, 1);
        assert!(why.unwrap().contains("ypanstep"));

        let (var, mut fix) = vfb32(640, 480, 960);
        fix.smem_len = 640 * 4 * 700;
        let (p, _) = BufferPlan::new(&l, &var, &fix, 2).unwrap();
        assert_eq!(p.count, 1);

        let (var, fix) = vfb32(640, 480, 960);
        let (p, why) = BufferPlan::new(&l, &var, &fix, 1).unwrap();
        assert_eq!((p.count, why), (1, None));

        let (var, mut fix) = vfb32(640, 480, 480);
        fix.smem_len = 1000;
        assert!(BufferPlan::new(&l, &var, &fix, 1).is_err());
    }

    #[test]
    fn open_refuses_missing_and_non_framebuffer_paths() {
        let opts = FbOptions::default();
        match FbDisplay::open(Path::new("/nonexistent/fb9"), &opts) {
            Err(DeviceError::Io { call: "open", .. }) => {}
            other => panic!("{:?}", other.err()),
        }
        match FbDisplay::open(Path::new("/dev/null"), &opts) {
            Err(DeviceError::Unsupported { reason, .. }) => {
                assert!(reason.contains("not a framebuffer"), "{reason}")
            }
            other => panic!("{:?}", other.err()),
        }
    }

    #[test]
    fn options_parse_and_validate() {
        let o: FbOptions = toml::from_str("buffers = 1\nvsync = false").unwrap();
        assert_eq!(o.buffers, 1);
        assert!(!o.vsync && o.enlarge_virtual);
        assert!(o.validate().is_ok());
        let o: FbOptions = toml::from_str("buffers = 3").unwrap();
        assert!(o.validate().unwrap_err().msg.contains("buffers"));
        assert!(toml::from_str::<FbOptions>("bufers = 1").is_err());
    }

    /// Runs against a real framebuffer: `FITMIRROR_TEST_FB=/dev/fb0 cargo
    /// test --lib fbdev -- --ignored` (e.g. after `modprobe vfb vfb_enable=1`).
    #[test]
    #[ignore = "needs a framebuffer device named by FITMIRROR_TEST_FB"]
    fn real_framebuffer_round_trip() {
        let path = std::env::var("FITMIRROR_TEST_FB").expect("FITMIRROR_TEST_FB");
        let mut d = FbDisplay::open(Path::new(&path), &FbOptions::default()).unwrap();
        let l = d.layout();
        for _ in 0..3 {
            d.back_buffer().fill(0x80);
            d.present().unwrap();
        }
        assert_eq!(d.back_buffer().len(), l.frame_bytes());
        d.clear().unwrap();
    }
}
