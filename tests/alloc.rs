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
fn garment_frame_access_allocates_nothing() {
    use fitmirror::garment::{
        FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, WriteOptions,
    };
    use fitmirror::imaging::RgbaImage;
    use fitmirror::skeleton::{Intrinsics, Skeleton};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.garment");
    let meta = GarmentMeta {
        name: "a".into(),
        display_name: "A".into(),
        intrinsics: Intrinsics::default(),
        matte: Matte::Blue,
        created_unix_s: 0,
    };
    let mut w = GarmentWriter::create(&path, meta, WriteOptions::default(), 8).unwrap();
    let crop = RgbaImage::filled(30, 40, [10, 20, 30, 255]);
    for i in 0..8u32 {
        let s = Skeleton::tracked(i as f64, [[0.1, 0.2, 2.0 + i as f32 * 0.01]; 20]);
        let m = FrameMeta {
            clip: 0,
            index_in_clip: i,
            skeleton: s,
            joints_2d: [[5.0, 6.0]; 20],
            origin: [1, 2],
            source_frame: i,
        };
        w.push(&m, crop.view()).unwrap();
    }
    w.finish().unwrap();
    let db = GarmentDb::open(&path, &OpenOptions::default()).unwrap();
    let (sum, n) = count_allocs(|| {
        let mut sum = 0usize;
        // First use (checksum) and later uses, hints and the view.
        for round in 0..3 {
            for i in 0..8u32 {
                let f = db.frame(i).unwrap();
                sum += f.pixels.data.len() + round;
            }
            db.advise(&[0, 3, 7, 100]);
            sum += db.view().pose.len();
        }
        sum
    });
    assert!(sum > 0);
    assert_eq!(n, 0, "frame/advise/view allocated {n} times");
}
