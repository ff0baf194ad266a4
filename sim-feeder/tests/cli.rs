//! The sim-feeder command line: configuration checking and its error messages.
//!
//! Also makes `cargo test`/`cargo nextest run --workspace` build the sim-feeder binary, which the
//! integration tests of the `tests` package spawn.

use std::path::Path;
use std::process::{Command, Output};

fn sim(args: &[&str]) -> Output {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    Command::new(env!("CARGO_BIN_EXE_sim-feeder")).current_dir(root).args(args).output().unwrap()
}

#[test]
fn the_default_configuration_and_a_bundled_world_pass_check_config() {
    let out = sim(&["serve", "--map", "worlds/sector.yaml", "--start", "-9,6.2,0", "--check-config"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = sim(&["--print-default-config"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("[lidar]"));
}

#[test]
fn a_bad_value_or_a_missing_map_is_one_clear_error_line() {
    for (args, expected) in [
        (
            &[
                "--set",
                "lidar.noise_std=-1",
                "serve",
                "--map",
                "worlds/sector.yaml",
                "--start",
                "0,0,0",
                "--check-config",
            ][..],
            "lidar.noise_std",
        ),
        (&["serve", "--map", "no-such-map.yaml", "--start", "0,0,0", "--check-config"][..], "no-such-map.yaml"),
    ] {
        let out = sim(args);
        // Configuration errors (the map is named by the configuration): interfaces::exit::CONFIG.
        assert_eq!(out.status.code(), Some(3), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("sim-feeder: error: ") && err.contains(expected), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}
