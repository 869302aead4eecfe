//! Garment-selector buttons on GPIO lines, through the GPIO character device
//! (`/dev/gpiochipN`) with the `gpiocdev` crate: uAPI v2 line requests with
//! edge detection, the kernel's debounce where the kernel offers it (the
//! v2 uAPI debounces in software in gpiolib when the chip cannot), active-low
//! lines for buttons wired to ground with pull-ups.
//!
//! One background thread per chip waits for edge events, applies the
//! software [`Debouncer`] on top (a second line of defence, and the only one
//! on kernels without v2 debounce), and pushes each press's
//! [`SelectorAction`] into the shared drop-oldest [`ActionQueue`]. A chip
//! that is missing at start or vanishes later is (re)opened with back-off
//! ([`GPIO_REOPEN_INITIAL`] doubling to [`GPIO_REOPEN_MAX`]); the first
//! failure is logged at warn, repeats at debug, the recovery at info.
//!
//! Invariants: the event loop allocates nothing per event (events are read
//! into a stack buffer by gpiocdev, actions are `Copy`); threads end within
//! [`STOP_POLL`] of [`GpioSelector`] being dropped; device errors are logged
//! and retried, never panicked on. Lines are requested as inputs only: this
//! module never drives a GPIO.

use crate::util::param::ParamError;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use gpiocdev::line::{Bias, EdgeDetection, EdgeKind};
use serde::Deserialize;

use super::SelectorAction;
use super::reopen::Reopener;
use super::selector::{
    ActionName, Debouncer, InputEvent, InputThreads, STOP_POLL, serve_reopening,
};
use crate::hw::selector::queue::ActionQueue;

/// First delay before reopening a missing or vanished chip.
pub const GPIO_REOPEN_INITIAL: Duration = Duration::from_millis(250);
/// Longest delay between reopen attempts.
pub const GPIO_REOPEN_MAX: Duration = Duration::from_secs(5);
/// Default debounce period: mechanical push buttons settle within 5-20 ms.
pub const DEFAULT_DEBOUNCE_MS: u32 = 30;
/// Longest debounce period accepted by [`GpioOptions::validate`].
pub const MAX_DEBOUNCE_MS: u32 = 1000;
/// Consumer label shown by `gpioinfo` for our lines.
pub const GPIO_CONSUMER: &str = "fitmirror";

/// Line bias as the configuration writes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BiasName {
    /// Leave the bias as the board configured it (external resistors).
    #[default]
    AsIs,
    PullUp,
    PullDown,
    Disabled,
}

impl BiasName {
    fn to_gpiocdev(self) -> Option<Bias> {
        match self {
            BiasName::AsIs => None,
            BiasName::PullUp => Some(Bias::PullUp),
            BiasName::PullDown => Some(Bias::PullDown),
            BiasName::Disabled => Some(Bias::Disabled),
        }
    }
}

fn default_true() -> bool {
    true
}
fn default_debounce_ms() -> u32 {
    DEFAULT_DEBOUNCE_MS
}

/// One button: a line of a chip and the action a press sends.
/// `chip`, `line` and `action` are required (a button without them is a
/// configuration error, reported with its position by the TOML parser).
#[derive(Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpioButtonConfig {
    /// `/dev/gpiochipN`, `gpiochipN`, or the chip's label (`gpioinfo`
    /// shows it, e.g. `pinctrl-bcm2711`).
    pub chip: String,
    /// Line offset on the chip.
    pub line: u32,
    /// `next`, `previous`, `snapshot` or `select:N`.
    pub action: ActionName,
    /// The button pulls the line to ground when pressed. Default true.
    #[serde(default = "default_true")]
    pub active_low: bool,
    /// Debounce period in ms (kernel and software). Default 30.
    #[serde(default = "default_debounce_ms")]
    pub debounce_ms: u32,
    /// `as-is` (default), `pull-up`, `pull-down` or `disabled`.
    #[serde(default)]
    pub bias: BiasName,
}

/// The GPIO buttons. Config section `[selector.gpio]`, buttons as
/// `[[selector.gpio.buttons]]`. No buttons by default.
#[derive(Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpioOptions {
    pub buttons: Vec<GpioButtonConfig>,
}

impl GpioOptions {
    /// Checks the values; the message names the bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (i, b) in self.buttons.iter().enumerate() {
            if b.chip.trim().is_empty() {
                return Err(ParamError::new(
                    format!("buttons.{i}.chip"),
                    format!("buttons[{i}].chip must not be empty"),
                ));
            }
            if b.debounce_ms > MAX_DEBOUNCE_MS {
                return Err(ParamError::new(
                    format!("buttons.{i}.debounce_ms"),
                    format!("buttons[{i}].debounce_ms must be at most {MAX_DEBOUNCE_MS}"),
                ));
            }
            if let Some(j) = self.buttons[..i]
                .iter()
                .position(|o| o.chip == b.chip && o.line == b.line)
            {
                return Err(ParamError::new(
                    format!("buttons.{i}.line"),
                    format!(
                        "buttons[{i}].line: {} line {} is already buttons[{j}]",
                        b.chip, b.line
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// How a chip is named in the configuration.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ChipSpec {
    Path(PathBuf),
    Label(String),
}

impl ChipSpec {
    /// `/dev/...` and other absolute paths, `gpiochipN` (under `/dev`), or a label.
    pub fn parse(s: &str) -> ChipSpec {
        let s = s.trim();
        if s.starts_with('/') {
            ChipSpec::Path(PathBuf::from(s))
        } else if s
            .strip_prefix("gpiochip")
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        {
            ChipSpec::Path(Path::new("/dev").join(s))
        } else {
            ChipSpec::Label(s.to_string())
        }
    }

    /// The chip's device path now (a label is looked up among present chips).
    pub fn resolve(&self) -> Result<PathBuf, GpioError> {
        match self {
            ChipSpec::Path(p) => Ok(p.clone()),
            ChipSpec::Label(label) => {
                let chips = gpiocdev::chip::chips().map_err(|source| GpioError::Chip {
                    chip: label.clone(),
                    source,
                })?;
                for p in chips {
                    let Ok(c) = gpiocdev::chip::Chip::from_path(&p) else {
                        continue;
                    };
                    if c.info().is_ok_and(|i| i.label == *label) {
                        return Ok(p);
                    }
                }
                Err(GpioError::NoSuchLabel {
                    label: label.clone(),
                })
            }
        }
    }
}

/// Errors of the GPIO boundary.
#[derive(Debug, thiserror::Error)]
pub enum GpioError {
    #[error("gpio configuration: {0}")]
    Config(ParamError),
    #[error("no GPIO chip is labelled {label:?}")]
    NoSuchLabel { label: String },
    #[error("GPIO chip {chip}")]
    Chip {
        chip: String,
        #[source]
        source: gpiocdev::Error,
    },
    #[error("{path}: requesting lines {lines:?} failed")]
    Request {
        path: PathBuf,
        lines: Vec<u32>,
        #[source]
        source: gpiocdev::Error,
    },
    #[error("{path}: reading edge events failed")]
    Events {
        path: PathBuf,
        #[source]
        source: gpiocdev::Error,
    },
    #[error("cannot start the GPIO thread for {chip}")]
    Spawn {
        chip: String,
        #[source]
        source: std::io::Error,
    },
}

/// The running GPIO button threads; dropping it stops and joins them.
pub struct GpioSelector {
    threads: InputThreads,
}

impl GpioSelector {
    /// Starts one thread per chip named in `opts`. Missing chips are not an
    /// error here (they are retried); invalid options are.
    pub fn spawn(opts: &GpioOptions, queue: Arc<ActionQueue>) -> Result<GpioSelector, GpioError> {
        opts.validate().map_err(GpioError::Config)?;
        let mut sel = GpioSelector {
            threads: InputThreads::default(),
        };
        let mut chips: Vec<&str> = opts.buttons.iter().map(|b| b.chip.as_str()).collect();
        chips.sort_unstable();
        chips.dedup();
        for chip in chips {
            let buttons: Vec<GpioButtonConfig> = opts
                .buttons
                .iter()
                .filter(|b| b.chip == chip)
                .cloned()
                .collect();
            let spec = ChipSpec::parse(chip);
            let q = Arc::clone(&queue);
            let name = chip.to_string();
            sel.threads
                .spawn(format!("gpio {chip}"), move |s| {
                    run_chip(&name, &spec, &buttons, &q, s)
                })
                .map_err(|source| GpioError::Spawn {
                    chip: chip.to_string(),
                    source,
                })?;
        }
        Ok(sel)
    }

    /// Threads running (one per chip).
    pub fn thread_count(&self) -> usize {
        self.threads.len()
    }
}

fn request(
    path: &Path,
    buttons: &[GpioButtonConfig],
    kernel_debounce: bool,
) -> Result<gpiocdev::Request, GpioError> {
    let mut b = gpiocdev::Request::builder();
    b.on_chip(path).with_consumer(GPIO_CONSUMER);
    for btn in buttons {
        b.with_line(btn.line)
            .as_input()
            .with_edge_detection(EdgeDetection::BothEdges)
            .with_bias(btn.bias.to_gpiocdev());
        if btn.active_low {
            b.as_active_low();
        } else {
            b.as_active_high();
        }
        if kernel_debounce && btn.debounce_ms > 0 {
            b.with_debounce_period(Duration::from_millis(u64::from(btn.debounce_ms)));
        }
    }
    b.request().map_err(|source| GpioError::Request {
        path: path.to_path_buf(),
        lines: buttons.iter().map(|b| b.line).collect(),
        source,
    })
}

fn open(
    spec: &ChipSpec,
    buttons: &[GpioButtonConfig],
    kernel_debounce: &mut bool,
) -> Result<(PathBuf, gpiocdev::Request), GpioError> {
    let path = spec.resolve()?;
    if *kernel_debounce {
        match request(&path, buttons, true) {
            Ok(r) => return Ok((path, r)),
            Err(with) => match request(&path, buttons, false) {
                Ok(r) => {
                    tracing::info!(chip = %path.display(), error = &with as &dyn std::error::Error,
                        "kernel debounce unavailable; software debounce only");
                    *kernel_debounce = false;
                    return Ok((path, r));
                }
                Err(_) => return Err(with),
            },
        }
    }
    let r = request(&path, buttons, false)?;
    Ok((path, r))
}

/// Waits for edges until stopped (`Ok`) or the request fails (`Err`).
fn serve(
    path: &Path,
    req: &gpiocdev::Request,
    buttons: &[GpioButtonConfig],
    debouncers: &mut [Debouncer],
    queue: &ActionQueue,
    stop: &AtomicBool,
) -> Result<(), GpioError> {
    let ev_err = |source| GpioError::Events {
        path: path.to_path_buf(),
        source,
    };
    while !stop.load(Ordering::Relaxed) {
        if !req.wait_edge_event(STOP_POLL).map_err(ev_err)? {
            continue;
        }
        let ev = req.read_edge_event().map_err(ev_err)?;
        let Some(i) = buttons.iter().position(|b| b.line == ev.offset) else {
            continue;
        };
        let active = ev.kind == EdgeKind::Rising;
        if debouncers[i].accept(active, ev.timestamp_ns) {
            let action: SelectorAction = buttons[i].action.0;
            tracing::debug!(chip = %path.display(), line = ev.offset, ?action, "button press");
            queue.push(action);
        }
    }
    Ok(())
}

fn run_chip(
    name: &str,
    spec: &ChipSpec,
    buttons: &[GpioButtonConfig],
    queue: &ActionQueue,
    stop: &AtomicBool,
) {
    let mut debouncers: Vec<Debouncer> = buttons
        .iter()
        .map(|b| Debouncer::new(Duration::from_millis(u64::from(b.debounce_ms))))
        .collect();
    let mut kernel_debounce = true;
    serve_reopening(
        stop,
        Reopener::new(GPIO_REOPEN_INITIAL, GPIO_REOPEN_MAX),
        || open(spec, buttons, &mut kernel_debounce),
        |(path, req)| serve(path, req, buttons, &mut debouncers, queue, stop),
        |event| match event {
            InputEvent::Opened {
                device: (path, _),
                back,
            } => {
                let lines: Vec<u32> = buttons.iter().map(|b| b.line).collect();
                if back {
                    tracing::info!(chip = %path.display(), ?lines, "GPIO buttons back");
                } else {
                    tracing::info!(chip = %path.display(), ?lines, "GPIO buttons ready");
                }
            }
            InputEvent::Lost(e) => tracing::warn!(
                chip = name,
                error = e as &dyn std::error::Error,
                "GPIO chip lost; reopening"
            ),
            InputEvent::Unavailable { error, still: true } => tracing::debug!(
                chip = name,
                error = error as &dyn std::error::Error,
                "GPIO chip still unavailable"
            ),
            InputEvent::Unavailable {
                error,
                still: false,
            } => tracing::warn!(
                chip = name,
                error = error as &dyn std::error::Error,
                "GPIO chip unavailable; retrying with back-off"
            ),
        },
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chip_names() {
        assert_eq!(
            ChipSpec::parse("/dev/gpiochip2"),
            ChipSpec::Path("/dev/gpiochip2".into())
        );
        assert_eq!(
            ChipSpec::parse("gpiochip0"),
            ChipSpec::Path("/dev/gpiochip0".into())
        );
        assert_eq!(
            ChipSpec::parse("pinctrl-bcm2711"),
            ChipSpec::Label("pinctrl-bcm2711".into())
        );
        assert_eq!(
            ChipSpec::parse("gpiochipX"),
            ChipSpec::Label("gpiochipX".into())
        );
    }

    #[test]
    fn options_from_toml() {
        let o: GpioOptions = toml::from_str(
            r#"
            [[buttons]]
            chip = "gpiochip0"
            line = 17
            action = "next"
            [[buttons]]
            chip = "gpiochip0"
            line = 27
            action = "select:2"
            active_low = false
            debounce_ms = 10
            bias = "pull-down"
            "#,
        )
        .unwrap();
        assert_eq!(o.buttons.len(), 2);
        assert_eq!(o.buttons[0].action.0, SelectorAction::Next);
        assert!(o.buttons[0].active_low);
        assert_eq!(o.buttons[0].debounce_ms, DEFAULT_DEBOUNCE_MS);
        assert_eq!(o.buttons[0].bias, BiasName::AsIs);
        assert_eq!(o.buttons[1].action.0, SelectorAction::Select(1));
        assert_eq!(o.buttons[1].bias, BiasName::PullDown);
        assert!(o.validate().is_ok());
        assert!(GpioOptions::default().buttons.is_empty());
    }

    #[test]
    fn bad_options_name_the_field() {
        let e =
            toml::from_str::<GpioOptions>("[[buttons]]\nchip = \"x\"\nline = 1\naction = \"nxt\"")
                .unwrap_err();
        assert!(e.to_string().contains("unknown action"), "{e}");
        assert!(
            toml::from_str::<GpioOptions>("[[buttons]]\nchip = \"x\"\naction = \"next\"").is_err()
        );
        let mut o: GpioOptions =
            toml::from_str("[[buttons]]\nchip = \"c\"\nline = 1\naction = \"next\"\n[[buttons]]\nchip = \"c\"\nline = 1\naction = \"previous\"").unwrap();
        assert!(o.validate().unwrap_err().msg.starts_with("buttons[1].line"));
        o.buttons.pop();
        o.buttons[0].debounce_ms = 5000;
        assert!(
            o.validate()
                .unwrap_err()
                .msg
                .starts_with("buttons[0].debounce_ms")
        );
    }

    /// Against the kernel's GPIO simulator, as root with the `gpio-sim`
    /// module and configfs mounted: `cargo test --lib gpio -- --ignored`.
    #[test]
    #[ignore = "needs root, configfs and the gpio-sim module"]
    fn gpio_sim_edges_become_actions() {
        use std::fs;
        let root = Path::new("/sys/kernel/config/gpio-sim/fitmirror-test");
        fs::create_dir(root).unwrap();
        fs::create_dir(root.join("bank0")).unwrap();
        fs::write(root.join("bank0/num_lines"), "4").unwrap();
        fs::write(root.join("live"), "1").unwrap();
        let chip = fs::read_to_string(root.join("bank0/chip_name")).unwrap();
        let dev = fs::read_to_string(root.join("dev_name")).unwrap();
        let (chip, dev) = (chip.trim().to_string(), dev.trim().to_string());
        let pull = |line: u32, v: &str| {
            let p = format!("/sys/devices/platform/{dev}/{chip}/sim_gpio{line}/pull");
            fs::write(p, v).unwrap();
            std::thread::sleep(Duration::from_millis(120));
        };
        let o: GpioOptions = toml::from_str(&format!(
            "[[buttons]]\nchip = \"{chip}\"\nline = 1\naction = \"next\"\nactive_low = false\ndebounce_ms = 10\n\
             [[buttons]]\nchip = \"{chip}\"\nline = 2\naction = \"select:3\"\nactive_low = false\ndebounce_ms = 10"
        ))
        .unwrap();
        let q = Arc::new(ActionQueue::new(8));
        let sel = GpioSelector::spawn(&o, Arc::clone(&q)).unwrap();
        std::thread::sleep(Duration::from_millis(500));
        pull(1, "pull-up");
        pull(1, "pull-down");
        pull(2, "pull-up");
        pull(2, "pull-down");
        let got = [
            q.pop_timeout(Duration::from_secs(1)),
            q.pop_timeout(Duration::from_secs(1)),
        ];
        drop(sel);
        fs::write(root.join("live"), "0").unwrap();
        fs::remove_dir(root.join("bank0")).unwrap();
        fs::remove_dir(root).unwrap();
        assert_eq!(
            got,
            [Some(SelectorAction::Next), Some(SelectorAction::Select(2))]
        );
    }

    #[test]
    fn missing_chip_is_retried_and_the_thread_stops_promptly() {
        let q = Arc::new(ActionQueue::new(8));
        let o: GpioOptions = toml::from_str(
            "[[buttons]]\nchip = \"/nonexistent/gpiochip9\"\nline = 1\naction = \"next\"",
        )
        .unwrap();
        let sel = GpioSelector::spawn(&o, Arc::clone(&q)).unwrap();
        assert_eq!(sel.thread_count(), 1);
        std::thread::sleep(Duration::from_millis(50));
        let t = std::time::Instant::now();
        drop(sel);
        assert!(t.elapsed() < Duration::from_secs(2));
        assert!(q.is_empty());
    }
}
