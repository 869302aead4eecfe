//! The garment reader's unsafe and OS-specific corner: opening only
//! regular files, making the private copy a database is served from,
//! mapping it, viewing mapped bytes as `f32`/`u32` slices, and asking the
//! kernel about residency (mincore).
//!
//! Invariants the rest of the module relies on: what is mapped is never the
//! file another process can reach by name. [`private_copy`] copies exactly
//! the header's `file_len` bytes either into an unnamed file (`O_TMPFILE`)
//! in a cache folder (a reflink where the file system offers one, else a
//! kernel copy), or into anonymous memory; the mapping is `PROT_READ`, so
//! nothing, not even this process, changes the bytes after validation, and
//! no other writer can truncate them (a shrinking mapped file would raise
//! SIGBUS). Slice casts only succeed on correctly aligned, whole-element
//! byte slices; no function used per frame allocates.

use std::fs::File;
use std::io::Read as _;
use std::os::unix::fs::{FileExt as _, OpenOptionsExt as _};
use std::path::Path;

use memmap2::{Advice, Mmap, MmapMut};

/// Opens `path` for reading without blocking and without side effects a
/// special file could have: `O_NONBLOCK` (a FIFO with no writer opens at
/// once instead of waiting, so a FIFO named `x.garment` cannot hang the
/// daemon before READY=1), `O_NOCTTY` (a terminal does not become ours).
/// The caller checks with `fstat` that it got a regular file.
pub fn open_nonblocking(path: &Path) -> std::io::Result<File> {
    std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
}

/// What a file type is, for "not a regular file" messages.
pub fn describe_file_type(ft: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    if ft.is_dir() {
        "a folder"
    } else if ft.is_fifo() {
        "a FIFO"
    } else if ft.is_char_device() {
        "a character device"
    } else if ft.is_block_device() {
        "a block device"
    } else if ft.is_socket() {
        "a socket"
    } else if ft.is_symlink() {
        "a symbolic link"
    } else {
        "not a regular file"
    }
}

/// Reads into `buf` from `offset` until it is full or the file ends;
/// returns the bytes read. Never reads past `buf`.
pub fn read_full_at(file: &File, buf: &mut [u8], offset: u64) -> std::io::Result<usize> {
    let mut done = 0;
    while done < buf.len() {
        match file.read_at(&mut buf[done..], offset + done as u64) {
            Ok(0) => break,
            Ok(n) => done += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(done)
}

/// How a private copy was made.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CopyKind {
    /// Read into anonymous memory.
    Memory,
    /// An unnamed file in the cache folder sharing the source's blocks.
    Reflink,
    /// An unnamed file in the cache folder, copied by the kernel.
    Copied,
}

impl CopyKind {
    pub const fn name(self) -> &'static str {
        match self {
            CopyKind::Memory => "memory copy",
            CopyKind::Reflink => "reflinked copy",
            CopyKind::Copied => "file copy",
        }
    }
}

/// Bytes no one else can change or truncate, mapped read-only.
pub struct PrivateCopy {
    pub map: Mmap,
    pub kind: CopyKind,
    /// The unnamed file behind the mapping (cache-folder copies only);
    /// kept open for the mapping's lifetime.
    _file: Option<File>,
}

/// Why a private copy could not be made.
#[derive(Debug)]
pub enum CopyError {
    /// An OS call failed.
    Io(&'static str, std::io::Error),
    /// The source ended after this many bytes (it shrank while copied).
    Short(u64),
}

/// Copies the first `len` bytes of `src` where no other process can reach
/// them: an unnamed file in `dir` when given and the file system there
/// supports `O_TMPFILE` (page cache, reclaimable), else anonymous memory.
/// Reads at most `len` bytes.
pub fn private_copy(src: &File, len: u64, dir: Option<&Path>) -> Result<PrivateCopy, CopyError> {
    if let Some(dir) = dir
        && let Ok(tmp) = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .mode(0o600)
            .custom_flags(libc::O_TMPFILE)
            .open(dir)
    {
        return copy_to_unnamed_file(src, len, tmp);
    }
    let size = usize::try_from(len)
        .map_err(|_| CopyError::Io("mmap", std::io::ErrorKind::OutOfMemory.into()))?;
    let mut map = MmapMut::map_anon(size).map_err(|e| CopyError::Io("mmap", e))?;
    let got = read_full_at(src, &mut map, 0).map_err(|e| CopyError::Io("read", e))?;
    if got < size {
        return Err(CopyError::Short(got as u64));
    }
    let map = map
        .make_read_only()
        .map_err(|e| CopyError::Io("mprotect", e))?;
    Ok(PrivateCopy {
        map,
        kind: CopyKind::Memory,
        _file: None,
    })
}

fn copy_to_unnamed_file(src: &File, len: u64, tmp: File) -> Result<PrivateCopy, CopyError> {
    use std::os::fd::AsRawFd;
    // SAFETY: FICLONE takes the source descriptor as its integer argument;
    // both descriptors are valid for the duration of the borrows.
    let rc = unsafe { libc::ioctl(tmp.as_raw_fd(), libc::FICLONE, src.as_raw_fd()) };
    let kind = if rc == 0 {
        // A clone is of the whole file: cut it to the header's length.
        tmp.set_len(len)
            .map_err(|e| CopyError::Io("ftruncate", e))?;
        CopyKind::Reflink
    } else {
        // std copies File -> File with copy_file_range (or sendfile) where
        // the kernel offers it; `take` bounds the copy by the header.
        let mut from = src.take(len);
        std::io::copy(&mut from, &mut &tmp).map_err(|e| CopyError::Io("copy", e))?;
        CopyKind::Copied
    };
    let got = tmp.metadata().map_err(|e| CopyError::Io("fstat", e))?.len();
    if got < len {
        return Err(CopyError::Short(got));
    }
    // SAFETY: memmap2 requires that nobody modifies or truncates the file
    // while it is mapped. The file is unnamed (O_TMPFILE in a folder only
    // the daemon's user may write), this process never writes it again, and
    // the mapping is read-only.
    let map = unsafe { Mmap::map(&tmp) }.map_err(|e| CopyError::Io("mmap", e))?;
    Ok(PrivateCopy {
        map,
        kind,
        _file: Some(tmp),
    })
}

/// `bytes` viewed as `f32`s, or `None` when it is misaligned or not a
/// whole number of elements. The caller must only use this on
/// little-endian hosts for little-endian data.
pub fn as_f32s(bytes: &[u8]) -> Option<&[f32]> {
    // SAFETY: every bit pattern is a valid f32; `align_to` only puts
    // correctly aligned whole elements in the middle slice, and we accept
    // the result only when nothing is left over on either side.
    let (pre, mid, post) = unsafe { bytes.align_to::<f32>() };
    (pre.is_empty() && post.is_empty()).then_some(mid)
}

/// `bytes` viewed as `u32`s, or `None` when misaligned or ragged.
pub fn as_u32s(bytes: &[u8]) -> Option<&[u32]> {
    // SAFETY: every bit pattern is a valid u32; see `as_f32s`.
    let (pre, mid, post) = unsafe { bytes.align_to::<u32>() };
    (pre.is_empty() && post.is_empty()).then_some(mid)
}

/// Asks the kernel to drop `file`'s clean pages from the page cache
/// (POSIX_FADV_DONTNEED), so that the next read comes from the disk.
pub fn drop_cached_pages(file: &File) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    // SAFETY: posix_fadvise only reads its integer arguments; the
    // descriptor is valid for the duration of the borrow.
    let rc = unsafe { libc::posix_fadvise(file.as_raw_fd(), 0, 0, libc::POSIX_FADV_DONTNEED) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc))
    }
}

/// Takes an exclusive advisory lock on `file` (a folder opened read-only
/// does) without waiting: `Ok(false)` when another process holds it. The
/// lock goes with the descriptor (flock(2)).
pub fn try_lock_exclusive(file: &File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    // SAFETY: flock only reads its integer arguments; the descriptor is
    // valid for the duration of the borrow.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// The host's page size.
pub fn page_size() -> usize {
    // SAFETY: sysconf has no preconditions; it returns -1 on error.
    let v = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if v > 0 { v as usize } else { 4096 }
}

/// Hints the kernel to read `len` bytes at `offset` of the mapping ahead
/// (MADV_WILLNEED). Out-of-range requests are refused by memmap2.
pub fn will_need(map: &Mmap, offset: usize, len: usize) -> std::io::Result<()> {
    if len == 0 {
        return Ok(());
    }
    ADVICE_CALLS.with(|c| c.set(c.get() + 1));
    map.advise_range(Advice::WillNeed, offset, len)
}

thread_local! {
    static ADVICE_CALLS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// `madvise` calls `will_need` made on the calling thread since it
/// started (for the tests that count system calls per frame).
pub fn advice_calls() -> u64 {
    ADVICE_CALLS.with(|c| c.get())
}

/// Bytes of the mapping currently resident in memory (mincore), counted
/// in chunks through a stack buffer so that it allocates nothing.
pub fn resident_bytes(map: &Mmap) -> std::io::Result<u64> {
    const CHUNK_PAGES: usize = 4096;
    let page = page_size();
    let total_pages = map.len().div_ceil(page);
    let mut vec = [0u8; CHUNK_PAGES];
    let mut resident = 0u64;
    let mut first = 0usize;
    while first < total_pages {
        let n = (total_pages - first).min(CHUNK_PAGES);
        let len = (n * page).min(map.len() - first * page);
        // SAFETY: the address is the page-aligned mapping base plus a whole
        // number of pages, inside the mapping; `len` stays inside it; `vec`
        // has room for `n` = ceil(len / page) entries.
        let rc = unsafe {
            libc::mincore(
                map.as_ptr().add(first * page) as *mut libc::c_void,
                len,
                vec.as_mut_ptr(),
            )
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        resident += vec[..n].iter().filter(|&&v| v & 1 != 0).count() as u64;
        first += n;
    }
    Ok((resident * page as u64).min(map.len() as u64))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn casts_refuse_misaligned_and_ragged() {
        let v = [1.5f32, -2.0, 3.25];
        // SAFETY: viewing an f32 array's bytes is always valid.
        let bytes: &[u8] = unsafe { std::slice::from_raw_parts(v.as_ptr().cast(), 12) };
        assert_eq!(as_f32s(bytes), Some(&v[..]));
        assert!(as_f32s(&bytes[1..5]).is_none());
        assert!(as_f32s(&bytes[..6]).is_none());
        assert_eq!(as_u32s(&bytes[4..8]), Some(&[(-2.0f32).to_bits()][..]));
        assert!(page_size() >= 4096);
    }
}
