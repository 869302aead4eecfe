use super::*;

/// The Sobel formula with every neighbour index clamped, pixel by pixel.
fn gradients_reference(img: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let at = |x: isize, y: isize| {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        img[y * w + x]
    };
    let (mut gx, mut gy) = (vec![0.0; w * h], vec![0.0; w * h]);
    for y in 0..h as isize {
        for x in 0..w as isize {
            let right = at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1);
            let left = at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1);
            let down = at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1);
            let up = at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1);
            gx[y as usize * w + x as usize] = 0.125 * (right - left);
            gy[y as usize * w + x as usize] = 0.125 * (down - up);
        }
    }
    (gx, gy)
}

#[test]
fn gradients_equal_the_clamped_reference() {
    for (w, h) in [(1, 1), (2, 3), (3, 2), (17, 9), (64, 5)] {
        let img: Vec<f32> = (0..w * h)
            .map(|i| ((i * 7919) % 251) as f32 * 0.9)
            .collect();
        let (mut gx, mut gy) = (vec![0.0; w * h], vec![0.0; w * h]);
        gradients(&img, w, h, &mut gx, &mut gy);
        let (rx, ry) = gradients_reference(&img, w, h);
        assert_eq!(gx, rx, "x gradient at {w}x{h}");
        assert_eq!(gy, ry, "y gradient at {w}x{h}");
    }
}

#[test]
fn a_linear_ramp_has_its_slope_as_gradient() {
    let (w, h) = (12, 6);
    let img: Vec<f32> = (0..w * h)
        .map(|i| 3.0 * (i % w) as f32 - 2.0 * (i / w) as f32)
        .collect();
    let (mut gx, mut gy) = (vec![0.0; w * h], vec![0.0; w * h]);
    gradients(&img, w, h, &mut gx, &mut gy);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            assert_eq!(gx[y * w + x], 3.0);
            assert_eq!(gy[y * w + x], -2.0);
        }
    }
}

#[test]
fn box_filter_equals_the_clamped_window_mean() {
    for (w, h, r) in [(8, 8, 1), (13, 9, 4), (9, 20, 8), (30, 8, 3)] {
        let mut lv = Level::with_capacity(w, h, 4, false);
        lv.set_size(w, h, 4);
        let f = |i: usize, k: usize| ((i * 37 + k * 11) % 29) as f32 * 0.25 - 3.0;
        for i in 0..w * h {
            lv.u[i] = f(i, 0);
            lv.v[i] = f(i, 1);
        }
        let (u0, v0) = (lv.u.clone(), lv.v.clone());
        kernels::smooth_level(&mut lv, r);
        let ri = r as isize;
        for y in 0..h as isize {
            for x in 0..w as isize {
                let (mut su, mut sv) = (0.0f64, 0.0f64);
                for dy in -ri..=ri {
                    for dx in -ri..=ri {
                        let xx = (x + dx).clamp(0, w as isize - 1) as usize;
                        let yy = (y + dy).clamp(0, h as isize - 1) as usize;
                        su += u0[yy * w + xx] as f64;
                        sv += v0[yy * w + xx] as f64;
                    }
                }
                let n = ((2 * r + 1) * (2 * r + 1)) as f64;
                let q = y as usize * w + x as usize;
                assert!(
                    (lv.u[q] as f64 - su / n).abs() < 1e-4
                        && (lv.v[q] as f64 - sv / n).abs() < 1e-4,
                    "{w}x{h} r {r} at ({x}, {y}): {} {} against {} {}",
                    lv.u[q],
                    lv.v[q],
                    su / n,
                    sv / n
                );
            }
        }
    }
}

#[test]
fn validate_names_the_bad_field() {
    assert!(FlowParams::default().validate().is_ok());
    assert!(FlowParams::fast().validate().is_ok());
    assert!(FlowParams::refined().validate().is_ok());
    let bad = |p: FlowParams, field: &str| {
        let e = p.validate().unwrap_err();
        assert!(e.msg.contains(field), "{e:?} does not name {field}");
    };
    bad(
        FlowParams {
            step_fraction: 0.0,
            ..FlowParams::default()
        },
        "step_fraction",
    );
    bad(
        FlowParams {
            step_fraction: 1.5,
            ..FlowParams::default()
        },
        "step_fraction",
    );
    bad(
        FlowParams {
            coarse_stride: 9,
            ..FlowParams::default()
        },
        "coarse_stride",
    );
    bad(
        FlowParams {
            patch_stride: 0,
            ..FlowParams::default()
        },
        "patch_stride",
    );
}

#[test]
fn the_coarse_stride_applies_above_the_finest_level_only() {
    let p = FlowParams {
        finest_level: 1,
        patch_stride: 8,
        coarse_stride: 4,
        ..FlowParams::default()
    };
    assert_eq!(p.stride_at(1), 8);
    assert_eq!(p.stride_at(2), 4);
    assert_eq!(p.stride_at(5), 4);
    let same = FlowParams {
        coarse_stride: 0,
        ..p
    };
    assert_eq!(same.stride_at(3), 8);
}
