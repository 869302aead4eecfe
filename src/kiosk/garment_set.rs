//! Opening the garment set the daemon shows: every configured garment
//! file, in display order, each validated by the reader (a bad one is
//! skipped and reported, never fatal here).
//!
//! Display order and names: `garments.files` in its order; else the
//! `*.garment` files of `garments.dir` in name order, rearranged by the
//! folder's installed catalogue (`.catalogue.toml`, written by `fitmirror
//! db sync`) when there is one: the garments it lists first, by their
//! `order` and with their catalogue display names, then the others. An
//! unusable catalogue is logged and the folder order kept; a garment it
//! lists but the folder lacks is simply not shown.

use std::path::PathBuf;

use crate::config::{Config, ConfigError};
use crate::garment::catalogue::{Catalogue, CatalogueError, INSTALLED};
use crate::garment::{DbError, GarmentDb, OpenOptions, SourceId};
use crate::kiosk::pipeline::LoadedGarment;
use crate::util::error_chain::ErrorChain;

/// The configured garment files in display order, with the catalogue's
/// display name of each it lists (module doc).
pub fn display_order(cfg: &Config, log: bool) -> (Vec<PathBuf>, Vec<Option<String>>) {
    let mut files = cfg.garment_files.clone();
    if !cfg.garments.files.is_empty() {
        let n = files.len();
        return (files, vec![None; n]);
    }
    let path = cfg.garments.dir.join(INSTALLED);
    match Catalogue::read(&path) {
        Ok((cat, _)) => {
            let names = cat.arrange(&mut files);
            (files, names)
        }
        Err(e) => {
            let absent = matches!(&e, CatalogueError::Read { source, .. }
                if source.kind() == std::io::ErrorKind::NotFound);
            if log && !absent {
                tracing::warn!(
                    "garment catalogue ignored, folder order used: {}",
                    ErrorChain(&e)
                );
            }
            let n = files.len();
            (files, vec![None; n])
        }
    }
}

/// Where the daemon keeps the private copies of its garments (see
/// `garment::reader`): the unit's cache folder (`CacheDirectory=` sets
/// `CACHE_DIRECTORY`, its first entry), else the system's temporary folder.
pub fn garment_copy_dir() -> Option<PathBuf> {
    let v = std::env::var_os("CACHE_DIRECTORY")?;
    let first = std::env::split_paths(&v).next()?;
    (!first.as_os_str().is_empty()).then_some(first)
}

/// Opens every configured garment; a bad one is logged (with its OS error)
/// and skipped.
pub fn open_garments(cfg: &Config) -> Vec<LoadedGarment> {
    open_garments_reporting(cfg, true).0
}

/// As [`open_garments`], also returning each skipped file's error; logs
/// only when `log` (`check-config` prints instead).
pub fn open_garments_reporting(cfg: &Config, log: bool) -> (Vec<LoadedGarment>, Vec<DbError>) {
    open_garments_reusing(cfg, log, &[])
}

/// As [`open_garments_reporting`], sharing the private copy of every
/// garment in `running` whose file has not changed since it was opened
/// (same path and `SourceId`): a reload or a folder change then copies and
/// validates only what changed.
pub fn open_garments_reusing(
    cfg: &Config,
    log: bool,
    running: &[LoadedGarment],
) -> (Vec<LoadedGarment>, Vec<DbError>) {
    let opts = OpenOptions {
        preload: cfg.garments.preload,
        copy_dir: garment_copy_dir(),
        ..OpenOptions::default()
    };
    let mut out = Vec::new();
    let mut bad = Vec::new();
    let (files, names) = display_order(cfg, log);
    for (path, name) in files.iter().zip(names) {
        let unchanged = SourceId::of_path(path).ok().and_then(|id| {
            running
                .iter()
                .find(|g| &g.path == path && g.db.source_id() == id)
        });
        if let Some(g) = unchanged {
            if log {
                tracing::debug!(path = %path.display(), "garment unchanged: its copy is kept");
            }
            out.push(LoadedGarment {
                path: path.clone(),
                display_name: name.unwrap_or_else(|| g.db.display_name().to_string()),
                db: g.db.share(),
            });
            continue;
        }
        match GarmentDb::open(path, &opts) {
            Ok(db) => {
                if log {
                    tracing::info!(garment = db.name(), frames = db.len(), path = %path.display(), copy = db.copy_kind(), "garment opened");
                }
                out.push(LoadedGarment {
                    path: path.clone(),
                    display_name: name.unwrap_or_else(|| db.display_name().to_string()),
                    db,
                });
            }
            Err(e) => {
                if log {
                    tracing::error!(path = %path.display(), "garment skipped: {}", ErrorChain(&e));
                }
                bad.push(e);
            }
        }
    }
    (out, bad)
}

/// The error for a configuration that leaves no garment to show, at the
/// key that chose the garments (`garments.dir`, or `garments.files`):
/// the folder is missing or unreadable (with the OS error), holds no
/// `.garment` file, or every one was refused (`skipped`).
pub fn no_usable_garment(cfg: &Config, skipped: &[DbError]) -> ConfigError {
    let g = &cfg.garments;
    let (key, why) = if g.files.is_empty() {
        let d = g.dir.display();
        let why = match std::fs::read_dir(&g.dir) {
            Err(e) => format!("{d}: {e}"),
            Ok(_) if skipped.is_empty() => format!("{d} holds no .garment file"),
            Ok(_) => format!(
                "none of the {} .garment files in {d} is valid",
                skipped.len()
            ),
        };
        ("garments.dir", why)
    } else {
        (
            "garments.files",
            format!("none of the {} files is a valid garment", g.files.len()),
        )
    };
    cfg.error_at(key, format!("{why}: no garment to show"))
}
