//! vivid, the kernel's virtual V4L2 capture device, as the tests use it:
//! find it by name, switch its on-screen text off (the pattern is then the
//! same in every frame), capture RGB24 frames, unbind and rebind it.

use std::path::{Path, PathBuf};
use std::time::Duration;

use v4l::buffer::Type;
use v4l::io::traits::CaptureStream as _;
use v4l::prelude::*;
use v4l::video::Capture as _;

use crate::compare::RgbFrame;
use crate::report::{CheckError, fail};
use crate::util;

/// vivid's platform device and driver (`drivers/media/test-drivers/vivid/vivid-core.c`).
pub const VIVID_PLATFORM_DEVICE: &str = "vivid.0";
const VIVID_DRIVER: &str = "/sys/bus/platform/drivers/vivid";
/// vivid's control "OSD Text Mode" (menu: All, Counters Only, None).
const OSD_CONTROL: &str = "OSD Text Mode";

/// The vivid capture node, found by its name `vivid-000-vid-cap`.
pub fn find_vivid() -> Option<PathBuf> {
    util::find_class_device("/sys/class/video4linux", "video", "vivid")
}

/// Waits for the vivid node to (re)appear.
pub fn wait_vivid(timeout: Duration) -> Result<PathBuf, CheckError> {
    util::wait_until("a vivid capture node", timeout, || {
        find_vivid().filter(|p| p.exists())
    })
}

fn v4l(call: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> CheckError {
    let path = path.to_owned();
    move |source| CheckError::V4l2 { call, path, source }
}

/// Sets "OSD Text Mode" to "None": no clock, counters or text in the frames.
pub fn osd_off(path: &Path) -> Result<(), CheckError> {
    let dev = Device::with_path(path).map_err(v4l("open", path))?;
    let controls = dev.query_controls().map_err(v4l("query controls", path))?;
    let Some(c) = controls.iter().find(|c| c.name == OSD_CONTROL) else {
        return fail(format!("{}: no control {OSD_CONTROL:?}", path.display()));
    };
    let none = c
        .items
        .as_ref()
        .and_then(|items| {
            items
                .iter()
                .find(|(_, item)| item.to_string() == "None")
                .map(|(i, _)| i64::from(*i))
        })
        .unwrap_or(c.maximum);
    dev.set_control(v4l::Control {
        id: c.id,
        value: v4l::control::Value::Integer(none),
    })
    .map_err(v4l("set OSD Text Mode", path))
}

/// Captures `count` consecutive RGB24 frames of `width` x `height`.
pub fn capture_rgb(
    path: &Path,
    width: u32,
    height: u32,
    count: usize,
) -> Result<Vec<RgbFrame>, CheckError> {
    let dev = Device::with_path(path).map_err(v4l("open", path))?;
    let mut fmt = dev.format().map_err(v4l("G_FMT", path))?;
    fmt.width = width;
    fmt.height = height;
    fmt.fourcc = v4l::FourCC::new(b"RGB3");
    let fmt = dev.set_format(&fmt).map_err(v4l("S_FMT", path))?;
    if (fmt.width, fmt.height, &fmt.fourcc.repr) != (width, height, b"RGB3") {
        return fail(format!(
            "{}: asked for {width}x{height} RGB3, got {}x{} {}",
            path.display(),
            fmt.width,
            fmt.height,
            fmt.fourcc
        ));
    }
    let mut stream =
        MmapStream::with_buffers(&dev, Type::VideoCapture, 2).map_err(v4l("REQBUFS", path))?;
    stream.set_timeout(Duration::from_secs(3));
    let mut frames = Vec::with_capacity(count);
    for _ in 0..count {
        let (buf, meta) = stream.next().map_err(v4l("DQBUF", path))?;
        let stride = fmt.stride as usize;
        let row = width as usize * 3;
        if (meta.bytesused as usize) < stride * (height as usize - 1) + row
            || buf.len() < meta.bytesused as usize
        {
            return fail(format!(
                "{}: short frame of {} bytes",
                path.display(),
                meta.bytesused
            ));
        }
        let mut rgb = Vec::with_capacity(row * height as usize);
        for y in 0..height as usize {
            rgb.extend_from_slice(&buf[y * stride..y * stride + row]);
        }
        frames.push(RgbFrame { width, height, rgb });
    }
    Ok(frames)
}

/// Removes the vivid device from its driver (its nodes vanish while open).
pub fn unbind() -> Result<(), CheckError> {
    util::write_attr(format!("{VIVID_DRIVER}/unbind"), VIVID_PLATFORM_DEVICE)
}

/// Binds the vivid device to its driver again (new nodes, default controls).
pub fn bind() -> Result<(), CheckError> {
    util::write_attr(format!("{VIVID_DRIVER}/bind"), VIVID_PLATFORM_DEVICE)
}
