//! Evaluation: how close the mirror's output comes to ground truth rendered
//! by the studio, and what each component buys (`fitmirror eval`), and the
//! whole-pipeline benchmark (`fitmirror bench`).
//!
//! [`data`] renders and caches the studio material, [`ablation`] runs the
//! real kiosk pipeline once per setting and scores every shown frame with
//! [`metrics`], [`report`] writes the table, the JSON and the plots
//! ([`plot`]). Nothing here is on the kiosk's frame path; it may allocate
//! freely. It never writes outside the output folder it is given.

pub mod ablation;
pub mod bench;
pub mod cli;
pub mod data;
pub mod metrics;
pub mod plot;
pub mod real;
pub mod report;

use std::path::PathBuf;

/// Failures of an evaluation or benchmark run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{path}: {op}")]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: image")]
    Image {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: skeleton track")]
    Track {
        path: PathBuf,
        #[source]
        source: crate::skeleton::TrackError,
    },
    #[error("studio")]
    Studio(#[source] crate::studio::StudioError),
    #[error("garment database build")]
    Build(#[source] crate::garment::build::BuildError),
    #[error("{path}: garment database")]
    Db {
        path: PathBuf,
        #[source]
        source: crate::garment::DbError,
    },
    #[error("{0}: the garment database could not be opened by the pipeline")]
    NoGarment(PathBuf),
    #[error("evaluation configuration")]
    Config(#[source] Box<crate::config::ConfigError>),
    #[error("pipeline")]
    Pipeline(#[source] anyhow::Error),
    #[error("{path}: {what}")]
    Inconsistent { path: PathBuf, what: String },
    #[error("synthetic database")]
    Synthetic(#[source] crate::garment::DbError),
}
