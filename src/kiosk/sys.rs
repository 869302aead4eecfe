//! The `unsafe` of the daemon's operations side: creating the inotify watch
//! of the garment folder (`inotify(7)`), and asking whether a process exists
//! (`kill(2)` with signal 0).

use std::os::fd::{FromRawFd as _, OwnedFd};
use std::path::Path;

/// A non-blocking, close-on-exec inotify descriptor watching `dir` for
/// `mask` events.
pub fn inotify_watch(dir: &Path, mask: u32) -> std::io::Result<OwnedFd> {
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())
        .map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
    // SAFETY: inotify_init1 takes only flags; a negative result is an error.
    let fd = unsafe { libc::inotify_init1(libc::IN_NONBLOCK | libc::IN_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `fd` was just returned by inotify_init1 and is owned by nothing
    // else; OwnedFd closes it exactly once.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    use std::os::fd::AsRawFd as _;
    // SAFETY: the descriptor is valid and `c` is a NUL-terminated path that
    // outlives the call.
    let wd = unsafe { libc::inotify_add_watch(fd.as_raw_fd(), c.as_ptr(), mask) };
    if wd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(fd)
}

/// True when no process `pid` exists: `kill(pid, 0)` fails with ESRCH (a
/// process of another user answers EPERM, and exists).
pub fn is_process_gone(pid: u32) -> bool {
    let Ok(pid) = i32::try_from(pid) else {
        return true;
    };
    if pid <= 0 {
        return true;
    }
    // SAFETY: signal 0 sends nothing; kill(2) only checks the process.
    let rc = unsafe { libc::kill(pid, 0) };
    rc != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
}
