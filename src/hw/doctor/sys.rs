//! The one OS call of the doctor that std does not wrap: `access(2)`.

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt as _;
use std::path::Path;

/// Whether the running user may open `path` for reading and for writing,
/// as `access(2)` with the real uid answers (no side effect on the device).
pub fn access(path: &Path) -> (bool, bool) {
    let Ok(c) = CString::new(path.as_os_str().as_bytes()) else {
        return (false, false);
    };
    // SAFETY: `c` is a valid NUL-terminated string that outlives both calls;
    // access(2) only reads it.
    let (r, w) = unsafe {
        (
            libc::access(c.as_ptr(), libc::R_OK) == 0,
            libc::access(c.as_ptr(), libc::W_OK) == 0,
        )
    };
    (r, w)
}
