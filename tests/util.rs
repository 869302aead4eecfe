//! Shared helpers for the integration tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// A fresh temporary directory, removed when dropped.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("fitmirror-test-")
        .tempdir()
        .expect("create temp dir")
}

/// `../shared/data/<rel>` relative to the project root, or `None` (with a
/// message on stderr) when the shared data folder is absent.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "skipping: {} is absent (no ../shared/data in this checkout)",
            p.display()
        );
        None
    }
}

/// Path of the built `fitmirror` binary.
pub fn fitmirror_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_fitmirror"))
}

/// Every file below `dir` (not the folders), sorted.
pub fn files_below(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}
