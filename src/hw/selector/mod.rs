//! Pieces shared by the garment-selector inputs ([`crate::hw::gpio`],
//! [`crate::hw::evdev_keys`]): action names as the configuration spells
//! them, the software debounce rule, a stoppable sleep for their reopen
//! back-off (the schedule itself is [`crate::hw::reopen::Reopener`], shared
//! with every other device), and the bounded [`queue`] the inputs push
//! their actions into for the daemon's loop.
//!
//! Invariants: [`Debouncer::accept`] is pure arithmetic (no allocation, no
//! clock reads), so it is tested without devices and can run inside event
//! loops.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use serde::Deserialize;

use super::SelectorAction;

pub mod gesture;
pub mod queue;

/// A [`SelectorAction`] as the configuration writes it: `"next"`,
/// `"previous"`, `"snapshot"` or `"select:N"`, where N counts from 1 in the
/// order the garments are listed (`"select:1"` is the first garment, which
/// is `SelectorAction::Select(0)`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ActionName(pub SelectorAction);

impl FromStr for ActionName {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let a = match s {
            "next" => SelectorAction::Next,
            "previous" => SelectorAction::Previous,
            "snapshot" => SelectorAction::Snapshot,
            _ => {
                let n = s.strip_prefix("select:").ok_or_else(|| {
                    format!(
                        "unknown action {s:?} (next, previous, snapshot or select:N with N from 1)"
                    )
                })?;
                let n: u32 = n
                    .parse()
                    .ok()
                    .filter(|&n| n >= 1)
                    .ok_or_else(|| format!("{s:?}: N in select:N counts from 1"))?;
                SelectorAction::Select(n - 1)
            }
        };
        Ok(ActionName(a))
    }
}

impl fmt::Display for ActionName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            SelectorAction::Next => f.write_str("next"),
            SelectorAction::Previous => f.write_str("previous"),
            SelectorAction::Snapshot => f.write_str("snapshot"),
            SelectorAction::Select(i) => write!(f, "select:{}", u64::from(i) + 1),
        }
    }
}

impl<'de> Deserialize<'de> for ActionName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// Software debounce over a stream of edges of one input.
///
/// Rule: a press (an edge to the active level) counts when at least
/// `period` has passed since the previous edge of either kind. Contact
/// bounce produces bursts of alternating edges a few milliseconds apart
/// both when a button closes and when it opens; the first edge of a press
/// burst follows a quiet stretch and counts, everything else inside a burst
/// follows another edge closely and does not. Only timestamps of edges are
/// used, so lost events cannot leave it stuck in a "pressed" state.
#[derive(Clone, Copy, Debug)]
pub struct Debouncer {
    period_ns: u64,
    last_edge_ns: Option<u64>,
}

impl Debouncer {
    /// A debouncer with the given quiet period (zero: every press counts).
    pub fn new(period: Duration) -> Self {
        Debouncer {
            period_ns: period.as_nanos().min(u128::from(u64::MAX)) as u64,
            last_edge_ns: None,
        }
    }

    /// Feeds one edge (`active`: the input became active) at `t_ns` on a
    /// monotonic clock; returns true for a press that counts.
    pub fn accept(&mut self, active: bool, t_ns: u64) -> bool {
        let quiet = match self.last_edge_ns {
            None => true,
            // A timestamp going backwards (another clock, a device reset) is
            // treated as quiet rather than as an endless bounce.
            Some(last) => t_ns < last || t_ns - last >= self.period_ns,
        };
        self.last_edge_ns = Some(t_ns);
        active && quiet
    }
}

/// Slice of time a stopping input thread may sleep before it looks at the
/// stop flag again.
pub const STOP_POLL: Duration = Duration::from_millis(100);

/// Sleeps `total` in slices of [`STOP_POLL`]; returns early (false) when
/// `stop` is set.
pub fn sleep_unless_stopped(stop: &AtomicBool, total: Duration) -> bool {
    let mut left = total;
    while !left.is_zero() {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let step = left.min(STOP_POLL);
        std::thread::sleep(step);
        left -= step;
    }
    !stop.load(Ordering::Relaxed)
}

/// The threads of one selector input, one per device, each serving it
/// until stopped; dropping it stops and joins them.
#[derive(Debug, Default)]
pub struct InputThreads {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl InputThreads {
    /// Starts thread `name` running `serve` with the stop flag.
    pub fn spawn(
        &mut self,
        name: String,
        serve: impl FnOnce(&AtomicBool) + Send + 'static,
    ) -> std::io::Result<()> {
        let stop = Arc::clone(&self.stop);
        let h = std::thread::Builder::new()
            .name(name)
            .spawn(move || serve(&stop))?;
        self.threads.push(h);
        Ok(())
    }

    /// Threads running.
    pub fn len(&self) -> usize {
        self.threads.len()
    }

    /// True when no thread runs.
    pub fn is_empty(&self) -> bool {
        self.threads.is_empty()
    }
}

impl Drop for InputThreads {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// What a selector input's thread reports from [`serve_reopening`]: each
/// call names the moment, the input logs it in its own words.
pub enum InputEvent<'a, D, E> {
    /// The device opened: `back` after a failure, else the first time.
    Opened { device: &'a D, back: bool },
    /// Serving it failed; it is looked for again.
    Lost(&'a E),
    /// Opening it failed: `still` when it was failing already.
    Unavailable { error: &'a E, still: bool },
}

/// The reopen loop every selector input runs on its own thread: open the
/// device, serve it until `stop` is set (return) or it fails, and after a
/// failure wait `backoff`'s delay (stoppable) before opening it again.
pub fn serve_reopening<D, E>(
    stop: &AtomicBool,
    mut backoff: super::reopen::Reopener,
    mut open: impl FnMut() -> Result<D, E>,
    mut serve: impl FnMut(&mut D) -> Result<(), E>,
    mut report: impl FnMut(InputEvent<'_, D, E>),
) {
    let mut failing = false;
    while !stop.load(Ordering::Relaxed) {
        match open() {
            Ok(mut device) => {
                report(InputEvent::Opened {
                    device: &device,
                    back: failing,
                });
                backoff.succeeded();
                match serve(&mut device) {
                    Ok(()) => return,
                    Err(e) => {
                        report(InputEvent::Lost(&e));
                        failing = true;
                    }
                }
            }
            Err(e) => {
                report(InputEvent::Unavailable {
                    error: &e,
                    still: failing,
                });
                failing = true;
            }
        }
        if !sleep_unless_stopped(stop, backoff.failed_wait(std::time::Instant::now())) {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn action_names() {
        let p = |s: &str| s.parse::<ActionName>().map(|a| a.0);
        assert_eq!(p("next"), Ok(SelectorAction::Next));
        assert_eq!(p("previous"), Ok(SelectorAction::Previous));
        assert_eq!(p("snapshot"), Ok(SelectorAction::Snapshot));
        assert_eq!(p("select:1"), Ok(SelectorAction::Select(0)));
        assert_eq!(p("select:12"), Ok(SelectorAction::Select(11)));
        assert!(p("select:0").unwrap_err().contains("from 1"));
        assert!(p("Next").is_err());
        assert!(p("select:").is_err());
        assert_eq!(
            ActionName(SelectorAction::Select(2)).to_string(),
            "select:3"
        );
    }

    #[test]
    fn a_bouncy_press_counts_once() {
        let mut d = Debouncer::new(Duration::from_millis(30));
        // Press: bounces for 4 ms, held 200 ms, release bounces too.
        let edges = [
            (true, 1000),
            (false, 1001),
            (true, 1002),
            (false, 1003),
            (true, 1004),
            (false, 1204),
            (true, 1205),
            (false, 1206),
        ];
        let presses = edges.iter().filter(|&&(a, t)| d.accept(a, t * MS)).count();
        assert_eq!(presses, 1);
        // The next deliberate press, 300 ms later, counts.
        assert!(d.accept(true, 1500 * MS));
    }

    #[test]
    fn clean_presses_all_count_and_zero_period_passes_everything() {
        let mut d = Debouncer::new(Duration::from_millis(20));
        let mut n = 0;
        for k in 0..5u64 {
            n += usize::from(d.accept(true, k * 100 * MS));
            n += usize::from(d.accept(false, (k * 100 + 50) * MS));
        }
        assert_eq!(n, 5);
        let mut d = Debouncer::new(Duration::ZERO);
        assert!(d.accept(true, 5) && d.accept(true, 5));
        assert!(!d.accept(false, 6));
    }

    #[test]
    fn clock_going_backwards_is_not_a_bounce() {
        let mut d = Debouncer::new(Duration::from_millis(30));
        assert!(d.accept(true, 10_000 * MS));
        assert!(d.accept(true, 5 * MS));
    }

    #[test]
    fn sleep_returns_early_when_stopped() {
        let stop = AtomicBool::new(true);
        assert!(!sleep_unless_stopped(&stop, Duration::from_secs(60)));
        let stop = AtomicBool::new(false);
        assert!(sleep_unless_stopped(&stop, Duration::from_millis(1)));
    }
}
