//! Garment databases: one memory-mapped `.garment` file per garment
//! ([`GarmentDb`], read zero-copy; [`GarmentWriter`], written atomically),
//! its builder (chroma-key ingest of a capture folder) and its tools
//! (`fitmirror db build|inspect|verify`), and garment catalogues for a
//! fleet of kiosks (`fitmirror db catalogue|sync`, [`catalogue`], [`sync`]).
//!
//! The byte layout is specified in `docs/garment-format.md` and encoded in
//! [`mod@format`]; all unsafe code (mapping, slice casts, mincore) is in `sys`.
//! Reading never panics and never trusts the file: see [`reader`].

pub mod build;
pub mod catalogue;
pub mod error;
pub mod format;
pub mod key;
pub mod reader;
pub mod sheet;
pub mod sync;
mod sys;
pub mod writer;

pub use crate::imaging::garment_frame::GarmentFrame;
pub use error::DbError;
pub use format::Matte;
pub use reader::{GarmentDb, OpenOptions, Preload, ReadAhead, SourceId, evict_from_page_cache};
pub use sys::advice_calls;
pub use writer::{FrameMeta, GarmentMeta, GarmentWriter, WriteOptions, WriteSummary};
