//! `fitmirror doctor`: cameras, framebuffers, GPIO chips, input devices and
//! a Kinect, and whether this user may open them ([`crate::hw::doctor`]).

use std::path::PathBuf;

use crate::hw::doctor::report;
use crate::util::UsageError;

/// Arguments of `fitmirror doctor`.
#[derive(Debug, clap::Args)]
pub struct DoctorArgs {
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also report the devices and files this configuration names.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Runs `fitmirror doctor`, with the devices and files the configuration
/// names when `--config` is given.
pub fn run(args: &DoctorArgs) -> anyhow::Result<()> {
    let paths = match &args.config {
        Some(p) => config_device_paths(&crate::config::Config::load(p).map_err(UsageError::of)?.0),
        None => Vec::new(),
    };
    let r = report(&paths);
    if args.json {
        crate::outln!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        crate::out!("{}", r.to_text());
    }
    Ok(())
}

/// The devices and files a configuration names, for `doctor --config`.
fn config_device_paths(cfg: &crate::config::Config) -> Vec<PathBuf> {
    use crate::config::{CameraKind, DisplayKind, SkeletonKind};
    let r = cfg;
    let mut v = Vec::new();
    match r.camera.source {
        CameraKind::V4l2 => v.push(r.camera.device.clone()),
        CameraKind::Replay => v.push(r.camera.replay_dir.clone()),
        CameraKind::Neutral => {}
    }
    if r.skeleton.source == SkeletonKind::Replay {
        v.push(r.skeleton.replay_track.clone());
    }
    if r.skeleton.source == SkeletonKind::Tracker {
        v.push(if r.skeleton.depth_dir.as_os_str().is_empty() {
            r.skeleton.depth_device.clone()
        } else {
            r.skeleton.depth_dir.clone()
        });
    }
    if r.display.kind == DisplayKind::Fbdev {
        v.push(r.display.device.clone());
    }
    for b in &r.selector.gpio.buttons {
        if b.chip.starts_with('/') {
            v.push(b.chip.clone().into());
        }
    }
    for d in &r.selector.keys.devices {
        if d.device.starts_with('/') {
            v.push(d.device.clone().into());
        }
    }
    v.push(r.garments.dir.clone());
    v.extend(r.garments.files.iter().cloned());
    v
}
