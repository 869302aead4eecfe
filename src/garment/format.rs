//! The `.garment` file layout: constants, the header, the section table and
//! the per-frame record, encoded and decoded as little-endian bytes.
//!
//! This module owns the byte layout only (docs/garment-format.md is the
//! prose specification and the two must agree). It never touches files and
//! never panics on bad bytes: decoders take fixed-size slices the caller
//! has bounds-checked and return plain values that the reader validates.

use xxhash_rust::xxh3::xxh3_64;

use crate::skeleton::JOINT_COUNT;
use crate::transfer::POSE_DIM;

/// File magic, bytes 0..8.
pub const MAGIC: [u8; 8] = *b"FMGARMNT";
/// The format version this code writes and the newest it reads.
pub const VERSION: u32 = 1;
/// Section alignment in bytes (and the writer's per-frame pixel alignment).
pub const ALIGN: u64 = 4096;
/// Size of the header at offset 0.
pub const HEADER_LEN: usize = 512;
/// Offset of the header checksum (it covers bytes `0..HEADER_CHECKSUM_AT`).
pub const HEADER_CHECKSUM_AT: usize = 504;
/// Reserved header bytes (zero in version 1).
pub const HEADER_RESERVED: std::ops::Range<usize> = 432..HEADER_CHECKSUM_AT;
/// Size of one section-table entry.
pub const SECTION_ENTRY_LEN: usize = 32;
/// Most sections a file may list (the table must fit in the first page).
pub const MAX_SECTIONS: usize = 64;
/// Size of one frame record.
pub const FRAME_RECORD_LEN: usize = 512;
/// Bytes reserved for the short name (NUL-padded UTF-8).
pub const NAME_LEN: usize = 64;
/// Bytes reserved for the display name (NUL-padded UTF-8).
pub const DISPLAY_NAME_LEN: usize = 256;
/// `feature_kind` 1: [`crate::transfer::pose_vector`] (mm, relative to HipCenter).
pub const FEATURE_POSE_MM: u32 = 1;
/// `pixel_format` 1: premultiplied RGBA8, rows packed.
pub const PIXEL_RGBA8_PREMUL: u32 = 1;

/// Section kinds (the `kind` field of a section-table entry).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum SectionKind {
    Frames = 1,
    Pose = 2,
    Clip = 3,
    IndexInClip = 4,
    Pixels = 5,
    Pca = 6,
}

impl SectionKind {
    /// Every kind this version knows.
    pub const ALL: [SectionKind; 6] = [
        SectionKind::Frames,
        SectionKind::Pose,
        SectionKind::Clip,
        SectionKind::IndexInClip,
        SectionKind::Pixels,
        SectionKind::Pca,
    ];

    /// From the table's numeric value (unknown kinds are `None`).
    pub fn from_u32(v: u32) -> Option<SectionKind> {
        SectionKind::ALL.iter().copied().find(|k| *k as u32 == v)
    }

    /// The name used in error messages and the spec.
    pub const fn name(self) -> &'static str {
        match self {
            SectionKind::Frames => "frames",
            SectionKind::Pose => "pose",
            SectionKind::Clip => "clip",
            SectionKind::IndexInClip => "index_in_clip",
            SectionKind::Pixels => "pixels",
            SectionKind::Pca => "pca",
        }
    }

    /// True when the section's table checksum covers its bytes (the pixel
    /// section is covered frame by frame instead, so that opening reads none).
    pub const fn has_section_checksum(self) -> bool {
        !matches!(self, SectionKind::Pixels)
    }
}

/// How the garment was separated from the backdrop (informative).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Matte {
    /// Per-frame mask images (rotoscoped captures).
    Masks = 0,
    /// Blue-screen keying.
    Blue = 1,
    /// Green-screen keying.
    Green = 2,
}

impl Matte {
    pub fn from_u32(v: u32) -> Option<Matte> {
        match v {
            0 => Some(Matte::Masks),
            1 => Some(Matte::Blue),
            2 => Some(Matte::Green),
            _ => None,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Matte::Masks => "masks",
            Matte::Blue => "blue",
            Matte::Green => "green",
        }
    }
}

/// The decoded fixed header (bytes `0..HEADER_LEN`).
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub magic: [u8; 8],
    pub version: u32,
    pub header_len: u32,
    pub file_len: u64,
    pub created_unix_s: i64,
    pub frame_count: u32,
    pub clip_count: u32,
    pub image_width: u32,
    pub image_height: u32,
    /// fx, fy, cx, cy of the capture camera.
    pub intrinsics: [f32; 4],
    pub joint_count: u32,
    pub pose_dim: u32,
    pub feature_kind: u32,
    pub pixel_format: u32,
    pub section_count: u32,
    pub section_table_offset: u32,
    pub matte: u32,
    pub flags: u32,
    pub section_table_checksum: u64,
    pub name: [u8; NAME_LEN],
    pub display_name: [u8; DISPLAY_NAME_LEN],
    pub garment_id: u64,
    pub header_checksum: u64,
}

#[inline]
fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}
#[inline]
fn i32_at(b: &[u8], o: usize) -> i32 {
    u32_at(b, o) as i32
}
#[inline]
fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_bits(u32_at(b, o))
}
#[inline]
fn u64_at(b: &[u8], o: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[o..o + 8]);
    u64::from_le_bytes(a)
}
#[inline]
fn put(b: &mut [u8], o: usize, v: &[u8]) {
    b[o..o + v.len()].copy_from_slice(v);
}

impl Header {
    /// Decodes the header from the first [`HEADER_LEN`] bytes.
    pub fn decode(b: &[u8; HEADER_LEN]) -> Header {
        let mut magic = [0u8; 8];
        magic.copy_from_slice(&b[0..8]);
        let mut name = [0u8; NAME_LEN];
        name.copy_from_slice(&b[104..104 + NAME_LEN]);
        let mut display_name = [0u8; DISPLAY_NAME_LEN];
        display_name.copy_from_slice(&b[168..168 + DISPLAY_NAME_LEN]);
        Header {
            magic,
            version: u32_at(b, 8),
            header_len: u32_at(b, 12),
            file_len: u64_at(b, 16),
            created_unix_s: u64_at(b, 24) as i64,
            frame_count: u32_at(b, 32),
            clip_count: u32_at(b, 36),
            image_width: u32_at(b, 40),
            image_height: u32_at(b, 44),
            intrinsics: [f32_at(b, 48), f32_at(b, 52), f32_at(b, 56), f32_at(b, 60)],
            joint_count: u32_at(b, 64),
            pose_dim: u32_at(b, 68),
            feature_kind: u32_at(b, 72),
            pixel_format: u32_at(b, 76),
            section_count: u32_at(b, 80),
            section_table_offset: u32_at(b, 84),
            matte: u32_at(b, 88),
            flags: u32_at(b, 92),
            section_table_checksum: u64_at(b, 96),
            name,
            display_name,
            garment_id: u64_at(b, 424),
            header_checksum: u64_at(b, HEADER_CHECKSUM_AT),
        }
    }

    /// Encodes the header; the header checksum is computed here (the field's
    /// value in `self` is ignored).
    pub fn encode(&self) -> [u8; HEADER_LEN] {
        let mut b = [0u8; HEADER_LEN];
        put(&mut b, 0, &self.magic);
        put(&mut b, 8, &self.version.to_le_bytes());
        put(&mut b, 12, &self.header_len.to_le_bytes());
        put(&mut b, 16, &self.file_len.to_le_bytes());
        put(&mut b, 24, &self.created_unix_s.to_le_bytes());
        put(&mut b, 32, &self.frame_count.to_le_bytes());
        put(&mut b, 36, &self.clip_count.to_le_bytes());
        put(&mut b, 40, &self.image_width.to_le_bytes());
        put(&mut b, 44, &self.image_height.to_le_bytes());
        for (k, v) in self.intrinsics.iter().enumerate() {
            put(&mut b, 48 + 4 * k, &v.to_le_bytes());
        }
        put(&mut b, 64, &self.joint_count.to_le_bytes());
        put(&mut b, 68, &self.pose_dim.to_le_bytes());
        put(&mut b, 72, &self.feature_kind.to_le_bytes());
        put(&mut b, 76, &self.pixel_format.to_le_bytes());
        put(&mut b, 80, &self.section_count.to_le_bytes());
        put(&mut b, 84, &self.section_table_offset.to_le_bytes());
        put(&mut b, 88, &self.matte.to_le_bytes());
        put(&mut b, 92, &self.flags.to_le_bytes());
        put(&mut b, 96, &self.section_table_checksum.to_le_bytes());
        put(&mut b, 104, &self.name);
        put(&mut b, 168, &self.display_name);
        put(&mut b, 424, &self.garment_id.to_le_bytes());
        let sum = xxh3_64(&b[..HEADER_CHECKSUM_AT]);
        put(&mut b, HEADER_CHECKSUM_AT, &sum.to_le_bytes());
        b
    }
}

/// One section-table entry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SectionEntry {
    pub kind: u32,
    pub flags: u32,
    pub offset: u64,
    pub len: u64,
    pub checksum: u64,
}

impl SectionEntry {
    pub fn decode(b: &[u8]) -> SectionEntry {
        SectionEntry {
            kind: u32_at(b, 0),
            flags: u32_at(b, 4),
            offset: u64_at(b, 8),
            len: u64_at(b, 16),
            checksum: u64_at(b, 24),
        }
    }

    pub fn encode(&self) -> [u8; SECTION_ENTRY_LEN] {
        let mut b = [0u8; SECTION_ENTRY_LEN];
        put(&mut b, 0, &self.kind.to_le_bytes());
        put(&mut b, 4, &self.flags.to_le_bytes());
        put(&mut b, 8, &self.offset.to_le_bytes());
        put(&mut b, 16, &self.len.to_le_bytes());
        put(&mut b, 24, &self.checksum.to_le_bytes());
        b
    }
}

/// One frame record, decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRecord {
    pub clip: u32,
    pub index_in_clip: u32,
    pub t_ms: f64,
    /// Crop rectangle in capture-image pixels: x, y (top-left), width, height.
    pub origin: [i32; 2],
    pub size: [u32; 2],
    /// Offset of the crop's first byte from the pixel section's start.
    pub pixel_offset: u64,
    pub pixel_len: u64,
    /// xxh3-64 of the crop's `pixel_len` bytes.
    pub pixel_checksum: u64,
    /// Position of the frame in the capture (before skipped frames were dropped).
    pub source_frame: u32,
    pub flags: u32,
    pub joints_3d: [[f32; 3]; JOINT_COUNT],
    pub joints_2d: [[f32; 2]; JOINT_COUNT],
    pub states: [u8; JOINT_COUNT],
    /// True when the reserved bytes after `states` are all zero (decoded
    /// only; `encode` always writes zeros).
    pub reserved_is_zero: bool,
}

const J3_AT: usize = 64;
const J2_AT: usize = J3_AT + JOINT_COUNT * 12;
const ST_AT: usize = J2_AT + JOINT_COUNT * 8;
const _: () = assert!(ST_AT + JOINT_COUNT <= FRAME_RECORD_LEN);
const _: () = assert!(POSE_DIM == JOINT_COUNT * 3);

impl FrameRecord {
    /// Decodes a record from exactly [`FRAME_RECORD_LEN`] bytes.
    pub fn decode(b: &[u8; FRAME_RECORD_LEN]) -> FrameRecord {
        let mut joints_3d = [[0f32; 3]; JOINT_COUNT];
        let mut joints_2d = [[0f32; 2]; JOINT_COUNT];
        let mut states = [0u8; JOINT_COUNT];
        for j in 0..JOINT_COUNT {
            for (k, v) in joints_3d[j].iter_mut().enumerate() {
                *v = f32_at(b, J3_AT + j * 12 + k * 4);
            }
            for (k, v) in joints_2d[j].iter_mut().enumerate() {
                *v = f32_at(b, J2_AT + j * 8 + k * 4);
            }
            states[j] = b[ST_AT + j];
        }
        FrameRecord {
            clip: u32_at(b, 0),
            index_in_clip: u32_at(b, 4),
            t_ms: f64::from_bits(u64_at(b, 8)),
            origin: [i32_at(b, 16), i32_at(b, 20)],
            size: [u32_at(b, 24), u32_at(b, 28)],
            pixel_offset: u64_at(b, 32),
            pixel_len: u64_at(b, 40),
            pixel_checksum: u64_at(b, 48),
            source_frame: u32_at(b, 56),
            flags: u32_at(b, 60),
            joints_3d,
            joints_2d,
            states,
            reserved_is_zero: b[ST_AT + JOINT_COUNT..].iter().all(|&v| v == 0),
        }
    }

    pub fn encode(&self) -> [u8; FRAME_RECORD_LEN] {
        let mut b = [0u8; FRAME_RECORD_LEN];
        put(&mut b, 0, &self.clip.to_le_bytes());
        put(&mut b, 4, &self.index_in_clip.to_le_bytes());
        put(&mut b, 8, &self.t_ms.to_bits().to_le_bytes());
        put(&mut b, 16, &self.origin[0].to_le_bytes());
        put(&mut b, 20, &self.origin[1].to_le_bytes());
        put(&mut b, 24, &self.size[0].to_le_bytes());
        put(&mut b, 28, &self.size[1].to_le_bytes());
        put(&mut b, 32, &self.pixel_offset.to_le_bytes());
        put(&mut b, 40, &self.pixel_len.to_le_bytes());
        put(&mut b, 48, &self.pixel_checksum.to_le_bytes());
        put(&mut b, 56, &self.source_frame.to_le_bytes());
        put(&mut b, 60, &self.flags.to_le_bytes());
        for j in 0..JOINT_COUNT {
            for k in 0..3 {
                put(
                    &mut b,
                    J3_AT + j * 12 + k * 4,
                    &self.joints_3d[j][k].to_le_bytes(),
                );
            }
            for k in 0..2 {
                put(
                    &mut b,
                    J2_AT + j * 8 + k * 4,
                    &self.joints_2d[j][k].to_le_bytes(),
                );
            }
            b[ST_AT + j] = self.states[j];
        }
        b
    }
}

/// Rounds `v` up to a multiple of [`ALIGN`] (saturating).
pub const fn align_up(v: u64) -> u64 {
    match v.checked_add(ALIGN - 1) {
        Some(x) => x / ALIGN * ALIGN,
        None => u64::MAX / ALIGN * ALIGN,
    }
}

/// A NUL-padded fixed-size string field from `s` (the caller checked the length).
pub fn pad_str<const N: usize>(s: &str) -> [u8; N] {
    let mut b = [0u8; N];
    let n = s.len().min(N);
    b[..n].copy_from_slice(&s.as_bytes()[..n]);
    b
}

/// The string in a NUL-padded field: UTF-8 up to the first NUL, and every
/// byte after it NUL. `None` when the field breaks either rule.
pub fn unpad_str(b: &[u8]) -> Option<&str> {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    if b[end..].iter().any(|&c| c != 0) {
        return None;
    }
    std::str::from_utf8(&b[..end]).ok()
}

/// True for a valid short garment name: 1..=63 bytes of `[a-z0-9._-]`,
/// starting with a letter or digit.
pub fn is_valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() < NAME_LEN
        && s.bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || b"._-".contains(&c))
        && s.as_bytes()[0].is_ascii_alphanumeric()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_record_round_trip() {
        let h = Header {
            magic: MAGIC,
            version: VERSION,
            header_len: HEADER_LEN as u32,
            file_len: 123 * ALIGN,
            created_unix_s: -5,
            frame_count: 7,
            clip_count: 2,
            image_width: 640,
            image_height: 480,
            intrinsics: [525.0, 526.0, 319.5, 239.5],
            joint_count: 20,
            pose_dim: 60,
            feature_kind: FEATURE_POSE_MM,
            pixel_format: PIXEL_RGBA8_PREMUL,
            section_count: 5,
            section_table_offset: HEADER_LEN as u32,
            matte: 1,
            flags: 0,
            section_table_checksum: 99,
            name: pad_str("red-dress"),
            display_name: pad_str("Red dress, ümlaut"),
            garment_id: 0xdead_beef,
            header_checksum: 0,
        };
        let b = h.encode();
        let back = Header::decode(&b);
        assert_eq!(back.header_checksum, xxh3_64(&b[..HEADER_CHECKSUM_AT]));
        assert_eq!(
            Header {
                header_checksum: 0,
                ..back
            },
            h
        );
        assert_eq!(unpad_str(&back.display_name), Some("Red dress, ümlaut"));

        let r = FrameRecord {
            clip: 3,
            index_in_clip: 9,
            t_ms: 1234.5,
            origin: [-1, 7],
            size: [10, 20],
            pixel_offset: 4096,
            pixel_len: 800,
            pixel_checksum: 42,
            source_frame: 11,
            flags: 0,
            joints_3d: [[0.5, -0.25, 2.0]; JOINT_COUNT],
            joints_2d: [[100.0, 200.5]; JOINT_COUNT],
            states: [2; JOINT_COUNT],
            reserved_is_zero: true,
        };
        assert_eq!(FrameRecord::decode(&r.encode()), r);
    }

    #[test]
    fn strings_and_alignment() {
        assert_eq!(unpad_str(b"ab\0\0"), Some("ab"));
        assert_eq!(unpad_str(b"ab\0c"), None);
        assert_eq!(unpad_str(&[0xff, 0]), None);
        assert!(is_valid_name("red-dress_2.v1"));
        assert!(!is_valid_name("Red"));
        assert!(!is_valid_name("-x"));
        assert!(!is_valid_name(""));
        assert_eq!(align_up(0), 0);
        assert_eq!(align_up(1), ALIGN);
        assert_eq!(align_up(ALIGN), ALIGN);
        assert_eq!(align_up(u64::MAX), u64::MAX / ALIGN * ALIGN);
    }
}
