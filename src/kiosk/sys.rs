//! The `unsafe` of the daemon's operations side: reading the monotonic
//! clock the way systemd expects it (`MONOTONIC_USEC=` in `sd_notify(3)`).

/// `CLOCK_MONOTONIC` now, in microseconds (`clock_gettime(2)`).
pub fn monotonic_usec() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, exclusively borrowed timespec; CLOCK_MONOTONIC
    // is always available on Linux, so the call cannot fail (it would only
    // leave `ts` zeroed).
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1_000
}

#[cfg(test)]
mod tests {
    #[test]
    fn monotonic_clock_advances() {
        let a = super::monotonic_usec();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let b = super::monotonic_usec();
        assert!(a > 0 && b >= a + 1_000, "{a} {b}");
    }
}
