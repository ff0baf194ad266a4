//! `sim-feeder run` end to end through the IPC layer, with this test playing the planner's part
//! as a lockstep participant (`--attach --participants tool`), and the child-process contract
//! checked with stand-in executables that only record their arguments.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Output, Stdio};
use std::time::Duration;

use interfaces::exit;
use pgap_tests::TestDomain;
use pgap_tests::sim::{Scratch, Script, attached_run, write_world};

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_run_that_reaches_the_goal_succeeds_and_writes_its_result_and_picture() {
    let td = TestDomain::new("srok");
    let dir = Scratch::new("ok");
    let csv = write_world(&dir.0);
    let out = dir.0.join("out");
    let (o, r) = attached_run(&td, &csv, 0, &out, Script::Drive, &[]);
    assert_eq!(o.status.code(), Some(0), "{}\n{}", stdout(&o), String::from_utf8_lossy(&o.stderr));
    let line = stdout(&o);
    assert!(line.starts_with("outcome=success family=room seed=0 fov=360 robot=unicycle"), "{line}");
    assert_eq!(r["outcome"], "success");
    assert_eq!(r["scenario_extra"]["note"], "open");
    let final_d = r["final_distance_to_goal_m"].as_f64().unwrap();
    assert!(final_d <= 0.5, "{final_d}");
    let sim_time = r["sim_time_s"].as_f64().unwrap();
    assert!(sim_time > 5.0 && sim_time < 30.0, "{sim_time}");
    let path_len = r["path_length_m"].as_f64().unwrap();
    assert!(path_len > 3.4 && path_len < 4.5, "{path_len}");
    let clearance = r["min_clearance_m"].as_f64().unwrap();
    assert!(clearance > 0.3 && clearance < 0.65, "{clearance}");
    assert!(r["collision"].is_null());
    assert_eq!(r["planner_state"], "navigating");
    let svg = std::fs::read_to_string(out.join("run.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
}

#[test]
fn two_lockstep_runs_through_the_ipc_layer_drive_identical_paths() {
    let dir = Scratch::new("det");
    let csv = write_world(&dir.0);
    let noisy = ["--set", "odometry.linear_noise_std=0.02", "--set", "odometry.angular_noise_std=0.05"];
    let mut results = Vec::new();
    for k in 0..2 {
        let td = TestDomain::new("srdet");
        let out = dir.0.join(format!("out{k}"));
        let (o, r) = attached_run(&td, &csv, 0, &out, Script::Drive, &noisy);
        assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
        results.push(r);
    }
    for key in ["path", "path_length_m", "min_clearance_m", "sim_time_s", "final_pose", "steps"] {
        assert_eq!(results[0][key], results[1][key], "{key} differs between two runs with the same seed");
    }
    assert!(results[0]["path"].as_array().unwrap().len() > 100);
}

#[test]
fn driving_into_a_wall_is_a_collision_with_its_place_and_exit_code_10() {
    let td = TestDomain::new("srcol");
    let dir = Scratch::new("col");
    let csv = write_world(&dir.0);
    let out = dir.0.join("out");
    let (o, r) = attached_run(&td, &csv, 1, &out, Script::Ram, &[]);
    assert_eq!(o.status.code(), Some(i32::from(exit::RUN_COLLISION)), "{}", stdout(&o));
    assert!(stdout(&o).starts_with("outcome=collision"), "{}", stdout(&o));
    // The 0.2 m bumper meets the wall face at x = 4.0.
    let x = r["collision"]["x"].as_f64().unwrap();
    assert!((x - 3.8).abs() < 1e-6, "{x}");
    assert_eq!(r["min_clearance_m"].as_f64(), Some(0.0));
    assert!(std::fs::read_to_string(out.join("run.svg")).unwrap().contains("#c62828"));
}

#[test]
fn an_aborted_goal_ends_the_run_with_exit_code_11() {
    let td = TestDomain::new("srab");
    let dir = Scratch::new("ab");
    let csv = write_world(&dir.0);
    let (o, r) = attached_run(&td, &csv, 0, &dir.0.join("out"), Script::Abort, &[]);
    assert_eq!(o.status.code(), Some(i32::from(exit::RUN_ABORT)), "{}", stdout(&o));
    assert_eq!(r["outcome"], "abort");
    assert_eq!(r["planner_state"], "aborted");
    let t = r["sim_time_s"].as_f64().unwrap();
    assert!((1.0..1.2).contains(&t), "{t}");
}

#[test]
fn a_run_past_its_timeout_ends_with_exit_code_12() {
    let td = TestDomain::new("srto");
    let dir = Scratch::new("to");
    let csv = write_world(&dir.0);
    let (o, r) = attached_run(&td, &csv, 0, &dir.0.join("out"), Script::Idle, &["--timeout", "2"]);
    assert_eq!(o.status.code(), Some(i32::from(exit::RUN_TIMEOUT)), "{}", stdout(&o));
    assert_eq!(r["outcome"], "timeout");
    assert!((r["sim_time_s"].as_f64().unwrap() - 2.0).abs() < 1e-9);
    assert_eq!(r["path_length_m"].as_f64(), Some(0.0));
}

/// Writes an executable stand-in for a daemon that records its arguments and pid, then runs
/// `body` (shell).
fn stand_in(dir: &Path, name: &str, body: &str) {
    let path = dir.join(name);
    let script = format!(
        "#!/bin/sh\necho \"$PGAP_DOMAIN|$PGAP_IPC_ROOT\" > '{d}/{name}.env'\nprintf '%s\\n' \"$@\" > '{d}/{name}.args'\necho $$ > '{d}/{name}.pid'\n{body}\n",
        d = dir.display()
    );
    std::fs::write(&path, script).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

fn pid_alive(dir: &Path, name: &str) -> bool {
    let pid: i32 = std::fs::read_to_string(dir.join(format!("{name}.pid"))).unwrap().trim().parse().unwrap();
    // SAFETY: signal 0 only checks whether the process exists.
    unsafe { libc::kill(pid, 0) == 0 }
}

fn leftovers(domain_name: &str, root: &str) -> Vec<String> {
    let mut found: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(domain_name))
                .collect()
        })
        .unwrap_or_default();
    if Path::new(root).exists() {
        found.push(root.to_owned());
    }
    found
}

#[test]
fn the_children_get_the_documented_arguments_and_a_dying_child_ends_the_run_cleanly() {
    let dir = Scratch::new("kids");
    let csv = write_world(&dir.0);
    let bin = dir.0.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    stand_in(&bin, "driver-shim", "exec sleep 60");
    stand_in(&bin, "planner-service", "sleep 1; echo 'planner failed on purpose' >&2; exit 7");
    let td = TestDomain::new("srkid");
    let out = dir.0.join("out");
    let o = td
        .command("sim-feeder")
        .args(["run", "--family", "room", "--seed", "0", "--robot", "diff-drive"])
        .arg("--scenarios")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .arg("--bin-dir")
        .arg(&bin)
        .args(["--planner-set", "planner.trajectory.sigma=0.4", "--shim-set", "limits.max_linear_velocity=0.3"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    let line = stdout(&o);
    assert!(line.starts_with("outcome=error") && line.contains("planner-service exited"), "{line}");
    let log = std::fs::read_to_string(out.join("planner-service.log")).unwrap();
    assert!(log.contains("planner failed on purpose"));

    let args = |name: &str| std::fs::read_to_string(bin.join(format!("{name}.args"))).unwrap();
    let known = std::fs::canonicalize(dir.0.join("room.yaml")).unwrap();
    assert_eq!(
        args("planner-service"),
        format!(
            "--preset\nnonholonomic\n--set\nclock.mode=\"lockstep\"\n--set\nglobal.known_map=\"{}\"\n--set\n\
             flight_recorder.directory=\"{}\"\n--set\nplanner.trajectory.sigma=0.4\n",
            known.display(),
            out.join("incidents").display()
        )
    );
    assert_eq!(
        args("driver-shim"),
        "--set\nclock.mode=\"lockstep\"\n--set\nbackend.kind=\"sim\"\n--set\nkinematics.wheel_radius=0.035\n--set\n\
         kinematics.track_width=0.23\n--set\nodometry.publish=true\n--set\nodometry.initial_x=1.0\n--set\n\
         odometry.initial_y=3.2\n--set\nodometry.initial_yaw=0.0\n--set\nlimits.max_linear_velocity=0.3\n"
    );
    // Both children ran in the run's private domain, which is gone now, and both were reaped.
    let env = std::fs::read_to_string(bin.join("planner-service.env")).unwrap();
    let (name, root) = env.trim().split_once('|').unwrap();
    assert!(name.starts_with("sf") && name.len() <= 24 && name != td.domain().name(), "{env}");
    assert_eq!(std::fs::read_to_string(bin.join("driver-shim.env")).unwrap(), env);
    assert!(leftovers(name, root).is_empty(), "{:?}", leftovers(name, root));
    assert!(!pid_alive(&bin, "driver-shim"), "driver-shim was not stopped");
}

#[test]
fn ctrl_c_stops_the_children_and_removes_the_domain() {
    let dir = Scratch::new("int");
    let csv = write_world(&dir.0);
    let bin = dir.0.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    // A planner that never joins the lockstep: the runner waits for it until interrupted.
    stand_in(&bin, "planner-service", "exec sleep 60");
    let td = TestDomain::new("srint");
    let out = dir.0.join("out");
    let mut child = td
        .command("sim-feeder")
        .args(["run", "--family", "room", "--seed", "0", "--robot", "holonomic"])
        .arg("--scenarios")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .arg("--bin-dir")
        .arg(&bin)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let env = pgap_tests::eventually(Duration::from_secs(30), || {
        std::fs::read_to_string(bin.join("planner-service.env")).ok()
    })
    .expect("planner-service was started");
    let (name, root) = env.trim().split_once('|').map(|(a, b)| (a.to_owned(), b.to_owned())).unwrap();
    assert!(pgap_tests::eventually(Duration::from_secs(30), || Path::new(&root).exists().then_some(())).is_some());
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: sends SIGINT to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status =
        pgap_tests::eventually(Duration::from_secs(20), || child.try_wait().unwrap()).expect("the runner stopped");
    assert_eq!(status.code(), Some(1));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["outcome"], "error");
    assert!(r["error"].as_str().unwrap().contains("interrupted"), "{r}");
    assert_eq!(std::fs::read_to_string(bin.join("planner-service.args")).unwrap().lines().nth(1), Some("holonomic"));
    assert!(leftovers(&name, &root).is_empty(), "{:?}", leftovers(&name, &root));
    assert!(!pid_alive(&bin, "planner-service"), "planner-service was not stopped");
}

#[test]
fn bad_input_is_a_clear_error_before_anything_starts() {
    let dir = Scratch::new("bad");
    let csv = write_world(&dir.0);
    let td = TestDomain::new("srbad");
    let run = |args: &[&str]| {
        let o = td.command("sim-feeder").arg("run").arg("--scenarios").arg(&csv).args(args).output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let config_error = Some(i32::from(exit::CONFIG));
    let (code, err) = run(&["--family", "room", "--seed", "9"]);
    assert_eq!(code, config_error);
    assert!(err.contains("no scenario") && err.contains("scenarios.csv"), "{err}");
    let (code, err) = run(&["--family", "room", "--seed", "0", "--fov", "20"]);
    assert_eq!(code, config_error);
    assert!(err.contains("lidar.fov_deg"), "{err}");
    let (code, err) = run(&["--family", "room", "--seed", "0", "--set", "base.substep=3"]);
    assert_eq!(code, config_error);
    assert!(err.contains("--set base.substep=3") && err.contains("substep"), "{err}");
    // A usage error is not a configuration error.
    let (code, err) = run(&["--family", "room", "--seed", "abc"]);
    assert_eq!(code, Some(i32::from(exit::USAGE)), "{err}");
    std::fs::write(
        dir.0.join("room.yaml"),
        "image: room.pgm\nresolution: -1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
    )
    .unwrap();
    let (code, err) = run(&["--family", "room", "--seed", "0"]);
    assert_eq!(code, config_error);
    assert!(err.contains("room.yaml") && err.contains("resolution"), "{err}");
    let o = td.command("sim-feeder").arg("--print-default-config").output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("wheel_radius = 0.035"));
}
