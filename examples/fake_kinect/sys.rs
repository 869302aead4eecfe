//! The two raw system calls the fake device needs beyond `std`: zero-length
//! reads and writes on gadgetfs' ep0 file, which gadgetfs turns into a
//! status-stage ACK (read of an OUT request) or a STALL (I/O in the wrong
//! direction). `std`'s `write_all` skips empty buffers, so the calls go
//! straight to libc here.

use std::io;
use std::os::fd::{AsRawFd, BorrowedFd};

/// `read(2)` into `buf` (which may be empty), returning the byte count.
pub fn read(fd: BorrowedFd<'_>, buf: &mut [u8]) -> io::Result<usize> {
    // SAFETY: `fd` is a live descriptor for the borrow's duration and `buf`
    // is a writable region of exactly `buf.len()` bytes.
    let n = unsafe { libc::read(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
    if n < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(n as usize)
    }
}

/// `write(2)` of `buf` (which may be empty), returning the byte count.
pub fn write(fd: BorrowedFd<'_>, buf: &[u8]) -> io::Result<usize> {
    // SAFETY: `fd` is a live descriptor for the borrow's duration and `buf`
    // is a readable region of exactly `buf.len()` bytes.
    let n = unsafe { libc::write(fd.as_raw_fd(), buf.as_ptr().cast(), buf.len()) };
    if n < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(n as usize)
    }
}
