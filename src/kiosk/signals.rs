//! Process signals as flags the frame loop polls: SIGTERM and SIGINT ask to
//! stop, SIGHUP asks to reload the configuration, SIGUSR1 asks for a stats
//! line. The handlers (signal-hook's `flag` module) only store to atomics,
//! which is async-signal-safe; the loop reads them with plain atomic loads
//! and swaps, so polling never allocates or blocks.
//!
//! Invariants: handlers stay installed for the life of the process
//! (signal-hook cannot restore the default action, so uninstalling SIGTERM
//! would make the daemon ignore it); install once, early in `run`. A second
//! SIGINT while a stop is already pending ends the process at once with exit
//! status 130 (an operator pressing Ctrl-C twice); a second SIGTERM does not,
//! so systemd's stop always goes through the orderly path.

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM, SIGUSR1};

/// Exit status of the immediate exit on a second SIGINT (128 + SIGINT).
pub const SECOND_SIGINT_EXIT: i32 = 130;

/// Errors installing the handlers.
#[derive(Debug, thiserror::Error)]
#[error("cannot install the {signal} handler")]
pub struct SignalError {
    pub signal: &'static str,
    #[source]
    pub source: io::Error,
}

/// The flags set by the signal handlers.
#[derive(Clone, Debug)]
pub struct Signals {
    stop: Arc<AtomicBool>,
    reload: Arc<AtomicBool>,
    stats: Arc<AtomicBool>,
}

impl Signals {
    /// Installs the handlers for SIGTERM, SIGINT, SIGHUP and SIGUSR1.
    pub fn install() -> Result<Signals, SignalError> {
        let s = Signals {
            stop: Arc::new(AtomicBool::new(false)),
            reload: Arc::new(AtomicBool::new(false)),
            stats: Arc::new(AtomicBool::new(false)),
        };
        let err = |signal| move |source| SignalError { signal, source };
        // Order matters: the conditional exit must see the flag as it was
        // before this SIGINT set it.
        signal_hook::flag::register_conditional_shutdown(
            SIGINT,
            SECOND_SIGINT_EXIT,
            Arc::clone(&s.stop),
        )
        .map_err(err("SIGINT"))?;
        signal_hook::flag::register(SIGINT, Arc::clone(&s.stop)).map_err(err("SIGINT"))?;
        signal_hook::flag::register(SIGTERM, Arc::clone(&s.stop)).map_err(err("SIGTERM"))?;
        signal_hook::flag::register(SIGHUP, Arc::clone(&s.reload)).map_err(err("SIGHUP"))?;
        signal_hook::flag::register(SIGUSR1, Arc::clone(&s.stats)).map_err(err("SIGUSR1"))?;
        Ok(s)
    }

    /// True once SIGTERM or SIGINT arrived (or [`Signals::request_stop`]).
    #[inline]
    pub fn is_stop_requested(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// True (once) after each SIGHUP burst.
    #[inline]
    pub fn take_reload(&self) -> bool {
        self.reload.swap(false, Ordering::Relaxed)
    }

    /// True (once) after each SIGUSR1 burst.
    #[inline]
    pub fn take_stats(&self) -> bool {
        self.stats.swap(false, Ordering::Relaxed)
    }

    /// Asks for a stop from inside the process (a fatal error, a test).
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::Relaxed);
    }

    /// The stop flag, to hand to device threads so they end with the loop.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.stop)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raised_signals_set_the_flags() {
        let s = Signals::install().unwrap();
        assert!(!s.take_reload());
        signal_hook::low_level::raise(SIGHUP).unwrap();
        assert!(s.take_reload());
        assert!(!s.take_reload(), "a reload request is taken once");
        signal_hook::low_level::raise(SIGUSR1).unwrap();
        signal_hook::low_level::raise(SIGUSR1).unwrap();
        assert!(s.take_stats());
        assert!(!s.take_stats());
        assert!(!s.is_stop_requested());
        signal_hook::low_level::raise(SIGTERM).unwrap();
        assert!(s.is_stop_requested());
        assert!(s.stop_flag().load(Ordering::Relaxed));
    }
}
