//! Stand-in for V4L2 capture in builds without the cargo feature `v4l2`:
//! the same types and signatures as `enabled.rs`, every constructor
//! returning [`DeviceError::NotBuilt`], so callers compile unchanged and
//! say clearly why there is no camera. Holds no state and never panics.

use std::convert::Infallible;
use std::time::Duration;

use super::capture::{CaptureOptions, DepthCaptureOptions, PixelFormat, VideoDeviceInfo};
use super::{ColourMeta, ColourSource, DeviceError};
use crate::imaging::RgbaImage;

/// This build has no V4L2 capture.
pub const BUILT: bool = false;

const REASON: &str = "this build has no V4L2 capture: rebuild with `--features v4l2` \
                      (needs libclang-dev at build time)";

fn not_built(device: &std::path::Path) -> DeviceError {
    DeviceError::NotBuilt {
        device: device.display().to_string(),
        reason: REASON,
    }
}

/// A V4L2 colour camera (not in this build).
pub struct V4l2Colour {
    never: Infallible,
}

impl V4l2Colour {
    /// Always [`DeviceError::NotBuilt`].
    pub fn open(opts: &CaptureOptions) -> Result<Self, DeviceError> {
        Err(not_built(&opts.device))
    }

    /// The negotiated format.
    pub fn format(&self) -> PixelFormat {
        match self.never {}
    }
}

impl ColourSource for V4l2Colour {
    fn size(&self) -> (u32, u32) {
        match self.never {}
    }

    fn next_frame(
        &mut self,
        _out: &mut RgbaImage,
        _timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        match self.never {}
    }

    fn describe(&self) -> String {
        match self.never {}
    }
}

/// A V4L2 depth camera (not in this build).
pub struct V4l2Depth {
    never: Infallible,
}

impl V4l2Depth {
    /// Always [`DeviceError::NotBuilt`].
    pub fn open(opts: &DepthCaptureOptions) -> Result<Self, DeviceError> {
        Err(not_built(&opts.device))
    }

    /// Frame size in pixels.
    pub fn size(&self) -> (u32, u32) {
        match self.never {}
    }

    /// The negotiated format.
    pub fn format(&self) -> PixelFormat {
        match self.never {}
    }

    /// Waits for a depth frame.
    pub fn next_frame(
        &mut self,
        _out: &mut [u16],
        _timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError> {
        match self.never {}
    }

    /// A one-line description for logs.
    pub fn describe(&self) -> String {
        match self.never {}
    }
}

/// Always [`DeviceError::NotBuilt`]: listing needs the V4L2 ioctls.
pub fn list_devices() -> Result<Vec<VideoDeviceInfo>, DeviceError> {
    Err(not_built(std::path::Path::new("/dev/video*")))
}
