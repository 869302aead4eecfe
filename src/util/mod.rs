//! The bottom layer: small utilities every other layer may use, naming no
//! other module of the crate. [`files`] reads bounded regular files and
//! publishes whole files atomically; [`error_chain`] prints an error with its
//! sources; [`alloc_count`] counts allocations; [`clock`] is the one
//! `clock_gettime` call; [`rng`] the one seeded generator; [`toml_span`] finds a key's place in TOML text; [`param`] is the typed error of a parameter check (the key and what is wrong);
//! [`output`] holds the `outln!` / `out!` macros of command output; and
//! [`UsageError`] marks "the request is wrong" (exit 1) against "running
//! failed" (exit 2).

pub mod alloc_count;
pub mod clock;
pub mod error_chain;
pub mod files;
pub mod output;
pub mod param;
pub mod rng;
pub mod toml_span;

/// An error that means "the configuration or the request is wrong" (exit 1)
/// rather than "something failed while running" (exit 2). It keeps the
/// error that showed the problem, when there is one, as its source.
#[derive(Debug, thiserror::Error)]
pub enum UsageError {
    /// The request itself is wrong.
    #[error("{0}")]
    Request(String),
    /// `context` (the file or option) is wrong, as `source` found.
    #[error("{context}")]
    Caused {
        context: String,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// An error that is itself the explanation (a configuration error
    /// with its file and line).
    #[error(transparent)]
    Refused(Box<dyn std::error::Error + Send + Sync>),
}

impl UsageError {
    pub fn new(msg: impl Into<String>) -> Self {
        UsageError::Request(msg.into())
    }

    pub fn caused(
        context: impl Into<String>,
        source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        UsageError::Caused {
            context: context.into(),
            source: source.into(),
        }
    }

    pub fn of(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> Self {
        UsageError::Refused(e.into())
    }
}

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
