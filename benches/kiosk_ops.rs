//! The kiosk's per-frame operations: selector queue hand-over, systemd
//! notifications, gesture recognition.

use std::os::unix::net::UnixDatagram;
use std::time::{Duration, Instant};

use criterion::{Criterion, black_box, criterion_group, criterion_main};
use fitmirror::hw::SelectorAction;
use fitmirror::hw::selector::gesture::{GestureDetector, GestureParams};
use fitmirror::hw::selector::queue::ActionQueue;
use fitmirror::kiosk::notify::Notifier;
use fitmirror::skeleton::{Joint, Skeleton};

fn queue(c: &mut Criterion) {
    let q = ActionQueue::new(64);
    c.bench_function("queue push+pop", |b| {
        b.iter(|| {
            q.push(black_box(SelectorAction::Next));
            black_box(q.try_pop())
        })
    });
}

fn notify(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("n.sock");
    let server = UnixDatagram::bind(&path).unwrap();
    let mut n = Notifier::connect(path.to_str().unwrap(), Some(Duration::from_secs(5))).unwrap();
    let t0 = Instant::now();
    n.watchdog_tick(t0).unwrap();
    let mut buf = [0u8; 1024];
    server.recv(&mut buf).unwrap();
    c.bench_function("watchdog_tick (not due)", |b| {
        b.iter(|| black_box(n.watchdog_tick(black_box(t0 + Duration::from_millis(10)))))
    });
    c.bench_function("status_fmt send + recv", |b| {
        b.iter(|| {
            n.status_fmt(format_args!(
                "fitting, {:.1} fps, garment {}",
                29.97, "Blue dress"
            ))
            .unwrap();
            black_box(server.recv(&mut buf).unwrap())
        })
    });
}

fn gesture(c: &mut Criterion) {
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
            j[Joint::HandLeft.index()] = [-0.2, 0.2, 2.4];
            Skeleton::tracked(i as f64 * 33.3, j)
        })
        .collect();
    let mut d = GestureDetector::new(GestureParams {
        enabled: true,
        ..Default::default()
    });
    let mut i = 0usize;
    let mut t = 0.0f64;
    c.bench_function("gesture update (one frame)", |b| {
        b.iter(|| {
            let mut s = frames[i % frames.len()];
            t += 33.3;
            s.t_ms = t;
            i += 1;
            black_box(d.update(black_box(&s)))
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(30);
    targets = queue, notify, gesture
}
criterion_main!(benches);
