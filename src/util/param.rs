//! The error every parameter table's `validate` returns: which key is wrong
//! and what is wrong with it.
//!
//! The key is dotted and relative to the table the parameters are read from
//! (`mls.grid_px` inside `[render]`, `buttons.1.line` inside
//! `[selector.gpio]`); a table that holds another one prefixes the key with
//! [`ParamError::within`], and the configuration prefixes the section, so the
//! technician reads `render.mls.grid_px: ...` at the key's line. The message
//! is complete on its own (it names the key too), for callers that show it
//! without a file.

use std::fmt;

/// A parameter out of range or inconsistent with another one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamError {
    /// Dotted key relative to the validated table; empty: the table itself.
    pub key: String,
    /// What is wrong, naming the key.
    pub msg: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, msg: impl Into<String>) -> Self {
        ParamError {
            key: key.into(),
            msg: msg.into(),
        }
    }

    /// The same problem seen from the table that holds this one as `table`.
    pub fn within(mut self, table: &str) -> Self {
        self.key = if self.key.is_empty() {
            table.to_string()
        } else {
            format!("{table}.{}", self.key)
        };
        self
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.msg)
    }
}

impl std::error::Error for ParamError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn within_prefixes_the_key_and_keeps_the_message() {
        let e = ParamError::new("grid_px", "grid_px = 1: must be 2..=64").within("mls");
        assert_eq!(e.key, "mls.grid_px");
        assert_eq!(e.to_string(), "grid_px = 1: must be 2..=64");
        assert_eq!(
            ParamError::new("", "bad").within("extrinsics").key,
            "extrinsics"
        );
    }
}
