//! A global allocator wrapper that counts allocations, so the daemon's stats
//! line and `fitmirror bench` can report allocations per frame (the
//! steady-state loop must show zero). The binary installs it; the library
//! only reads the counter (which stays 0 when it is not installed).
//!
//! Cost: one relaxed atomic increment per allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static INSTALLED: AtomicU64 = AtomicU64::new(0);

/// The counting allocator (forwards to the system allocator).
pub struct CountingAlloc;

// SAFETY: every method forwards to `System` with the caller's arguments;
// counting touches only a static atomic and never allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations since start (all threads); `None` when the counting
/// allocator is not the global allocator of this process.
pub fn allocations() -> Option<u64> {
    (INSTALLED.load(Ordering::Relaxed) != 0).then(|| ALLOCATIONS.load(Ordering::Relaxed))
}

/// Called by a binary that installed [`CountingAlloc`].
pub fn mark_installed() {
    INSTALLED.store(1, Ordering::Relaxed);
}

/// Resident set size of this process in bytes (Linux `/proc/self/statm`).
pub fn rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    // SAFETY: sysconf has no memory-safety preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    Some(pages * page.max(1) as u64)
}
