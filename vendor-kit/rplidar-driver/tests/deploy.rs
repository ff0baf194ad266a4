//! The deployment files of the driver stay usable: the example configuration passes
//! `--check-config`, a bad one fails naming the field, and the systemd unit keeps what the stack
//! depends on (the stack's user for the owner-only domain root, iceoryx2's shared memory kept,
//! the configuration checked before start, started before the planner).

use std::path::PathBuf;
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn driver() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pgap-rplidar"))
}

#[test]
fn the_example_configuration_passes_check_config_and_a_bad_value_is_named() {
    let out =
        driver().args(["--check-config", "--config"]).arg(repo().join("deploy/config/rplidar.toml")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let effective = String::from_utf8_lossy(&out.stdout);
    assert!(effective.contains("configuration OK") && effective.contains("360 beams"), "{effective}");
    let out = driver().args(["--check-config", "--set", "scan.range_max=0.1"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("scan.range_max"));
    let out = driver().args(["--check-config", "--set", "device.bogus=1"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bogus"));
    // The printed defaults are generated from the declarations: they are the built-in
    // defaults, a valid file, and the example differs from them only in path and mount.
    let out = driver().arg("--print-default-config").output().unwrap();
    let printed: rplidar_driver::config::DriverConfig = toml::from_str(&String::from_utf8_lossy(&out.stdout)).unwrap();
    assert_eq!(printed, rplidar_driver::config::DriverConfig::default());
    assert!(String::from_utf8_lossy(&out.stdout).contains("\nrange_min = 0.15\n"));
}

#[test]
fn the_unit_runs_as_the_stack_user_before_the_planner() {
    let text = std::fs::read_to_string(repo().join("deploy/systemd/pgap-rplidar.service")).unwrap();
    let has = |line: &str| text.lines().any(|l| l.trim() == line);
    for line in [
        "User=pgap",
        "Group=pgap",
        "SupplementaryGroups=dialout",
        "RemoveIPC=no",
        "RuntimeDirectory=pgap",
        "RuntimeDirectoryPreserve=yes",
        "UMask=0077",
        "Before=pgap-planner.service",
        "PartOf=pgap.target",
        "WantedBy=pgap.target",
        // Where the pgap package installs it; READY=1 once pgap/scan is open.
        "ExecStartPre=/usr/bin/pgap-rplidar --check-config --config /etc/pgap/rplidar.toml",
        "ExecStart=/usr/bin/pgap-rplidar --config /etc/pgap/rplidar.toml",
        "Type=notify",
        "NotifyAccess=main",
    ] {
        assert!(has(line), "pgap-rplidar.service lacks `{line}`");
    }
}
