//! Allocation tests: a counting global allocator proves that the steady-state
//! per-frame paths allocate nothing. Counts are per thread, so tests running
//! in parallel do not see each other's allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; the counter is a thread-local
// Cell with a const initialiser, which itself never allocates.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by this thread so far.
pub fn allocations() -> u64 {
    ALLOCS.with(|c| c.get())
}

/// Runs `f` and returns how many allocations this thread made inside it.
pub fn count_allocs<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = allocations();
    let r = f();
    (r, allocations() - before)
}

#[test]
fn counter_sees_allocations() {
    let (v, n) = count_allocs(|| vec![1u8; 100]);
    assert_eq!(v.len(), 100);
    assert!(n >= 1);
    let (_, n) = count_allocs(|| 1 + 1);
    assert_eq!(n, 0);
}

#[test]
fn holt_filter_allocates_nothing() {
    use fitmirror::skeleton::Skeleton;
    use fitmirror::skeleton::filter::{HoltFilter, HoltParams};
    let mut f = HoltFilter::new(HoltParams::default());
    let mut s = Skeleton::tracked(0.0, [[0.1, 0.2, 2.0]; 20]);
    let (_, n) = count_allocs(|| {
        for i in 0..100 {
            s.joints[3][0] = i as f32 * 0.01;
            f.apply(&mut s);
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn transfer_step_allocates_nothing_after_warm_up() {
    use fitmirror::skeleton::filter::{HoltFilter, HoltParams};
    use fitmirror::transfer::synthetic::{Gesture, SyntheticDb, track};
    use fitmirror::transfer::{Engine, FeatureMode, SearchMethod, TransferParams};
    let db = SyntheticDb::standard(2000, 4);
    let shopper = track(&Gesture::turn(), 1.3, 1.0, 60, 1.05);
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        for search in [SearchMethod::Exact, SearchMethod::Kdtree] {
            for lookahead_frames in [0, 10] {
                let p = TransferParams {
                    mode,
                    search,
                    lookahead_frames,
                    ..Default::default()
                };
                let mut filter = HoltFilter::new(HoltParams::default());
                let mut engine = Engine::new(db.view(), &p, None).unwrap();
                // Warm-up: fill the look-ahead and motion windows.
                for s in &shopper[..20] {
                    let mut s = *s;
                    filter.apply(&mut s);
                    engine.push(db.view(), &s);
                }
                let (decided, n) = count_allocs(|| {
                    let mut decided = 0;
                    for s in &shopper[20..] {
                        let mut s = *s;
                        filter.apply(&mut s);
                        decided += engine.push(db.view(), &s).is_some() as usize;
                        decided += (!engine.candidates().is_empty()) as usize;
                    }
                    engine.flush(db.view(), &mut |_| decided += 1);
                    engine.reset();
                    filter.reset();
                    decided
                });
                assert!(decided > 40);
                assert_eq!(
                    n, 0,
                    "{mode:?} {search:?} M={lookahead_frames}: {n} allocations"
                );
            }
        }
    }
}
