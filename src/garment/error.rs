//! The garment-file boundary's error type: every way reading or writing a
//! `.garment` file can fail, each naming the file and what is wrong.

use std::path::PathBuf;

use crate::transfer::pca::PcaError;

/// What went wrong with a garment database file.
#[derive(Debug, thiserror::Error)]
pub enum DbError {
    #[error("{}: {op}", path.display())]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: garment files are little-endian and this host is big-endian", path.display())]
    BigEndianHost { path: PathBuf },
    #[error("{}: {len} bytes is too small for a garment file (header alone is {min})", path.display())]
    TooSmall { path: PathBuf, len: u64, min: u64 },
    #[error("{}: bad magic {found:02x?}: not a garment file", path.display())]
    BadMagic { path: PathBuf, found: [u8; 8] },
    #[error("{}: format version {version} is newer than the newest this build reads ({supported})", path.display())]
    FutureVersion {
        path: PathBuf,
        version: u32,
        supported: u32,
    },
    #[error("{}: header checksum mismatch (header corrupt)", path.display())]
    HeaderChecksum { path: PathBuf },
    #[error("{}: header field `{field}` has invalid value {value}", path.display())]
    BadHeader {
        path: PathBuf,
        field: &'static str,
        value: u64,
    },
    #[error("{}: truncated: the header says {expected} bytes, the file has {actual}", path.display())]
    Truncated {
        path: PathBuf,
        expected: u64,
        actual: u64,
    },
    #[error("{}: {actual} bytes but the header says {expected}: trailing bytes", path.display())]
    TrailingBytes {
        path: PathBuf,
        expected: u64,
        actual: u64,
    },
    #[error("{}: section table checksum mismatch (table corrupt)", path.display())]
    SectionTableChecksum { path: PathBuf },
    #[error("{}: section table entry {entry} has unknown kind {kind}", path.display())]
    UnknownSection {
        path: PathBuf,
        entry: u32,
        kind: u32,
    },
    #[error("{}: section `{section}` listed twice", path.display())]
    DuplicateSection {
        path: PathBuf,
        section: &'static str,
    },
    #[error("{}: required section `{section}` is missing", path.display())]
    MissingSection {
        path: PathBuf,
        section: &'static str,
    },
    #[error("{}: section `{section}` ({offset}+{len}) is outside the file or the data area (file {file_len} bytes)", path.display())]
    SectionOutOfBounds {
        path: PathBuf,
        section: &'static str,
        offset: u64,
        len: u64,
        file_len: u64,
    },
    #[error("{}: section `{section}` at offset {offset} is not {align}-byte aligned", path.display())]
    SectionMisaligned {
        path: PathBuf,
        section: &'static str,
        offset: u64,
        align: u64,
    },
    #[error("{}: sections `{a}` and `{b}` overlap", path.display())]
    SectionOverlap {
        path: PathBuf,
        a: &'static str,
        b: &'static str,
    },
    #[error("{}: section `{section}` is {actual} bytes, {expected} expected for the header's counts", path.display())]
    SectionSize {
        path: PathBuf,
        section: &'static str,
        expected: u64,
        actual: u64,
    },
    #[error("{}: checksum mismatch in section `{section}`", path.display())]
    SectionChecksum {
        path: PathBuf,
        section: &'static str,
    },
    #[error("{}: frame {frame}: {what}", path.display())]
    BadFrame {
        path: PathBuf,
        frame: u32,
        what: &'static str,
    },
    #[error("{}: PCA payload", path.display())]
    BadPca {
        path: PathBuf,
        #[source]
        source: PcaError,
    },
    #[error("{}: frame {frame}: pixel checksum mismatch", path.display())]
    PixelChecksum { path: PathBuf, frame: u32 },
    #[error("{}: frame {frame} out of range (the database has {len} frames)", path.display())]
    FrameOutOfRange { path: PathBuf, frame: u32, len: u32 },
    #[error("{}: {kind}, not a regular file: garments are only read from regular files", path.display())]
    NotRegular { path: PathBuf, kind: &'static str },
    #[error("{}: the file changed while it was being copied (install garments by rename)", path.display())]
    Changed { path: PathBuf },
    #[error("{}: reserved {what} byte at offset {offset} is not zero (written by a newer format?)", path.display())]
    Reserved {
        path: PathBuf,
        what: &'static str,
        offset: u64,
    },
    #[error("{}: unknown {what} flags {flags:#x} (written by a newer format?)", path.display())]
    UnknownFlags {
        path: PathBuf,
        what: &'static str,
        flags: u32,
    },
    #[error("{}: byte at offset {offset} lies outside every checksummed range and is not zero (file damaged)", path.display())]
    NonZeroPadding { path: PathBuf, offset: u64 },
    #[error("{}: {what}", path.display())]
    InvalidInput { path: PathBuf, what: String },
    #[error("{}: a garment database needs at least one frame", path.display())]
    Empty { path: PathBuf },
}

impl DbError {
    /// The frame this error is about, when it is about one frame.
    pub fn frame(&self) -> Option<u32> {
        match self {
            DbError::BadFrame { frame, .. }
            | DbError::PixelChecksum { frame, .. }
            | DbError::FrameOutOfRange { frame, .. } => Some(*frame),
            _ => None,
        }
    }
}
