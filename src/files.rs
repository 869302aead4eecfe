//! Reading a whole text file the program was pointed at (a configuration,
//! a skeleton track) without trusting what the path names: only a regular
//! file is read (a FIFO, `/dev/zero` or `/dev/urandom` behind the name is
//! refused after `fstat`, and `O_NONBLOCK` keeps a FIFO from blocking the
//! open), and never more than a stated bound. Garment files have their own
//! open path (`garment::reader`), bounded by their header.

use std::io::Read as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::Path;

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
}
