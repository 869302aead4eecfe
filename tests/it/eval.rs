//! The evaluation: JSON shape of the report, and a quick run through the
//! studio and the real pipeline (a 128x96 scenario: a few seconds).

use fitmirror::eval::ablation::{FrameScore, Setting, SettingRun, aggregate};
use fitmirror::eval::data::Scenario;
use fitmirror::eval::evaluate;
use fitmirror::eval::report::{EvalReport, REGION, markdown_table, per_shopper, shopper_table};

const KEYS: [&str; 5] = ["iou", "psnr", "placement_px", "flicker", "jump_rate"];

fn check_json(v: &serde_json::Value, rows: usize) {
    let ab = v["ablations"].as_array().expect("ablations is a list");
    let per = v["per_shopper"].as_array().expect("per_shopper is a list");
    assert!(per.len() >= rows, "a row per setting and shopper");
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
    let runs: Vec<SettingRun> = rows
        .iter()
        .map(|r| SettingRun {
            row: r.clone(),
            frames: frames.iter().map(|f| ("a".to_string(), *f)).collect(),
        })
        .collect();
    let shoppers = vec!["a".to_string()];
    let per = per_shopper(&runs, &shoppers, 30.0);
    assert_eq!(per.len(), rows.len());
    assert!(
        per.iter()
            .all(|r| (r.iou - 0.8).abs() < 1e-9 && r.frames_scored == 30)
    );
    let table = shopper_table(&per, &shoppers);
    assert!(table.contains("| default | 0.8000 | 1.00 |"), "{table}");
    let report = EvalReport {
        per_shopper: per,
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

#[test]
fn eval_real_scores_real_recordings_and_draws_sheets() {
    let Some(dir) = crate::util::shared_data("kinect/precog16") else {
        return;
    };
    let tracks: Vec<std::path::PathBuf> = ["Seq1_1.csv", "Seq4_5.csv"]
        .iter()
        .map(|t| dir.join(t))
        .collect();
    let tmp = crate::util::tempdir();
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let prep = fitmirror::eval::data::prepare(&Scenario::quick(), &data).unwrap();
    // A 320x240 camera (the Kinect's intrinsics halved) with the quick
    // scenario's garment.
    let text = format!(
        "[garments]\nfiles = [{:?}]\n[camera]\nsource = \"neutral\"\nwidth = 320\nheight = 240\n\
         [camera.intrinsics]\nwidth = 320\nheight = 240\nfx = 262.5\nfy = 262.5\ncx = 159.5\ncy = 119.5\n\
         [skeleton]\nsource = \"udp\"\n[display]\nkind = \"none\"\n",
        prep.db_path.display().to_string()
    );
    let (mut cfg, _) =
        fitmirror::config::Config::from_str(&text, &tmp.path().join("real.toml")).unwrap();
    cfg.garment_files = vec![prep.db_path.clone()];
    let out = tmp.path().join("real");
    let report = fitmirror::eval::real::evaluate(&cfg, &tracks, &out, 4).unwrap();
    assert_eq!(report.tracks.len(), 2);
    let all = report.overall.last().unwrap();
    eprintln!(
        "eval real (quick garment): good {:.3}, coverage {:.3}, spill {:.3}, yaw within 20 {:.3}, scale step p99 {:.4}, folds {} / {}",
        all.good_share(),
        all.coverage_mean,
        all.spill_mean,
        all.yaw_within_20,
        all.scale_step_p99,
        all.folds_mended,
        all.folds_left
    );
    assert!(all.garment_frames > 300, "{}", all.garment_frames);
    // What the mirror guarantees whatever the garment: no fold on screen,
    // a steady scale, the facing rule.
    assert_eq!(all.folds_left, 0);
    assert!(all.scale_step_p99 <= 0.03, "{}", all.scale_step_p99);
    assert!(all.yaw_within_20 >= 0.95, "{}", all.yaw_within_20);
    // And a garment on the torso, not beside it.
    assert!(all.coverage_mean >= 0.8, "{}", all.coverage_mean);
    assert!(all.spill_mean <= 0.1, "{}", all.spill_mean);
    for t in ["Seq1_1", "Seq4_5"] {
        let sheet = out.join(format!(
            "sheet-{}-{t}.png",
            prep.db_path.file_stem().unwrap().to_string_lossy()
        ));
        let img = image::open(&sheet).unwrap();
        assert_eq!((img.width(), img.height()), (4 * 240, 320));
    }
    assert!(out.join("report.json").is_file());
}
