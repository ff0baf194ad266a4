//! Loading of the daemons' TOML configuration files, with errors that name the file and field.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;
use thiserror::Error;

/// Configuration files larger than this are refused before parsing (a hostile or corrupt file
/// must not exhaust memory).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A configuration file could not be used.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read configuration file '{path}'")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is larger than [`MAX_CONFIG_BYTES`].
    #[error("configuration file '{path}' is larger than the {max} bytes allowed")]
    TooLarge {
        /// The file.
        path: PathBuf,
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
    toml::from_str(text)
        .map_err(|e| ConfigError::Parse { path: path.to_owned(), message: e.to_string().trim_end().to_owned() })
}

/// Reads and parses a TOML file, refusing anything but a regular file and files over
/// [`MAX_CONFIG_BYTES`].
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = match read_text_limited(path, MAX_CONFIG_BYTES) {
        Ok(t) => t,
        Err(LimitedReadError::TooLarge { max }) => return Err(ConfigError::TooLarge { path: path.to_owned(), max }),
        Err(LimitedReadError::Io(source)) => return Err(ConfigError::Read { path: path.to_owned(), source }),
    };
    parse_toml(&text, path)
}

/// A file could not be read by [`read_limited`].
#[derive(Debug, Error)]
pub enum LimitedReadError {
    /// Opening or reading failed, or the path is not a regular file (kind `InvalidInput`).
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The file holds more than the limit.
    #[error("larger than the {max} bytes allowed")]
    TooLarge {
        /// The limit [bytes].
        max: u64,
    },
}

/// Opens `path` for reading if it is a regular file (symbolic links followed). A device, FIFO,
/// socket or directory is refused before it is opened: opening a FIFO blocks until a writer
/// appears, and opening some devices acts (a watchdog starts, a tape rewinds). The opened file is
/// checked again, so a path swapped between the two looks is refused too.
pub fn open_regular(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    check_regular(&std::fs::metadata(path)?)?;
    // O_NONBLOCK: if the path became a FIFO after the first look, the open returns instead of
    // waiting for a writer (and is refused below); regular files ignore the flag.
    let file = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY).open(path)?;
    check_regular(&file.metadata()?)?;
    Ok(file)
}

fn check_regular(meta: &std::fs::Metadata) -> std::io::Result<()> {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_file() {
        return Ok(());
    }
    let kind = if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    };
    Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("is {kind}, not a regular file")))
}

/// Reads a regular file of at most `max` bytes ([`open_regular`]). The limit applies to what is
/// read (at most `max + 1` bytes), not to the size the file system reports, which a file growing
/// while it is read, or one in /proc, misstates.
pub fn read_limited(path: &Path, max: u64) -> Result<Vec<u8>, LimitedReadError> {
    let file = open_regular(path)?;
    let mut bytes = Vec::new();
    file.take(max.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(LimitedReadError::TooLarge { max });
    }
    Ok(bytes)
}

/// [`read_limited`] for UTF-8 text.
pub fn read_text_limited(path: &Path, max: u64) -> Result<String, LimitedReadError> {
    String::from_utf8(read_limited(path, max)?).map_err(|_| {
        LimitedReadError::Io(std::io::Error::new(std::io::ErrorKind::InvalidData, "stream did not contain valid UTF-8"))
    })
}

/// Builds a configuration in layers: `defaults`, then the file (if any), then `KEY=VALUE`
/// overrides such as `planner.sigma=0.4` or `clock.mode="lockstep"` (a value that is not valid
/// TOML is taken as a string). Tables merge key by key; the result is deserialised once, so
/// unknown or mistyped keys in any layer are errors naming the key.
pub fn layered<T: Serialize + DeserializeOwned>(
    defaults: &T,
    file: Option<&Path>,
    overrides: &[String],
) -> Result<T, ConfigError> {
    let origin = file.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("<defaults>"));
    let parse_err = |message: String| ConfigError::Parse { path: origin.clone(), message };
    let mut table = toml::Table::try_from(defaults).map_err(|e| parse_err(e.to_string()))?;
    if let Some(path) = file {
        let from_file: toml::Table = load_toml(path)?;
        merge(&mut table, from_file);
    }
    for o in overrides {
        let (key, value) = o.split_once('=').ok_or_else(|| parse_err(format!("override '{o}' is not KEY=VALUE")))?;
        let key = key.trim();
        let value = value.trim();
        let value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.to_owned())),
            Err(_) => toml::Value::String(value.to_owned()),
        };
        set_path(&mut table, key, value).map_err(|m| parse_err(format!("override '{o}': {m}")))?;
    }
    T::deserialize(table).map_err(|e| parse_err(e.to_string().trim_end().to_owned()))
}

fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

fn set_path(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts = key.split('.').peekable();
    let mut cur = table;
    while let Some(part) = parts.next() {
        if part.is_empty() {
            return Err(format!("'{key}' has an empty component"));
        }
        if parts.peek().is_none() {
            cur.insert(part.to_owned(), value);
            return Ok(());
        }
        let entry = cur.entry(part.to_owned()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(format!("'{part}' in '{key}' is not a table")),
        };
    }
    Err("empty key".into())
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

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Nested {
        rate_hz: f64,
        name: String,
        inner: Inner,
    }

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        sigma: f64,
        bins: u32,
    }

    #[test]
    fn layers_apply_in_order_and_unknown_override_keys_are_errors() {
        let defaults = Nested { rate_hz: 20.0, name: "a".into(), inner: Inner { sigma: 0.3, bins: 512 } };
        let dir = std::env::temp_dir().join(format!("pgap-layered-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.toml");
        std::fs::write(&file, "[inner]\nbins = 256\n").unwrap();
        let c: Nested = layered(
            &defaults,
            Some(&file),
            &["inner.sigma=0.5".into(), "name=robot one".into(), "rate_hz = 10".into()],
        )
        .unwrap();
        assert_eq!(c, Nested { rate_hz: 10.0, name: "robot one".into(), inner: Inner { sigma: 0.5, bins: 256 } });
        let e = layered(&defaults, None, &["inner.sigmaa=1".into()]).unwrap_err().to_string();
        assert!(e.contains("sigmaa"), "{e}");
        let e = layered(&defaults, None, &["inner.bins=\"many\"".into()]).unwrap_err().to_string();
        assert!(e.contains("bins") || e.contains("integer"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pgap-config-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn devices_fifos_and_directories_are_refused_before_reading() {
        let dir = scratch("special");
        let fifo = dir.join("fifo.toml");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // Without a writer, reading a FIFO would block forever; /dev/zero would never end.
        for (path, kind) in
            [(Path::new("/dev/zero"), "character device"), (fifo.as_path(), "FIFO"), (dir.as_path(), "directory")]
        {
            let e = load_toml::<Demo>(path).unwrap_err();
            assert!(matches!(e, ConfigError::Read { .. }), "{e:?}");
            let chain = format!("{:#}", anyhow::Error::new(e));
            assert!(chain.contains(&path.display().to_string()) && chain.contains(kind), "{chain}");
        }
        // A symbolic link to a device is the device.
        let link = dir.join("zero.toml");
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        assert!(matches!(load_toml::<Demo>(&link), Err(ConfigError::Read { .. })));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn the_limit_counts_the_bytes_read() {
        let dir = scratch("limit");
        let f = dir.join("f");
        std::fs::write(&f, [b'x'; 10]).unwrap();
        assert_eq!(read_limited(&f, 10).unwrap().len(), 10);
        assert!(matches!(read_limited(&f, 9), Err(LimitedReadError::TooLarge { max: 9 })));
        // /proc reports size 0 for files that hold more.
        let status = Path::new("/proc/self/status");
        assert_eq!(std::fs::metadata(status).unwrap().len(), 0);
        assert!(matches!(read_limited(status, 8), Err(LimitedReadError::TooLarge { max: 8 })));
        assert!(read_limited(status, 1 << 20).unwrap().len() > 8);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn missing_files_are_a_clear_error() {
        let e = load_toml::<Demo>(Path::new("/nonexistent/pgap.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/pgap.toml"));
    }
}
