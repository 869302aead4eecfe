//! `fitmirror status`: what the running daemon is doing, from its status
//! file ([`crate::kiosk::status`]).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::kiosk::recent::unix_ms_now;
use crate::kiosk::status::{DEFAULT_STATUS_FILE, Report, Verdict, human_duration, read_report};
use crate::util::UsageError;

/// Arguments of `fitmirror status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// Print the report as one JSON object (verdict, age, the daemon's document).
    #[arg(long)]
    pub json: bool,
    /// Configuration whose `[status] path` names the file
    /// (default: /etc/fitmirror/fitmirror.toml when it exists).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The status file itself (overrides --config).
    #[arg(long)]
    pub file: Option<PathBuf>,
}

/// The status file the arguments name: `--file`, else the configuration's
/// `[status] path`, else the default. Reads only the configuration's
/// `[status]` table (no validation, no garment folder: fast, and it works
/// with a configuration the daemon would refuse).
fn status_path(a: &StatusArgs) -> anyhow::Result<PathBuf> {
    if let Some(f) = &a.file {
        return Ok(f.clone());
    }
    let (cfg, explicit) = match &a.config {
        Some(c) => (c.clone(), true),
        None => (PathBuf::from(crate::kiosk::daemon::DEFAULT_CONFIG), false),
    };
    #[derive(Deserialize, Default)]
    #[serde(default)]
    struct Only {
        status: crate::config::raw::StatusSection,
    }
    let text = match crate::util::files::read_regular_text(&cfg, crate::config::MAX_CONFIG_BYTES) {
        Ok(t) => t,
        Err(_) if !explicit => return Ok(PathBuf::from(DEFAULT_STATUS_FILE)),
        Err(e) => {
            return Err(UsageError::caused(format!("{}: cannot read", cfg.display()), e).into());
        }
    };
    // Unknown tables are fine here: only [status] matters.
    let only: Only = toml::from_str(&text).map_err(|e| {
        UsageError::new(format!(
            "{}: {}",
            cfg.display(),
            e.message().trim().replace('\n', "; ")
        ))
    })?;
    let p = only.status.path;
    Ok(if p.is_relative() {
        cfg.parent().unwrap_or(Path::new("")).join(p)
    } else {
        p
    })
}

/// `fitmirror status`.
pub fn run(a: &StatusArgs) -> anyhow::Result<()> {
    let path = status_path(a)?;
    let r = read_report(&path, unix_ms_now());
    if a.json {
        let text = serde_json::to_string_pretty(&r)?;
        crate::outln!("{text}");
    } else {
        print_human(&r);
    }
    match r.problem {
        Some(p) if r.verdict != Verdict::Running => Err(anyhow::anyhow!(p)),
        _ => Ok(()),
    }
}

fn print_human(r: &Report) {
    let Some(s) = &r.daemon else {
        return;
    };
    let verdict = match r.verdict {
        Verdict::Running => "running",
        Verdict::Stale => "NOT UPDATING",
        Verdict::Stopped => "stopped",
        Verdict::Missing | Verdict::Invalid => "unknown",
    };
    crate::outln!(
        "fitmirror {} (pid {}): {verdict}, up {}",
        s.version,
        s.pid,
        human_duration(s.uptime_s)
    );
    crate::outln!(
        "  state:    {} for {}",
        s.state,
        human_duration(s.state_for_s)
    );
    crate::outln!(
        "  garment:  {} ({}), {} offered",
        s.garment_display_name,
        s.garment,
        s.garments
    );
    crate::outln!(
        "  fps:      {:.1}, frame p50 {:.2} ms, p99 {:.2} ms",
        s.fps,
        s.frame_p50_ms,
        s.frame_p99_ms
    );
    for d in &s.devices {
        crate::outln!(
            "  {:<9} {} ({} failures, {} reopens, {} frames dropped)",
            format!("{}:", d.name),
            d.state,
            d.failures,
            d.reopens,
            d.dropped_frames
        );
    }
    crate::outln!(
        "  sessions: {}, frames shown {}",
        s.sessions,
        s.frames_total
    );
    if s.errors.is_empty() {
        crate::outln!("  recent problems: none");
    } else {
        crate::outln!("  recent problems (newest last):");
        let now = r.age_s.unwrap_or(0.0) * 1000.0 + s.written_unix_ms as f64;
        for e in &s.errors {
            let ago = (now - e.unix_ms as f64) / 1000.0;
            crate::outln!(
                "    {} ago  {:<5}  {}",
                human_duration(ago),
                e.level,
                e.message
            );
        }
    }
    if let Some(age) = r.age_s {
        crate::outln!(
            "  status file {} written {:.1} s ago",
            r.file.display(),
            age
        );
    }
}
