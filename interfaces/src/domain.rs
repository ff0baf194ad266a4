//! Domains: which processes see each other.
//!
//! A domain is an iceoryx2 prefix (for shared-memory names) plus a root path (for iceoryx2's node
//! and service records). Processes in different domains never interfere, so several robots, or
//! many parallel tests, share one host, as long as their names differ: shared-memory names carry
//! the prefix, not the root. The domain comes from, in order: the environment
//! (`PGAP_DOMAIN`, `PGAP_IPC_ROOT`), the process's configuration file, the defaults.

use std::path::{Path, PathBuf};

use crate::error::IpcError;

/// Environment variable naming the domain (overrides configuration).
pub const ENV_DOMAIN: &str = "PGAP_DOMAIN";
/// Environment variable giving the root directory (overrides configuration).
pub const ENV_ROOT: &str = "PGAP_IPC_ROOT";
/// Default domain name.
pub const DEFAULT_DOMAIN: &str = "pgap";

crate::config_section! {
    /// The `[ipc]` section shared by every daemon's configuration file. The name and root have
    /// no numeric range: [`Domain::new`] checks them once the environment has had its say.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct IpcConfig {
        /// Domain name: letters, digits, `-` and `_`, at most 24 characters. Processes talk only
        /// within one domain. The environment variable `PGAP_DOMAIN` overrides it.
        pub domain: String = DEFAULT_DOMAIN.to_owned(), any;
        /// Directory for iceoryx2's records of this domain, created with mode 0700. Unset:
        /// `$XDG_RUNTIME_DIR/pgap/<domain>` when that variable is set, else `/run/pgap/<domain>`
        /// (systemd's `RuntimeDirectory=pgap`); never under /tmp, whose cleaners would delete
        /// the records of a running daemon. At most 56 bytes for domain "pgap" (`max_root_len`).
        /// `PGAP_IPC_ROOT` overrides it.
        pub root_path: Option<PathBuf> = None, any;
    }
}

/// A resolved domain.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
    root: PathBuf,
}

/// Longest path iceoryx2 0.10 handles (the capacity of its `Path`; longer ones panic inside it).
pub const MAX_PATH_BYTES: usize = 255;
/// Longest unix socket path: `sun_path` holds 108 bytes, one of them the terminating NUL.
pub const MAX_SOCKET_PATH_BYTES: usize = 107;
/// Digits of iceoryx2's 128-bit ids (nodes, ports, event listeners) in names, at most.
const ID_DIGITS: usize = 39;
/// Hex digits of iceoryx2's service hashes in names.
const HASH_DIGITS: usize = 40;

/// Length of the longest file path iceoryx2 0.10 creates below a root of `root_len` bytes for
/// a prefix of `prefix_len` bytes: a node's record of a service it uses,
/// `<root>/nodes/<node id>/<prefix><service hash>.service_tag`.
pub const fn longest_file_path(root_len: usize, prefix_len: usize) -> usize {
    root_len + "/nodes/".len() + ID_DIGITS + "/".len() + prefix_len + HASH_DIGITS + ".service_tag".len()
}

/// Length of the longest unix socket path: an event listener (the lockstep clock's),
/// `<root>/<prefix><listener id>.event`.
pub const fn longest_socket_path(root_len: usize, prefix_len: usize) -> usize {
    root_len + "/".len() + prefix_len + ID_DIGITS + ".event".len()
}

/// Longest root \[bytes\] a domain named `name` can have (the socket path is the tighter bound).
pub fn max_root_len(name: &str) -> usize {
    let prefix = name.len() + 1;
    let by_socket = MAX_SOCKET_PATH_BYTES.saturating_sub(longest_socket_path(0, prefix));
    let by_path = MAX_PATH_BYTES.saturating_sub(longest_file_path(0, prefix));
    by_socket.min(by_path)
}

impl Domain {
    /// A domain with an explicit name and root directory. The root must be absolute, in UTF-8
    /// without the characters iceoryx2 refuses, and short enough for every name iceoryx2 creates
    /// below it (see [`max_root_len`]); `.` components and repeated `/` are dropped.
    pub fn new(name: &str, root: impl Into<PathBuf>) -> Result<Self, IpcError> {
        validate_name(name)?;
        let root = root.into();
        if !root.is_absolute() {
            return Err(IpcError::Domain(format!("root path '{}' must be absolute", root.display())));
        }
        let root: PathBuf = root.components().collect();
        let Some(text) = root.to_str() else {
            return Err(IpcError::Domain(format!("root path '{}' is not valid UTF-8", root.display())));
        };
        if let Some(c) = text.chars().find(|c| c.is_control() || matches!(c, '<' | '>' | '"' | '|' | '?' | '*')) {
            return Err(IpcError::Domain(format!("root path '{}' contains {c:?}, which iceoryx2 refuses", text)));
        }
        let max = max_root_len(name);
        if text.len() > max {
            return Err(IpcError::Domain(format!(
                "root path '{text}' is {} bytes; with domain '{name}' at most {max} fit: iceoryx2 creates unix \
                 sockets <root>/<domain>_<id>.event (at most {MAX_SOCKET_PATH_BYTES} bytes) and files up to \
                 <root>/nodes/<id>/<domain>_<hash>.service_tag (at most {MAX_PATH_BYTES} bytes)",
                text.len()
            )));
        }
        Ok(Self { name: name.to_owned(), root })
    }

    /// Checks, without creating anything, that the root can be used as start-up will: it is a
    /// directory this process may write, or the nearest existing ancestor is one (start-up
    /// creates the rest). A root that is a regular file, or lies below one, is an error.
    pub fn check_root(&self) -> Result<(), IpcError> {
        let bad = |m: String| Err(IpcError::Domain(format!("root path '{}' {m}", self.root.display())));
        let mut dir = self.root.as_path();
        loop {
            match std::fs::metadata(dir) {
                Ok(m) if m.is_dir() => break,
                Ok(_) if dir == self.root => return bad("exists and is not a directory".into()),
                Ok(_) => return bad(format!("cannot be created: '{}' is not a directory", dir.display())),
                // ENOTDIR: an ancestor is a file; the walk up finds it.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound || e.raw_os_error() == Some(libc::ENOTDIR) => {
                    match dir.parent() {
                        Some(p) => dir = p,
                        None => return bad("has no existing ancestor".into()),
                    }
                }
                Err(e) => return bad(format!("cannot be inspected at '{}': {e}", dir.display())),
            }
        }
        let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())
            .map_err(|_| IpcError::Domain(format!("root path '{}' contains a NUL byte", self.root.display())))?;
        // SAFETY: a valid NUL-terminated path; access() only reads it.
        if unsafe { libc::access(c.as_ptr(), libc::W_OK | libc::X_OK) } != 0 {
            let what = if dir == self.root {
                "is".to_owned()
            } else {
                format!("would be created in '{}', which is", dir.display())
            };
            return bad(format!("{what} not writable by this user ({})", std::io::Error::last_os_error()));
        }
        Ok(())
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

/// Where a private, short-lived domain (one simulated run, one test) puts its root: `/dev/shm`
/// when that is a writable directory (memory, where iceoryx2 keeps the domain's shared memory
/// anyway), else the temporary directory.
///
/// Every process joining a domain creates, syncs and at its exit deletes iceoryx2's small
/// records below the root, a few per service it opens. On a disk file system (an ext4 `/tmp`)
/// that is inode allocation and journal work: a quarter of the kernel time of a bench of short
/// simulated runs, most of it while processes start and stop, some of it on the CPU of the run
/// beside them. A daemon's own domain stays where [`IpcConfig::root_path`] says.
pub fn scratch_base() -> PathBuf {
    let shm = Path::new("/dev/shm");
    // SAFETY: a valid NUL-terminated path; access() only reads it.
    let writable = || unsafe { libc::access(c"/dev/shm".as_ptr(), libc::W_OK | libc::X_OK) == 0 };
    if shm.is_dir() && writable() { shm.to_path_buf() } else { std::env::temp_dir() }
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
        for rel in ["relative/dir", "", "./x", "../x"] {
            let err = Domain::new("pgap", rel).unwrap_err();
            assert!(err.to_string().contains("absolute"), "{rel:?}: {err}");
        }
    }

    #[test]
    fn private_domains_go_to_memory_when_they_can() {
        let base = scratch_base();
        let d = Domain::new("pgap", base.join("pgap-scratch-check")).unwrap();
        d.check_root().unwrap();
        // SAFETY: a valid NUL-terminated path; access() only reads it.
        let shm_usable = Path::new("/dev/shm").is_dir()
            && unsafe { libc::access(c"/dev/shm".as_ptr(), libc::W_OK | libc::X_OK) == 0 };
        assert_eq!(base == Path::new("/dev/shm"), shm_usable, "{}", base.display());
        if !shm_usable {
            assert_eq!(base, std::env::temp_dir());
        }
    }

    #[test]
    fn roots_iceoryx2_cannot_use_are_rejected() {
        for bad in ["/run/a|b", "/run/a*", "/run/a\nb", "/run/a\u{1}"] {
            let err = Domain::new("pgap", bad).unwrap_err().to_string();
            assert!(err.contains("iceoryx2 refuses"), "{bad:?}: {err}");
        }
        let d = Domain::new("pgap", "/run//pgap/./x/").unwrap();
        assert_eq!(d.root(), Path::new("/run/pgap/x"));
    }

    /// An absolute root of exactly `len` bytes below the temporary directory.
    fn root_of_len(tag: &str, len: usize) -> PathBuf {
        let base = std::env::temp_dir().join(format!("pgap-len-{}-{tag}-", std::process::id()));
        let base = base.to_str().unwrap().to_owned();
        assert!(base.len() < len, "temporary directory too long for this test");
        PathBuf::from(format!("{base}{}", "x".repeat(len - base.len())))
    }

    #[test]
    fn roots_longer_than_iceoryx2_names_allow_are_refused_with_the_limit() {
        assert_eq!(MAX_PATH_BYTES, iceoryx2::prelude::Path::max_len());
        // "pgap_" + a 39-digit id + ".event" after "<root>/" must fit in 107 bytes.
        assert_eq!(max_root_len("pgap"), 56);
        assert_eq!(max_root_len("abcdefghijklmnopqrstuvwx"), 36);
        for name in ["pgap", "abcdefghijklmnopqrstuvwx"] {
            let max = max_root_len(name);
            assert!(Domain::new(name, root_of_len("ok", max)).is_ok());
            let err = Domain::new(name, root_of_len("long", max + 1)).unwrap_err().to_string();
            assert!(err.contains(&format!("at most {max} fit")), "{err}");
            // The 165 characters.
            assert!(Domain::new(name, root_of_len("huge", 165)).is_err());
        }
    }

    #[test]
    fn a_domain_at_the_longest_root_creates_every_port_and_the_lockstep_events() {
        use crate::topics;
        let name = "abcdefghijklmnopqrstuvwx";
        let d = Domain::new(name, root_of_len("max", max_root_len(name))).unwrap();
        d.check_root().unwrap();
        {
            let ipc = crate::Ipc::open(&d, "length-test").unwrap();
            macro_rules! both {
                ($($t:expr),*) => {$(
                    let _p = ipc.publisher(&$t).unwrap();
                    let _s = ipc.subscriber(&$t).unwrap();
                )*};
            }
            both!(
                topics::SCAN,
                topics::ODOM,
                topics::CMD_VEL,
                topics::WHEEL_CMD,
                topics::GOAL,
                topics::PLANNER_STATUS,
                topics::TRAJECTORY,
                topics::DRIVE_STATE,
                topics::ESTOP,
                topics::SIM_CLOCK
            );
            for event in [topics::SIM_CLOCK_EVENT, topics::SIM_CLOCK_LATE_EVENT, topics::SIM_ACK_EVENT] {
                let _l = ipc.listener(event).unwrap();
                let _n = ipc.notifier(event).unwrap();
            }
        }
        d.remove_leftovers();
    }

    #[test]
    fn a_root_that_is_a_file_or_lies_below_one_is_refused() {
        let file = std::env::temp_dir().join(format!("pgap-rootfile-{}", std::process::id()));
        std::fs::write(&file, b"not a directory").unwrap();
        let err = Domain::new("pgap", &file).unwrap().check_root().unwrap_err().to_string();
        assert!(err.contains("not a directory"), "{err}");
        let err = Domain::new("pgap", file.join("below")).unwrap().check_root().unwrap_err().to_string();
        assert!(err.contains("not a directory"), "{err}");
        let _ = std::fs::remove_file(&file);
        // Not existing yet, below an existing directory: start-up creates it.
        Domain::new("pgap", std::env::temp_dir().join("pgap-not-yet/a/b")).unwrap().check_root().unwrap();
    }

    #[test]
    fn explicit_config_root_is_used_when_the_environment_is_silent() {
        // The environment of a test process is shared by its threads; only read it here.
        if std::env::var_os(ENV_ROOT).is_some() || std::env::var_os(ENV_DOMAIN).is_some() {
            return;
        }
        let c = IpcConfig { domain: "r2".into(), root_path: Some("/var/lib/r2".into()) };
        let d = DomainArgs::default().resolve_names(&c).unwrap();
        assert_eq!(d.name(), "r2");
        assert_eq!(d.prefix(), "r2_");
        assert_eq!(d.root(), Path::new("/var/lib/r2"));
        let d = DomainArgs::default().resolve_names(&IpcConfig::default()).unwrap();
        assert!(d.root().ends_with("pgap/pgap"));
        assert!(!d.root().starts_with("/tmp"));
    }
}

/// Command-line selection of the domain, shared by the binaries: `--domain` and `--ipc-root`
/// (or `PGAP_DOMAIN`, `PGAP_IPC_ROOT`) override the configuration file.
/// The options are global, so they may follow a subcommand.
#[derive(Debug, Clone, Default, clap::Args)]
#[command(next_help_heading = "IPC domain")]
pub struct DomainArgs {
    /// Domain to join (processes only see others of the same domain) [env: PGAP_DOMAIN]
    #[arg(long, global = true, value_name = "NAME")]
    pub domain: Option<String>,
    /// iceoryx2 root directory of the domain [env: PGAP_IPC_ROOT]
    #[arg(long, global = true, value_name = "DIR")]
    pub ipc_root: Option<PathBuf>,
}

impl DomainArgs {
    /// Resolves flags, then environment, then `config`, then the defaults, and checks the root
    /// as start-up needs it ([`Domain::check_root`]). Every daemon's `--check-config` calls this,
    /// so that a domain that would fail at start fails the check.
    pub fn resolve(&self, config: &IpcConfig) -> Result<Domain, IpcError> {
        let domain = self.resolve_names(config)?;
        domain.check_root()?;
        Ok(domain)
    }

    /// [`Self::resolve`] without looking at the file system.
    pub fn resolve_names(&self, config: &IpcConfig) -> Result<Domain, IpcError> {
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
