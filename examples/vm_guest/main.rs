//! The guest side of the VM device tests (`tests/vm/run`): runs inside a
//! qemu guest booted with Debian's kernel, where vivid (camera), vfb
//! (framebuffer), gpio-sim (buttons), uinput (keyboard) and dummy_hcd +
//! gadgetfs (the fake Kinect motor) stand in for the kiosk's hardware.
//!
//! `vm_guest run [--only 1,2,...]` runs scenarios 1-4 and 6 and prints the lines
//! the host parses (see `report.rs`); `vm_guest systemd [--exposure X]`
//! runs scenario 5 inside the systemd guest and ends the VM;
//! `vm_guest prepare-systemd ROOT` writes that guest's daemon config and
//! track into a root file system on the host; `vm_guest prepare-depth REC
//! OUT` turns a studio depth recording into scenario 6's feed files on the
//! host; `vm_guest exit N` ends the
//! VM through qemu's isa-debug-exit device. Each scenario first proves the virtual
//! devices behave as the daemon will need (device checks, always run),
//! then drives the daemon (`fitmirror run`) and asserts on what it did:
//! pixels read back from `/dev/fb0`, lines in its log, the USB requests
//! the fake device saw. When this build's `fitmirror` has no `run`
//! subcommand, the daemon checks are reported as skipped, never passed.
//!
//! Layout: devices in `fb.rs`, `camera.rs`, `gpio.rs`, `keys.rs`,
//! `kinect.rs`, `depthcam.rs`; the daemon process in `daemon.rs`; pure
//! frame logic in `compare.rs`; raw ioctls in `sys.rs`; the scenarios in
//! `scenarios.rs` and `depth.rs` (scenario 6).

mod camera;
mod compare;
mod daemon;
mod depth;
mod depthcam;
mod fb;
mod gpio;
mod keys;
mod kinect;
mod outages;
mod report;
mod scenarios;
mod sys;
mod systemd;
mod track;
mod util;

use std::path::PathBuf;
use std::process::ExitCode;

use report::Verdict;

/// Where the initramfs puts things (`tests/vm/run` packs them there).
pub struct Env {
    /// Scratch folder (tmpfs).
    pub work: PathBuf,
    /// The `fitmirror` binary.
    pub fitmirror: PathBuf,
    /// The fake Kinect motor.
    pub fake_kinect: PathBuf,
    /// Garment databases prepared on the host.
    pub garments: PathBuf,
    /// Why the daemon checks are skipped, when they are.
    pub daemon_missing: Option<String>,
    /// Why the offline render is unavailable, when it is.
    pub render_missing: Option<String>,
    /// The vivid frame (on-screen text off) captured by scenario 1.
    pub camera_frame: Option<compare::RgbFrame>,
}

impl Env {
    /// Garment file stems in the order the daemon offers them (file-name order).
    pub fn garment_names(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.garments)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "garment"))
                    .filter_map(|p| Some(p.file_stem()?.to_string_lossy().into_owned()))
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    /// The reason the garments are absent (written by the host), if any.
    pub fn garments_missing(&self) -> Option<String> {
        if !self.garment_names().is_empty() {
            return None;
        }
        Some(
            std::fs::read_to_string(self.garments.join("PREP-SKIPPED"))
                .map(|s| s.trim().to_owned())
                .unwrap_or_else(|_| format!("no .garment files in {}", self.garments.display())),
        )
    }
}

/// A scenario of the busybox guest.
type ScenarioFn = fn(&mut Env) -> Verdict;

fn run(only: &[u8]) -> u8 {
    let fitmirror = PathBuf::from("/usr/bin/fitmirror");
    let mut env = Env {
        work: PathBuf::from("/tmp/vmt"),
        daemon_missing: daemon::missing_subcommand(&fitmirror, &["run"]),
        render_missing: daemon::missing_subcommand(&fitmirror, &["render"]),
        fitmirror,
        fake_kinect: PathBuf::from("/usr/bin/fake_kinect"),
        garments: PathBuf::from("/opt/fitmirror/garments"),
        camera_frame: None,
    };
    if let Err(e) = std::fs::create_dir_all(&env.work) {
        println!("VMT error cannot create {}: {e}", env.work.display());
        return 255;
    }
    match &env.daemon_missing {
        Some(r) => println!("VMT note daemon checks skipped: {r}"),
        None => println!(
            "VMT note daemon present; garments: {:?}",
            env.garment_names()
        ),
    }
    let mut failed = 0u8;
    let all: [(u8, ScenarioFn); 5] = [
        (1, scenarios::capture_to_screen),
        (2, scenarios::buttons),
        (3, outages::kinect_motor),
        (4, outages::camera_loss),
        (6, depth::depth_to_skeleton),
    ];
    for (id, f) in all {
        if !only.is_empty() && !only.contains(&id) {
            continue;
        }
        if f(&mut env) == Verdict::Fail {
            failed = failed.saturating_add(1);
        }
    }
    println!("VMT done failed={failed}");
    failed
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("run") => {
            let only: Vec<u8> = match args.iter().position(|a| a == "--only") {
                Some(i) => args
                    .get(i + 1)
                    .map(|l| l.split(',').filter_map(|x| x.trim().parse().ok()).collect())
                    .unwrap_or_default(),
                None => Vec::new(),
            };
            ExitCode::from(run(&only).min(1))
        }
        Some("systemd") => {
            let exposure = args
                .iter()
                .position(|a| a == "--exposure")
                .and_then(|i| args.get(i + 1))
                .and_then(|x| x.parse().ok());
            let failed = u8::from(systemd::scenario(exposure) == Verdict::Fail);
            println!("VMT done failed={failed}");
            let e = sys::debug_exit(failed);
            eprintln!("vm_guest: exit: {e}");
            ExitCode::from(2)
        }
        Some("prepare-systemd") => match args.get(1) {
            Some(root) => match scenarios::prepare_systemd_root(std::path::Path::new(root)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("vm_guest: prepare-systemd: {}", report::error_chain(&e));
                    ExitCode::from(2)
                }
            },
            None => {
                eprintln!("usage: vm_guest prepare-systemd ROOT");
                ExitCode::from(2)
            }
        },
        Some("prepare-depth") => match (args.get(1), args.get(2)) {
            (Some(rec), Some(out)) => {
                match depthcam::prepare(std::path::Path::new(rec), std::path::Path::new(out)) {
                    Ok(n) => {
                        println!("{n} depth frames in {out}");
                        ExitCode::SUCCESS
                    }
                    Err(e) => {
                        eprintln!("vm_guest: prepare-depth: {}", report::error_chain(&e));
                        ExitCode::from(2)
                    }
                }
            }
            _ => {
                eprintln!("usage: vm_guest prepare-depth RECORDING OUT");
                ExitCode::from(2)
            }
        },
        Some("exit") => {
            let code: u8 = args.get(1).and_then(|c| c.parse().ok()).unwrap_or(255);
            let e = sys::debug_exit(code);
            eprintln!("vm_guest: exit: {e}");
            ExitCode::from(2)
        }
        _ => {
            eprintln!(
                "usage: vm_guest run [--only 1,2,3,4,6] | systemd [--exposure X] | prepare-systemd ROOT | prepare-depth RECORDING OUT | exit CODE"
            );
            ExitCode::from(2)
        }
    }
}
