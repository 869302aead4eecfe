//! Studio speed: one 640x480 garment-capture frame (meshes, rasterising at
//! 3x3 samples, resolving, spill, light, noise), its PNG encoding, and one
//! cloth solver step of the dress.
//!
//! Measured as the benchmark thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`),
//! not wall-clock time: the build machine is shared (load averages of 8x its
//! cores), and the question is what one core does, not what the scheduler
//! grants. The group `studio_wall` repeats the frame with wall-clock time.

use std::time::Duration;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, black_box, criterion_group, criterion_main};
use fitmirror::studio::body::{BodyLook, BodyParams};
use fitmirror::studio::capture::{self, FaultParams, FrameRenderer, Key};
use fitmirror::studio::garments::GarmentKind;
use fitmirror::studio::motion::{MotionSpec, Performance, Procedural};
use fitmirror::studio::raster::RasterParams;
use fitmirror::util::clock::thread_cpu_s;

/// CPU time of the calling thread, in nanoseconds.
struct CpuTime;

struct Nanos;

impl ValueFormatter for Nanos {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical >= 1e6 {
            (1e6, "ms (cpu)")
        } else if typical >= 1e3 {
            (1e3, "µs (cpu)")
        } else {
            (1.0, "ns (cpu)")
        };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match t {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => {
                *n as f64
            }
        };
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v);
        "elem/s (cpu)"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

impl Measurement for CpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_s()
    }
    fn end(&self, i: f64) -> f64 {
        thread_cpu_s() - i
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        v * 1e9
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &Nanos
    }
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "studio");
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "studio_wall");
}

fn bench<M: Measurement>(c: &mut Criterion<M>, group: &str) {
    let wall_only_frame = group == "studio_wall";
    let body = BodyParams::model();
    let rig = body.rig();
    let perf = Performance::new(&[MotionSpec::procedural(Procedural::SpinFast)], &rig, 1).unwrap();
    let n = 60;
    let prep = capture::prepare(perf, Some(GarmentKind::Dress), n, 30);
    let k = capture::camera(640, 480);
    let faults = FaultParams::default();
    let light = capture::light_map(&k, faults.light_falloff, 1);
    let bg: Vec<f32> = capture::backdrop(&k, Key::Blue, 1)
        .iter()
        .enumerate()
        .map(|(i, v)| v * light[i / 3])
        .collect();
    let look = BodyLook::suit(Key::Blue.rgb());
    let mut fr = FrameRenderer::new(k, RasterParams::default());
    let (cloth, snaps) = prep.cloth.as_ref().unwrap();
    let mut g = c.benchmark_group(group);
    g.measurement_time(Duration::from_secs(2)).sample_size(20);
    let mut i = 0;
    g.bench_function("capture_frame_640x480_dress", |b| {
        b.iter(|| {
            i = (i + 1) % n;
            fr.frame(
                black_box(&prep.joints[i]),
                &body,
                &look,
                Some((GarmentKind::Dress, Some((cloth, snaps[i].as_slice())))),
                &bg,
                &light,
                Some((Key::Blue.rgb(), faults.spill, faults.spill_radius_px)),
                faults.noise_sigma,
                1,
                i as u64,
            );
            black_box(&fr.rgb);
        })
    });
    if wall_only_frame {
        g.finish();
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.png");
    g.bench_function("png_write_640x480_rgb", |b| {
        b.iter(|| capture::write_png(&path, black_box(&fr.rgb), 640, 480, true).unwrap())
    });
    let mut cl = cloth.clone();
    let mut j = 0;
    g.bench_function("dress_cloth_step", |b| {
        b.iter(|| {
            j = (j + 1) % n;
            cl.step(black_box(&prep.joints[j]), 0.0);
        })
    });
    g.finish();
}

criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(CpuTime);
    targets = bench_cpu
}
criterion_group!(wall, bench_wall);
criterion_main!(cpu, wall);
