//! The real three processes (sim-feeder run starting planner-service and driver-shim) navigate a
//! Dense and an Office scenario of the bundled worlds in lockstep, and the planner's own
//! counting allocator sees no allocation in any of its thousands of cycles after warm-up.

use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;

fn run(family: &str, seed: u64) -> serde_json::Value {
    let td = TestDomain::new(family);
    let dir = Scratch::new(family);
    let out = dir.0.join("run");
    let o = td
        .command("sim-feeder")
        .args(["run", "--family", family, "--seed", &seed.to_string(), "--robot", "diff-drive"])
        .arg("--scenarios")
        .arg(pgap_tests::repo_root().join("worlds/scenarios.csv"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let text = std::fs::read_to_string(out.join("result.json"))
        .unwrap_or_else(|e| panic!("no result.json ({e}): {stdout}\n{}", String::from_utf8_lossy(&o.stderr)));
    assert_eq!(o.status.code(), Some(0), "{family} {seed}: {stdout}");
    assert!(out.join("run.svg").is_file());
    serde_json::from_str(&text).unwrap()
}

fn check(r: &serde_json::Value) {
    assert_eq!(r["outcome"], "success", "{}", r["error"]);
    assert!(r["collision"].is_null());
    assert!(r["final_distance_to_goal_m"].as_f64().unwrap() <= 0.5);
    let p = &r["planner"];
    // A 20 Hz planner over more than 50 simulated seconds: well over 1000 cycles, each counted.
    assert!(p["measured_cycles"].as_u64().unwrap() >= 1000, "{p}");
    assert_eq!(p["heap_allocs_after_warmup"], 0, "the planning cycle allocated: {p}");
    assert_eq!(p["cycle_heap_allocs_max"], 0, "{p}");
    assert_eq!(p["cycles_pool_not_loans"], 0, "a planning cycle made a small allocation besides its loans: {p}");
}

#[test]
fn the_stack_reaches_the_goal_in_a_dense_world() {
    check(&run("dense", 0));
}

#[test]
fn the_stack_reaches_the_goal_in_an_office_world() {
    check(&run("office", 0));
}
