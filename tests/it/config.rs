//! `check-config` as a technician runs it.

use std::process::Command;

use crate::util::{fitmirror_bin, tempdir};

/// A folder holding one valid garment, for configurations that must pass
/// the garment-set check.
fn garments_in(dir: &std::path::Path) -> std::path::PathBuf {
    let g = dir.join("garments");
    std::fs::create_dir_all(&g).unwrap();
    super::reliability::write_garment(&g.join("g.garment"), "g", 3);
    g
}

/// `text` with `[garments] dir` pointing at `garments` (the line replaced,
/// or the table appended, so that line numbers before it do not move).
fn with_garments(text: &str, garments: &std::path::Path) -> String {
    let dir_line = format!("dir = \"{}\"", garments.display());
    let mut out = String::new();
    let mut in_garments = false;
    let mut done = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('[') {
            in_garments = t.starts_with("[garments]");
        }
        if in_garments && !done && t.starts_with("dir") {
            out.push_str(&dir_line);
            done = true;
        } else {
            out.push_str(line);
        }
        out.push('\n');
    }
    if !done && !text.contains("[garments]") {
        out.push_str(&format!("\n[garments]\n{dir_line}\n"));
    }
    out
}

fn check(text: &str) -> (i32, String) {
    let dir = tempdir();
    let f = dir.path().join("fitmirror.toml");
    // Files that parse get a valid garment folder, so that the garment-set
    // check (tested in `reliability`) stays out of the way.
    let text = if toml::from_str::<toml::Value>(text).is_ok() {
        with_garments(text, &garments_in(dir.path()))
    } else {
        text.to_string()
    };
    std::fs::write(&f, text).unwrap();
    let out = Command::new(fitmirror_bin())
        .arg("check-config")
        .arg(&f)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).replace(&*f.to_string_lossy(), "F");
    (out.status.code().unwrap_or(-1), stderr)
}

#[test]
fn every_shipped_config_passes() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut n = 0;
    let tmp = tempdir();
    let garments = garments_in(tmp.path());
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            // The shipped files name the kiosk's garment folder: check them
            // against one that holds a garment, in the same folder (for
            // relative paths).
            let copy = dir.join(format!(
                ".check-{}",
                p.file_name().unwrap().to_string_lossy()
            ));
            let text = with_garments(&std::fs::read_to_string(&p).unwrap(), &garments);
            std::fs::write(&copy, text).unwrap();
            let out = Command::new(fitmirror_bin())
                .arg("check-config")
                .arg(&copy)
                .output()
                .unwrap();
            std::fs::remove_file(&copy).unwrap();
            assert!(
                out.status.success(),
                "{}: {}",
                p.display(),
                String::from_utf8_lossy(&out.stderr)
            );
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn the_documented_file_holds_every_default() {
    // Parsing the documented file must give exactly the built-in defaults.
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/fitmirror.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let documented: fitmirror::config::RawConfig = toml::from_str(&text).unwrap();
    let defaults = fitmirror::config::RawConfig::default();
    assert_eq!(
        format!("{documented:#?}"),
        format!("{defaults:#?}"),
        "config/fitmirror.toml and the built-in defaults differ"
    );
}

#[test]
fn broken_files_report_their_line() {
    let cases: &[(&str, &str)] = &[
        ("[kiosk]\nfps = 30.0\n\n[kiosk.nested]\n", "F:4:"),
        ("[kiosk]\nfps = \"thirty\"\n", "F:2:"),
        ("[kiosk]\nframes_per_second = 30\n", "F:2:1: unknown field"),
        (
            "[engagement]\nmin_distance_m = 2.0\nmax_distance_m = 1.0\n",
            "F:3:1: engagement.max_distance_m",
        ),
        ("[display]\nrotation = 45\n", "F:2:1: display.rotation"),
        ("[display]\nkind = \"png\"\n", "F:1:"),
        (
            "[skeleton]\nsource = \"replay\"\nreplay_track = \"missing.csv\"\n",
            "F:3:1: skeleton.replay_track",
        ),
        (
            "[garments]\nfiles = [\"a.garment\"]\n",
            "F:2:10: garments.files.0",
        ),
        ("[filter]\ncorrection = -1\n", "F:2:1: filter.correction"),
        ("[logging]\nlevel = \"loud\"\n", "F:2:1: logging.level"),
        ("kiosk = [\n", "F:2:1: invalid array; expected `]`"),
    ];
    for (text, want) in cases {
        let (code, err) = check(text);
        assert_eq!(code, 1, "{text:?}: {err}");
        assert!(err.contains(want), "{text:?}: expected {want:?} in {err:?}");
    }
    let (code, err) = check("[camera]\ndevice = \"/dev/does-not-exist\"\n");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("warning: camera.device"), "{err}");
}

/// Issue 18, items 3 and 6: every string drawn and every count has a bound,
/// and a multicast feed address is refused before the daemon fails to bind.
#[test]
fn strings_counts_and_feed_addresses_are_bounded() {
    let long = "x".repeat(1_000_000);
    let many_files: Vec<String> = (0..300).map(|i| format!("\"g{i}.garment\"")).collect();
    let cases: Vec<(String, &str)> = vec![
        (
            format!("[kiosk]\nattract_text = \"{long}\"\n"),
            "F:2:1: kiosk.attract_text: 1000000 characters, at most 200",
        ),
        (
            "[kiosk]\nfault_text = \"a\\u0007b\"\n".to_string(),
            "F:2:1: kiosk.fault_text: control character",
        ),
        (
            "[kiosk]\nattract_text = \"1\\n2\\n3\\n4\\n5\"\n".to_string(),
            "F:2:1: kiosk.attract_text: more than 4 lines",
        ),
        (
            format!("[garments]\nfiles = [{}]\n", many_files.join(", ")),
            "F:2:1: garments.files: 300 entries, at most 256",
        ),
        (
            "[skeleton]\nudp_listen = \"239.1.2.3:7150\"\n".to_string(),
            "F:2:1: skeleton.udp_listen: 239.1.2.3:7150: multicast addresses are not supported",
        ),
        (
            "[skeleton]\nudp_listen = \"[ff02::1]:7150\"\n".to_string(),
            "F:2:1: skeleton.udp_listen: [ff02::1]:7150: multicast",
        ),
        (
            "[skeleton]\nudp_allow = [\"127.0.0.1\", \"10.0.0.0/40\"]\n".to_string(),
            "F:2:27: skeleton.udp_allow.1: `10.0.0.0/40`: prefix length",
        ),
        (
            "[skeleton]\nudp_allow = []\n".to_string(),
            "F:2:1: skeleton.udp_allow: 0 entries",
        ),
        (
            format!(
                "[display]\nkind = \"png\"\npath = \"/{}\"\n",
                "p".repeat(5000)
            ),
            "F:3:1: display.path: 5001 bytes long, at most 4095",
        ),
    ];
    for (text, want) in &cases {
        let (code, err) = check(text);
        assert_eq!(code, 1, "{want}: {}", &err[..err.len().min(300)]);
        assert!(
            err.contains(want),
            "expected {want:?} in {:?}",
            &err[..err.len().min(300)]
        );
    }
    let (code, err) = check("[kiosk]\nattract_text = \"Step in\\nand try it on\"\n");
    assert_eq!(code, 0, "{err}");
}
