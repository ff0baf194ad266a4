//! The Slurm path of docs/CAMPAIGNS.md for real: `deploy/cluster/slurm-selftest.sh` starts a
//! one-node Slurm cluster on localhost, submits the campaign's array job and the merge after it,
//! and compares the merged campaign with the same selection run unsharded. Where Slurm is not
//! installed (or the tests do not run as root) the script exits 77 and the test says so and
//! skips; `.ci/run` installs Slurm where it can and sets `PGAP_REQUIRE_SLURM=1`, and then a skip
//! is a failure.

use std::process::Command;

#[test]
fn a_sharded_campaign_runs_as_a_slurm_array_job_and_merges_into_the_unsharded_result() {
    let script = pgap_tests::repo_root().join("deploy/cluster/slurm-selftest.sh");
    let o = Command::new("bash").arg(&script).arg(pgap_tests::bin_dir()).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    if o.status.code() == Some(77) {
        let msg = format!("Slurm cannot run here: {}", stdout.trim());
        assert!(std::env::var_os("PGAP_REQUIRE_SLURM").is_none(), "{msg}");
        eprintln!("SKIPPED: {msg} (install slurm-wlm and munge and run as root to exercise it)");
        return;
    }
    assert_eq!(o.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("the merged campaign matches the unsharded bench: 3 runs"), "{stdout}");
}
