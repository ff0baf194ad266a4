//! A campaign split into slices (`sim-feeder bench --shard K/N`) and put back together
//! (`sim-feeder bench merge`) gives what the unsharded bench gives, with the real processes.
//! Everything a lockstep run determines (outcomes, simulated times, paths, candidate counts) must
//! agree run for run; wall-clock figures and measured compute times differ between any two
//! executions and are left out of the comparison.

use std::path::Path;

use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;

/// Runs `sim-feeder bench` on short unicycle runs of Sector 0 at the fields of view `fov` into
/// `out`, with `extra` arguments.
fn bench(td: &TestDomain, out: &Path, fov: &str, extra: &[&str]) -> std::process::Output {
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    td.command("sim-feeder")
        .args(["bench", "--family", "sector", "--seeds", "0", "--fov", fov, "--robot", "unicycle"])
        .args(["--timeout", "8", "--jobs", "1"])
        .args(extra)
        .arg("--scenarios")
        .arg(&scenarios)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// `runs.csv` without the columns a repetition may change (wall times, compute times).
fn deterministic_columns(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let rows: Vec<Vec<String>> = text.lines().map(|l| l.split(',').map(str::to_owned).collect()).collect();
    let keep: Vec<usize> =
        (0..rows[0].len()).filter(|&i| !rows[0][i].contains("wall") && !rows[0][i].contains("_us_")).collect();
    rows.iter().map(|r| keep.iter().map(|&i| r[i].clone()).collect()).collect()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn ok(o: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    stdout
}

#[test]
fn two_slices_merged_give_the_unsharded_benchs_runs_and_figures() {
    let td = TestDomain::new("sbshard");
    let dir = Scratch::new("bench-shard");
    let (whole, s1, s2, merged) = (dir.0.join("whole"), dir.0.join("s1"), dir.0.join("s2"), dir.0.join("merged"));
    const FOV: &str = "60,180,360";
    assert!(ok(&bench(&td, &whole, FOV, &[])).contains("runs=3 "));
    assert!(ok(&bench(&td, &s1, FOV, &["--shard", "1/2"])).contains("runs=2 "), "runs 0 and 2");
    assert!(ok(&bench(&td, &s2, FOV, &["--shard", "2/2"])).contains("runs=1 "), "run 1");
    assert_eq!(json(&whole.join("shard.json"))["shard"], serde_json::json!({ "index": 1, "count": 1 }));

    // A slice alone is not the campaign, nor is it with a slice of another selection (here the
    // empty second half of a one-run selection).
    let merge_fails = |dirs: &[&Path], why: &str| {
        let o =
            td.command("sim-feeder").args(["bench", "merge"]).args(dirs).arg("--out").arg(&merged).output().unwrap();
        assert_eq!(o.status.code(), Some(i32::from(interfaces::exit::CONFIG)), "{o:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(why), "{o:?}");
    };
    merge_fails(&[&s1], "shard 2/2 is missing");
    let foreign = dir.0.join("foreign");
    assert!(ok(&bench(&td, &foreign, "60", &["--shard", "2/2"])).contains("runs=0 "));
    merge_fails(&[&s1, &foreign], "another campaign");
    let o = bench(&td, &foreign, "60", &["--shard", "3/2"]);
    assert_eq!(o.status.code(), Some(i32::from(interfaces::exit::CONFIG)));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard '3/2'"), "{o:?}");

    // The slices in any order.
    let o =
        td.command("sim-feeder").args(["bench", "merge"]).arg(&s2).arg(&s1).arg("--out").arg(&merged).output().unwrap();
    assert!(ok(&o).contains("runs=3 "));
    assert_eq!(deterministic_columns(&merged), deterministic_columns(&whole));
    for r in deterministic_columns(&merged).iter().skip(1) {
        let run_dir = r.iter().find(|c| c.starts_with("runs/")).expect("a run_dir column");
        assert!(merged.join(run_dir).join("result.json").is_file(), "{run_dir} copied into the merged campaign");
    }
    let (a, b) = (json(&merged.join("summary.json")), json(&whole.join("summary.json")));
    for key in [
        "runs",
        "success",
        "collision",
        "abort",
        "timeout",
        "off_goal",
        "error",
        "sim_s",
        "success_ci95",
        "candidate_cycles",
    ] {
        assert_eq!(a[key], b[key], "summary {key}");
    }
    for group in ["per_fov", "per_family", "per_robot", "per_variant"] {
        for (k, g) in b[group].as_object().unwrap() {
            assert_eq!(a[group][k]["success"], g["success"], "{group} {k}");
            assert_eq!(a[group][k]["runs"], g["runs"], "{group} {k}");
        }
    }
    assert_eq!((a["planned"].clone(), a["not_run"].clone(), a["jobs"].clone()), (3.into(), 0.into(), 2.into()));
    let report = std::fs::read_to_string(merged.join("report.md")).unwrap();
    assert!(report.contains("# Benchmark report"), "{report}");
}
