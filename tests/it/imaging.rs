//! Rendering stages: placement, resampling, compositing, pixel formats (MLS
//! in `imaging_mls.rs`).

use super::images::{Rng, noise};
use fitmirror::imaging::blend;
use fitmirror::imaging::convert::{self, ConvertParams, Converter, Fit};
use fitmirror::imaging::pixfmt::{Bitfield, FrameLayout};
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::warp::{self, scalar as warp_scalar};
use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, SimdLevel};
use fitmirror::skeleton::{JOINT_COUNT, Joint, JointState};

const TRACKED: [JointState; JOINT_COUNT] = [JointState::Tracked; JOINT_COUNT];

/// Centroid of the alpha channel of a layer.
fn alpha_centroid(img: &RgbaImage) -> [f64; 2] {
    let (mut sx, mut sy, mut s) = (0.0f64, 0.0f64, 0.0f64);
    for y in 0..img.height {
        for x in 0..img.width {
            let a = img.pixel(x, y)[3] as f64;
            sx += a * x as f64;
            sy += a * y as f64;
            s += a;
        }
    }
    [sx / s, sy / s]
}

#[test]
fn placement_lands_garment_exactly_where_expected() {
    // A garment whose alpha is a small blob: its centroid in the crop is
    // known, and the shopper is the model scaled and shifted, so the blob
    // must land at scale * (origin + c) + shift, sub-pixel.
    let mut g = synth_garment(120, 160, [200, 100]);
    let (cx, cy) = (47.3f32, 81.6f32);
    for y in 0..g.image.height {
        for x in 0..g.image.width {
            let d2 = (x as f32 - cx).powi(2) + (y as f32 - cy).powi(2);
            let a = (255.0 * (-d2 / (2.0 * 16.0)).exp()).round() as u8;
            g.image.set_pixel(x, y, [a, a, a, a]);
        }
    }
    let want_c = alpha_centroid(&g.image);
    let (s, t) = (1.25f32, [-110.4f32, 37.7f32]);
    let shopper = posed_joints(&g.joints_2d, s, t, 0.0);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let mut layer = GarmentLayer::new(640, 480);
    let frame = g.frame();
    let info = r.render(&frame, &shopper, &TRACKED, &mut layer);
    assert!(info.placed);
    assert!((info.scale - s).abs() < 1e-5, "scale {}", info.scale);
    assert!((info.translate[0] - t[0]).abs() < 1e-3 && (info.translate[1] - t[1]).abs() < 1e-3);
    let got = alpha_centroid(&layer.image);
    let ex = [
        s as f64 * (200.0 + want_c[0]) + t[0] as f64,
        s as f64 * (100.0 + want_c[1]) + t[1] as f64,
    ];
    assert!(
        (got[0] - ex[0]).abs() < 0.05 && (got[1] - ex[1]).abs() < 0.05,
        "centroid {got:?} expected {ex:?}"
    );
    // Outside the box the layer is transparent.
    let b = layer.bbox;
    for y in 0..480 {
        for x in 0..640 {
            if x < b[0] || x >= b[2] || y < b[1] || y >= b[3] {
                assert_eq!(layer.image.pixel(x, y)[3], 0);
            }
        }
    }
}

#[test]
fn renderer_without_shoulders_returns_an_empty_layer() {
    let g = synth_garment(60, 80, [0, 0]);
    let mut st = TRACKED;
    st[Joint::ShoulderLeft.index()] = JointState::NotTracked;
    let mut r = GarmentRenderer::new(160, 120, &RenderParams::default());
    let mut layer = GarmentLayer::new(160, 120);
    let shopper = posed_joints(&g.joints_2d, 1.0, [10.0, 5.0], 0.0);
    assert!(r.render(&g.frame(), &shopper, &TRACKED, &mut layer).placed);
    assert!(!layer.is_empty());
    let info = r.render(&g.frame(), &shopper, &st, &mut layer);
    assert!(!info.placed);
    assert!(layer.is_empty());
    assert!(
        layer.image.data.iter().all(|&v| v == 0),
        "previous box cleared"
    );
    let mut nan = shopper;
    nan[Joint::ShoulderRight.index()] = [f32::NAN, 0.0];
    assert!(!r.render(&g.frame(), &nan, &TRACKED, &mut layer).placed);
}

#[test]
fn warp_row_kernels_equal_scalar_bit_exactly() {
    let src = noise(37, 23, 7, false);
    let view = src.view();
    let mut r = Rng(99);
    for n in [0usize, 1, 3, 4, 5, 7, 8, 9, 16, 31, 67] {
        let mut coords = vec![0i32; n * 2];
        for c in coords.iter_mut() {
            // Inside, on the border and far outside, with sub-pixel parts.
            *c = r.below(50 << 16) as i32 - (5 << 16);
        }
        let mut want = vec![0u8; n * 4];
        warp_scalar::sample_row(&view, &coords, &mut want);
        for &level in SimdLevel::available() {
            let mut got = vec![1u8; n * 4];
            warp::sample_row(level, &view, &coords, &mut got);
            assert_eq!(got, want, "{level:?} n={n}");
        }
    }
}

#[test]
fn rendered_layers_match_scalar_at_every_level() {
    let g = synth_garment(300, 400, [170, 40]);
    let shopper = posed_joints(&g.joints_2d, 0.9, [30.0, 20.0], 0.4);
    let mut want = GarmentLayer::new(640, 480);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    r.set_level(SimdLevel::Scalar);
    r.render(&g.frame(), &shopper, &TRACKED, &mut want);
    assert!(!want.is_empty());
    for &level in SimdLevel::available() {
        let mut got = GarmentLayer::new(640, 480);
        r.set_level(level);
        r.render(&g.frame(), &shopper, &TRACKED, &mut got);
        // Resampling is bit-exact at every level; the MLS grid is float
        // and within `SIMD_TOLERANCE_PX` (1e-3 px) of scalar, which can move
        // a 7-bit bilinear weight by one step (about 255 / 128 = 2 units
        // on a byte), on few bytes (44-47 of the box's 381k here).
        assert_eq!(got.bbox, want.bbox);
        let mut n = 0;
        for (a, b) in got.image.data.iter().zip(&want.image.data) {
            let d = (*a as i32 - *b as i32).abs();
            assert!(d <= 2, "{level:?}: a byte differs from scalar by {d}");
            n += (d > 0) as usize;
        }
        assert!(n < 400, "{level:?}: {n} bytes differ from scalar");
    }
}

#[test]
fn bilinear_sampling_known_values() {
    let mut src = RgbaImage::new(2, 2);
    src.set_pixel(0, 0, [0, 0, 0, 0]);
    src.set_pixel(1, 0, [200, 100, 0, 200]);
    src.set_pixel(0, 1, [100, 100, 100, 100]);
    src.set_pixel(1, 1, [255, 255, 255, 255]);
    let v = src.view();
    // Exactly on a pixel centre.
    assert_eq!(warp_scalar::sample_px(&v, 1 << 16, 0), [200, 100, 0, 200]);
    // Centre of the four: the mean, rounded.
    assert_eq!(
        warp_scalar::sample_px(&v, 1 << 15, 1 << 15),
        [139, 114, 89, 139]
    );
    // Half a pixel outside the left edge: half of the edge pixel.
    assert_eq!(
        warp_scalar::sample_px(&v, -(1 << 15), 1 << 16),
        [50, 50, 50, 50]
    );
    assert_eq!(warp_scalar::sample_px(&v, -(3 << 15), 0), [0; 4]);
}

#[test]
fn composite_levels_equal_scalar_and_known_values() {
    let mut d = vec![0u8; 0];
    let s = vec![0u8; 0];
    blend::over_row(SimdLevel::Scalar, &mut d, &s);
    let mut px = [200u8, 100, 50, 255];
    blend::scalar::over_row(&mut px, &[0, 64, 0, 128]);
    // 64 + 100 * 127 / 255 = 64 + 49.8 -> 114; red 200 * 127/255 = 99.6 -> 100.
    assert_eq!(px, [100, 114, 25, 255]);
    for n in [1usize, 3, 4, 5, 8, 9, 17, 33, 640] {
        let src = noise(n as u32, 1, n as u64 + 1, false);
        let dst0 = noise(n as u32, 1, n as u64 + 1000, false);
        let mut want = dst0.data.clone();
        blend::scalar::over_row(&mut want, &src.data);
        for &level in SimdLevel::available() {
            let mut got = dst0.data.clone();
            blend::over_row(level, &mut got, &src.data);
            assert_eq!(got, want, "{level:?} n={n}");
        }
    }
    // Box clipping: only the box changes.
    let layer = RgbaImage::filled(16, 8, [10, 20, 30, 255]);
    let mut cam = RgbaImage::filled(16, 8, [1, 2, 3, 255]);
    let mut v = cam.view_mut();
    blend::over(SimdLevel::detect(), &mut v, &layer.view(), [3, 2, 50, 5]);
    assert_eq!(cam.pixel(2, 2), [1, 2, 3, 255]);
    assert_eq!(cam.pixel(3, 2), [10, 20, 30, 255]);
    assert_eq!(cam.pixel(15, 4), [10, 20, 30, 255]);
    assert_eq!(cam.pixel(15, 5), [1, 2, 3, 255]);
}

fn argb8888(w: u32, h: u32) -> FrameLayout {
    FrameLayout {
        transp: Bitfield {
            offset: 24,
            length: 8,
        },
        ..FrameLayout::xrgb8888(w, h)
    }
}

fn plain() -> ConvertParams {
    ConvertParams {
        mirror: false,
        dither: false,
        ..ConvertParams::default()
    }
}

/// Reads pixel (x, y) of a converted frame back as (r, g, b) at 8 bits.
fn read_back(l: &FrameLayout, buf: &[u8], x: u32, y: u32) -> [u32; 3] {
    let bpp = l.bits_per_pixel as usize / 8;
    let o = y as usize * l.stride + x as usize * bpp;
    let mut v = 0u32;
    for k in 0..bpp {
        v |= (buf[o + k] as u32) << (8 * k);
    }
    [l.red, l.green, l.blue].map(|f| {
        let c = (v >> f.offset) & ((1 << f.length) - 1);
        (c * 255 + ((1 << f.length) - 1) / 2) / ((1 << f.length) - 1)
    })
}

#[test]
fn pixel_formats_known_values() {
    let mut src = RgbaImage::new(2, 1);
    src.set_pixel(0, 0, [0x12, 0x34, 0x56, 255]);
    src.set_pixel(1, 0, [255, 128, 0, 255]);
    let cases: [(FrameLayout, Vec<u8>); 5] = [
        (
            FrameLayout::xrgb8888(2, 1),
            vec![0x56, 0x34, 0x12, 0, 0, 128, 255, 0],
        ),
        (
            argb8888(2, 1),
            vec![0x56, 0x34, 0x12, 255, 0, 128, 255, 255],
        ),
        (
            FrameLayout::rgba8888(2, 1),
            vec![0x12, 0x34, 0x56, 255, 255, 128, 0, 255],
        ),
        (
            FrameLayout::bgr24(2, 1),
            vec![0x56, 0x34, 0x12, 0, 128, 255],
        ),
        // 565: r 0x12 -> 2, g 0x34 -> 13, b 0x56 -> 10: 0x11aa; (31, 32, 0): 0xfc00.
        (FrameLayout::rgb565(2, 1), vec![0xaa, 0x11, 0x00, 0xfc]),
    ];
    for (layout, want) in cases {
        for &level in SimdLevel::available() {
            let c = Converter::new(2, 1, &layout, &plain(), level).unwrap();
            let mut out = vec![0xAAu8; layout.frame_bytes()];
            c.convert(&src.view(), &mut out).unwrap();
            assert_eq!(out, want, "{layout:?} {level:?}");
        }
    }
}

#[test]
fn pixel_formats_round_trip() {
    let src = noise(33, 7, 5, false);
    let mut opaque = src.clone();
    for p in opaque.data.chunks_exact_mut(4) {
        p[3] = 255;
    }
    for layout in [
        FrameLayout::xrgb8888(33, 7),
        FrameLayout::rgba8888(33, 7),
        argb8888(33, 7),
        FrameLayout::bgr24(33, 7),
    ] {
        let c = Converter::new(33, 7, &layout, &plain(), SimdLevel::detect()).unwrap();
        let mut out = vec![0u8; layout.frame_bytes()];
        c.convert(&opaque.view(), &mut out).unwrap();
        for y in 0..7 {
            for x in 0..33 {
                let p = opaque.pixel(x, y);
                assert_eq!(
                    read_back(&layout, &out, x, y),
                    [p[0] as u32, p[1] as u32, p[2] as u32]
                );
            }
        }
    }
    // 565 round trip: within one quantisation step without dither.
    let l = FrameLayout::rgb565(33, 7);
    let c = Converter::new(33, 7, &l, &plain(), SimdLevel::detect()).unwrap();
    let mut out = vec![0u8; l.frame_bytes()];
    c.convert(&opaque.view(), &mut out).unwrap();
    for y in 0..7 {
        for x in 0..33 {
            let p = opaque.pixel(x, y);
            let q = read_back(&l, &out, x, y);
            assert!((q[0] as i32 - p[0] as i32).abs() <= 4, "{p:?} {q:?}");
            assert!((q[1] as i32 - p[1] as i32).abs() <= 2, "{p:?} {q:?}");
            assert!((q[2] as i32 - p[2] as i32).abs() <= 4, "{p:?} {q:?}");
        }
    }
}

#[test]
fn dithered_565_keeps_the_mean_of_a_flat_grey() {
    let src = RgbaImage::filled(32, 32, [100, 100, 100, 255]);
    let l = FrameLayout::rgb565(32, 32);
    let p = ConvertParams {
        mirror: false,
        ..ConvertParams::default()
    };
    let c = Converter::new(32, 32, &l, &p, SimdLevel::detect()).unwrap();
    let mut out = vec![0u8; l.frame_bytes()];
    c.convert(&src.view(), &mut out).unwrap();
    let mut sum = 0.0f64;
    let mut distinct = std::collections::BTreeSet::new();
    for y in 0..32 {
        for x in 0..32 {
            let v = u16::from_le_bytes([out[(y * 32 + x) * 2], out[(y * 32 + x) * 2 + 1]]);
            let r = (v >> 11) as f64;
            sum += r;
            distinct.insert(v >> 11);
        }
    }
    let mean = sum / 1024.0;
    assert!((mean - 100.0 * 31.0 / 255.0).abs() < 0.07, "mean {mean}");
    assert!(distinct.len() == 2, "dither mixes two levels: {distinct:?}");
}

/// Where camera pixel (x, y) must appear for each rotation (clockwise) and
/// mirror, at 1:1 scale.
fn expected_pos(rot: u16, mirror: bool, w: u32, h: u32, x: u32, y: u32) -> (u32, u32) {
    let x = if mirror { w - 1 - x } else { x };
    match rot {
        0 => (x, y),
        90 => (h - 1 - y, x),
        180 => (w - 1 - x, h - 1 - y),
        _ => (y, w - 1 - x),
    }
}

#[test]
fn rotations_mirroring_odd_sizes_and_strides() {
    let (w, h) = (13u32, 7u32);
    let mut src = RgbaImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            src.set_pixel(x, y, [x as u8 * 10, y as u8 * 20, 7, 255]);
        }
    }
    for rot in [0u16, 90, 180, 270] {
        for mirror in [false, true] {
            let (dw, dh) = if rot % 180 == 0 { (w, h) } else { (h, w) };
            for extra in [0usize, 12] {
                for mk in [0, 1, 2] {
                    let mut layout = match mk {
                        0 => FrameLayout::xrgb8888(dw, dh),
                        1 => FrameLayout::bgr24(dw, dh),
                        _ => FrameLayout::rgb565(dw, dh),
                    };
                    layout.stride += extra;
                    let p = ConvertParams {
                        rotation_deg: rot,
                        mirror,
                        fit: Fit::Stretch,
                        dither: false,
                        background: [0, 0, 0],
                    };
                    for &level in SimdLevel::available() {
                        let c = Converter::new(w, h, &layout, &p, level).unwrap();
                        assert_eq!(c.visible_rect(), [0, 0, w, h]);
                        let mut out = vec![0u8; layout.frame_bytes()];
                        c.convert(&src.view(), &mut out).unwrap();
                        for y in 0..h {
                            for x in 0..w {
                                let (ex, ey) = expected_pos(rot, mirror, w, h, x, y);
                                let got = read_back(&layout, &out, ex, ey);
                                let s = src.pixel(x, y);
                                let tol = if mk == 2 { 4 } else { 0 };
                                assert!(
                                    (got[0] as i32 - s[0] as i32).abs() <= tol
                                        && (got[1] as i32 - s[1] as i32).abs() <= tol,
                                    "rot {rot} mirror {mirror} kind {mk} {level:?} ({x},{y})"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn scaling_cover_and_contain() {
    let src = RgbaImage::filled(64, 48, [255, 0, 0, 255]);
    // 64x48 onto 100x100: contain scales by 100/64, bars top and bottom.
    let l = FrameLayout::xrgb8888(100, 100);
    let p = ConvertParams {
        fit: Fit::Contain,
        background: [0, 0, 255],
        ..plain()
    };
    let c = Converter::new(64, 48, &l, &p, SimdLevel::detect()).unwrap();
    let mut out = vec![0u8; l.frame_bytes()];
    c.convert(&src.view(), &mut out).unwrap();
    assert_eq!(read_back(&l, &out, 50, 50), [255, 0, 0]);
    assert_eq!(read_back(&l, &out, 50, 5), [0, 0, 255]);
    assert_eq!(read_back(&l, &out, 50, 95), [0, 0, 255]);
    assert_eq!(c.visible_rect(), [0, 0, 64, 48]);
    // Cover: no bars, the sides of the camera image are cropped.
    let p = ConvertParams {
        fit: Fit::Cover,
        background: [0, 0, 255],
        ..plain()
    };
    let c = Converter::new(64, 48, &l, &p, SimdLevel::detect()).unwrap();
    c.convert(&src.view(), &mut out).unwrap();
    for (x, y) in [(0, 0), (99, 99), (50, 0), (0, 50)] {
        assert_eq!(read_back(&l, &out, x, y), [255, 0, 0]);
    }
    let v = c.visible_rect();
    assert_eq!((v[1], v[3]), (0, 48));
    assert!(v[0] >= 7 && v[2] <= 57, "{v:?}");
    // Errors instead of panics.
    assert!(c.convert(&RgbaImage::new(10, 10).view(), &mut out).is_err());
    assert!(c.convert(&src.view(), &mut out[..100]).is_err());
    let mut bad = l;
    bad.bits_per_pixel = 12;
    assert!(Converter::new(64, 48, &bad, &p, SimdLevel::Scalar).is_err());
}

#[test]
fn shuffle_rows_equal_scalar() {
    let src = noise(67, 1, 3, false);
    for map in [[2u8, 1, 0, 0xFF], [0, 1, 2, 0xFE], [2, 1, 0, 0xFE]] {
        for n in [0usize, 1, 3, 4, 7, 8, 9, 16, 67] {
            for reverse in [false, true] {
                let s = &src.data[..n * 4];
                let mut want = vec![0u8; n * 4];
                convert::scalar::shuffle_row(s, &mut want, map, reverse);
                for &level in SimdLevel::available() {
                    let mut got = vec![9u8; n * 4];
                    convert::shuffle_row(level, s, &mut got, map, reverse);
                    assert_eq!(got, want, "{level:?} n={n} rev={reverse}");
                }
            }
        }
    }
}
