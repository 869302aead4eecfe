//! Kiosk devices and operations: file and PNG displays, systemd
//! notifications on a socket the test owns, the selector queue, gestures.

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::{Duration, Instant};

use fitmirror::hw::Display;
use fitmirror::hw::display_file::{FileDisplay, FileFrame, PngDisplay, PngOptions};
use fitmirror::imaging::pixfmt::FrameLayout;
use fitmirror::kiosk::notify::Notifier;

use crate::util::tempdir;

fn gradient(layout: &FrameLayout, buf: &mut [u8], t: u8) {
    // XRGB8888 or RGBA8888: write through the layout's offsets.
    for y in 0..layout.height as usize {
        for x in 0..layout.width as usize {
            let r = (x * 255 / layout.width as usize) as u32;
            let g = (y * 255 / layout.height as usize) as u32;
            let b = u32::from(t);
            let mut v =
                (r << layout.red.offset) | (g << layout.green.offset) | (b << layout.blue.offset);
            if layout.transp.length > 0 {
                v |= 255 << layout.transp.offset;
            }
            let at = y * layout.stride + x * 4;
            buf[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
}

#[test]
fn file_display_round_trip_with_padded_stride() {
    let tmp = tempdir();
    let path = tmp.path().join("screen.fmframe");
    let mut layout = FrameLayout::xrgb8888(64, 48);
    layout.stride = 64 * 4 + 32;
    let mut d = FileDisplay::create(&path, layout).unwrap();
    assert_eq!(d.layout(), layout);
    assert_eq!(d.back_buffer().len(), layout.frame_bytes());
    gradient(&layout, d.back_buffer(), 7);
    d.present().unwrap();
    gradient(&layout, d.back_buffer(), 200);
    d.present().unwrap();
    d.flush().unwrap();

    let f = FileFrame::read(&path).unwrap();
    assert_eq!(f.layout, layout);
    assert_eq!(f.presented, 2);
    assert_eq!(f.pixel_rgba(0, 0), Some([0, 0, 200, 255]));
    assert_eq!(f.pixel_rgba(63, 47), Some([251, 249, 200, 255]));
    assert_eq!(f.pixel_rgba(64, 0), None);
    let img = f.to_rgba();
    assert_eq!(img.pixel(32, 24), [127, 127, 200, 255]);
    // The technician's screenshot: the frame file as a PNG.
    let shot = tmp.path().join("screenshot.png");
    f.write_png(&shot).unwrap();
    let back = image::open(&shot).unwrap().to_rgb8();
    assert_eq!(back.dimensions(), (64, 48));
    assert_eq!(back.get_pixel(32, 24).0, [127, 127, 200]);
    if let Ok(keep) = std::env::var("FITMIRROR_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
    drop(d);

    // A truncated or foreign file is refused with the path in the message.
    std::fs::write(&path, b"FMFRAME\0garbage").unwrap();
    let e = FileFrame::read(&path).unwrap_err();
    assert!(e.to_string().contains("screen.fmframe"), "{e}");
}

#[test]
fn png_display_writes_every_nth_frame() {
    let tmp = tempdir();
    let dir = tmp.path().join("frames");
    let opts = PngOptions {
        every: 3,
        prefix: "out".into(),
    };
    let mut d = PngDisplay::new(&dir, 80, 60, &opts).unwrap();
    let layout = d.layout();
    assert_eq!(layout, FrameLayout::rgba8888(80, 60));
    for i in 0..8u8 {
        gradient(&layout, d.back_buffer(), i * 30);
        d.present().unwrap();
    }
    assert_eq!((d.presented(), d.written()), (8, 3));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        ["out-000000.png", "out-000003.png", "out-000006.png"]
    );
    let img = image::open(dir.join("out-000006.png")).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (80, 60));
    assert_eq!(img.get_pixel(0, 0).0, [0, 0, 180]);
    assert_eq!(img.get_pixel(40, 30).0, [127, 127, 180]);
    if let Ok(keep) = std::env::var("FITMIRROR_KEEP_PNG") {
        std::fs::copy(dir.join("out-000006.png"), keep).unwrap();
    }
}

fn recv_text(sock: &UnixDatagram) -> String {
    let mut buf = [0u8; 1024];
    let n = sock.recv(&mut buf).expect("a notification");
    String::from_utf8(buf[..n].to_vec()).unwrap()
}

#[test]
fn notify_messages_reach_a_path_socket() {
    let tmp = tempdir();
    let path = tmp.path().join("notify.sock");
    let server = UnixDatagram::bind(&path).unwrap();
    server
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let mut n =
        Notifier::connect(path.to_str().unwrap(), Some(Duration::from_millis(500))).unwrap();
    assert!(n.is_enabled());
    n.ready().unwrap();
    assert_eq!(recv_text(&server), "READY=1");
    n.status_fmt(format_args!(
        "fitting, {:.1} fps,\ngarment {}",
        29.97, "Blue dress"
    ))
    .unwrap();
    assert_eq!(
        recv_text(&server),
        "STATUS=fitting, 30.0 fps, garment Blue dress"
    );
    n.reloading().unwrap();
    let m = recv_text(&server);
    let usec: u64 = m
        .strip_prefix("RELOADING=1\nMONOTONIC_USEC=")
        .unwrap_or_else(|| panic!("{m:?}"))
        .parse()
        .unwrap();
    assert!(usec > 0);
    n.extend_timeout(Duration::from_secs(30)).unwrap();
    assert_eq!(recv_text(&server), "EXTEND_TIMEOUT_USEC=30000000");
    n.stopping().unwrap();
    assert_eq!(recv_text(&server), "STOPPING=1");

    // Watchdog: due at once, then not again before the interval.
    let t0 = Instant::now();
    assert!(n.watchdog_tick(t0).unwrap());
    assert_eq!(recv_text(&server), "WATCHDOG=1");
    assert!(!n.watchdog_tick(t0 + Duration::from_millis(100)).unwrap());
    assert!(n.watchdog_tick(t0 + Duration::from_millis(600)).unwrap());
    assert_eq!(recv_text(&server), "WATCHDOG=1");
    server.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 64];
    assert!(server.recv(&mut buf).is_err(), "no extra datagram");
}

#[test]
fn notify_messages_reach_an_abstract_socket() {
    let name = format!("fitmirror-test-notify-{}", std::process::id());
    let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
    let server = UnixDatagram::bind_addr(&addr).unwrap();
    server
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let mut n = Notifier::connect(&format!("@{name}"), None).unwrap();
    n.ready().unwrap();
    assert_eq!(recv_text(&server), "READY=1");
    // No watchdog configured: the tick never sends.
    assert!(!n.watchdog_tick(Instant::now()).unwrap());
}

#[test]
fn notify_send_failure_is_an_error_not_a_panic() {
    let tmp = tempdir();
    let path = tmp.path().join("gone.sock");
    let mut n = Notifier::connect(path.to_str().unwrap(), None).unwrap();
    let e = n.ready().unwrap_err();
    assert!(e.to_string().contains("READY=1"), "{e}");
}

fn shipped(rel: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn udev_rules_give_group_access_never_world() {
    let rules = shipped("systemd/99-fitmirror.rules");
    assert!(!rules.contains("0666"));
    // Only the motor device the daemon opens through libusb; the camera
    // (V4L2 driver) and the microphone array keep root-only nodes.
    let rule_for = |pid: &str| {
        rules
            .lines()
            .filter(|l| !l.trim_start().starts_with('#'))
            .find(|l| l.contains(&format!("ATTR{{idProduct}}==\"{pid}\"")))
    };
    let line = rule_for("02b0").expect("no rule for 045e:02b0");
    assert!(line.contains("ATTR{idVendor}==\"045e\""), "{line}");
    assert!(
        line.contains("GROUP=\"plugdev\"") && line.contains("MODE=\"0660\""),
        "{line}"
    );
    for pid in ["02ad", "02ae"] {
        assert!(
            rule_for(pid).is_none(),
            "045e:{pid} is never opened by the daemon"
        );
    }
    for subsystem in ["video4linux", "graphics", "gpio"] {
        assert!(
            rules
                .lines()
                .any(|l| l.contains(&format!("SUBSYSTEM==\"{subsystem}\""))
                    && l.contains("TAG+=\"systemd\"")),
            "{subsystem} not tagged for systemd"
        );
    }
}

#[test]
fn service_unit_is_notify_and_hardened_within_exposure_2() {
    let unit = shipped("systemd/fitmirror.service");
    for key in [
        "Type=notify",
        "RestartPreventExitStatus=1",
        "Restart=on-failure",
        "ExecReload=/bin/kill -HUP $MAINPID",
        "DevicePolicy=closed",
        "CapabilityBoundingSet=\n",
        "SystemCallFilter=@system-service",
        "MemoryMax=",
        "TasksMax=",
    ] {
        assert!(unit.contains(key), "missing {key:?}");
    }
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("systemd/fitmirror.service");
    let out = match std::process::Command::new("systemd-analyze")
        .args(["security", "--offline=yes"])
        .arg(&path)
        .output()
    {
        Ok(o) => o,
        Err(e) => {
            eprintln!("skipping the exposure check: systemd-analyze: {e}");
            return;
        }
    };
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    let Some(level) = text
        .lines()
        .find_map(|l| {
            l.split("Overall exposure level for fitmirror.service:")
                .nth(1)
        })
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse::<f32>().ok())
    else {
        eprintln!("skipping the exposure check: no exposure line in {text:?}");
        return;
    };
    assert!(level <= 2.0, "exposure {level}");
}
