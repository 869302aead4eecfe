//! The `unsafe` shared by the file-backed displays: mapping a regular file.

use std::fs::File;
use std::io;

/// Maps the first `len` bytes of `file`, shared and writable.
///
/// The file must be one this process created for itself (a
/// [`super::FileDisplay`] output) and sized to at least `len`.
pub fn map_file(file: &File, len: usize) -> io::Result<memmap2::MmapMut> {
    // SAFETY: memmap2 requires that nobody truncates the file while it is
    // mapped. The file is the display's own output, created and sized by
    // FileDisplay::create; readers only read it. A process that truncates it
    // anyway is outside the contract (documented on FileDisplay).
    unsafe { memmap2::MmapOptions::new().len(len).map_mut(file) }
}
