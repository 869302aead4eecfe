//! The synthetic capture studio: a clothing model whose garment really moves,
//! rendered the way a real blue- or green-screen capture looks, and
//! synthetic shoppers with ground truth, for demos, pipeline tests and
//! evaluation.
//!
//! Layers: [`bvh`] and [`retarget`] (motion files onto the 20 Kinect
//! joints), [`motion`] (pose model, procedural motions, [`motion::Performance`]),
//! [`sensor`] (the skeleton a Kinect SDK reports for a body: its
//! proportions, side swaps and inferred joints), [`noise`] (Kinect-like
//! skeleton noise), [`body`] and [`mesh`] (articulated
//! surfaces), [`cloth`] (position-based cloth), [`garments`], [`raster`]
//! (z-buffered, supersampled rasteriser), [`capture`] (output folders, the
//! library entry points [`capture::render_capture`] and
//! [`capture::render_shopper`]); `fitmirror synth ...` drives them.
//!
//! Everything is deterministic for a seed: the same spec gives the same
//! bytes, whatever the thread count. The studio never reads or writes
//! outside the output folder it is given (and the motion files named).

pub mod body;
pub mod bvh;
pub mod capture;
pub mod cloth;
pub mod depth;
pub mod garments;
pub mod mesh;
pub mod motion;
pub mod noise;
pub mod raster;
pub mod retarget;
pub mod sensor;

use std::path::PathBuf;

/// Version of what the studio writes for a given request: raised whenever
/// the same spec would give other frames or skeletons (2: skeletons in the
/// Kinect SDK's proportions and habits, [`sensor`]; the fitting session's
/// repertoire for real shoppers). Caches of studio output keyed on a
/// request (the demo's, the evaluation's) include it.
pub const OUTPUT_VERSION: u32 = 2;

pub use capture::{CaptureSpec, CaptureSummary, Key, ShopperSpec, render_capture, render_shopper};
pub use garments::GarmentKind;
pub use motion::{MotionSpec, Performance, Procedural};

/// What can go wrong in the studio.
#[derive(Debug, thiserror::Error)]
pub enum StudioError {
    /// A spec or parameter is out of range (the message names the field).
    #[error("{0}")]
    Invalid(String),
    /// A parameter table's value is out of range.
    #[error("{0}")]
    Param(crate::util::param::ParamError),
    #[error(transparent)]
    Bvh(#[from] bvh::BvhError),
    #[error(
        "{path}: no built-in joint map (bandai-namco, mixamo, cmu) matches this skeleton; give one with `:map=FILE`"
    )]
    UnknownSkeleton { path: PathBuf },
    #[error("{path}: {msg}")]
    Retarget { path: PathBuf, msg: String },
    #[error("{path}: bad joint map file")]
    MapFile {
        path: PathBuf,
        #[source]
        source: Box<toml::de::Error>,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: cannot encode or decode the image")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("writing the skeleton track")]
    Track(#[from] crate::skeleton::TrackError),
}

impl StudioError {
    /// True when the request itself is wrong (bad parameters, unreadable or
    /// malformed motion input): the CLI exits with 1 for these, 2 otherwise.
    pub fn is_input_error(&self) -> bool {
        matches!(
            self,
            StudioError::Invalid(_)
                | StudioError::Param(_)
                | StudioError::Bvh(_)
                | StudioError::UnknownSkeleton { .. }
                | StudioError::Retarget { .. }
                | StudioError::MapFile { .. }
        )
    }
}
