//! Loading of the daemons' TOML configuration files, with errors that name the file and field.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use thiserror::Error;

/// Configuration files larger than this are refused before parsing (a hostile or corrupt file
/// must not exhaust memory).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A configuration file could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration file '{path}': {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_CONFIG_BYTES`].
    #[error("configuration file '{path}' is {size} bytes, more than the {max} allowed")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size [bytes].
        size: u64,
        /// The limit [bytes].
        max: u64,
    },
    /// The TOML is malformed or has unknown or mistyped fields (the message names them).
    #[error("configuration file '{path}': {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, with line, column and field.
        message: String,
    },
    /// A value is out of range or inconsistent with another (the message names the field).
    #[error("configuration file '{path}': {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Which field, what it is, what it must be.
        message: String,
    },
}

/// Parses TOML text into `T` (unknown fields are errors if `T` denies them).
pub fn parse_toml<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: path.to_owned(),
        message: e.to_string().trim_end().to_owned(),
    })
}

/// Reads and parses a TOML file, refusing files over [`MAX_CONFIG_BYTES`].
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let read = |source| ConfigError::Read { path: path.to_owned(), source };
    let size = std::fs::metadata(path).map_err(read)?.len();
    if size > MAX_CONFIG_BYTES {
        return Err(ConfigError::TooLarge { path: path.to_owned(), size, max: MAX_CONFIG_BYTES });
    }
    let text = std::fs::read_to_string(path).map_err(read)?;
    parse_toml(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Demo {
        #[allow(dead_code)]
        rate_hz: f64,
    }

    #[test]
    fn parse_errors_name_the_file_and_the_field() {
        let e = parse_toml::<Demo>("rate_hz = \"fast\"", Path::new("demo.toml")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("demo.toml") && msg.contains("rate_hz"), "{msg}");
        let e = parse_toml::<Demo>("rate_hz = 1.0\nspeed = 2", Path::new("demo.toml")).unwrap_err();
        assert!(e.to_string().contains("speed"), "{e}");
    }

    #[test]
    fn missing_files_are_a_clear_error() {
        let e = load_toml::<Demo>(Path::new("/nonexistent/pgap.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/pgap.toml"));
    }
}
