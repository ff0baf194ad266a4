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
    assert!(stdout.contains("runs=2 success=0 collision=0 abort=0 timeout=2 off_goal=0 error=0"), "{stdout}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in ["runs", "success", "collision", "abort", "timeout", "off_goal"] {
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
        assert_eq!(o.status.code(), Some(i32::from(interfaces::exit::CONFIG)), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}

#[test]
fn variants_run_the_same_scenario_side_by_side_and_report_intervals_and_candidates() {
    let td = TestDomain::new("sbvar");
    let dir = Scratch::new("bench-variants");
    let out = dir.0.join("bench");
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    let o = td
        .command("sim-feeder")
        .args(["bench", "--family", "sector", "--seeds", "0", "--timeout", "8", "--jobs", "2"])
        .args(["--variant", "default", "--variant", "nodirect:planner.gaps.direct_goal=false"])
        .args(["--noise", "realistic"])
        .arg("--scenarios")
        .arg(&scenarios)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("runs=2 "), "{stdout}");

    // Each variant's run has its own directory and its overrides; both get the noise preset.
    let variant_dir = out.join("runs/nodirect_potential-gap_diff-drive_fov360_sector_0");
    let command = std::fs::read_to_string(variant_dir.join("command.txt")).unwrap();
    assert!(command.contains("--planner-set planner.gaps.direct_goal=false"), "{command}");
    assert!(command.contains("--set lidar.dropout=0.005"), "{command}");
    let baseline =
        std::fs::read_to_string(out.join("runs/potential-gap_diff-drive_fov360_sector_0/command.txt")).unwrap();
    assert!(!baseline.contains("direct_goal") && baseline.contains("lidar.noise_std=0.01"), "{baseline}");
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(variant_dir.join("result.json")).unwrap()).unwrap();
    let c = &result["planner"]["candidates"];
    assert!(c["gap"].as_u64().unwrap() + c["kept"].as_u64().unwrap() > 0, "{c}");
    assert_eq!(c["direct"], 0, "the override reached the planner: no direct-goal candidate: {c}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for v in ["default", "nodirect"] {
        let g = &summary["per_variant"][v];
        assert_eq!(g["runs"], 1, "{v}: {summary}");
        // One run: the Wilson interval of 0 of 1 is [0, z^2 / (1 + z^2)] = [0, 0.7935], of 1 of 1
        // [0.2065, 1].
        for rate in ["success_ci95", "collision_ci95"] {
            let ci = g[rate].as_array().unwrap_or_else(|| panic!("{v} {rate}: {g}"));
            let (lo, hi) = (ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap());
            assert!((lo == 0.0 && (hi - 0.7935).abs() < 1e-4) || ((lo - 0.2065).abs() < 1e-4 && hi == 1.0), "{ci:?}");
        }
        let shares = &g["candidate_shares"];
        let sum: f64 = ["gap", "direct", "kept", "none"].iter().map(|k| shares[k].as_f64().unwrap()).sum();
        assert!((sum - 1.0).abs() < 1e-9, "PG cycles are gap, direct, kept or none: {shares}");
        assert_eq!(summary["per_variant_fov"][v]["360"]["runs"], 1);
        assert_eq!(summary["matrix"][format!("potential-gap/{v}")]["diff-drive"]["360"]["runs"], 1);
    }
    assert_eq!(summary["variants"]["nodirect"][0], "planner.gaps.direct_goal=false");
    assert_eq!(summary["per_variant"]["nodirect"]["candidate_cycles"]["direct"], 0);
    assert_eq!(summary["per_variant"]["nodirect"]["candidate_shares"]["on_direct_trajectory"], 0.0);
    for group in ["per_family", "per_fov", "per_robot", "per_planner"] {
        assert!(summary[group].as_object().unwrap().values().all(|g| g["success_ci95"].is_array()), "{group}");
    }

    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    // No cell of these two rows is quoted (no error messages), so a plain split is the CSV.
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "variant").expect("a variant column");
    let variants: Vec<&str> = lines.map(|l| l.split(',').nth(col).unwrap()).collect();
    assert_eq!(variants, ["default", "nodirect"]);

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Per variant"), "{report}");
    assert!(report.contains("### Variant default: the planner's configuration as it is"), "{report}");
    assert!(report.contains("### Variant nodirect: `planner.gaps.direct_goal=false`"), "{report}");
    assert!(report.contains("Variants side by side"), "{report}");
    assert!(report.contains("### potential-gap/nodirect success %"), "{report}");
}

#[test]
fn the_paper_matrix_on_30_scenarios_per_family_is_a_valid_selection() {
    let td = TestDomain::new("sbpaper");
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    let o = td
        .command("sim-feeder")
        .args(["bench", "--paper", "--seeds", "0-9,40-59", "--check-config", "--variant", "a", "--variant", "b:x.y=1"])
        .arg("--scenarios")
        .arg(&scenarios)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    // 4 families x 30 seeds x 3 robots x 7 fields of view x 2 variants.
    assert!(stdout.contains("bench selection is valid: 5040 runs"), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    for bad in ["a/b:x=1", "a,b", "c:d"] {
        let o = td
            .command("sim-feeder")
            .args(["bench", "--check-config", "--variant", bad])
            .arg("--scenarios")
            .arg(&scenarios)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(i32::from(interfaces::exit::CONFIG)), "{bad}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("variant '{bad}'")), "{bad}");
    }
}
