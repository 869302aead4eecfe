//! Writes a synthetic capture folder (frames/, skeleton.csv, capture.toml,
//! alpha/) for trying and timing `fitmirror db build`:
//!
//! ```text
//! cargo run --release --example garment_capture -- OUT_DIR [FRAMES] [WIDTH HEIGHT]
//! fitmirror db build --capture OUT_DIR --out shirt.garment
//! ```
//!
//! The drawing is the integration tests' (tests/it/garment_synth.rs).

#[path = "../tests/it/garment_synth.rs"]
mod synth;

use rayon::prelude::*;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: garment_capture OUT_DIR [FRAMES] [WIDTH HEIGHT]");
        std::process::exit(1);
    };
    let num = |i: usize, d: usize| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let spec = synth::SynthSpec {
        frames: num(1, 100),
        width: num(2, 640) as u32,
        height: num(3, 480) as u32,
        clip_len: 250,
        ..synth::SynthSpec::default()
    };
    let dir = std::path::Path::new(out);
    // Track, capture.toml and the first frames through the shared helper,
    // the rest in parallel.
    let head = synth::SynthSpec {
        frames: spec.frames.min(1),
        ..spec
    };
    synth::write_capture(dir, &head);
    let track = synth::track(&spec);
    track
        .write_csv(&dir.join("skeleton.csv"))
        .expect("write track");
    (0..spec.frames).into_par_iter().for_each(|i| {
        let f = synth::draw(&spec, i, &track.frames[i]);
        image::RgbImage::from_raw(spec.width, spec.height, f.rgb)
            .expect("size")
            .save(dir.join(format!("frames/{i:06}.png")))
            .expect("write frame");
        image::GrayImage::from_raw(spec.width, spec.height, f.alpha)
            .expect("size")
            .save(dir.join(format!("alpha/{i:06}.png")))
            .expect("write alpha");
    });
    println!(
        "{}: {} frames of {}x{}",
        dir.display(),
        spec.frames,
        spec.width,
        spec.height
    );
}
