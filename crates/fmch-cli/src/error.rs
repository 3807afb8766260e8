//! User errors and the process exit code.
//!
//! Convention for every subcommand: an error caused by what the user typed
//! or supplied (a flag value out of range, an invalid parameter, an
//! unreadable or malformed config file, an output path in a missing
//! directory) is wrapped in [`UserError`] and ends the process with exit
//! code 2, printing one line. Anything else (an I/O failure while writing,
//! a bug) exits with 1. A failed gait is data, never an error: it exits 0.

use std::fmt;

/// An error caused by the user's input; the process exits with code 2.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UserError(pub String);

impl fmt::Display for UserError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UserError {}

/// Wraps a message as a [`UserError`] inside an [`anyhow::Error`].
pub fn user(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UserError(msg.into()))
}

/// The exit code for an error: 2 if any error in its chain is a
/// [`UserError`], 1 otherwise.
pub fn exit_code(err: &anyhow::Error) -> u8 {
    if err.chain().any(|e| e.is::<UserError>()) { 2 } else { 1 }
}

/// The error and its causes on one line, `a: b: c`, leaving out a cause
/// whose text the message before it already ends with (errors that print
/// their source, as `cannot create `x`: No such file or directory`, would
/// otherwise show the OS error twice).
pub fn one_line(err: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if out.ends_with(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cause_already_printed_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory (os error 2)");
        // As `thiserror` builds it for `#[error("cannot create `x`: {source}")]`.
        #[derive(Debug)]
        struct E {
            source: std::io::Error,
        }
        impl std::fmt::Display for E {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                write!(f, "cannot create `x`: {}", self.source)
            }
        }
        impl std::error::Error for E {
            fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
                Some(&self.source)
            }
        }
        let e = anyhow::Error::new(E { source: io }).context("writing `x`");
        assert_eq!(one_line(&e), "writing `x`: cannot create `x`: No such file or directory (os error 2)");
    }
}
