//! Renders the synthetic garment onto a synthetic shopper with raised arms
//! and writes PNGs: the composite, the bare garment, the mirrored screen
//! with text, and the "please call staff" screen.
//!
//! `cargo run --release --example render -- OUT_DIR [LIFT_RADIANS]`

use fitmirror::imaging::convert::{ConvertParams, Converter};
use fitmirror::imaging::pixfmt::FrameLayout;
use fitmirror::imaging::synth::{posed_joints, synth_garment};
use fitmirror::imaging::text::{Anchor, KioskScreen, TextPainter, TextStyle};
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

    // What the (mirrored) screen shows: text drawn pre-mirrored, then the
    // frame converted to the vfb's R,G,B,A layout, read back as a PNG.
    let params = ConvertParams::default();
    let layout = FrameLayout::rgba8888(640, 480);
    let conv = Converter::new(640, 480, &layout, &params, r.level())?;
    let painter = TextPainter::new(conv.is_mirrored());
    let area = conv.visible_rect();
    let mut screen = cam.clone();
    let title = TextStyle::default();
    painter.draw_in(
        &mut screen,
        "Striped shirt (3/8)",
        area,
        Anchor::TopCenter,
        &title,
    );
    let small = TextStyle {
        scale: 2,
        ..TextStyle::default()
    };
    let hint = "Press the button for the next garment";
    painter.draw_in(&mut screen, hint, area, Anchor::BottomCenter, &small);
    let mut fb = vec![0u8; layout.frame_bytes()];
    conv.convert(&screen.view(), &mut fb)?;
    image::RgbaImage::from_raw(640, 480, fb.clone())
        .expect("frame size")
        .save(out.join("render-screen.png"))?;
    let mut staff = RgbaImage::new(640, 480);
    painter.draw_screen(&mut staff, KioskScreen::CallStaff, area);
    conv.convert(&staff.view(), &mut fb)?;
    image::RgbaImage::from_raw(640, 480, fb)
        .expect("frame size")
        .save(out.join("render-call-staff.png"))?;
    println!("wrote {}", out.join("render-*.png").display());
    Ok(())
}
