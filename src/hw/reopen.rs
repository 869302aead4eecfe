//! Reopening a vanished device with exponential back-off: the daemon keeps
//! one [`Reopener`] per source (camera, skeleton feed, Kinect motor) and asks
//! it whether an attempt is due, so an unplugged device costs one open call
//! per back-off step, never a busy loop.
//!
//! Invariants: the delay starts at [`REOPEN_INITIAL`], doubles after every
//! failure and never exceeds the cap ([`REOPEN_MAX`] by default); a success
//! resets it. Time is passed in, so the schedule is tested without
//! sleeping. Allocates nothing.

use std::time::{Duration, Instant};

/// First delay after a failure.
pub const REOPEN_INITIAL: Duration = Duration::from_millis(250);
/// Default cap of the delay.
pub const REOPEN_MAX: Duration = Duration::from_secs(10);
/// Factor the delay grows by after each failure.
pub const REOPEN_FACTOR: u32 = 2;

/// Exponential back-off schedule for reopen attempts.
#[derive(Clone, Debug)]
pub struct Reopener {
    initial: Duration,
    max: Duration,
    delay: Duration,
    next_attempt: Option<Instant>,
    failures: u32,
}

impl Default for Reopener {
    fn default() -> Self {
        Reopener::new(REOPEN_INITIAL, REOPEN_MAX)
    }
}

impl Reopener {
    /// A schedule starting at `initial` and capped at `max` (`max` below
    /// `initial` is raised to it).
    pub fn new(initial: Duration, max: Duration) -> Self {
        Reopener {
            initial,
            max: max.max(initial),
            delay: initial,
            next_attempt: None,
            failures: 0,
        }
    }

    /// True when an attempt may be made at `now` (always before the first failure).
    pub fn is_due(&self, now: Instant) -> bool {
        self.next_attempt.is_none_or(|t| now >= t)
    }

    /// Records a failed attempt at `now` and schedules the next one.
    pub fn failed(&mut self, now: Instant) {
        self.failures = self.failures.saturating_add(1);
        self.next_attempt = Some(now + self.delay);
        self.delay = (self.delay * REOPEN_FACTOR).min(self.max);
    }

    /// Records a success: the next failure starts from the initial delay.
    pub fn succeeded(&mut self) {
        self.failures = 0;
        self.delay = self.initial;
        self.next_attempt = None;
    }

    /// Consecutive failures so far.
    pub fn failures(&self) -> u32 {
        self.failures
    }

    /// The delay the next failure will schedule.
    pub fn next_delay(&self) -> Duration {
        self.delay
    }

    /// Records a failed attempt at `now` and returns how long to wait before
    /// the next one (for threads that sleep between attempts).
    pub fn failed_wait(&mut self, now: Instant) -> Duration {
        let wait = self.delay;
        self.failed(now);
        wait
    }

    /// When the next attempt is due (`None`: now).
    pub fn next_attempt(&self) -> Option<Instant> {
        self.next_attempt
    }

    /// Runs `open` if an attempt is due and records the outcome; `None` when
    /// not due yet.
    pub fn attempt<T, E>(
        &mut self,
        now: Instant,
        open: impl FnOnce() -> Result<T, E>,
    ) -> Option<Result<T, E>> {
        if !self.is_due(now) {
            return None;
        }
        let r = open();
        match &r {
            Ok(_) => self.succeeded(),
            Err(_) => self.failed(now),
        }
        Some(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_wait_returns_the_scheduled_delay() {
        let t0 = Instant::now();
        let mut r = Reopener::new(Duration::from_millis(250), Duration::from_secs(1));
        let got: Vec<_> = (0..4).map(|_| r.failed_wait(t0).as_millis()).collect();
        assert_eq!(got, [250, 500, 1000, 1000]);
        r.succeeded();
        assert_eq!(r.failed_wait(t0), Duration::from_millis(250));
    }

    #[test]
    fn delay_doubles_up_to_the_cap_and_resets() {
        let t0 = Instant::now();
        let mut r = Reopener::new(Duration::from_millis(100), Duration::from_millis(500));
        assert!(r.is_due(t0));
        let mut t = t0;
        let mut delays = Vec::new();
        for _ in 0..5 {
            assert_eq!(r.attempt(t, || Err::<(), ()>(())), Some(Err(())));
            let next = r.next_attempt().unwrap();
            delays.push((next - t).as_millis());
            assert!(!r.is_due(next - Duration::from_millis(1)));
            assert_eq!(
                r.attempt(next - Duration::from_millis(1), || Ok::<(), ()>(())),
                None
            );
            t = next;
        }
        assert_eq!(delays, [100, 200, 400, 500, 500]);
        assert_eq!(r.failures(), 5);
        assert_eq!(r.attempt(t, || Ok::<u8, ()>(7)), Some(Ok(7)));
        assert_eq!(r.failures(), 0);
        assert_eq!(r.next_delay(), Duration::from_millis(100));
        assert!(r.is_due(t));
    }
}
