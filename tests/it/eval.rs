//! The evaluation: JSON shape of the report, and a quick run through the
//! studio and the real pipeline (a 128x96 scenario: a few seconds).

use fitmirror::eval::ablation::{FrameScore, Setting, aggregate};
use fitmirror::eval::cli::evaluate;
use fitmirror::eval::data::Scenario;
use fitmirror::eval::report::{EvalReport, REGION, markdown_table};

const KEYS: [&str; 5] = ["iou", "psnr", "placement_px", "flicker", "jump_rate"];

fn check_json(v: &serde_json::Value, rows: usize) {
    let ab = v["ablations"].as_array().expect("ablations is a list");
    assert_eq!(ab.len(), rows);
    for r in ab {
        assert!(r["setting"]["name"].is_string(), "{r}");
        for k in ["query", "transition"] {
            assert!(r["setting"][k].is_string(), "{k} in {r}");
        }
        assert!(r["setting"]["lookahead"].is_u64());
        for k in KEYS {
            let x = r[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{k} missing in {r}"));
            assert!(x.is_finite(), "{k} = {x}");
        }
    }
}

#[test]
fn report_json_has_the_required_keys() {
    let frames: Vec<FrameScore> = (0..30)
        .map(|i| FrameScore {
            frame: i,
            iou: 0.8,
            psnr: Some(25.0),
            placement_px: 1.5,
            flicker: (i > 0).then_some(0.25),
            jump: i == 10,
            ..FrameScore::default()
        })
        .collect();
    let rows: Vec<_> = Setting::all()
        .iter()
        .map(|s| aggregate(s, &frames, 30.0))
        .collect();
    assert!((rows[0].jump_rate - 1.0).abs() < 1e-9);
    let report = EvalReport {
        scenario: "test".into(),
        width: 64,
        height: 48,
        fps: 30,
        capture_frames: 0,
        shoppers: vec!["a".into()],
        frames_per_shopper: vec![30],
        region: REGION,
        ablations: rows,
        generate_s: 0.0,
        total_s: 0.0,
    };
    let v: serde_json::Value = serde_json::to_value(&report).unwrap();
    check_json(&v, Setting::all().len());
    assert!(markdown_table(&report.ablations).contains("| warp=off | motion | off |"));
}

#[test]
fn quick_eval_through_the_studio() {
    let dir = crate::util::tempdir();
    let all = Setting::all();
    let settings = [all[0].clone(), all[2].clone()];
    let report = evaluate(&Scenario::quick(), "quick", dir.path(), &settings).unwrap();
    let v = serde_json::to_value(&report).unwrap();
    check_json(&v, 2);
    for r in &report.ablations {
        assert!(
            r.frames_scored > 10,
            "{}: {} frames",
            r.setting.name,
            r.frames_scored
        );
        assert!(
            r.iou > 0.2 && r.iou <= 1.0,
            "{}: iou {}",
            r.setting.name,
            r.iou
        );
    }
    for f in [
        "table.md",
        "ablations.json",
        "per_frame.csv",
        "ablations.png",
        "lookahead.png",
        "lambda.png",
    ] {
        assert!(dir.path().join(f).is_file(), "{f}");
    }
}
