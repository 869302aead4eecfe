//! Garment database benches: opening a 5,000-frame file (cold and warm page
//! cache; no pixel reads), a frame's first use (pixel checksum), and the
//! per-frame ingest stages at 640x480 (PNG decode, keying). End-to-end
//! ingest throughput is measured with `fitmirror db build` on a capture
//! from `examples/garment_capture.rs` (see hardware-notes).

#[path = "../tests/it/garment_synth.rs"]
mod synth;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fitmirror::garment::key::{KeyParams, Source, key_frame};
use fitmirror::garment::{
    FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, WriteOptions,
    evict_from_page_cache,
};
use fitmirror::imaging::RgbaImage;
use fitmirror::skeleton::{Intrinsics, JOINT_COUNT};

const FRAMES: usize = 5000;

fn write_db(path: &std::path::Path) {
    let k = Intrinsics::default();
    let meta = GarmentMeta {
        name: "bench".into(),
        display_name: "Bench".into(),
        intrinsics: k,
        matte: Matte::Blue,
        created_unix_s: 0,
    };
    let mut w = GarmentWriter::create(path, meta, WriteOptions::default(), FRAMES as u32).unwrap();
    // 200x300 crops (a garment's box at 640x480): 1.2 GB of pixels.
    let crop = RgbaImage::filled(200, 300, [90, 20, 20, 255]);
    for i in 0..FRAMES {
        let s = synth::skeleton_at(i);
        let mut j2 = [[0f32; 2]; JOINT_COUNT];
        for (o, p) in j2.iter_mut().zip(&s.joints) {
            *o = k.project(*p).unwrap_or([0.0; 2]);
        }
        let m = FrameMeta {
            clip: (i / 250) as u32,
            index_in_clip: (i % 250) as u32,
            skeleton: s,
            joints_2d: j2,
            origin: [200, 100],
            source_frame: i as u32,
        };
        w.push(&m, crop.view()).unwrap();
    }
    w.finish().unwrap();
}

fn bench_open(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.garment");
    write_db(&path);
    let opts = OpenOptions::default();
    let mut g = c.benchmark_group("garment_open");
    g.measurement_time(Duration::from_secs(2)).sample_size(20);
    g.bench_function("open_5000_warm", |b| {
        b.iter(|| black_box(GarmentDb::open(black_box(&path), &opts).unwrap()))
    });
    g.bench_function("open_5000_cold", |b| {
        b.iter_batched(
            || evict_from_page_cache(&path).unwrap(),
            |()| black_box(GarmentDb::open(&path, &opts).unwrap()),
            criterion::BatchSize::PerIteration,
        )
    });
    // What a cold open leaves resident: the metadata, not the pixels.
    evict_from_page_cache(&path).unwrap();
    let db = GarmentDb::open(&path, &opts).unwrap();
    eprintln!(
        "cold open of {} frames: {:.2} MB resident of {:.1} MB file ({:.2} MB metadata and features)",
        db.len(),
        db.resident_bytes().unwrap() as f64 / 1e6,
        db.file_len() as f64 / 1e6,
        db.feature_bytes() as f64 / 1e6
    );
    g.bench_function("frame_first_use_200x300", |b| {
        b.iter_batched(
            || GarmentDb::open(&path, &opts).unwrap(),
            |db| {
                black_box(db.frame(black_box(1234)).unwrap().pixels.data.len());
                db
            },
            criterion::BatchSize::PerIteration,
        )
    });
    let db = GarmentDb::open(&path, &opts).unwrap();
    db.frame(77).unwrap();
    g.bench_function("frame_verified", |b| {
        b.iter(|| black_box(db.frame(black_box(77)).unwrap().pixels.width))
    });
    g.finish();
}

fn bench_ingest_stages(c: &mut Criterion) {
    let spec = synth::SynthSpec {
        width: 640,
        height: 480,
        ..synth::SynthSpec::default()
    };
    let s = synth::skeleton_at(3);
    let f = synth::draw(&spec, 3, &s);
    let mut png = Vec::new();
    image::RgbImage::from_raw(640, 480, f.rgb.clone())
        .unwrap()
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mut g = c.benchmark_group("garment_ingest");
    g.measurement_time(Duration::from_secs(2)).sample_size(20);
    g.bench_function("decode_png_640x480", |b| {
        b.iter(|| {
            black_box(
                image::load_from_memory(black_box(&png))
                    .unwrap()
                    .into_rgb8(),
            )
        })
    });
    let params = KeyParams::default();
    g.bench_function("key_frame_640x480", |b| {
        b.iter(|| {
            let src = Source {
                width: 640,
                height: 480,
                channels: 3,
                data: black_box(&f.rgb),
            };
            black_box(key_frame(&src, &params).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench_open, bench_ingest_stages);
criterion_main!(benches);
