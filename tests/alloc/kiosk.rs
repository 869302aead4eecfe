//! Allocation tests of the kiosk's operations side: notifications, the
//! selector queue, gestures and the displays' per-frame calls.

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use fitmirror::hw::Display;
use fitmirror::kiosk::notify::Notifier;

use super::count_allocs;

#[test]
fn watchdog_and_status_allocate_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("n.sock");
    let server = UnixDatagram::bind(&path).unwrap();
    let mut n = Notifier::connect(path.to_str().unwrap(), Some(Duration::from_millis(1))).unwrap();
    let mut buf = [0u8; 1024];
    let t0 = Instant::now();
    let (_, allocs) = count_allocs(|| {
        for i in 0..200u32 {
            n.watchdog_tick(t0 + Duration::from_millis(u64::from(i) * 2))
                .unwrap();
            server.recv(&mut buf).unwrap();
            n.status_fmt(format_args!(
                "fitting, {:.1} fps, garment {}, frame {i}",
                29.9, "Blue dress"
            ))
            .unwrap();
            server.recv(&mut buf).unwrap();
            n.status("attract").unwrap();
            server.recv(&mut buf).unwrap();
        }
    });
    assert_eq!(allocs, 0);
}

#[test]
fn file_display_present_allocates_nothing() {
    use fitmirror::hw::display_file::{FileDisplay, NullDisplay};
    use fitmirror::imaging::pixfmt::FrameLayout;
    let tmp = tempfile::tempdir().unwrap();
    let mut d = FileDisplay::create(&tmp.path().join("f"), FrameLayout::xrgb8888(64, 32)).unwrap();
    let mut z = NullDisplay::new(FrameLayout::rgba8888(64, 32));
    let (_, allocs) = count_allocs(|| {
        for i in 0..50u8 {
            d.back_buffer().fill(i);
            d.present().unwrap();
            z.back_buffer().fill(i);
            z.present().unwrap();
        }
    });
    assert_eq!(allocs, 0);
}

#[test]
fn queue_push_pop_allocate_nothing() {
    use fitmirror::hw::SelectorAction;
    use fitmirror::hw::selector::queue::ActionQueue;
    let q = ActionQueue::new(4);
    let (_, allocs) = count_allocs(|| {
        for i in 0..1000u32 {
            // Overflow on purpose: drop-oldest must not allocate either.
            q.push(SelectorAction::Select(i));
            q.push(SelectorAction::Next);
            q.push(SelectorAction::Previous);
            let _ = q.try_pop();
            let _ = q.pop_timeout(Duration::ZERO);
        }
    });
    assert_eq!(allocs, 0);
    assert!(q.dropped() > 0);
    // Steady state: 2 left + 3 pushed = 5 > 4 drops one, 2 popped.
    assert_eq!(q.len(), 2);
}

#[test]
fn gesture_update_allocates_nothing() {
    use fitmirror::hw::selector::gesture::{GestureDetector, GestureParams};
    use fitmirror::skeleton::{Joint, Skeleton};
    let mut d = GestureDetector::new(GestureParams {
        enabled: true,
        ..Default::default()
    });
    let mut joints = [[0.0f32, 0.0, 2.5]; 20];
    joints[Joint::ShoulderCenter.index()] = [0.0, 0.5, 2.5];
    joints[Joint::ShoulderLeft.index()] = [-0.18, 0.47, 2.5];
    joints[Joint::ShoulderRight.index()] = [0.18, 0.47, 2.5];
    joints[Joint::Head.index()] = [0.0, 0.7, 2.5];
    let frames: Vec<Skeleton> = (0..300)
        .map(|i| {
            let mut j = joints;
            let f = (i as f32 * 0.1).sin();
            j[Joint::HandRight.index()] = [0.3 * f, 0.45, 2.2];
            j[Joint::HandLeft.index()] = [-0.2, 0.8 + 0.1 * f, 2.4];
            Skeleton::tracked(i as f64 * 33.3, j)
        })
        .collect();
    let (_, allocs) = count_allocs(|| {
        for s in &frames {
            std::hint::black_box(d.update(s));
        }
    });
    assert_eq!(allocs, 0);
}

#[test]
fn telemetry_counters_status_and_metrics_allocate_nothing_after_warm_up() {
    use fitmirror::kiosk::metrics::{self, Counters, DeviceReport, DeviceSide, ProcessFacts};
    use fitmirror::kiosk::pipeline::FrameReport;
    use fitmirror::kiosk::recent::RecentErrors;
    use fitmirror::kiosk::state::State;
    use fitmirror::kiosk::stats::{Stage, Stats};
    use fitmirror::kiosk::status::{StatusFile, StatusView};

    let tmp = tempfile::tempdir().unwrap();
    let mut file = StatusFile::new(&tmp.path().join("status.json")).unwrap();
    let errors = RecentErrors::new();
    let dev = |name| DeviceReport {
        name,
        up: true,
        failed: false,
        failures: 0,
        reopens: 0,
        dropped: 0,
    };
    let side = DeviceSide {
        devices: [dev("camera"), dev("skeleton")],
        feed: Some(Default::default()),
        display_errors: 0,
    };
    let facts = ProcessFacts {
        version: "0",
        start_unix_s: 1.0,
        allocations: Some(1),
        rss_bytes: Some(1),
        garments: 1,
    };
    let mut c = Counters::new(0.0);
    c.on_selection("a");
    let mut stats = Stats::default();
    let mut rep = FrameReport {
        state: Some(State::Fitting),
        shopper: true,
        ..FrameReport::default()
    };
    rep.stage_ms[Stage::Frame as usize] = 2.0;
    let mut text = String::new();
    let view = |frames| StatusView {
        started_unix_ms: 0,
        uptime_s: 1.0,
        running: true,
        state: "fitting",
        state_for_s: 1.0,
        garment: "a",
        garment_display_name: "Garment a",
        garments: 1,
        fps: 30.0,
        frame_p50_ms: 1.0,
        frame_p99_ms: 2.0,
        sessions: 0,
        frames_total: frames,
        devices: &side.devices,
        errors: &errors,
    };
    // Warm-up: the buffers grow to their size once.
    errors.record("error", |o| {
        let _ = std::fmt::Write::write_str(o, "camera source failed");
    });
    file.write(&view(0)).unwrap();
    metrics::render(&mut text, &c, &side, &facts, 1000.0);
    let (_, n) = count_allocs(|| {
        for i in 0..100u64 {
            stats.jumps = i / 10;
            c.on_frame(&rep, &stats, 0.5);
            c.on_selection("a");
            if i % 10 == 0 {
                errors.record("warn", |o| {
                    let _ = std::fmt::Write::write_fmt(o, format_args!("late frame {i}"));
                });
                file.write(&view(i)).unwrap();
                metrics::render(&mut text, &c, &side, &facts, 1000.0 + i as f64);
                c.restart_window(1000.0 + i as f64);
            }
        }
    });
    assert_eq!(n, 0);
    assert!(text.contains("fitmirror_frames_total 91\n"), "{text}");
}
