//! Errors of the simulator library. Each names the file or the field at fault.

use std::path::PathBuf;

use interfaces::map::MapError;
use thiserror::Error;

/// Failure of the simulator library.
#[derive(Debug, Error)]
pub enum SimError {
    /// The world map could not be loaded.
    #[error(transparent)]
    Map(#[from] MapError),
    /// A configuration value is out of range or inconsistent (the message names the field).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The scenario file is unreadable, malformed, or lacks the requested scenario.
    #[error("scenario file '{path}': {message}")]
    Scenario {
        /// The CSV file.
        path: PathBuf,
        /// What is wrong, with line and column where one is at fault.
        message: String,
    },
    /// A start pose or goal is not usable (not finite, or the start is inside an obstacle).
    #[error("invalid {what}: {message}")]
    Pose {
        /// "start pose" or "goal".
        what: &'static str,
        /// What is wrong.
        message: String,
    },
    /// A bench selection (seeds, fields of view, families) is malformed or selects nothing.
    #[error("bench selection: {0}")]
    Selection(String),
    /// An output file could not be written.
    #[error("cannot write '{path}': {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}
