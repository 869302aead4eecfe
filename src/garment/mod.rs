//! Garment databases: one memory-mapped file per garment, its builder
//! (chroma-key ingest) and its tools.

pub mod frame;

pub use frame::GarmentFrame;
