//! Scenarios 3 and 4: the Kinect's motor (tilt, LED, unplugged and
//! plugged back) and the colour camera lost and back.

use crate::Env;
use crate::camera;
use crate::daemon::Daemon;
use crate::fb::Fb;
use crate::kinect::{self, FakeKinect};
use crate::report::{CheckError, Outcome, Scenario, Verdict, fail};
use crate::scenarios::*;
use crate::track;
use crate::util;
use std::time::{Duration, Instant};

/// Scenario 3: the Kinect motor.
pub fn kinect_motor(env: &mut Env) -> Verdict {
    let mut sc = Scenario::begin(3, "kinect-motor");
    let Ok(dir) = scenario_dir(env, 3) else {
        sc.fail_now("scratch", "cannot create the scenario folder".into());
        return sc.finish();
    };
    let udc_ok = sc.check("gadgetfs-udc", || {
        let udcs: Vec<String> = std::fs::read_dir("/sys/class/udc")
            .map_err(CheckError::io("read_dir", "/sys/class/udc"))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        let ep0 = std::fs::read_dir("/dev/gadget")
            .map_err(CheckError::io(
                "read_dir",
                "/dev/gadget (gadgetfs mounted?)",
            ))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect::<Vec<_>>();
        if udcs.is_empty() || ep0.is_empty() {
            return fail(format!("UDCs {udcs:?}, gadgetfs files {ep0:?}"));
        }
        pass(format!("UDC {udcs:?}, gadgetfs {ep0:?}"))
    });
    let smoke_log = dir.join("fake-smoke.log");
    let mut fake = None;
    if udc_ok {
        sc.check("fake-kinect-enumerates", || {
            let t = Instant::now();
            let f = FakeKinect::plug(&env.fake_kinect, &smoke_log)?;
            fake = Some(f);
            pass(format!(
                "045e:02b0 on the bus after {} ms",
                t.elapsed().as_millis()
            ))
        });
    }
    if let Some(f) = &mut fake {
        sc.check("motor-control-transfers", || {
            let before = kinect::read_log(&smoke_log)?.len();
            let st = kinect::drive_directly(4, -30)?;
            let tilt = st[8] as i8;
            let accel_y = i16::from_be_bytes([st[4], st[5]]);
            if tilt != -30 || accel_y != 819 {
                return fail(format!(
                    "state {st:02x?}: tilt {tilt} (want -30), accel y {accel_y} (want 819)"
                ));
            }
            let seen: Vec<kinect::Request> = kinect::read_log(&smoke_log)?.split_off(before);
            let cmds: Vec<String> = seen
                .iter()
                .filter(|r| r.is_command())
                .map(|r| format!("{}:{}", r.event, r.get("value").unwrap_or("?")))
                .collect();
            if cmds != ["set_led:4", "set_tilt:65506"] {
                return fail(format!(
                    "fake recorded {cmds:?}, wanted [set_led:4, set_tilt:65506]"
                ));
            }
            if !seen.iter().any(|r| r.event == "get_state") {
                return fail("fake did not record the state read");
            }
            pass(format!(
                "LED 4, tilt -15 deg, state {st:02x?}, fake log agrees"
            ))
        });
        sc.check("unplug-replug", || {
            f.unplug()?;
            let t = Instant::now();
            let again = FakeKinect::plug(&env.fake_kinect, &smoke_log)?;
            let ms = t.elapsed().as_millis();
            drop(again);
            pass(format!("gone after SIGTERM, back {ms} ms after restart"))
        });
    }
    drop(fake);
    if let Err(reason) = daemon_prerequisites(env, 1) {
        sc.skip("daemon", &reason);
        return sc.finish();
    }
    if !udc_ok {
        sc.fail_now(
            "devices",
            "no gadget controller: daemon part not run".into(),
        );
        return sc.finish();
    }
    // Make sure no fake from the smoke part lingers on the bus.
    if let Err(e) = util::wait_until("the bus to be empty", Duration::from_secs(5), || {
        kinect::sysfs_device().is_none().then_some(())
    }) {
        sc.fail_now("bus-empty", crate::report::error_chain(&e));
        return sc.finish();
    }
    let Some(node) = camera::find_vivid() else {
        sc.fail_now("camera", "no vivid node".into());
        return sc.finish();
    };
    let track = dir.join("still.csv");
    let daemon_log = dir.join("fake-daemon.log");
    let replug_log = dir.join("fake-replug.log");
    let mut fake = None;
    let mut config = None;
    sc.check("config", || {
        track::write_still_track(&track, 20)?;
        let text = format!(
            "{}\n[kinect]\nenabled = true\ntilt_deg = {KINECT_TILT_DEG}\nled = true\n",
            base_config(env, &node, &screen_path(), &track)
        );
        let p = write_config(env, &dir, &text)?;
        fake = Some(FakeKinect::plug(&env.fake_kinect, &daemon_log)?);
        config = Some(p.clone());
        pass(format!(
            "{} accepted by check-config; fake motor plugged",
            p.display()
        ))
    });
    let (Some(config), Some(mut fake)) = (config, fake) else {
        return sc.finish();
    };
    let mut out = None;
    sc.check("daemon-ready", || {
        let mut d = Daemon::start(&env.fitmirror, &config, &dir.join("daemon.log"))?;
        let r = d.wait_ready(READY_TIMEOUT);
        out = Some(d);
        r.map(|t| Outcome::Pass(format!("READY=1 after {} ms", t.as_millis())))
    });
    let Some(mut d) = out else {
        return sc.finish();
    };
    sc.check("start-tilt-and-led", || {
        // The documented behaviour: one tilt when the motor appears; the LED
        // set at start to the colour of the kiosk's state and written again
        // only when the state's colour changes (attract: blinking green 4,
        // fitting/lost: green 1, fault: red 2; libfreenect's
        // freenect_led_options). The still shopper takes the kiosk from
        // attract to fitting, so the fake must see exactly the LED values
        // of the states the daemon logged, in order.
        let t = Instant::now();
        d.wait_line(0, "state=fitting", STATE_TIMEOUT)?;
        util::wait_until("set_tilt and set_led at the fake", KINECT_START_LIMIT, || {
            let log = kinect::read_log(&daemon_log).ok()?;
            (log.iter().any(|r| r.event == "set_tilt") && log.iter().any(|r| r.event == "set_led")).then_some(())
        })?;
        let ms = t.elapsed().as_millis();
        std::thread::sleep(Duration::from_secs(1));
        let states = logged_states(&d.lines_since(0));
        let want_leds = led_sequence(&states);
        let log = kinect::read_log(&daemon_log)?;
        let cmds: Vec<&kinect::Request> = log.iter().filter(|r| r.is_command()).collect();
        let tilts: Vec<&str> = cmds.iter().filter(|r| r.event == "set_tilt").filter_map(|r| r.get("half_deg")).collect();
        let leds: Vec<u16> = cmds
            .iter()
            .filter(|r| r.event == "set_led")
            .filter_map(|r| r.get("value")?.parse().ok())
            .collect();
        let want_tilt = (2 * KINECT_TILT_DEG).to_string();
        let others = cmds.iter().filter(|r| !matches!(r.event.as_str(), "set_tilt" | "set_led")).count();
        if tilts != [want_tilt.as_str()] || leds != want_leds || others != 0 {
            let all: Vec<String> = cmds.iter().map(|r| format!("{} {:?}", r.event, r.fields)).collect();
            return fail(format!(
                "wanted one set_tilt half_deg={want_tilt} and set_led {want_leds:?} (states {states:?}), fake saw {all:?}"
            ));
        }
        pass(format!(
            "tilt {} half-degrees once; LED {leds:?} for states {states:?}; first commands within {ms} ms",
            tilts[0]
        ))
    });
    sc.check("unplug-logged-once", || {
        let mark = d.mark();
        fake.unplug()?;
        std::thread::sleep(UNPLUG_WINDOW);
        let lines: Vec<String> = d
            .lines_since(mark)
            .into_iter()
            .filter(|l| l.text.to_ascii_lowercase().contains("kinect"))
            .map(|l| l.text)
            .collect();
        if let Some(status) = d.exited()? {
            return fail(format!("daemon exited with {status} after the unplug"));
        }
        if lines.len() != 1 {
            return fail(format!(
                "{} log lines mention the Kinect in {UNPLUG_WINDOW:?} after the unplug: {lines:?}",
                lines.len()
            ));
        }
        pass(format!("one line: {}", lines[0]))
    });
    sc.check("replug-restores-led", || {
        let t = Instant::now();
        let _replugged = FakeKinect::plug(&env.fake_kinect, &replug_log)?;
        let v = util::wait_until("set_led after the replug", REPLUG_LIMIT, || {
            let log = kinect::read_log(&replug_log).ok()?;
            log.iter()
                .find(|r| r.event == "set_led")
                .and_then(|r| r.get("value")?.parse::<u16>().ok())
        })?;
        let ms = t.elapsed().as_millis();
        let states = logged_states(&d.lines_since(0));
        let now_led = led_sequence(&states).last().copied();
        if now_led != Some(v) {
            return fail(format!(
                "LED {v} after the replug, but the state is {:?} (LED {now_led:?})",
                states.last()
            ));
        }
        let log = kinect::read_log(&replug_log)?;
        let tilts: Vec<&str> = log
            .iter()
            .filter(|r| r.event == "set_tilt")
            .filter_map(|r| r.get("half_deg"))
            .collect();
        if tilts != [(2 * KINECT_TILT_DEG).to_string().as_str()] {
            return fail(format!(
                "after the replug the fake saw tilts {tilts:?}, wanted one of {} half-degrees",
                2 * KINECT_TILT_DEG
            ));
        }
        pass(format!(
            "tilt and LED {v} ({}) set again {ms} ms after the replug",
            states.last().map(String::as_str).unwrap_or("?")
        ))
    });
    stop_daemon(&mut sc, d);
    sc.finish()
}

/// Scenario 4: camera loss and recovery.
pub fn camera_loss(env: &mut Env) -> Verdict {
    let mut sc = Scenario::begin(4, "camera-loss");
    let mut node = None;
    sc.check("vivid-unbind-while-streaming", || {
        let n = camera::wait_vivid(Duration::from_secs(3))?;
        let dev = v4l::Device::with_path(&n).map_err(|source| CheckError::V4l2 {
            call: "open",
            path: n.clone(),
            source,
        })?;
        use v4l::io::traits::CaptureStream as _;
        let mut stream =
            v4l::prelude::MmapStream::with_buffers(&dev, v4l::buffer::Type::VideoCapture, 2)
                .map_err(|source| CheckError::V4l2 {
                    call: "REQBUFS",
                    path: n.clone(),
                    source,
                })?;
        stream.set_timeout(Duration::from_secs(3));
        stream.next().map_err(|source| CheckError::V4l2 {
            call: "DQBUF",
            path: n.clone(),
            source,
        })?;
        let t = Instant::now();
        camera::unbind()?;
        let mut err = None;
        for _ in 0..10 {
            if let Err(e) = stream.next() {
                err = Some(e);
                break;
            }
        }
        let ms = t.elapsed().as_millis();
        let Some(e) = err else {
            return fail("frames kept coming after the unbind");
        };
        drop(stream);
        drop(dev);
        util::wait_until("the node to vanish", Duration::from_secs(3), || {
            (!n.exists()).then_some(())
        })?;
        node = Some(n);
        pass(format!(
            "capture failed {ms} ms after the unbind ({e}), node removed"
        ))
    });
    sc.check("vivid-rebind", || {
        camera::bind()?;
        let n = camera::wait_vivid(Duration::from_secs(5))?;
        camera::osd_off(&n)?;
        let f = camera::capture_rgb(&n, WIDTH, HEIGHT, 2)?;
        if env.camera_frame.as_ref().is_some_and(|c| &f[1] != c) {
            return fail("the pattern after the rebind differs from the one before");
        }
        pass(format!("{} back, same pattern", n.display()))
    });
    let Some(node) = node.filter(|n| n.exists()) else {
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
    let (Ok(dir), Some(camera_frame)) = (scenario_dir(env, 4), env.camera_frame.clone()) else {
        sc.fail_now(
            "scratch",
            "no scenario folder or no reference camera frame".into(),
        );
        return sc.finish();
    };
    let screen = screen_path();
    let track = dir.join("still.csv");
    let mut config = None;
    sc.check("config", || {
        track::write_still_track(&track, 20)?;
        let text = base_config(env, &node, &screen, &track) + KINECT_OFF;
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
    let pid = d.pid();
    let mut mirror = None;
    sc.check("mirror-steady", || {
        let f = steady_screen(&fbdev)?;
        let off = f.differing_fraction(&camera_frame);
        mirror = Some(f);
        pass(format!(
            "{:.2}% of the screen differs from the camera frame (the garment)",
            100.0 * off
        ))
    });
    let Some(mirror) = mirror else {
        stop_daemon(&mut sc, d);
        return sc.finish();
    };
    let mut fault_mark = d.mark();
    sc.check("fault-screen-within-2s", || {
        fault_mark = d.mark();
        let t0 = Instant::now();
        camera::unbind()?;
        let mut logged = None;
        let mut shown = None;
        while t0.elapsed() <= FAULT_SCREEN_LIMIT + Duration::from_millis(500) {
            if logged.is_none() && d.lines_since(fault_mark).iter().any(|l| l.text.contains("state=fault")) {
                logged = Some(t0.elapsed());
            }
            if shown.is_none() && fbdev.read()?.differing_fraction(&mirror) >= FAULT_CHANGE {
                shown = Some(t0.elapsed());
            }
            if logged.is_some() && shown.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        match (logged, shown) {
            (Some(l), Some(s)) if l <= FAULT_SCREEN_LIMIT && s <= FAULT_SCREEN_LIMIT => pass(format!(
                "state=fault logged after {} ms, fault screen after {} ms",
                l.as_millis(),
                s.as_millis()
            )),
            _ => fail(format!("after the unbind: state=fault logged {logged:?}, screen changed {shown:?}, limit {FAULT_SCREEN_LIMIT:?}")),
        }
    });
    sc.check("resume-without-restart", || {
        let mark = d.mark();
        let t0 = Instant::now();
        camera::bind()?;
        let n = camera::wait_vivid(Duration::from_secs(5))?;
        // A new vivid instance starts with its on-screen text on again.
        camera::osd_off(&n)?;
        let l = util::wait_until(
            "state=fitting or state=attract after the rebind",
            RESUME_LIMIT,
            || {
                d.lines_since(mark)
                    .into_iter()
                    .find(|l| l.text.contains("state=fitting") || l.text.contains("state=attract"))
            },
        )?;
        let logged_ms = l.at.duration_since(t0).as_millis();
        let limit = mirror.differing_fraction(&camera_frame) + 0.01;
        util::wait_until(
            "the camera picture back on the screen",
            RESUME_LIMIT,
            || {
                let f = fbdev.read().ok()?;
                (f.differing_fraction(&camera_frame) <= limit).then_some(())
            },
        )?;
        if let Some(status) = d.exited()? {
            return fail(format!("daemon exited with {status}"));
        }
        if d.pid() != pid {
            return fail("daemon restarted");
        }
        pass(format!(
            "resumed (logged after {logged_ms} ms, picture back after {} ms), same pid {pid}",
            t0.elapsed().as_millis()
        ))
    });
    stop_daemon(&mut sc, d);
    sc.finish()
}
