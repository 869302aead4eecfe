//! Rendering benches at 640x480 with a 300x400 garment: MLS grid,
//! resampling, compositing, each framebuffer conversion and optical flow,
//! scalar and every SIMD level in the same run.
//!
//! `cargo bench --bench imaging`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fitmirror::imaging::convert::{ConvertParams, Converter, Fit};
use fitmirror::imaging::mls::{ControlPoints, GridMap, MlsParams};
use fitmirror::imaging::pixfmt::{Bitfield, FrameLayout};
use fitmirror::imaging::placement::Placement;
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::warp::Resampler;
use fitmirror::imaging::{
    GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, SimdLevel, blend,
};
use fitmirror::skeleton::{JOINT_COUNT, JointState};

const TRACKED: [JointState; JOINT_COUNT] = [JointState::Tracked; JOINT_COUNT];

fn rendering(c: &mut Criterion) {
    let g = synth_garment(300, 400, [170, 40]);
    let frame = g.frame();
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 20.0], 0.4);
    let params = RenderParams::default();
    let mut r = GarmentRenderer::new(640, 480, &params);
    let mut layer = GarmentLayer::new(640, 480);
    let info = r.render(&frame, &shopper, &TRACKED, &mut layer);
    let bbox = info.bbox;
    eprintln!("garment box {bbox:?}, levels {:?}", SimdLevel::available());

    let mut grp = c.benchmark_group("rendering");
    grp.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(30);

    let pl = Placement::fit(&g.joints_2d, &TRACKED, &shopper, &TRACKED).unwrap();
    let mls = MlsParams::default();
    let cp = ControlPoints::from_joints(&shopper, &TRACKED, &g.joints_2d, &TRACKED, &pl, &mls);
    let mut grid = GridMap::new(640, 480, mls.grid_px);
    grp.bench_function("mls_grid_8px", |b| {
        b.iter(|| grid.build(black_box(bbox), &cp, &mls, &pl, g.origin))
    });
    grid.build(bbox, &cp, &mls, &pl, g.origin);

    for &level in SimdLevel::available() {
        let mut rs = Resampler::new(640, 82, level);
        let src = g.image.view();
        grp.bench_function(format!("resample/{}", level.name()), |b| {
            b.iter(|| {
                let mut v = layer.image.view_mut();
                rs.resample(black_box(&src), &grid, bbox, &mut v);
            })
        });
    }
    grp.bench_function("render_total", |b| {
        b.iter(|| r.render(black_box(&frame), &shopper, &TRACKED, &mut layer))
    });

    let cam = RgbaImage::filled(640, 480, [90, 100, 110, 255]);
    for &level in SimdLevel::available() {
        let mut out = cam.clone();
        grp.bench_function(format!("composite/{}", level.name()), |b| {
            b.iter(|| {
                out.data.copy_from_slice(&cam.data);
                blend::over(level, &mut out.view_mut(), &layer.image.view(), bbox)
            })
        });
    }
    // The copy alone, to subtract from the composite figures.
    let mut out = cam.clone();
    grp.bench_function("composite/frame_copy_only", |b| {
        b.iter(|| out.data.copy_from_slice(black_box(&cam.data)))
    });

    let rgb565 = FrameLayout {
        stride: 640 * 2,
        bits_per_pixel: 16,
        red: Bitfield {
            offset: 11,
            length: 5,
        },
        green: Bitfield {
            offset: 5,
            length: 6,
        },
        blue: Bitfield {
            offset: 0,
            length: 5,
        },
        transp: Bitfield::default(),
        ..FrameLayout::xrgb8888(640, 480)
    };
    let bgr24 = FrameLayout {
        stride: 640 * 3,
        bits_per_pixel: 24,
        ..FrameLayout::xrgb8888(640, 480)
    };
    let mirror = ConvertParams::default();
    let cases: [(&str, FrameLayout, ConvertParams); 6] = [
        ("xrgb8888_mirror", FrameLayout::xrgb8888(640, 480), mirror),
        (
            "rgba8888_vfb_mirror",
            FrameLayout::rgba8888(640, 480),
            mirror,
        ),
        ("rgb565_dither_mirror", rgb565, mirror),
        ("bgr24_mirror", bgr24, mirror),
        (
            "xrgb8888_rot90_mirror_480x640",
            FrameLayout::xrgb8888(480, 640),
            ConvertParams {
                rotation_deg: 90,
                ..mirror
            },
        ),
        (
            "xrgb8888_cover_1280x720",
            FrameLayout::xrgb8888(1280, 720),
            ConvertParams {
                fit: Fit::Cover,
                ..mirror
            },
        ),
    ];
    for (name, layout, p) in cases {
        for &level in SimdLevel::available() {
            let conv = Converter::new(640, 480, &layout, &p, level).unwrap();
            let mut fb = vec![0u8; layout.frame_bytes()];
            grp.bench_function(format!("convert_{name}/{}", level.name()), |b| {
                b.iter(|| conv.convert(black_box(&cam.view()), &mut fb).unwrap())
            });
        }
    }
    grp.finish();
}

criterion_group!(benches, rendering);
criterion_main!(benches);
