//! The framebuffer as the tests see it: its layout from the kernel, and the
//! visible page read back (or written) with plain `pread`/`pwrite` on the
//! device, never through the daemon's own fbdev code.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::FileExt as _;
use std::path::{Path, PathBuf};

use crate::compare::{Channel, FbLayout, RgbFrame, decode, encode};
use crate::report::{CheckError, fail};
use crate::sys;

pub struct Fb {
    file: File,
    path: PathBuf,
}

impl Fb {
    pub fn open(path: &Path) -> Result<Fb, CheckError> {
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(path)
            .map_err(CheckError::io("open", path))?;
        Ok(Fb {
            file,
            path: path.to_owned(),
        })
    }

    /// The current layout and the byte offset of the visible page (it moves
    /// when a double-buffering client pans).
    pub fn layout(&self) -> Result<(FbLayout, u64, String), CheckError> {
        let (var, fix) = sys::fb_screeninfo(&self.file)
            .map_err(CheckError::io("FBIOGET_*SCREENINFO", &self.path))?;
        let ch = |b: sys::FbBitfield| Channel {
            offset: b.offset,
            length: b.length,
        };
        let layout = FbLayout {
            width: var.xres,
            height: var.yres,
            bits_per_pixel: var.bits_per_pixel,
            line_length: fix.line_length,
            red: ch(var.red),
            green: ch(var.green),
            blue: ch(var.blue),
        };
        if !layout.is_supported() {
            return fail(format!(
                "{}: unsupported layout {layout:?}",
                self.path.display()
            ));
        }
        let bpp = u64::from(var.bits_per_pixel.div_ceil(8));
        let offset =
            u64::from(var.yoffset) * u64::from(fix.line_length) + u64::from(var.xoffset) * bpp;
        let id_len = fix.id.iter().position(|&b| b == 0).unwrap_or(fix.id.len());
        let id = String::from_utf8_lossy(&fix.id[..id_len]).into_owned();
        Ok((layout, offset, id))
    }

    /// Reads the visible page back as RGB.
    pub fn read(&self) -> Result<RgbFrame, CheckError> {
        let (layout, offset, _) = self.layout()?;
        let mut page = vec![0u8; layout.page_bytes()];
        self.file
            .read_exact_at(&mut page, offset)
            .map_err(CheckError::io("pread", &self.path))?;
        Ok(decode(&page, &layout))
    }

    /// For failure reports: the panned offset, and per page of the virtual
    /// screen how many of its bytes are non-zero.
    pub fn page_report(&self) -> String {
        let Ok((layout, offset, _)) = self.layout() else {
            return "no layout".into();
        };
        let Ok((var, _)) = sys::fb_screeninfo(&self.file) else {
            return "no screeninfo".into();
        };
        let page = layout.page_bytes();
        let mut parts = vec![format!(
            "yoffset {} (byte {offset}), yres_virtual {}",
            var.yoffset, var.yres_virtual
        )];
        for k in 0..(var.yres_virtual / var.yres.max(1)) as u64 {
            let mut buf = vec![0u8; page];
            let got = self.file.read_at(&mut buf, k * page as u64).unwrap_or(0);
            let nz = buf[..got].iter().filter(|&&b| b != 0).count();
            parts.push(format!("page {k}: {nz} of {got} bytes non-zero"));
        }
        parts.join("; ")
    }

    /// Writes an RGB frame of the screen's size into the visible page.
    pub fn write(&self, frame: &RgbFrame) -> Result<(), CheckError> {
        let (layout, offset, _) = self.layout()?;
        if (frame.width, frame.height) != (layout.width, layout.height) {
            return fail(format!(
                "frame {}x{} does not fit the {}x{} screen",
                frame.width, frame.height, layout.width, layout.height
            ));
        }
        self.file
            .write_all_at(&encode(frame, &layout), offset)
            .map_err(CheckError::io("pwrite", &self.path))
    }
}

/// The first framebuffer whose name (`/sys/class/graphics/fbN/name`) starts with `prefix`.
pub fn find_by_name(prefix: &str) -> Option<PathBuf> {
    crate::util::find_class_device("/sys/class/graphics", "fb", prefix)
}
