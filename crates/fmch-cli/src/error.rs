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
