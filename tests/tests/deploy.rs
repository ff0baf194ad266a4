//! The deployment files in `deploy/` stay usable: every example configuration passes its daemon's
//! `--check-config`, and the systemd units keep the settings the stack depends on (iceoryx2's
//! shared memory kept across restarts, real-time limits that cover the configured priorities,
//! the configuration files they name existing as examples).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use pgap_tests::{bin, repo_root};

fn deploy(rel: &str) -> PathBuf {
    repo_root().join("deploy").join(rel)
}

/// `[Section]` → key → values (a key may repeat), comments and blank lines dropped.
type Unit = BTreeMap<String, BTreeMap<String, Vec<String>>>;

fn parse_unit(path: &Path) -> Unit {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut unit = Unit::new();
    let mut section = String::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_owned();
            continue;
        }
        let (key, value) =
            line.split_once('=').unwrap_or_else(|| panic!("{}:{}: not `key=value`: {line}", path.display(), n + 1));
        assert!(!section.is_empty(), "{}:{}: key outside a section", path.display(), n + 1);
        unit.entry(section.clone())
            .or_default()
            .entry(key.trim().to_owned())
            .or_default()
            .push(value.trim().to_owned());
    }
    unit
}

fn value<'a>(unit: &'a Unit, section: &str, key: &str) -> Option<&'a str> {
    unit.get(section)?.get(key)?.last().map(String::as_str)
}

fn fifo_priority(config: &Path) -> i64 {
    let text = std::fs::read_to_string(config).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    doc["realtime"]["fifo_priority"].as_integer().expect("realtime.fifo_priority set")
}

fn check(cmd: &mut Command) {
    let out = cmd.output().expect("spawn");
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn example_configurations_pass_check_config() {
    check(
        Command::new(bin("planner-service"))
            .args(["--check-config", "--config"])
            .arg(deploy("config/planner-service.toml")),
    );
    check(Command::new(bin("driver-shim")).args(["--check-config", "--config"]).arg(deploy("config/driver-shim.toml")));
    check(
        Command::new(bin("sim-feeder"))
            .args(["serve", "--check-config", "--config"])
            .arg(deploy("config/sim-feeder.toml"))
            .arg("--map")
            .arg(repo_root().join("worlds/sector.yaml"))
            .args(["--start", "0,0,0"]),
    );
}

#[test]
fn units_keep_what_the_stack_depends_on() {
    for (unit_file, binary, config) in [
        ("pgap-planner.service", "planner-service", Some("planner-service.toml")),
        ("pgap-driver-shim.service", "driver-shim", Some("driver-shim.toml")),
        ("pgap-sim-feeder.service", "sim-feeder", None),
    ] {
        let unit = parse_unit(&deploy(&format!("systemd/{unit_file}")));
        let s = |key| value(&unit, "Service", key);
        // A stopped or restarted process must not take the shared memory of the others with it.
        assert_eq!(s("RemoveIPC"), Some("no"), "{unit_file}: RemoveIPC");
        assert_eq!(s("RuntimeDirectory"), Some("pgap"), "{unit_file}: RuntimeDirectory");
        assert_eq!(s("RuntimeDirectoryPreserve"), Some("yes"), "{unit_file}");
        assert_eq!(s("User"), Some("pgap"), "{unit_file}: runs as the pgap user, not root");
        assert!(s("Restart").is_some_and(|r| r != "no"), "{unit_file}: Restart");
        assert_eq!(value(&unit, "Unit", "PartOf"), Some("pgap.target"), "{unit_file}");
        assert_eq!(value(&unit, "Install", "WantedBy"), Some("pgap.target"), "{unit_file}");
        // systemd waits for READY=1 and restarts a daemon whose cycle stops feeding the watchdog;
        // only the main process may notify (a child's message is ignored).
        assert_eq!(s("Type"), Some("notify"), "{unit_file}: Type");
        assert_eq!(s("NotifyAccess"), Some("main"), "{unit_file}: NotifyAccess");
        let watchdog = s("WatchdogSec").unwrap_or_else(|| panic!("{unit_file}: WatchdogSec"));
        assert!(watchdog.ends_with('s') && watchdog.trim_end_matches('s').parse::<f64>().is_ok_and(|w| w > 0.0));
        // Where the package installs the binaries (Debian policy: /usr/bin).
        let exec = s("ExecStart").unwrap();
        assert!(exec.starts_with(&format!("/usr/bin/{binary} ")), "{unit_file}: ExecStart runs {binary}: {exec}");
        if let Some(config) = config {
            assert!(exec.contains(&format!("--config /etc/pgap/{config}")), "{unit_file}: {exec}");
            let example = deploy(&format!("config/{config}"));
            let check = s("ExecStartPre").unwrap_or_default();
            assert!(check.contains("--check-config"), "{unit_file}: config checked before start");
            // The real-time priority the configuration asks for must be allowed by the unit.
            let allowed: i64 = s("LimitRTPRIO").expect("LimitRTPRIO").parse().unwrap();
            assert!(fifo_priority(&example) <= allowed, "{unit_file}: LimitRTPRIO {allowed}");
            assert_eq!(s("LimitMEMLOCK"), Some("infinity"), "{unit_file}: memory can be locked");
        }
    }
    let target = parse_unit(&deploy("systemd/pgap.target"));
    let wants = value(&target, "Unit", "Wants").unwrap();
    assert!(wants.contains("pgap-planner.service") && wants.contains("pgap-driver-shim.service"));
}

/// `systemd-analyze verify` reports unknown keys and unparsable values only as warnings, so the
/// test fails on any message about the units (messages about the host, e.g. in a container, are
/// not the units' fault). The units are copied with their binaries pointed at this build.
#[test]
fn units_pass_systemd_analyze_verify() {
    let Ok(out) = Command::new("systemd-analyze").arg("--version").output() else {
        eprintln!("systemd-analyze not installed: skipped");
        return;
    };
    assert!(out.status.success());
    let dir = std::env::temp_dir().join(format!("pgap-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bin_dir = format!("{}/", pgap_tests::bin_dir().display());
    let mut units = Vec::new();
    for entry in std::fs::read_dir(deploy("systemd")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap().replace("/usr/bin/", &bin_dir);
        let copy = dir.join(path.file_name().unwrap());
        std::fs::write(&copy, text).unwrap();
        units.push(copy);
    }
    let out = Command::new("systemd-analyze").args(["verify", "--man=no"]).args(&units).output();
    std::fs::remove_dir_all(&dir).ok();
    let out = out.unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let about_units: Vec<&str> =
        text.lines().filter(|l| l.contains(&*dir.to_string_lossy()) || l.contains("pgap")).collect();
    assert!(about_units.is_empty(), "systemd-analyze verify: {text}");
}
