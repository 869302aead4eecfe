//! Sensor-layer kernels at the Kinect's 640x480: raw camera formats to RGBA
//! or millimetres, and decoding one UDP skeleton datagram.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fitmirror::hw::udp;
use fitmirror::hw::{Body, SkeletonFrame};
use fitmirror::imaging::camera_formats::{self as convert, DisparityBits, DisparityTable};
use fitmirror::skeleton::Skeleton;

const W: u32 = 640;
const H: u32 = 480;

fn pattern(len: usize) -> Vec<u8> {
    (0..len).map(|i| (i * 7 + i / 640) as u8).collect()
}

fn conversions(c: &mut Criterion) {
    let mut g = c.benchmark_group("convert_640x480");
    g.measurement_time(Duration::from_secs(2))
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500));
    let px = (W * H) as usize;
    let mut rgba = vec![0u8; px * 4];
    let yuyv = pattern(px * 2);
    g.bench_function("yuyv_to_rgba", |b| {
        b.iter(|| convert::yuyv_to_rgba(black_box(&yuyv), W as usize * 2, W, H, &mut rgba))
    });
    let bayer = pattern(px);
    g.bench_function("bayer_grbg_to_rgba", |b| {
        b.iter(|| convert::bayer_grbg_to_rgba(black_box(&bayer), W as usize, W, H, &mut rgba))
    });
    let rgb = pattern(px * 3);
    g.bench_function("rgb24_to_rgba", |b| {
        b.iter(|| convert::rgb24_to_rgba(black_box(&rgb), W as usize * 3, W, H, &mut rgba))
    });
    let y10b = pattern(convert::y10b_row_bytes(W) * H as usize);
    let table = DisparityTable::new(DisparityBits::Ten);
    let mut mm = vec![0u16; px];
    g.bench_function("y10b_depth_to_mm", |b| {
        b.iter(|| {
            convert::y10b_depth_to_mm(
                black_box(&y10b),
                convert::y10b_row_bytes(W),
                W,
                H,
                &table,
                &mut mm,
            )
        })
    });
    let z16 = pattern(px * 2);
    g.bench_function("z16_to_mm", |b| {
        b.iter(|| convert::z16_to_mm(black_box(&z16), W as usize * 2, W, H, &mut mm))
    });
    let img = image::RgbImage::from_fn(W, H, |x, y| image::Rgb([x as u8, y as u8, (x ^ y) as u8]));
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85)
        .encode_image(&img)
        .unwrap();
    let mut scratch = Vec::new();
    g.bench_function("mjpeg_to_rgba", |b| {
        b.iter(|| convert::mjpeg_to_rgba(black_box(&jpeg), W, H, &mut scratch, &mut rgba))
    });
    g.finish();
}

fn datagram(c: &mut Criterion) {
    let mut f = SkeletonFrame::default();
    for id in 0..6 {
        f.push(Body {
            id,
            skeleton: Skeleton::tracked(0.0, [[0.1, 0.2, 2.0]; 20]),
        });
    }
    let mut buf = [0u8; udp::MAX_BINARY_LEN];
    let n = udp::encode_binary(&f, 1, 1, &mut buf).unwrap();
    let mut json = String::new();
    udp::encode_json(&f, 1, 1, &mut json);
    let mut g = c.benchmark_group("udp_decode_6_bodies");
    g.measurement_time(Duration::from_secs(2)).sample_size(20);
    g.bench_function("binary", |b| {
        b.iter(|| udp::decode_binary(black_box(&buf[..n])))
    });
    g.bench_function("json", |b| {
        b.iter(|| udp::decode_json(black_box(json.as_bytes())))
    });
    g.finish();
}

criterion_group!(benches, conversions, datagram);
criterion_main!(benches);
