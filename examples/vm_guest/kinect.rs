//! The fake Kinect motor (`examples/fake_kinect`) as the tests drive it:
//! start it on the dummy UDC (plug in), stop it (unplug), read what it was
//! asked, and talk to it directly through rusb as a smoke test.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::report::{CheckError, fail};
use crate::{sys, util};

/// Kinect v1 motor ids (libfreenect `src/usb_libusb10.h`).
pub const VID: u16 = 0x045e;
pub const PID: u16 = 0x02b0;

/// One line of the fake's log: `seq=N t_ms=T event=NAME key=value...`.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    pub event: String,
    pub fields: Vec<(String, String)>,
}

impl Request {
    pub fn get(&self, key: &str) -> Option<&str> {
        self.fields
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// A vendor OUT request that changes the device (LED or tilt).
    pub fn is_command(&self) -> bool {
        matches!(self.event.as_str(), "set_led" | "set_tilt" | "unhandled")
    }
}

pub fn parse_log(text: &str) -> Vec<Request> {
    text.lines()
        .filter_map(|l| {
            let mut fields = Vec::new();
            let mut event = None;
            for kv in l.split_whitespace() {
                let (k, v) = kv.split_once('=')?;
                if k == "event" {
                    event = Some(v.to_owned());
                } else {
                    fields.push((k.to_owned(), v.to_owned()));
                }
            }
            Some(Request {
                event: event?,
                fields,
            })
        })
        .collect()
}

pub fn read_log(path: &Path) -> Result<Vec<Request>, CheckError> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(parse_log(&t)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(CheckError::io("read", path)(e)),
    }
}

/// sysfs directory of the enumerated motor, if it is on the bus.
pub fn sysfs_device() -> Option<PathBuf> {
    std::fs::read_dir("/sys/bus/usb/devices")
        .ok()?
        .filter_map(|e| e.ok())
        .find_map(|e| {
            let p = e.path();
            let v = std::fs::read_to_string(p.join("idVendor")).ok()?;
            let d = std::fs::read_to_string(p.join("idProduct")).ok()?;
            (u16::from_str_radix(v.trim(), 16).ok()? == VID
                && u16::from_str_radix(d.trim(), 16).ok()? == PID)
                .then_some(p)
        })
}

/// A running fake motor; stopped (unplugged) on drop.
pub struct FakeKinect {
    child: Option<Child>,
}

impl FakeKinect {
    /// Starts the fake and waits until the host side enumerated it and the
    /// usbfs node exists.
    pub fn plug(bin: &Path, log: &Path) -> Result<FakeKinect, CheckError> {
        let child = Command::new(bin)
            .arg("--log")
            .arg(log)
            .stdin(Stdio::null())
            .spawn()
            .map_err(CheckError::io("spawn", bin))?;
        let mut fk = FakeKinect { child: Some(child) };
        let r = util::wait_until("045e:02b0 to enumerate", Duration::from_secs(8), || {
            let dev = sysfs_device()?;
            let bus: u32 = util::read_attr(dev.join("busnum")).ok()?.parse().ok()?;
            let num: u32 = util::read_attr(dev.join("devnum")).ok()?.parse().ok()?;
            Path::new(&format!("/dev/bus/usb/{bus:03}/{num:03}"))
                .exists()
                .then_some(())
        });
        if let Err(e) = r {
            fk.unplug()?;
            return Err(e);
        }
        Ok(fk)
    }

    /// Stops the fake (SIGTERM closes ep0) and waits until the device left the bus.
    pub fn unplug(&mut self) -> Result<(), CheckError> {
        if let Some(mut c) = self.child.take() {
            sys::kill(c.id(), libc::SIGTERM).map_err(CheckError::io("kill", "fake_kinect"))?;
            c.wait().map_err(CheckError::io("wait", "fake_kinect"))?;
        }
        util::wait_until("045e:02b0 to leave the bus", Duration::from_secs(5), || {
            sysfs_device().is_none().then_some(())
        })
    }
}

impl Drop for FakeKinect {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Talks to the motor the way the daemon's rusb code would: LED, tilt,
/// state. Returns the state bytes.
pub fn drive_directly(led: u16, tilt_half_deg: i16) -> Result<[u8; 10], CheckError> {
    let usb = |call| move |source| CheckError::Usb { call, source };
    let h = rusb::open_device_with_vid_pid(VID, PID)
        .ok_or_else(|| CheckError::Failed("rusb: 045e:02b0 not found".into()))?;
    let to = Duration::from_secs(1);
    h.write_control(0x40, 0x06, led, 0, &[], to)
        .map_err(usb("set LED"))?;
    h.write_control(0x40, 0x31, tilt_half_deg as u16, 0, &[], to)
        .map_err(usb("set tilt"))?;
    let mut st = [0u8; 10];
    let n = h
        .read_control(0xC0, 0x32, 0, 0, &mut st, to)
        .map_err(usb("get state"))?;
    if n != 10 {
        return fail(format!("state read returned {n} bytes, not 10"));
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_lines_parse() {
        let r = parse_log(
            "seq=1 t_ms=0.1 event=start pid=3 ep0=/dev/gadget/dummy_udc\nseq=2 t_ms=5.0 event=set_tilt value=20 half_deg=20 index=0 length=0\ngarbage\n",
        );
        assert_eq!(r.len(), 2);
        assert_eq!(r[1].event, "set_tilt");
        assert_eq!(r[1].get("value"), Some("20"));
        assert!(r[1].is_command());
        assert!(!r[0].is_command());
    }
}
