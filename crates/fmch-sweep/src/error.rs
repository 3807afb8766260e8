//! Errors of the sweep engine: a refused spec ([`SpecError`]) and a failed
//! run ([`SweepError`]). Both name what went wrong with structured fields.

use std::path::PathBuf;

/// A sweep spec that is refused before any work starts.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The file could not be read.
    #[error("{}: cannot read the sweep spec: {source}", file.display())]
    Read {
        /// The spec file.
        file: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML, has an unknown key or a value of the
    /// wrong type (the message quotes the line and the key).
    #[error("{}: {message}", file.display())]
    Parse {
        /// The spec file.
        file: PathBuf,
        /// The TOML parser's message, with line, column and key.
        message: String,
    },
    /// A key has a value that is well-typed but not allowed.
    #[error("{}: key `{key}`: expected {expected}, found {found}", file.display())]
    Invalid {
        /// The spec file.
        file: PathBuf,
        /// The offending key, as a dotted path (`axis[speed].linspace.num`).
        key: String,
        /// What the key accepts.
        expected: String,
        /// What the file has.
        found: String,
    },
}

impl SpecError {
    /// The offending key, for [`SpecError::Invalid`].
    pub fn key(&self) -> Option<&str> {
        match self {
            SpecError::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// A sweep that could not run (or not finish).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The spec was refused.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A file-system operation failed.
    #[error("cannot {action} `{}`: {source}", path.display())]
    Io {
        /// What was being done ("create the output folder", ...).
        action: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Encoding a part file failed.
    #[error("cannot write Parquet file `{}`: {message}", path.display())]
    Parquet {
        /// The part file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// The output folder holds results of a different spec (or tool
    /// version).
    #[error(
        "`{}` holds results of a different {what} (found {found}, this run has {expected}); \
         pass --fresh to delete them and start over, or use another --out",
        folder.display()
    )]
    SpecChanged {
        /// The result folder.
        folder: PathBuf,
        /// `spec`, `tool version` or `table format`.
        what: &'static str,
        /// The value on disk.
        found: String,
        /// The value of this run.
        expected: String,
    },
    /// Another run holds the folder (or this shard of it).
    #[error(
        "another `fmch sweep` is writing into `{}` ({holder}); wait for it to finish, or use another --out",
        folder.display()
    )]
    Busy {
        /// The result folder.
        folder: PathBuf,
        /// What holds it: `an unsharded run`, `shard 2/4`, `a sharded run`.
        holder: String,
    },
    /// A manifest file could not be parsed.
    #[error("manifest `{}` is not readable: {message}; pass --fresh to start over", path.display())]
    BadManifest {
        /// The manifest.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// A bad `--shard I/N` or `--threads` value.
    #[error("{option}: expected {expected}, found `{found}`")]
    BadOption {
        /// The option.
        option: &'static str,
        /// What it accepts.
        expected: &'static str,
        /// What was given.
        found: String,
    },
    /// The thread pool could not be built.
    #[error("cannot start {threads} worker threads: {message}")]
    ThreadPool {
        /// Requested threads.
        threads: usize,
        /// The pool builder's message.
        message: String,
    },
    /// A bug: the rows do not match the schema.
    #[error("internal error: {0}")]
    Internal(String),
}
