//! The process's one clock call (`clock_gettime(2)`): the monotonic clock the
//! way systemd expects it (`MONOTONIC_USEC=` in `sd_notify(3)`), and the
//! calling thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, POSIX), so that
//! per-frame costs are reported as work done on one core, not as wall-clock
//! time inflated by other processes sharing the machine.

/// `clock` now, or `None` when the call fails.
fn read(clock: libc::clockid_t) -> Option<libc::timespec> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, exclusively borrowed timespec for the
    // duration of the call; the clock id is a constant of libc.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    (rc == 0).then_some(ts)
}

/// `CLOCK_MONOTONIC` now, in microseconds (0 if unavailable; it always is
/// available on Linux).
pub fn monotonic_usec() -> u64 {
    read(libc::CLOCK_MONOTONIC).map_or(0, |ts| {
        ts.tv_sec as u64 * 1_000_000 + ts.tv_nsec as u64 / 1_000
    })
}

/// CPU time consumed by the calling thread, seconds (0 if unavailable).
pub fn thread_cpu_s() -> f64 {
    read(libc::CLOCK_THREAD_CPUTIME_ID)
        .map_or(0.0, |ts| ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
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

    #[test]
    fn cpu_time_advances_with_work() {
        let a = super::thread_cpu_s();
        let mut x = 0u64;
        for i in 0..5_000_000u64 {
            x = x.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(super::thread_cpu_s() > a);
    }
}
