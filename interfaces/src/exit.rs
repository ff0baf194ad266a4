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

#[cfg(test)]
mod tests {
    use super::*;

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
