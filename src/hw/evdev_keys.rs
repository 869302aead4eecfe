//! Garment-selector keys from Linux input devices (`/dev/input/event*`)
//! through the `evdev` crate: USB button boxes (which enumerate as
//! keyboards) and ordinary keyboards. Key names in the configuration are
//! the kernel's (`KEY_RIGHT`, `KEY_N`, `BTN_0`, as in
//! `include/uapi/linux/input-event-codes.h`), each mapped to an action.
//!
//! One background thread per configured device opens it by path or by its
//! exact device name (`evdev::enumerate`, the first device of that name that
//! reports at least one mapped key), optionally grabs it (`EVIOCGRAB`: the
//! keys then no longer reach a console or another reader), and pushes each
//! debounced press into the shared [`ActionQueue`]. Hot-plug: a device that
//! is absent at start, or vanishes (`ENODEV` on read), is looked for again
//! with back-off ([`KEY_REOPEN_INITIAL`] doubling to [`KEY_REOPEN_MAX`]), so
//! a button box plugged in later is picked up.
//!
//! Invariants: key presses only (value 1); auto-repeat (2) and releases (0)
//! feed the debouncer but never send; the per-event path allocates nothing
//! beyond the evdev crate's reused read buffer; threads end within
//! [`STOP_POLL`] of [`KeySelector`] being dropped; device errors are logged
//! and retried, never panicked on.

mod sys;

use crate::util::param::ParamError;
use std::collections::BTreeMap;
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, UNIX_EPOCH};

use evdev::{EventSummary, KeyCode};
use serde::Deserialize;

use super::SelectorAction;
use super::reopen::Reopener;
use super::selector::{
    ActionName, Debouncer, InputEvent, InputThreads, STOP_POLL, serve_reopening,
};
use crate::hw::selector::queue::ActionQueue;

/// First delay before looking for a missing or vanished device again.
pub const KEY_REOPEN_INITIAL: Duration = Duration::from_millis(200);
/// Longest delay between attempts (a newly plugged box is found within it).
pub const KEY_REOPEN_MAX: Duration = Duration::from_secs(2);
/// Default software debounce: USB keyboards debounce in firmware; cheap
/// button boxes sometimes do not.
pub const DEFAULT_KEY_DEBOUNCE_MS: u32 = 20;
/// Longest debounce accepted by [`KeyOptions::validate`].
pub const MAX_KEY_DEBOUNCE_MS: u32 = 1000;

/// The kernel's code for a key name (`KEY_RIGHT` -> 106).
pub fn parse_key_name(name: &str) -> Result<u16, String> {
    KeyCode::from_str(name).map(|k| k.code()).map_err(|_| {
        format!("unknown key name {name:?} (kernel names such as KEY_RIGHT, KEY_N, BTN_0)")
    })
}

fn default_debounce() -> u32 {
    DEFAULT_KEY_DEBOUNCE_MS
}

/// One input device and its key map. `device` and `keys` are required.
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyDeviceConfig {
    /// A path (`/dev/input/by-id/usb-...-event-kbd` survives re-plugging)
    /// or the device's exact name (`cat /proc/bus/input/devices`, `N:`).
    pub device: String,
    /// Take the device for ourselves (`EVIOCGRAB`). Default false.
    #[serde(default)]
    pub grab: bool,
    /// Software debounce in ms. Default 20.
    #[serde(default = "default_debounce")]
    pub debounce_ms: u32,
    /// Key name -> action, e.g. `KEY_RIGHT = "next"`.
    pub keys: BTreeMap<String, ActionName>,
}

/// The key input devices. Config `[[selector.keys.devices]]`; none by default.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KeyOptions {
    pub devices: Vec<KeyDeviceConfig>,
}

impl KeyOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (i, d) in self.devices.iter().enumerate() {
            if d.device.trim().is_empty() {
                return Err(ParamError::new(
                    format!("devices.{i}.device"),
                    format!("devices[{i}].device must not be empty"),
                ));
            }
            if d.keys.is_empty() {
                return Err(ParamError::new(
                    format!("devices.{i}.keys"),
                    format!("devices[{i}].keys must map at least one key"),
                ));
            }
            if d.debounce_ms > MAX_KEY_DEBOUNCE_MS {
                return Err(ParamError::new(
                    format!("devices.{i}.debounce_ms"),
                    format!("devices[{i}].debounce_ms must be at most {MAX_KEY_DEBOUNCE_MS}"),
                ));
            }
            for k in d.keys.keys() {
                parse_key_name(k).map_err(|e| {
                    ParamError::new(
                        format!("devices.{i}.keys.{k}"),
                        format!("devices[{i}].keys.{k}: {e}"),
                    )
                })?;
            }
        }
        Ok(())
    }
}

/// How a device is named in the configuration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DeviceSpec {
    Path(PathBuf),
    Name(String),
}

impl DeviceSpec {
    /// An absolute path, or else a device name.
    pub fn parse(s: &str) -> DeviceSpec {
        if s.starts_with('/') {
            DeviceSpec::Path(PathBuf::from(s))
        } else {
            DeviceSpec::Name(s.to_string())
        }
    }
}

/// One mapped key, resolved to its code.
#[derive(Clone, Copy, Debug)]
struct Binding {
    code: u16,
    action: SelectorAction,
    debouncer: Debouncer,
}

/// Errors of the key-input boundary.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("key configuration: {0}")]
    Config(ParamError),
    #[error("{path}: open failed")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("no input device named {name:?} with any of the mapped keys")]
    NotFound { name: String },
    #[error("{path}: EVIOCGRAB failed (another program holds the device?)")]
    Grab {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: reading events failed")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot start the key thread for {device}")]
    Spawn {
        device: String,
        #[source]
        source: std::io::Error,
    },
}

/// Feeds one key event to the bindings; returns the action of a press that
/// counts. `value`: 1 press, 0 release, 2 auto-repeat.
fn key_event(bindings: &mut [Binding], code: u16, value: i32, t_ns: u64) -> Option<SelectorAction> {
    let b = bindings.iter_mut().find(|b| b.code == code)?;
    match value {
        0 => {
            b.debouncer.accept(false, t_ns);
            None
        }
        1 => b.debouncer.accept(true, t_ns).then_some(b.action),
        _ => None,
    }
}

/// The running key-input threads; dropping it stops and joins them.
pub struct KeySelector {
    threads: InputThreads,
}

impl KeySelector {
    /// Starts one thread per configured device. Absent devices are not an
    /// error here (they are looked for again); invalid options are.
    pub fn spawn(opts: &KeyOptions, queue: Arc<ActionQueue>) -> Result<KeySelector, KeyError> {
        opts.validate().map_err(KeyError::Config)?;
        let mut sel = KeySelector {
            threads: InputThreads::default(),
        };
        for (i, d) in opts.devices.iter().enumerate() {
            let period = Duration::from_millis(u64::from(d.debounce_ms));
            let mut bindings = Vec::with_capacity(d.keys.len());
            for (name, action) in &d.keys {
                let code = parse_key_name(name).map_err(|m| {
                    KeyError::Config(ParamError::new(format!("devices.{i}.keys.{name}"), m))
                })?;
                bindings.push(Binding {
                    code,
                    action: action.0,
                    debouncer: Debouncer::new(period),
                });
            }
            let spec = DeviceSpec::parse(&d.device);
            let (q, grab, label) = (Arc::clone(&queue), d.grab, d.device.clone());
            sel.threads
                .spawn("keys".into(), move |s| {
                    run_device(&label, &spec, grab, &mut bindings, &q, s)
                })
                .map_err(|source| KeyError::Spawn {
                    device: d.device.clone(),
                    source,
                })?;
        }
        Ok(sel)
    }

    /// Threads running (one per device).
    pub fn thread_count(&self) -> usize {
        self.threads.len()
    }
}

fn open(
    spec: &DeviceSpec,
    grab: bool,
    bindings: &[Binding],
) -> Result<(PathBuf, evdev::Device), KeyError> {
    let (path, mut dev) = match spec {
        DeviceSpec::Path(p) => {
            let d = evdev::Device::open(p).map_err(|source| KeyError::Open {
                path: p.clone(),
                source,
            })?;
            (p.clone(), d)
        }
        DeviceSpec::Name(name) => evdev::enumerate()
            .find(|(_, d)| {
                d.name() == Some(name.as_str())
                    && d.supported_keys()
                        .is_some_and(|k| bindings.iter().any(|b| k.contains(KeyCode::new(b.code))))
            })
            .ok_or_else(|| KeyError::NotFound { name: name.clone() })?,
    };
    if grab {
        dev.grab().map_err(|source| KeyError::Grab {
            path: path.clone(),
            source,
        })?;
    }
    Ok((path, dev))
}

fn serve(
    path: &Path,
    dev: &mut evdev::Device,
    bindings: &mut [Binding],
    queue: &ActionQueue,
    stop: &AtomicBool,
) -> Result<(), KeyError> {
    let read_err = |source| KeyError::Read {
        path: path.to_path_buf(),
        source,
    };
    while !stop.load(Ordering::Relaxed) {
        if !sys::wait_readable(dev.as_fd(), STOP_POLL).map_err(read_err)? {
            continue;
        }
        for ev in dev.fetch_events().map_err(read_err)? {
            let t_ns = ev
                .timestamp()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64);
            if let EventSummary::Key(_, code, value) = ev.destructure()
                && let Some(action) = key_event(bindings, code.code(), value, t_ns)
            {
                tracing::debug!(device = %path.display(), key = ?code, ?action, "key press");
                queue.push(action);
            }
        }
    }
    Ok(())
}

fn run_device(
    label: &str,
    spec: &DeviceSpec,
    grab: bool,
    bindings: &mut [Binding],
    queue: &ActionQueue,
    stop: &AtomicBool,
) {
    // `open` and `serve` both take the bindings: one cell lends them to
    // whichever runs (never both at once).
    let bindings = std::cell::RefCell::new(bindings);
    serve_reopening(
        stop,
        Reopener::new(KEY_REOPEN_INITIAL, KEY_REOPEN_MAX),
        || open(spec, grab, &bindings.borrow()),
        |(path, dev)| serve(path, dev, &mut bindings.borrow_mut(), queue, stop),
        |event| match event {
            InputEvent::Opened {
                device: (path, dev),
                back,
            } => {
                let name = dev.name().unwrap_or("").to_string();
                if back {
                    tracing::info!(device = %path.display(), %name, "key input back");
                } else {
                    tracing::info!(device = %path.display(), %name, grab, "key input ready");
                }
            }
            InputEvent::Lost(e) => tracing::warn!(
                device = label,
                error = e as &dyn std::error::Error,
                "key input lost; looking for it again"
            ),
            InputEvent::Unavailable { error, still: true } => tracing::debug!(
                device = label,
                error = error as &dyn std::error::Error,
                "key input still unavailable"
            ),
            InputEvent::Unavailable {
                error,
                still: false,
            } => tracing::warn!(
                device = label,
                error = error as &dyn std::error::Error,
                "key input unavailable; retrying with back-off"
            ),
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn key_names() {
        assert_eq!(parse_key_name("KEY_RIGHT"), Ok(106));
        assert_eq!(parse_key_name("KEY_LEFT"), Ok(105));
        assert_eq!(parse_key_name("KEY_N"), Ok(49));
        assert_eq!(parse_key_name("BTN_0"), Ok(0x100));
        assert!(parse_key_name("KEY_right").is_err());
        assert!(parse_key_name("RIGHT").unwrap_err().contains("KEY_RIGHT"));
    }

    #[test]
    fn options_from_toml_and_validation() {
        let o: KeyOptions = toml::from_str(
            r#"
            [[devices]]
            device = "/dev/input/by-id/usb-box-event-kbd"
            grab = true
            [devices.keys]
            KEY_RIGHT = "next"
            KEY_LEFT = "previous"
            KEY_1 = "select:1"
            KEY_S = "snapshot"
            [[devices]]
            device = "AT Translated Set 2 keyboard"
            keys = { KEY_N = "next" }
            "#,
        )
        .unwrap();
        assert!(o.validate().is_ok());
        assert_eq!(o.devices[0].keys.len(), 4);
        assert_eq!(o.devices[1].debounce_ms, DEFAULT_KEY_DEBOUNCE_MS);
        assert!(!o.devices[1].grab);
        assert_eq!(
            DeviceSpec::parse(&o.devices[1].device),
            DeviceSpec::Name("AT Translated Set 2 keyboard".into())
        );
        let bad: KeyOptions =
            toml::from_str("[[devices]]\ndevice = \"x\"\nkeys = { KEY_NOPE = \"next\" }").unwrap();
        assert!(
            bad.validate()
                .unwrap_err()
                .msg
                .starts_with("devices[0].keys.KEY_NOPE")
        );
        let empty: KeyOptions = toml::from_str("[[devices]]\ndevice = \"x\"\nkeys = {}").unwrap();
        assert!(
            empty
                .validate()
                .unwrap_err()
                .msg
                .starts_with("devices[0].keys")
        );
        assert!(
            toml::from_str::<KeyOptions>("[[devices]]\ndevice = \"x\"\nkeys = {}\ngrb = 1")
                .is_err()
        );
    }

    #[test]
    fn presses_repeat_and_release() {
        let mut b = [
            Binding {
                code: 106,
                action: SelectorAction::Next,
                debouncer: Debouncer::new(Duration::from_millis(20)),
            },
            Binding {
                code: 105,
                action: SelectorAction::Previous,
                debouncer: Debouncer::new(Duration::from_millis(20)),
            },
        ];
        assert_eq!(key_event(&mut b, 106, 1, 0), Some(SelectorAction::Next));
        assert_eq!(key_event(&mut b, 106, 2, 250 * MS), None, "auto-repeat");
        assert_eq!(key_event(&mut b, 106, 0, 300 * MS), None);
        assert_eq!(key_event(&mut b, 106, 1, 305 * MS), None, "bounce");
        assert_eq!(key_event(&mut b, 106, 0, 306 * MS), None);
        assert_eq!(
            key_event(&mut b, 105, 1, 307 * MS),
            Some(SelectorAction::Previous)
        );
        assert_eq!(key_event(&mut b, 30, 1, 400 * MS), None, "unmapped key");
        assert_eq!(
            key_event(&mut b, 106, 1, 500 * MS),
            Some(SelectorAction::Next)
        );
    }

    #[test]
    fn absent_device_is_retried_and_the_thread_stops_promptly() {
        let q = Arc::new(ActionQueue::new(8));
        let o: KeyOptions = toml::from_str(
            "[[devices]]\ndevice = \"/nonexistent/event9\"\nkeys = { KEY_N = \"next\" }",
        )
        .unwrap();
        let sel = KeySelector::spawn(&o, Arc::clone(&q)).unwrap();
        assert_eq!(sel.thread_count(), 1);
        std::thread::sleep(Duration::from_millis(50));
        drop(sel);
        assert!(q.is_empty());
    }

    /// A virtual keyboard through uinput: `cargo test --lib evdev_keys -- --ignored`
    /// as a user who may open /dev/uinput (root, or the `input` group with a
    /// udev rule for uinput).
    #[test]
    #[ignore = "needs /dev/uinput"]
    fn uinput_key_presses_become_actions() {
        use evdev::uinput::VirtualDevice;
        use evdev::{AttributeSet, EventType, InputEvent};
        let mut keys = AttributeSet::<KeyCode>::new();
        keys.insert(KeyCode::KEY_RIGHT);
        keys.insert(KeyCode::KEY_LEFT);
        let mut vd = VirtualDevice::builder()
            .unwrap()
            .name("fitmirror test keys")
            .with_keys(&keys)
            .unwrap()
            .build()
            .unwrap();
        let o: KeyOptions = toml::from_str(
            "[[devices]]\ndevice = \"fitmirror test keys\"\ngrab = true\ndebounce_ms = 0\nkeys = { KEY_RIGHT = \"next\", KEY_LEFT = \"previous\" }",
        )
        .unwrap();
        let q = Arc::new(ActionQueue::new(8));
        let sel = KeySelector::spawn(&o, Arc::clone(&q)).unwrap();
        // Give udev a moment to create the node and the thread to find it.
        std::thread::sleep(Duration::from_millis(1500));
        let k = |code: KeyCode, v| InputEvent::new(EventType::KEY.0, code.code(), v);
        vd.emit(&[k(KeyCode::KEY_RIGHT, 1)]).unwrap();
        vd.emit(&[k(KeyCode::KEY_RIGHT, 0)]).unwrap();
        vd.emit(&[k(KeyCode::KEY_LEFT, 1)]).unwrap();
        vd.emit(&[k(KeyCode::KEY_LEFT, 0)]).unwrap();
        assert_eq!(
            q.pop_timeout(Duration::from_secs(2)),
            Some(SelectorAction::Next)
        );
        assert_eq!(
            q.pop_timeout(Duration::from_secs(2)),
            Some(SelectorAction::Previous)
        );
        drop(sel);
    }
}
