//! Printing an error with its whole source chain (`a: b: c`), as anyhow's
//! `{:#}` does, for the typed errors that are logged without going through
//! anyhow: a skipped garment's "open" must keep its "Permission denied".

use std::fmt;

/// Displays `0` and every error in its `source()` chain, joined by `: `.
pub struct ErrorChain<'a>(pub &'a (dyn std::error::Error + 'a));

impl fmt::Display for ErrorChain<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)?;
        let mut cur = self.0.source();
        while let Some(c) = cur {
            write!(f, ": {c}")?;
            cur = c.source();
        }
        Ok(())
    }
}
