//! Optical flow: synthetic motions recovered, Sintel accuracy reported,
//! every SIMD level against scalar, `.flo` round trip.

use fitmirror::imaging::SimdLevel;
use fitmirror::imaging::flow::io::{read_flo, write_flo};
use fitmirror::imaging::flow::{DisFlow, FlowError, FlowField, FlowParams, GrayView};

/// A smooth random texture: a sum of sinusoids of several scales.
fn texture(x: f32, y: f32) -> f32 {
    let mut v = 128.0;
    let waves = [
        (0.071f32, 0.033f32, 40.0f32, 0.3f32),
        (-0.029, 0.083, 35.0, 1.1),
        (0.131, -0.097, 22.0, 2.0),
        (0.047, 0.151, 18.0, 0.7),
        (-0.193, -0.041, 12.0, 1.9),
    ];
    for (kx, ky, a, ph) in waves {
        v += a * (kx * x + ky * y + ph).sin();
    }
    v.clamp(0.0, 255.0)
}

/// Image A, and B = A moved by `motion(x, y)` (B(x + m(x)) = A(x)), built by
/// sampling the analytic texture at the inverse of an affine map.
fn pair(w: u32, h: u32, a: [[f32; 3]; 2]) -> (Vec<u8>, Vec<u8>) {
    let mut ia = vec![0u8; (w * h) as usize];
    let mut ib = vec![0u8; (w * h) as usize];
    // Inverse of x' = M x + t.
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f32, y as f32);
            ia[(y * w + x) as usize] = texture(xf, yf).round() as u8;
            let (dx, dy) = (xf - a[0][2], yf - a[1][2]);
            let sx = (a[1][1] * dx - a[0][1] * dy) / det;
            let sy = (-a[1][0] * dx + a[0][0] * dy) / det;
            ib[(y * w + x) as usize] = texture(sx, sy).round() as u8;
        }
    }
    (ia, ib)
}

fn view(w: u32, h: u32, d: &[u8]) -> GrayView<'_> {
    GrayView {
        width: w,
        height: h,
        stride: w as usize,
        data: d,
    }
}

fn interior_epe(f: &FlowField, a: [[f32; 3]; 2], margin: u32) -> f32 {
    let (mut s, mut n) = (0.0f64, 0usize);
    for y in margin..f.height - margin {
        for x in margin..f.width - margin {
            let (xf, yf) = (x as f32, y as f32);
            let gu = a[0][0] * xf + a[0][1] * yf + a[0][2] - xf;
            let gv = a[1][0] * xf + a[1][1] * yf + a[1][2] - yf;
            let [u, v] = f.at(x, y);
            s += ((u - gu).hypot(v - gv)) as f64;
            n += 1;
        }
    }
    (s / n as f64) as f32
}

#[test]
fn recovers_synthetic_translations_and_affine_warps() {
    let (w, h) = (160u32, 128u32);
    let cx = w as f32 / 2.0;
    let cy = h as f32 / 2.0;
    let (c, s) = (0.02f32.cos() * 1.015, 0.02f32.sin() * 1.015);
    let cases = [
        [[1.0, 0.0, 2.3], [0.0, 1.0, -1.7]],
        [[1.0, 0.0, -5.6], [0.0, 1.0, 3.2]],
        [[1.0, 0.0, 0.4], [0.0, 1.0, 0.25]],
        // Rotation by 0.02 rad and 1.5 % zoom about the centre, plus a shift.
        [
            [c, -s, cx - c * cx + s * cy + 1.5],
            [s, c, cy - s * cx - c * cy - 0.8],
        ],
    ];
    for params in [
        FlowParams::default(),
        FlowParams::fast(),
        FlowParams::refined(),
    ] {
        let mut dis = DisFlow::new(w, h, &params);
        for a in cases {
            let (ia, ib) = pair(w, h, a);
            let f = dis.compute(&view(w, h, &ia), &view(w, h, &ib)).unwrap();
            let e = interior_epe(f, a, 12);
            assert!(e < 0.25, "EPE {e} for {a:?} with {params:?}");
        }
    }
}

#[test]
fn simd_levels_agree_with_scalar() {
    let (w, h) = (96u32, 80u32);
    let a = [[1.0, 0.0, 1.7], [0.0, 1.0, -0.9]];
    let (ia, ib) = pair(w, h, a);
    // The last with the optional exhaustive start search.
    let searching = FlowParams {
        search_radius: 2,
        ..FlowParams::default()
    };
    for params in [FlowParams::default(), FlowParams::refined(), searching] {
        let mut dis = DisFlow::new(w, h, &params);
        dis.set_level(SimdLevel::Scalar);
        let want = dis
            .compute(&view(w, h, &ia), &view(w, h, &ib))
            .unwrap()
            .clone();
        for &level in SimdLevel::available() {
            dis.set_level(level);
            let got = dis.compute(&view(w, h, &ia), &view(w, h, &ib)).unwrap();
            // The same source compiled for wider vectors: equal up to float
            // rounding (no FMA is enabled, sums keep their order).
            let worst = got
                .u
                .iter()
                .zip(&want.u)
                .chain(got.v.iter().zip(&want.v))
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(worst <= 1e-3, "{level:?} differs from scalar by {worst} px");
        }
    }
}

#[test]
fn refuses_bad_inputs_without_panicking() {
    let mut dis = DisFlow::new(64, 48, &FlowParams::default());
    let a = vec![0u8; 64 * 48];
    let big = vec![0u8; 128 * 48];
    assert!(matches!(
        dis.compute(&view(128, 48, &big), &view(128, 48, &big)),
        Err(FlowError::TooLarge { .. })
    ));
    assert!(matches!(
        dis.compute(&view(64, 48, &a), &view(32, 48, &a)),
        Err(FlowError::SizeMismatch { .. })
    ));
    assert!(matches!(
        dis.compute(&view(64, 48, &a[..100]), &view(64, 48, &a)),
        Err(FlowError::Buffer { .. })
    ));
    assert!(matches!(
        dis.compute(&view(7, 7, &a), &view(7, 7, &a)),
        Err(FlowError::TooSmall { .. })
    ));
    // A flat image has no texture: the flow stays finite (zero).
    let f = dis.compute(&view(64, 48, &a), &view(64, 48, &a)).unwrap();
    assert!(
        f.u.iter()
            .chain(&f.v)
            .all(|v| v.is_finite() && v.abs() < 1e-3)
    );
}

#[test]
fn flo_files_round_trip() {
    let dir = crate::util::tempdir();
    let mut f = FlowField::new(5, 3);
    for (i, (u, v)) in f.u.iter_mut().zip(f.v.iter_mut()).enumerate() {
        *u = i as f32 * 0.5 - 2.0;
        *v = -(i as f32) * 0.25;
    }
    let p = dir.path().join("x.flo");
    write_flo(&p, &f).unwrap();
    assert_eq!(read_flo(&p).unwrap(), f);
    std::fs::write(&p, b"nope nope nope").unwrap();
    assert!(read_flo(&p).is_err());
}

fn read_png_gray(p: &std::path::Path) -> image::GrayImage {
    image::open(p).unwrap().to_luma8()
}

#[test]
fn sintel_alley_1_epe_is_reported() {
    let Some(root) = crate::util::shared_data("flow/sintel") else {
        return;
    };
    let d = root.join("clean/alley_1");
    let a = read_png_gray(&d.join("frame_0002.png"));
    let b = read_png_gray(&d.join("frame_0003.png"));
    let gt = read_flo(&d.join("gt/frame_0002.flo")).unwrap();
    let occ = read_png_gray(&d.join("gt/occlusions/frame_0002.png"));
    let (w, h) = a.dimensions();
    let mut dis = DisFlow::new(w, h, &FlowParams::default());
    let t = std::time::Instant::now();
    let f = dis
        .compute(&view(w, h, a.as_raw()), &view(w, h, b.as_raw()))
        .unwrap();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let (mut all, mut noc, mut n_all, mut n_noc) = (0.0f64, 0.0f64, 0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            let [u, v] = f.at(x, y);
            let [gu, gv] = gt.at(x, y);
            let e = (u - gu).hypot(v - gv) as f64;
            all += e;
            n_all += 1;
            if occ.get_pixel(x, y).0[0] < 128 {
                noc += e;
                n_noc += 1;
            }
        }
    }
    let (all, noc) = (all / n_all as f64, noc / n_noc as f64);
    eprintln!(
        "sintel alley_1 2->3: EPE all {all:.3} px, non-occluded {noc:.3} px ({ms:.0} ms, test profile)"
    );
    // Zero flow scores 2.98 px here (the mean ground-truth magnitude).
    assert!(all < 0.8 && noc < 0.7, "EPE all {all} noc {noc}");
}

/// Mean end-point error against a constant motion `t`, over the pixels of A
/// at least `margin` inside the image whose destination is too.
fn translation_epe(f: &FlowField, t: [f32; 2], margin: f32) -> f32 {
    let (w, h) = (f.width as f32, f.height as f32);
    let (mut s, mut n) = (0.0f64, 0usize);
    for y in 0..f.height {
        for x in 0..f.width {
            let (xf, yf) = (x as f32, y as f32);
            let inside = |px: f32, py: f32| {
                px >= margin && py >= margin && px < w - margin && py < h - margin
            };
            if !inside(xf, yf) || !inside(xf + t[0], yf + t[1]) {
                continue;
            }
            let [u, v] = f.at(x, y);
            s += ((u - t[0]).hypot(v - t[1])) as f64;
            n += 1;
        }
    }
    (s / n as f64) as f32
}

#[test]
fn recovers_large_translations() {
    // Tens of pixels: several patch sizes at the finest level, a few
    // pixels at the coarsest.
    let (w, h) = (320u32, 240u32);
    let shifts = [
        [37.3f32, -22.6f32],
        [-44.8, 9.4],
        [12.2, 31.7],
        [-28.5, -26.1],
    ];
    for params in [FlowParams::default(), FlowParams::fast()] {
        let mut dis = DisFlow::new(w, h, &params);
        for t in shifts {
            let (ia, ib) = pair(w, h, [[1.0, 0.0, t[0]], [0.0, 1.0, t[1]]]);
            let f = dis.compute(&view(w, h, &ia), &view(w, h, &ib)).unwrap();
            let e = translation_epe(f, t, 12.0);
            assert!(e < 0.3, "EPE {e} for a shift of {t:?} with {params:?}");
        }
    }
}

/// The settings of `p` without the coarse-level search (the plain
/// coarse-to-fine Gauss-Newton search at every level).
fn without_coarse_search(p: FlowParams) -> FlowParams {
    FlowParams {
        deep_pyramid: false,
        search_radius: 0,
        coarse_iterations: 0,
        coarse_step: 0.0,
        coarse_smoothing: 0,
        ..p
    }
}

#[test]
fn the_coarse_search_does_not_worsen_a_pair_without_motion() {
    // The same texture twice, the second with independent noise (a
    // camera's), so that every offset costs something.
    let (w, h) = (256u32, 192u32);
    let (ia, _) = pair(w, h, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    let mut seed = 12345u32;
    let ib: Vec<u8> = ia
        .iter()
        .map(|&p| {
            seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
            let n = (seed >> 24) as f32 / 255.0 * 8.0 - 4.0;
            (p as f32 + n).round().clamp(0.0, 255.0) as u8
        })
        .collect();
    let searching = FlowParams {
        search_radius: 2,
        ..FlowParams::default()
    };
    for params in [FlowParams::default(), FlowParams::fast(), searching] {
        // Mean and largest flow magnitude (the true flow is zero).
        let magnitude = |p: &FlowParams, a: &[u8], b: &[u8]| {
            let mut dis = DisFlow::new(w, h, p);
            let f = dis.compute(&view(w, h, a), &view(w, h, b)).unwrap();
            let m = f.u.iter().zip(&f.v).map(|(u, v)| u.hypot(*v) as f64);
            let (s, mx) = m.fold((0.0f64, 0.0f64), |(s, mx), x| (s + x, mx.max(x)));
            ((s / f.u.len() as f64) as f32, mx as f32)
        };
        // Identical images: exactly zero either way.
        assert_eq!(magnitude(&params, &ia, &ia), (0.0, 0.0), "{params:?}");
        // With noise the patches follow it a little either way; the search
        // must not add to that, nor jump anywhere.
        let (plain, plain_max) = magnitude(&without_coarse_search(params), &ia, &ib);
        let (searched, searched_max) = magnitude(&params, &ia, &ib);
        assert!(
            searched <= plain + 0.01 && searched_max <= plain_max + 0.25,
            "zero motion: mean {searched} px (largest {searched_max}) with the coarse search, \
             {plain} ({plain_max}) without ({params:?})"
        );
    }
}

#[test]
fn recovers_large_translations_of_a_sintel_crop() {
    let Some(root) = crate::util::shared_data("flow/sintel") else {
        return;
    };
    let img = read_png_gray(&root.join("final/alley_1/frame_0002.png"));
    let (fw, fh) = img.dimensions();
    let (w, h) = (320u32, 240u32);
    let px = |x: i64, y: i64| {
        let x = x.clamp(0, fw as i64 - 1) as u32;
        let y = y.clamp(0, fh as i64 - 1) as u32;
        img.get_pixel(x, y).0[0]
    };
    // Whole-pixel shifts of a window of the frame: B(x + t) = A(x)
    // exactly, with real texture coming in at the edges.
    for (x0, y0) in [(100i64, 100i64), (600, 150)] {
        for t in [[45i64, -20i64], [-58, 12], [30, 40], [-25, -45]] {
            let mut ia = Vec::with_capacity((w * h) as usize);
            let mut ib = Vec::with_capacity((w * h) as usize);
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    ia.push(px(x0 + x, y0 + y));
                    ib.push(px(x0 + x - t[0], y0 + y - t[1]));
                }
            }
            for params in [FlowParams::default(), FlowParams::fast()] {
                let mut dis = DisFlow::new(w, h, &params);
                let f = dis.compute(&view(w, h, &ia), &view(w, h, &ib)).unwrap();
                let tf = [t[0] as f32, t[1] as f32];
                let e = translation_epe(f, tf, 0.0);
                assert!(
                    e < 1.0,
                    "EPE {e} for a shift of {t:?} at ({x0}, {y0}) with {params:?}"
                );
            }
        }
    }
}
