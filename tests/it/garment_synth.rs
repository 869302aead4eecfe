//! Synthetic capture folders for the garment tests and benches: a clothing
//! model in a backdrop-coloured bodysuit wearing a striped shirt with
//! sleeves, in front of a noisy blue (or green) backdrop, with soft garment
//! edges, backdrop spill on the garment's rim, the exact garment alpha and
//! the skeleton track. Drawn from signed distances of capsules.

#![allow(dead_code)]

use std::path::Path;

use fitmirror::skeleton::{Intrinsics, JOINT_COUNT, Joint, JointState, Skeleton, Track};

/// How a synthetic capture is drawn.
#[derive(Clone, Copy, Debug)]
pub struct SynthSpec {
    pub width: u32,
    pub height: u32,
    pub frames: usize,
    /// Frames per clip.
    pub clip_len: usize,
    pub green: bool,
    /// Width of the soft garment edge, pixels.
    pub edge_px: f32,
    /// Strength of the backdrop spill on the garment rim (0..1).
    pub spill: f32,
    /// Write `alpha/` (exact alpha) and `masks/`.
    pub write_alpha: bool,
    pub seed: u64,
}

impl Default for SynthSpec {
    fn default() -> Self {
        SynthSpec {
            width: 160,
            height: 120,
            frames: 12,
            clip_len: 5,
            green: false,
            edge_px: 1.5,
            spill: 0.35,
            write_alpha: true,
            seed: 7,
        }
    }
}

impl SynthSpec {
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics::default().scaled_to(self.width, self.height)
    }

    pub fn backdrop(&self) -> [f32; 3] {
        if self.green {
            [40.0, 180.0, 60.0]
        } else {
            [25.0, 45.0, 190.0]
        }
    }

    fn bodysuit(&self) -> [f32; 3] {
        if self.green {
            [45.0, 170.0, 65.0]
        } else {
            [30.0, 50.0, 178.0]
        }
    }
}

/// A standing figure 2.5 m from the camera, arms swinging with `i`.
pub fn skeleton_at(i: usize) -> Skeleton {
    let ph = i as f32 * 0.15;
    let mut j = [[0f32; 3]; JOINT_COUNT];
    let z = 2.5 + 0.01 * (i % 7) as f32;
    let dx = 0.03 * (ph * 0.3).sin();
    let mut set = |n: Joint, p: [f32; 3]| j[n.index()] = p;
    set(Joint::HipCenter, [dx, -0.05, z]);
    set(Joint::Spine, [dx, 0.1, z]);
    set(Joint::ShoulderCenter, [dx, 0.45, z]);
    set(Joint::Head, [dx, 0.62, z]);
    let sides = [
        (
            -1f32,
            [
                Joint::ShoulderLeft,
                Joint::ElbowLeft,
                Joint::WristLeft,
                Joint::HandLeft,
                Joint::HipLeft,
                Joint::KneeLeft,
                Joint::AnkleLeft,
                Joint::FootLeft,
            ],
        ),
        (
            1f32,
            [
                Joint::ShoulderRight,
                Joint::ElbowRight,
                Joint::WristRight,
                Joint::HandRight,
                Joint::HipRight,
                Joint::KneeRight,
                Joint::AnkleRight,
                Joint::FootRight,
            ],
        ),
    ];
    for (s, (side, [sh, el, wr, ha, hip, kn, an, ft])) in sides.into_iter().enumerate() {
        // Arm angle from hanging down, swinging out.
        let a = 0.35 + 0.3 * (ph + s as f32 * 1.3).sin();
        let x = dx + side * 0.18;
        let (sa, ca) = (a.sin(), a.cos());
        set(sh, [x, 0.42, z]);
        set(el, [x + side * 0.27 * sa, 0.42 - 0.27 * ca, z]);
        set(wr, [x + side * 0.52 * sa, 0.42 - 0.52 * ca, z]);
        set(ha, [x + side * 0.60 * sa, 0.42 - 0.60 * ca, z]);
        let hx = dx + side * 0.1;
        set(hip, [hx, -0.1, z]);
        set(kn, [hx, -0.5, z]);
        set(an, [hx, -0.9, z]);
        set(ft, [hx, -0.95, z - 0.1]);
    }
    let mut s = Skeleton::tracked(i as f64 * 33.3, j);
    if i % 5 == 3 {
        s.states[Joint::HandLeft.index()] = JointState::Inferred;
    }
    s
}

fn seg_dist(p: [f32; 2], a: [f32; 2], b: [f32; 2]) -> f32 {
    let (vx, vy) = (b[0] - a[0], b[1] - a[1]);
    let (wx, wy) = (p[0] - a[0], p[1] - a[1]);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        ((wx * vx + wy * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((wx - t * vx).powi(2) + (wy - t * vy).powi(2)).sqrt()
}

/// One drawn frame: the capture image (RGB) and the exact garment alpha.
pub struct SynthFrame {
    pub rgb: Vec<u8>,
    pub alpha: Vec<u8>,
    /// The garment's own colour without spill (RGB; backdrop where alpha is 0).
    pub clean: Vec<u8>,
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 32) as u32
    }
    fn noise(&mut self, amp: f32) -> f32 {
        (self.next() % 1000) as f32 / 1000.0 * 2.0 * amp - amp
    }
}

/// Draws frame `i` of `spec`.
pub fn draw(spec: &SynthSpec, i: usize, s: &Skeleton) -> SynthFrame {
    let k = spec.intrinsics();
    let px = |j: Joint| k.project(s.joint(j)).unwrap();
    let m = k.fx / 525.0 * 2.5 / s.joint(Joint::HipCenter)[2];
    let (sc, hc) = (px(Joint::ShoulderCenter), px(Joint::HipCenter));
    let body: Vec<([f32; 2], [f32; 2], f32)> = vec![
        (px(Joint::Head), px(Joint::ShoulderCenter), 20.0 * m),
        (px(Joint::ElbowLeft), px(Joint::HandLeft), 10.0 * m),
        (px(Joint::ElbowRight), px(Joint::HandRight), 10.0 * m),
        (px(Joint::HipLeft), px(Joint::FootLeft), 15.0 * m),
        (px(Joint::HipRight), px(Joint::FootRight), 15.0 * m),
    ];
    let torso_r = 36.0 * m;
    let garment = [
        (
            [sc[0], sc[1] + 10.0 * m],
            [hc[0], hc[1] + 10.0 * m],
            torso_r,
        ),
        (px(Joint::ShoulderLeft), px(Joint::ElbowLeft), 13.0 * m),
        (px(Joint::ShoulderRight), px(Joint::ElbowRight), 13.0 * m),
    ];
    let bd = spec.backdrop();
    let suit = spec.bodysuit();
    let mut rng = Rng(spec.seed.wrapping_mul(0x9E37_79B9) ^ ((i as u64 + 1) * 0x1234_5677));
    let (w, h) = (spec.width as usize, spec.height as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut alpha = vec![0u8; w * h];
    let mut clean = vec![0u8; w * h * 3];
    for y in 0..h {
        let shade = 0.96 + 0.08 * y as f32 / h as f32;
        for x in 0..w {
            let p = [x as f32 + 0.5, y as f32 + 0.5];
            let sd = garment
                .iter()
                .map(|&(a, b, r)| seg_dist(p, a, b) - r)
                .fold(f32::INFINITY, f32::min);
            let a = (0.5 - sd / spec.edge_px).clamp(0.0, 1.0);
            let a8 = (a * 255.0).round() as u8;
            let a = a8 as f32 / 255.0;
            // Backdrop or bodysuit behind the garment.
            let on_suit = body.iter().any(|&(a, b, r)| seg_dist(p, a, b) < r);
            let base = if on_suit { suit } else { bd };
            let mut back = [0f32; 3];
            for c in 0..3 {
                back[c] = (base[c] * shade + rng.noise(3.0)).clamp(0.0, 255.0);
            }
            // Garment: stripes, a grey pocket, spill on the rim.
            let stripe = ((p[1] - sc[1]) / (12.0 * m)).floor() as i32 % 2 == 0;
            let mut f = if stripe {
                [200.0, 50.0, 40.0]
            } else {
                [230.0, 200.0, 70.0]
            };
            if (p[0] - (sc[0] + 14.0 * m)).abs() < 7.0 * m
                && (p[1] - (sc[1] + 30.0 * m)).abs() < 7.0 * m
            {
                f = [120.0, 120.0, 120.0];
            }
            let o = (y * w + x) * 3;
            for c in 0..3 {
                clean[o + c] = if a > 0.0 { f[c] as u8 } else { back[c] as u8 };
            }
            let rim = (-sd / 3.0).clamp(0.0, 1.0);
            let spill = spec.spill * (1.0 - rim);
            let kc = if spec.green { 1 } else { 2 };
            f[kc] = f[kc] + spill * (bd[kc] - f[kc]).max(0.0);
            for c in 0..3 {
                let v = a * f[c] + (1.0 - a) * back[c];
                rgb[o + c] = v.round().clamp(0.0, 255.0) as u8;
            }
            alpha[y * w + x] = a8;
        }
    }
    SynthFrame { rgb, alpha, clean }
}

/// The track of a synthetic capture.
pub fn track(spec: &SynthSpec) -> Track {
    let mut t = Track::default();
    for i in 0..spec.frames {
        t.push((i / spec.clip_len) as u32, skeleton_at(i));
    }
    t
}

/// Writes a whole capture folder: frames/, skeleton.csv, capture.toml and
/// (optionally) alpha/ and masks/. Returns the track as written.
pub fn write_capture(dir: &Path, spec: &SynthSpec) -> Track {
    let frames = dir.join("frames");
    std::fs::create_dir_all(&frames).unwrap();
    if spec.write_alpha {
        std::fs::create_dir_all(dir.join("alpha")).unwrap();
    }
    let t = track(spec);
    for (i, s) in t.frames.iter().enumerate() {
        let f = draw(spec, i, s);
        image::RgbImage::from_raw(spec.width, spec.height, f.rgb)
            .unwrap()
            .save(frames.join(format!("{i:06}.png")))
            .unwrap();
        if spec.write_alpha {
            image::GrayImage::from_raw(spec.width, spec.height, f.alpha)
                .unwrap()
                .save(dir.join("alpha").join(format!("{i:06}.png")))
                .unwrap();
        }
    }
    t.write_csv(&dir.join("skeleton.csv")).unwrap();
    let k = spec.intrinsics();
    std::fs::write(
        dir.join("capture.toml"),
        format!(
            "[camera]\nwidth = {}\nheight = {}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\n\
             [capture]\nkey = \"{}\"\ngarment = \"synthetic-shirt\"\ndisplay_name = \"Synthetic shirt\"\n",
            k.width,
            k.height,
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            if spec.green { "green" } else { "blue" }
        ),
    )
    .unwrap();
    // The track as the builder will read it back (CSV precision).
    Track::read(&dir.join("skeleton.csv")).unwrap()
}
