//! `check-config` as a technician runs it.

use std::process::Command;

use crate::util::{fitmirror_bin, tempdir};

fn check(text: &str) -> (i32, String) {
    let dir = tempdir();
    let f = dir.path().join("fitmirror.toml");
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
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let out = Command::new(fitmirror_bin())
                .arg("check-config")
                .arg(&p)
                .output()
                .unwrap();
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
