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
fn udp_receive_path_allocates_nothing() {
    use fitmirror::hw::udp::{self, MAX_BINARY_LEN, UdpOptions, UdpSkeletonSource};
    use fitmirror::hw::{Body, SkeletonFrame, SkeletonSource};
    use fitmirror::skeleton::Skeleton;
    use std::time::Duration;
    let mut src = UdpSkeletonSource::bind(UdpOptions {
        bind: "127.0.0.1:0".parse().unwrap(),
        ..UdpOptions::default()
    })
    .unwrap();
    let to = src.local_addr();
    let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut frame = SkeletonFrame::default();
    frame.push(Body {
        id: 1,
        skeleton: Skeleton::tracked(0.0, [[0.1, 0.2, 2.0]; 20]),
    });
    let mut buf = [0u8; MAX_BINARY_LEN];
    let mut json = String::new();
    for seq in 0..40u64 {
        if seq % 2 == 0 {
            let n = udp::encode_binary(&frame, seq, seq, &mut buf).unwrap();
            tx.send_to(&buf[..n], to).unwrap();
        } else {
            json.clear();
            udp::encode_json(&frame, seq, seq, &mut json);
            tx.send_to(json.as_bytes(), to).unwrap();
        }
    }
    let mut out = SkeletonFrame::default();
    // Warm-up: the first poll sets the socket timeout mode.
    assert!(src.poll(&mut out, Duration::from_millis(500)).unwrap());
    let (got, n) = count_allocs(|| {
        let mut got = 0;
        while got < 39 && src.poll(&mut out, Duration::from_millis(500)).unwrap() {
            got += 1;
        }
        got
    });
    assert_eq!(got, 39);
    assert_eq!(n, 0);
}

#[test]
fn replay_sources_allocate_nothing_per_frame() {
    use fitmirror::hw::replay::{
        NeutralColour, ReplayColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions,
    };
    use fitmirror::hw::{ColourSource, SkeletonFrame, SkeletonSource};
    use fitmirror::imaging::RgbaImage;
    use fitmirror::skeleton::{Skeleton, Track};
    use std::time::Duration;
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("frames")).unwrap();
    for i in 0..3u8 {
        image::RgbImage::from_pixel(8, 6, image::Rgb([i, 2, 3]))
            .save(dir.path().join(format!("frames/{i:06}.png")))
            .unwrap();
    }
    let opts = ReplayOptions {
        paced: false,
        looping: true,
        ..ReplayOptions::default()
    };
    let mut colour = ReplayColour::open(dir.path(), opts.clone()).unwrap();
    let mut neutral = NeutralColour::grey(8, 6, opts).unwrap();
    let mut track = Track::default();
    for i in 0..5 {
        track.push(0, Skeleton::tracked(i as f64 * 33.3, [[0.1, 0.2, 2.0]; 20]));
    }
    let mut skel = ReplaySkeleton::from_track(
        track,
        std::path::Path::new("mem"),
        TrackReplayOptions {
            paced: false,
            looping: true,
            ..TrackReplayOptions::default()
        },
    )
    .unwrap();
    let mut img = RgbaImage::new(8, 6);
    let mut f = SkeletonFrame::default();
    colour.next_frame(&mut img, Duration::ZERO).unwrap();
    let (_, n) = count_allocs(|| {
        for _ in 0..10 {
            colour
                .next_frame(&mut img, Duration::ZERO)
                .unwrap()
                .unwrap();
            neutral
                .next_frame(&mut img, Duration::ZERO)
                .unwrap()
                .unwrap();
            assert!(skel.poll(&mut f, Duration::ZERO).unwrap());
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn camera_conversions_allocate_nothing() {
    use fitmirror::hw::capture::{ColourConverter, DepthConverter, PixelFormat};
    use fitmirror::hw::convert::{self, DisparityBits, DisparityTable};
    use fitmirror::imaging::RgbaImage;
    let (w, h) = (64u32, 48u32);
    let px = (w * h) as usize;
    let raw: Vec<u8> = (0..px * 3).map(|i| (i * 13) as u8).collect();
    let mut out = RgbaImage::new(w, h);
    let mut mm = vec![0u16; px];
    let table = DisparityTable::new(DisparityBits::Ten);
    let mut yuyv = ColourConverter::new(PixelFormat::Yuyv, w, h, 0).unwrap();
    let mut bayer = ColourConverter::new(PixelFormat::Grbg, w, h, 0).unwrap();
    let mut bgr = ColourConverter::new(PixelFormat::Bgr24, w, h, 0).unwrap();
    let z16 = DepthConverter::new(PixelFormat::Z16, w, h, 0).unwrap();
    let y10b = DepthConverter::new(PixelFormat::Y10b, w, h, 0).unwrap();
    let (_, n) = count_allocs(|| {
        for _ in 0..3 {
            yuyv.convert(&raw[..px * 2], &mut out).unwrap();
            bayer.convert(&raw[..px], &mut out).unwrap();
            bgr.convert(&raw, &mut out).unwrap();
            z16.convert(&raw[..px * 2], &mut mm).unwrap();
            y10b.convert(&raw[..px * 10 / 8], &mut mm).unwrap();
            convert::rgb24_to_rgba(&raw, w as usize * 3, w, h, &mut out.data).unwrap();
            convert::unpack_y10b(&raw, w as usize * 10 / 8, w, h, &mut mm).unwrap();
            table.apply(&mut mm);
            // Errors are values, not allocations.
            assert!(convert::yuyv_to_rgba(&raw[..10], 128, w, h, &mut out.data).is_err());
        }
    });
    assert_eq!(n, 0);
}
