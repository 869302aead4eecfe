//! The view of one garment frame that rendering consumes, borrowed from the
//! database (zero-copy from the mapping) or from memory.

use super::RgbaView;
use super::warp::CropOccupancy;
use crate::skeleton::{JOINT_COUNT, Skeleton};

/// One database frame: the garment's premultiplied crop, where the crop sits
/// in the capture image, and the clothing model's skeleton in 3D and 2D.
#[derive(Clone, Copy, Debug)]
pub struct GarmentFrame<'a> {
    /// Premultiplied RGBA8 crop of the garment's bounding box.
    pub pixels: RgbaView<'a>,
    /// Top-left corner of the crop in capture-image pixels.
    pub origin: [i32; 2],
    /// The clothing model's joints projected into the capture image, pixels.
    pub joints_2d: [[f32; 2]; JOINT_COUNT],
    /// The clothing model's 3D skeleton (metres, capture sensor space).
    pub skeleton: Skeleton,
    /// Clip id and index within the clip.
    pub clip: u32,
    pub index_in_clip: u32,
    /// Which 8x8 blocks of `pixels` hold a non-zero byte, computed once by
    /// the frame's owner (the database at the frame's first use), so that
    /// rendering does not scan the crop every frame; `None` makes the
    /// renderer scan it.
    pub occupancy: Option<CropOccupancy<'a>>,
}
