//! Configuration errors of the daemons, through their command lines: every problem of a file is
//! reported, each with its line and column and field, a bad `--set` is named by its argument,
//! and `--print-default-config` prints the selected preset.

use std::process::Output;

use interfaces::exit;
use pgap_tests::sim::Scratch;
use pgap_tests::{TestDomain, repo_root};
use planner_service::config::ServiceConfig;
use planner_service::pg::Preset;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Each daemon with a file of three different errors: an unknown key, a value of the wrong type
/// and one out of range, on lines 2, 4 and 6.
#[test]
fn a_file_with_three_errors_reports_all_three_with_line_and_column() {
    let td = TestDomain::new("cfgerr");
    let dir = Scratch::new("cfgerr");
    let cases: [(&str, &[&str], &str, [&str; 3]); 3] = [
        (
            "planner-service",
            &[],
            "rate_hz = 20.0\nspeed = 1\n[navigation]\nmax_goal_age = \"old\"\n[planner.egocircle]\n  bins = 8\n",
            [
                "2:1: speed: unknown field",
                "4:1: navigation.max_goal_age: invalid type",
                "6:3: planner.egocircle.bins = 8",
            ],
        ),
        (
            "driver-shim",
            &[],
            "rate_hz = 100.0\nwheels = 2\n[limits]\nmax_linear_velocity = true\n[watchdog]\ncmd_timeout = 0.0\n",
            [
                "2:1: wheels: unknown field",
                "4:1: limits.max_linear_velocity: invalid type",
                "6:1: watchdog.cmd_timeout = 0",
            ],
        ),
        (
            "sim-feeder",
            &["serve", "--map", "worlds/sector.yaml"],
            "[lidar]\nbeems = 10\n[base]\nsubsteps = \"many\"\n[run]\ntimeout_s = -1.0\n",
            ["2:1: lidar.beems: unknown field", "4:1: base.substeps: invalid type", "6:1: run.timeout_s = -1"],
        ),
    ];
    for (bin, args, text, expected) in cases {
        let file = dir.0.join(format!("{bin}.toml"));
        std::fs::write(&file, text).unwrap();
        let o = td
            .command(bin)
            .args(args)
            .arg("--check-config")
            .arg("--config")
            .arg(&file)
            .current_dir(repo_root())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(i32::from(exit::CONFIG)), "{bin}: {}", stderr(&o));
        let err = stderr(&o);
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 4, "{bin}: a heading and one line per problem: {err}");
        assert!(lines[0].contains("3 problems"), "{bin}: {err}");
        for (line, want) in lines[1..].iter().zip(expected) {
            assert!(line.contains(&format!("{}:{want}", file.display())), "{bin}: {line:?} should contain {want:?}");
        }
    }
}

#[test]
fn a_bad_override_is_named_by_its_argument_not_the_defaults() {
    let td = TestDomain::new("cfgset");
    // The key the old --planner-arg example used: planner-service has no `pg` section.
    let o = td.command("planner-service").args(["--check-config", "--set", "pg.sigma=0.4"]).output().unwrap();
    assert_eq!(o.status.code(), Some(i32::from(exit::CONFIG)));
    let err = stderr(&o);
    assert!(err.contains("--set pg.sigma=0.4: pg.sigma: unknown field `pg`"), "{err}");
    assert!(!err.contains("<defaults>"), "{err}");
    // A run passes a bad --planner-set to the planner, whose error reaches the run's result.
    let dir = Scratch::new("cfgset");
    let o = td
        .command("sim-feeder")
        .args([
            "run",
            "--scenarios",
            "worlds/scenarios.csv",
            "--family",
            "sector",
            "--seed",
            "0",
            "--robot",
            "unicycle",
        ])
        .args(["--planner-set", "planner.trajectory.sigma=-1"])
        .arg("--out")
        .arg(dir.0.join("out"))
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(i32::from(exit::FAILURE)), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.0.join("out/planner-service.log")).unwrap();
    assert!(log.contains("--set planner.trajectory.sigma=-1: planner.trajectory.sigma = -1"), "{log}");
}

#[test]
fn print_default_config_prints_the_presets_values() {
    let td = TestDomain::new("cfgpre");
    for (preset, name) in [(Preset::Nonholonomic, "nonholonomic"), (Preset::Holonomic, "holonomic")] {
        let o = td.command("planner-service").args(["--print-default-config", "--preset", name]).output().unwrap();
        assert!(o.status.success());
        let text = String::from_utf8(o.stdout).unwrap();
        assert!(text.contains("# "), "the printed file keeps its comments");
        let printed: ServiceConfig = toml::from_str(&text).unwrap();
        assert_eq!(printed, ServiceConfig::preset(preset), "{name}");
    }
}
