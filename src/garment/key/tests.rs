use super::*;

fn frame(w: u32, h: u32, bg: [u8; 3]) -> Vec<u8> {
    let mut v = Vec::with_capacity((w * h * 3) as usize);
    for _ in 0..w * h {
        v.extend_from_slice(&bg);
    }
    v
}

/// Paints the `n x n` square at (`x0`, `y0`) of an RGB frame `w` wide.
fn square(v: &mut [u8], w: u32, x0: u32, y0: u32, n: u32, c: [u8; 3]) {
    for y in y0..y0 + n {
        for x in x0..x0 + n {
            let i = ((y * w + x) * 3) as usize;
            v[i..i + 3].copy_from_slice(&c);
        }
    }
}

#[test]
fn detects_key_and_keys_a_square() {
    let (w, h) = (64u32, 48u32);
    for (bg, want) in [
        ([20, 40, 200], KeyColour::Blue),
        ([30, 190, 40], KeyColour::Green),
    ] {
        let mut v = frame(w, h, bg);
        for y in 10..30 {
            for x in 20..40 {
                let i = ((y * w + x) * 3) as usize;
                v[i..i + 3].copy_from_slice(&[200, 60, 50]);
            }
        }
        let src = Source {
            width: w,
            height: h,
            channels: 3,
            data: &v,
        };
        let k = key_frame(&src, &KeyParams::default()).unwrap();
        assert_eq!(k.key, want);
        assert_eq!(k.backdrop, bg);
        assert_eq!(k.image.pixel(25, 15), [200, 60, 50, 255]);
        assert_eq!(k.image.pixel(5, 5)[3], 0);
        let (o, c) = crop_to_garment(&k.image, 2);
        assert_eq!(o, [18, 8]);
        assert_eq!((c.width, c.height), (24, 24));
    }
}

#[test]
fn a_patch_beside_the_garment_is_dropped_and_the_garment_stays() {
    // A 100x100 garment and, apart from it, a 12x12 patch (larger than
    // a speckle, 1.4 % of the garment).
    let (w, h) = (160u32, 130u32);
    let mut v = frame(w, h, [20, 40, 200]);
    let mut put = |x0, y0, n, c| square(&mut v, w, x0, y0, n, c);
    put(15, 15, 100, [200, 60, 50]);
    put(135, 20, 12, [90, 90, 95]);
    let src = Source {
        width: w,
        height: h,
        channels: 3,
        data: &v,
    };
    let k = key_frame(&src, &KeyParams::default()).unwrap();
    assert_eq!(k.image.pixel(140, 25)[3], 0, "patch removed");
    assert_eq!(k.image.pixel(60, 60)[3], 255, "garment kept");
    let keep = KeyParams {
        min_piece_share: 0.0,
        ..KeyParams::default()
    };
    let k = key_frame(&src, &keep).unwrap();
    assert!(k.image.pixel(140, 25)[3] > 0, "kept when turned off");
}

#[test]
fn refuses_non_backdrop_and_cleans_speckles_and_holes() {
    let (w, h) = (40u32, 40u32);
    let grey = frame(w, h, [128, 128, 128]);
    let src = Source {
        width: w,
        height: h,
        channels: 3,
        data: &grey,
    };
    assert!(matches!(
        key_frame(&src, &KeyParams::default()),
        Err(KeyError::NoBackdrop(_))
    ));
    let blue = frame(w, h, [20, 40, 200]);
    let src = Source { data: &blue, ..src };
    let p = KeyParams {
        key: KeyColour::Green,
        ..KeyParams::default()
    };
    assert!(matches!(
        key_frame(&src, &p),
        Err(KeyError::WrongBackdrop { .. })
    ));
    // A 3x3 speckle and a 20x20 square with a 2x2 blue hole.
    let mut v = blue.clone();
    let mut put = |x: u32, y: u32, c: [u8; 3]| {
        let i = ((y * w + x) * 3) as usize;
        v[i..i + 3].copy_from_slice(&c);
    };
    for y in 2..5 {
        for x in 30..33 {
            put(x, y, [250, 250, 250]);
        }
    }
    for y in 12..32 {
        for x in 10..30 {
            put(x, y, [90, 90, 90]);
        }
    }
    for y in 20..22 {
        for x in 20..22 {
            put(x, y, [20, 40, 200]);
        }
    }
    let src = Source { data: &v, ..src };
    let k = key_frame(&src, &KeyParams::default()).unwrap();
    assert_eq!(k.image.pixel(31, 3)[3], 0, "speckle removed");
    assert_eq!(k.image.pixel(20, 20)[3], 255, "hole filled");
    assert_eq!(k.image.pixel(15, 15), [90, 90, 90, 255]);
    assert!(matches!(
        key_frame(
            &Source {
                data: &v[1..],
                ..src
            },
            &KeyParams::default()
        ),
        Err(KeyError::BadBuffer { .. })
    ));
    assert!(KeyParams::default().validate().is_ok());
    let bad = KeyParams {
        white_clip: 0.2,
        ..KeyParams::default()
    };
    assert!(bad.validate().unwrap_err().msg.contains("white_clip"));
}

#[test]
fn thin_strands_go_and_the_body_stays() {
    let (w, h) = (40usize, 30usize);
    let mut img = RgbaImage::new(w as u32, h as u32);
    let mut set = |x: usize, y: usize| {
        img.data[(y * w + x) * 4..(y * w + x) * 4 + 4].copy_from_slice(&[200, 0, 0, 255])
    };
    for y in 5..20 {
        for x in 5..15 {
            set(x, y);
        }
    }
    for x in 15..38 {
        set(x, 12);
        set(x, 13);
    }
    let reg = Region {
        x0: 0,
        y0: 0,
        x1: w,
        y1: h,
    };
    let mut s = KeyScratch::default();
    remove_thin_strands(&mut img, 2, reg, &mut s.masks, &mut s.cols);
    let a = |x: usize, y: usize| img.data[(y * w + x) * 4 + 3];
    assert_eq!(a(10, 10), 255);
    assert_eq!(a(5, 5), 255, "corners of the body survive the opening");
    assert_eq!(a(30, 12), 0, "the 2-pixel strand is gone");
    assert_eq!(a(16, 12), 255, "within r + 2 of the body it stays");
}

#[test]
fn mask_premultiplies() {
    let v = [200u8, 100, 50, 10, 20, 30];
    let src = Source {
        width: 2,
        height: 1,
        channels: 3,
        data: &v,
    };
    let m = apply_mask(&src, &[128, 0]).unwrap();
    assert_eq!(m.pixel(0, 0), [100, 50, 25, 128]);
    assert_eq!(m.pixel(1, 0), [0, 0, 0, 0]);
}

#[test]
fn the_backdrop_in_shadow_keys_out_and_black_fabric_stays() {
    // A garment; a patch of the backdrop's hue at half its brightness with
    // a small near-black core (the bodysuit in shadow: a raised fist); and
    // a black square: each apart from the others.
    let (w, h) = (200u32, 100u32);
    let bg = [22u8, 55, 154];
    let mut v = frame(w, h, bg);
    let mut put = |x0, y0, n, c| square(&mut v, w, x0, y0, n, c);
    put(20, 30, 40, [200, 60, 50]);
    put(90, 35, 30, [11, 28, 77]);
    put(102, 47, 6, [1, 1, 4]);
    put(150, 35, 30, [12, 12, 14]);
    let src = Source {
        width: w,
        height: h,
        channels: 3,
        data: &v,
    };
    let k = key_frame(&src, &KeyParams::default()).unwrap();
    assert_eq!(k.image.pixel(40, 50)[3], 255, "garment kept");
    for (x, y) in [(105, 50), (100, 45), (93, 38)] {
        assert_eq!(
            k.image.pixel(x, y)[3],
            0,
            "shadowed backdrop at ({x}, {y}) keyed out"
        );
    }
    assert_eq!(k.image.pixel(165, 50)[3], 255, "black fabric kept");
    // The plain key alone keeps the patch, opaque at its core.
    let plain = KeyParams {
        shadow_level: 0.0,
        ..KeyParams::default()
    };
    let k = key_frame(&src, &plain).unwrap();
    let a = k.image.pixel(105, 50)[3];
    assert!(a > 64, "plain key keeps the shadow: {a}");
}

#[test]
fn binary_square_filter_equals_the_reference() {
    let mut seed = 12345u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for (w, h) in [(1, 1), (7, 3), (13, 17), (40, 25)] {
        for density in [2u64, 5, 9] {
            let m: Vec<u8> = (0..w * h)
                .map(|_| u8::from(next() % 10 < density))
                .collect();
            for r in 0..6 {
                for grow in [false, true] {
                    let (mut t1, mut o1) = (vec![0u8; w * h], vec![0u8; w * h]);
                    let (mut t2, mut o2) = (vec![0u8; w * h], vec![0u8; w * h]);
                    let mut cols = Vec::new();
                    square_filter(&m, w, h, r, grow, &mut t1, &mut o1);
                    binary_square_filter(&m, w, h, r, grow, &mut t2, &mut o2, &mut cols);
                    assert_eq!(o1, o2, "{w}x{h} r {r} grow {grow} density {density}");
                }
            }
        }
    }
}

#[test]
fn every_simd_level_keys_the_same_frame() {
    // A textured disc with a soft, blue-spilled rim on a blue backdrop.
    let (w, h) = (160u32, 120u32);
    let bg = [30u8, 60, 200];
    let mut v = frame(w, h, bg);
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f32 - 80.0, y as f32 - 60.0);
            let a = (40.0 - (dx * dx + dy * dy).sqrt()).clamp(0.0, 3.0) / 3.0;
            if a == 0.0 {
                continue;
            }
            let g = [
                150.0 + 60.0 * (0.3 * dx).sin(),
                90.0 + 40.0 * (0.2 * dy).cos(),
                40.0 + 20.0 * (1.0 - a),
            ];
            let i = ((y * w + x) * 3) as usize;
            for c in 0..3 {
                v[i + c] = (a * g[c] + (1.0 - a) * bg[c] as f32).round() as u8;
            }
        }
    }
    let src = Source {
        width: w,
        height: h,
        channels: 3,
        data: &v,
    };
    let p = KeyParams::default();
    let mut want = RgbaImage::new(0, 0);
    let mut s = KeyScratch::default();
    s.set_simd(SimdLevel::Scalar);
    key_frame_into(&src, &p, &mut s, &mut want).unwrap();
    assert!(want.data.chunks_exact(4).any(|px| px[3] == 255));
    assert!(want.data.chunks_exact(4).any(|px| px[3] > 0 && px[3] < 255));
    for &level in SimdLevel::available() {
        let mut got = RgbaImage::new(0, 0);
        let mut s = KeyScratch::default();
        s.set_simd(level);
        key_frame_into(&src, &p, &mut s, &mut got).unwrap();
        assert!(got == want, "{level:?} keys differently from scalar");
    }
}

#[test]
fn key_and_crop_equals_keying_then_cropping_frame_after_frame() {
    // Garments moving across the frame (a large one, a small one far
    // away, an empty backdrop, a large one again) keyed with one scratch:
    // each crop must be what a freshly cleared frame gives.
    let (w, h) = (120u32, 90u32);
    let bg = [20, 40, 200];
    let mut s = KeyScratch::default();
    for (x0, y0, n) in [
        (10, 10, 60),
        (90, 60, 20),
        (0, 0, 0),
        (30, 5, 80),
        (5, 50, 30),
    ] {
        let mut v = frame(w, h, bg);
        if n > 0 {
            square(&mut v, w, x0, y0, n, [200, 60, 50]);
            square(&mut v, w, x0 + n / 4, y0 + n / 4, n / 2, [120, 150, 60]);
        }
        let src = Source {
            width: w,
            height: h,
            channels: 3,
            data: &v,
        };
        let p = KeyParams::default();
        let k = key_frame(&src, &p);
        let got = key_and_crop(&src, &p, &mut s, 3);
        match (k, got) {
            (Ok(k), Ok((kc, back, origin, crop))) => {
                let (o, c) = crop_to_garment(&k.image, 3);
                assert_eq!((kc, back), (k.key, k.backdrop));
                assert_eq!(origin, o);
                assert!(crop == c, "crop of the square at ({x0}, {y0}) differs");
                assert_eq!(n > 0, c.width > 0);
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            (a, b) => panic!("key_frame {:?} but key_and_crop {:?}", a.is_ok(), b.is_ok()),
        }
    }
}
