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
fn render_composite_convert_allocate_nothing() {
    use fitmirror::imaging::convert::{ConvertParams, Converter};
    use fitmirror::imaging::pixfmt::FrameLayout;
    use fitmirror::imaging::placement::project_joints;
    use fitmirror::imaging::synth::{posed_joints, synth_garment};
    use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, blend};
    use fitmirror::skeleton::{Extrinsics, Intrinsics, JointState, Skeleton};

    let g = synth_garment(300, 400, [170, 40]);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let mut layer = GarmentLayer::new(640, 480);
    let mut cam = RgbaImage::filled(640, 480, [90, 100, 110, 255]);
    let layout = FrameLayout::xrgb8888(640, 480);
    let conv = Converter::new(640, 480, &layout, &ConvertParams::default(), r.level()).unwrap();
    let mut fb = vec![0u8; layout.frame_bytes()];
    let skel = Skeleton::tracked(0.0, [[0.05, 0.1, 2.0]; 20]);
    let states = [JointState::Tracked; 20];
    let (k, e) = (Intrinsics::default(), Extrinsics::default());
    let frame = g.frame();
    let (_, n) = count_allocs(|| {
        for i in 0..20 {
            let (uv, st) = project_joints(&skel, &k, &e);
            std::hint::black_box((uv, st));
            let shopper = posed_joints(&g.joints_2d, 1.0, [i as f32, 0.0], 0.02 * i as f32);
            let info = r.render(&frame, &shopper, &states, &mut layer);
            assert!(info.placed);
            blend::over(
                r.level(),
                &mut cam.view_mut(),
                &layer.image.view(),
                layer.bbox,
            );
            conv.convert(&cam.view(), &mut fb).unwrap();
        }
    });
    assert_eq!(n, 0);
}
#[path = "alloc/kiosk.rs"]
mod kiosk;

#[path = "alloc/tracker.rs"]
mod tracker;

#[test]
fn transition_allocates_nothing() {
    use fitmirror::imaging::synth::{posed_joints, synth_garment};
    use fitmirror::imaging::transition::{Transition, TransitionParams};
    use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams};
    use fitmirror::skeleton::JointState;

    let g = synth_garment(300, 400, [170, 40]);
    let g2 = synth_garment(290, 390, [176, 46]);
    let st = [JointState::Tracked; 20];
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let (mut a, mut b, mut out) = (
        GarmentLayer::new(640, 480),
        GarmentLayer::new(640, 480),
        GarmentLayer::new(640, 480),
    );
    let mut t = Transition::new(640, 480, &TransitionParams::default());
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 0.0], 0.3);
    r.render(&g.frame(), &shopper, &st, &mut a);
    r.render(&g2.frame(), &shopper, &st, &mut b);
    let (_, n) = count_allocs(|| {
        for _ in 0..2 {
            t.begin(&a, &b);
            while t.step(&b, &mut out) {}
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
    use fitmirror::studio::raster::RasterParams;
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
    let mut fr = FrameRenderer::new(k, RasterParams::default());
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

#[test]
fn camera_conversions_allocate_nothing() {
    use fitmirror::hw::capture::{ColourConverter, DepthConverter, PixelFormat};
    use fitmirror::imaging::RgbaImage;
    use fitmirror::imaging::camera_formats::{self as convert, DisparityBits, DisparityTable};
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

/// Read plus write system calls of this thread so far (`syscr + syscw` of
/// `/proc/thread-self/io`).
fn thread_io_calls() -> u64 {
    let s = std::fs::read_to_string("/proc/thread-self/io").expect("/proc/thread-self/io");
    s.lines()
        .filter(|l| l.starts_with("syscr:") || l.starts_with("syscw:"))
        .filter_map(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        .sum()
}

#[test]
fn kiosk_pipeline_steady_state_allocates_nothing() {
    use fitmirror::config::Config;
    use fitmirror::garment::build::{BuildInputs, BuildParams, build};
    use fitmirror::hw::{Body, SkeletonFrame};
    use fitmirror::imaging::RgbaImage;
    use fitmirror::kiosk::pipeline::{Pipeline, open_garments};
    use fitmirror::skeleton::Track;
    use fitmirror::studio::capture::{CaptureSpec, camera, render_capture};
    use fitmirror::studio::garments::GarmentKind;
    use fitmirror::studio::motion::MotionSpec;

    let (w, h) = (160u32, 120u32);
    let tmp = tempfile::tempdir().unwrap();
    let mut cap = CaptureSpec::new(
        GarmentKind::Dress,
        vec![
            MotionSpec::parse("turn-fast").unwrap(),
            MotionSpec::parse("wave").unwrap(),
        ],
    );
    cap.frames = Some(80);
    cap.width = w;
    cap.height = h;
    render_capture(&cap, &tmp.path().join("cap"), &|_, _| {}).unwrap();
    std::fs::create_dir_all(tmp.path().join("g")).unwrap();
    build(
        &BuildInputs {
            frames_dir: tmp.path().join("cap/frames"),
            skeleton: tmp.path().join("cap/skeleton.csv"),
            masks_dir: None,
            out: tmp.path().join("g/dress.garment"),
            name: "dress".into(),
            display_name: "Dress".into(),
            intrinsics: Some(camera(w, h)),
            created_unix_s: 0,
        },
        &BuildParams::default(),
        false,
    )
    .unwrap();
    let k = camera(w, h);
    let text = format!(
        "[garments]\ndir = \"{}\"\n[camera]\nsource = \"neutral\"\nwidth = {w}\nheight = {h}\n\
         [camera.intrinsics]\nwidth = {w}\nheight = {h}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
         [engagement]\nengage_after_ms = 0\n",
        tmp.path().join("g").display(),
        k.fx,
        k.fy,
        k.cx,
        k.cy
    );
    let (cfg, _) = Config::from_str(&text, &tmp.path().join("c.toml")).unwrap();
    let mut p = Pipeline::new(&cfg, open_garments(&cfg), 0.0).unwrap();
    // The display end too: the steady state's fused composite + conversion
    // (and the composed path's plain conversion) into a framebuffer.
    let mut out = fitmirror::kiosk::output::Output::with_display(
        Box::new(fitmirror::hw::display_file::NullDisplay::new(
            fitmirror::imaging::pixfmt::FrameLayout::xrgb8888(w, h),
        )),
        &cfg,
        w,
        h,
        fitmirror::imaging::SimdLevel::detect(),
    )
    .unwrap();
    let mut fused = 0u32;
    // The clothing model's own motion, played back as a shopper, twice
    // (jumps and transitions happen at the loop point).
    let track = Track::read(&tmp.path().join("cap/skeleton.csv")).unwrap();
    let colour = RgbaImage::filled(w, h, [90, 100, 110, 255]);
    let mut frame = SkeletonFrame::default();
    frame.push(Body {
        id: 1,
        skeleton: track.frames[0],
    });
    let mut t = 0.0;
    let mut step = |p: &mut Pipeline, i: usize| {
        frame.bodies[0].skeleton = track.frames[i % track.len()];
        let r = p.step(&colour, &frame, t, true);
        p.overlay();
        let screen = p.screen();
        fused += (!screen.layers().is_empty()) as u32;
        out.show_screen(&screen).unwrap();
        t += 33.3;
        r
    };
    for i in 0..60 {
        step(&mut p, i);
    }
    let mut drawn = 0;
    let mut transitions = 0;
    // System calls: the read-ahead's `madvise` calls (counted on this
    // thread where they are made) and the read/write calls the kernel
    // counts for this thread (`/proc/thread-self/io`, whose own read is
    // measured by two reads in a row and subtracted).
    let io = || thread_io_calls();
    let (io_a, io_b) = (io(), io());
    let io_self = io_b - io_a;
    let advice0 = fitmirror::garment::advice_calls();
    let pipeline_advice0 = p.advice_calls();
    let io0 = io();
    let (_, n) = count_allocs(|| {
        for i in 60..260 {
            let r = step(&mut p, i);
            drawn += r.render.is_some_and(|r| r.placed) as u32;
            transitions += r.transition as u32;
        }
    });
    let io_calls = io() - io0 - io_self;
    let advice = fitmirror::garment::advice_calls() - advice0;
    assert!(
        pipeline_advice0 > 0,
        "the warm-up advised no block (the read-ahead is not wired)"
    );
    assert_eq!(
        advice, 0,
        "{advice} madvise calls in 200 steady-state frames"
    );
    assert_eq!(p.advice_calls(), pipeline_advice0);
    assert_eq!(
        io_calls, 0,
        "{io_calls} read/write system calls in 200 steady-state frames"
    );
    assert!(
        drawn > 150,
        "the garment was drawn in only {drawn} of 200 frames"
    );
    assert_eq!(
        n, 0,
        "{n} allocations in 200 steady-state frames ({transitions} in transition)"
    );
    assert!(
        fused > 150,
        "only {fused} of 260 frames took the fused path"
    );
}

#[test]
fn flow_with_refinement_allocates_nothing() {
    use fitmirror::imaging::flow::{DisFlow, FlowParams, GrayView};

    // Smaller than the size built for, odd sizes, at every SIMD level.
    let (w, h) = (101u32, 77u32);
    let img = |s: f32| -> Vec<u8> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32 + s, (i / w) as f32);
                (128.0 + 60.0 * (0.21 * x).sin() * (0.17 * y).cos()) as u8
            })
            .collect()
    };
    let (ia, ib) = (img(0.0), img(1.3));
    fn view(w: u32, h: u32, d: &[u8]) -> GrayView<'_> {
        GrayView {
            width: w,
            height: h,
            stride: w as usize,
            data: d,
        }
    }
    // The refined preset and the default (full-resolution finest level,
    // whose output planes are exchanged rather than copied).
    let refined = FlowParams::refined();
    assert!(refined.variational.outer > 0);
    for params in [refined, FlowParams::default()] {
        let mut dis = DisFlow::new(128, 96, &params);
        for &level in fitmirror::imaging::SimdLevel::available() {
            dis.set_level(level);
            for _ in 0..2 {
                let (r, n) = count_allocs(|| {
                    dis.compute(&view(w, h, &ia), &view(w, h, &ib))
                        .map(|f| f.u[0])
                });
                assert!(r.is_ok());
                assert_eq!(n, 0, "{n} allocations at {level:?} with {params:?}");
            }
        }
    }
}

#[test]
fn render_with_fused_composite_conversion_allocates_nothing() {
    use fitmirror::imaging::convert::{ConvertParams, Converter, Fit};
    use fitmirror::imaging::pixfmt::FrameLayout;
    use fitmirror::imaging::synth::{posed_joints, synth_garment};
    use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams, RgbaImage};
    use fitmirror::skeleton::JointState;

    let g = synth_garment(300, 400, [170, 40]);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let mut layer = GarmentLayer::new(640, 480);
    let cam = RgbaImage::filled(640, 480, [90, 100, 110, 255]);
    let states = [JointState::Tracked; 20];
    let frame = g.frame();
    // The unscaled SIMD path and the scaled, rotated gather path.
    let straight = FrameLayout::xrgb8888(640, 480);
    let rotated = FrameLayout::xrgb8888(720, 1280);
    let p = ConvertParams::default();
    let pr = ConvertParams {
        rotation_deg: 90,
        fit: Fit::Cover,
        ..p
    };
    let c1 = Converter::new(640, 480, &straight, &p, r.level()).unwrap();
    let c2 = Converter::new(640, 480, &rotated, &pr, r.level()).unwrap();
    let mut fb1 = vec![0u8; straight.frame_bytes()];
    let mut fb2 = vec![0u8; rotated.frame_bytes()];
    let (_, n) = count_allocs(|| {
        for i in 0..20 {
            let shopper = posed_joints(&g.joints_2d, 1.0, [i as f32, 0.0], 0.02 * i as f32);
            let info = r.render(&frame, &shopper, &states, &mut layer);
            assert!(info.placed);
            c1.convert_over(&cam.view(), &layer.image.view(), layer.bbox, &mut fb1)
                .unwrap();
            c2.convert_over(&cam.view(), &layer.image.view(), layer.bbox, &mut fb2)
                .unwrap();
        }
    });
    assert_eq!(n, 0);
}

#[test]
fn transfer_compact_exact_search_allocates_nothing() {
    use fitmirror::transfer::search::{CandidateSet, ExactSearch, SimdLevel, eligible_frames};
    use fitmirror::transfer::synthetic::{Gesture, SyntheticDb, track};
    use fitmirror::transfer::{FeatureMode, POSE_DIM, TransferParams, pose_vector};
    let db = SyntheticDb::standard(2000, 4);
    let view = db.view();
    let w = TransferParams::default().joint_weights.per_dim();
    let shopper = track(&Gesture::turn(), 1.3, 1.0, 40, 1.05);
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        let elig = eligible_frames(&view, false, 0);
        let mut s = ExactSearch::with_store(&view, mode, w, elig, 75, SimdLevel::detect(), true);
        assert!(s.is_compact());
        let mut out = CandidateSet::with_capacity(75);
        let (found, n) = count_allocs(|| {
            let mut found = 0;
            for sk in &shopper {
                let mut q = [0f32; POSE_DIM];
                pose_vector(sk, &mut q);
                s.push_query(&view, &q);
                s.top_n(&view, &mut out);
                found += out.len();
                found += (s.sq_distance(&view, 0) >= 0.0) as usize;
            }
            found
        });
        assert!(found >= 75 * shopper.len());
        assert_eq!(n, 0, "{mode:?}: {n} allocations");
    }
}

#[test]
fn garment_folder_watch_allocates_nothing_per_poll() {
    use fitmirror::kiosk::watch::{GarmentWatch, SETTLE};
    use std::time::Instant;
    let dir = tempfile::tempdir().unwrap();
    let mut w = GarmentWatch::new(dir.path()).unwrap();
    let t0 = Instant::now();
    // Events queued before the measured polls: a rename into place and noise.
    std::fs::write(dir.path().join(".a.garment.new"), b"x").unwrap();
    std::fs::rename(
        dir.path().join(".a.garment.new"),
        dir.path().join("a.garment"),
    )
    .unwrap();
    std::fs::write(dir.path().join("notes.txt"), b"x").unwrap();
    let (reported, n) = count_allocs(|| {
        let mut reported = 0;
        for i in 0..100u32 {
            if w.poll(t0 + SETTLE * (i / 50)) {
                reported += 1;
            }
        }
        reported
    });
    assert_eq!(reported, 1);
    assert_eq!(n, 0);
}

#[test]
fn keying_with_reused_scratch_allocates_nothing() {
    use fitmirror::garment::key::{KeyParams, KeyScratch, Source, key_frame, key_frame_into};
    use fitmirror::imaging::RgbaImage;

    // A 640x480 blue backdrop with a garment (soft-edged disc, a hole, a
    // speckle, a thin strand): every pass of the keyer has work.
    let (w, h) = (640u32, 480u32);
    let mut data = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - 320.0, y as f32 - 250.0);
            let r = (dx * dx + dy * dy).sqrt();
            let hole = ((x as f32 - 330.0).powi(2) + (y as f32 - 240.0).powi(2)).sqrt() < 3.0;
            let speckle = (40..42).contains(&x) && (40..42).contains(&y);
            let strand = (100..160).contains(&x) && y == 250;
            let t = ((140.0 - r) / 2.0).clamp(0.0, 1.0);
            let t = if hole {
                0.0
            } else if speckle || strand {
                1.0
            } else {
                t
            };
            let bg = [20.0, 40.0, 200.0];
            let fg = [180.0, 60.0, 50.0];
            for c in 0..3 {
                data.push((bg[c] * (1.0 - t) + fg[c] * t) as u8);
            }
        }
    }
    let src = Source {
        width: w,
        height: h,
        channels: 3,
        data: &data,
    };
    let p = KeyParams::default();
    let mut scratch = KeyScratch::default();
    let mut out = RgbaImage::new(0, 0);
    key_frame_into(&src, &p, &mut scratch, &mut out).unwrap();
    let (_, n) = count_allocs(|| {
        for _ in 0..3 {
            key_frame_into(&src, &p, &mut scratch, &mut out).unwrap();
        }
    });
    assert_eq!(n, 0, "{n} allocations keying 3 frames with reused scratch");
    // The same matte as the one-shot call.
    let once = key_frame(&src, &p).unwrap();
    assert_eq!(once.image.data, out.data);
    assert!(out.data.chunks_exact(4).any(|px| px[3] == 255));
}
