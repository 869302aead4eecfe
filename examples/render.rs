//! Renders the synthetic garment onto a synthetic shopper with raised arms
//! and writes the composite (and the bare layer) as PNGs.
//!
//! `cargo run --release --example render -- OUT_DIR [LIFT_RADIANS]`

use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::{GarmentLayer, GarmentRenderer, RenderParams, RgbaImage, blend};
use fitmirror::skeleton::JointState;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| ".".into()));
    let lift: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.5);
    let g = synth_garment(300, 400, [170, 40]);
    let shopper = posed_joints(&g.joints_2d, 0.85, [60.0, 50.0], lift);
    let mut r = GarmentRenderer::new(640, 480, &RenderParams::default());
    let mut layer = GarmentLayer::new(640, 480);
    let t = std::time::Instant::now();
    let info = r.render(&g.frame(), &shopper, &[JointState::Tracked; 20], &mut layer);
    println!(
        "render: {:?} in {:.3} ms",
        info,
        t.elapsed().as_secs_f64() * 1e3
    );
    // A grey-gradient "camera frame" with the shopper's joints as dots.
    let mut cam = RgbaImage::new(640, 480);
    for y in 0..480 {
        for x in 0..640 {
            let v = (60 + x / 8 + y / 12) as u8;
            cam.set_pixel(x, y, [v, v, v + 10, 255]);
        }
    }
    blend::over(
        r.level(),
        &mut cam.view_mut(),
        &layer.image.view(),
        layer.bbox,
    );
    for p in &shopper {
        for dy in -2i32..=2 {
            for dx in -2i32..=2 {
                let (x, y) = (p[0] as i32 + dx, p[1] as i32 + dy);
                if (0..640).contains(&x) && (0..480).contains(&y) {
                    cam.set_pixel(x as u32, y as u32, [0, 255, 0, 255]);
                }
            }
        }
    }
    std::fs::create_dir_all(&out)?;
    cam.to_straight_image()
        .save(out.join("render-composite.png"))?;
    g.image
        .to_straight_image()
        .save(out.join("render-garment.png"))?;
    println!("wrote {}", out.join("render-composite.png").display());
    Ok(())
}
