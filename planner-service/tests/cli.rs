//! The planner-service command line: configuration checking and error messages.

use std::process::Command;

fn planner() -> Command {
    Command::new(env!("CARGO_BIN_EXE_planner-service"))
}

#[test]
fn print_default_config_is_a_valid_configuration_file() {
    let out = planner().arg("--print-default-config").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("[planner.gaps]") && text.contains("[m]"));
    let dir = std::env::temp_dir().join(format!("pgap-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("planner.toml");
    std::fs::write(&file, &text).unwrap();
    let out = planner().arg("--check-config").arg("--config").arg(&file).output().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("configuration OK"));
}

#[test]
fn check_config_names_the_bad_field_and_fails() {
    for (set, field) in [
        ("planner.egocircle.bins=8", "planner.egocircle.bins"),
        ("planner.projection.r_min=1.5", "planner.projection.r_min"),
        ("planner.gaps.sigma=1", "sigma"),
        ("rate_hz=\"fast\"", "rate_hz"),
        ("global.known_map=\"/nonexistent/map.yaml\"", "/nonexistent/map.yaml"),
    ] {
        let out = planner().args(["--check-config", "--set", set]).output().unwrap();
        assert!(!out.status.success(), "{set} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(field), "{set}: {err}");
    }
}

#[test]
fn the_known_maps_of_the_benchmark_load() {
    let worlds = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
    for m in ["office_known.yaml", "campus_known.yaml", "dense_known.yaml", "sector_known.yaml"] {
        let out = planner()
            .arg("--check-config")
            .arg("--set")
            .arg(format!("global.known_map=\"{}\"", worlds.join(m).display()))
            .output()
            .unwrap();
        assert!(out.status.success(), "{m}: {}", String::from_utf8_lossy(&out.stderr));
    }
}
