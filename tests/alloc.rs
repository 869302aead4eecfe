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
fn studio_frame_rendering_allocates_nothing_after_warm_up() {
    use fitmirror::studio::body::{BodyLook, BodyParams};
    use fitmirror::studio::capture::{self, FrameRenderer, Key};
    use fitmirror::studio::garments::GarmentKind;
    use fitmirror::studio::motion::{MotionSpec, Performance, Procedural};
    use fitmirror::studio::render::RenderParams;
    let body = BodyParams::model();
    let perf = Performance::new(
        &[MotionSpec::procedural(Procedural::TurnFast)],
        &body.rig(),
        1,
    )
    .unwrap();
    let prep = capture::prepare(perf, Some(GarmentKind::Dress), 4, 30);
    let k = capture::camera(96, 72);
    let light = capture::light_map(&k, 0.3, 1);
    let bg = capture::backdrop(&k, Key::Blue, 1);
    let look = BodyLook::suit(Key::Blue.rgb());
    let (cloth, snaps) = prep.cloth.as_ref().unwrap();
    let mut fr = FrameRenderer::new(k, RenderParams::default());
    let render = |fr: &mut FrameRenderer, i: usize| {
        fr.frame(
            &prep.joints[i],
            &body,
            &look,
            Some((GarmentKind::Dress, Some((cloth, snaps[i].as_slice())))),
            &bg,
            &light,
            Some((Key::Blue.rgb(), 0.3, 4)),
            2.5,
            1,
            i as u64,
        )
    };
    render(&mut fr, 0);
    let (_, n) = count_allocs(|| {
        for i in 1..4 {
            render(&mut fr, i);
        }
    });
    assert_eq!(n, 0);
    assert!(fr.garment_alpha.contains(&255));
}
