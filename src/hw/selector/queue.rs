//! A bounded hand-over queue that drops the oldest item when full: device
//! threads (selector inputs, and any source that must never block on a slow
//! consumer) push, the frame loop pops without waiting.
//!
//! Choice: a `Mutex` around a fixed ring plus a `Condvar` for consumers that
//! want to wait. Critical sections are a few word moves, contention is a
//! handful of pushes per second from input threads, and std's futex-based
//! mutex neither allocates nor spins; a lock-free ring would add `unsafe`
//! for no measurable gain at these rates.
//!
//! Invariants: the ring is allocated once in [`DropOldestQueue::new`]; `push`,
//! `try_pop` and `pop_timeout` never allocate. When full, `push` evicts the
//! oldest item, counts it in [`DropOldestQueue::dropped`] and hands it back
//! (so a caller queueing buffers can recycle it). A poisoned lock (a thread
//! panicked while holding it, which this code never does) is recovered, not
//! propagated: the ring's indices are updated before any user code runs.

use std::sync::{Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use crate::hw::SelectorAction;

struct Ring<T> {
    slots: Box<[Option<T>]>,
    head: usize,
    len: usize,
    pushed: u64,
    dropped: u64,
    /// Consumers blocked in `pop_timeout`: `push` signals the condvar only
    /// when there is one (a futex wake is a system call even with no
    /// waiter).
    waiters: usize,
}

/// A fixed-capacity multi-producer queue that drops the oldest item on overflow.
pub struct DropOldestQueue<T> {
    ring: Mutex<Ring<T>>,
    ready: Condvar,
    capacity: usize,
}

/// The queue that selector inputs (GPIO, keys, gestures) deliver into.
pub type ActionQueue = DropOldestQueue<SelectorAction>;

impl<T> DropOldestQueue<T> {
    /// A queue holding at most `capacity` items (0 is taken as 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        let slots: Box<[Option<T>]> = (0..capacity).map(|_| None).collect();
        DropOldestQueue {
            ring: Mutex::new(Ring {
                slots,
                head: 0,
                len: 0,
                pushed: 0,
                dropped: 0,
                waiters: 0,
            }),
            ready: Condvar::new(),
            capacity,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Ring<T>> {
        self.ring.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Appends `item`; when full, first removes and returns the oldest.
    pub fn push(&self, item: T) -> Option<T> {
        let mut r = self.lock();
        let cap = self.capacity;
        let evicted = if r.len == cap {
            let head = r.head;
            r.head = (head + 1) % cap;
            r.len -= 1;
            r.dropped += 1;
            r.slots[head].take()
        } else {
            None
        };
        let tail = (r.head + r.len) % cap;
        r.slots[tail] = Some(item);
        r.len += 1;
        r.pushed += 1;
        let wake = r.waiters > 0;
        drop(r);
        if wake {
            self.ready.notify_one();
        }
        evicted
    }

    fn pop_locked(r: &mut Ring<T>, cap: usize) -> Option<T> {
        if r.len == 0 {
            return None;
        }
        let head = r.head;
        r.head = (head + 1) % cap;
        r.len -= 1;
        r.slots[head].take()
    }

    /// The oldest item, without waiting.
    pub fn try_pop(&self) -> Option<T> {
        Self::pop_locked(&mut self.lock(), self.capacity)
    }

    /// The oldest item, waiting at most `timeout` for one.
    pub fn pop_timeout(&self, timeout: Duration) -> Option<T> {
        let deadline = Instant::now() + timeout;
        let mut r = self.lock();
        loop {
            if let Some(v) = Self::pop_locked(&mut r, self.capacity) {
                return Some(v);
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            r.waiters += 1;
            r = self
                .ready
                .wait_timeout(r, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
            r.waiters -= 1;
        }
    }

    /// Items waiting.
    pub fn len(&self) -> usize {
        self.lock().len
    }

    /// True when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Most items held at once.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Items evicted by overflow since creation.
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// Items pushed since creation.
    pub fn pushed(&self) -> u64 {
        self.lock().pushed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn fifo_then_drop_oldest() {
        let q = DropOldestQueue::new(3);
        assert_eq!(q.push(1), None);
        assert_eq!(q.push(2), None);
        assert_eq!(q.push(3), None);
        assert_eq!(q.push(4), Some(1));
        assert_eq!(q.push(5), Some(2));
        assert_eq!((q.len(), q.dropped(), q.pushed()), (3, 2, 5));
        assert_eq!(q.try_pop(), Some(3));
        assert_eq!(q.push(6), None);
        assert_eq!(q.try_pop(), Some(4));
        assert_eq!(q.try_pop(), Some(5));
        assert_eq!(q.try_pop(), Some(6));
        assert_eq!(q.try_pop(), None);
        assert!(q.is_empty());
    }

    #[test]
    fn zero_capacity_holds_one() {
        let q = DropOldestQueue::new(0);
        assert_eq!(q.capacity(), 1);
        q.push('a');
        assert_eq!(q.push('b'), Some('a'));
        assert_eq!(q.try_pop(), Some('b'));
    }

    #[test]
    fn pop_timeout_wakes_on_push_and_times_out_when_idle() {
        let q = Arc::new(DropOldestQueue::new(4));
        assert_eq!(q.pop_timeout(Duration::from_millis(10)), None);
        let q2 = Arc::clone(&q);
        let t = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            q2.push(7u32);
        });
        assert_eq!(q.pop_timeout(Duration::from_secs(5)), Some(7));
        t.join().unwrap();
    }

    #[test]
    fn many_producers_lose_nothing_but_the_counted_drops() {
        let q = Arc::new(DropOldestQueue::new(16));
        let threads: Vec<_> = (0..4)
            .map(|k| {
                let q = Arc::clone(&q);
                std::thread::spawn(move || {
                    for i in 0..1000u32 {
                        q.push(k * 1000 + i);
                    }
                })
            })
            .collect();
        let mut got = 0u64;
        for t in threads {
            t.join().unwrap();
        }
        while q.try_pop().is_some() {
            got += 1;
        }
        assert_eq!(q.pushed(), 4000);
        assert_eq!(got + q.dropped(), 4000);
        assert_eq!(got, 16);
    }
}
