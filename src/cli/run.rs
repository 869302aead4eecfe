//! `fitmirror run`: the kiosk daemon ([`crate::kiosk::daemon`]).

use std::path::PathBuf;

use crate::kiosk::daemon::DEFAULT_CONFIG;

/// Arguments of `fitmirror run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Configuration file.
    #[arg(long, default_value = DEFAULT_CONFIG)]
    pub config: PathBuf,
}

/// Runs the daemon until it is told to stop.
pub fn run(a: &RunArgs) -> anyhow::Result<()> {
    crate::kiosk::daemon::run(&a.config)
}
