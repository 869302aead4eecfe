//! Sensor and device boundaries. The pipeline owns small traits for each
//! seam (colour source, skeleton source, display, selector); every backend
//! here implements one of them, and each has a replay or fake counterpart so
//! the pipeline runs without hardware.
//!
//! Contract for all backends: `new`/`open` may allocate; the per-frame calls
//! (`next_frame`, `poll`, `back_buffer`, `present`) must not. A device that
//! vanishes returns [`DeviceError::Gone`], after which the caller reopens it
//! with back-off; no backend panics on device errors.

use std::time::Duration;

pub mod activation;
pub mod capture;
pub mod doctor;
pub mod kinect;
pub mod kinect_usb;
pub mod record;
pub mod reopen;
pub mod replay;
pub mod udp;
/// V4L2 capture: the real backend with the cargo feature `v4l2`, else a
/// stand-in whose constructors return [`DeviceError::NotBuilt`].
#[cfg(feature = "v4l2")]
#[path = "v4l2/enabled.rs"]
pub mod v4l2;
#[cfg(not(feature = "v4l2"))]
#[path = "v4l2/disabled.rs"]
pub mod v4l2;

use crate::imaging::RgbaImage;
use crate::imaging::pixfmt::FrameLayout;
use crate::skeleton::Skeleton;

/// Most skeletons one frame can carry (the Kinect SDK tracks up to 6 bodies).
pub const MAX_BODIES: usize = 6;

/// Errors common to device backends.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The device disappeared (unplugged, driver unloaded): reopen later.
    /// `reason` is the call that failed (the OS error is the source) or,
    /// without a source, what was seen.
    #[error("{device}: device gone: {reason}")]
    Gone {
        device: String,
        reason: String,
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    },
    /// The device exists but cannot be used as configured.
    #[error("{device}: {reason}")]
    Unsupported { device: String, reason: String },
    /// The device cannot be used as configured, for the reason `source`
    /// gives (a parameter refused, the service manager's socket unusable).
    #[error("{device}")]
    Refused {
        device: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An OS call failed.
    #[error("{device}: {call} failed")]
    Io {
        device: String,
        call: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// The backend was not compiled into this build.
    #[error("{device}: {reason}")]
    NotBuilt {
        device: String,
        reason: &'static str,
    },
    /// The device (or recording) delivered data that could not be used.
    #[error("{device}: {what}")]
    Data {
        device: String,
        what: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// Metadata of one captured colour frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColourMeta {
    /// Capture time, milliseconds on the monotonic clock of the source.
    pub t_ms: f64,
    /// Sequence number from the source (gaps mean dropped frames).
    pub seq: u64,
}

/// A camera delivering RGBA8 frames (alpha 255) at a fixed size.
pub trait ColourSource: Send {
    /// Frame size this source delivers.
    fn size(&self) -> (u32, u32);
    /// Waits at most `timeout` for the next frame and writes it into `out`
    /// (already sized by the caller to [`ColourSource::size`]).
    /// `Ok(None)` on timeout.
    fn next_frame(
        &mut self,
        out: &mut RgbaImage,
        timeout: Duration,
    ) -> Result<Option<ColourMeta>, DeviceError>;
    /// A one-line description for logs (`/dev/video0 YUYV 640x480@30`).
    fn describe(&self) -> String;
}

/// One tracked body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Body {
    /// Tracking id, stable while the sensor keeps the person.
    pub id: u32,
    pub skeleton: Skeleton,
}

/// The bodies of one sensor frame, allocation-free.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SkeletonFrame {
    pub t_ms: f64,
    pub seq: u64,
    pub count: usize,
    pub bodies: [Body; MAX_BODIES],
}

impl SkeletonFrame {
    /// The bodies present.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies[..self.count.min(MAX_BODIES)]
    }

    /// Appends a body; returns false when full.
    pub fn push(&mut self, b: Body) -> bool {
        if self.count >= MAX_BODIES {
            return false;
        }
        self.bodies[self.count] = b;
        self.count += 1;
        true
    }
}

/// A source of skeleton frames (replay, UDP feed, depth tracker).
pub trait SkeletonSource: Send {
    /// Waits at most `timeout` for the next skeleton frame. `Ok(false)` on timeout.
    fn poll(&mut self, out: &mut SkeletonFrame, timeout: Duration) -> Result<bool, DeviceError>;
    /// A one-line description for logs.
    fn describe(&self) -> String;
    /// The source's own tracker after the last frame polled, as a JSON
    /// object (state, joints; `replay --trace` writes it); `None`: the
    /// source has no tracker.
    fn tracker_trace(&self) -> Option<serde_json::Value> {
        None
    }
}

/// A screen (or a file standing in for one) that shows composed frames.
pub trait Display: Send {
    /// The layout of the buffer [`Display::back_buffer`] returns.
    fn layout(&self) -> FrameLayout;
    /// The buffer to draw the next frame into, in [`Display::layout`].
    fn back_buffer(&mut self) -> &mut [u8];
    /// Shows the back buffer (flip, pan, write, ...).
    fn present(&mut self) -> Result<(), DeviceError>;
    /// A one-line description for logs.
    fn describe(&self) -> String;
}

/// What a selector input asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SelectorAction {
    Next,
    Previous,
    /// Select the garment at this 0-based position.
    Select(u32),
    Snapshot,
}

pub mod display_file;
pub mod evdev_keys;
pub mod fbdev;
pub mod gpio;
pub mod selector;
