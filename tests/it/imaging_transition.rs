//! Transitions: monotone interpolation from A to B, the K-th frame equal
//! to B, the cross-fade fallback, and the modes.

use fitmirror::imaging::GarmentLayer;
use fitmirror::imaging::transition::{
    Transition, TransitionKind, TransitionMode, TransitionParams,
};

/// A layer holding a soft textured disc centred at `(cx, cy)`.
fn disc(w: u32, h: u32, cx: f32, cy: f32) -> GarmentLayer {
    let mut l = GarmentLayer::new(w, h);
    let r = 30.0f32;
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - cx, y as f32 - cy);
            let d = (dx * dx + dy * dy).sqrt();
            let a = (r - d + 0.5).clamp(0.0, 1.0);
            if a == 0.0 {
                continue;
            }
            let tex = 0.5 + 0.5 * (0.3 * dx).sin() * (0.23 * dy).cos();
            let c = (a * 255.0 * (0.3 + 0.7 * tex)).round() as u8;
            l.image.set_pixel(
                x,
                y,
                [
                    c,
                    (a * 120.0) as u8,
                    (a * 60.0) as u8,
                    (a * 255.0).round() as u8,
                ],
            );
        }
    }
    l.bbox = [
        (cx - r - 2.0).max(0.0) as u32,
        (cy - r - 2.0).max(0.0) as u32,
        ((cx + r + 3.0) as u32).min(w),
        ((cy + r + 3.0) as u32).min(h),
    ];
    l
}

fn centroid_x(l: &GarmentLayer) -> f64 {
    let (mut s, mut n) = (0.0f64, 0.0f64);
    for y in 0..l.image.height {
        for x in 0..l.image.width {
            let a = l.image.pixel(x, y)[3] as f64;
            s += a * x as f64;
            n += a;
        }
    }
    s / n
}

#[test]
fn flow_transition_moves_monotonically_and_ends_on_b() {
    let (w, h) = (200u32, 120u32);
    let a = disc(w, h, 90.0, 60.0);
    let b = disc(w, h, 97.0, 61.0);
    let mut t = Transition::new(w, h, &TransitionParams::default());
    let start = t.begin(&a, &b);
    assert_eq!(start.kind, TransitionKind::Flow, "{start:?}");
    assert!(start.residual_flow < start.residual_still);
    let mut out = GarmentLayer::new(w, h);
    let mut xs = vec![centroid_x(&a)];
    for k in 1..=5 {
        let more = t.step(&b, &mut out);
        assert_eq!(more, k < 5);
        xs.push(centroid_x(&out));
    }
    xs.push(centroid_x(&b));
    for w2 in xs.windows(2) {
        assert!(w2[1] >= w2[0] - 0.05, "not monotone: {xs:?}");
    }
    // It moves (not a cut at the end) and the K-th frame is B.
    assert!(xs[2] > xs[0] + 1.0 && xs[2] < xs[6] - 1.0, "{xs:?}");
    assert!(out.image == b.image, "K-th frame differs from B");
    // Past the end, steps pass B through.
    assert!(!t.step(&b, &mut out));
    assert!(out.image == b.image);
}

#[test]
fn crossfade_is_monotone_and_ends_on_b() {
    let (w, h) = (120u32, 90u32);
    let a = disc(w, h, 50.0, 45.0);
    let b = disc(w, h, 70.0, 45.0);
    let p = TransitionParams {
        mode: TransitionMode::Crossfade,
        frames: 4,
        ..TransitionParams::default()
    };
    let mut t = Transition::new(w, h, &p);
    assert_eq!(t.begin(&a, &b).kind, TransitionKind::Crossfade);
    let mut out = GarmentLayer::new(w, h);
    let dist = |l: &GarmentLayer| -> u64 {
        l.image
            .data
            .iter()
            .zip(&b.image.data)
            .map(|(x, y)| (*x as i32 - *y as i32).unsigned_abs() as u64)
            .sum()
    };
    let mut last = dist(&a);
    for _ in 0..4 {
        t.step(&b, &mut out);
        let d = dist(&out);
        assert!(d < last, "distance to B must fall: {d} after {last}");
        last = d;
    }
    assert_eq!(last, 0);
}

#[test]
fn unexplainable_change_falls_back_to_crossfade() {
    let (w, h) = (160u32, 120u32);
    let a = disc(w, h, 60.0, 60.0);
    // B: the same shape, but its texture replaced by a noise pattern no
    // displacement can produce.
    let mut b = disc(w, h, 60.0, 60.0);
    let mut s = 12345u32;
    for px in b.image.data.chunks_exact_mut(4) {
        if px[3] > 0 {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let v = ((s >> 16) % 256) as u8;
            px[0] = v.min(px[3]);
            px[1] = (255 - v).min(px[3]);
        }
    }
    let p = TransitionParams {
        untrusted_crossfade: true,
        ..TransitionParams::default()
    };
    let mut t = Transition::new(w, h, &p);
    let st = t.begin(&a, &b);
    assert_eq!(st.kind, TransitionKind::Crossfade, "{st:?}");
    // By default such a change is a cut.
    let mut c = Transition::new(w, h, &TransitionParams::default());
    let sc = c.begin(&a, &b);
    assert_eq!(sc.kind, TransitionKind::Cut, "{sc:?}");
    assert!(sc.residual_flow > 0.0 && !c.is_active());
    let mut out = GarmentLayer::new(w, h);
    for _ in 0..5 {
        t.step(&b, &mut out);
    }
    assert!(out.image == b.image);
}

#[test]
fn mode_off_cuts() {
    let (w, h) = (64u32, 48u32);
    let a = disc(w, h, 20.0, 20.0);
    let b = disc(w, h, 40.0, 25.0);
    let p = TransitionParams {
        mode: TransitionMode::Off,
        ..TransitionParams::default()
    };
    let mut t = Transition::new(w, h, &p);
    assert_eq!(t.begin(&a, &b).kind, TransitionKind::Cut);
    let mut out = GarmentLayer::new(w, h);
    assert!(!t.step(&b, &mut out));
    assert!(out.image == b.image);
    assert!(TransitionParams { frames: 0, ..p }.validate().is_err());
}
