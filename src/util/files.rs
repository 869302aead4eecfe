//! Reading a whole text file the program was pointed at (a configuration,
//! a skeleton track) without trusting what the path names: only a regular
//! file is read (a FIFO, `/dev/zero` or `/dev/urandom` behind the name is
//! refused after `fstat`, and `O_NONBLOCK` keeps a FIFO from blocking the
//! open), and never more than a stated bound. Garment files have their own
//! open path (`garment::reader`), bounded by their header.
//!
//! Publishing a whole file ([`AtomicFile`]): a temporary file beside the
//! target, flushed to disk, renamed over it, so that a reader sees the old
//! version or the new one, never a part.

use std::io::{Read as _, Write as _};
use std::os::unix::fs::{OpenOptionsExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};

/// The file's bytes, if `path` is a regular file of at most `max_bytes`.
/// The errors are `io::Error`s whose message says what was wrong (the
/// caller adds the path).
pub fn read_regular(path: &Path, max_bytes: u64) -> std::io::Result<Vec<u8>> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let m = f.metadata()?;
    if !m.file_type().is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    if m.len() > max_bytes {
        return Err(too_large(max_bytes));
    }
    let mut out = Vec::with_capacity(m.len() as usize);
    // A file growing while read is cut at the bound plus one byte, to tell.
    f.take(max_bytes + 1).read_to_end(&mut out)?;
    if out.len() as u64 > max_bytes {
        return Err(too_large(max_bytes));
    }
    Ok(out)
}

/// As [`read_regular`], as UTF-8 text.
pub fn read_regular_text(path: &Path, max_bytes: u64) -> std::io::Result<String> {
    String::from_utf8(read_regular(path, max_bytes)?)
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text"))
}

fn too_large(max: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("larger than {max} bytes"),
    )
}

/// A file published atomically (see the module doc). Both paths are built
/// once, so a publication allocates nothing (std opens short paths from a
/// stack buffer).
#[derive(Clone, Debug)]
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    mode: u32,
}

impl AtomicFile {
    /// Publishes to `path` with permissions `mode` (set explicitly: the
    /// process umask, the unit's `UMask=0077`, would hide the file from its
    /// readers); `None` when `path` names no file. The temporary file is
    /// `.NAME.tmp` in the same folder (hidden, and a different extension,
    /// so that a collector globbing `*.prom` never reads it).
    pub fn new(path: &Path, mode: u32) -> Option<AtomicFile> {
        let name = path.file_name()?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(".tmp");
        Some(AtomicFile {
            path: path.to_path_buf(),
            tmp: path.with_file_name(tmp_name),
            mode,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `bytes` to the temporary file, fsyncs it and renames it over
    /// the target. The temporary file is opened without following a
    /// symlink.
    pub fn publish(&self, bytes: &[u8]) -> std::io::Result<()> {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(self.mode)
            .custom_flags(libc::O_NOFOLLOW | libc::O_NOCTTY)
            .open(&self.tmp)?;
        f.set_permissions(std::fs::Permissions::from_mode(self.mode))?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&self.tmp, &self.path)
    }

    /// Creates the target's folder when it is missing, with permissions
    /// `mode` (an existing folder is left as it is).
    pub fn ensure_dir(&self, mode: u32) -> std::io::Result<()> {
        let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) else {
            return Ok(());
        };
        if dir.is_dir() {
            return Ok(());
        }
        std::fs::DirBuilder::new().recursive(true).create(dir)?;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(mode))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_bounded_regular_files() {
        let dir = std::env::temp_dir().join(format!("fitmirror-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("a.txt");
        std::fs::write(&f, "hello").unwrap();
        assert_eq!(read_regular_text(&f, 5).unwrap(), "hello");
        let e = read_regular(&f, 4).unwrap_err();
        assert!(e.to_string().contains("larger than 4 bytes"), "{e}");
        let e = read_regular(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = read_regular(&dir, 1 << 20).unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_regular_text(&f, 5).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn atomic_files_replace_whole_and_readable() {
        use std::os::unix::fs::MetadataExt as _;
        let dir = std::env::temp_dir().join(format!("fitmirror-atomic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let target = dir.join("sub").join("m.prom");
        let f = AtomicFile::new(&target, 0o644).unwrap();
        assert!(f.publish(b"x").is_err(), "no folder yet");
        f.ensure_dir(0o755).unwrap();
        f.publish(b"first\n").unwrap();
        f.publish(b"second\n").unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "second\n");
        assert_eq!(std::fs::metadata(&target).unwrap().mode() & 0o777, 0o644);
        let names: Vec<_> = std::fs::read_dir(dir.join("sub"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["m.prom"], "the temporary file is renamed away");
        assert!(AtomicFile::new(Path::new("/"), 0o644).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
