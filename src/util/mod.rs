//! The bottom layer: small utilities every other layer may use, naming no
//! other module of the crate. [`files`] reads bounded regular files and
//! publishes whole files atomically; [`error_chain`] prints an error with its
//! sources; [`alloc_count`] counts allocations; [`clock`] is the one
//! `clock_gettime` call; [`rng`] the one seeded generator; [`toml_span`] finds a key's place in TOML text;
//! [`output`] holds the `outln!` / `out!` macros of command output; and
//! [`UsageError`] marks "the request is wrong" (exit 1) against "running
//! failed" (exit 2).

pub mod alloc_count;
pub mod clock;
pub mod error_chain;
pub mod files;
pub mod output;
pub mod rng;
pub mod toml_span;

/// An error that means "the configuration or the request is wrong" (exit 1)
/// rather than "something failed while running" (exit 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Parses `WxH` (the studio's and the evaluation's `--size`).
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("--size `{s}`: expected WxH"))?;
    match (w.parse::<u32>(), h.parse::<u32>()) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(format!("--size `{s}`: expected WxH with whole numbers")),
    }
}
