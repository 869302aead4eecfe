//! A virtual keyboard made through uinput, and the evdev node the kernel
//! creates for it (found by name under `/sys/class/input`).

use std::fs::{File, OpenOptions};
use std::io::{Read as _, Write as _};
use std::path::PathBuf;
use std::time::Duration;

use crate::report::CheckError;
use crate::{sys, util};

/// Key codes (`include/uapi/linux/input-event-codes.h`).
pub const KEY_LEFT: u16 = 105;
pub const KEY_RIGHT: u16 = 106;

pub struct VirtualKeyboard {
    uinput: File,
    pub name: String,
    /// `/dev/input/eventN`.
    pub event_node: PathBuf,
}

impl VirtualKeyboard {
    pub fn create(name: &str, keys: &[u16]) -> Result<VirtualKeyboard, CheckError> {
        let p = "/dev/uinput";
        let uinput = OpenOptions::new()
            .write(true)
            .open(p)
            .map_err(CheckError::io("open", p))?;
        sys::uinput_create(&uinput, name, keys).map_err(CheckError::io("UI_DEV_CREATE", p))?;
        let event_node = util::wait_until(
            &format!("the evdev node of {name:?}"),
            Duration::from_secs(3),
            || find_event_node(name).filter(|n| n.exists()),
        )?;
        Ok(VirtualKeyboard {
            uinput,
            name: name.to_owned(),
            event_node,
        })
    }

    fn emit(&mut self, kind: u16, code: u16, value: i32) -> Result<(), CheckError> {
        self.uinput
            .write_all(&sys::input_event_bytes(kind, code, value))
            .map_err(CheckError::io("write", "/dev/uinput"))
    }

    /// Presses and releases `key`, each followed by a SYN_REPORT.
    pub fn tap(&mut self, key: u16) -> Result<(), CheckError> {
        self.emit(sys::EV_KEY, key, 1)?;
        self.emit(sys::EV_SYN, 0, 0)?;
        self.emit(sys::EV_KEY, key, 0)?;
        self.emit(sys::EV_SYN, 0, 0)
    }
}

impl Drop for VirtualKeyboard {
    fn drop(&mut self) {
        // Best effort: the device also goes when the file closes.
        let _ = sys::uinput_destroy(&self.uinput);
    }
}

/// `/dev/input/eventN` of the input device named `name`.
pub fn find_event_node(name: &str) -> Option<PathBuf> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir("/sys/class/input")
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("event"))
        })
        .collect();
    entries.sort();
    entries.into_iter().find_map(|p| {
        let n = std::fs::read_to_string(p.join("device/name")).ok()?;
        let node = p.file_name()?;
        (n.trim() == name).then(|| PathBuf::from("/dev/input").join(node))
    })
}

/// Reads EV_KEY events (code, value) from an evdev node until `want` of
/// them arrived or `timeout` passed between two events.
pub fn read_keys(
    node: &mut File,
    want: usize,
    timeout: Duration,
) -> Result<Vec<(u16, i32)>, CheckError> {
    let mut got = Vec::new();
    let mut b = [0u8; sys::INPUT_EVENT_SIZE];
    while got.len() < want {
        if !sys::poll_readable(node, timeout.as_millis() as i32)
            .map_err(CheckError::io("poll", "evdev"))?
        {
            break;
        }
        node.read_exact(&mut b)
            .map_err(CheckError::io("read", "evdev"))?;
        let (kind, code, value) = sys::input_event_fields(&b);
        if kind == sys::EV_KEY {
            got.push((code, value));
        }
    }
    Ok(got)
}
