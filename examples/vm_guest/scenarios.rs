//! The scenarios of the VM device tests and what they share. Each one
//! first checks the virtual devices it needs (so a failure there is told
//! apart from a daemon bug), then runs the daemon against them. The
//! tolerances and time limits are the named constants below;
//! `hardware-notes/vm-tests.md` documents them. Scenarios 1 and 2 are here,
//! 3 and 4 in `outages.rs`, the depth tracker's in `depth.rs`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::Env;
use crate::camera;
use crate::compare::{self, RgbFrame, Tolerance};
use crate::daemon::Daemon;
use crate::fb::{self, Fb};
use crate::gpio::{EdgeLine, SimChip};
use crate::keys::{self, VirtualKeyboard};
use crate::report::{CheckError, Outcome, Scenario, Verdict, fail};
use crate::sys;
use crate::track;
use crate::util;

/// Camera and screen size of every scenario.
pub(crate) const WIDTH: u32 = 640;
pub(crate) const HEIGHT: u32 = 480;
/// Name vfb gives its framebuffer (`drivers/video/fbdev/vfb.c`).
pub(crate) const VFB_NAME: &str = "Virtual FB";
/// Under TCG the daemon starts slowly: generous limits for start-up.
pub(crate) const READY_TIMEOUT: Duration = Duration::from_secs(60);
pub(crate) const STATE_TIMEOUT: Duration = Duration::from_secs(20);
pub(crate) const STOP_TIMEOUT: Duration = Duration::from_secs(10);
/// The issue's bound: the fault screen shows within 2 s of the camera loss.
pub(crate) const FAULT_SCREEN_LIMIT: Duration = Duration::from_secs(2);
/// A reopened camera must be back on screen within this (back-off included).
pub(crate) const RESUME_LIMIT: Duration = Duration::from_secs(20);
/// A garment switch must be logged within this of the button press.
pub(crate) const SWITCH_LIMIT: Duration = Duration::from_secs(3);
/// How long a button is held down, and the contact bounce the debounce must
/// merge: BURST_PRESSES short closures 2 ms apart, then the press held for
/// PRESS_HOLD (a bouncing push button), all within one press.
pub(crate) const PRESS_HOLD: Duration = Duration::from_millis(80);
pub(crate) const BURST_PRESSES: u32 = 6;
pub(crate) const BURST_GAP: Duration = Duration::from_millis(2);
/// The buttons' `debounce_ms` in the scenario config (the default, 30).
pub(crate) const BUTTON_DEBOUNCE_MS: u32 = 30;
/// After a switch, nothing more may be logged for this long.
pub(crate) const QUIET_AFTER_SWITCH: Duration = Duration::from_millis(1500);
/// A switch is "visible" when at least this fraction of the screen changed.
pub(crate) const VISIBLE_CHANGE: f64 = 0.002;
/// The fault screen replaces the mirror: at least this fraction changes.
pub(crate) const FAULT_CHANGE: f64 = 0.3;
/// The Kinect: the tilt the config asks for, and how long start-up may take.
pub(crate) const KINECT_TILT_DEG: i32 = 10;
pub(crate) const KINECT_START_LIMIT: Duration = Duration::from_secs(10);
/// After an unplug the daemon gets this long to log it (once).
pub(crate) const UNPLUG_WINDOW: Duration = Duration::from_secs(5);
pub(crate) const REPLUG_LIMIT: Duration = Duration::from_secs(20);
/// The picture is steady once it stayed the same over this many presented
/// frames (more than the scenario configs' look-ahead, TRANSFER_LOOKAHEAD:
/// the delay line shows older camera frames for that many).
pub(crate) const STEADY_FRAMES: u32 = 5;
pub(crate) const STEADY_POLL: Duration = Duration::from_millis(15);
pub(crate) const STEADY_TIMEOUT: Duration = Duration::from_secs(40);
/// `transfer.lookahead_frames` of the scenario configs: the emulated CPU
/// runs the daemon at a few frames per second, and every look-ahead frame
/// delays the picture (and a steady screen) by one frame.
pub(crate) const TRANSFER_LOOKAHEAD: u32 = 2;

pub(crate) fn pass(s: impl Into<String>) -> Result<Outcome, CheckError> {
    Ok(Outcome::Pass(s.into()))
}

pub(crate) fn scenario_dir(env: &Env, id: u8) -> Result<PathBuf, CheckError> {
    let d = env.work.join(format!("s{id}"));
    std::fs::create_dir_all(&d).map_err(CheckError::io("mkdir", &d))?;
    Ok(d)
}

/// The daemon configuration every scenario starts from (the keys of
/// `config/fitmirror.toml`): vivid in RGB24 (no colour conversion, so
/// pixels outside the garment are the camera's exactly), the still track,
/// vfb without mirroring or scaling, no periodic stats line (it names the
/// garment, which would count as a switch). No `[kinect]` table: the
/// scenarios append theirs ([`KINECT_OFF`] or scenario 3's).
pub(crate) fn base_config(env: &Env, camera: &Path, fb: &Path, track: &Path) -> String {
    base_config_at(env, camera, fb, track, 30.0)
}

/// [`base_config`] with the loop and the camera at `fps` frames per second.
pub(crate) fn base_config_at(
    env: &Env,
    camera: &Path,
    fb: &Path,
    track: &Path,
    fps: f32,
) -> String {
    let skeleton = format!(
        "source = \"replay\"\nreplay_track = \"{}\"\nreplay_loop = true\n",
        track.display()
    );
    config_with_skeleton(env, camera, fb, &skeleton, fps)
}

/// The scenario config with `skeleton` as the body of its `[skeleton]` table.
pub(crate) fn config_with_skeleton(
    env: &Env,
    camera: &Path,
    fb: &Path,
    skeleton: &str,
    fps: f32,
) -> String {
    format!(
        r#"# written by vm_guest
[kiosk]
stats_interval_s = 86400
fps = {fps:.1}

[transfer]
lookahead_frames = {TRANSFER_LOOKAHEAD}

[camera]
source = "v4l2"
device = "{camera}"
format = "rgb24"
fps = {fps:.1}
width = {WIDTH}
height = {HEIGHT}

[skeleton]
{skeleton}
[display]
kind = "fbdev"
device = "{fb}"
mirror = false
rotation = 0
vsync = false

[garments]
dir = "{garments}"

[logging]
level = "info"
"#,
        camera = camera.display(),
        fb = fb.display(),
        garments = env.garments.display(),
    )
}

/// The `[kinect]` table of the scenarios without a motor.
pub(crate) const KINECT_OFF: &str = "\n[kinect]\nenabled = false\n";

/// What a daemon scenario needs before it can start; `Err` is the skip reason.
pub(crate) fn daemon_prerequisites(env: &Env, min_garments: usize) -> Result<(), String> {
    if let Some(r) = &env.daemon_missing {
        return Err(r.clone());
    }
    if let Some(r) = env.garments_missing() {
        return Err(format!("daemon not built: no garments ({r})"));
    }
    let n = env.garment_names().len();
    if n < min_garments {
        return Err(format!(
            "daemon not built: {n} garments prepared, {min_garments} needed"
        ));
    }
    Ok(())
}

/// Writes the config and checks it with `fitmirror check-config`.
pub(crate) fn write_config(env: &Env, dir: &Path, text: &str) -> Result<PathBuf, CheckError> {
    let p = dir.join("fitmirror.toml");
    std::fs::write(&p, text).map_err(CheckError::io("write", &p))?;
    let out = Command::new(&env.fitmirror)
        .arg("check-config")
        .arg(&p)
        .output()
        .map_err(CheckError::io("spawn check-config", &env.fitmirror))?;
    if !out.status.success() {
        return fail(format!(
            "check-config refused the scenario config: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(p)
}

/// Reads the screen until it has stayed the same over [`STEADY_FRAMES`]
/// presented frames. The daemon double-buffers on vfb and pans to each new
/// frame, so a change of the panned offset is a new frame, and the page
/// just panned to is not being drawn while it is read.
pub(crate) fn steady_screen(fb: &Fb) -> Result<RgbFrame, CheckError> {
    let t = Instant::now();
    let (_, mut offset, _) = fb.layout()?;
    let mut last: Option<RgbFrame> = None;
    let mut same = 0u32;
    let mut changed = 0.0;
    loop {
        if t.elapsed() > STEADY_TIMEOUT {
            return fail(format!(
                "screen never steady over {STEADY_FRAMES} frames within {STEADY_TIMEOUT:?} ({} equal in a row; {:.2}% of pixels changed at the last change)",
                same,
                100.0 * changed
            ));
        }
        std::thread::sleep(STEADY_POLL);
        let (_, o, _) = fb.layout()?;
        if o == offset {
            continue;
        }
        offset = o;
        let now = fb.read()?;
        match &last {
            Some(l) if *l == now => {
                same += 1;
                if same >= STEADY_FRAMES {
                    return Ok(now);
                }
            }
            Some(l) => {
                changed = now.differing_fraction(l);
                same = 0;
                last = Some(now);
            }
            None => last = Some(now),
        }
    }
}

pub(crate) fn print_daemon_log(d: &Daemon) {
    for l in d.dump().lines() {
        println!("VMT daemon | {l}");
    }
}

/// The vivid node with on-screen text off, and one clean frame of it.
pub(crate) fn vivid_frame(sc: &mut Scenario, env: &mut Env) -> Option<PathBuf> {
    let mut node = None;
    sc.check("vivid-node", || {
        let n = camera::wait_vivid(Duration::from_secs(3))?;
        let name = util::read_attr(
            Path::new("/sys/class/video4linux")
                .join(n.file_name().unwrap_or_default())
                .join("name"),
        )?;
        node = Some(n.clone());
        pass(format!("{} ({name})", n.display()))
    });
    let node = node?;
    let ok = sc.check("vivid-static-pattern", || {
        camera::osd_off(&node)?;
        let frames = camera::capture_rgb(&node, WIDTH, HEIGHT, 3)?;
        let colours = frames[2].distinct_colours();
        if frames[1] != frames[2] {
            return fail(format!(
                "two frames with OSD off differ in {:.2}% of pixels",
                100.0 * frames[1].differing_fraction(&frames[2])
            ));
        }
        if colours < 8 {
            return fail(format!("test pattern has only {colours} colours"));
        }
        env.camera_frame = Some(frames[2].clone());
        pass(format!(
            "{WIDTH}x{HEIGHT} RGB24, identical frames, {colours} colours"
        ))
    });
    ok.then_some(node)
}

pub(crate) fn vfb(sc: &mut Scenario, env: &Env) -> Option<Fb> {
    let mut out = None;
    sc.check("vfb-layout", || {
        let p = fb::find_by_name(VFB_NAME)
            .ok_or_else(|| CheckError::Failed("no Virtual FB under /sys/class/graphics".into()))?;
        let f = Fb::open(&p)?;
        let (l, _, id) = f.layout()?;
        if (l.width, l.height, l.bits_per_pixel) != (WIDTH, HEIGHT, 32) {
            return fail(format!(
                "{id}: {}x{}-{}, not {WIDTH}x{HEIGHT}-32",
                l.width, l.height, l.bits_per_pixel
            ));
        }
        // vfb's 32-bpp layout is R,G,B,A in byte order (red offset 0); a
        // screen read back with any other assumption would hide bugs.
        if (l.red.offset, l.green.offset, l.blue.offset) != (0, 8, 16) {
            return fail(format!("unexpected vfb layout {l:?}"));
        }
        let detail = format!(
            "{} {id} {}x{}-{} line_length={} red@{} green@{} blue@{}",
            p.display(),
            l.width,
            l.height,
            l.bits_per_pixel,
            l.line_length,
            l.red.offset,
            l.green.offset,
            l.blue.offset
        );
        out = Some(f);
        pass(detail)
    });
    let f = out?;
    let ok = sc.check("fb-write-readback", || {
        let Some(frame) = env.camera_frame.as_ref() else {
            return Ok(Outcome::Skip("no camera frame".into()));
        };
        f.write(frame)?;
        let back = f.read()?;
        if &back != frame {
            return fail(format!(
                "read back differs in {:.2}% of pixels",
                100.0 * back.differing_fraction(frame)
            ));
        }
        pass("camera frame written in the reported layout reads back identical")
    });
    ok.then_some(f)
}

/// Starts the daemon and waits for READY and `state=fitting`.
pub(crate) fn start_daemon(
    sc: &mut Scenario,
    env: &Env,
    dir: &Path,
    config: &Path,
) -> Option<Daemon> {
    let mut out = None;
    sc.check("daemon-ready", || {
        let mut d = Daemon::start(&env.fitmirror, config, &dir.join("daemon.log"))?;
        let t = d.wait_ready(READY_TIMEOUT);
        let r = t.map(|t| format!("READY=1 after {} ms (pid {})", t.as_millis(), d.pid()));
        out = Some(d);
        r.map(Outcome::Pass)
    });
    let mut d = out?;
    let ok = sc.check("daemon-fitting", || {
        let l = d.wait_line(0, "state=fitting", STATE_TIMEOUT)?;
        pass(format!(
            "state=fitting {} ms after start",
            l.at.duration_since(d.started).as_millis()
        ))
    });
    if !ok {
        print_daemon_log(&d);
        return None;
    }
    Some(d)
}

/// Stops the daemon (a check of its own) and prints its log when anything
/// in the scenario failed.
pub(crate) fn stop_daemon(sc: &mut Scenario, d: Daemon) {
    let log_path = d.log_path.clone();
    sc.check("daemon-sigterm", || {
        let t = d.stop(STOP_TIMEOUT)?;
        pass(format!("exit 0 {} ms after SIGTERM", t.as_millis()))
    });
    if sc.has_failures() {
        let log = std::fs::read_to_string(&log_path).unwrap_or_default();
        for l in log.lines() {
            println!("VMT daemon | {l}");
        }
    }
}

pub(crate) fn load_png(path: &Path) -> Result<RgbFrame, CheckError> {
    let img = image::open(path)
        .map_err(|source| CheckError::Image {
            path: path.to_owned(),
            source,
        })?
        .to_rgb8();
    Ok(RgbFrame {
        width: img.width(),
        height: img.height(),
        rgb: img.into_raw(),
    })
}

pub(crate) fn save_png(path: &Path, f: &RgbFrame) -> Result<(), CheckError> {
    image::save_buffer(
        path,
        &f.rgb,
        f.width,
        f.height,
        image::ExtendedColorType::Rgb8,
    )
    .map_err(|source| CheckError::Image {
        path: path.to_owned(),
        source,
    })
}

/// Scenario 1: capture to screen.
pub fn capture_to_screen(env: &mut Env) -> Verdict {
    let mut sc = Scenario::begin(1, "capture-to-screen");
    let node = vivid_frame(&mut sc, env);
    let screen = vfb(&mut sc, env);
    let (Some(node), Some(screen)) = (node, screen) else {
        sc.fail_now(
            "devices",
            "device checks failed: daemon part not run".into(),
        );
        return sc.finish();
    };
    if let Err(reason) = daemon_prerequisites(env, 1) {
        sc.skip("daemon", &reason);
        return sc.finish();
    }
    let Ok(dir) = scenario_dir(env, 1) else {
        sc.fail_now("scratch", "cannot create the scenario folder".into());
        return sc.finish();
    };
    let track = dir.join("still.csv");
    let camera_png = dir.join("camera.png");
    let mut config = None;
    let ok = sc.check("config", || {
        track::write_still_track(&track, 20)?;
        let frame = env
            .camera_frame
            .as_ref()
            .ok_or_else(|| CheckError::Failed("no camera frame".into()))?;
        save_png(&camera_png, frame)?;
        let text = base_config(env, &node, &screen_path(), &track) + KINECT_OFF;
        let p = write_config(env, &dir, &text)?;
        config = Some(p.clone());
        pass(format!("{} accepted by check-config", p.display()))
    });
    let Some(config) = config.filter(|_| ok) else {
        return sc.finish();
    };
    // The comparison frame: the same binary, offline, from the same camera
    // frame and the same still track.
    let expected_png = dir.join("expected.png");
    let mut expected = None;
    match &env.render_missing {
        Some(r) => sc.skip("offline-render", r),
        None => {
            sc.check("offline-render", || {
                let out = Command::new(&env.fitmirror)
                    .arg("render")
                    .arg("--config")
                    .arg(&config)
                    .arg("--camera-frame")
                    .arg(&camera_png)
                    .arg("--out")
                    .arg(&expected_png)
                    .output()
                    .map_err(CheckError::io("spawn render", &env.fitmirror))?;
                if !out.status.success() {
                    return fail(format!(
                        "fitmirror render failed ({}): {}",
                        out.status,
                        String::from_utf8_lossy(&out.stderr).trim()
                    ));
                }
                let e = load_png(&expected_png)?;
                if (e.width, e.height) != (WIDTH, HEIGHT) {
                    return fail(format!(
                        "render is {}x{}, not {WIDTH}x{HEIGHT}",
                        e.width, e.height
                    ));
                }
                expected = Some(e);
                pass(format!("{}", expected_png.display()))
            });
        }
    }
    let Some(mut d) = start_daemon(&mut sc, env, &dir, &config) else {
        return sc.finish();
    };
    let mut shown = None;
    sc.check("screen-steady", || {
        let t = Instant::now();
        let f = steady_screen(&screen)?;
        save_png(&dir.join("screen.png"), &f)?;
        shown = Some(f);
        pass(format!(
            "{} after {} ms; daemon status: {}",
            dir.join("screen.png").display(),
            t.elapsed().as_millis(),
            d.status().unwrap_or_default()
        ))
    });
    if let (Some(shown), Some(camera)) = (&shown, env.camera_frame.as_ref()) {
        match &expected {
            None => sc.skip("screen-matches-render", "no offline render to compare with"),
            Some(exp) => {
                sc.check("screen-matches-render", || {
                    let tol = Tolerance::default();
                    let c = compare::compare(shown, exp, camera, &tol);
                    c.verdict(&tol).map_err(|e| {
                        CheckError::Failed(format!(
                            "{e}; framebuffer now: {}; samples at y=12 and y=240, x=40+80k: screen {:?}, render {:?}, camera {:?}",
                            screen.page_report(),
                            samples(shown),
                            samples(exp),
                            samples(camera)
                        ))
                    })?;
                    pass(format!(
                        "garment {:.2}% of the screen, {} outside pixels exact, inside mean |diff| {:.2}",
                        100.0 * c.coverage,
                        c.outside_pixels,
                        c.inside_mean_abs
                    ))
                });
            }
        }
    }
    stop_daemon(&mut sc, d);
    sc.finish()
}

/// Pixels at the centres of vivid's eight colour bars, on a row near the
/// top and on the middle row, for failure messages.
pub(crate) fn samples(f: &RgbFrame) -> Vec<[u8; 3]> {
    let mut v = Vec::new();
    for y in [12, f.height / 2] {
        for k in 0..8 {
            let x = (40 + 80 * k).min(f.width.saturating_sub(1));
            v.push(f.px((y * f.width + x) as usize));
        }
    }
    v
}

pub(crate) fn screen_path() -> PathBuf {
    fb::find_by_name(VFB_NAME).unwrap_or_else(|| PathBuf::from("/dev/fb0"))
}

/// The chip label, line offsets and keyboard name scenario 2 uses.
pub(crate) const BUTTONS_LABEL: &str = "fitmirror-buttons";
pub(crate) const LINE_NEXT: u32 = 0;
pub(crate) const LINE_PREVIOUS: u32 = 1;
pub(crate) const LINE_PROBE: u32 = 2;
pub(crate) const KEYBOARD_NAME: &str = "fitmirror-vmtest-keys";

/// Waits for exactly one `garment=` line after `mark` naming `want`, and
/// nothing further for `QUIET_AFTER_SWITCH`.
pub(crate) fn expect_one_switch(
    d: &mut Daemon,
    mark: usize,
    want: &str,
    t0: Instant,
) -> Result<String, CheckError> {
    let l = d.wait_line(mark, "garment=", SWITCH_LIMIT)?;
    let ms = l.at.duration_since(t0).as_millis();
    std::thread::sleep(QUIET_AFTER_SWITCH);
    let switches: Vec<String> = d
        .lines_since(mark)
        .into_iter()
        .filter(|l| l.text.contains("garment="))
        .map(|l| l.text)
        .collect();
    if switches.len() != 1 {
        return fail(format!(
            "{} garment switches logged, not 1: {switches:?}",
            switches.len()
        ));
    }
    if !switches[0].contains(&format!("garment={want}")) {
        return fail(format!(
            "switched to the wrong garment (wanted {want}): {}",
            switches[0]
        ));
    }
    Ok(format!("garment={want} logged {ms} ms after the input"))
}

/// Scenario 2: buttons (gpio-sim, uinput keyboard, debounce).
pub fn buttons(env: &mut Env) -> Verdict {
    let mut sc = Scenario::begin(2, "buttons");
    let mut chip = None;
    sc.check("gpio-sim-chip", || {
        let c = SimChip::create(
            "vmt-buttons",
            BUTTONS_LABEL,
            8,
            &[
                (LINE_NEXT, "btn-next"),
                (LINE_PREVIOUS, "btn-previous"),
                (LINE_PROBE, "probe"),
            ],
        )?;
        let detail = format!(
            "{} ({}) label {}",
            c.dev_path().display(),
            c.dev_name,
            c.label
        );
        chip = Some(c);
        pass(detail)
    });
    if let Some(c) = &chip {
        sc.check("gpio-edge-events", || {
            let mut line = EdgeLine::request(c, LINE_PROBE)?;
            c.pull(LINE_PROBE, true)?;
            let a = line.next_edge(Duration::from_secs(2))?;
            c.pull(LINE_PROBE, false)?;
            let b = line.next_edge(Duration::from_secs(2))?;
            if (a, b) != (sys::GPIO_EVENT_RISING, sys::GPIO_EVENT_FALLING) {
                return fail(format!(
                    "edge ids {a}, {b}: wanted rising (1) then falling (2)"
                ));
            }
            pass("pull-up -> rising, pull-down -> falling (GPIO v2 uAPI)")
        });
    }
    let mut kbd = None;
    sc.check("uinput-evdev", || {
        let mut k = VirtualKeyboard::create(KEYBOARD_NAME, &[keys::KEY_RIGHT, keys::KEY_LEFT])?;
        let mut node =
            std::fs::File::open(&k.event_node).map_err(CheckError::io("open", &k.event_node))?;
        k.tap(keys::KEY_RIGHT)?;
        let got = keys::read_keys(&mut node, 2, Duration::from_secs(2))?;
        if got != [(keys::KEY_RIGHT, 1), (keys::KEY_RIGHT, 0)] {
            return fail(format!("evdev delivered {got:?}"));
        }
        let detail = format!(
            "{} ({}) delivered KEY_RIGHT down/up",
            k.event_node.display(),
            k.name
        );
        kbd = Some(k);
        pass(detail)
    });
    let (Some(chip), Some(mut kbd)) = (chip, kbd) else {
        sc.fail_now(
            "devices",
            "device checks failed: daemon part not run".into(),
        );
        return sc.finish();
    };
    if let Err(reason) = daemon_prerequisites(env, 2) {
        sc.skip("daemon", &reason);
        return sc.finish();
    }
    let names = env.garment_names();
    let (Ok(dir), Some(node)) = (scenario_dir(env, 2), camera::find_vivid()) else {
        sc.fail_now("scratch", "no scenario folder or no vivid node".into());
        return sc.finish();
    };
    let screen = screen_path();
    let track = dir.join("still.csv");
    let mut config = None;
    sc.check("config", || {
        track::write_still_track(&track, 20)?;
        // Active-low buttons rest high.
        chip.pull(LINE_NEXT, true)?;
        chip.pull(LINE_PREVIOUS, true)?;
        // The schema of config/fitmirror.toml: buttons by chip label, the
        // keyboard by its device name.
        let text = format!(
            "{}{KINECT_OFF}\n[[selector.gpio.buttons]]\nchip = \"{BUTTONS_LABEL}\"\nline = {LINE_NEXT}\naction = \"next\"\nactive_low = true\ndebounce_ms = {BUTTON_DEBOUNCE_MS}\n\n\
             [[selector.gpio.buttons]]\nchip = \"{BUTTONS_LABEL}\"\nline = {LINE_PREVIOUS}\naction = \"previous\"\nactive_low = true\ndebounce_ms = {BUTTON_DEBOUNCE_MS}\n\n\
             [[selector.keys.devices]]\ndevice = \"{KEYBOARD_NAME}\"\n[selector.keys.devices.keys]\nKEY_RIGHT = \"next\"\n",
            base_config(env, &node, &screen, &track)
        );
        let p = write_config(env, &dir, &text)?;
        config = Some(p.clone());
        pass(format!("{} accepted by check-config", p.display()))
    });
    let Some(config) = config else {
        return sc.finish();
    };
    let Some(mut d) = start_daemon(&mut sc, env, &dir, &config) else {
        return sc.finish();
    };
    let Ok(fbdev) = Fb::open(&screen) else {
        sc.fail_now("screen", format!("cannot open {}", screen.display()));
        return sc.finish();
    };
    sc.check("gpio-next", || {
        let before = steady_screen(&fbdev)?;
        let mark = d.mark();
        let t0 = Instant::now();
        chip.press_active_low(LINE_NEXT, PRESS_HOLD)?;
        let msg = expect_one_switch(&mut d, mark, &names[1], t0)?;
        let after = steady_screen(&fbdev)?;
        let changed = after.differing_fraction(&before);
        if changed < VISIBLE_CHANGE {
            return fail(format!(
                "{msg}, but only {:.3}% of the screen changed",
                100.0 * changed
            ));
        }
        pass(format!(
            "{msg}; {:.2}% of the screen changed",
            100.0 * changed
        ))
    });
    sc.check("gpio-previous", || {
        let mark = d.mark();
        let t0 = Instant::now();
        chip.press_active_low(LINE_PREVIOUS, PRESS_HOLD)?;
        expect_one_switch(&mut d, mark, &names[0], t0).map(Outcome::Pass)
    });
    sc.check("evdev-key-next", || {
        let mark = d.mark();
        let t0 = Instant::now();
        kbd.tap(keys::KEY_RIGHT)?;
        expect_one_switch(&mut d, mark, &names[1], t0).map(Outcome::Pass)
    });
    sc.check("debounce-burst", || {
        let mark = d.mark();
        let t0 = Instant::now();
        for _ in 0..BURST_PRESSES - 1 {
            chip.press_active_low(LINE_NEXT, BURST_GAP)?;
            std::thread::sleep(BURST_GAP);
        }
        chip.press_active_low(LINE_NEXT, PRESS_HOLD)?;
        let burst_ms = t0.elapsed().as_millis();
        let want = &names[2 % names.len()];
        expect_one_switch(&mut d, mark, want, t0).map(|m| {
            Outcome::Pass(format!(
                "{BURST_PRESSES} closures (the last held {} ms) in {burst_ms} ms counted once: {m}",
                PRESS_HOLD.as_millis()
            ))
        })
    });
    stop_daemon(&mut sc, d);
    sc.finish()
}

/// The kiosk states in the daemon's log, in order: the state at READY
/// (`ready: state=X`) and every change (`state=X`), each line's first
/// `state=` word.
pub(crate) fn logged_states(lines: &[crate::daemon::LogLine]) -> Vec<String> {
    const STATES: [&str; 4] = ["attract", "fitting", "lost", "fault"];
    lines
        .iter()
        .filter_map(|l| {
            let rest = &l.text[l.text.find("state=")? + "state=".len()..];
            let word: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphabetic())
                .collect();
            STATES.contains(&word.as_str()).then_some(word)
        })
        .collect()
}

/// The LED values the daemon's documented behaviour writes for a sequence
/// of states: the state's colour (`fitmirror::hw::kinect_usb::KioskLight`),
/// written only when it differs from the one shown.
pub(crate) fn led_sequence(states: &[String]) -> Vec<u16> {
    use fitmirror::hw::kinect_usb::KioskLight;
    let mut out: Vec<u16> = Vec::new();
    for s in states {
        let light = match s.as_str() {
            "attract" => KioskLight::Attract,
            "fault" => KioskLight::Fault,
            _ => KioskLight::Fitting,
        };
        let v = light.led() as u16;
        if out.last() != Some(&v) {
            out.push(v);
        }
    }
    out
}

/// Paths of the systemd guest: the daemon's default config file and state folder.
pub(crate) const SYSTEMD_CONFIG: &str = "etc/fitmirror/fitmirror.toml";
pub(crate) const SYSTEMD_STATE: &str = "var/lib/fitmirror";
/// Frame rate of the daemon in the systemd guest (kiosk.fps, camera.fps).
pub(crate) const SYSTEMD_FPS: f32 = 2.0;

/// Writes the systemd guest's daemon config and still track under `root`
/// (a root file system being assembled on the host).
pub fn prepare_systemd_root(root: &Path) -> Result<(), CheckError> {
    let state = root.join(SYSTEMD_STATE);
    std::fs::create_dir_all(&state).map_err(CheckError::io("mkdir", &state))?;
    let env = Env {
        work: PathBuf::from("/tmp"),
        fitmirror: PathBuf::from("/usr/bin/fitmirror"),
        fake_kinect: PathBuf::from("/usr/bin/fake_kinect"),
        garments: Path::new("/").join(SYSTEMD_STATE).join("garments"),
        daemon_missing: None,
        render_missing: None,
        camera_frame: None,
    };
    // The loop and the camera at SYSTEMD_FPS: at full speed the daemon
    // takes the one emulated CPU from the rest of the boot and from
    // systemctl (minutes instead of seconds); the watchdog still gets a
    // WATCHDOG=1 every frame.
    // Skeletons over UDP: the unit has no network of its own, so they
    // reach it only through the socket fitmirror.socket passes in.
    let text = config_with_skeleton(
        &env,
        Path::new("/dev/video0"),
        Path::new("/dev/fb0"),
        &format!(
            "source = \"udp\"\nudp_listen = \"{}\"\n",
            fitmirror::hw::udp::DEFAULT_BIND
        ),
        SYSTEMD_FPS,
    );
    let cfg = root.join(SYSTEMD_CONFIG);
    if let Some(d) = cfg.parent() {
        std::fs::create_dir_all(d).map_err(CheckError::io("mkdir", d))?;
    }
    std::fs::write(&cfg, text).map_err(CheckError::io("write", &cfg))
}
