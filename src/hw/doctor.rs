//! `fitmirror doctor`: what devices this machine has and whether the
//! running user may open them, for the technician installing a kiosk.
//!
//! Owns: the [`DoctorReport`] (serde-serialisable for `--json`) and its
//! text form. Sections: V4L2 devices with their formats (with the `v4l2`
//! feature; without it the `/dev/video*` nodes and a note that the build
//! lacks V4L2), framebuffers with their modes (sysfs only:
//! `/sys/class/graphics/fb*/{name,modes,bits_per_pixel,virtual_size,stride}`),
//! GPIO chips (`/sys/bus/gpio/devices`, `/dev/gpiochip*`), input devices
//! (`/proc/bus/input/devices`), a Kinect on USB and its model, and the
//! device paths a configuration names.
//!
//! Invariants: read-only: it opens no device (access is checked with
//! `access(2)`), sends no ioctl except the V4L2 queries, and a missing
//! file or directory is an empty section, never an error. The file system
//! roots are parameters ([`Roots`]) so tests run it on a fake tree.

mod sys;

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::capture::VideoDeviceInfo;
use super::kinect_usb::{
    PID_AUDIO, PID_CAMERA, PID_K4W_AUDIO, PID_K4W_CAMERA, PID_MOTOR, VID_MICROSOFT,
};

/// Where the doctor looks: `/sys`, `/proc` and `/dev` on a real machine.
#[derive(Clone, Debug)]
pub struct Roots {
    pub sys: PathBuf,
    pub proc: PathBuf,
    pub dev: PathBuf,
    /// List V4L2 devices and USB devices (off for fake trees).
    pub probe_devices: bool,
}

impl Default for Roots {
    fn default() -> Self {
        Roots {
            sys: PathBuf::from("/sys"),
            proc: PathBuf::from("/proc"),
            dev: PathBuf::from("/dev"),
            probe_devices: true,
        }
    }
}

/// Whether a path exists and the running user may read / write it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Access {
    pub present: bool,
    pub read: bool,
    pub write: bool,
}

impl Access {
    /// Checks `path` with `access(2)`.
    pub fn of(path: &Path) -> Self {
        if std::fs::symlink_metadata(path).is_err() {
            return Access::default();
        }
        let (read, write) = sys::access(path);
        Access {
            present: true,
            read,
            write,
        }
    }

    fn text(self) -> &'static str {
        match (self.present, self.read, self.write) {
            (false, _, _) => "absent",
            (true, true, true) => "read/write ok",
            (true, true, false) => "read only (no write permission)",
            (true, false, true) => "write only (no read permission)",
            (true, false, false) => "no permission",
        }
    }
}

/// A device node and its access.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Node {
    pub path: PathBuf,
    pub access: Access,
}

impl Node {
    fn new(path: PathBuf) -> Self {
        Node {
            access: Access::of(&path),
            path,
        }
    }
}

/// The V4L2 section.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct VideoSection {
    /// Whether this build has V4L2 capture.
    pub v4l2_built: bool,
    /// `/dev/video*` nodes.
    pub nodes: Vec<Node>,
    /// Devices with formats (only with V4L2 in the build).
    pub devices: Vec<VideoDeviceInfo>,
    pub note: Option<String>,
}

/// One framebuffer from sysfs.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Framebuffer {
    pub name: String,
    pub driver: Option<String>,
    pub node: Node,
    pub modes: Vec<String>,
    pub bits_per_pixel: Option<u32>,
    pub virtual_size: Option<(u32, u32)>,
    pub stride: Option<u32>,
}

/// One GPIO chip.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct GpioChip {
    pub name: String,
    pub label: Option<String>,
    pub lines: Option<u32>,
    pub node: Node,
}

/// One input device from `/proc/bus/input/devices`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct InputDevice {
    pub name: String,
    pub phys: Option<String>,
    pub handlers: Vec<String>,
    /// `/dev/input/eventN` nodes of its handlers.
    pub events: Vec<Node>,
}

/// One Kinect-related USB device.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct UsbDevice {
    pub id: String,
    pub role: String,
    pub bus: u8,
    pub address: u8,
    pub node: Node,
}

/// The Kinect section.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct KinectSection {
    pub devices: Vec<UsbDevice>,
    /// Model 1414, model 1473 / Kinect for Windows, or none.
    pub model: String,
    /// Whether the motor/LED can be driven (model 1414 motor present and openable).
    pub motor_usable: bool,
    pub usb_error: Option<String>,
}

/// A path the configuration names.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct ConfigPath {
    pub path: PathBuf,
    pub access: Access,
}

/// Everything the doctor found.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct DoctorReport {
    pub video: VideoSection,
    pub framebuffers: Vec<Framebuffer>,
    pub gpio_chips: Vec<GpioChip>,
    pub input_devices: Vec<InputDevice>,
    pub kinect: KinectSection,
    pub config_paths: Vec<ConfigPath>,
}

/// The report for this machine; `extra_paths` are the devices a
/// configuration names, reported as present or absent.
pub fn report(extra_paths: &[PathBuf]) -> DoctorReport {
    report_with(&Roots::default(), extra_paths)
}

/// The report for the file system under `roots`.
pub fn report_with(roots: &Roots, extra_paths: &[PathBuf]) -> DoctorReport {
    DoctorReport {
        video: video(roots),
        framebuffers: framebuffers(roots),
        gpio_chips: gpio_chips(roots),
        input_devices: input_devices(roots),
        kinect: if roots.probe_devices {
            kinect()
        } else {
            KinectSection {
                model: "not probed".into(),
                ..KinectSection::default()
            }
        },
        config_paths: extra_paths
            .iter()
            .map(|p| ConfigPath {
                path: p.clone(),
                access: Access::of(p),
            })
            .collect(),
    }
}

fn read_trim(path: &Path) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

/// Entries of `dir` whose file name starts with `prefix` and continues
/// with a number, sorted by that number.
fn numbered(dir: &Path, prefix: &str) -> Vec<(u32, String)> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<(u32, String)> = rd
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let n = name.strip_prefix(prefix)?.parse().ok()?;
            Some((n, name))
        })
        .collect();
    v.sort();
    v
}

fn video(roots: &Roots) -> VideoSection {
    let nodes = numbered(&roots.dev, "video")
        .into_iter()
        .map(|(_, n)| Node::new(roots.dev.join(n)))
        .collect();
    let mut s = VideoSection {
        v4l2_built: super::v4l2::BUILT,
        nodes,
        ..VideoSection::default()
    };
    if !super::v4l2::BUILT {
        s.note = Some(
            "this build has no V4L2 capture (rebuild with --features v4l2): formats not listed"
                .into(),
        );
    } else if roots.probe_devices {
        match super::v4l2::list_devices() {
            Ok(d) => s.devices = d,
            Err(e) => s.note = Some(format!("listing V4L2 devices failed: {e}")),
        }
    }
    s
}

fn framebuffers(roots: &Roots) -> Vec<Framebuffer> {
    let class = roots.sys.join("class/graphics");
    numbered(&class, "fb")
        .into_iter()
        .map(|(_, name)| {
            let d = class.join(&name);
            let modes = read_trim(&d.join("modes"))
                .map(|m| {
                    m.lines()
                        .map(|l| l.trim().to_string())
                        .filter(|l| !l.is_empty())
                        .collect()
                })
                .unwrap_or_default();
            let virtual_size = read_trim(&d.join("virtual_size")).and_then(|v| {
                let (w, h) = v.split_once(',')?;
                Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
            });
            Framebuffer {
                driver: read_trim(&d.join("name")),
                node: Node::new(roots.dev.join(&name)),
                modes,
                bits_per_pixel: read_trim(&d.join("bits_per_pixel")).and_then(|v| v.parse().ok()),
                virtual_size,
                stride: read_trim(&d.join("stride")).and_then(|v| v.parse().ok()),
                name,
            }
        })
        .collect()
}

fn gpio_chips(roots: &Roots) -> Vec<GpioChip> {
    let bus = roots.sys.join("bus/gpio/devices");
    let mut names: Vec<(u32, String)> = numbered(&bus, "gpiochip");
    for n in numbered(&roots.dev, "gpiochip") {
        if !names.contains(&n) {
            names.push(n);
        }
    }
    names.sort();
    // The legacy class directory (/sys/class/gpio/gpiochipBASE) carries the
    // label and line count; its `device` link names the chip.
    let legacy: Vec<(PathBuf, PathBuf)> = numbered(&roots.sys.join("class/gpio"), "gpiochip")
        .into_iter()
        .filter_map(|(_, n)| {
            let d = roots.sys.join("class/gpio").join(n);
            let dev = std::fs::canonicalize(d.join("device")).ok()?;
            Some((dev, d))
        })
        .collect();
    names
        .into_iter()
        .map(|(_, name)| {
            let chip_dir = std::fs::canonicalize(bus.join(&name)).ok();
            let attrs = legacy
                .iter()
                .find(|(dev, _)| Some(dev) == chip_dir.as_ref())
                .map(|(_, d)| d.clone());
            let label = attrs
                .as_ref()
                .and_then(|d| read_trim(&d.join("label")))
                .or_else(|| read_trim(&bus.join(&name).join("label")));
            let lines = attrs
                .as_ref()
                .and_then(|d| read_trim(&d.join("ngpio")))
                .and_then(|v| v.parse().ok());
            GpioChip {
                node: Node::new(roots.dev.join(&name)),
                label,
                lines,
                name,
            }
        })
        .collect()
}

/// Parses `/proc/bus/input/devices` (blocks of `X: ...` lines).
pub fn parse_input_devices(text: &str, dev_root: &Path) -> Vec<InputDevice> {
    let mut out = Vec::new();
    for block in text.split("\n\n") {
        let mut name = None;
        let mut phys = None;
        let mut handlers = Vec::new();
        for line in block.lines() {
            if let Some(v) = line.strip_prefix("N: Name=") {
                name = Some(v.trim().trim_matches('"').to_string());
            } else if let Some(v) = line.strip_prefix("P: Phys=") {
                let v = v.trim();
                phys = (!v.is_empty()).then(|| v.to_string());
            } else if let Some(v) = line.strip_prefix("H: Handlers=") {
                handlers = v.split_whitespace().map(str::to_string).collect();
            }
        }
        if let Some(name) = name {
            let events = handlers
                .iter()
                .filter(|h| h.starts_with("event"))
                .map(|h| Node::new(dev_root.join("input").join(h)))
                .collect();
            out.push(InputDevice {
                name,
                phys,
                handlers,
                events,
            });
        }
    }
    out
}

fn input_devices(roots: &Roots) -> Vec<InputDevice> {
    read_trim(&roots.proc.join("bus/input/devices"))
        .map(|t| parse_input_devices(&t, &roots.dev))
        .unwrap_or_default()
}

/// The role of a Microsoft USB id in a Kinect, if it is one.
pub fn kinect_role(pid: u16) -> Option<&'static str> {
    match pid {
        PID_MOTOR => Some("Kinect v1 model 1414 motor/LED/accelerometer"),
        PID_AUDIO => Some("Kinect v1 model 1414 audio"),
        PID_CAMERA => Some("Kinect v1 model 1414 camera"),
        PID_K4W_CAMERA => Some("Kinect model 1473 / for Windows camera"),
        p if PID_K4W_AUDIO.contains(&p) => {
            Some("Kinect model 1473 / for Windows audio (motor, LED: out of scope)")
        }
        _ => None,
    }
}

fn kinect() -> KinectSection {
    use rusb::UsbContext as _;
    let mut s = KinectSection::default();
    let list = rusb::Context::new().and_then(|c| c.devices());
    let list = match list {
        Ok(l) => l,
        Err(e) => {
            if Path::new("/dev/bus/usb").exists() {
                s.usb_error = Some(format!("cannot list USB devices: {e}"));
                s.model = "unknown".into();
            } else {
                s.usb_error = Some(
                    "no /dev/bus/usb: this machine (or container) shows no USB devices".into(),
                );
                s.model = "none".into();
            }
            return s;
        }
    };
    for d in list.iter() {
        let Ok(desc) = d.device_descriptor() else {
            continue;
        };
        if desc.vendor_id() != VID_MICROSOFT {
            continue;
        }
        let Some(role) = kinect_role(desc.product_id()) else {
            continue;
        };
        let node = PathBuf::from(format!(
            "/dev/bus/usb/{:03}/{:03}",
            d.bus_number(),
            d.address()
        ));
        s.devices.push(UsbDevice {
            id: format!("{:04x}:{:04x}", desc.vendor_id(), desc.product_id()),
            role: role.into(),
            bus: d.bus_number(),
            address: d.address(),
            node: Node::new(node),
        });
    }
    let has = |pid: u16| {
        s.devices
            .iter()
            .any(|d| d.id == format!("{VID_MICROSOFT:04x}:{pid:04x}"))
    };
    let k4w = has(PID_K4W_CAMERA) || PID_K4W_AUDIO.iter().any(|&p| has(p));
    s.model = if has(PID_MOTOR) || has(PID_CAMERA) {
        "Kinect v1 model 1414".into()
    } else if k4w {
        "Kinect model 1473 / Kinect for Windows (motor and LED out of scope)".into()
    } else {
        "none".into()
    };
    s.motor_usable = s
        .devices
        .iter()
        .any(|d| d.id.ends_with(&format!("{PID_MOTOR:04x}")) && d.node.access.write);
    s
}

impl DoctorReport {
    /// The human-readable report.
    pub fn to_text(&self) -> String {
        use std::fmt::Write as _;
        let mut o = String::new();
        let node = |n: &Node| format!("{}: {}", n.path.display(), n.access.text());
        let _ = writeln!(o, "V4L2 cameras");
        if let Some(note) = &self.video.note {
            let _ = writeln!(o, "  note: {note}");
        }
        if self.video.nodes.is_empty() {
            let _ = writeln!(o, "  no /dev/video* nodes");
        }
        for n in &self.video.nodes {
            let _ = writeln!(o, "  {}", node(n));
            if let Some(d) = self.video.devices.iter().find(|d| d.path == n.path) {
                let _ = writeln!(
                    o,
                    "    {} ({}, {}){}",
                    d.card,
                    d.driver,
                    d.bus,
                    if d.can_capture {
                        ""
                    } else {
                        " - no streaming capture"
                    }
                );
                for f in &d.formats {
                    let _ = writeln!(
                        o,
                        "    {} {}{}: {}",
                        f.fourcc,
                        f.description,
                        if f.supported {
                            ""
                        } else {
                            " (not read by fitmirror)"
                        },
                        if f.sizes.is_empty() {
                            "sizes unknown".to_string()
                        } else {
                            f.sizes.join(" ")
                        }
                    );
                }
            }
        }
        let _ = writeln!(o, "Framebuffers");
        if self.framebuffers.is_empty() {
            let _ = writeln!(o, "  none in /sys/class/graphics");
        }
        for f in &self.framebuffers {
            let _ = writeln!(
                o,
                "  {} ({}): {}",
                f.name,
                f.driver.as_deref().unwrap_or("?"),
                node(&f.node)
            );
            let _ = writeln!(
                o,
                "    {} bpp, virtual {}, stride {} bytes, modes: {}",
                f.bits_per_pixel.map_or("?".into(), |b| b.to_string()),
                f.virtual_size
                    .map_or("?".into(), |(w, h)| format!("{w}x{h}")),
                f.stride.map_or("?".into(), |s| s.to_string()),
                if f.modes.is_empty() {
                    "none listed".to_string()
                } else {
                    f.modes.join(" ")
                }
            );
        }
        let _ = writeln!(o, "GPIO chips");
        if self.gpio_chips.is_empty() {
            let _ = writeln!(o, "  none");
        }
        for g in &self.gpio_chips {
            let _ = writeln!(
                o,
                "  {} [{}] {} lines: {}",
                g.name,
                g.label.as_deref().unwrap_or("?"),
                g.lines.map_or("?".into(), |l| l.to_string()),
                node(&g.node)
            );
        }
        let _ = writeln!(o, "Input devices");
        if self.input_devices.is_empty() {
            let _ = writeln!(o, "  none in /proc/bus/input/devices");
        }
        for i in &self.input_devices {
            let _ = writeln!(o, "  {} ({})", i.name, i.handlers.join(" "));
            for e in &i.events {
                let _ = writeln!(o, "    {}", node(e));
            }
        }
        let _ = writeln!(o, "Kinect");
        if let Some(e) = &self.kinect.usb_error {
            let _ = writeln!(o, "  {e}");
        }
        let _ = writeln!(o, "  model: {}", self.kinect.model);
        for d in &self.kinect.devices {
            let _ = writeln!(o, "  {} {}: {}", d.id, d.role, node(&d.node));
        }
        if !self.kinect.devices.is_empty() {
            let _ = writeln!(
                o,
                "  motor and LED: {}",
                if self.kinect.motor_usable {
                    "usable"
                } else {
                    "not usable (absent, unsupported model or no write permission)"
                }
            );
        }
        if !self.config_paths.is_empty() {
            let _ = writeln!(o, "Devices named by the configuration");
            for c in &self.config_paths {
                let _ = writeln!(
                    o,
                    "  {}: {}",
                    c.path.display(),
                    if c.access.present {
                        c.access.text()
                    } else {
                        "MISSING"
                    }
                );
            }
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_devices_parse() {
        let text = "I: Bus=0019 Vendor=0000 Product=0001 Version=0000\n\
                    N: Name=\"Power Button\"\n\
                    P: Phys=LNXPWRBN/button/input0\n\
                    H: Handlers=kbd event0 \n\
                    B: EV=3\n\
                    \n\
                    I: Bus=0003\n\
                    N: Name=\"USB Keypad\"\n\
                    P: Phys=\n\
                    H: Handlers=sysrq kbd leds event7\n";
        let d = parse_input_devices(text, Path::new("/nonexistent-dev"));
        assert_eq!(d.len(), 2);
        assert_eq!(d[0].name, "Power Button");
        assert_eq!(d[0].handlers, ["kbd", "event0"]);
        assert_eq!(
            d[0].events[0].path,
            Path::new("/nonexistent-dev/input/event0")
        );
        assert!(!d[0].events[0].access.present);
        assert_eq!(d[1].phys, None);
        assert_eq!(d[1].events.len(), 1);
    }

    #[test]
    fn kinect_roles() {
        assert!(kinect_role(0x02b0).unwrap().contains("1414 motor"));
        assert!(kinect_role(0x02ad).unwrap().contains("audio"));
        assert!(kinect_role(0x02ae).unwrap().contains("camera"));
        assert!(kinect_role(0x02c3).unwrap().contains("1473"));
        assert_eq!(kinect_role(0x0001), None);
    }

    #[test]
    fn access_of_files() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("x");
        assert_eq!(Access::of(&f), Access::default());
        std::fs::write(&f, b"").unwrap();
        let a = Access::of(&f);
        assert!(a.present && a.read);
    }
}
