//! Evaluation: how close the mirror's output comes to ground truth rendered
//! by the studio, and what each component buys (`fitmirror eval`), the
//! depth tracker's evaluation ([`tracker`], [`tracker_mirror`]), the demo's
//! material ([`demo`]) and the whole-pipeline benchmark (`fitmirror bench`).
//!
//! [`data`] renders and caches the studio material, [`ablation`] runs the
//! real kiosk pipeline once per setting and scores every shown frame with
//! [`metrics`], [`report`] writes the table, the JSON and the plots
//! ([`plot`]). Nothing here is on the kiosk's frame path; it may allocate
//! freely. It never writes outside the output folder it is given.

pub mod ablation;
pub mod bench;
pub mod data;
pub mod demo;
pub mod metrics;
pub mod plot;
pub mod real;
pub mod report;
pub mod tracker;
pub mod tracker_mirror;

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

/// Runs the evaluation of `sc` into `out` with `settings`; returns the
/// report (also written to `out`).
pub fn evaluate(
    sc: &data::Scenario,
    name: &str,
    out: &std::path::Path,
    settings: &[ablation::Setting],
) -> Result<report::EvalReport, EvalError> {
    let t0 = std::time::Instant::now();
    let data = out.join("data");
    std::fs::create_dir_all(&data).map_err(|source| EvalError::Io {
        path: data.clone(),
        op: "create folder",
        source,
    })?;
    // The pipeline's configuration names the database by absolute path.
    let data = data.canonicalize().map_err(|source| EvalError::Io {
        path: data.clone(),
        op: "resolve path",
        source,
    })?;
    let prep = data::prepare(sc, &data)?;
    let runs = ablation::run_all(sc, &prep, settings)?;
    let shoppers: Vec<String> = prep.shoppers.iter().map(|s| s.name.clone()).collect();
    let report = report::EvalReport {
        per_shopper: report::per_shopper(&runs, &shoppers, sc.fps as f64),
        scenario: name.to_string(),
        width: sc.width,
        height: sc.height,
        fps: sc.fps,
        capture_frames: prep.capture_frames,
        shoppers,
        frames_per_shopper: prep.shoppers.iter().map(|s| s.frames.len()).collect(),
        region: report::REGION,
        ablations: runs.iter().map(|r| r.row.clone()).collect(),
        generate_s: prep.generate_s,
        total_s: t0.elapsed().as_secs_f64(),
    };
    report::write_all(out, &report, &runs)?;
    Ok(report)
}
