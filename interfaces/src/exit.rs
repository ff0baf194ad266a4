//! Process exit codes of every binary of the stack, defined once.
//!
//! | code | name | meaning | binaries |
//! |---:|---|---|---|
//! | 0 | [`SUCCESS`] | done; `--check-config` passed; a run reached its goal; a replay reproduced every command | all |
//! | 1 | [`FAILURE`] | runtime failure: IPC, a device, a file to write, a child process, a message not delivered | all |
//! | 2 | [`USAGE`] | usage error: unknown option, a malformed value (clap's own code) | all |
//! | 3 | [`CONFIG`] | configuration error: the file, a `--set`, the domain or a file it names (map, scenario) | all |
//! | 10 | [`RUN_COLLISION`] | the robot touched an obstacle | `sim-feeder run` |
//! | 11 | [`RUN_ABORT`] | the planner aborted the goal | `sim-feeder run` |
//! | 12 | [`RUN_TIMEOUT`] | the run's simulated time limit passed | `sim-feeder run` |
//! | 13 | [`RUN_OFF_GOAL`] | the planner reported the goal reached, but the robot is outside its tolerance (ground truth) | `sim-feeder run` |
//! | 20 | [`REPLAY_DIVERGED`] | a replayed command differs from the recorded one | `planner-service replay` |
//! | 21 | [`REPLAY_UNREPRODUCIBLE`] | the log starts mid-run and its start cannot be reproduced | `planner-service replay` |
//! | 130 | [`INTERRUPTED`] | stopped by SIGINT or SIGTERM before it was done (128 + SIGINT, as a shell reports it) | `pgap-topic pub` |
//!
//! Run outcomes and replay verdicts start at 10 and 20 so that they never meet the generic codes,
//! whatever a wrapper script adds to them. The same table is in README.md; a test keeps both
//! equal.

use crate::config::ConfigError;

/// Done, or the checked thing is fine.
pub const SUCCESS: u8 = 0;
/// A runtime failure (the message says which).
pub const FAILURE: u8 = 1;
/// A usage error on the command line (clap exits with it).
pub const USAGE: u8 = 2;
/// The configuration (file, `--set`, domain, or a file it names) is not usable.
pub const CONFIG: u8 = 3;
/// `sim-feeder run`: collision.
pub const RUN_COLLISION: u8 = 10;
/// `sim-feeder run`: the planner aborted the goal.
pub const RUN_ABORT: u8 = 11;
/// `sim-feeder run`: timeout.
pub const RUN_TIMEOUT: u8 = 12;
/// `sim-feeder run`: the planner stopped at the goal by its odometry, away from it in truth.
pub const RUN_OFF_GOAL: u8 = 13;
/// `planner-service replay`: the commands diverged.
pub const REPLAY_DIVERGED: u8 = 20;
/// `planner-service replay`: the log's start (mid-run) cannot be reproduced.
pub const REPLAY_UNREPRODUCIBLE: u8 = 21;
/// Interrupted by a signal before done.
pub const INTERRUPTED: u8 = 130;

/// Every code with its name, in table order (for the documentation test).
pub const ALL: [(u8, &str); 11] = [
    (SUCCESS, "SUCCESS"),
    (FAILURE, "FAILURE"),
    (USAGE, "USAGE"),
    (CONFIG, "CONFIG"),
    (RUN_COLLISION, "RUN_COLLISION"),
    (RUN_ABORT, "RUN_ABORT"),
    (RUN_TIMEOUT, "RUN_TIMEOUT"),
    (RUN_OFF_GOAL, "RUN_OFF_GOAL"),
    (REPLAY_DIVERGED, "REPLAY_DIVERGED"),
    (REPLAY_UNREPRODUCIBLE, "REPLAY_UNREPRODUCIBLE"),
    (INTERRUPTED, "INTERRUPTED"),
];

/// Marks an error as a configuration error for [`code_for`] where its type does not say so
/// (a scenario file, a map named by the configuration).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct ConfigProblem(pub String);

/// The exit code for an error that ended a binary: [`CONFIG`] if any error in its chain is a
/// configuration error ([`ConfigError`], [`ConfigProblem`]: see
/// [`crate::cli::DaemonArgs::resolve_domain`] for the domain), else [`FAILURE`].
pub fn code_for(error: &(dyn std::error::Error + 'static)) -> u8 {
    let mut cur = Some(error);
    while let Some(e) = cur {
        if e.is::<ConfigError>() || e.is::<ConfigProblem>() {
            return CONFIG;
        }
        cur = e.source();
    }
    FAILURE
}

/// Prints `error` (the whole cause chain, one line per configuration problem) as
/// `NAME: error: ...` on standard error and returns its exit code ([`code_for`]).
pub fn report(name: &str, error: &anyhow::Error) -> std::process::ExitCode {
    eprintln!("{name}: error: {error:#}");
    std::process::ExitCode::from(code_for(error.as_ref()))
}

/// The instruction-set extensions this build uses that the CPU lacks (or whose registers the
/// operating system does not save), from the CPU's own report: an x86-64 build is for
/// x86-64-v3 (`.cargo/config.toml`), whose AVX2, FMA and BMI instructions an older or
/// Atom-class CPU does not have. Empty for a build for the baseline and on other architectures.
pub fn missing_cpu_features() -> Vec<&'static str> {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use core::arch::x86_64::{__cpuid, __cpuid_count, _xgetbv};
        // `is_x86_feature_detected!` would answer from the build's own target features.
        let leaf1 = __cpuid(1);
        let leaf7 = __cpuid_count(7, 0);
        let ext = __cpuid(0x8000_0001);
        let osxsave = leaf1.ecx & (1 << 27) != 0;
        // Safety: XGETBV is available where the CPU reports OSXSAVE, checked first.
        let ymm_saved = osxsave && unsafe { _xgetbv(0) } & 0b110 == 0b110;
        let want = [
            ("AVX", leaf1.ecx & (1 << 28) != 0 && ymm_saved),
            ("FMA", leaf1.ecx & (1 << 12) != 0),
            ("MOVBE", leaf1.ecx & (1 << 22) != 0),
            ("F16C", leaf1.ecx & (1 << 29) != 0),
            ("AVX2", leaf7.ebx & (1 << 5) != 0),
            ("BMI1", leaf7.ebx & (1 << 3) != 0),
            ("BMI2", leaf7.ebx & (1 << 8) != 0),
            ("LZCNT", ext.ecx & (1 << 5) != 0),
        ];
        want.iter().filter(|(_, has)| !has).map(|(name, _)| *name).collect()
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    Vec::new()
}

/// Ends the process with [`FAILURE`] and a message naming the missing extensions and the
/// rebuild, where the CPU cannot run this build ([`missing_cpu_features`]): instead of an
/// illegal instruction somewhere later. Every binary calls it first.
pub fn require_cpu(name: &str) {
    let missing = missing_cpu_features();
    if !missing.is_empty() {
        eprintln!(
            "{name}: error: this build is for x86-64-v3 CPUs and this CPU lacks {}; build for it with \
             RUSTFLAGS=\"-C target-cpu=x86-64\" cargo build --release (docs/DEPLOYMENT.md)",
            missing.join(", ")
        );
        std::process::exit(i32::from(FAILURE));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_build_machine_runs_its_own_build() {
        // Tests run on the machine that built them, so it has what the build uses.
        assert_eq!(missing_cpu_features(), Vec::<&str>::new());
    }

    #[test]
    fn codes_are_distinct_and_fit_a_shell() {
        let mut codes: Vec<u8> = ALL.iter().map(|(c, _)| *c).collect();
        codes.sort_unstable();
        codes.dedup();
        assert_eq!(codes.len(), ALL.len());
    }

    #[test]
    fn configuration_errors_are_found_behind_context() {
        let e = anyhow::Error::new(ConfigProblem("x".into())).context("loading");
        assert_eq!(code_for(e.as_ref()), CONFIG);
        // The IPC layer's errors at run time are failures, also those about the domain.
        let e = anyhow::Error::new(crate::IpcError::Domain("in use".into())).context("clean");
        assert_eq!(code_for(e.as_ref()), FAILURE);
        let e = anyhow::anyhow!("the port failed").context("running");
        assert_eq!(code_for(e.as_ref()), FAILURE);
    }
}
