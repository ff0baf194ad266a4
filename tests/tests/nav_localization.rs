//! Map alignment with the real stack (planner-service, driver-shim, sim-feeder in a private
//! domain): with wheel slip the shim's odometry drifts, so a planner that takes the odom frame
//! for the map stops where its odometry says the goal is, away from it (the run's outcome
//! `off_goal`); with the simulator's
//! ground-truth localiser on `pgap/localization` (and the goal sent in the map frame) it
//! reaches the goal. The run with the localiser is recorded and replayed: the planner takes the
//! transforms at the same cycles in the replay, command for command.

use pgap_tests::repo_root;
use pgap_tests::sim::Scratch;

/// 5 % slip: the odometry reads 5 % more travel than driven, about 1 m over the 18 m of the
/// scenario, twice the 0.5 m goal tolerance.
const SLIP: &str = "wheel_feedback.slip=0.05";
/// The scenario takes about 45 s of simulated time with the localiser.
const TIMEOUT_S: &str = "90";

fn run(dir: &std::path::Path, localizer: &str) -> serde_json::Value {
    let out = dir.join(localizer);
    let o = std::process::Command::new(pgap_tests::bin("sim-feeder"))
        .args(["--set", SLIP, "run", "--family", "sector", "--seed", "0", "--robot", "diff-drive"])
        .args(["--timeout", TIMEOUT_S, "--localizer", localizer])
        .arg("--record")
        .arg(dir.join(format!("{localizer}.pgaplog")))
        .arg("--scenarios")
        .arg(repo_root().join("worlds/scenarios.csv"))
        .arg("--out")
        .arg(&out)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let text = std::fs::read_to_string(out.join("result.json"))
        .unwrap_or_else(|e| panic!("no result.json ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn with_drifting_odometry_the_goal_is_missed_without_a_localiser_and_reached_with_one() {
    let dir = Scratch::new("loc");
    let without = run(&dir.0, "none");
    let tolerance = without["goal_tolerance_m"].as_f64().unwrap();
    let missed_by = without["final_distance_to_goal_m"].as_f64().unwrap();
    assert!(missed_by > tolerance, "the drift should leave the robot off the goal: {without}");
    // The planner believes it arrived: its odometry says so. The run ends as such once the robot
    // had time to settle, not by the timeout.
    assert_eq!(without["planner_state"], "goal_reached", "{without}");
    assert_eq!(without["outcome"], "off_goal", "{without}");
    assert!(without["sim_time_s"].as_f64().unwrap() < TIMEOUT_S.parse::<f64>().unwrap() - 10.0, "{without}");

    let with = run(&dir.0, "ground-truth");
    assert_eq!(with["outcome"], "success", "{with}");
    assert!(with["final_distance_to_goal_m"].as_f64().unwrap() <= tolerance, "{with}");
    let log = std::fs::read_to_string(dir.0.join("ground-truth/planner-service.log")).unwrap();
    assert!(log.contains("global planning in the map frame"), "the planner took the transform:\n{log}");

    let o = std::process::Command::new(pgap_tests::bin("planner-service"))
        .arg("replay")
        .arg(dir.0.join("ground-truth.pgaplog"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("reproduced exactly"), "{text}{}", String::from_utf8_lossy(&o.stderr));
}
