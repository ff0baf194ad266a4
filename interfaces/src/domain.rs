//! Domains: which processes see each other.
//!
//! A domain is an iceoryx2 prefix (for shared-memory names) plus a root path (for iceoryx2's node
//! and service records). Processes in different domains never interfere, so several robots, or
//! many parallel tests, share one host. The domain comes from, in order: the environment
//! (`PGAP_DOMAIN`, `PGAP_IPC_ROOT`), the process's configuration file, the defaults.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::IpcError;

/// Environment variable naming the domain (overrides configuration).
pub const ENV_DOMAIN: &str = "PGAP_DOMAIN";
/// Environment variable giving the root directory (overrides configuration).
pub const ENV_ROOT: &str = "PGAP_IPC_ROOT";
/// Default domain name.
pub const DEFAULT_DOMAIN: &str = "pgap";

/// The `[ipc]` section shared by every daemon's configuration file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Domain name: letters, digits, `-` and `_`, at most 24 characters. Processes talk only within
    /// one domain. Default "pgap"; the environment variable `PGAP_DOMAIN` overrides it.
    pub domain: String,
    /// Directory for iceoryx2's records of this domain, created with mode 0700. Default:
    /// `$XDG_RUNTIME_DIR/pgap/<domain>` when that variable is set, else `/run/pgap/<domain>`
    /// (systemd's `RuntimeDirectory=pgap`); never under /tmp, whose cleaners would delete the
    /// records of a running daemon. `PGAP_IPC_ROOT` overrides it.
    pub root_path: Option<PathBuf>,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self { domain: DEFAULT_DOMAIN.to_owned(), root_path: None }
    }
}

/// A resolved domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
    root: PathBuf,
}

impl Domain {
    /// A domain with an explicit name and root directory.
    pub fn new(name: &str, root: impl Into<PathBuf>) -> Result<Self, IpcError> {
        validate_name(name)?;
        let root = root.into();
        if !root.is_absolute() {
            return Err(IpcError::Domain(format!("root path '{}' must be absolute", root.display())));
        }
        Ok(Self { name: name.to_owned(), root })
    }

    /// Resolves the domain from the environment, then `config`, then the defaults.
    pub fn resolve(config: &IpcConfig) -> Result<Self, IpcError> {
        DomainArgs::default().resolve(config)
    }

    /// The domain name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The iceoryx2 root directory of the domain.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The iceoryx2 prefix of every shared-memory object of the domain.
    pub fn prefix(&self) -> String {
        format!("{}_", self.name)
    }

    /// Removes what iceoryx2 deliberately leaves behind after the last process of the domain has
    /// exited (one small management file per prefix) and the root directory. Only for domains
    /// that are finished, such as a test's; never while a process of the domain runs.
    pub fn remove_leftovers(&self) {
        let prefix = self.prefix();
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

fn default_base() -> PathBuf {
    match std::env::var_os("XDG_RUNTIME_DIR").filter(|v| !v.is_empty()) {
        Some(dir) => PathBuf::from(dir).join("pgap"),
        None => PathBuf::from("/run/pgap"),
    }
}

fn validate_name(name: &str) -> Result<(), IpcError> {
    let ok = !name.is_empty()
        && name.len() <= 24
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(IpcError::Domain(format!("domain name '{name}' must be 1 to 24 letters, digits, '-' or '_'")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_domain_names_are_rejected() {
        for bad in ["", "a/b", "../x", "with space", "0123456789012345678901234"] {
            assert!(Domain::new(bad, "/run/x").is_err(), "{bad:?}");
        }
        assert!(Domain::new("robot-1_a", "/run/x").is_ok());
    }

    #[test]
    fn relative_roots_are_rejected() {
        let err = Domain::new("pgap", "relative/dir").unwrap_err();
        assert!(err.to_string().contains("absolute"));
    }

    #[test]
    fn explicit_config_root_is_used_when_the_environment_is_silent() {
        // The environment of a test process is shared by its threads; only read it here.
        if std::env::var_os(ENV_ROOT).is_some() || std::env::var_os(ENV_DOMAIN).is_some() {
            return;
        }
        let c = IpcConfig { domain: "r2".into(), root_path: Some("/var/lib/r2".into()) };
        let d = Domain::resolve(&c).unwrap();
        assert_eq!(d.name(), "r2");
        assert_eq!(d.prefix(), "r2_");
        assert_eq!(d.root(), Path::new("/var/lib/r2"));
        let d = Domain::resolve(&IpcConfig::default()).unwrap();
        assert!(d.root().ends_with("pgap/pgap"));
        assert!(!d.root().starts_with("/tmp"));
    }
}

/// Command-line selection of the domain, shared by the binaries: `--domain` and `--ipc-root`
/// (or `PGAP_DOMAIN`, `PGAP_IPC_ROOT`) override the configuration file.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct DomainArgs {
    /// Domain to join (processes only see others of the same domain) [env: PGAP_DOMAIN]
    #[arg(long, value_name = "NAME")]
    pub domain: Option<String>,
    /// iceoryx2 root directory of the domain [env: PGAP_IPC_ROOT]
    #[arg(long, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
}

impl DomainArgs {
    /// Resolves flags, then environment, then `config`, then the defaults.
    pub fn resolve(&self, config: &IpcConfig) -> Result<Domain, IpcError> {
        let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let name = self.domain.clone().or_else(|| env(ENV_DOMAIN)).unwrap_or_else(|| config.domain.clone());
        validate_name(&name)?;
        let root = self
            .ipc_root
            .clone()
            .or_else(|| env(ENV_ROOT).map(PathBuf::from))
            .or_else(|| config.root_path.clone())
            .unwrap_or_else(|| default_base().join(&name));
        Domain::new(&name, root)
    }
}
