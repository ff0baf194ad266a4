//! Every binary's exit codes (interfaces::exit, the README's table): a usage error, a
//! configuration error and a runtime failure never share a code, and the run outcomes and
//! replay verdicts have their own. The run outcomes of scripted runs are in sim_runner.rs.

use std::process::{Output, Stdio};
use std::time::Duration;

use interfaces::exit;
use pgap_tests::sim::Scratch;
use pgap_tests::{TestDomain, repo_root};

fn code(o: &Output) -> Option<i32> {
    o.status.code()
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const DAEMONS: [&str; 4] = ["planner-service", "driver-shim", "sim-feeder", "pgap-rplidar"];

#[test]
fn the_readme_table_is_the_exit_module() {
    let readme = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    for (c, name) in exit::ALL {
        assert!(readme.contains(&format!("| {c} | `{name}` |")), "README.md lacks the row of {name} ({c})");
    }
}

#[test]
fn usage_errors_exit_2_and_configuration_errors_exit_3_everywhere() {
    let td = TestDomain::new("excode");
    let usage = Some(i32::from(exit::USAGE));
    let config = Some(i32::from(exit::CONFIG));
    for bin in DAEMONS.into_iter().chain(["pgap-topic"]) {
        let o = td.command(bin).arg("--no-such-option").output().unwrap();
        assert_eq!(code(&o), usage, "{bin}: {}", err(&o));
    }
    // The issue's case: a malformed number.
    let o = td
        .command("sim-feeder")
        .args(["run", "--scenarios", "worlds/scenarios.csv", "--family", "sector", "--seed", "abc"])
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert_eq!(code(&o), usage, "{}", err(&o));
    // Bare sim-feeder prints its help, as a usage error.
    let o = td.command("sim-feeder").output().unwrap();
    assert_eq!(code(&o), usage);
    assert!(err(&o).contains("Usage: sim-feeder") && err(&o).contains("Commands:"), "{}", err(&o));

    // An unknown key given with --set, named in the error by the argument.
    for bin in DAEMONS {
        let mut c = td.command(bin);
        if bin == "sim-feeder" {
            c.args(["serve", "--map", "worlds/sector.yaml"]);
        }
        let o = c.args(["--check-config", "--set", "no_such.key=1"]).current_dir(repo_root()).output().unwrap();
        assert_eq!(code(&o), config, "{bin}: {}", err(&o));
        assert!(err(&o).contains("--set no_such.key=1"), "{bin}: {}", err(&o));
    }
    // pgap-topic's configuration is its domain.
    let o = td.command("pgap-topic").args(["--domain", "a/b", "list"]).output().unwrap();
    assert_eq!(code(&o), config, "{}", err(&o));
}

#[test]
fn runtime_failures_exit_1() {
    let mut td = TestDomain::new("exfail");
    // A second driver-shim in one domain would command the same wheels: it refuses to start.
    td.spawn(td.command("driver-shim").stdout(Stdio::null()));
    let ipc = interfaces::Ipc::open(td.domain(), "exit-code-probe").unwrap();
    let state = ipc.subscriber(&interfaces::topics::DRIVE_STATE).unwrap();
    pgap_tests::eventually(Duration::from_secs(20), || (state.drain(|_| {}).unwrap() > 0).then_some(()))
        .expect("the first driver-shim runs");
    let mut second = td.command("driver-shim").stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let status = pgap_tests::eventually(Duration::from_secs(20), || second.try_wait().unwrap());
    if status.is_none() {
        let _ = second.kill();
    }
    let mut text = String::new();
    std::io::Read::read_to_string(&mut second.stderr.take().unwrap(), &mut text).unwrap();
    assert_eq!(status.and_then(|s| s.code()), Some(i32::from(exit::FAILURE)), "{text}");
    assert!(text.contains("refusing to start"), "{text}");
    // pgap-topic: a goal nobody receives (no planner runs).
    let goal = r#"{"stamp_ns":0,"goal_id":1,"x":1.0,"y":0.0,"yaw":0.0,"tolerance":0.5,"command":0,"_reserved":0}"#;
    let o = td.command("pgap-topic").args(["pub", "goal", goal, "--wait-subscriber", "0.2"]).output().unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::FAILURE)), "{}", err(&o));
    assert!(err(&o).contains("no subscriber of pgap/goal"), "{}", err(&o));
    let o = td.command("planner-service").args(["replay", "/nonexistent/run.pgaplog"]).output().unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::FAILURE)), "{}", err(&o));
    assert!(err(&o).contains("cannot open log"), "{}", err(&o));
    // The children cannot be started: the run fails (not a configuration error).
    let dir = Scratch::new("exfail");
    let o = td
        .command("sim-feeder")
        .args(["run", "--scenarios", "worlds/scenarios.csv", "--family", "sector", "--seed", "0"])
        .arg("--out")
        .arg(dir.0.join("out"))
        .arg("--bin-dir")
        .arg(&dir.0)
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::FAILURE)), "{}", err(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("outcome=error"));
}

#[test]
fn a_timed_out_run_and_its_replay_have_their_own_codes() {
    let td = TestDomain::new("exrep");
    let dir = Scratch::new("exrep");
    let log = dir.0.join("run.pgaplog");
    // The real stack, stopped by the run's timeout after 3 simulated seconds.
    let o = td
        .command("sim-feeder")
        .args(["run", "--scenarios", "worlds/scenarios.csv", "--family", "sector", "--seed", "0"])
        .args(["--robot", "unicycle", "--timeout", "3"])
        .arg("--out")
        .arg(dir.0.join("out"))
        .arg("--record")
        .arg(&log)
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::RUN_TIMEOUT)), "{}\n{}", String::from_utf8_lossy(&o.stdout), err(&o));
    let o = td.command("planner-service").arg("replay").arg(&log).output().unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::SUCCESS)), "{}\n{}", String::from_utf8_lossy(&o.stdout), err(&o));
    // Another planner configuration gives other commands.
    let o = td
        .command("planner-service")
        .arg("replay")
        .arg(&log)
        .args(["--set", "planner.limits.max_v_x=0.2"])
        .output()
        .unwrap();
    assert_eq!(code(&o), Some(i32::from(exit::REPLAY_DIVERGED)), "{}\n{}", String::from_utf8_lossy(&o.stdout), err(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("first divergence"));
}
