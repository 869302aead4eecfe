//! Sensor layer: UDP skeleton feed over a real loopback socket, replay
//! sources, recording, the device doctor and the Kinect control encoding.

use std::net::UdpSocket;
use std::time::Duration;

use fitmirror::hw::udp::{self, MAX_BINARY_LEN, RejectReason, UdpOptions, UdpSkeletonSource};
use fitmirror::hw::{Body, SkeletonFrame, SkeletonSource};
use fitmirror::skeleton::{JOINT_COUNT, Skeleton};

fn body_frame(id: u32, x: f32) -> SkeletonFrame {
    let mut joints = [[0.0f32; 3]; JOINT_COUNT];
    for (j, p) in joints.iter_mut().enumerate() {
        *p = [x + j as f32 * 0.01, 1.0 - j as f32 * 0.05, 2.5];
    }
    let mut f = SkeletonFrame::default();
    f.push(Body {
        id,
        skeleton: Skeleton::tracked(0.0, joints),
    });
    f
}

fn binary(f: &SkeletonFrame, seq: u64) -> Vec<u8> {
    let mut buf = [0u8; MAX_BINARY_LEN];
    let n = udp::encode_binary(f, seq, seq.wrapping_mul(33_333), &mut buf).unwrap();
    buf[..n].to_vec()
}

fn loopback_listener() -> UdpSkeletonSource {
    UdpSkeletonSource::bind(UdpOptions {
        bind: "127.0.0.1:0".parse().unwrap(),
        ..UdpOptions::default()
    })
    .unwrap()
}

/// Polls until `want` frames arrived or a poll times out; returns their sequences.
fn drain(src: &mut UdpSkeletonSource, want: usize) -> Vec<(u64, f32)> {
    let mut got = Vec::new();
    let mut f = SkeletonFrame::default();
    while got.len() < want && src.poll(&mut f, Duration::from_millis(500)).unwrap() {
        got.push((f.seq, f.bodies()[0].skeleton.joints[0][0]));
    }
    got
}

#[test]
fn udp_feed_survives_garbage_and_keeps_valid_data_flowing() {
    let mut src = loopback_listener();
    assert!(src.local_addr().ip().is_loopback());
    let to = src.local_addr();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let send = |d: &[u8]| {
        tx.send_to(d, to).unwrap();
    };

    let good1 = binary(&body_frame(1, 0.1), 1);
    send(&good1);
    send(b"\x00\x01garbage that is long enough to pass the header length");
    send(&good1[..good1.len() - 5]); // truncated
    let mut oversized = good1.clone();
    oversized.resize(MAX_BINARY_LEN + 100, 0);
    send(&oversized);
    let mut nan = binary(&body_frame(1, 0.1), 2);
    nan[udp::HEADER_LEN + 4..udp::HEADER_LEN + 8].copy_from_slice(&f32::NAN.to_le_bytes());
    send(&nan);
    let mut wrong_version = binary(&body_frame(1, 0.1), 2);
    wrong_version[4] = 9;
    send(&wrong_version);
    send(&binary(&body_frame(1, 0.2), 2));
    send(&good1); // replayed: sequence 1 again
    send(&binary(&body_frame(1, 0.3), 3));
    let mut line = String::new();
    udp::encode_json(&body_frame(1, 0.4), 4, 0, &mut line);
    send(line.as_bytes());
    send(b"{\"v\":1,\"seq\":"); // truncated JSON
    line.clear();
    udp::encode_json(&body_frame(1, 0.5), 5, 0, &mut line);
    udp::encode_json(&body_frame(1, 0.6), 6, 0, &mut line);
    send(line.as_bytes()); // two JSON lines in one datagram
    send(&[]);

    let got = drain(&mut src, 6);
    let seqs: Vec<u64> = got.iter().map(|g| g.0).collect();
    assert_eq!(seqs, [1, 2, 3, 4, 5, 6]);
    let xs: Vec<f32> = got.iter().map(|g| g.1).collect();
    assert_eq!(xs, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
    // Nothing else is waiting: the empty datagram is dropped, then a timeout.
    let mut f = SkeletonFrame::default();
    assert!(!src.poll(&mut f, Duration::from_millis(50)).unwrap());

    let st = src.stats();
    assert_eq!(st.accepted, 6);
    assert_eq!(st.datagrams, 13);
    assert_eq!(st.rejected(RejectReason::BadMagic), 1);
    assert_eq!(st.rejected(RejectReason::BadLength), 1);
    assert_eq!(st.rejected(RejectReason::Oversized), 1);
    assert_eq!(st.rejected(RejectReason::NonFinite), 1);
    assert_eq!(st.rejected(RejectReason::BadVersion), 1);
    assert_eq!(st.rejected(RejectReason::StaleSequence), 1);
    assert_eq!(st.rejected(RejectReason::BadJson), 1);
    assert_eq!(st.rejected(RejectReason::TooShort), 1);
    assert_eq!(st.total_rejected(), 8);
}

#[test]
fn udp_sequences_are_tracked_per_sender() {
    let mut src = loopback_listener();
    let to = src.local_addr();
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    a.send_to(&binary(&body_frame(1, 0.1), 10), to).unwrap();
    b.send_to(&binary(&body_frame(2, 0.2), 1), to).unwrap();
    a.send_to(&binary(&body_frame(1, 0.3), 10), to).unwrap(); // duplicate
    a.send_to(&binary(&body_frame(1, 0.4), 11), to).unwrap();
    let got = drain(&mut src, 3);
    assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), [10, 1, 11]);
    assert_eq!(src.stats().rejected(RejectReason::StaleSequence), 1);
}

/// Regression (issue 18, item 3): one datagram far ahead (seq + 2^40, or
/// u64::MAX) made every later valid datagram stale for 5 s. The sender is
/// re-synchronised after `RESYNC_AFTER_STALE` stale datagrams in a row.
#[test]
fn udp_sequence_recovers_from_a_datagram_far_ahead() {
    for far in [100 + (1u64 << 40), u64::MAX] {
        let mut src = loopback_listener();
        let to = src.local_addr();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        for seq in 1..=3 {
            tx.send_to(&binary(&body_frame(1, 0.1), seq), to).unwrap();
        }
        tx.send_to(&binary(&body_frame(1, 0.9), far), to).unwrap();
        for seq in 4..=20 {
            tx.send_to(&binary(&body_frame(1, 0.2), seq), to).unwrap();
        }
        let got = drain(&mut src, 30);
        let seqs: Vec<u64> = got.iter().map(|g| g.0).collect();
        let resync_at = 4 + udp::RESYNC_AFTER_STALE as u64 - 1;
        let mut want: Vec<u64> = vec![1, 2, 3, far];
        want.extend(resync_at..=20);
        assert_eq!(seqs, want, "far = {far}");
        let st = src.stats();
        assert_eq!(st.resynced, 1);
        assert_eq!(
            st.rejected(RejectReason::StaleSequence),
            udp::RESYNC_AFTER_STALE as u64 - 1
        );
        assert!(st.to_string().contains("stale_sequence 4"), "{st}");
    }
}

/// Regression (issue 18, item 3): more than 8 sender sockets pushed the
/// tracker out of the sequence table (its replays were then accepted as a
/// new sender's). The sender with the most accepted frames is kept.
#[test]
fn udp_sender_table_keeps_the_tracked_sender() {
    let mut src = loopback_listener();
    let to = src.local_addr();
    let tracker = UdpSocket::bind("127.0.0.1:0").unwrap();
    for seq in 41..=50 {
        tracker
            .send_to(&binary(&body_frame(1, 0.1), seq), to)
            .unwrap();
    }
    assert_eq!(drain(&mut src, 10).len(), 10);
    // Many other senders, each newer than the tracker's last datagram.
    let others: Vec<UdpSocket> = (0..3 * udp::MAX_SENDERS)
        .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    for o in &others {
        o.send_to(&binary(&body_frame(2, 0.5), 1), to).unwrap();
        let got = drain(&mut src, 1);
        assert_eq!(got.len(), 1);
    }
    // The tracker replays an old number: still known, so stale.
    tracker
        .send_to(&binary(&body_frame(1, 0.1), 49), to)
        .unwrap();
    tracker
        .send_to(&binary(&body_frame(1, 0.3), 51), to)
        .unwrap();
    let got = drain(&mut src, 2);
    assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), [51]);
    assert_eq!(src.stats().rejected(RejectReason::StaleSequence), 1);
}

/// Issue 18, item 3: only senders in the allow-list are heard.
#[test]
fn udp_allow_list_drops_other_senders() {
    let mut src = UdpSkeletonSource::bind(UdpOptions {
        bind: "127.0.0.1:0".parse().unwrap(),
        allow: vec!["10.0.0.0/8".parse().unwrap()],
        ..UdpOptions::default()
    })
    .unwrap();
    let to = src.local_addr();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.send_to(&binary(&body_frame(1, 0.1), 1), to).unwrap();
    tx.send_to(&binary(&body_frame(1, 0.1), 2), to).unwrap();
    let mut f = SkeletonFrame::default();
    assert!(!src.poll(&mut f, Duration::from_millis(300)).unwrap());
    let st = src.stats();
    assert_eq!(st.rejected(RejectReason::NotAllowed), 2);
    assert_eq!(st.accepted, 0);
    assert!(st.to_string().contains("not_allowed 2"), "{st}");
    // The default list is loopback: the same sender is heard.
    let mut src = loopback_listener();
    tx.send_to(&binary(&body_frame(1, 0.1), 1), src.local_addr())
        .unwrap();
    assert_eq!(drain(&mut src, 1).len(), 1);
}

/// Regression (issue 18, item 3): the docs and the example said port 7150,
/// the daemon listened on 7001. One port everywhere, read from the docs.
#[test]
fn the_documented_feed_port_is_the_one_used_everywhere() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let doc = std::fs::read_to_string(root.join("docs/skeleton-datagram.md")).unwrap();
    let at = doc
        .find("binds `127.0.0.1:")
        .expect("the docs name the address");
    let rest = &doc[at + "binds `127.0.0.1:".len()..];
    let port: u16 = rest[..rest.find('`').unwrap()].parse().unwrap();
    assert_eq!(port, udp::DEFAULT_PORT);
    assert_eq!(udp::DEFAULT_BIND.port(), port);
    let defaults = fitmirror::config::RawConfig::default();
    assert_eq!(defaults.skeleton.udp_listen, format!("127.0.0.1:{port}"));
    for f in ["config/fitmirror.toml", "config/kiosk-gpio.toml"] {
        let text = std::fs::read_to_string(root.join(f)).unwrap();
        let cfg: fitmirror::config::RawConfig = toml::from_str(&text).unwrap();
        assert_eq!(cfg.skeleton.udp_listen, format!("127.0.0.1:{port}"), "{f}");
    }
    let socket = std::fs::read_to_string(root.join("systemd/fitmirror.socket")).unwrap();
    assert!(
        socket.contains(&format!("\nListenDatagram=127.0.0.1:{port}\n")),
        "the socket unit listens on the documented port"
    );
    let example = std::fs::read_to_string(root.join("examples/send_skeletons.rs")).unwrap();
    assert!(
        example.contains("udp::DEFAULT_BIND"),
        "the example's default target"
    );
    assert!(
        example.contains(&format!("127.0.0.1:{port}")),
        "the example's usage line"
    );
}

#[test]
fn udp_poll_times_out_without_data() {
    let mut src = loopback_listener();
    let mut f = SkeletonFrame::default();
    assert!(!src.poll(&mut f, Duration::ZERO).unwrap());
    assert!(!src.poll(&mut f, Duration::from_millis(20)).unwrap());
    assert_eq!(src.stats().datagrams, 0);
}

mod kinect {
    use std::sync::{Arc, Mutex};
    use std::time::Duration;

    use fitmirror::hw::kinect_usb::{
        ControlRequest, ControlTransport, KinectDevice, KinectError, KinectMotor,
        KinectMotorOptions, KioskLight, MotorStatus,
    };

    #[derive(Default)]
    struct Bus {
        sent: Vec<ControlRequest>,
        unplugged: bool,
        opens: u32,
    }

    struct Fake(Arc<Mutex<Bus>>);

    impl ControlTransport for Fake {
        fn control_out(&mut self, req: ControlRequest, data: &[u8]) -> Result<usize, rusb::Error> {
            let mut b = self.0.lock().unwrap();
            if b.unplugged {
                return Err(rusb::Error::NoDevice);
            }
            assert!(data.is_empty());
            b.sent.push(req);
            Ok(0)
        }
        fn control_in(
            &mut self,
            req: ControlRequest,
            buf: &mut [u8],
        ) -> Result<usize, rusb::Error> {
            let mut b = self.0.lock().unwrap();
            if b.unplugged {
                return Err(rusb::Error::NoDevice);
            }
            b.sent.push(req);
            let reply = [0, 0, 0, 0, 0x03, 0x33, 0, 0, 30, 0];
            buf[..10].copy_from_slice(&reply);
            Ok(10)
        }
    }

    fn opener(
        bus: &Arc<Mutex<Bus>>,
    ) -> Box<dyn FnMut() -> Result<Box<dyn ControlTransport>, KinectError> + Send> {
        let bus = bus.clone();
        Box::new(move || {
            let mut b = bus.lock().unwrap();
            if b.unplugged {
                return Err(KinectError::NotFound);
            }
            b.opens += 1;
            Ok(Box::new(Fake(bus.clone())) as Box<dyn ControlTransport>)
        })
    }

    #[test]
    fn control_encoding_through_the_transport() {
        let bus = Arc::new(Mutex::new(Bus::default()));
        let mut dev = KinectDevice::new(Fake(bus.clone()));
        assert_eq!(dev.set_tilt_deg(12.3).unwrap(), 12.5);
        dev.set_led(fitmirror::hw::kinect_usb::Led::Red).unwrap();
        let s = dev.read_state().unwrap();
        assert_eq!(s.accel_g[1], 1.0);
        assert_eq!(s.tilt_deg, Some(15.0));
        assert_eq!(s.status, MotorStatus::Stopped);
        let sent = &bus.lock().unwrap().sent;
        let triples: Vec<(u8, u8, u16)> = sent
            .iter()
            .map(|r| (r.request_type, r.request, r.value))
            .collect();
        assert_eq!(
            triples,
            [(0x40, 0x31, 25), (0x40, 0x06, 2), (0xC0, 0x32, 0)]
        );
    }

    #[test]
    fn motor_follows_the_kiosk_and_survives_unplugging() {
        let bus = Arc::new(Mutex::new(Bus::default()));
        let opts = KinectMotorOptions {
            tilt_deg: Some(-4.0),
            ..KinectMotorOptions::default()
        };
        let mut m = KinectMotor::with_opener(opts, opener(&bus));
        assert!(m.is_present());
        m.set_light(KioskLight::Attract);
        m.set_light(KioskLight::Attract);
        m.set_light(KioskLight::Fitting);
        let values = |bus: &Arc<Mutex<Bus>>| -> Vec<(u8, u16)> {
            bus.lock()
                .unwrap()
                .sent
                .iter()
                .map(|r| (r.request, r.value))
                .collect()
        };
        // Tilt at open (-8 half degrees), blink green once, then green.
        assert_eq!(values(&bus), [(0x31, (-8i16) as u16), (0x06, 4), (0x06, 1)]);

        bus.lock().unwrap().unplugged = true;
        m.set_light(KioskLight::Fault);
        assert!(!m.is_present());
        assert!(m.state().is_none());
        bus.lock().unwrap().unplugged = false;
        // Not due yet: the first back-off step is 250 ms.
        m.set_light(KioskLight::Fault);
        assert!(!m.is_present());
        std::thread::sleep(Duration::from_millis(300));
        m.set_light(KioskLight::Fault);
        assert!(m.is_present());
        assert_eq!(bus.lock().unwrap().opens, 2);
        let v = values(&bus);
        assert_eq!(v[3..], [(0x31, (-8i16) as u16), (0x06, 2)]);
        assert!(m.state().is_some());
    }

    #[test]
    fn absent_kinect_is_not_an_error() {
        let bus = Arc::new(Mutex::new(Bus {
            unplugged: true,
            ..Bus::default()
        }));
        let mut m = KinectMotor::with_opener(KinectMotorOptions::default(), opener(&bus));
        assert!(!m.is_present());
        for _ in 0..100 {
            m.set_light(KioskLight::Attract);
        }
        assert!(m.state().is_none());
        assert_eq!(m.light(), Some(KioskLight::Attract));
        assert!(bus.lock().unwrap().sent.is_empty());
    }
}

/// Tests on real devices: run them as described in hardware-notes/kinect-v1.md.
mod hardware {
    #[cfg(feature = "v4l2")]
    use std::path::PathBuf;
    use std::time::Duration;

    #[cfg(feature = "v4l2")]
    fn env_path(var: &str, default: &str) -> PathBuf {
        std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from)
    }

    #[cfg(feature = "v4l2")]
    #[test]
    #[ignore = "needs a V4L2 colour camera at $FITMIRROR_TEST_VIDEO (default /dev/video0)"]
    fn colour_camera_delivers_frames() {
        use fitmirror::hw::ColourSource;
        use fitmirror::hw::capture::CaptureOptions;
        use fitmirror::hw::v4l2::V4l2Colour;
        let opts = CaptureOptions {
            device: env_path("FITMIRROR_TEST_VIDEO", "/dev/video0"),
            ..CaptureOptions::default()
        };
        let mut cam = V4l2Colour::open(&opts).expect("open camera");
        eprintln!("{}", cam.describe());
        let (w, h) = cam.size();
        let mut img = fitmirror::imaging::RgbaImage::new(w, h);
        let mut last: Option<(u64, f64)> = None;
        let mut got = 0;
        for _ in 0..60 {
            if let Some(m) = cam.next_frame(&mut img, Duration::from_secs(2)).unwrap() {
                if let Some((seq, t)) = last {
                    assert!(m.seq > seq && m.t_ms > t, "{m:?} after {seq} {t}");
                }
                last = Some((m.seq, m.t_ms));
                got += 1;
            }
        }
        assert!(got >= 30, "only {got} frames in 60 waits");
        assert!(img.data.chunks_exact(4).all(|p| p[3] == 255));
        let out = std::env::temp_dir().join("fitmirror-camera-test.png");
        img.to_straight_image().save(&out).unwrap();
        eprintln!("last frame: {} (look at it)", out.display());
    }

    #[cfg(feature = "v4l2")]
    #[test]
    #[ignore = "needs a Kinect v1 with gspca_kinect depth_mode=1 at $FITMIRROR_TEST_DEPTH"]
    fn kinect_depth_delivers_millimetres() {
        use fitmirror::hw::capture::DepthCaptureOptions;
        use fitmirror::hw::v4l2::V4l2Depth;
        let opts = DepthCaptureOptions {
            device: env_path("FITMIRROR_TEST_DEPTH", "/dev/video0"),
            ..DepthCaptureOptions::default()
        };
        let mut cam = V4l2Depth::open(&opts).expect("open depth camera");
        eprintln!("{}", cam.describe());
        let (w, h) = cam.size();
        let mut mm = vec![0u16; (w * h) as usize];
        let mut frames = 0;
        for _ in 0..30 {
            if cam
                .next_frame(&mut mm, Duration::from_secs(2))
                .unwrap()
                .is_some()
            {
                frames += 1;
            }
        }
        assert!(frames >= 10);
        let valid: Vec<u16> = mm.iter().copied().filter(|&d| d > 0).collect();
        assert!(valid.len() > mm.len() / 4, "mostly no reading");
        assert!(valid.iter().all(|&d| (300..=10_000).contains(&d)));
        let centre = mm[(h / 2 * w + w / 2) as usize];
        eprintln!("centre pixel: {centre} mm (compare with a tape measure)");
    }

    #[test]
    #[ignore = "needs a Kinect v1 model 1414 (045e:02b0) on USB, user allowed to open it"]
    fn kinect_motor_tilts_and_reads_state() {
        use fitmirror::hw::kinect_usb::{KinectDevice, Led, RusbTransport};
        let mut dev = KinectDevice::new(RusbTransport::open().expect("open 045e:02b0"));
        dev.set_led(Led::BlinkRedYellow).unwrap();
        assert_eq!(dev.set_tilt_deg(10.0).unwrap(), 10.0);
        std::thread::sleep(Duration::from_secs(3));
        let s = dev.read_state().unwrap();
        eprintln!("{s:?}");
        let g = s.accel_g.iter().map(|a| a * a).sum::<f64>().sqrt();
        assert!((0.8..1.2).contains(&g), "|a| = {g} g at rest");
        assert!(s.tilt_deg.is_some_and(|t| (t - 10.0).abs() <= 2.0));
        dev.set_tilt_deg(0.0).unwrap();
        dev.set_led(Led::Green).unwrap();
    }
}

mod doctor {
    use std::path::PathBuf;

    use fitmirror::hw::doctor::{self, Roots};

    fn write(p: PathBuf, text: &str) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    #[test]
    fn reports_a_fake_machine() {
        let t = crate::util::tempdir();
        let (sys, proc_, dev) = (
            t.path().join("sys"),
            t.path().join("proc"),
            t.path().join("dev"),
        );
        let fb = sys.join("class/graphics/fb0");
        write(fb.join("name"), "vfb\n");
        write(fb.join("modes"), "U:1920x1080p-0\nU:1280x720p-0\n");
        write(fb.join("bits_per_pixel"), "32\n");
        write(fb.join("virtual_size"), "1920,2160\n");
        write(fb.join("stride"), "7680\n");
        write(sys.join("class/graphics/fbcon/x"), "");
        write(dev.join("fb0"), "");
        write(dev.join("video0"), "");
        write(dev.join("video1"), "");
        std::fs::create_dir_all(sys.join("bus/gpio/devices/gpiochip0")).unwrap();
        write(dev.join("gpiochip0"), "");
        let legacy = sys.join("class/gpio/gpiochip512");
        write(legacy.join("label"), "gpio-sim.0-node0\n");
        write(legacy.join("ngpio"), "16\n");
        std::os::unix::fs::symlink(
            sys.join("bus/gpio/devices/gpiochip0"),
            legacy.join("device"),
        )
        .unwrap();
        write(
            proc_.join("bus/input/devices"),
            "I: Bus=0003\nN: Name=\"Kiosk Buttons\"\nP: Phys=usb-1/input0\nH: Handlers=kbd event4\n\n",
        );
        write(dev.join("input/event4"), "");
        let roots = Roots {
            sys,
            proc: proc_,
            dev: dev.clone(),
            probe_devices: false,
        };
        let missing = dev.join("video9");
        let r = doctor::report_with(&roots, &[dev.join("video0"), missing.clone()]);

        assert_eq!(r.video.nodes.len(), 2);
        assert!(r.video.nodes[0].access.present && r.video.nodes[0].access.read);
        assert_eq!(r.framebuffers.len(), 1);
        let f = &r.framebuffers[0];
        assert_eq!(f.driver.as_deref(), Some("vfb"));
        assert_eq!(f.modes, ["U:1920x1080p-0", "U:1280x720p-0"]);
        assert_eq!(
            (f.bits_per_pixel, f.virtual_size, f.stride),
            (Some(32), Some((1920, 2160)), Some(7680))
        );
        assert_eq!(r.gpio_chips.len(), 1);
        assert_eq!(r.gpio_chips[0].label.as_deref(), Some("gpio-sim.0-node0"));
        assert_eq!(r.gpio_chips[0].lines, Some(16));
        assert_eq!(r.input_devices[0].name, "Kiosk Buttons");
        assert!(r.input_devices[0].events[0].access.present);
        assert!(r.config_paths[0].access.present);
        assert!(!r.config_paths[1].access.present);

        let text = r.to_text();
        assert!(text.contains("fb0 (vfb)"), "{text}");
        assert!(
            text.contains("32 bpp, virtual 1920x2160, stride 7680 bytes"),
            "{text}"
        );
        assert!(
            text.contains(&format!("{}: MISSING", missing.display())),
            "{text}"
        );
        let json = serde_json::to_value(&r).unwrap();
        assert_eq!(json["framebuffers"][0]["stride"], 7680);
    }

    #[test]
    fn doctor_on_this_machine_is_sensible() {
        let out = std::process::Command::new(crate::util::fitmirror_bin())
            .args(["doctor", "--json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        for key in [
            "video",
            "framebuffers",
            "gpio_chips",
            "input_devices",
            "kinect",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert_eq!(v["video"]["v4l2_built"], cfg!(feature = "v4l2"));
        if !cfg!(feature = "v4l2") {
            assert!(
                v["video"]["note"]
                    .as_str()
                    .unwrap()
                    .contains("--features v4l2")
            );
        }
        let text = std::process::Command::new(crate::util::fitmirror_bin())
            .arg("doctor")
            .output()
            .unwrap();
        assert!(text.status.success());
        let text = String::from_utf8(text.stdout).unwrap();
        for heading in [
            "V4L2 cameras",
            "Framebuffers",
            "GPIO chips",
            "Input devices",
            "Kinect",
        ] {
            assert!(text.contains(heading), "{text}");
        }
    }
}

mod record {
    use std::time::Duration;

    use fitmirror::hw::record::{RecordOptions, Recorder};
    use fitmirror::hw::replay::{ReplayColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions};
    use fitmirror::skeleton::{JOINT_COUNT, JointState, Skeleton, Track};

    fn make_capture(dir: &std::path::Path, n: usize) -> Track {
        std::fs::create_dir_all(dir.join("frames")).unwrap();
        let mut track = Track::default();
        for i in 0..n {
            let img = image::RgbImage::from_fn(32, 24, |x, y| {
                image::Rgb([(i * 20) as u8, (x * 8) as u8, (y * 10) as u8])
            });
            img.save(dir.join(format!("frames/{i:06}.png"))).unwrap();
            let mut joints = [[0.0f32; 3]; JOINT_COUNT];
            for (j, p) in joints.iter_mut().enumerate() {
                *p = [0.01 * j as f32 + 0.1 * i as f32, 0.5 - 0.05 * j as f32, 2.5];
            }
            let mut s = Skeleton::tracked(i as f64 * 1000.0 / 30.0, joints);
            s.states[7] = JointState::Inferred;
            track.push(0, s);
        }
        track.write_csv(&dir.join("skeleton.csv")).unwrap();
        track
    }

    #[test]
    fn record_from_replays_round_trips() {
        let t = crate::util::tempdir();
        let src = t.path().join("src");
        let track = make_capture(&src, 8);
        let unpaced = ReplayOptions {
            paced: false,
            ..ReplayOptions::default()
        };
        let mut colour = ReplayColour::open(&src, unpaced).unwrap();
        let mut skel = ReplaySkeleton::open(
            &src.join("skeleton.csv"),
            TrackReplayOptions {
                paced: false,
                ..TrackReplayOptions::default()
            },
        )
        .unwrap();
        let out = t.path().join("out");
        let opts = RecordOptions {
            seconds: 60.0,
            camera: None,
        };
        let mut rec = Recorder::new(&out, opts.clone()).unwrap();
        let s = rec.run(&mut colour, &mut skel).unwrap();
        assert_eq!(s.frames, 8);
        assert_eq!(s.frames_with_skeleton, 8);
        assert!(s.ended_early);

        let back = Track::read(&out.join("skeleton.csv")).unwrap();
        assert_eq!(back.len(), 8);
        for (i, (a, b)) in back.frames.iter().zip(&track.frames).enumerate() {
            assert_eq!(a.states, b.states, "frame {i}");
            for (p, q) in a.joints.iter().zip(&b.joints) {
                for k in 0..3 {
                    assert!((p[k] - q[k]).abs() < 1e-3, "frame {i}: {p:?} vs {q:?}");
                }
            }
            assert!((a.t_ms - b.t_ms).abs() < 0.01);
        }
        // Frames replay identically.
        let mut again = ReplayColour::open(
            &out,
            ReplayOptions {
                paced: false,
                ..ReplayOptions::default()
            },
        )
        .unwrap();
        let mut orig = ReplayColour::open(
            &src,
            ReplayOptions {
                paced: false,
                ..ReplayOptions::default()
            },
        )
        .unwrap();
        let mut a = fitmirror::imaging::RgbaImage::new(32, 24);
        let mut b = a.clone();
        use fitmirror::hw::ColourSource;
        for _ in 0..8 {
            again.next_frame(&mut a, Duration::ZERO).unwrap().unwrap();
            orig.next_frame(&mut b, Duration::ZERO).unwrap().unwrap();
            assert_eq!(a, b);
        }
        let toml_text = std::fs::read_to_string(out.join("capture.toml")).unwrap();
        let v: toml::Value = toml::from_str(&toml_text).unwrap();
        assert_eq!(v["camera"]["width"].as_integer(), Some(32));
        assert_eq!(v["camera"]["fx"].as_float(), Some(26.25));
        // A second recording into the same folder is refused.
        assert!(Recorder::new(&out, opts).is_err());
    }

    #[test]
    fn record_stops_at_the_requested_length() {
        let t = crate::util::tempdir();
        let src = t.path().join("src");
        make_capture(&src, 4);
        let looping = ReplayOptions {
            paced: false,
            looping: true,
            ..ReplayOptions::default()
        };
        let mut colour = ReplayColour::open(&src, looping).unwrap();
        let mut skel = ReplaySkeleton::open(
            &src.join("skeleton.csv"),
            TrackReplayOptions {
                paced: false,
                looping: true,
                ..TrackReplayOptions::default()
            },
        )
        .unwrap();
        let out = t.path().join("out");
        let mut rec = Recorder::new(
            &out,
            RecordOptions {
                seconds: 1.0,
                camera: None,
            },
        )
        .unwrap();
        let s = rec.run(&mut colour, &mut skel).unwrap();
        // 30 fps source time: frames at 0..=966.7 ms.
        assert_eq!(s.frames, 30);
        assert!(!s.ended_early);
        let back = Track::read(&out.join("skeleton.csv")).unwrap();
        assert_eq!(back.len(), 30);
        assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count(), 30);
    }

    #[test]
    fn record_cli_writes_the_capture_layout() {
        let t = crate::util::tempdir();
        let src = t.path().join("src");
        make_capture(&src, 3);
        let out = t.path().join("cap");
        let o = std::process::Command::new(crate::util::fitmirror_bin())
            .arg("record")
            .arg("--replay-frames")
            .arg(&src)
            .arg("--replay-skeleton")
            .arg(src.join("skeleton.csv"))
            .args(["--unpaced", "--seconds", "5", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(out.join("frames/000002.png").exists());
        assert_eq!(Track::read(&out.join("skeleton.csv")).unwrap().len(), 3);
        // Missing source options are a usage error (exit code 2 from clap).
        let o = std::process::Command::new(crate::util::fitmirror_bin())
            .args(["record", "--seconds", "1", "--out"])
            .arg(t.path().join("x"))
            .output()
            .unwrap();
        assert!(!o.status.success());
        // Recording into a non-empty folder: exit 1.
        let o = std::process::Command::new(crate::util::fitmirror_bin())
            .arg("record")
            .arg("--replay-frames")
            .arg(&src)
            .arg("--replay-skeleton")
            .arg(src.join("skeleton.csv"))
            .args(["--unpaced", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

mod record_faults {
    use std::time::Duration;

    use fitmirror::hw::record::{RecordError, RecordOptions, Recorder};
    use fitmirror::hw::replay::{NeutralColour, ReplayOptions, ReplaySkeleton, TrackReplayOptions};
    use fitmirror::hw::{ColourMeta, ColourSource, DeviceError};
    use fitmirror::imaging::RgbaImage;
    use fitmirror::skeleton::{Skeleton, Track};

    /// A camera that delivers `left` frames, then is unplugged.
    struct Unplugged {
        inner: NeutralColour,
        left: u32,
    }

    impl ColourSource for Unplugged {
        fn size(&self) -> (u32, u32) {
            self.inner.size()
        }
        fn next_frame(
            &mut self,
            out: &mut RgbaImage,
            timeout: Duration,
        ) -> Result<Option<ColourMeta>, DeviceError> {
            if self.left == 0 {
                return Err(DeviceError::Gone {
                    device: "/dev/video0".into(),
                    reason: "unplugged".into(),
                    source: None,
                });
            }
            self.left -= 1;
            self.inner.next_frame(out, timeout)
        }
        fn describe(&self) -> String {
            "unplugging camera".into()
        }
    }

    #[test]
    fn a_vanishing_camera_still_leaves_a_complete_capture() {
        let t = crate::util::tempdir();
        let unpaced = ReplayOptions {
            paced: false,
            ..ReplayOptions::default()
        };
        let mut colour = Unplugged {
            inner: NeutralColour::new(8, 6, [10, 20, 30], unpaced).unwrap(),
            left: 5,
        };
        let mut track = Track::default();
        for i in 0..20 {
            track.push(0, Skeleton::tracked(i as f64 * 33.3, [[0.1, 0.2, 2.0]; 20]));
        }
        let mut skel = ReplaySkeleton::from_track(
            track,
            std::path::Path::new("mem"),
            TrackReplayOptions {
                paced: false,
                ..TrackReplayOptions::default()
            },
        )
        .unwrap();
        let out = t.path().join("cap");
        let mut rec = Recorder::new(&out, RecordOptions::default()).unwrap();
        let err = rec.run(&mut colour, &mut skel).unwrap_err();
        assert!(
            matches!(err, RecordError::Colour(DeviceError::Gone { .. })),
            "{err:?}"
        );
        assert_eq!(Track::read(&out.join("skeleton.csv")).unwrap().len(), 5);
        assert_eq!(std::fs::read_dir(out.join("frames")).unwrap().count(), 5);
        assert!(out.join("capture.toml").exists());
        let px = image::open(out.join("frames/000004.png"))
            .unwrap()
            .to_rgb8();
        assert_eq!(px.get_pixel(7, 5).0, [10, 20, 30]);
    }
}
