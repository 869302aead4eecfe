//! Rendering fast paths against their references: the skipping resampler
//! against the dense one, run kernels against the checked row kernel, the
//! ink box, layer reuse, and the fused composite + conversion.

use super::images::{Rng, noise};
use fitmirror::imaging::mls::{ControlPoints, GridMap, MlsParams};
use fitmirror::imaging::placement::Placement;
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::warp::{self, OccupancyMap, Resampler, scalar as warp_scalar};
use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, SimdLevel};
use fitmirror::skeleton::{JOINT_COUNT, JointState};

const TRACKED: [JointState; JOINT_COUNT] = [JointState::Tracked; JOINT_COUNT];

/// Premultiplied noise with transparent holes (whole empty blocks, so that
/// the occupancy skip has work to do) and isolated non-zero pixels inside
/// them (so that a skip that is not conservative shows).
fn holey_image(w: u32, h: u32, seed: u64) -> RgbaImage {
    let mut r = Rng(seed);
    let mut img = RgbaImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let hole = ((x / 11) + (y / 13)) % 3 == 0;
            let a = if hole {
                if r.below(97) == 0 {
                    1 + r.below(255)
                } else {
                    0
                }
            } else {
                r.below(256)
            };
            let px = [
                (r.below(256) * a / 255) as u8,
                (r.below(256) * a / 255) as u8,
                (r.below(256) * a / 255) as u8,
                a as u8,
            ];
            img.set_pixel(x, y, px);
        }
    }
    img
}

fn grid_for(shift: [f32; 2], lift: f32, scale: f32, bbox: [u32; 4]) -> (GridMap, RgbaImage) {
    let g = synth_garment(300, 400, [170, 40]);
    let shopper = posed_joints(&g.joints_2d, scale, shift, lift);
    let params = MlsParams::default();
    let pl = Placement::fit(&g.joints_2d, &TRACKED, &shopper, &TRACKED).unwrap();
    let cp = ControlPoints::from_joints(&shopper, &TRACKED, &g.joints_2d, &TRACKED, &pl, &params);
    let mut grid = GridMap::new(640, 480, params.grid_px);
    grid.build(bbox, &cp, &params, &pl, g.origin);
    (grid, g.image)
}

#[test]
fn skipping_resampler_equals_dense_at_every_level() {
    let cases = [
        ([0.0, 20.0], 0.4, 1.0, [101, 48, 534, 465]),
        ([-150.0, -60.0], 0.9, 1.3, [0, 0, 640, 480]),
        ([200.0, 100.0], -0.3, 0.7, [7, 3, 633, 477]),
    ];
    let holey = holey_image(300, 400, 5);
    for (n, (shift, lift, scale, bbox)) in cases.into_iter().enumerate() {
        let (grid, shirt) = grid_for(shift, lift, scale, bbox);
        for src in [&shirt, &holey] {
            let mut want = RgbaImage::filled(640, 480, [9, 9, 9, 9]);
            let mut dense = Resampler::new(640, 82, SimdLevel::Scalar);
            dense.resample_dense(&src.view(), &grid, bbox, &mut want.view_mut());
            let occ = OccupancyMap::scan(&src.view());
            // A map of another crop size is ignored (the crop is scanned).
            let other = OccupancyMap::scan(&RgbaImage::new(8, 8).view());
            for &level in SimdLevel::available() {
                let mut got = RgbaImage::filled(640, 480, [9, 9, 9, 9]);
                let mut rs = Resampler::for_output(640, 480, 8, level);
                let ink = rs.resample(&src.view(), &grid, bbox, &mut got.view_mut());
                assert!(got == want, "case {n} {level:?} differs from dense");
                for given in [occ.view(), other.view()] {
                    let mut with = RgbaImage::filled(640, 480, [9, 9, 9, 9]);
                    let ink_with = rs.resample_with(
                        &src.view(),
                        Some(given),
                        &grid,
                        bbox,
                        &mut with.view_mut(),
                    );
                    assert_eq!(ink_with, ink, "case {n} {level:?}");
                    assert!(with == want, "case {n} {level:?} with a map differs");
                }
                // Writing only the ink box into a box already transparent.
                let mut only = RgbaImage::filled(640, 480, [9, 9, 9, 9]);
                for y in bbox[1]..bbox[3] {
                    for x in bbox[0]..bbox[2] {
                        only.set_pixel(x, y, [0; 4]);
                    }
                }
                let ink_only = rs.resample_ink(
                    &src.view(),
                    Some(occ.view()),
                    &grid,
                    bbox,
                    &mut only.view_mut(),
                );
                assert_eq!(ink_only, ink, "case {n} {level:?}");
                assert!(only == want, "case {n} {level:?} ink-only differs");
                // Inside the box, everything outside the ink box is zero.
                for y in bbox[1]..bbox[3] {
                    for x in bbox[0]..bbox[2] {
                        let inside = x >= ink[0] && x < ink[2] && y >= ink[1] && y < ink[3];
                        if !inside {
                            assert_eq!(got.pixel(x, y), [0; 4], "case {n} ({x}, {y})");
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn skipping_resampler_draws_isolated_pixels_in_empty_crops() {
    // One non-zero pixel in an otherwise empty crop: the skip must keep the
    // cells that reach it, and the ink box must hold them.
    let (grid, _) = grid_for([0.0, 20.0], 0.4, 1.0, [101, 48, 534, 465]);
    let bbox = [101, 48, 534, 465];
    for (x, y) in [(150u32, 200u32), (0, 0), (299, 399), (8, 7)] {
        let mut src = RgbaImage::new(300, 400);
        src.set_pixel(x, y, [255, 255, 255, 255]);
        let mut want = RgbaImage::new(640, 480);
        let mut dense = Resampler::new(640, 82, SimdLevel::Scalar);
        dense.resample_dense(&src.view(), &grid, bbox, &mut want.view_mut());
        for &level in SimdLevel::available() {
            let mut got = RgbaImage::new(640, 480);
            let mut rs = Resampler::for_output(640, 480, 8, level);
            let ink = rs.resample(&src.view(), &grid, bbox, &mut got.view_mut());
            assert!(got == want, "pixel ({x}, {y}) {level:?}");
            // The ink box is conservative: it may hold cells that come out
            // zero, never miss a drawn pixel.
            for yy in 0..480 {
                for xx in 0..640 {
                    if got.pixel(xx, yy) != [0; 4] {
                        assert!(
                            xx >= ink[0] && xx < ink[2] && yy >= ink[1] && yy < ink[3],
                            "pixel ({x}, {y}): ({xx}, {yy}) outside ink {ink:?}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn run_kernels_equal_the_checked_row_kernel() {
    let src = holey_image(41, 29, 3);
    let view = src.view();
    let mut r = Rng(17);
    for _ in 0..400 {
        let n = 1 + r.below(20) as usize;
        // Starts inside, on the edge and outside; steps up to +-2 px.
        let c = [
            r.below(50 << 16) as i32 - (5 << 16),
            r.below(38 << 16) as i32 - (5 << 16),
        ];
        let step = [
            r.below(4 << 16) as i32 - (2 << 16),
            r.below(4 << 16) as i32 - (2 << 16),
        ];
        let coords: Vec<i32> = (0..n as i32)
            .flat_map(|k| [c[0] + k * step[0], c[1] + k * step[1]])
            .collect();
        let mut want = vec![0u8; n * 4];
        warp_scalar::sample_row(&view, &coords, &mut want);
        for &level in SimdLevel::available() {
            let mut got = vec![7u8; n * 4];
            let mut scratch = vec![0i32; n * 2];
            warp::sample_run(level, &view, c, step, &mut got, &mut scratch);
            assert_eq!(got, want, "{level:?} c={c:?} step={step:?} n={n}");
        }
    }
    // Coordinates whose run leaves the i32 range take the checked path.
    let mut got = vec![7u8; 16];
    let mut scratch = vec![0i32; 8];
    warp::sample_run(
        SimdLevel::detect(),
        &view,
        [i32::MAX - 10, 0],
        [1 << 30, 0],
        &mut got,
        &mut scratch,
    );
}

#[test]
fn run_kernels_equal_scalar_on_a_crop_wider_than_an_i16_stride() {
    // 8200 px = 32800 bytes a row: the SIMD run kernels cannot form the tap
    // offsets with one 16-bit multiply-add and step them in general
    // registers instead.
    let src = holey_image(8200, 5, 11);
    let view = src.view();
    let mut r = Rng(23);
    for _ in 0..200 {
        let n = 1 + r.below(40) as usize;
        let c = [
            r.below(8150 << 16) as i32 + (10 << 16),
            r.below(2 << 16) as i32 + (1 << 15),
        ];
        let step = [r.below(2 << 16) as i32 - (1 << 16), r.below(1 << 12) as i32];
        let coords: Vec<i32> = (0..n as i32)
            .flat_map(|k| [c[0] + k * step[0], c[1] + k * step[1]])
            .collect();
        let mut want = vec![0u8; n * 4];
        warp_scalar::sample_row(&view, &coords, &mut want);
        for &level in SimdLevel::available() {
            let mut got = vec![7u8; n * 4];
            let mut scratch = vec![0i32; n * 2];
            warp::sample_run(level, &view, c, step, &mut got, &mut scratch);
            assert_eq!(got, want, "{level:?} c={c:?} step={step:?} n={n}");
        }
    }
}

#[test]
fn reused_layer_equals_a_fresh_render() {
    let g = synth_garment(300, 400, [170, 40]);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let mut reused = GarmentLayer::new(640, 480);
    let poses = [
        ([0.0, 20.0], 0.4, 1.0),
        ([-120.0, 40.0], 0.1, 0.6),
        ([90.0, -30.0], 0.8, 1.2),
        ([0.0, 20.0], 0.4, 1.0),
    ];
    for (shift, lift, scale) in poses {
        let shopper = posed_joints(&g.joints_2d, scale, shift, lift);
        let a = r.render(&g.frame(), &shopper, &TRACKED, &mut reused);
        let mut fresh = GarmentLayer::new(640, 480);
        let b = r.render(&g.frame(), &shopper, &TRACKED, &mut fresh);
        assert!(a.placed && b.placed);
        assert_eq!(reused.bbox, fresh.bbox);
        assert!(
            reused.image == fresh.image,
            "pose {shift:?} left stale pixels"
        );
        // The layer is transparent outside its box.
        let bx = reused.bbox;
        for y in 0..480 {
            for x in 0..640 {
                if x < bx[0] || x >= bx[2] || y < bx[1] || y >= bx[3] {
                    assert_eq!(reused.image.pixel(x, y), [0; 4]);
                }
            }
        }
    }
}

#[test]
fn fused_composite_and_conversion_equal_the_two_passes() {
    use fitmirror::imaging::blend;
    use fitmirror::imaging::convert::{ConvertParams, Converter, Fit};
    use fitmirror::imaging::pixfmt::FrameLayout;
    let (w, h) = (37u32, 23u32);
    let cam = noise(w, h, 1, true);
    // Non-zero outside the box too: the box, not the content, limits it.
    let layer = noise(w, h, 2, false);
    let rgb565 = FrameLayout::rgb565(41, 29);
    let layouts = [
        FrameLayout::xrgb8888(w, h),
        FrameLayout::rgba8888(w, h),
        FrameLayout {
            stride: w as usize * 4 + 12,
            ..FrameLayout::xrgb8888(w, h)
        },
        FrameLayout::xrgb8888(h, w),
        FrameLayout::xrgb8888(64, 40),
        rgb565,
    ];
    let boxes = [
        [0, 0, w, h],
        [3, 2, 30, 21],
        [5, 7, 6, 8],
        [0, 0, 0, 0],
        [30, 1, 99, 99],
    ];
    for layout in layouts {
        for p in orientations(
            ConvertParams::default(),
            &[(Fit::Cover, true), (Fit::Contain, true)],
        ) {
            let (rot, mirror, fit) = (p.rotation_deg, p.mirror, p.fit);
            for &level in SimdLevel::available() {
                let conv = Converter::new(w, h, &layout, &p, level).unwrap();
                for bx in boxes {
                    let mut comp = cam.clone();
                    blend::over(SimdLevel::Scalar, &mut comp.view_mut(), &layer.view(), bx);
                    let mut want = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert(&comp.view(), &mut want).unwrap();
                    // Same fill: padding bytes are not written.
                    let mut got = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert_over(&cam.view(), &layer.view(), bx, &mut got)
                        .unwrap();
                    let first = got.iter().zip(&want).position(|(a, b)| a != b);
                    assert!(
                        got == want,
                        "first diff {first:?} {level:?} rot {rot} mirror {mirror} {fit:?} box {bx:?} {}x{} {} bpp",
                        layout.width,
                        layout.height,
                        layout.bits_per_pixel
                    );
                }
            }
        }
    }
    let conv = Converter::new(
        w,
        h,
        &FrameLayout::xrgb8888(w, h),
        &ConvertParams::default(),
        SimdLevel::Scalar,
    )
    .unwrap();
    let mut out = vec![0u8; w as usize * h as usize * 4];
    let small = RgbaImage::new(w - 1, h);
    assert!(
        conv.convert_over(&cam.view(), &small.view(), [0, 0, w, h], &mut out)
            .is_err()
    );
}

/// `base` at every rotation and mirror for each `(fit, dither)` of `fits`:
/// the orientations the conversion tests sweep.
fn orientations(
    base: fitmirror::imaging::convert::ConvertParams,
    fits: &[(fitmirror::imaging::convert::Fit, bool)],
) -> Vec<fitmirror::imaging::convert::ConvertParams> {
    let mut v = Vec::new();
    for rotation_deg in [0u16, 90, 180, 270] {
        for mirror in [false, true] {
            for &(fit, dither) in fits {
                v.push(fitmirror::imaging::convert::ConvertParams {
                    rotation_deg,
                    mirror,
                    fit,
                    dither,
                    ..base
                });
            }
        }
    }
    v
}

/// A layer of runs: transparent, opaque and translucent stretches of 1 to
/// 24 pixels, so that whole SIMD blocks of each kind occur (random pixels
/// almost never make an all-opaque block).
fn runs(w: u32, h: u32, seed: u64) -> RgbaImage {
    let mut r = Rng(seed);
    let mut img = RgbaImage::new(w, h);
    let (mut left, mut kind) = (0u32, 0u32);
    for px in img.data.chunks_exact_mut(4) {
        if left == 0 {
            left = 1 + r.below(24);
            kind = r.below(3);
        }
        left -= 1;
        let a = match kind {
            0 => 0,
            1 => 255,
            _ => r.below(256),
        };
        for c in &mut px[..3] {
            *c = (r.below(256) * a / 255) as u8;
        }
        px[3] = a as u8;
    }
    img
}

/// Two layers (garment, then text) fused into the conversion equal two
/// `blend::over` passes then the conversion, for every layout, rotation,
/// mirror and fit, at every level, with boxes apart, overlapping, nested
/// and empty; and the one-layer fast paths on layers of whole runs.
#[test]
fn fused_layers_equal_successive_overs() {
    use fitmirror::imaging::blend;
    use fitmirror::imaging::convert::{ConvertParams, Converter, Fit, Layer};
    use fitmirror::imaging::pixfmt::FrameLayout;
    let (w, h) = (77u32, 21u32);
    let cam = noise(w, h, 3, true);
    let garment = runs(w, h, 4);
    let text = runs(w, h, 5);
    let rgb565 = FrameLayout {
        stride: w as usize * 2 + 6,
        ..FrameLayout::rgb565(w, h)
    };
    let bgr24 = FrameLayout::bgr24(w, h);
    let layouts = [
        FrameLayout::xrgb8888(w, h),
        FrameLayout::rgba8888(w, h),
        FrameLayout {
            stride: w as usize * 4 + 20,
            ..FrameLayout::xrgb8888(w, h)
        },
        FrameLayout::xrgb8888(h, w),
        FrameLayout::xrgb8888(130, 40),
        rgb565,
        bgr24,
    ];
    let pairs: [([u32; 4], [u32; 4]); 6] = [
        ([0, 0, w, h], [0, 0, w, h]),
        ([3, 2, 60, 19], [20, 10, 70, 21]),
        ([0, 0, 30, 21], [40, 0, 77, 21]),
        ([5, 3, 70, 18], [9, 4, 11, 17]),
        ([0, 0, 0, 0], [1, 1, 76, 20]),
        ([2, 2, 75, 20], [50, 50, 99, 99]),
    ];
    let mut checked = 0;
    for layout in layouts {
        for p in orientations(
            ConvertParams::default(),
            &[(Fit::Cover, true), (Fit::Contain, true)],
        ) {
            let (rot, mirror, fit) = (p.rotation_deg, p.mirror, p.fit);
            for &level in SimdLevel::available() {
                let conv = Converter::new(w, h, &layout, &p, level).unwrap();
                for (gb, tb) in pairs {
                    let mut comp = cam.clone();
                    blend::over(SimdLevel::Scalar, &mut comp.view_mut(), &garment.view(), gb);
                    let mut one = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert(&comp.view(), &mut one).unwrap();
                    blend::over(SimdLevel::Scalar, &mut comp.view_mut(), &text.view(), tb);
                    let mut want = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert(&comp.view(), &mut want).unwrap();
                    let g = Layer {
                        image: garment.view(),
                        bbox: gb,
                    };
                    let t = Layer {
                        image: text.view(),
                        bbox: tb,
                    };
                    let mut got = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert_layers(&cam.view(), &[g, t], &mut got).unwrap();
                    let what = format!(
                        "{level:?} rot {rot} mirror {mirror} {fit:?} boxes {gb:?} {tb:?} {}x{} {} bpp",
                        layout.width, layout.height, layout.bits_per_pixel
                    );
                    assert!(got == want, "two layers: {what}");
                    let mut got = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert_over(&cam.view(), &garment.view(), gb, &mut got)
                        .unwrap();
                    assert!(got == one, "one layer: {what}");
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 7 * 4 * 2 * 2 * 6);
    // More layers than the converter composites is an error, not a panic.
    let conv = Converter::new(
        w,
        h,
        &FrameLayout::xrgb8888(w, h),
        &ConvertParams::default(),
        SimdLevel::Scalar,
    )
    .unwrap();
    let l = Layer {
        image: text.view(),
        bbox: [0, 0, w, h],
    };
    let mut out = vec![0u8; w as usize * h as usize * 4];
    assert!(
        conv.convert_layers(&cam.view(), &[l, l, l], &mut out)
            .is_err()
    );
}

/// The line and band paths (scaled, rotated and table-packed outputs)
/// equal the per-pixel reference at every level, with and without layers,
/// on frames large enough to cross several chunks and bands, up- and
/// downscaled, for every rotation, mirror and fit.
#[test]
fn line_and_band_paths_equal_the_per_pixel_reference() {
    use fitmirror::imaging::convert::{ConvertParams, Converter, Fit, Layer};
    use fitmirror::imaging::pixfmt::FrameLayout;
    let (w, h) = (203u32, 97u32);
    let cam = noise(w, h, 7, true);
    let garment = runs(w, h, 8);
    let text = runs(w, h, 9);
    let rgb565 = FrameLayout {
        stride: 170 * 2 + 10,
        ..FrameLayout::rgb565(170, 230)
    };
    let layouts = [
        FrameLayout::xrgb8888(w, h),
        FrameLayout::rgba8888(h, w),
        FrameLayout::xrgb8888(400, 190),
        FrameLayout::xrgb8888(61, 45),
        FrameLayout::bgr24(w, h),
        FrameLayout::bgr24(150, 260),
        rgb565,
        FrameLayout::rgb565(w, h),
    ];
    let layer_sets: [&[([u32; 4], bool)]; 3] = [
        &[],
        &[([20, 10, 180, 90], false)],
        &[([0, 0, w, h], false), ([60, 40, 200, 70], true)],
    ];
    let mut checked = 0;
    for layout in layouts {
        for p in orientations(
            ConvertParams {
                background: [10, 200, 30],
                ..ConvertParams::default()
            },
            &[
                (Fit::Cover, true),
                (Fit::Contain, false),
                (Fit::Stretch, true),
            ],
        ) {
            let (rot, mirror, fit, dither) = (p.rotation_deg, p.mirror, p.fit, p.dither);
            let reference = Converter::new(w, h, &layout, &p, SimdLevel::Scalar).unwrap();
            for set in layer_sets {
                let layers: Vec<Layer> = set
                    .iter()
                    .map(|&(bbox, top)| Layer {
                        image: if top { text.view() } else { garment.view() },
                        bbox,
                    })
                    .collect();
                let mut want = vec![0x5Au8; layout.frame_bytes()];
                reference
                    .convert_layers_reference(&cam.view(), &layers, &mut want)
                    .unwrap();
                for &level in SimdLevel::available() {
                    let conv = Converter::new(w, h, &layout, &p, level).unwrap();
                    let mut got = vec![0x5Au8; layout.frame_bytes()];
                    conv.convert_layers(&cam.view(), &layers, &mut got).unwrap();
                    let first = got.iter().zip(&want).position(|(a, b)| a != b);
                    assert!(
                        first.is_none(),
                        "first diff at byte {first:?}: {level:?} rot {rot} mirror {mirror} {fit:?} dither {dither} {} layers {}x{} {} bpp",
                        layers.len(),
                        layout.width,
                        layout.height,
                        layout.bits_per_pixel
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(checked >= 8 * 4 * 2 * 3 * 3);
}

/// The fused row kernels at every level equal their scalar references:
/// lengths around the lane counts, unaligned starts, both directions.
#[test]
fn over_shuffle_row_kernels_equal_scalar() {
    use fitmirror::imaging::convert::{self, scalar};
    let cam = noise(203, 1, 6, true);
    let layer = runs(203, 1, 7);
    let top = runs(203, 1, 8);
    for map in [[2u8, 1, 0, 0xFF], [0, 1, 2, 0xFE]] {
        for (start, n) in [
            (0usize, 0usize),
            (1, 3),
            (0, 8),
            (3, 9),
            (5, 16),
            (2, 17),
            (7, 64),
            (1, 202),
        ] {
            for reverse in [false, true] {
                let r = start * 4..(start + n) * 4;
                let (c, l, t) = (&cam.data[r.clone()], &layer.data[r.clone()], &top.data[r]);
                let mut want1 = vec![0u8; n * 4];
                scalar::over_shuffle_row(c, l, &mut want1, map, reverse);
                let mut want2 = vec![0u8; n * 4];
                scalar::over2_shuffle_row(c, l, t, &mut want2, map, reverse);
                for &level in SimdLevel::available() {
                    let mut got = vec![9u8; n * 4];
                    convert::over_shuffle_row(level, c, l, &mut got, map, reverse);
                    assert_eq!(
                        got, want1,
                        "one layer {level:?} start {start} n {n} rev {reverse}"
                    );
                    convert::over2_shuffle_row(level, c, l, t, &mut got, map, reverse);
                    assert_eq!(
                        got, want2,
                        "two layers {level:?} start {start} n {n} rev {reverse}"
                    );
                }
            }
        }
    }
}

#[test]
fn database_frames_carry_their_occupancy_and_render_as_without_it() {
    use fitmirror::garment::{
        FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, WriteOptions,
    };
    use fitmirror::skeleton::{Intrinsics, Skeleton};
    let g = synth_garment(300, 400, [170, 40]);
    let holey = holey_image(300, 400, 9);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("occ.garment");
    let meta = GarmentMeta {
        name: "occ".into(),
        display_name: "Occ".into(),
        intrinsics: Intrinsics::default(),
        matte: Matte::Blue,
        created_unix_s: 0,
    };
    let mut w = GarmentWriter::create(&path, meta, WriteOptions::default(), 2).unwrap();
    for (i, img) in [&g.image, &holey].into_iter().enumerate() {
        let m = FrameMeta {
            clip: 0,
            index_in_clip: i as u32,
            skeleton: Skeleton::tracked(i as f64, [[0.1, 0.2, 2.0]; 20]),
            joints_2d: g.joints_2d,
            origin: g.origin,
            source_frame: i as u32,
        };
        w.push(&m, img.view()).unwrap();
    }
    w.finish().unwrap();
    for check_pixels in [true, false] {
        let opts = OpenOptions {
            check_pixels,
            ..OpenOptions::default()
        };
        let db = GarmentDb::open(&path, &opts).unwrap();
        if !check_pixels {
            // The maps made ahead of the first use.
            db.verify().unwrap();
        }
        let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 20.0], 0.4);
        let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
        // Twice: the first use scans (unless verified), the second reuses
        // the stored map.
        for _ in 0..2 {
            for i in 0..2 {
                let f = db.frame(i).unwrap();
                let occ = f.occupancy.expect("database frames carry their occupancy");
                let want = OccupancyMap::scan(&f.pixels);
                let l = occ.layout();
                assert_eq!(l, want.view().layout());
                for by in 0..l.rows {
                    for bx in 0..l.cols {
                        assert_eq!(
                            occ.is_occupied(bx, by),
                            want.view().is_occupied(bx, by),
                            "frame {i} block ({bx}, {by})"
                        );
                    }
                }
                let mut with = GarmentLayer::new(640, 480);
                let mut without = GarmentLayer::new(640, 480);
                let a = r.render(&f, &shopper, &TRACKED, &mut with);
                let mut bare = f;
                bare.occupancy = None;
                let b = r.render(&bare, &shopper, &TRACKED, &mut without);
                assert!(a.placed && a == b);
                assert!(with == without, "frame {i}");
            }
        }
    }
}

#[test]
fn renderer_takes_the_preferred_level_and_the_config_only_lowers_it() {
    let d = SimdLevel::detect();
    let r = GarmentRenderer::new(64, 48, &RenderParams::default());
    assert_eq!(r.level(), warp::preferred_level(d));
    for max in [SimdLevel::Scalar, SimdLevel::Sse41, SimdLevel::Avx2] {
        let p = RenderParams {
            max_simd: Some(max),
            ..RenderParams::default()
        };
        let r = GarmentRenderer::new(64, 48, &p);
        assert!(r.level() <= max && r.level() <= d, "max {max:?}");
        assert_eq!(r.level(), warp::preferred_level(max.min(d)));
    }
    // Tests and benches can still force every level the CPU has.
    let mut r = GarmentRenderer::new(64, 48, &RenderParams::default());
    for &level in SimdLevel::available() {
        r.set_level(level);
        assert_eq!(r.level(), level);
    }
}
