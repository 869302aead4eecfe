//! Rendering benches at 640x480 with a 300x400 garment: MLS grid,
//! resampling, compositing, each framebuffer conversion and optical flow,
//! scalar and every SIMD level in the same run.
//!
//! `cargo bench --bench imaging`
//!
//! Times are this thread's CPU time (`CLOCK_THREAD_CPUTIME_ID` through the
//! `cpu-time` crate), not wall time: the build machine is a 2-core VM
//! shared with other jobs, where wall time measures the queue, not the code.

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fitmirror::imaging::convert::{ConvertParams, Converter, Fit, Layer};
use fitmirror::imaging::flow::{DisFlow, FlowParams};
use fitmirror::imaging::mls::{ControlPoints, GridMap, MlsParams};
use fitmirror::imaging::pixfmt::FrameLayout;
use fitmirror::imaging::placement::Placement;
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::text::{Anchor, TextPainter, TextStyle};
use fitmirror::imaging::transition::{Transition, TransitionParams};
use fitmirror::imaging::warp::Resampler;
use fitmirror::imaging::{
    GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, RgbaView, SimdLevel, blend,
};
use fitmirror::skeleton::{JOINT_COUNT, JointState};

const TRACKED: [JointState; JOINT_COUNT] = [JointState::Tracked; JOINT_COUNT];

/// Thread CPU time as a criterion measurement.
struct CpuTime;

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns")
        } else if typical < 1e6 {
            (1e3, "µs")
        } else {
            (1e6, "ms")
        };
        for v in values {
            *v /= div;
        }
        unit
    }
    fn scale_throughputs(&self, _: f64, _: &Throughput, values: &mut [f64]) -> &'static str {
        for v in values {
            *v = 1e9 / *v;
        }
        "iter/s"
    }
    fn scale_for_machines(&self, _: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for CpuTime {
    type Intermediate = cpu_time::ThreadTime;
    type Value = Duration;
    fn start(&self) -> Self::Intermediate {
        cpu_time::ThreadTime::now()
    }
    fn end(&self, i: Self::Intermediate) -> Duration {
        i.elapsed()
    }
    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }
    fn zero(&self) -> Duration {
        Duration::ZERO
    }
    fn to_f64(&self, v: &Duration) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

fn cpu_criterion() -> Criterion<CpuTime> {
    Criterion::default().with_measurement(CpuTime)
}

fn rendering(c: &mut Criterion<CpuTime>) {
    let g = synth_garment(300, 400, [170, 40]);
    let frame = g.frame();
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 20.0], 0.4);
    let params = RenderParams::default();
    let mut r = GarmentRenderer::new(640, 480, &params);
    let mut layer = GarmentLayer::new(640, 480);
    let info = r.render(&frame, &shopper, &TRACKED, &mut layer);
    // The box the renderer resamples; the layer's own (ink) box is inside.
    let bbox = info.sampled;
    eprintln!(
        "resampled box {bbox:?}, layer box {:?}, levels {:?}",
        info.bbox,
        SimdLevel::available()
    );

    let mut grp = c.benchmark_group("rendering");
    grp.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(30);

    let pl = Placement::fit(&g.joints_2d, &TRACKED, &shopper, &TRACKED).unwrap();
    let mls = MlsParams::default();
    let cp = ControlPoints::from_joints(&shopper, &TRACKED, &g.joints_2d, &TRACKED, &pl, &mls);
    let mut grid = GridMap::new(640, 480, mls.grid_px);
    let rg = r.grid();
    let est = [
        rg.x0 as u32,
        rg.y0 as u32,
        rg.x0 as u32 + (rg.cols - 1) * rg.cell,
        rg.y0 as u32 + (rg.rows - 1) * rg.cell,
    ];
    eprintln!(
        "grid box of the renderer {est:?}, builds {}",
        info.grid_builds
    );
    // Three boxes: the one the renderer resamples (`sampled`), the one it
    // evaluates the grid on (its forward estimate, `render_box`), and the
    // whole frame.
    for (name, b0) in [
        ("sampled", bbox),
        ("render_box", est),
        ("full", [0, 0, 640, 480]),
    ] {
        for &level in SimdLevel::available() {
            grid.set_level(level);
            grp.bench_function(format!("mls_grid_8px_{name}/{}", level.name()), |b| {
                b.iter(|| grid.build(black_box(b0), &cp, &mls, &pl, g.origin))
            });
        }
    }
    grid.set_level(SimdLevel::detect());
    grid.build(bbox, &cp, &mls, &pl, g.origin);

    // `resample` is what the renderer runs (the frame's occupancy map,
    // skipping of empty cells, run kernels, only the ink box written);
    // `resample_scan` also scans the crop for its occupancy and writes the
    // zeros of the whole box (`Resampler::resample`, a frame without a
    // map); `resample_dense` samples every pixel of the box through the
    // checked row kernel (the reference both must equal).
    for &level in SimdLevel::available() {
        let mut rs = Resampler::for_output(640, 480, mls.grid_px, level);
        let src = g.image.view();
        let occ = g.occupancy.view();
        grp.bench_function(format!("resample/{}", level.name()), |b| {
            b.iter(|| {
                let mut v = layer.image.view_mut();
                black_box(rs.resample_ink(black_box(&src), Some(occ), &grid, bbox, &mut v));
            })
        });
    }
    for &level in SimdLevel::available() {
        let mut rs = Resampler::for_output(640, 480, mls.grid_px, level);
        let src = g.image.view();
        grp.bench_function(format!("resample_scan/{}", level.name()), |b| {
            b.iter(|| {
                let mut v = layer.image.view_mut();
                black_box(rs.resample(black_box(&src), &grid, bbox, &mut v));
            })
        });
    }
    for &level in SimdLevel::available() {
        let mut rs = Resampler::for_output(640, 480, mls.grid_px, level);
        let src = g.image.view();
        grp.bench_function(format!("resample_dense/{}", level.name()), |b| {
            b.iter(|| {
                let mut v = layer.image.view_mut();
                rs.resample_dense(black_box(&src), &grid, bbox, &mut v);
            })
        });
    }
    // Fully opaque crop: no cell can be skipped, every run inside the crop
    // takes the run kernel (the worst case of the renderer's path).
    let opaque = RgbaImage::filled(300, 400, [120, 80, 60, 255]);
    for &level in SimdLevel::available() {
        let mut rs = Resampler::for_output(640, 480, mls.grid_px, level);
        let src = opaque.view();
        let mut out = RgbaImage::new(640, 480);
        grp.bench_function(format!("resample_opaque/{}", level.name()), |b| {
            b.iter(|| {
                let mut v = out.view_mut();
                black_box(rs.resample(black_box(&src), &grid, bbox, &mut v));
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
                blend::over(level, &mut out.view_mut(), &layer.image.view(), layer.bbox)
            })
        });
    }
    // What the frame loop needs from compositing and conversion: the
    // two passes (composite onto a copy of the camera frame, convert it) and
    // the fused pass that reads the camera frame and the layer and writes
    // the framebuffer once.
    let xrgb = FrameLayout::xrgb8888(640, 480);
    for &level in SimdLevel::available() {
        let conv = Converter::new(640, 480, &xrgb, &ConvertParams::default(), level).unwrap();
        let mut fb = vec![0u8; xrgb.frame_bytes()];
        let mut out = cam.clone();
        grp.bench_function(format!("composite_then_xrgb8888/{}", level.name()), |b| {
            b.iter(|| {
                out.data.copy_from_slice(&cam.data);
                blend::over(level, &mut out.view_mut(), &layer.image.view(), layer.bbox);
                conv.convert(black_box(&out.view()), &mut fb).unwrap()
            })
        });
        grp.bench_function(format!("composite_fused_xrgb8888/{}", level.name()), |b| {
            b.iter(|| {
                conv.convert_over(
                    black_box(&cam.view()),
                    &layer.image.view(),
                    layer.bbox,
                    &mut fb,
                )
                .unwrap()
            })
        });
    }
    // The kiosk's steady state: the garment and the name block (text on a
    // transparent layer, drawn once per garment), fused.
    let painter = TextPainter::new(true);
    let mut text = RgbaImage::new(640, 480);
    let style = TextStyle {
        scale: 2,
        ..TextStyle::default()
    };
    let b = painter.draw_in(
        &mut text,
        "Blue summer dress",
        [0, 0, 640, 460],
        Anchor::BottomCenter,
        &style,
    );
    let text_box = painter.frame_box(b, 640);
    let layers = [
        Layer {
            image: layer.image.view(),
            bbox: layer.bbox,
        },
        Layer {
            image: text.view(),
            bbox: text_box,
        },
    ];
    for &level in SimdLevel::available() {
        let conv = Converter::new(640, 480, &xrgb, &ConvertParams::default(), level).unwrap();
        let mut fb = vec![0u8; xrgb.frame_bytes()];
        grp.bench_function(
            format!("composite_fused_text_xrgb8888/{}", level.name()),
            |b| {
                b.iter(|| {
                    conv.convert_layers(black_box(&cam.view()), &layers, &mut fb)
                        .unwrap()
                })
            },
        );
    }
    // The copy alone, to subtract from the composite figures.
    let mut out = cam.clone();
    grp.bench_function("composite/frame_copy_only", |b| {
        b.iter(|| out.data.copy_from_slice(black_box(&cam.data)))
    });

    let rgb565 = FrameLayout::rgb565(640, 480);
    let bgr24 = FrameLayout::bgr24(640, 480);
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
        let conv = Converter::new(640, 480, &layout, &p, SimdLevel::detect()).unwrap();
        let mut fb = vec![0u8; layout.frame_bytes()];
        grp.bench_function(format!("convert_{name}/reference"), |b| {
            b.iter(|| {
                conv.convert_layers_reference(black_box(&cam.view()), &[], &mut fb)
                    .unwrap()
            })
        });
        // The same screen with the garment and the name text fused in (the
        // kiosk's steady state on that screen), and its per-pixel reference.
        for &level in SimdLevel::available() {
            let conv = Converter::new(640, 480, &layout, &p, level).unwrap();
            let mut fb = vec![0u8; layout.frame_bytes()];
            grp.bench_function(format!("fused_text_{name}/{}", level.name()), |b| {
                b.iter(|| {
                    conv.convert_layers(black_box(&cam.view()), &layers, &mut fb)
                        .unwrap()
                })
            });
        }
        let conv = Converter::new(640, 480, &layout, &p, SimdLevel::detect()).unwrap();
        let mut fb = vec![0u8; layout.frame_bytes()];
        grp.bench_function(format!("fused_text_{name}/reference"), |b| {
            b.iter(|| {
                conv.convert_layers_reference(black_box(&cam.view()), &layers, &mut fb)
                    .unwrap()
            })
        });
    }
    grp.finish();
}

fn view300x400(d: &[u8]) -> RgbaView<'_> {
    RgbaView {
        width: 300,
        height: 400,
        stride: 300 * 4,
        data: d,
    }
}

fn flow_and_transition(c: &mut Criterion<CpuTime>) {
    let g = synth_garment(300, 400, [170, 40]);
    let g2 = synth_garment(292, 394, [174, 44]);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let (mut a, mut b) = (GarmentLayer::new(640, 480), GarmentLayer::new(640, 480));
    let shopper = posed_joints(&g.joints_2d, 1.0, [0.0, 20.0], 0.4);
    r.render(&g.frame(), &shopper, &TRACKED, &mut a);
    r.render(&g2.frame(), &shopper, &TRACKED, &mut b);
    // The 300x400 garment area of both layers.
    let bx = [170u32, 40, 470, 440];
    let crop = |l: &GarmentLayer| -> Vec<u8> {
        let s = l.image.stride();
        let mut v = Vec::with_capacity(300 * 400 * 4);
        for y in bx[1]..bx[3] {
            let o = y as usize * s + bx[0] as usize * 4;
            v.extend_from_slice(&l.image.data[o..o + 300 * 4]);
        }
        v
    };
    let (ca, cb) = (crop(&a), crop(&b));
    let mut grp = c.benchmark_group("flow");
    grp.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(20);
    for (name, params) in [
        ("fast", FlowParams::fast()),
        ("default", FlowParams::default()),
    ] {
        for &level in SimdLevel::available() {
            let mut dis = DisFlow::new(300, 400, &params);
            dis.set_level(level);
            let (va, vb) = (view300x400(&ca), view300x400(&cb));
            grp.bench_function(format!("dis_{name}_300x400/{}", level.name()), |bch| {
                bch.iter(|| {
                    dis.compute_rgba(black_box(&va), black_box(&vb)).unwrap();
                })
            });
        }
    }
    let mut t = Transition::new(640, 480, &TransitionParams::default());
    let mut out = GarmentLayer::new(640, 480);
    grp.bench_function("transition_begin_flow_640x480", |bch| {
        bch.iter(|| t.begin(black_box(&a), black_box(&b)))
    });
    grp.bench_function("transition_step", |bch| {
        bch.iter(|| {
            if !t.is_active() {
                t.begin(&a, &b);
            }
            t.step(black_box(&b), &mut out)
        })
    });
    grp.finish();
}

criterion_group! {
    name = benches;
    config = cpu_criterion();
    targets = rendering, flow_and_transition
}
criterion_main!(benches);
