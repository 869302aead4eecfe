//! A single-slot, drop-oldest hand-over between a device thread and the
//! frame loop, for large values (camera images) that must not be copied
//! twice or allocated per frame.
//!
//! Triple buffering by swapping: the producer fills its own buffer, then
//! swaps it with the shared slot under a short lock; the consumer swaps the
//! shared slot with its own buffer. Nothing is allocated after `new`, nobody
//! waits on the other beyond the swap, and a frame the consumer never took
//! is overwritten and counted as dropped.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

struct Slot<T> {
    value: T,
    fresh: bool,
    closed: bool,
}

/// The shared slot.
pub struct Mailbox<T> {
    slot: Mutex<Slot<T>>,
    ready: Condvar,
    dropped: AtomicU64,
    delivered: AtomicU64,
}

/// What [`Mailbox::take`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Take {
    /// A fresh value was swapped into the caller's buffer.
    Fresh,
    /// Nothing new within the timeout.
    Timeout,
    /// The producer has closed the mailbox.
    Closed,
}

impl<T> Mailbox<T> {
    /// A mailbox whose shared slot starts as `initial` (not fresh).
    pub fn new(initial: T) -> Self {
        Mailbox {
            slot: Mutex::new(Slot {
                value: initial,
                fresh: false,
                closed: false,
            }),
            ready: Condvar::new(),
            dropped: AtomicU64::new(0),
            delivered: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Slot<T>> {
        // A panicking holder cannot leave a half-swapped value: swaps are atomic
        // with respect to the data, so a poisoned lock is still consistent.
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Producer: publishes `buf` (swapping the previous shared value back
    /// into `buf` for reuse).
    pub fn put(&self, buf: &mut T) {
        let mut s = self.lock();
        std::mem::swap(&mut s.value, buf);
        if s.fresh {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        s.fresh = true;
        drop(s);
        self.ready.notify_one();
    }

    /// Producer: no more values will come.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Consumer: waits at most `timeout` for a fresh value and swaps it into `buf`.
    pub fn take(&self, buf: &mut T, timeout: Duration) -> Take {
        let mut s = self.lock();
        if !s.fresh && !s.closed && !timeout.is_zero() {
            s = self
                .ready
                .wait_timeout_while(s, timeout, |s| !s.fresh && !s.closed)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        if s.fresh {
            std::mem::swap(&mut s.value, buf);
            s.fresh = false;
            self.delivered.fetch_add(1, Ordering::Relaxed);
            Take::Fresh
        } else if s.closed {
            Take::Closed
        } else {
            Take::Timeout
        }
    }

    /// Values overwritten before the consumer took them.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Values the consumer took.
    pub fn delivered(&self) -> u64 {
        self.delivered.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn newest_wins_and_drops_are_counted() {
        let m = Mailbox::new(0u32);
        let mut p = 1;
        m.put(&mut p);
        let mut p = 2;
        m.put(&mut p);
        let mut c = 0;
        assert_eq!(m.take(&mut c, Duration::ZERO), Take::Fresh);
        assert_eq!(c, 2);
        assert_eq!(m.dropped(), 1);
        assert_eq!(m.take(&mut c, Duration::from_millis(5)), Take::Timeout);
        m.close();
        assert_eq!(m.take(&mut c, Duration::from_secs(5)), Take::Closed);
    }

    #[test]
    fn threads_hand_over_without_loss_of_order() {
        let m = Arc::new(Mailbox::new(0u64));
        let prod = {
            let m = m.clone();
            std::thread::spawn(move || {
                for i in 1..=2000u64 {
                    let mut v = i;
                    m.put(&mut v);
                }
                m.close();
            })
        };
        let mut last = 0;
        let mut got = 0;
        loop {
            let mut v = 0;
            match m.take(&mut v, Duration::from_secs(5)) {
                Take::Fresh => {
                    assert!(v > last, "values went backwards: {v} after {last}");
                    last = v;
                    got += 1;
                }
                Take::Closed => break,
                Take::Timeout => panic!("producer stalled"),
            }
        }
        prod.join().unwrap();
        assert_eq!(got + m.dropped(), 2000);
    }
}
