//! `sim-feeder bench` with the real processes: both local planners side by side on a bundled
//! world, the aggregate outputs, and a kept log of a failed run that `planner-service replay`
//! reproduces command for command.

use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;

#[test]
fn a_bench_runs_both_planners_aggregates_them_and_keeps_a_replayable_log_of_each_failed_run() {
    let td = TestDomain::new("sbench");
    let dir = Scratch::new("bench");
    let out = dir.0.join("bench");
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    // 12 simulated seconds are too short for the sector scenario: both runs time out, so both
    // are failed runs whose logs are kept.
    let o = td
        .command("sim-feeder")
        .args(["bench", "--family", "sector", "--seeds", "0", "--planner", "potential-gap,dwa", "--timeout", "12"])
        .args(["--keep-failed-logs", "--jobs", "2"])
        .arg("--scenarios")
        .arg(&scenarios)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("runs=2 success=0 collision=0 abort=0 timeout=2 error=0"), "{stdout}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["runs", "success", "collision", "abort", "timeout"] {
        assert!(summary[key].is_u64(), "{key}: {summary}");
    }
    assert_eq!(summary["runs"], 2);
    assert_eq!(summary["timeout"], 2);
    assert!(summary["sim_s"].as_f64().unwrap() >= 24.0, "{summary}");
    assert!(summary["wall_s"].as_f64().unwrap() > 0.0);
    assert!(summary["realtime_factor"].as_f64().unwrap() > 0.0);
    assert!(summary["planner_cycle_us_p50"].as_u64().unwrap() <= summary["planner_cycle_us_p99"].as_u64().unwrap());
    assert!(summary["planner_cycle_us_p99"].as_u64().unwrap() <= summary["planner_cycle_us_max"].as_u64().unwrap());
    assert_eq!(summary["planner_allocs_per_cycle_max"], 0, "a planning cycle allocated: {summary}");
    assert_eq!(summary["per_family"]["sector"]["runs"], 2);
    assert_eq!(summary["per_fov"]["360"]["timeout"], 2);
    assert_eq!(summary["per_planner"]["dwa"]["runs"], 1);

    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in ["family", "seed", "fov", "robot", "planner", "outcome", "sim_time_s", "wall_time_s", "path_len_m"] {
        assert!(header.contains(&col), "{col} missing from {header:?}");
    }
    assert!(header.contains(&"planner_cycle_us_p50") && header.contains(&"planner_cycle_us_p99"));
    assert_eq!(lines.count(), 2);

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| potential-gap |") && report.contains("| dwa |"), "{report}");
    for run in ["potential-gap_diff-drive_fov360_sector_0", "dwa_diff-drive_fov360_sector_0"] {
        assert!(report.contains(&format!("runs/{run}/run.svg")), "the failed run {run} has no picture in the report");
        let log = out.join("runs").join(run).join("run.pgaplog");
        assert!(log.is_file(), "the failed run's log was not kept: {}", log.display());
        assert!(out.join("runs").join(run).join("run.svg").is_file());
        // The kept log reproduces the planner's commands exactly, in-process.
        let r = td.command("planner-service").arg("replay").arg(&log).output().unwrap();
        let text = String::from_utf8_lossy(&r.stdout);
        assert_eq!(r.status.code(), Some(0), "{run}: {text}\n{}", String::from_utf8_lossy(&r.stderr));
        assert!(text.contains("reproduced exactly"), "{text}");
    }
    for plot in ["outcomes_family.svg", "outcomes_robot.svg"] {
        assert!(std::fs::read_to_string(out.join(plot)).unwrap().starts_with("<svg"), "{plot}");
    }
}

#[test]
fn a_bad_selection_is_refused_before_any_run_starts() {
    let td = TestDomain::new("sbbad");
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    for (args, expected) in [
        (&["--family", "forest"][..], "no family 'forest'"),
        (&["--seeds", "5-2"][..], "seeds '5-2'"),
        (&["--fov", "20"][..], "field of view 20"),
    ] {
        let o = td.command("sim-feeder").arg("bench").arg("--scenarios").arg(&scenarios).args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}
