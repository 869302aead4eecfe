//! What `fitmirror eval` writes: the markdown table, the JSON object, the
//! per-frame CSV and the PNG plots. Pure formatting of measured rows.

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::EvalError;
use super::ablation::{Row, SettingRun, transition_str};
use super::plot;

/// The JSON document of one evaluation.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// "full" or "quick".
    pub scenario: String,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    pub capture_frames: usize,
    pub shoppers: Vec<String>,
    pub frames_per_shopper: Vec<usize>,
    /// How PSNR and flicker regions are defined.
    pub region: &'static str,
    pub ablations: Vec<Row>,
    /// Every setting's row per shopper.
    pub per_shopper: Vec<ShopperRow>,
    /// Seconds spent rendering studio data (0 when cached).
    pub generate_s: f64,
    /// Seconds of the whole run.
    pub total_s: f64,
}

/// One setting's figures on one shopper.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ShopperRow {
    pub setting: String,
    pub shopper: String,
    pub iou: f64,
    pub jump_rate: f64,
    pub frames_scored: usize,
}

/// The per-shopper rows of every run, in run order then shopper order.
pub fn per_shopper(runs: &[SettingRun], shoppers: &[String], fps: f64) -> Vec<ShopperRow> {
    let mut out = Vec::new();
    for r in runs {
        for sh in shoppers {
            let frames: Vec<_> = r
                .frames
                .iter()
                .filter(|(n, _)| n == sh)
                .map(|(_, f)| *f)
                .collect();
            let row = super::ablation::aggregate(&r.row.setting, &frames, fps);
            out.push(ShopperRow {
                setting: r.row.setting.name.clone(),
                shopper: sh.clone(),
                iou: row.iou,
                jump_rate: row.jump_rate,
                frames_scored: row.frames_scored,
            });
        }
    }
    out
}

/// The markdown table of IoU (and jumps per second) per setting and
/// shopper.
pub fn shopper_table(rows: &[ShopperRow], shoppers: &[String]) -> String {
    let mut s = String::from("| setting |");
    for sh in shoppers {
        let _ = write!(s, " {sh} IoU | jumps/s |");
    }
    s.push('\n');
    s.push_str("|---|");
    for _ in shoppers {
        s.push_str("---|---|");
    }
    s.push('\n');
    let mut settings: Vec<&str> = Vec::new();
    for r in rows {
        if !settings.contains(&r.setting.as_str()) {
            settings.push(&r.setting);
        }
    }
    for st in settings {
        let _ = write!(s, "| {st} |");
        for sh in shoppers {
            match rows.iter().find(|r| r.setting == st && &r.shopper == sh) {
                Some(r) => {
                    let _ = write!(s, " {:.4} | {:.2} |", r.iou, r.jump_rate);
                }
                None => s.push_str(" | |"),
            }
        }
        s.push('\n');
    }
    s
}

/// The files `eval --publish DIR` copies.
pub const PUBLISHED: [&str; 6] = [
    "table.md",
    "ablations.json",
    "ablations.png",
    "iou_per_frame.png",
    "lookahead.png",
    "lambda.png",
];

/// The region definition, stated in every output.
pub const REGION: &str =
    "union of the output's and the ground truth's garment masks (alpha >= 128)";

fn finite(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// The markdown table of the rows.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut s = String::new();
    s.push_str("| setting | query | warp | transition | M | lambda | IoU | PSNR dB | placement px | flicker | jumps/s | in transition | latency ms (M) | frame ms |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let st = &r.setting;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {:.4} | {:.2} | {:.2} | {:+.3} | {:.2} | {:.1}% | {:.0} | {:.2} |",
            st.name,
            match st.query {
                crate::transfer::FeatureMode::Pose => "pose",
                crate::transfer::FeatureMode::Motion => "motion",
            },
            if st.warp { "on" } else { "off" },
            transition_str(st.transition),
            st.lookahead,
            st.lambda,
            r.iou,
            r.psnr,
            r.placement_px,
            r.flicker,
            r.jump_rate,
            100.0 * r.transition_share,
            r.lookahead_latency_ms,
            r.frame_ms
        );
    }
    s
}

fn io<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(std::io::Error) -> EvalError + 'a {
    move |source| EvalError::Io {
        path: path.to_path_buf(),
        op,
        source,
    }
}

/// Writes `table.md`, `ablations.json`, `per_frame.csv`, `ablations.png`,
/// `iou_per_frame.png`, `lookahead.png` and `lambda.png` into `dir`.
pub fn write_all(dir: &Path, report: &EvalReport, runs: &[SettingRun]) -> Result<(), EvalError> {
    let md = dir.join("table.md");
    let text = format!(
        "{}\nPer shopper:\n\n{}",
        markdown_table(&report.ablations),
        shopper_table(&report.per_shopper, &report.shoppers)
    );
    std::fs::write(&md, text).map_err(io(&md, "write"))?;
    let js = dir.join("ablations.json");
    let text = serde_json::to_string_pretty(report).expect("rows serialise");
    std::fs::write(&js, text).map_err(io(&js, "write"))?;
    let csv = dir.join("per_frame.csv");
    let mut s = String::from(
        "setting,shopper,frame,iou,psnr,placement_px,flicker,jump,transition,frame_ms\n",
    );
    for r in runs {
        for (sh, f) in &r.frames {
            let _ = writeln!(
                s,
                "{},{},{},{:.5},{},{:.3},{},{},{},{:.3}",
                r.row.setting.name,
                sh,
                f.frame,
                f.iou,
                f.psnr.map(|v| format!("{v:.3}")).unwrap_or_default(),
                f.placement_px,
                f.flicker.map(|v| format!("{v:.4}")).unwrap_or_default(),
                f.jump as u8,
                f.transition as u8,
                f.frame_ms
            );
        }
    }
    std::fs::write(&csv, s).map_err(io(&csv, "write"))?;

    let rows = &report.ablations;
    let labels: Vec<String> = rows.iter().map(|r| r.setting.name.clone()).collect();
    let col = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| finite(f(r))).collect::<Vec<_>>();
    plot::bar_panels(
        &dir.join("ablations.png"),
        &labels,
        &[
            ("IoU (higher better)", col(&|r| r.iou)),
            ("PSNR dB (higher)", col(&|r| r.psnr)),
            ("placement px (lower)", col(&|r| r.placement_px)),
            ("flicker (closer to 0)", col(&|r| r.flicker)),
            ("jumps/s", col(&|r| r.jump_rate)),
        ],
    )?;
    // IoU over time for the query and warp ablations, first shopper.
    let first = report.shoppers.first().cloned().unwrap_or_default();
    let pick = ["default", "query=pose", "warp=off", "lambda=10"];
    let series: Vec<(&str, Vec<[f64; 2]>)> = pick
        .iter()
        .filter_map(|name| {
            runs.iter().find(|r| r.row.setting.name == *name).map(|r| {
                (
                    *name,
                    r.frames
                        .iter()
                        .filter(|(sh, _)| *sh == first)
                        .map(|(_, f)| [f.frame as f64, f.iou])
                        .collect(),
                )
            })
        })
        .collect();
    plot::lines(
        &dir.join("iou_per_frame.png"),
        &format!("garment-mask IoU per frame ({first})"),
        "frame",
        &series,
    )?;
    // Look-ahead: what the latency buys in garment-mask IoU.
    let mut la: Vec<&Row> = rows
        .iter()
        .filter(|r| r.setting.name.starts_with("M=") || r.setting.name == "default")
        .collect();
    la.sort_by_key(|r| r.setting.lookahead);
    plot::lines(
        &dir.join("lookahead.png"),
        "look-ahead M = 0, 2, 5, 10: mean garment-mask IoU against latency",
        "latency ms (M / 30 fps)",
        &[(
            "IoU",
            la.iter().map(|r| [r.lookahead_latency_ms, r.iou]).collect(),
        )],
    )?;
    // Smoothness against accuracy: the lambda sweeps of both queries.
    let sweep = |pose: bool| -> Vec<[f64; 2]> {
        let mut v: Vec<[f64; 2]> = rows
            .iter()
            .filter(|r| {
                let n = &r.setting.name;
                let is_pose = r.setting.query == crate::transfer::FeatureMode::Pose;
                is_pose == pose && (n.contains("lambda=") || n == "default" || n == "query=pose")
            })
            .map(|r| [r.jump_rate, r.iou])
            .collect();
        v.sort_by(|a, b| a[0].total_cmp(&b[0]));
        v
    };
    plot::lines(
        &dir.join("lambda.png"),
        "lambda sweep (0, 10, 100, 1000): IoU against jumps per second",
        "jumps/s",
        &[("motion query", sweep(false)), ("pose query", sweep(true))],
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::ablation::{Setting, aggregate};

    #[test]
    fn table_has_one_line_per_row() {
        let rows: Vec<Row> = Setting::all()
            .iter()
            .map(|s| aggregate(s, &[], 30.0))
            .collect();
        let t = markdown_table(&rows);
        assert_eq!(t.lines().count(), rows.len() + 2);
        assert!(t.contains("| query=pose | pose | on | flow | 10 |"));
    }
}
