//! Garment ingest from synthetic capture folders drawn here: keying
//! against known alpha, masks, the `db` commands, bad frames.

use std::path::Path;

use fitmirror::garment::format::{HEADER_LEN, SECTION_ENTRY_LEN, SectionEntry};
use fitmirror::garment::{GarmentDb, Matte};
use fitmirror::skeleton::Joint;
use fitmirror::transfer::{POSE_DIM, pose_vector};

use super::garment::{open, reseal, section_of, with_bytes, write_small};
use crate::util::tempdir;

use super::garment::synth::{self, SynthSpec, write_capture};
use fitmirror::garment::build::{BuildError, BuildInputs, BuildParams, FrameError, build};
use fitmirror::garment::key::{KeyParams, Source, key_frame};

fn inputs(dir: &Path, spec: &SynthSpec, out: &Path) -> BuildInputs {
    BuildInputs {
        frames_dir: dir.join("frames"),
        skeleton: dir.join("skeleton.csv"),
        masks_dir: None,
        out: out.to_path_buf(),
        name: "synthetic-shirt".into(),
        display_name: "Synthetic shirt".into(),
        intrinsics: Some(spec.intrinsics()),
        created_unix_s: 1_700_000_000,
    }
}

/// Mean absolute alpha error (0..1) over all pixels and over the edge band
/// (pixels whose true alpha is strictly between 0 and 1, or next to one).
fn alpha_errors(got: &[u8], truth: &[u8], w: usize) -> (f64, f64) {
    let n = truth.len();
    let h = n / w;
    let mut all = 0f64;
    let (mut edge, mut edge_n) = (0f64, 0usize);
    for i in 0..n {
        let e = (got[i] as f64 - truth[i] as f64).abs() / 255.0;
        all += e;
        let (x, y) = (i % w, i / w);
        let near_soft = (y.saturating_sub(1)..(y + 2).min(h)).any(|yy| {
            (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| {
                let t = truth[yy * w + xx];
                t != 0 && t != 255
            })
        });
        if near_soft {
            edge += e;
            edge_n += 1;
        }
    }
    (all / n as f64, edge / edge_n.max(1) as f64)
}

#[test]
fn keying_matches_known_alpha_with_soft_edges_and_spill() {
    for green in [false, true] {
        let spec = SynthSpec {
            width: 320,
            height: 240,
            green,
            ..SynthSpec::default()
        };
        let (mut worst_all, mut worst_edge) = (0f64, 0f64);
        let mut rim_err = 0f64;
        let mut rim_n = 0usize;
        let mut raw_rim = f64::INFINITY;
        for i in [0usize, 4, 9] {
            let s = synth::skeleton_at(i);
            let f = synth::draw(&spec, i, &s);
            let src = Source {
                width: spec.width,
                height: spec.height,
                channels: 3,
                data: &f.rgb,
            };
            let k = key_frame(&src, &KeyParams::default()).unwrap();
            let got: Vec<u8> = k.image.data.chunks_exact(4).map(|p| p[3]).collect();
            let (all, edge) = alpha_errors(&got, &f.alpha, spec.width as usize);
            worst_all = worst_all.max(all);
            worst_edge = worst_edge.max(edge);
            // Spill: on the opaque rim (3 px inside the edge, where the
            // drawing adds up to `spill` of the backdrop's key channel) the
            // key channel must come back close to the garment's own.
            let kc = if green { 1 } else { 2 };
            let w = spec.width as usize;
            let (mut raw_err, mut raw_n) = (0f64, 0usize);
            for (i, px) in k.image.data.chunks_exact(4).enumerate() {
                let (x, y) = (i % w, i / w);
                let rim = f.alpha[i] == 255
                    && (y.saturating_sub(3)..(y + 4).min(spec.height as usize)).any(|yy| {
                        (x.saturating_sub(3)..(x + 4).min(w)).any(|xx| f.alpha[yy * w + xx] < 255)
                    });
                if rim && px[3] == 255 {
                    rim_err += (px[kc] as f64 - f.clean[i * 3 + kc] as f64).abs();
                    rim_n += 1;
                    raw_err += (f.rgb[i * 3 + kc] as f64 - f.clean[i * 3 + kc] as f64).abs();
                    raw_n += 1;
                }
            }
            raw_rim = raw_rim.min(raw_err / raw_n.max(1) as f64);
            eprintln!(
                "  frame {i}: key-channel error on the opaque rim {:.1} levels before keying, {:.1} after",
                raw_err / raw_n.max(1) as f64,
                rim_err / rim_n.max(1) as f64
            );
        }
        let spill_left = rim_err / rim_n.max(1) as f64;
        eprintln!(
            "keying ({}): alpha MAE {worst_all:.4} overall, {worst_edge:.4} on edges; \
             key-channel error on the opaque rim {spill_left:.2} levels",
            if green { "green" } else { "blue" }
        );
        // Stated bounds: overall MAE under 0.004, edge-band MAE under 0.08,
        // mean key-channel error on the opaque rim under 3 levels (the
        // drawn spill puts it above 4 before keying).
        assert!(rim_n > 100, "rim too small to measure: {rim_n}");
        assert!(
            raw_rim > 4.0,
            "the test frames have too little spill: {raw_rim}"
        );
        assert!(worst_all < 0.004, "overall alpha MAE {worst_all}");
        assert!(worst_edge < 0.08, "edge alpha MAE {worst_edge}");
        assert!(spill_left < 3.0, "spill left {spill_left}");
    }
}

#[test]
fn ingest_with_masks_round_trips_pixels_skeletons_clips_features() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec::default();
    let track = write_capture(&cap, &spec);
    // Masks = the exact alpha, so the expected pixels are known exactly.
    let masks = cap.join("masks");
    std::fs::create_dir_all(&masks).unwrap();
    for e in std::fs::read_dir(cap.join("alpha")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, masks.join(p.file_name().unwrap())).unwrap();
    }
    let out = dir.path().join("m.garment");
    let mut inp = inputs(&cap, &spec, &out);
    inp.masks_dir = Some(masks.clone());
    let params = BuildParams {
        jobs: 2,
        ..BuildParams::default()
    };
    let report = build(&inp, &params, false).expect("build");
    assert!(report.skipped.is_empty());
    assert_eq!(report.summary.frames as usize, spec.frames);
    let db = open(&out).unwrap();
    assert_eq!(db.len(), spec.frames);
    assert_eq!(db.matte(), Matte::Masks);
    assert_eq!(db.clip_count(), spec.frames.div_ceil(spec.clip_len) as u32);
    assert_eq!(db.display_name(), "Synthetic shirt");
    let k = spec.intrinsics();
    let view = db.view();
    let mut pv = [0f32; POSE_DIM];
    for i in 0..spec.frames {
        let f = db.frame(i as u32).unwrap();
        assert_eq!(f.skeleton, track.frames[i], "frame {i}");
        assert_eq!(f.clip, track.clips[i]);
        assert_eq!(f.index_in_clip as usize, i % spec.clip_len);
        pose_vector(&track.frames[i], &mut pv);
        assert_eq!(view.pose_of(i), &pv[..]);
        for (j, p) in f.skeleton.joints.iter().enumerate() {
            let uv = k.project(*p).unwrap();
            assert!((uv[0] - f.joints_2d[j][0]).abs() < 1e-3);
            assert!((uv[1] - f.joints_2d[j][1]).abs() < 1e-3);
        }
        // Pixels: premultiplied capture colour times the mask, within
        // rounding; everything outside the crop has zero alpha.
        let rgb = image::open(cap.join(format!("frames/{i:06}.png")))
            .unwrap()
            .into_rgb8();
        let m = image::open(masks.join(format!("{i:06}.png")))
            .unwrap()
            .into_luma8();
        let (ox, oy) = (f.origin[0] as u32, f.origin[1] as u32);
        let mut inside = 0u64;
        for y in 0..spec.height {
            for x in 0..spec.width {
                let a = m.get_pixel(x, y).0[0];
                let in_crop =
                    x >= ox && y >= oy && x < ox + f.pixels.width && y < oy + f.pixels.height;
                if !in_crop {
                    assert_eq!(a, 0, "frame {i}: garment at ({x}, {y}) outside the crop");
                    continue;
                }
                let o = ((y - oy) as usize) * f.pixels.stride + ((x - ox) as usize) * 4;
                let got = &f.pixels.data[o..o + 4];
                assert_eq!(got[3], a);
                let c = rgb.get_pixel(x, y).0;
                for ch in 0..3 {
                    let want = c[ch] as f32 * a as f32 / 255.0;
                    assert!((got[ch] as f32 - want).abs() <= 1.0, "frame {i} ({x},{y})");
                }
                inside += u64::from(a > 0);
            }
        }
        assert!(inside > 500, "frame {i}: garment too small ({inside} px)");
    }
    db.verify().unwrap();
}

fn bin(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(crate::util::fitmirror_bin())
        .args(args)
        .output()
        .expect("run fitmirror")
}

#[test]
fn cli_builds_inspects_and_verifies_a_keyed_capture() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec {
        width: 320,
        height: 240,
        frames: 10,
        ..SynthSpec::default()
    };
    write_capture(&cap, &spec);
    let out = dir.path().join("shirt.garment");
    let o = bin(&[
        "db".as_ref(),
        "build".as_ref(),
        "--capture".as_ref(),
        cap.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--jobs".as_ref(),
        "2".as_ref(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("10 frames") && stdout.contains("key blue"),
        "{stdout}"
    );

    // The keyed matte against the exact alpha, through the file.
    let db = open(&out).unwrap();
    assert_eq!(db.name(), "synthetic-shirt");
    assert_eq!(db.matte(), Matte::Blue);
    let (mut err, mut n) = (0f64, 0usize);
    for i in 0..db.len() {
        let f = db.frame(i as u32).unwrap();
        let truth = image::open(cap.join(format!("alpha/{i:06}.png")))
            .unwrap()
            .into_luma8();
        for (x, y, t) in truth.enumerate_pixels() {
            let (cx, cy) = (x as i32 - f.origin[0], y as i32 - f.origin[1]);
            let a = if cx >= 0
                && cy >= 0
                && (cx as u32) < f.pixels.width
                && (cy as u32) < f.pixels.height
            {
                f.pixels.data[cy as usize * f.pixels.stride + cx as usize * 4 + 3]
            } else {
                0
            };
            err += (a as f64 - t.0[0] as f64).abs() / 255.0;
            n += 1;
        }
    }
    assert!(err / (n as f64) < 0.01, "alpha MAE {}", err / n as f64);
    drop(db);

    let sheet = dir.path().join("sheet.png");
    let o = bin(&[
        "db".as_ref(),
        "inspect".as_ref(),
        out.as_os_str(),
        "--sheet".as_ref(),
        sheet.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("10 in 2 clips") && stdout.contains("PCA 60 -> 16"),
        "{stdout}"
    );
    let img = image::open(&sheet).unwrap();
    assert!(img.width() > 400 && img.height() > 200);

    let o = bin(&["db".as_ref(), "verify".as_ref(), out.as_os_str()]);
    assert!(o.status.success());
    // Damage frame 6's pixels: verify fails and names the frame.
    let bad = with_bytes(&out, &dir.path().join("bad.garment"), |b| {
        let px = section_of(b, 5);
        let frames = section_of(b, 1);
        let rec = &b[frames.offset as usize + 512 * 6..];
        let off = u64::from_le_bytes(rec[32..40].try_into().unwrap());
        b[(px.offset + off) as usize + 40] ^= 0x55;
    });
    let o = bin(&[
        "db".as_ref(),
        "verify".as_ref(),
        out.as_os_str(),
        bad.as_os_str(),
    ]);
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(o.status.code(), Some(2), "{all}");
    assert!(
        all.contains("bad.garment: frame 6: pixel checksum mismatch"),
        "{all}"
    );
    assert!(all.contains("shirt.garment: ok"), "{all}");
}

#[test]
fn bad_input_names_the_frame_and_skip_bad_builds_the_rest() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec {
        frames: 12,
        clip_len: 6,
        write_alpha: false,
        ..SynthSpec::default()
    };
    write_capture(&cap, &spec);
    let out = dir.path().join("x.garment");
    let run = |skip_bad: bool| {
        let params = BuildParams {
            skip_bad,
            jobs: 2,
            ..BuildParams::default()
        };
        build(&inputs(&cap, &spec, &out), &params, false)
    };
    let frame_err = |r: Result<_, BuildError>| match r {
        Err(BuildError::Frame { index, source, .. }) => (index, source),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("bad input was accepted"),
    };
    let frames = cap.join("frames");
    // Missing frame 3.
    let f3 = frames.join("000003.png");
    let keep = std::fs::read(&f3).unwrap();
    std::fs::remove_file(&f3).unwrap();
    let (i, e) = frame_err(run(false));
    assert_eq!(i, 3);
    assert!(matches!(e, FrameError::NoImage), "{e}");
    // Unreadable frame 3.
    std::fs::write(&f3, b"not a png").unwrap();
    let (i, e) = frame_err(run(false));
    assert!(i == 3 && matches!(e, FrameError::Read(_)), "{i} {e}");
    std::fs::write(&f3, &keep).unwrap();
    // Wrong size frame 5.
    let f5 = frames.join("000005.png");
    let keep5 = std::fs::read(&f5).unwrap();
    image::RgbImage::new(10, 10).save(&f5).unwrap();
    let (i, e) = frame_err(run(false));
    assert!(
        i == 5 && matches!(e, FrameError::Size { got_w: 10, .. }),
        "{i} {e}"
    );
    // Non-finite joint in frame 8's row.
    let csv_path = cap.join("skeleton.csv");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
    let fields: Vec<&str> = lines[9].split(',').collect();
    let mut fields: Vec<String> = fields.iter().map(|s| s.to_string()).collect();
    fields[2 + 4 * Joint::ElbowLeft.index()] = "nan".into();
    lines[9] = fields.join(",");
    std::fs::write(&csv_path, lines.join("\n") + "\n").unwrap();
    // Frame 5 is still the wrong size: the first bad frame is named.
    let (i, _) = frame_err(run(false));
    assert_eq!(i, 5);
    std::fs::write(&f5, &keep5).unwrap();
    let (i, e) = frame_err(run(false));
    assert_eq!(i, 8);
    match &e {
        FrameError::NonFinite { joint, line, .. } => {
            assert_eq!((*joint, *line), ("ElbowLeft", 10));
        }
        other => panic!("{other}"),
    }
    // An extra frame without a skeleton row.
    std::fs::copy(frames.join("000000.png"), frames.join("000012.png")).unwrap();
    // skip-bad: frames 3 (unreadable), 8 (NaN), 12 (no row) are left out.
    std::fs::write(&f3, b"not a png").unwrap();
    let report = run(true).expect("skip-bad build");
    let skipped: Vec<usize> = report.skipped.iter().map(|s| s.index).collect();
    assert_eq!(skipped, vec![3, 8, 12]);
    assert!(matches!(
        report.skipped[2].error,
        FrameError::NoSkeleton { rows: 12 }
    ));
    let db = open(&out).unwrap();
    assert_eq!(db.len(), 10);
    let v = db.view();
    // A dropped frame splits its clip: the frames after it start a new
    // clip (fresh ids 2 and 3, above the track's 0 and 1) at index 0.
    assert_eq!(v.index_in_clip, &[0, 1, 2, 0, 1, 0, 1, 0, 1, 2]);
    assert_eq!(v.clip, &[0, 0, 0, 2, 2, 1, 1, 3, 3, 3]);
    assert_eq!(db.source_frame(3), Some(4));
    db.verify().unwrap();
    assert_eq!(v.clip_break(), None);
    // The mirror opens it, and shows its frames to a shopper.
    assert_skip_bad_database_plays(&db);
    // Without skip-bad the count mismatch alone is an error naming frame 12.
    std::fs::write(&f3, &keep).unwrap();
    std::fs::write(&csv_path, &csv).unwrap();
    let (i, e) = frame_err(run(false));
    assert!(
        i == 12 && matches!(e, FrameError::NoSkeleton { .. }),
        "{i} {e}"
    );
}

/// The engine (what the mirror builds on a garment) accepts `db` and picks
/// a frame for each of a few shopper poses.
fn assert_skip_bad_database_plays(db: &GarmentDb) {
    use fitmirror::transfer::{Engine, FeatureMode, TransferParams};
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        let params = TransferParams {
            mode,
            ..TransferParams::default()
        };
        let mut e = Engine::new(db.view(), &params, None).expect("the engine opens it");
        let mut decided = 0;
        for t in 0..40 {
            let s = db.frame((t % db.len()) as u32).expect("frame").skeleton;
            decided += e.push(db.view(), &s).map_or(0, |_| 1);
        }
        assert!(decided > 0, "{mode:?}: no decision");
    }
}

/// Regression: `db build --skip-bad` on a capture with a bad frame wrote a
/// database with a gap in `index_in_clip` that `db verify` accepted and the
/// mirror refused ("database clip structure is broken at frame 364").
/// A database whose indices skip is now refused at open and by `verify`,
/// with the engine's rule.
#[test]
fn a_database_with_an_index_gap_is_refused_like_the_mirror_refuses_it() {
    let dir = tempdir();
    let w = write_small(dir.path(), 8, 0);
    let mut b = std::fs::read(&w.path).unwrap();
    // index_in_clip of frame 2 (clips of 4: 0 1 2 3 | 0 1 2 3) becomes 3,
    // in its section and its record.
    let n = u32::from_le_bytes(b[80..84].try_into().unwrap()) as usize;
    let mut frames_at = 0;
    for i in 0..n {
        let e = SectionEntry::decode(&b[HEADER_LEN + i * SECTION_ENTRY_LEN..]);
        match e.kind {
            1 => frames_at = e.offset as usize,
            4 => b[e.offset as usize + 8..e.offset as usize + 12]
                .copy_from_slice(&3u32.to_le_bytes()),
            _ => {}
        }
    }
    let rec = frames_at + 2 * fitmirror::garment::format::FRAME_RECORD_LEN;
    b[rec + 4..rec + 8].copy_from_slice(&3u32.to_le_bytes());
    reseal(&mut b);
    std::fs::write(&w.path, &b).unwrap();
    let err = open(&w.path).expect_err("a gap must be refused");
    assert_eq!(err.frame(), Some(2), "{err}");
    assert!(
        err.to_string().contains(fitmirror::transfer::CLIP_RULE),
        "{err}"
    );
}
