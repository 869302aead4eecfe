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
    let n = udp::encode_binary(f, seq, seq * 33_333, &mut buf).unwrap();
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
