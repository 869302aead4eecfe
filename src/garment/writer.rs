//! Writing `.garment` files into a temporary file beside the destination,
//! then fsync and rename into place.
//!
//! Layout choice: the metadata sections (frame records, features, clips,
//! indices, PCA) sit at the front, right after the header page, and the
//! pixels at the tail. A file truncated behind the reader's back then loses
//! pixel pages first, and those are guarded by a length check before use
//! (see [`super::reader`]). To stream pixels without holding them, the
//! writer reserves room for `capacity` frames' metadata at
//! [`GarmentWriter::create`]; frames not pushed leave zero-filled gaps,
//! which the format allows.
//!
//! Invariants: a file at the destination path is either the previous
//! complete file or the new complete file, never a partial one; a writer
//! dropped without [`GarmentWriter::finish`] removes its temporary file.
//! Memory: the writer keeps the 512-byte frame records and the pose
//! features (240 bytes a frame) in memory, never the pixels.

use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use xxhash_rust::xxh3::{Xxh3, xxh3_64};

use super::DbError;
use super::format::{
    ALIGN, DISPLAY_NAME_LEN, FEATURE_POSE_MM, FRAME_RECORD_LEN, FrameRecord, HEADER_LEN, Header,
    MAGIC, Matte, PIXEL_RGBA8_PREMUL, SECTION_ENTRY_LEN, SectionEntry, SectionKind, VERSION,
    align_up, is_valid_name, pad_str,
};
use crate::imaging::RgbaView;
use crate::skeleton::{Intrinsics, JOINT_COUNT, Skeleton};
use crate::transfer::pca::Pca;
use crate::transfer::{POSE_DIM, pose_vector};

/// What describes the whole garment.
#[derive(Clone, Debug, PartialEq)]
pub struct GarmentMeta {
    /// Short name: 1..=63 bytes of `[a-z0-9._-]`.
    pub name: String,
    /// Human-readable name shown on the kiosk (UTF-8, up to 255 bytes).
    pub display_name: String,
    /// The capture camera (image size and pinhole parameters).
    pub intrinsics: Intrinsics,
    /// How the garment was matted.
    pub matte: Matte,
    /// Creation time, seconds since the Unix epoch.
    pub created_unix_s: i64,
}

/// Writer options.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// Dimensions of the PCA payload fitted over the pose features; 0 = none.
    pub pca_dims: u32,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions { pca_dims: 16 }
    }
}

/// Everything about one frame except its pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    pub clip: u32,
    pub index_in_clip: u32,
    /// The clothing model's skeleton (metres); joints must be finite.
    pub skeleton: Skeleton,
    /// The joints projected into the capture image (pixels, finite).
    pub joints_2d: [[f32; 2]; JOINT_COUNT],
    /// Top-left of the crop in the capture image.
    pub origin: [i32; 2],
    /// Position of the frame in the capture.
    pub source_frame: u32,
}

/// What [`GarmentWriter::finish`] wrote.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteSummary {
    pub frames: u32,
    pub clips: u32,
    pub bytes: u64,
    pub pixel_bytes: u64,
    pub garment_id: u64,
}

/// A `.garment` file being written. See the module doc.
pub struct GarmentWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<BufWriter<File>>,
    /// Next write position, relative to the file start.
    pos: u64,
    meta: GarmentMeta,
    opts: WriteOptions,
    records: Vec<FrameRecord>,
    pose: Vec<f32>,
    last_clip: Option<(u32, u32)>,
    clips: u32,
    done: bool,
    capacity: u32,
    /// Reserved offsets of frames, pose, clip, index, PCA, and the pixel start.
    layout: [u64; 6],
}

/// Section offsets for `capacity` frames and a PCA of `pca_dims`:
/// frames, pose, clip, index, PCA, pixels (each page-aligned).
fn reserve(capacity: u64, pca_dims: u64) -> [u64; 6] {
    let frames = ALIGN;
    let pose = frames + align_up(capacity * FRAME_RECORD_LEN as u64);
    let clip = pose + align_up(capacity * POSE_DIM as u64 * 4);
    let index = clip + align_up(capacity * 4);
    let pca = index + align_up(capacity * 4);
    let pca_len = if pca_dims > 0 {
        4 * (2 + POSE_DIM as u64 + pca_dims * (1 + POSE_DIM as u64))
    } else {
        0
    };
    let pixels = pca + align_up(pca_len);
    [frames, pose, clip, index, pca, pixels]
}

static TMP_SEQ: AtomicU32 = AtomicU32::new(0);

impl GarmentWriter {
    /// Starts writing `path` (through a temporary file in the same folder),
    /// with room for at most `capacity` frames.
    pub fn create(
        path: &Path,
        meta: GarmentMeta,
        opts: WriteOptions,
        capacity: u32,
    ) -> Result<Self, DbError> {
        let bad = |what: String| DbError::InvalidInput {
            path: path.to_path_buf(),
            what,
        };
        if !is_valid_name(&meta.name) {
            return Err(bad(format!(
                "garment name `{}` must be 1-63 bytes of a-z, 0-9, `.`, `_`, `-`, starting with a letter or digit",
                meta.name
            )));
        }
        if meta.display_name.len() >= DISPLAY_NAME_LEN || meta.display_name.contains('\0') {
            return Err(bad(format!(
                "display name must be under {DISPLAY_NAME_LEN} bytes without NUL"
            )));
        }
        let k = &meta.intrinsics;
        if k.width == 0
            || k.height == 0
            || k.width > 16384
            || k.height > 16384
            || ![k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite())
            || k.fx <= 0.0
            || k.fy <= 0.0
        {
            return Err(bad(format!("invalid capture intrinsics {k:?}")));
        }
        if opts.pca_dims as usize > POSE_DIM {
            return Err(bad(format!(
                "pca_dims {} is above the pose dimension {POSE_DIM}",
                opts.pca_dims
            )));
        }
        if capacity == 0 || capacity > u32::MAX / 2 {
            return Err(bad(format!("frame capacity {capacity} is out of range")));
        }
        let dir = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let fname = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = dir.join(format!(
            ".{fname}.tmp{}-{}",
            std::process::id(),
            TMP_SEQ.fetch_add(1, Ordering::Relaxed)
        ));
        let file = File::create(&tmp).map_err(|source| DbError::Io {
            path: tmp.clone(),
            op: "create temporary file",
            source,
        })?;
        let mut w = GarmentWriter {
            path: path.to_path_buf(),
            tmp,
            out: Some(BufWriter::with_capacity(1 << 20, file)),
            pos: 0,
            meta,
            opts,
            records: Vec::new(),
            pose: Vec::new(),
            last_clip: None,
            clips: 0,
            done: false,
            capacity,
            layout: reserve(capacity as u64, opts.pca_dims as u64),
        };
        // Header page and reserved metadata, zero-filled; `finish` writes
        // them in place.
        w.write_zeros(w.layout[5])?;
        Ok(w)
    }

    /// Frames pushed so far.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// True before the first frame.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    fn io(&self, op: &'static str) -> impl FnOnce(std::io::Error) -> DbError + '_ {
        move |source| DbError::Io {
            path: self.tmp.clone(),
            op,
            source,
        }
    }

    fn write_bytes(&mut self, b: &[u8]) -> Result<(), DbError> {
        let out = self.out.as_mut().expect("writer used after finish");
        match out.write_all(b) {
            Ok(()) => {
                self.pos += b.len() as u64;
                Ok(())
            }
            Err(source) => Err(DbError::Io {
                path: self.tmp.clone(),
                op: "write",
                source,
            }),
        }
    }

    fn write_zeros(&mut self, mut n: u64) -> Result<(), DbError> {
        const Z: [u8; 4096] = [0; 4096];
        while n > 0 {
            let k = n.min(Z.len() as u64) as usize;
            self.write_bytes(&Z[..k])?;
            n -= k as u64;
        }
        Ok(())
    }

    fn pad_to_align(&mut self) -> Result<(), DbError> {
        let target = align_up(self.pos);
        self.write_zeros(target - self.pos)
    }

    /// Appends one frame: its metadata and its premultiplied crop. The crop
    /// must lie inside the capture image; an empty crop is allowed.
    pub fn push(&mut self, f: &FrameMeta, pixels: RgbaView<'_>) -> Result<(), DbError> {
        let (w, h) = (pixels.width, pixels.height);
        self.check_frame(f, [w, h])?;
        if h > 0
            && (pixels.stride < w as usize * 4
                || pixels.data.len() < (h as usize - 1) * pixels.stride + w as usize * 4)
        {
            return Err(DbError::InvalidInput {
                path: self.path.clone(),
                what: format!(
                    "frame {}: pixel view is smaller than its size",
                    self.records.len()
                ),
            });
        }
        self.note_clip(f);
        let pixel_offset = self.pos - self.layout[5];
        let mut hasher = Xxh3::new();
        for row in 0..h as usize {
            let s = row * pixels.stride;
            let r = &pixels.data[s..s + w as usize * 4];
            hasher.update(r);
            self.write_bytes(r)?;
        }
        let pixel_len = w as u64 * h as u64 * 4;
        self.pad_to_align()?;
        self.push_record(f, [w, h], pixel_offset, pixel_len, hasher.digest());
        Ok(())
    }

    /// Appends one frame whose crop is the same pixels as the earlier frame
    /// `earlier` (same size, its own origin): the record points at those
    /// pixels and nothing is written to the pixel section. For synthetic
    /// databases of many frames (`fitmirror bench`), whose crops repeat.
    pub fn push_sharing(&mut self, f: &FrameMeta, earlier: usize) -> Result<(), DbError> {
        let Some(src) = self.records.get(earlier) else {
            return Err(DbError::InvalidInput {
                path: self.path.clone(),
                what: format!(
                    "frame {}: shares the pixels of frame {earlier}, which is not written yet",
                    self.records.len()
                ),
            });
        };
        let (size, off, len, sum) = (
            src.size,
            src.pixel_offset,
            src.pixel_len,
            src.pixel_checksum,
        );
        self.check_frame(f, size)?;
        self.note_clip(f);
        self.push_record(f, size, off, len, sum);
        Ok(())
    }

    /// The checks of one frame before anything of it is written.
    fn check_frame(&self, f: &FrameMeta, [w, h]: [u32; 2]) -> Result<(), DbError> {
        let frame = self.records.len();
        if frame >= self.capacity as usize {
            return Err(DbError::InvalidInput {
                path: self.path.clone(),
                what: format!("more frames than the capacity of {}", self.capacity),
            });
        }
        let bad = |what: String| DbError::InvalidInput {
            path: self.path.clone(),
            what: format!("frame {frame}: {what}"),
        };
        let k = self.meta.intrinsics;
        let [x, y] = f.origin;
        if x < 0
            || y < 0
            || x as i64 + w as i64 > k.width as i64
            || y as i64 + h as i64 > k.height as i64
        {
            return Err(bad(format!(
                "crop {w}x{h} at ({x}, {y}) is outside the {}x{} image",
                k.width, k.height
            )));
        }
        if !f.skeleton.joints.iter().flatten().all(|v| v.is_finite())
            || !f.joints_2d.iter().flatten().all(|v| v.is_finite())
            || !f.skeleton.t_ms.is_finite()
        {
            return Err(bad("non-finite joint or time".into()));
        }
        if !crate::transfer::is_clip_step(self.last_clip, f.clip, f.index_in_clip) {
            return Err(bad(format!(
                "clip {} index_in_clip {}: {}",
                f.clip,
                f.index_in_clip,
                crate::transfer::CLIP_RULE
            )));
        }
        Ok(())
    }

    fn note_clip(&mut self, f: &FrameMeta) {
        if self.last_clip.is_none_or(|(c, _)| c != f.clip) {
            self.clips += 1;
        }
        self.last_clip = Some((f.clip, f.index_in_clip));
    }

    fn push_record(
        &mut self,
        f: &FrameMeta,
        size: [u32; 2],
        pixel_offset: u64,
        pixel_len: u64,
        pixel_checksum: u64,
    ) {
        let mut states = [0u8; JOINT_COUNT];
        for (s, st) in states.iter_mut().zip(&f.skeleton.states) {
            *s = *st as u8;
        }
        self.records.push(FrameRecord {
            clip: f.clip,
            index_in_clip: f.index_in_clip,
            t_ms: f.skeleton.t_ms,
            origin: f.origin,
            size,
            pixel_offset,
            pixel_len,
            pixel_checksum,
            source_frame: f.source_frame,
            flags: 0,
            joints_3d: f.skeleton.joints,
            joints_2d: f.joints_2d,
            states,
            reserved_is_zero: true,
        });
        let mut pv = [0f32; POSE_DIM];
        pose_vector(&f.skeleton, &mut pv);
        self.pose.extend_from_slice(&pv);
    }

    /// Writes the metadata sections and the header, fsyncs and renames the
    /// file into place.
    pub fn finish(mut self) -> Result<WriteSummary, DbError> {
        let n = self.records.len();
        if n == 0 {
            return Err(DbError::Empty {
                path: self.path.clone(),
            });
        }
        let [frames_at, pose_at, clip_at, index_at, pca_at, pixels_at] = self.layout;
        let pixel_len = self.pos - pixels_at;
        let mut frames = Vec::with_capacity(n * FRAME_RECORD_LEN);
        for r in &self.records {
            frames.extend_from_slice(&r.encode());
        }
        let pose: Vec<u8> = self.pose.iter().flat_map(|v| v.to_le_bytes()).collect();
        let clip: Vec<u8> = self
            .records
            .iter()
            .flat_map(|r| r.clip.to_le_bytes())
            .collect();
        let index: Vec<u8> = self
            .records
            .iter()
            .flat_map(|r| r.index_in_clip.to_le_bytes())
            .collect();
        let pca: Vec<u8> = if self.opts.pca_dims > 0 {
            let p = Pca::fit(&self.pose, POSE_DIM, self.opts.pca_dims as usize);
            p.to_f32s().iter().flat_map(|v| v.to_le_bytes()).collect()
        } else {
            Vec::new()
        };
        let entry = |kind: SectionKind, offset: u64, bytes: &[u8]| SectionEntry {
            kind: kind as u32,
            flags: 0,
            offset,
            len: bytes.len() as u64,
            checksum: if kind.has_section_checksum() {
                xxh3_64(bytes)
            } else {
                0
            },
        };
        let mut table = vec![
            entry(SectionKind::Frames, frames_at, &frames),
            entry(SectionKind::Pose, pose_at, &pose),
            entry(SectionKind::Clip, clip_at, &clip),
            entry(SectionKind::IndexInClip, index_at, &index),
        ];
        if !pca.is_empty() {
            table.push(entry(SectionKind::Pca, pca_at, &pca));
        }
        table.push(SectionEntry {
            kind: SectionKind::Pixels as u32,
            flags: 0,
            offset: pixels_at,
            len: pixel_len,
            checksum: 0,
        });
        // The last frame was padded to ALIGN, so the file ends aligned.
        let file_len = self.pos;

        let mut table_bytes = Vec::with_capacity(table.len() * SECTION_ENTRY_LEN);
        for e in &table {
            table_bytes.extend_from_slice(&e.encode());
        }
        let mut id = Xxh3::new();
        id.update(self.meta.name.as_bytes());
        id.update(&self.meta.created_unix_s.to_le_bytes());
        for r in &self.records {
            id.update(&r.pixel_checksum.to_le_bytes());
        }
        id.update(&table_bytes);
        let garment_id = id.digest();
        let k = self.meta.intrinsics;
        let header = Header {
            magic: MAGIC,
            version: VERSION,
            header_len: HEADER_LEN as u32,
            file_len,
            created_unix_s: self.meta.created_unix_s,
            frame_count: n as u32,
            clip_count: self.clips,
            image_width: k.width,
            image_height: k.height,
            intrinsics: [k.fx, k.fy, k.cx, k.cy],
            joint_count: JOINT_COUNT as u32,
            pose_dim: POSE_DIM as u32,
            feature_kind: FEATURE_POSE_MM,
            pixel_format: PIXEL_RGBA8_PREMUL,
            section_count: table.len() as u32,
            section_table_offset: HEADER_LEN as u32,
            matte: self.meta.matte as u32,
            flags: 0,
            section_table_checksum: xxh3_64(&table_bytes),
            name: pad_str(&self.meta.name),
            display_name: pad_str(&self.meta.display_name),
            garment_id,
            header_checksum: 0,
        };
        let out = self.out.take().expect("finish runs once");
        let mut file = out.into_inner().map_err(|e| DbError::Io {
            path: self.tmp.clone(),
            op: "flush",
            source: e.into_error(),
        })?;
        let mut header_page = header.encode().to_vec();
        header_page.extend_from_slice(&table_bytes);
        let writes: [(u64, &[u8], &'static str); 6] = [
            (0, &header_page, "write header"),
            (frames_at, &frames, "write frame records"),
            (pose_at, &pose, "write features"),
            (clip_at, &clip, "write clip ids"),
            (index_at, &index, "write clip indices"),
            (pca_at, &pca, "write PCA payload"),
        ];
        for (at, bytes, op) in writes {
            file.seek(SeekFrom::Start(at)).map_err(self.io("seek"))?;
            file.write_all(bytes).map_err(self.io(op))?;
        }
        file.sync_all().map_err(self.io("fsync"))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.path).map_err(|source| DbError::Io {
            path: self.path.clone(),
            op: "rename into place",
            source,
        })?;
        self.done = true;
        let dir = self
            .path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        if let Ok(d) = File::open(dir) {
            // Persist the rename; failure only weakens durability, not atomicity.
            let _ = d.sync_all();
        }
        Ok(WriteSummary {
            frames: n as u32,
            clips: self.clips,
            bytes: file_len,
            pixel_bytes: pixel_len,
            garment_id,
        })
    }
}

impl Drop for GarmentWriter {
    fn drop(&mut self) {
        if !self.done {
            self.out = None;
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
