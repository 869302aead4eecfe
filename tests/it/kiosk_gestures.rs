//! Gesture recognition on synthetic tracks (deliberate swipes and raises
//! recognised with the right direction; ordinary fitting movements not) and
//! on the 48 real PRECOG recordings (no false gestures).

use fitmirror::hw::selector::gesture::{Gesture, GestureDetector, GestureParams};
use fitmirror::skeleton::{Joint, Skeleton, Track};

use crate::util::shared_data;

const FRAME_MS: f64 = 1000.0 / 30.0;

/// A standing shopper in their own frame: `root` is HipCenter in Kinect
/// space, `yaw` turns the body (0 = facing the sensor, positive = turning
/// toward the shopper's left), hands are `[u, y, w]`: lateral from
/// ShoulderCenter (+ toward the shopper's right), height above HipCenter,
/// forward of ShoulderCenter (toward the sensor).
#[derive(Clone, Copy)]
struct Pose {
    root: [f32; 3],
    yaw_deg: f32,
    left: [f32; 3],
    right: [f32; 3],
}

const TORSO: f32 = 0.5;

impl Pose {
    fn standing() -> Pose {
        Pose {
            root: [0.1, 0.0, 2.6],
            yaw_deg: 0.0,
            left: [-0.22, -0.05, 0.05],
            right: [0.22, -0.05, 0.05],
        }
    }

    fn skeleton(&self, t_ms: f64, noise: &mut Lcg) -> Skeleton {
        let (s, c) = self.yaw_deg.to_radians().sin_cos();
        let centre = [self.root[0], self.root[1] + TORSO, self.root[2]];
        // body (u, y above hip, w) -> Kinect; axis (c, s), forward (s, -c).
        let at = |u: f32, y: f32, w: f32| {
            [
                centre[0] + u * c + w * s,
                self.root[1] + y,
                centre[2] + u * s - w * c,
            ]
        };
        let mid = |a: [f32; 3], b: [f32; 3], f: f32| {
            [
                a[0] + (b[0] - a[0]) * f,
                a[1] + (b[1] - a[1]) * f,
                a[2] + (b[2] - a[2]) * f,
            ]
        };
        let mut j = [[0.0f32; 3]; 20];
        use Joint::*;
        j[HipCenter.index()] = at(0.0, 0.0, 0.0);
        j[Spine.index()] = at(0.0, 0.25, 0.0);
        j[ShoulderCenter.index()] = at(0.0, TORSO, 0.0);
        j[Head.index()] = at(0.0, TORSO + 0.2, 0.0);
        let sl = at(-0.18, TORSO - 0.03, 0.0);
        let sr = at(0.18, TORSO - 0.03, 0.0);
        let hl = at(self.left[0], self.left[1], self.left[2]);
        let hr = at(self.right[0], self.right[1], self.right[2]);
        j[ShoulderLeft.index()] = sl;
        j[ShoulderRight.index()] = sr;
        j[ElbowLeft.index()] = mid(sl, hl, 0.5);
        j[ElbowRight.index()] = mid(sr, hr, 0.5);
        j[WristLeft.index()] = mid(sl, hl, 0.92);
        j[WristRight.index()] = mid(sr, hr, 0.92);
        j[HandLeft.index()] = hl;
        j[HandRight.index()] = hr;
        for (side, u) in [(0usize, -0.1f32), (1, 0.1)] {
            let base = if side == 0 {
                HipLeft.index()
            } else {
                HipRight.index()
            };
            j[base] = at(u, -0.05, 0.0);
            j[base + 1] = at(u, -0.5, 0.02);
            j[base + 2] = at(u, -0.9, 0.0);
            j[base + 3] = at(u, -0.95, 0.1);
        }
        // Kinect-like jitter, about 1 cm.
        for p in &mut j {
            for v in p.iter_mut() {
                *v += noise.next() * 0.01;
            }
        }
        Skeleton::tracked(t_ms, j)
    }
}

/// Deterministic noise in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// Smooth 0 -> 1 over the phase (a minimum-jerk-like cosine ease).
fn ease(f: f32) -> f32 {
    let f = f.clamp(0.0, 1.0);
    0.5 - 0.5 * (std::f32::consts::PI * f).cos()
}

fn lerp3(a: [f32; 3], b: [f32; 3], f: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
        a[2] + (b[2] - a[2]) * f,
    ]
}

/// Builds a track from key poses: each segment eases from one pose to the
/// next over its duration (ms).
fn track(start: Pose, segments: &[(f64, Pose)]) -> Vec<Skeleton> {
    let mut noise = Lcg(0x5eed);
    let mut out = Vec::new();
    let mut t = 0.0;
    let mut from = start;
    for &(dur, to) in segments {
        let n = (dur / FRAME_MS).round().max(1.0) as usize;
        for k in 0..n {
            let f = ease(k as f32 / n as f32);
            let p = Pose {
                root: lerp3(from.root, to.root, f),
                yaw_deg: from.yaw_deg + (to.yaw_deg - from.yaw_deg) * f,
                left: lerp3(from.left, to.left, f),
                right: lerp3(from.right, to.right, f),
            };
            out.push(p.skeleton(t, &mut noise));
            t += FRAME_MS;
        }
        from = to;
    }
    out.push(from.skeleton(t, &mut noise));
    out
}

fn enabled() -> GestureParams {
    GestureParams {
        enabled: true,
        ..Default::default()
    }
}

fn run(frames: &[Skeleton]) -> Vec<(usize, Gesture)> {
    let mut d = GestureDetector::new(enabled());
    frames
        .iter()
        .enumerate()
        .filter_map(|(i, s)| d.update(s).map(|g| (i, g)))
        .collect()
}

fn gestures(frames: &[Skeleton]) -> Vec<Gesture> {
    run(frames).into_iter().map(|(_, g)| g).collect()
}

/// Right hand up in front of the chest, left of centre, ready to swipe.
fn ready_right(p: Pose) -> Pose {
    Pose {
        right: [-0.1, 0.42, 0.3],
        ..p
    }
}

fn swiped_right(p: Pose) -> Pose {
    Pose {
        right: [0.42, 0.45, 0.28],
        ..p
    }
}

#[test]
fn a_swipe_toward_the_shoppers_right_is_next() {
    let s = Pose::standing();
    let frames = track(
        s,
        &[
            (600.0, ready_right(s)),
            (500.0, ready_right(s)),
            (400.0, swiped_right(s)),
            (600.0, swiped_right(s)),
            (700.0, s),
            (500.0, s),
        ],
    );
    assert_eq!(gestures(&frames), [Gesture::Next]);
}

#[test]
fn a_left_hand_swipe_toward_the_shoppers_left_is_previous() {
    let s = Pose::standing();
    let ready = Pose {
        left: [0.1, 0.4, 0.3],
        ..s
    };
    let done = Pose {
        left: [-0.45, 0.43, 0.27],
        ..s
    };
    let frames = track(
        s,
        &[
            (600.0, ready),
            (400.0, ready),
            (350.0, done),
            (500.0, done),
            (600.0, s),
        ],
    );
    assert_eq!(gestures(&frames), [Gesture::Previous]);
}

#[test]
fn the_return_stroke_is_swallowed_and_a_later_swipe_counts() {
    let s = Pose::standing();
    let frames = track(
        s,
        &[
            (600.0, ready_right(s)),
            (400.0, ready_right(s)),
            (350.0, swiped_right(s)),
            (150.0, swiped_right(s)),
            // Straight back, just as fast: inside the cool-down.
            (350.0, ready_right(s)),
            (1200.0, ready_right(s)),
            (350.0, swiped_right(s)),
            (500.0, swiped_right(s)),
            (600.0, s),
        ],
    );
    assert_eq!(gestures(&frames), [Gesture::Next, Gesture::Next]);
}

#[test]
fn a_swipe_of_a_turned_and_displaced_shopper_is_still_recognised() {
    let s = Pose {
        root: [-0.6, 0.1, 3.2],
        yaw_deg: 25.0,
        ..Pose::standing()
    };
    let frames = track(
        s,
        &[
            (600.0, ready_right(s)),
            (300.0, ready_right(s)),
            (400.0, swiped_right(s)),
            (600.0, s),
        ],
    );
    assert_eq!(gestures(&frames), [Gesture::Next]);
}

#[test]
fn both_hands_held_above_the_head_is_start_once() {
    let s = Pose::standing();
    let up = Pose {
        left: [-0.25, TORSO + 0.45, 0.05],
        right: [0.25, TORSO + 0.45, 0.05],
        ..s
    };
    let frames = track(
        s,
        &[
            (700.0, up),
            (1300.0, up),
            (2000.0, up),
            (700.0, s),
            (300.0, s),
        ],
    );
    let got = run(&frames);
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(got[0].1, Gesture::Start);
    // Above the head from about 0.5 s on; the hold completes 1 s later.
    let at_ms = got[0].0 as f64 * FRAME_MS;
    assert!((1300.0..1900.0).contains(&at_ms), "{at_ms}");
    // A short raise (0.5 s) is not enough.
    let frames = track(s, &[(700.0, up), (500.0, up), (700.0, s)]);
    assert!(gestures(&frames).is_empty());
}

#[test]
fn ordinary_fitting_movements_are_not_gestures() {
    let s = Pose::standing();
    let crossed = Pose {
        left: [0.12, 0.38, 0.16],
        right: [-0.12, 0.36, 0.17],
        ..s
    };
    let on_hips = Pose {
        left: [-0.3, 0.0, 0.0],
        right: [0.3, 0.0, 0.0],
        ..s
    };
    let turn = |p: Pose, deg: f32| Pose { yaw_deg: deg, ..p };
    let cases: Vec<(&str, Vec<Skeleton>)> = vec![
        (
            "turning to look at the side, arms hanging",
            track(
                s,
                &[
                    (800.0, turn(s, 60.0)),
                    (600.0, turn(s, 60.0)),
                    (1600.0, turn(s, -60.0)),
                    (800.0, s),
                ],
            ),
        ),
        (
            "turning fast with arms crossed at the chest",
            track(
                crossed,
                &[
                    (500.0, turn(crossed, 45.0)),
                    (700.0, turn(crossed, -45.0)),
                    (500.0, crossed),
                ],
            ),
        ),
        (
            "turning with hands on hips",
            track(
                on_hips,
                &[
                    (600.0, turn(on_hips, 70.0)),
                    (900.0, turn(on_hips, -70.0)),
                    (600.0, on_hips),
                ],
            ),
        ),
        (
            "stepping sideways with a hand at the chest",
            track(
                ready_right(s),
                &[
                    (
                        700.0,
                        Pose {
                            root: [0.9, 0.0, 2.6],
                            ..ready_right(s)
                        },
                    ),
                    (700.0, ready_right(s)),
                ],
            ),
        ),
        (
            "raising an arm sideways to look at the sleeve",
            track(
                s,
                &[
                    (
                        700.0,
                        Pose {
                            right: [0.85, TORSO - 0.02, 0.02],
                            ..s
                        },
                    ),
                    (
                        800.0,
                        Pose {
                            right: [0.85, TORSO - 0.02, 0.02],
                            ..s
                        },
                    ),
                    (700.0, s),
                ],
            ),
        ),
        (
            "smoothing the garment slowly across the chest",
            track(
                s,
                &[
                    (
                        600.0,
                        Pose {
                            right: [-0.1, 0.3, 0.15],
                            ..s
                        },
                    ),
                    (
                        1200.0,
                        Pose {
                            right: [0.25, 0.3, 0.15],
                            ..s
                        },
                    ),
                    (600.0, s),
                ],
            ),
        ),
        (
            "reaching forward (a punch-like push) at chest height",
            track(
                s,
                &[
                    (500.0, ready_right(s)),
                    (
                        200.0,
                        Pose {
                            right: [0.0, 0.45, 0.65],
                            ..s
                        },
                    ),
                    (400.0, ready_right(s)),
                    (500.0, s),
                ],
            ),
        ),
        ("waving at the mirror, starting from rest at one side", {
            let at = |u: f32| Pose {
                right: [u, 0.45, 0.3],
                ..s
            };
            track(
                s,
                &[
                    (600.0, at(-0.2)),
                    (400.0, at(-0.2)),
                    (280.0, at(0.3)),
                    (280.0, at(-0.2)),
                    (280.0, at(0.3)),
                    (280.0, at(-0.2)),
                    (500.0, s),
                ],
            )
        }),
        (
            "one hand up to fix the hair",
            track(
                s,
                &[
                    (
                        700.0,
                        Pose {
                            right: [0.1, TORSO + 0.3, 0.05],
                            ..s
                        },
                    ),
                    (
                        1500.0,
                        Pose {
                            right: [0.1, TORSO + 0.3, 0.05],
                            ..s
                        },
                    ),
                    (700.0, s),
                ],
            ),
        ),
    ];
    for (name, frames) in cases {
        let got = run(&frames);
        assert!(got.is_empty(), "{name}: {got:?}");
    }
}

#[test]
fn real_precog_tracks_give_no_false_gestures() {
    let Some(dir) = shared_data("kinect/precog16") else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 48);
    let (mut frames, mut false_gestures) = (0usize, Vec::new());
    for f in &files {
        let t = Track::read(f).unwrap();
        frames += t.len();
        for (i, g) in run(&t.frames) {
            false_gestures.push(format!("{} frame {i}: {g:?}", f.display()));
        }
    }
    eprintln!(
        "PRECOG: {} tracks, {frames} frames, {} false gestures",
        files.len(),
        false_gestures.len()
    );
    assert!(false_gestures.is_empty(), "{false_gestures:#?}");
}
