//! Small helpers: sysfs lookups, waiting with a deadline, file writes with
//! context.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::report::CheckError;

/// `/dev/<node>` of the first entry `<class>/<node_prefix>N` whose `name`
/// attribute starts with `name_prefix` (devices are found by name, never by
/// number: module options and load order shift the numbers).
pub fn find_class_device(class: &str, node_prefix: &str, name_prefix: &str) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(class)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(node_prefix))
        })
        .collect();
    entries.sort();
    entries.into_iter().find_map(|p| {
        let name = std::fs::read_to_string(p.join("name")).ok()?;
        let node = p.file_name()?;
        name.trim()
            .starts_with(name_prefix)
            .then(|| Path::new("/dev").join(node))
    })
}

/// Polls `f` every `step` until it returns `Some` or `timeout` passes.
pub fn wait_for<T>(
    timeout: Duration,
    step: Duration,
    mut f: impl FnMut() -> Option<T>,
) -> Option<T> {
    let t = Instant::now();
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if t.elapsed() >= timeout {
            return None;
        }
        std::thread::sleep(step);
    }
}

/// Like [`wait_for`], failing with a timeout naming `what`.
pub fn wait_until<T>(
    what: &str,
    timeout: Duration,
    f: impl FnMut() -> Option<T>,
) -> Result<T, CheckError> {
    wait_for(timeout, Duration::from_millis(20), f).ok_or_else(|| CheckError::Timeout {
        what: what.to_owned(),
        ms: timeout.as_millis() as u64,
    })
}

/// Writes `value` to a sysfs or configfs attribute.
pub fn write_attr(path: impl AsRef<Path>, value: &str) -> Result<(), CheckError> {
    let path = path.as_ref();
    std::fs::write(path, value).map_err(CheckError::io("write", path))
}

/// Reads an attribute, trimmed.
pub fn read_attr(path: impl AsRef<Path>) -> Result<String, CheckError> {
    let path = path.as_ref();
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_owned())
        .map_err(CheckError::io("read", path))
}
