//! Reading `.garment` files: [`GarmentDb`] maps the file read-only and
//! serves the transfer engine's [`DbView`] and rendering's
//! [`GarmentFrame`]s straight from the mapping.
//!
//! Trust nothing: [`GarmentDb::open`] opens only a regular file, checks
//! the magic, the version, the header and section-table checksums, every
//! section's bounds, alignment and overlap, the counts against the section
//! sizes, the checksums of all metadata sections (frame records, features,
//! clips, indices, PCA), the consistency of every frame record and that
//! every reserved byte and flag is zero. It reads no pixel pages of what it
//! serves. A frame's pixel checksum is checked at its first use
//! ([`GarmentDb::frame`]) and remembered in a per-frame atomic flag
//! allocated at open; [`GarmentDb::verify`] checks them all, and that every
//! byte no checksum covers is zero, so any change anywhere in the file is
//! found.
//!
//! # A garment cannot change under the reader
//! A mapping of the garment file itself would follow whatever happens to
//! the inode: `cp b.garment a.garment` rewrites it in place (the frame
//! records and clip arrays then change between validation and use), and
//! `truncate` makes the lost pages raise SIGBUS at the next read. A
//! process-wide SIGBUS handler would have to be shared with every other
//! mapping in the daemon, and file leases need the file's owner. So the
//! reader never maps the file: open
//! 1. opens it with `O_NONBLOCK` (a FIFO cannot block) and refuses, after
//!    `fstat` on the descriptor, anything but a regular file (a FIFO, a
//!    device such as `/dev/zero` behind a symlink, a folder);
//! 2. reads the first page (bounded) and checks the header against the
//!    `fstat` length before reading more, and refuses a `file_len` above
//!    [`MAX_FILE_LEN`];
//! 3. copies exactly `file_len` bytes to a private copy (`sys::private_copy`):
//!    an unnamed `O_TMPFILE` file in [`OpenOptions::copy_dir`] (the unit's
//!    cache folder, else the system's temporary folder; a reflink where the
//!    file system offers one, so the copy costs no disk space or time), or
//!    anonymous memory when that folder has no `O_TMPFILE`. A file copy is
//!    preferred to memory because its pages are page cache: a 2 GB
//!    database does not become 2 GB of the daemon's own memory;
//! 4. validates the copy, which nobody can change or truncate any more.
//!
//! A file rewritten while it is copied gives a copy whose checksums fail
//! (refused, like any corrupt file); one shrinking then gives `Truncated`.
//! The file on disk can then be replaced, rewritten or truncated at will:
//! the shown garment stays what was validated. A reload shares the copy of
//! a file whose identity ([`SourceId`]: device, inode, length, times) has
//! not changed ([`GarmentDb::share`]) instead of copying it again.
//!
//! Each frame also carries its crop's block occupancy for the renderer
//! (`imaging::warp::CropOccupancy`): the maps are allocated at open (one
//! bit per 8x8 block) and filled at the frame's first use, by
//! [`GarmentDb::verify`] or by `preload(Preload::All)`; the pixels never
//! change under a mapping (above), so a map stays valid.
//!
//! Per-frame calls ([`GarmentDb::frame`], [`GarmentDb::advise`],
//! [`GarmentDb::view`]) allocate nothing.

use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};

use xxhash_rust::xxh3::xxh3_64;

use super::format::{
    ALIGN, FEATURE_POSE_MM, FRAME_RECORD_LEN, FrameRecord, HEADER_CHECKSUM_AT, HEADER_LEN,
    HEADER_RESERVED, Header, MAGIC, MAX_SECTIONS, Matte, PIXEL_RGBA8_PREMUL, SECTION_ENTRY_LEN,
    SectionEntry, SectionKind, VERSION, is_valid_name, unpad_str,
};
use super::{DbError, GarmentFrame, sys};
use crate::imaging::RgbaView;
use crate::imaging::warp::{CropOccupancy, OccupancyLayout, scan_occupancy};
use crate::skeleton::{Intrinsics, JOINT_COUNT, JointState, Skeleton};
use crate::transfer::pca::Pca;
use crate::transfer::{CLIP_RULE, DbView, POSE_DIM};

mod checks;
use checks::check_header;

/// Pages to fault in when a database is opened or on request.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preload {
    /// Nothing beyond what open reads (the metadata sections).
    #[default]
    None,
    /// The metadata and feature sections (what the search touches).
    Features,
    /// The whole file, pixels included.
    All,
}

/// Largest garment file opened (bytes): a bound on what one header can
/// make the reader copy. 8 GiB is over 40,000 full-frame 640x480 crops.
pub const MAX_FILE_LEN: u64 = 8 << 30;

/// How to open a database.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenOptions {
    /// Pages to fault in at open (default: none).
    pub preload: Preload,
    /// Check each frame's pixel checksum at its first use (default: true).
    pub check_pixels: bool,
    /// Folder for the private copy, an unnamed file (the daemon passes the
    /// unit's `CACHE_DIRECTORY`); `None`: the system's temporary folder
    /// (`std::env::temp_dir`). Where the file system has no `O_TMPFILE`
    /// (or the folder is missing), the copy is held in anonymous memory.
    pub copy_dir: Option<PathBuf>,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions {
            preload: Preload::None,
            check_pixels: true,
            copy_dir: None,
        }
    }
}

impl OpenOptions {
    /// Every combination of values is valid; kept for the configuration
    /// layer's uniform `validate()` step.
    pub fn validate(&self) -> Result<(), crate::util::param::ParamError> {
        Ok(())
    }
}

/// What identifies the contents of a garment file without reading it:
/// device, inode, length, modification and status-change times. Any
/// write, truncation, rename onto the path or `chmod` changes one of them
/// (the status-change time cannot be set by an unprivileged process).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SourceId {
    dev: u64,
    ino: u64,
    len: u64,
    mtime_ns: i128,
    ctime_ns: i128,
}

impl SourceId {
    fn of(m: &std::fs::Metadata) -> SourceId {
        use std::os::unix::fs::MetadataExt as _;
        let ns = |s: i64, n: i64| s as i128 * 1_000_000_000 + n as i128;
        SourceId {
            dev: m.dev(),
            ino: m.ino(),
            len: m.len(),
            mtime_ns: ns(m.mtime(), m.mtime_nsec()),
            ctime_ns: ns(m.ctime(), m.ctime_nsec()),
        }
    }

    /// The identity of what `path` names now (following symlinks).
    pub fn of_path(path: &Path) -> std::io::Result<SourceId> {
        std::fs::metadata(path).map(|m| SourceId::of(&m))
    }
}

const UNCHECKED: u8 = 0;
const GOOD: u8 = 1;
const BAD: u8 = 2;

/// An open garment database. See the module doc.
pub struct GarmentDb {
    path: PathBuf,
    /// The private copy: `map` plus what keeps it alive; shared by the
    /// databases [`GarmentDb::share`] makes (it never changes).
    copy: Arc<sys::PrivateCopy>,
    /// The file the copy was taken from, as `fstat` saw it at open.
    source: SourceId,
    header: Header,
    name: String,
    display_name: String,
    frames: Range<usize>,
    pose: Range<usize>,
    clip: Range<usize>,
    index: Range<usize>,
    pixels: Range<usize>,
    pca_range: Option<Range<usize>>,
    pca: Option<Pca>,
    checked: Vec<AtomicU8>,
    check_pixels: bool,
    /// Per frame, the block occupancy of its crop (see
    /// `imaging::warp::CropOccupancy`): frame `i`'s words start at
    /// `occupancy_at[i]` and are valid once `occupancy_ready[i]` is set
    /// (Release after the words, Acquire before reading them).
    occupancy: Box<[AtomicU64]>,
    occupancy_at: Box<[usize]>,
    occupancy_ready: Box<[AtomicBool]>,
}

impl std::fmt::Debug for GarmentDb {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GarmentDb")
            .field("path", &self.path)
            .field("name", &self.name)
            .field("frames", &self.header.frame_count)
            .finish_non_exhaustive()
    }
}

/// Drops a garment file's cached pages from the page cache (clean pages
/// only; no privileges needed), so that the next open starts cold. For
/// measuring what opening and first frame use read.
pub fn evict_from_page_cache(path: &Path) -> Result<(), DbError> {
    let io = |op, source| DbError::Io {
        path: path.to_path_buf(),
        op,
        source,
    };
    let f = open_regular(path)?;
    sys::drop_cached_pages(&f).map_err(|e| io("posix_fadvise", e))
}

/// Opens `path` read-only if it is a regular file (following symlinks to
/// one); a FIFO, a device or a folder is [`DbError::NotRegular`], and the
/// open cannot block (see the module doc).
pub fn open_regular(path: &Path) -> Result<File, DbError> {
    let io = |op, source| DbError::Io {
        path: path.to_path_buf(),
        op,
        source,
    };
    let f = sys::open_nonblocking(path).map_err(|e| io("open", e))?;
    let ft = f.metadata().map_err(|e| io("fstat", e))?.file_type();
    if !ft.is_file() {
        return Err(DbError::NotRegular {
            path: path.to_path_buf(),
            kind: sys::describe_file_type(ft),
        });
    }
    Ok(f)
}

impl GarmentDb {
    /// Opens and checks a database (see the module doc for what is checked).
    pub fn open(path: &Path, opts: &OpenOptions) -> Result<GarmentDb, DbError> {
        let p = || path.to_path_buf();
        let io = |op, source| DbError::Io {
            path: p(),
            op,
            source,
        };
        if cfg!(target_endian = "big") {
            return Err(DbError::BigEndianHost { path: p() });
        }
        let file = open_regular(path)?;
        let meta = file.metadata().map_err(|e| io("fstat", e))?;
        let source = SourceId::of(&meta);
        let actual = meta.len();
        // The first page only, so that junk is refused before anything is
        // copied; the checks run again on the copy (it is what is served).
        let mut first = vec![0u8; ALIGN as usize];
        let got = sys::read_full_at(&file, &mut first, 0).map_err(|e| io("read", e))?;
        first.truncate(got);
        let header = check_header(path, &first, actual)?;
        let dir = opts.copy_dir.clone().unwrap_or_else(std::env::temp_dir);
        let copy = sys::private_copy(&file, header.file_len, Some(&dir)).map_err(|e| match e {
            sys::CopyError::Io(op, source) => io(op, source),
            sys::CopyError::Short(actual) => DbError::Truncated {
                path: p(),
                expected: header.file_len,
                actual,
            },
        })?;
        drop(file);
        let map = &copy.map;
        if check_header(path, map, map.len() as u64)? != header {
            return Err(DbError::Changed { path: p() });
        }
        let table_end = HEADER_LEN + header.section_count as usize * SECTION_ENTRY_LEN;
        let table_bytes = &map[HEADER_LEN..table_end];
        if xxh3_64(table_bytes) != header.section_table_checksum {
            return Err(DbError::SectionTableChecksum { path: p() });
        }
        let n = header.frame_count as u64;
        let file_len = header.file_len;
        let mut found: [Option<SectionEntry>; 6] = [None; 6];
        for (i, e) in table_bytes.chunks_exact(SECTION_ENTRY_LEN).enumerate() {
            let e = SectionEntry::decode(e);
            let Some(kind) = SectionKind::from_u32(e.kind) else {
                return Err(DbError::UnknownSection {
                    path: p(),
                    entry: i as u32,
                    kind: e.kind,
                });
            };
            let section = kind.name();
            if e.flags != 0 {
                return Err(DbError::UnknownFlags {
                    path: p(),
                    what: section,
                    flags: e.flags,
                });
            }
            let slot = &mut found[kind as usize - 1];
            if slot.is_some() {
                return Err(DbError::DuplicateSection { path: p(), section });
            }
            if !e.offset.is_multiple_of(ALIGN) {
                return Err(DbError::SectionMisaligned {
                    path: p(),
                    section,
                    offset: e.offset,
                    align: ALIGN,
                });
            }
            if e.offset < ALIGN || e.offset.checked_add(e.len).is_none_or(|end| end > file_len) {
                return Err(DbError::SectionOutOfBounds {
                    path: p(),
                    section,
                    offset: e.offset,
                    len: e.len,
                    file_len,
                });
            }
            *slot = Some(e);
        }
        let mut present: Vec<SectionEntry> = found.iter().flatten().copied().collect();
        present.sort_by_key(|e| e.offset);
        for w in present.windows(2) {
            if w[0].offset + w[0].len > w[1].offset {
                let name =
                    |e: &SectionEntry| SectionKind::from_u32(e.kind).map_or("?", SectionKind::name);
                return Err(DbError::SectionOverlap {
                    path: p(),
                    a: name(&w[0]),
                    b: name(&w[1]),
                });
            }
        }
        let need = |k: SectionKind| {
            found[k as usize - 1].ok_or(DbError::MissingSection {
                path: path.to_path_buf(),
                section: k.name(),
            })
        };
        let sized = |k: SectionKind, expected: u64| -> Result<Range<usize>, DbError> {
            let e = need(k)?;
            if e.len != expected {
                return Err(DbError::SectionSize {
                    path: path.to_path_buf(),
                    section: k.name(),
                    expected,
                    actual: e.len,
                });
            }
            Ok(e.offset as usize..(e.offset + e.len) as usize)
        };
        let frames = sized(SectionKind::Frames, n * FRAME_RECORD_LEN as u64)?;
        let pose = sized(SectionKind::Pose, n * POSE_DIM as u64 * 4)?;
        let clip = sized(SectionKind::Clip, n * 4)?;
        let index = sized(SectionKind::IndexInClip, n * 4)?;
        let px = need(SectionKind::Pixels)?;
        let pixels = px.offset as usize..(px.offset + px.len) as usize;
        let pca_range = found[SectionKind::Pca as usize - 1]
            .map(|e| e.offset as usize..(e.offset + e.len) as usize);
        for k in SectionKind::ALL {
            if let Some(e) = found[k as usize - 1].filter(|_| k.has_section_checksum()) {
                let b = &map[e.offset as usize..(e.offset + e.len) as usize];
                if xxh3_64(b) != e.checksum {
                    return Err(DbError::SectionChecksum {
                        path: p(),
                        section: k.name(),
                    });
                }
            }
        }
        let pca = match &pca_range {
            Some(r) => {
                let v = sys::as_f32s(&map[r.clone()]).ok_or(DbError::SectionSize {
                    path: p(),
                    section: "pca",
                    expected: (r.len() as u64).div_ceil(4) * 4,
                    actual: r.len() as u64,
                })?;
                let pca =
                    Pca::from_f32s(v).map_err(|source| DbError::BadPca { path: p(), source })?;
                if pca.dim_in != POSE_DIM
                    || v.len() != 2 + pca.dim_in + pca.dim_out * (1 + pca.dim_in)
                {
                    return Err(DbError::SectionSize {
                        path: p(),
                        section: "pca",
                        expected: 4 * (2 + POSE_DIM + pca.dim_out * (1 + POSE_DIM)) as u64,
                        actual: r.len() as u64,
                    });
                }
                Some(pca)
            }
            None => None,
        };
        let name = unpad_str(&header.name).unwrap_or_default().to_string();
        let display_name = unpad_str(&header.display_name)
            .unwrap_or_default()
            .to_string();
        let checked = (0..n).map(|_| AtomicU8::new(UNCHECKED)).collect();
        let mut db = GarmentDb {
            path: p(),
            copy: Arc::new(copy),
            source,
            header,
            name,
            display_name,
            frames,
            pose,
            clip,
            index,
            pixels,
            pca_range,
            pca,
            checked,
            check_pixels: opts.check_pixels,
            occupancy: Box::default(),
            occupancy_at: Box::default(),
            occupancy_ready: Box::default(),
        };
        db.check_records()?;
        db.alloc_occupancy();
        if opts.preload != Preload::None {
            db.preload(opts.preload)?;
        }
        Ok(db)
    }

    /// Allocates the per-frame occupancy maps (after `check_records`, so
    /// the crop sizes are valid): one bit per 8x8 block, about 240 bytes
    /// for a 300x400 crop.
    fn alloc_occupancy(&mut self) {
        let n = self.len();
        let mut at = Vec::with_capacity(n);
        let mut words = 0usize;
        for i in 0..n {
            let [w, h] = self.record(i).size;
            at.push(words);
            words += OccupancyLayout::for_crop(w, h).words();
        }
        self.occupancy = (0..words).map(|_| AtomicU64::new(0)).collect();
        self.occupancy_at = at.into_boxed_slice();
        self.occupancy_ready = (0..n).map(|_| AtomicBool::new(false)).collect();
    }

    /// Frame `i`'s block occupancy, scanned from `pixels` at its first use
    /// (two threads racing on a first use both scan and store the same
    /// bits). Allocates nothing.
    fn occupancy_of(&self, i: usize, pixels: &RgbaView<'_>) -> Option<CropOccupancy<'_>> {
        let layout = OccupancyLayout::for_crop(pixels.width, pixels.height);
        let bits = self.occupancy.get(self.occupancy_at[i]..)?;
        if self.occupancy_ready[i].load(Ordering::Acquire) {
            return CropOccupancy::new(layout, bits);
        }
        let occ = scan_occupancy(pixels, bits)?;
        self.occupancy_ready[i].store(true, Ordering::Release);
        Some(occ)
    }

    fn bad_frame(&self, frame: u32, what: &'static str) -> DbError {
        DbError::BadFrame {
            path: self.path.clone(),
            frame,
            what,
        }
    }

    /// Decodes record `i` (`i < len`, checked by callers).
    fn record(&self, i: usize) -> FrameRecord {
        let s = self.frames.start + i * FRAME_RECORD_LEN;
        let mut b = [0u8; FRAME_RECORD_LEN];
        b.copy_from_slice(&self.copy.map[s..s + FRAME_RECORD_LEN]);
        FrameRecord::decode(&b)
    }

    fn pixel_range(&self, r: &FrameRecord) -> Range<usize> {
        let s = self.pixels.start.saturating_add(r.pixel_offset as usize);
        s..s.saturating_add(r.pixel_len as usize)
    }

    /// Frame `i`'s pixel bytes. The range was checked at open and the copy
    /// cannot change; it is checked again (cheaply) so that a reader bug
    /// gives an error, not a panic.
    fn pixel_bytes_of(&self, i: usize, r: &FrameRecord) -> Result<&[u8], DbError> {
        let range = self.pixel_range(r);
        if range.start < self.pixels.start || range.end > self.pixels.end {
            return Err(self.bad_frame(i as u32, "pixels outside the pixel section"));
        }
        self.copy
            .map
            .get(range)
            .ok_or_else(|| self.bad_frame(i as u32, "pixels outside the pixel section"))
    }

    /// The identity of the file at open (see [`SourceId`]).
    pub fn source_id(&self) -> SourceId {
        self.source
    }

    /// Another database over the same private copy, with what this one has
    /// learnt (pixel verdicts, occupancy maps): what a reload uses for a
    /// file whose [`SourceId`] has not changed, instead of copying and
    /// validating it again.
    pub fn share(&self) -> GarmentDb {
        let atomic_u8 = |v: &AtomicU8| AtomicU8::new(v.load(Ordering::Acquire));
        // Ready flags first (Acquire), then the words they publish, as
        // `occupancy_of` reads them.
        let occupancy_ready: Box<[AtomicBool]> = self
            .occupancy_ready
            .iter()
            .map(|r| AtomicBool::new(r.load(Ordering::Acquire)))
            .collect();
        GarmentDb {
            path: self.path.clone(),
            copy: Arc::clone(&self.copy),
            source: self.source,
            header: self.header.clone(),
            name: self.name.clone(),
            display_name: self.display_name.clone(),
            frames: self.frames.clone(),
            pose: self.pose.clone(),
            clip: self.clip.clone(),
            index: self.index.clone(),
            pixels: self.pixels.clone(),
            pca_range: self.pca_range.clone(),
            pca: self.pca.clone(),
            checked: self.checked.iter().map(atomic_u8).collect(),
            check_pixels: self.check_pixels,
            occupancy: self
                .occupancy
                .iter()
                .map(|w| AtomicU64::new(w.load(Ordering::Acquire)))
                .collect(),
            occupancy_at: self.occupancy_at.clone(),
            occupancy_ready,
        }
    }

    /// How the private copy served was made: "memory copy", "reflinked
    /// copy" or "file copy" (module doc).
    pub fn copy_kind(&self) -> &'static str {
        self.copy.kind.name()
    }

    /// The file path this database was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.header.frame_count as usize
    }

    /// Never true for a file that opened (empty databases are refused).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The garment's short name (`[a-z0-9._-]`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The name shown to shoppers.
    pub fn display_name(&self) -> &str {
        &self.display_name
    }

    /// A 64-bit identifier of this build of the garment (name, creation
    /// time and content).
    pub fn id(&self) -> u64 {
        self.header.garment_id
    }

    /// Number of contiguous clips.
    pub fn clip_count(&self) -> u32 {
        self.header.clip_count
    }

    /// Creation time, seconds since the Unix epoch.
    pub fn created_unix_s(&self) -> i64 {
        self.header.created_unix_s
    }

    /// How the garment was matted.
    pub fn matte(&self) -> Matte {
        Matte::from_u32(self.header.matte).unwrap_or(Matte::Masks)
    }

    /// The capture camera.
    pub fn intrinsics(&self) -> Intrinsics {
        let [fx, fy, cx, cy] = self.header.intrinsics;
        Intrinsics {
            width: self.header.image_width,
            height: self.header.image_height,
            fx,
            fy,
            cx,
            cy,
        }
    }

    /// Size of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.header.file_len
    }

    /// Bytes of the pixel section.
    pub fn pixel_bytes(&self) -> u64 {
        self.pixels.len() as u64
    }

    /// Bytes of the metadata and feature sections (what `Preload::Features`
    /// faults in), header page included.
    pub fn feature_bytes(&self) -> u64 {
        (ALIGN as usize
            + self.frames.len()
            + self.pose.len()
            + self.clip.len()
            + self.index.len()
            + self.pca_range.as_ref().map_or(0, |r| r.len())) as u64
    }

    /// The PCA payload, when the file has one.
    pub fn pca(&self) -> Option<Pca> {
        self.pca.clone()
    }

    /// The transfer engine's view, borrowed from the mapping.
    pub fn view(&self) -> DbView<'_> {
        DbView {
            pose: sys::as_f32s(&self.copy.map[self.pose.clone()]).unwrap_or(&[]),
            clip: sys::as_u32s(&self.copy.map[self.clip.clone()]).unwrap_or(&[]),
            index_in_clip: sys::as_u32s(&self.copy.map[self.index.clone()]).unwrap_or(&[]),
        }
    }

    /// Checks frame `i`'s pixels once; later calls reuse the verdict.
    fn check_frame(&self, i: usize, r: &FrameRecord) -> Result<(), DbError> {
        match self.checked[i].load(Ordering::Acquire) {
            GOOD => Ok(()),
            BAD => Err(DbError::PixelChecksum {
                path: self.path.clone(),
                frame: i as u32,
            }),
            _ => {
                let ok = xxh3_64(self.pixel_bytes_of(i, r)?) == r.pixel_checksum;
                self.checked[i].store(if ok { GOOD } else { BAD }, Ordering::Release);
                if ok {
                    Ok(())
                } else {
                    Err(DbError::PixelChecksum {
                        path: self.path.clone(),
                        frame: i as u32,
                    })
                }
            }
        }
    }

    /// Frame `i`, zero-copy from the private copy. The pixel checksum is
    /// checked at the first call (unless `check_pixels` was turned off).
    /// Allocates nothing.
    pub fn frame(&self, i: u32) -> Result<GarmentFrame<'_>, DbError> {
        let idx = i as usize;
        if idx >= self.len() {
            return Err(DbError::FrameOutOfRange {
                path: self.path.clone(),
                frame: i,
                len: self.len() as u32,
            });
        }
        let r = self.record(idx);
        if self.check_pixels {
            self.check_frame(idx, &r)?;
        }
        let data = self.pixel_bytes_of(idx, &r)?;
        if data.len() as u64 != r.size[0] as u64 * r.size[1] as u64 * 4 {
            return Err(self.bad_frame(i, "pixel length does not match the crop size"));
        }
        let mut states = [JointState::NotTracked; JOINT_COUNT];
        for (s, &v) in states.iter_mut().zip(&r.states) {
            *s = JointState::from_u8(v).unwrap_or_default();
        }
        let pixels = RgbaView {
            width: r.size[0],
            height: r.size[1],
            stride: r.size[0] as usize * 4,
            data,
        };
        Ok(GarmentFrame {
            occupancy: self.occupancy_of(idx, &pixels),
            pixels,
            origin: r.origin,
            joints_2d: r.joints_2d,
            skeleton: Skeleton {
                t_ms: r.t_ms,
                joints: r.joints_3d,
                states,
            },
            clip: r.clip,
            index_in_clip: r.index_in_clip,
        })
    }

    /// Width and height of frame `i`'s crop, from its record (no pixel read).
    pub fn crop_size(&self, i: u32) -> Option<[u32; 2]> {
        ((i as usize) < self.len()).then(|| self.record(i as usize).size)
    }

    /// Position of frame `i` in the capture it was built from.
    pub fn source_frame(&self, i: u32) -> Option<u32> {
        ((i as usize) < self.len()).then(|| self.record(i as usize).source_frame)
    }

    /// Hints the kernel to read the pixels of `frames` ahead (MADV_WILLNEED).
    /// Out-of-range indices are ignored; a hint that fails is dropped.
    /// Allocates nothing.
    pub fn advise(&self, frames: &[u32]) {
        for &i in frames {
            if (i as usize) < self.len() {
                let r = self.record(i as usize);
                let range = self.pixel_range(&r);
                if range.end > self.pixels.end {
                    continue;
                }
                let _ = sys::will_need(&self.copy.map, range.start, range.len());
            }
        }
    }

    /// One `madvise(WILLNEED)` over the pixels of frames `first..end`
    /// (the union of their byte ranges); for [`ReadAhead`].
    fn advise_frames(&self, first: usize, end: usize) {
        let end = end.min(self.len());
        let (mut lo, mut hi) = (usize::MAX, 0usize);
        for i in first..end {
            let r = self.pixel_range(&self.record(i));
            if r.end <= self.pixels.end && !r.is_empty() {
                lo = lo.min(r.start);
                hi = hi.max(r.end);
            }
        }
        if lo < hi {
            let _ = sys::will_need(&self.copy.map, lo, hi - lo);
        }
    }

    /// Faults pages in now: the metadata and features, or the whole file
    /// (then also every frame's block occupancy, see
    /// [`GarmentDb::scan_all_occupancy`]).
    pub fn preload(&self, what: Preload) -> Result<(), DbError> {
        let ranges: [Range<usize>; 6] = match what {
            Preload::None => return Ok(()),
            Preload::Features => [
                0..ALIGN as usize,
                self.frames.clone(),
                self.pose.clone(),
                self.clip.clone(),
                self.index.clone(),
                self.pca_range.clone().unwrap_or(0..0),
            ],
            Preload::All => [0..self.copy.map.len(), 0..0, 0..0, 0..0, 0..0, 0..0],
        };
        let page = sys::page_size();
        for r in ranges {
            let _ = sys::will_need(&self.copy.map, r.start, r.len());
            let mut acc = 0u8;
            for off in r.clone().step_by(page) {
                acc ^= self.copy.map[off];
            }
            std::hint::black_box(acc);
        }
        if what == Preload::All {
            self.scan_all_occupancy()?;
        }
        Ok(())
    }

    /// Computes the block occupancy of every frame not yet used (reads
    /// their pixels), so that no frame pays it at its first
    /// [`GarmentDb::frame`]; done by `verify` and by `preload(Preload::All)`.
    pub fn scan_all_occupancy(&self) -> Result<(), DbError> {
        for i in 0..self.len() {
            if self.occupancy_ready[i].load(Ordering::Acquire) {
                continue;
            }
            let r = self.record(i);
            let pixels = RgbaView {
                width: r.size[0],
                height: r.size[1],
                stride: r.size[0] as usize * 4,
                data: self.pixel_bytes_of(i, &r)?,
            };
            self.occupancy_of(i, &pixels);
        }
        Ok(())
    }

    /// Bytes of the file resident in memory now (mincore).
    pub fn resident_bytes(&self) -> Result<u64, DbError> {
        sys::resident_bytes(&self.copy.map).map_err(|source| DbError::Io {
            path: self.path.clone(),
            op: "mincore",
            source,
        })
    }

    /// Number of frames whose pixels have been checked and found good.
    pub fn verified_frames(&self) -> usize {
        self.checked
            .iter()
            .filter(|c| c.load(Ordering::Relaxed) == GOOD)
            .count()
    }
}

/// Read-ahead hints for the frames a pipeline is about to draw, without a
/// system call per frame: the database is cut into blocks of
/// [`ReadAhead::BLOCK_FRAMES`] consecutive frames (25 MB at the demo's
/// crop sizes), and a block is advised
/// (`madvise(WILLNEED)` over its pixels) the first time one of its frames
/// is a candidate, with the blocks new in one call merged into runs, one
/// call per run. Consecutive frames are stored consecutively, so the
/// chosen path and its look-ahead stay inside advised blocks for 256
/// frames at a time; a steady shopper whose candidates stay in blocks
/// already advised makes no call at all. [`ReadAhead::reset`] (a new
/// shopper) forgets what was advised, since the kernel may have dropped
/// pages since. Allocates only in `new`.
#[derive(Clone, Debug)]
pub struct ReadAhead {
    advised: Vec<u64>,
    blocks: usize,
    /// Blocks new in the current call (capacity: every block).
    fresh: Vec<u32>,
    calls: u64,
}

impl ReadAhead {
    /// Frames per advised block.
    pub const BLOCK_FRAMES: usize = 256;

    /// Hints for a database of `frames` frames.
    pub fn new(frames: usize) -> ReadAhead {
        let blocks = frames.div_ceil(Self::BLOCK_FRAMES);
        ReadAhead {
            advised: vec![0; blocks.div_ceil(64)],
            blocks,
            fresh: Vec::with_capacity(blocks),
            calls: 0,
        }
    }

    /// Forgets which blocks were advised.
    pub fn reset(&mut self) {
        self.advised.fill(0);
    }

    /// `madvise` calls made since `new`.
    pub fn calls(&self) -> u64 {
        self.calls
    }

    /// Advises the blocks of `frames` not advised yet (frames beyond the
    /// database are ignored); returns the number of system calls made.
    pub fn advise(&mut self, db: &GarmentDb, frames: &[u32]) -> usize {
        self.fresh.clear();
        for &f in frames {
            let b = f as usize / Self::BLOCK_FRAMES;
            if (f as usize) >= db.len() || b >= self.blocks {
                continue;
            }
            let (word, bit) = (b / 64, 1u64 << (b % 64));
            if self.advised[word] & bit == 0 {
                self.advised[word] |= bit;
                self.fresh.push(b as u32);
            }
        }
        if self.fresh.is_empty() {
            return 0;
        }
        self.fresh.sort_unstable();
        let mut calls = 0;
        let mut k = 0;
        while k < self.fresh.len() {
            let start = self.fresh[k] as usize;
            let mut end = start + 1;
            k += 1;
            while k < self.fresh.len() && self.fresh[k] as usize == end {
                end += 1;
                k += 1;
            }
            db.advise_frames(start * Self::BLOCK_FRAMES, end * Self::BLOCK_FRAMES);
            calls += 1;
        }
        self.calls += calls as u64;
        calls
    }
}
