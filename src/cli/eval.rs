//! `fitmirror eval`: arguments and entry point.

use std::path::PathBuf;

use crate::eval::ablation::Setting;
use crate::eval::data::Scenario;
use crate::eval::report::{REGION, markdown_table, shopper_table};
use crate::eval::{EvalError, evaluate};

/// Arguments of `fitmirror eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A narrower evaluation instead of the garment one.
    #[command(subcommand)]
    pub what: Option<EvalWhat>,
    /// Print the JSON report (with its `ablations` rows) on stdout instead
    /// of the markdown table.
    #[arg(long)]
    pub json: bool,
    /// Output folder: cached studio data in `data/`, the table, JSON,
    /// per-frame CSV and plots at the top.
    #[arg(long, default_value = "eval-out")]
    pub out: PathBuf,
    /// A tiny scenario (128x96, one short shopper): a smoke test, not a
    /// measurement.
    #[arg(long)]
    pub quick: bool,
    /// Also copy the table and the plots into this folder (the
    /// documentation's figures: `--publish docs/evaluation`).
    #[arg(long)]
    pub publish: Option<PathBuf>,
}

/// Evaluations other than the garment one.
#[derive(Debug, clap::Subcommand)]
pub enum EvalWhat {
    /// The depth skeleton tracker against the studio's ground truth.
    Tracker(crate::eval::tracker::TrackerEvalArgs),
    /// The mirror on real skeleton recordings (../shared/data/kinect or the
    /// tracks given), scored without ground truth, with contact sheets.
    Real(crate::eval::real::RealArgs),
}

/// Entry point of `fitmirror eval`.
pub fn run(a: &EvalArgs) -> anyhow::Result<()> {
    match &a.what {
        Some(EvalWhat::Tracker(t)) => return crate::eval::tracker::run(t),
        Some(EvalWhat::Real(r)) => return crate::eval::real::run(r),
        None => {}
    }
    let (sc, name) = if a.quick {
        (Scenario::quick(), "quick")
    } else {
        (Scenario::full(), "full")
    };
    let report = evaluate(&sc, name, &a.out, &Setting::all())?;
    if let Some(dir) = &a.publish {
        std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
            path: dir.clone(),
            op: "create folder",
            source,
        })?;
        for f in crate::eval::report::PUBLISHED {
            let (from, to) = (a.out.join(f), dir.join(f));
            std::fs::copy(&from, &to).map_err(|source| EvalError::Io {
                path: to.clone(),
                op: "copy",
                source,
            })?;
        }
    }
    if a.json {
        crate::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        crate::out!("{}", markdown_table(&report.ablations));
        crate::out!(
            "\nPer shopper:\n\n{}",
            shopper_table(&report.per_shopper, &report.shoppers)
        );
        crate::outln!(
            "\nPSNR and flicker region: {REGION}.\n{} shoppers x {:?} frames, capture {} frames, {}x{} at {} fps; {:.1} s ({:.1} s generating). Files in {}.",
            report.shoppers.len(),
            report.frames_per_shopper,
            report.capture_frames,
            report.width,
            report.height,
            report.fps,
            report.total_s,
            report.generate_s,
            a.out.display()
        );
    }
    Ok(())
}
