//! The kiosk end to end: studio data -> garment database -> `replay` and the
//! daemon as a child process.

use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fitmirror::garment::build::{BuildInputs, BuildParams, build};
use fitmirror::skeleton::{Joint, JointState, Track};
use fitmirror::studio::capture::{
    CaptureSpec, ShopperSpec, camera, render_capture, render_shopper,
};
use fitmirror::studio::garments::GarmentKind;
use fitmirror::studio::motion::MotionSpec;

use crate::util::{fitmirror_bin, tempdir};

const W: u32 = 160;
const H: u32 = 120;

/// A small dress database and a shopper recording whose first frames have
/// no usable torso (nobody in front of the mirror).
fn fixture(dir: &Path) -> (PathBuf, PathBuf, usize) {
    let motions = |names: &[&str]| {
        names
            .iter()
            .map(|m| MotionSpec::parse(m).unwrap())
            .collect::<Vec<_>>()
    };
    let mut cap = CaptureSpec::new(GarmentKind::Dress, motions(&["turn-slow", "arms-raise"]));
    cap.frames = Some(90);
    cap.width = W;
    cap.height = H;
    render_capture(&cap, &dir.join("capture"), &|_, _| {}).unwrap();
    let garments = dir.join("garments");
    std::fs::create_dir_all(&garments).unwrap();
    let inputs = BuildInputs {
        frames_dir: dir.join("capture/frames"),
        skeleton: dir.join("capture/skeleton.csv"),
        masks_dir: None,
        out: garments.join("dress.garment"),
        name: "dress".into(),
        display_name: "Dress".into(),
        intrinsics: Some(camera(W, H)),
        created_unix_s: 0,
    };
    build(&inputs, &BuildParams::default(), false).unwrap();
    let mut sh = ShopperSpec::new(motions(&["wave", "turn-slow"]));
    sh.frames = Some(48);
    sh.width = W;
    sh.height = H;
    render_shopper(&sh, &dir.join("shopper"), &|_, _| {}).unwrap();
    // Nobody for the first frames: the torso is not tracked.
    let absent = 12;
    let track_path = dir.join("shopper/skeleton.csv");
    let mut t = Track::read(&track_path).unwrap();
    for s in t.frames.iter_mut().take(absent) {
        s.states = [JointState::NotTracked; 20];
    }
    t.write_csv(&track_path).unwrap();
    (garments, dir.join("shopper"), absent)
}

fn config(dir: &Path, garments: &Path, extra: &str) -> PathBuf {
    let k = camera(W, H);
    let text = format!(
        "[garments]\ndir = \"{}\"\n\n[camera]\nsource = \"neutral\"\nwidth = {W}\nheight = {H}\n\n\
         [camera.intrinsics]\nwidth = {W}\nheight = {H}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\n\
         [engagement]\nengage_after_ms = 100\n\n[transfer]\nlookahead_frames = 4\n\n[display]\nmirror = false\n{extra}",
        garments.display(),
        k.fx,
        k.fy,
        k.cx,
        k.cy
    );
    let p = dir.join("fitmirror.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn replay_dresses_the_shopper_frame_by_frame() {
    let tmp = tempdir();
    let (garments, shopper, absent) = fixture(tmp.path());
    let cfg = config(tmp.path(), &garments, "");
    let out = tmp.path().join("out");
    let trace = tmp.path().join("trace.jsonl");
    let st = Command::new(fitmirror_bin())
        .args(["replay", "--config"])
        .arg(&cfg)
        .arg("--skeleton")
        .arg(shopper.join("skeleton.csv"))
        .arg("--video")
        .arg(&shopper)
        .arg("--out")
        .arg(&out)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let frames: Vec<_> = std::fs::read_dir(&out).unwrap().flatten().collect();
    assert_eq!(frames.len(), 48, "one output frame per input frame");
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 48);
    let truth = Track::read(&shopper.join("truth_skeleton.csv")).unwrap();
    let k = camera(W, H);
    let mut dressed = 0;
    for (i, l) in lines.iter().enumerate() {
        for key in [
            "frame",
            "db_frame",
            "clip",
            "d",
            "jump",
            "translate",
            "scale",
            "ms",
        ] {
            assert!(l.get(key).is_some(), "trace line {i} lacks {key}");
        }
        let shown = l["shown_frame"].as_u64().unwrap() as usize;
        let has_garment = l["bbox"].is_array();
        if shown < absent {
            assert!(
                !has_garment,
                "frame {i} shows input {shown}: nobody there, yet a garment"
            );
            continue;
        }
        if !has_garment {
            // Engagement dwell plus the look-ahead: only the first frames after arrival.
            assert!(
                shown < absent + 10,
                "frame {i} (input {shown}): shopper present but no garment"
            );
            continue;
        }
        dressed += 1;
        // The garment covers the torso: the mid-point of the true spine and
        // shoulder centre lies inside the drawn box.
        let s = &truth.frames[shown];
        let a = k.project(s.joint(Joint::Spine)).unwrap();
        let b = k.project(s.joint(Joint::ShoulderCenter)).unwrap();
        let (x, y) = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0);
        let bb: Vec<f64> = l["bbox"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(
            x as f64 >= bb[0] && x as f64 <= bb[2] && y as f64 >= bb[1] && y as f64 <= bb[3],
            "frame {i}: torso ({x:.0}, {y:.0}) outside the garment box {bb:?}"
        );
    }
    assert!(dressed >= 24, "only {dressed} dressed frames");
}

/// A NOTIFY_SOCKET for the child and the messages it receives.
struct NotifySocket {
    sock: UnixDatagram,
    path: PathBuf,
}

impl NotifySocket {
    fn new(dir: &Path) -> Self {
        let path = dir.join("notify.sock");
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        NotifySocket { sock, path }
    }

    fn wait_for(&self, what: &str, timeout: Duration) -> bool {
        let t0 = Instant::now();
        let mut buf = [0u8; 4096];
        while t0.elapsed() < timeout {
            if let Ok(n) = self.sock.recv(&mut buf)
                && String::from_utf8_lossy(&buf[..n])
                    .lines()
                    .any(|l| l == what)
            {
                return true;
            }
        }
        false
    }
}

#[test]
fn daemon_reports_ready_reloads_and_stops_cleanly() {
    let tmp = tempdir();
    let (garments, shopper, _) = fixture(tmp.path());
    let screen = tmp.path().join("screen.fb");
    let extra = format!(
        "kind = \"file\"\npath = \"{}\"\n\n[skeleton]\nsource = \"replay\"\nreplay_track = \"{}\"\n\n[kinect]\nenabled = false\n",
        screen.display(),
        shopper.join("skeleton.csv").display()
    );
    let cfg = config(tmp.path(), &garments, &extra);
    let notify = NotifySocket::new(tmp.path());
    let log = tmp.path().join("daemon.log");
    let mut child = Command::new(fitmirror_bin())
        .args(["run", "--config"])
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &notify.path)
        .env_remove("JOURNAL_STREAM")
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let pid = child.id() as i32;
    let logs = || std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        notify.wait_for("READY=1", Duration::from_secs(20)),
        "no READY=1; log:\n{}",
        logs()
    );
    // Frames reach the screen file.
    let t0 = Instant::now();
    while !(screen.exists() && std::fs::metadata(&screen).unwrap().len() > 0)
        && t0.elapsed() < Duration::from_secs(5)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let frame = fitmirror::hw::display_file::FileFrame::read(&screen).unwrap();
    assert_eq!((frame.to_rgba().width, frame.to_rgba().height), (W, H));
    // A broken reload is refused and the daemon keeps running.
    let good = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, "[kiosk]\nfps = \"fast\"\n").unwrap();
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(pid, libc::SIGHUP) };
    assert!(
        notify.wait_for("READY=1", Duration::from_secs(10)),
        "no READY=1 after reload; log:\n{}",
        logs()
    );
    assert!(
        child.try_wait().unwrap().is_none(),
        "daemon exited on a bad reload; log:\n{}",
        logs()
    );
    assert!(logs().contains("reload refused"), "log:\n{}", logs());
    // A good reload is applied.
    std::fs::write(&cfg, good).unwrap();
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGHUP) };
    assert!(notify.wait_for("READY=1", Duration::from_secs(10)));
    let t0 = Instant::now();
    while !logs().contains("configuration reloaded") && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        logs().contains("configuration reloaded"),
        "log:\n{}",
        logs()
    );
    // SIGTERM: exit 0 within a second.
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGTERM) };
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "did not stop within 1 s; log:\n{}",
            logs()
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success(), "exit {status:?}; log:\n{}", logs());
    // The screen is left cleared.
    let last = fitmirror::hw::display_file::FileFrame::read(&screen)
        .unwrap()
        .to_rgba();
    assert!(
        last.data
            .chunks_exact(4)
            .all(|p| p[0] == 0 && p[1] == 0 && p[2] == 0),
        "screen not cleared"
    );
}

/// `fitmirror render`: a still shopper over a camera picture settles on one
/// frame; the picture shows through outside the garment, the result is
/// deterministic, and a picture of the wrong size is a usage error.
#[test]
fn render_writes_the_settled_screen_frame() {
    let tmp = tempdir();
    let (garments, shopper, absent) = fixture(tmp.path());
    let cfg = config(tmp.path(), &garments, "");
    // The shopper standing still in one of the recording's tracked poses.
    let src = Track::read(&shopper.join("skeleton.csv")).unwrap();
    let mut pose = src.frames[absent + 10];
    let mut still = Track::default();
    for i in 0..90 {
        pose.t_ms = f64::from(i) * 1000.0 / 30.0;
        still.push(0, pose);
    }
    let track = tmp.path().join("still.csv");
    still.write_csv(&track).unwrap();
    // A camera picture no garment pixel is likely to match exactly.
    let camera = image::RgbImage::from_fn(W, H, |x, y| {
        image::Rgb([
            (x * 255 / W) as u8,
            (y * 255 / H) as u8,
            ((x + y) % 256) as u8,
        ])
    });
    let cam_png = tmp.path().join("camera.png");
    camera.save(&cam_png).unwrap();
    let render = |out: &Path, picture: &Path| {
        Command::new(fitmirror_bin())
            .args(["render", "--config"])
            .arg(&cfg)
            .arg("--camera-frame")
            .arg(picture)
            .arg("--skeleton")
            .arg(&track)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let out_a = tmp.path().join("a.png");
    let st = render(&out_a, &cam_png);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(
        String::from_utf8_lossy(&st.stdout).contains("settled at frame"),
        "{}",
        String::from_utf8_lossy(&st.stdout)
    );
    let a = image::open(&out_a).unwrap().to_rgb8();
    assert_eq!(a.dimensions(), (W, H));
    let same = a
        .pixels()
        .zip(camera.pixels())
        .filter(|(p, q)| p == q)
        .count() as f64
        / f64::from(W * H);
    assert!(
        (0.4..0.99).contains(&same),
        "{:.1}% of the pixels are the camera's: wanted the picture with a garment on it",
        100.0 * same
    );
    let out_b = tmp.path().join("b.png");
    assert!(render(&out_b, &cam_png).status.success());
    assert_eq!(
        a.as_raw(),
        image::open(&out_b).unwrap().to_rgb8().as_raw(),
        "two renders of the same inputs differ"
    );
    let small = tmp.path().join("small.png");
    image::RgbImage::new(W / 2, H / 2).save(&small).unwrap();
    let st = render(&tmp.path().join("c.png"), &small);
    assert_eq!(st.status.code(), Some(1), "wrong picture size: exit 1");
    assert!(String::from_utf8_lossy(&st.stderr).contains("camera.width/height"));
}

/// `kiosk.simd` caps every stage: search, DP, warp, transition and flow
/// as well as the composite (they used to detect the CPU on their own).
#[test]
fn kiosk_simd_caps_every_stage() {
    use fitmirror::config::Config;
    use fitmirror::imaging::SimdLevel;
    use fitmirror::kiosk::pipeline::{Pipeline, open_garments};

    let tmp = tempdir();
    let (garments, _, _) = fixture(tmp.path());
    let k = camera(W, H);
    for (name, cap) in [("scalar", SimdLevel::Scalar), ("sse41", SimdLevel::Sse41)] {
        let text = format!(
            "[garments]\ndir = \"{}\"\n[camera]\nsource = \"neutral\"\nwidth = {W}\nheight = {H}\n\
             [camera.intrinsics]\nwidth = {W}\nheight = {H}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
             [kiosk]\nsimd = \"{name}\"\n[display]\nkind = \"none\"\n",
            garments.display(),
            k.fx,
            k.fy,
            k.cx,
            k.cy
        );
        let (cfg, _) = Config::from_str(&text, &tmp.path().join("c.toml")).unwrap();
        let p = Pipeline::new(&cfg, open_garments(&cfg), 0.0).unwrap();
        let l = p.simd_levels();
        let want = cap.min(SimdLevel::detect());
        assert_eq!(l.composite, want, "{name}");
        assert_eq!(l.search, Some(want), "{name}: search");
        assert!(l.render <= want, "{name}: render {:?}", l.render);
        assert_eq!(l.transition, want, "{name}: transition");
        assert_eq!(l.flow, want, "{name}: flow");
    }
}

/// The steady state's screen (the delayed camera frame with the garment and
/// the name layers, composited by the converter) is byte for byte the
/// composed frame with its text, converted; for every output layout,
/// rotated, scaled, mirrored or not. Attract and the lost fade take the
/// composed path and must show up too.
#[test]
fn fused_screen_equals_the_composed_frame_converted() {
    use fitmirror::config::Config;
    use fitmirror::hw::{Body, SkeletonFrame};
    use fitmirror::imaging::convert::{Converter, Fit};
    use fitmirror::imaging::pixfmt::FrameLayout;
    use fitmirror::imaging::{RgbaImage, SimdLevel};
    use fitmirror::kiosk::output::convert_params;
    use fitmirror::kiosk::pipeline::{Pipeline, open_garments};

    let tmp = tempdir();
    let (garments, shopper, _) = fixture(tmp.path());
    let track = Track::read(&shopper.join("skeleton.csv")).unwrap();
    let rgb565 = FrameLayout {
        stride: W as usize * 2 + 8,
        ..FrameLayout::rgb565(W, H)
    };
    let bgr24 = FrameLayout::bgr24(W, H);
    // (layout, rotation, fit)
    let outputs = [
        (FrameLayout::xrgb8888(W, H), 0u16, Fit::Cover),
        (FrameLayout::rgba8888(W, H), 180, Fit::Cover),
        (rgb565, 0, Fit::Cover),
        (bgr24, 0, Fit::Cover),
        (FrameLayout::xrgb8888(H, W), 90, Fit::Cover),
        (FrameLayout::xrgb8888(2 * W + 3, 2 * H), 0, Fit::Cover),
        (FrameLayout::xrgb8888(200, 200), 270, Fit::Contain),
    ];
    let k = camera(W, H);
    for mirror in [false, true] {
        let text = format!(
            "[garments]\ndir = \"{}\"\n[camera]\nsource = \"neutral\"\nwidth = {W}\nheight = {H}\n\
             [camera.intrinsics]\nwidth = {W}\nheight = {H}\nfx = {}\nfy = {}\ncx = {}\ncy = {}\n\
             [engagement]\nengage_after_ms = 100\n[transfer]\nlookahead_frames = 4\n\
             [kiosk]\nlost_hold_ms = 200\nlost_fade_ms = 300\n[display]\nmirror = {mirror}\n",
            garments.display(),
            k.fx,
            k.fy,
            k.cx,
            k.cy
        );
        let (cfg, _) = Config::from_str(&text, &tmp.path().join("c.toml")).unwrap();
        let convs: Vec<Converter> = outputs
            .iter()
            .map(|(layout, rot, fit)| {
                let mut p = convert_params(&cfg);
                p.rotation_deg = *rot;
                p.fit = *fit;
                assert_eq!(p.mirror, mirror);
                Converter::new(W, H, layout, &p, SimdLevel::detect()).unwrap()
            })
            .collect();
        let mut got: Vec<Vec<u8>> = outputs
            .iter()
            .map(|o| vec![0u8; o.0.frame_bytes()])
            .collect();
        let mut want = got.clone();
        let mut p = Pipeline::new(&cfg, open_garments(&cfg), 0.0).unwrap();
        let (mut fused_text, mut composed_frames) = (0, 0);
        // The recording, then nobody (lost, its fade, attract).
        for i in 0..track.len() + 30 {
            let t = i as f64 * 1000.0 / 30.0;
            let mut frame = SkeletonFrame {
                t_ms: t,
                seq: i as u64,
                ..SkeletonFrame::default()
            };
            if i < track.len() {
                frame.push(Body {
                    id: 1,
                    skeleton: track.frames[i],
                });
            }
            // A camera picture that changes from frame to frame.
            let mut colour = RgbaImage::filled(W, H, [(i * 5 % 256) as u8, 120, 200, 255]);
            for (j, px) in colour.data.chunks_exact_mut(4).enumerate() {
                px[1] = ((j * 7 + i) % 256) as u8;
            }
            p.step(&colour, &frame, t, true);
            p.overlay();
            let screen = p.screen();
            match screen.layers().len() {
                0 => composed_frames += 1,
                2 => fused_text += 1,
                _ => {}
            }
            for (c, g) in convs.iter().zip(got.iter_mut()) {
                screen.convert(c, g).unwrap();
            }
            let composed = p.composed();
            for (c, w) in convs.iter().zip(want.iter_mut()) {
                c.convert(&composed.view(), w).unwrap();
            }
            for (o, (g, w)) in outputs.iter().zip(got.iter().zip(&want)) {
                let first = g.iter().zip(w).position(|(a, b)| a != b);
                assert!(
                    g == w,
                    "frame {i} mirror {mirror} {:?}: fused screen differs from the composed frame at byte {first:?}",
                    (o.0.width, o.0.height, o.0.bits_per_pixel, o.1, o.2)
                );
            }
        }
        assert!(
            fused_text > 10,
            "only {fused_text} frames took the fused path with the name"
        );
        assert!(
            composed_frames > 5,
            "only {composed_frames} composed frames"
        );
    }
}

/// Regression: `demo` run outside the source tree left an empty `config/`
/// folder behind (it created `config/../demo-cache`), and the replay
/// command the README gave worked only inside the source tree. A small demo
/// (`--capture-frames`) in an empty folder: afterwards that folder holds
/// only the cache and the output, and the printed replay command works from
/// another folder.
#[test]
fn demo_writes_only_its_folders_and_a_replay_command_that_works_anywhere() {
    let dir = tempdir();
    let work = dir.path().join("work");
    let elsewhere = dir.path().join("elsewhere");
    std::fs::create_dir_all(&work).unwrap();
    std::fs::create_dir_all(&elsewhere).unwrap();
    let o = Command::new(fitmirror_bin())
        .current_dir(&work)
        .args(["demo", "--frames", "12", "--capture-frames", "12"])
        .output()
        .expect("run demo");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut entries: Vec<String> = std::fs::read_dir(&work)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    entries.sort();
    assert_eq!(entries, ["demo-cache", "demo-out"], "{stdout}");
    let replay_toml = work.join("demo-out/replay.toml");
    assert!(replay_toml.is_file(), "{stdout}");
    let line = stdout
        .lines()
        .skip_while(|l| !l.starts_with("replay it from any folder"))
        .nth(1)
        .unwrap_or_else(|| panic!("no replay command in {stdout}"));
    let words: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(&words[..2], ["fitmirror", "replay"], "{line}");
    assert!(
        words[2..]
            .iter()
            .all(|w| w.starts_with("--") || w.starts_with('/')),
        "every path is absolute: {line}"
    );
    let o = Command::new(fitmirror_bin())
        .current_dir(&elsewhere)
        .args(&words[1..])
        .output()
        .expect("run replay");
    assert!(
        o.status.success(),
        "{line}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let pngs = std::fs::read_dir(work.join("demo-out/replay"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count();
    assert_eq!(pngs, 12);
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
    // The configuration means the same from anywhere.
    let o = Command::new(fitmirror_bin())
        .current_dir(&elsewhere)
        .arg("check-config")
        .arg(&replay_toml)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
