//! A fake Kinect v1 motor (USB 045e:02b0) for gadgetfs, used by the VM
//! device tests (`tests/vm/run`, scenario "kinect motor").
//!
//! With `dummy_hcd` and `gadgetfs` loaded and gadgetfs mounted, this program
//! opens the UDC's ep0 file, writes the device and configuration
//! descriptors, and then answers the motor's vendor control requests the way
//! the real device does, as libfreenect's `src/tilt.c` documents them:
//!
//! | request | bmRequestType | bRequest | wValue | data |
//! |---|---|---|---|---|
//! | set LED | 0x40 (vendor, OUT) | 0x06 | LED option (0 off, 1 green, 2 red, 3 yellow, 4 blink green, 6 blink red/yellow) | none |
//! | set tilt | 0x40 | 0x31 | 2 x degrees, as a signed 16-bit value (the device takes -31..31 degrees) | none |
//! | get state | 0xC0 (vendor, IN) | 0x32 | 0 | 10 bytes |
//!
//! The 10 state bytes: 0..2 unused, 2..4 / 4..6 / 6..8 accelerometer x, y, z
//! (big-endian signed, 819 counts per g: libfreenect's
//! `FREENECT_COUNTS_PER_G`), 8 the tilt angle in half degrees (signed), 9
//! the tilt status (0 stopped, 1 at limit, 4 moving). This fake reaches a
//! commanded angle at once (status 0, or 1 when it had to clamp the angle to
//! the mechanical limit) and reports a level, still sensor (1 g on y).
//!
//! Every request it sees, and every connect and disconnect, is appended as
//! one line `seq=N t_ms=T event=NAME key=value...` to the log file given
//! with `--log` before it is answered (a host that got the answer finds the
//! line), so a test can assert exactly which transfers were made.
//! Requests it does not know are stalled and logged as `event=unhandled`.
//! Stopping the process (SIGTERM) closes ep0, which unplugs the device.
//!
//! It never claims more than ep0 (the real motor has no other endpoints in
//! use) and never touches another UDC than the one it is given.

mod sys;

use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Microsoft's USB vendor id and the Kinect v1 (model 1414) motor's product id.
const VENDOR_ID: u16 = 0x045e;
const PRODUCT_ID: u16 = 0x02b0;

/// Vendor requests of the motor (libfreenect `src/tilt.c`).
const REQ_SET_LED: u8 = 0x06;
const REQ_SET_TILT: u8 = 0x31;
const REQ_GET_STATE: u8 = 0x32;
const TYPE_VENDOR_OUT: u8 = 0x40;
const TYPE_VENDOR_IN: u8 = 0xC0;

/// Standard requests gadgetfs forwards to user space (USB 2.0 ch. 9.4).
const REQ_SET_CONFIGURATION: u8 = 0x09;
const REQ_SET_INTERFACE: u8 = 0x0b;

/// Mechanical tilt limit in half degrees (libfreenect clamps to +-31 degrees).
const TILT_LIMIT_HALF_DEG: i16 = 62;
/// Accelerometer counts for 1 g (libfreenect `FREENECT_COUNTS_PER_G`).
const COUNTS_PER_G: i16 = 819;

/// gadgetfs event types (`include/uapi/linux/usb/gadgetfs.h`).
const GADGETFS_CONNECT: u32 = 1;
const GADGETFS_DISCONNECT: u32 = 2;
const GADGETFS_SETUP: u32 = 3;
const GADGETFS_SUSPEND: u32 = 4;
/// `struct usb_gadgetfs_event`: an 8-byte union (setup packet or speed), then the type.
const EVENT_SIZE: usize = 12;

#[derive(Debug, thiserror::Error)]
enum FakeError {
    #[error("usage: fake_kinect --log FILE [--ep0 /dev/gadget/UDC]: {0}")]
    Usage(String),
    #[error("{path}: {call} failed")]
    Io {
        path: PathBuf,
        call: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("no UDC file in {0} (is gadgetfs mounted and dummy_hcd loaded?)")]
    NoUdc(PathBuf),
}

/// A USB setup packet (USB 2.0 table 9-2).
#[derive(Clone, Copy, Debug)]
struct Setup {
    request_type: u8,
    request: u8,
    value: u16,
    index: u16,
    length: u16,
}

impl Setup {
    fn parse(b: &[u8]) -> Setup {
        Setup {
            request_type: b[0],
            request: b[1],
            value: u16::from_le_bytes([b[2], b[3]]),
            index: u16::from_le_bytes([b[4], b[5]]),
            length: u16::from_le_bytes([b[6], b[7]]),
        }
    }
}

/// The append-only request log.
struct Log {
    file: File,
    path: PathBuf,
    seq: u64,
    start: Instant,
}

impl Log {
    fn open(path: &Path) -> Result<Log, FakeError> {
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|source| FakeError::Io {
                path: path.to_owned(),
                call: "open log",
                source,
            })?;
        Ok(Log {
            file,
            path: path.to_owned(),
            seq: 0,
            start: Instant::now(),
        })
    }

    /// Appends one line in a single write, so readers never see half a line.
    fn line(&mut self, event: &str, fields: &str) -> Result<(), FakeError> {
        self.seq += 1;
        let t = self.start.elapsed().as_secs_f64() * 1e3;
        let text = format!("seq={} t_ms={t:.1} event={event} {fields}\n", self.seq);
        self.file
            .write_all(text.as_bytes())
            .map_err(|source| FakeError::Io {
                path: self.path.clone(),
                call: "write log",
                source,
            })
    }
}

/// The motor's state as the fake keeps it.
#[derive(Default)]
struct Motor {
    tilt_half_deg: i16,
    at_limit: bool,
}

impl Motor {
    fn set_tilt(&mut self, raw: u16) {
        let wanted = raw as i16;
        self.tilt_half_deg = wanted.clamp(-TILT_LIMIT_HALF_DEG, TILT_LIMIT_HALF_DEG);
        self.at_limit = self.tilt_half_deg != wanted;
    }

    fn state_bytes(&self) -> [u8; 10] {
        let mut s = [0u8; 10];
        s[2..4].copy_from_slice(&0i16.to_be_bytes());
        s[4..6].copy_from_slice(&COUNTS_PER_G.to_be_bytes());
        s[6..8].copy_from_slice(&0i16.to_be_bytes());
        s[8] = self.tilt_half_deg as i8 as u8;
        s[9] = u8::from(self.at_limit);
        s
    }
}

/// Descriptors in the order gadgetfs wants them: a 32-bit tag (0), the
/// full-speed configuration, the high-speed configuration, the device
/// descriptor (`drivers/usb/gadget/legacy/inode.c`, `dev_config`).
fn descriptors() -> Vec<u8> {
    // Configuration (USB 2.0 table 9-10) + one vendor-specific interface
    // without endpoints (table 9-12): 9 + 9 bytes.
    let config: [u8; 18] = [
        9, 0x02, 18, 0, 1, 1, 0, 0x80, 50, // bus powered, 100 mA
        9, 0x04, 0, 0, 0, 0xff, 0, 0, 0,
    ];
    let [vl, vh] = VENDOR_ID.to_le_bytes();
    let [pl, ph] = PRODUCT_ID.to_le_bytes();
    // Device descriptor (table 9-8): USB 2.0, ep0 packets of 64 bytes, one configuration.
    let device: [u8; 18] = [
        18, 0x01, 0x00, 0x02, 0, 0, 0, 64, vl, vh, pl, ph, 0x00, 0x01, 0, 0, 0, 1,
    ];
    let mut out = Vec::with_capacity(4 + 2 * config.len() + device.len());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&config);
    out.extend_from_slice(&config);
    out.extend_from_slice(&device);
    out
}

fn find_udc(dir: &Path) -> Result<PathBuf, FakeError> {
    let rd = std::fs::read_dir(dir).map_err(|source| FakeError::Io {
        path: dir.to_owned(),
        call: "read_dir",
        source,
    })?;
    let mut names: Vec<PathBuf> = rd.filter_map(|e| e.ok()).map(|e| e.path()).collect();
    names.sort();
    names
        .into_iter()
        .find(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().contains("udc"))
        })
        .ok_or_else(|| FakeError::NoUdc(dir.to_owned()))
}

fn run() -> Result<(), FakeError> {
    let mut log_path = None;
    let mut ep0_path = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--log" => log_path = args.next().map(PathBuf::from),
            "--ep0" => ep0_path = args.next().map(PathBuf::from),
            other => return Err(FakeError::Usage(format!("unknown argument {other:?}"))),
        }
    }
    let log_path = log_path.ok_or_else(|| FakeError::Usage("--log is required".into()))?;
    let ep0_path = match ep0_path {
        Some(p) => p,
        None => find_udc(Path::new("/dev/gadget"))?,
    };
    let mut log = Log::open(&log_path)?;
    let io = |call: &'static str| {
        let path = ep0_path.clone();
        move |source| FakeError::Io { path, call, source }
    };
    let ep0 = OpenOptions::new()
        .read(true)
        .write(true)
        .open(&ep0_path)
        .map_err(io("open ep0"))?;
    sys::write(ep0.as_fd(), &descriptors()).map_err(io("write descriptors"))?;
    log.line(
        "start",
        &format!("pid={} ep0={}", std::process::id(), ep0_path.display()),
    )?;

    let mut motor = Motor::default();
    let mut events = [0u8; EVENT_SIZE * 5];
    let mut data = [0u8; 4096];
    loop {
        let n = match sys::read(ep0.as_fd(), &mut events) {
            Ok(n) => n,
            Err(e) if matches!(e.raw_os_error(), Some(libc::EINTR | libc::EAGAIN)) => continue,
            Err(e) => return Err(io("read ep0 events")(e)),
        };
        for ev in events[..n].chunks_exact(EVENT_SIZE) {
            let kind = u32::from_ne_bytes([ev[8], ev[9], ev[10], ev[11]]);
            match kind {
                GADGETFS_CONNECT => {
                    let speed = u32::from_ne_bytes([ev[0], ev[1], ev[2], ev[3]]);
                    log.line("connect", &format!("speed={speed}"))?;
                }
                GADGETFS_DISCONNECT => log.line("disconnect", "")?,
                GADGETFS_SUSPEND => {}
                GADGETFS_SETUP => {
                    let s = Setup::parse(&ev[..8]);
                    answer(&ep0, &ep0_path, s, &mut motor, &mut log, &mut data)?;
                }
                other => log.line("unknown_event", &format!("type={other}"))?,
            }
        }
    }
}

/// Answers one setup packet: data or ACK for known requests, STALL otherwise.
fn answer(
    ep0: &File,
    path: &Path,
    s: Setup,
    motor: &mut Motor,
    log: &mut Log,
    data: &mut [u8],
) -> Result<(), FakeError> {
    let fd = ep0.as_fd();
    let io = |call: &'static str| {
        move |source| FakeError::Io {
            path: path.to_owned(),
            call,
            source,
        }
    };
    let len = usize::from(s.length).min(data.len());
    match (s.request_type, s.request) {
        (0x00, REQ_SET_CONFIGURATION) => {
            sys::read(fd, &mut []).map_err(io("ack set_configuration"))?;
            log.line("set_configuration", &format!("value={}", s.value))
        }
        (0x01, REQ_SET_INTERFACE) => {
            sys::read(fd, &mut []).map_err(io("ack set_interface"))?;
            log.line(
                "set_interface",
                &format!("interface={} alt={}", s.index, s.value),
            )
        }
        (TYPE_VENDOR_OUT, REQ_SET_LED) => {
            log.line(
                "set_led",
                &format!("value={} index={} length={}", s.value, s.index, s.length),
            )?;
            sys::read(fd, &mut data[..len]).map_err(io("ack set_led"))?;
            Ok(())
        }
        (TYPE_VENDOR_OUT, REQ_SET_TILT) => {
            log.line(
                "set_tilt",
                &format!(
                    "value={} half_deg={} index={} length={}",
                    s.value, s.value as i16, s.index, s.length
                ),
            )?;
            sys::read(fd, &mut data[..len]).map_err(io("ack set_tilt"))?;
            motor.set_tilt(s.value);
            Ok(())
        }
        (TYPE_VENDOR_IN, REQ_GET_STATE) => {
            let st = motor.state_bytes();
            log.line(
                "get_state",
                &format!("length={} tilt_half_deg={}", s.length, motor.tilt_half_deg),
            )?;
            let n = len.min(st.len());
            sys::write(fd, &st[..n]).map_err(io("reply get_state"))?;
            Ok(())
        }
        _ => {
            // I/O in the direction opposite to the request stalls ep0; gadgetfs
            // reports the stall as an error of this very call, so its result
            // says nothing about a failure and is not kept.
            let _ = if s.request_type & 0x80 != 0 {
                sys::read(fd, &mut [])
            } else {
                sys::write(fd, &[])
            };
            log.line(
                "unhandled",
                &format!(
                    "request_type=0x{:02x} request=0x{:02x} value={} index={} length={}",
                    s.request_type, s.request, s.value, s.index, s.length
                ),
            )
        }
    }
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            let mut msg = format!("fake_kinect: {e}");
            let mut src = std::error::Error::source(&e);
            while let Some(s) = src {
                msg.push_str(&format!(": {s}"));
                src = s.source();
            }
            eprintln!("{msg}");
            std::process::ExitCode::from(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_is_clamped_and_reported_in_half_degrees() {
        let mut m = Motor::default();
        m.set_tilt((-20i16) as u16);
        let s = m.state_bytes();
        assert_eq!(s[8] as i8, -20);
        assert_eq!(s[9], 0);
        assert_eq!(i16::from_be_bytes([s[4], s[5]]), COUNTS_PER_G);
        m.set_tilt(100);
        let s = m.state_bytes();
        assert_eq!(s[8] as i8, 62);
        assert_eq!(s[9], 1);
    }

    #[test]
    fn descriptors_carry_the_motor_ids() {
        let d = descriptors();
        assert_eq!(d.len(), 4 + 18 + 18 + 18);
        let dev = &d[40..];
        assert_eq!(dev[0], 18);
        assert_eq!(u16::from_le_bytes([dev[8], dev[9]]), VENDOR_ID);
        assert_eq!(u16::from_le_bytes([dev[10], dev[11]]), PRODUCT_ID);
        assert_eq!(u16::from_le_bytes([d[6], d[7]]), 18, "wTotalLength");
    }
}
