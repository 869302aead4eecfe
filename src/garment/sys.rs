//! The garment reader's unsafe corner: mapping a file, viewing mapped bytes
//! as `f32`/`u32` slices, and asking the kernel about residency (mincore).
//!
//! Invariants the rest of the module relies on: the mapping is read-only
//! and private to this process's view (`PROT_READ`, `MAP_SHARED` of a file
//! opened read-only, so the page cache is shared between processes); slice
//! casts only succeed on correctly aligned, whole-element byte slices; no
//! function here allocates. What a mapping cannot protect against (another
//! process truncating the file, which turns reads of the lost pages into
//! SIGBUS) is handled by policy in [`super::reader`]: see its module doc.

use std::fs::File;

use memmap2::{Advice, Mmap};

/// Maps the whole of `file` read-only.
pub fn map_readonly(file: &File) -> std::io::Result<Mmap> {
    // SAFETY: memmap2 requires that the file is not modified while mapped
    // or that the caller tolerates it. Garment files are published by
    // rename and never modified in place (format spec), the kiosk installs
    // them read-only, and the reader re-checks the length before touching
    // pixel pages (reader module doc). The mapping is PROT_READ, so this
    // process cannot modify it either.
    unsafe { Mmap::map(file) }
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
    map.advise_range(Advice::WillNeed, offset, len)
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
