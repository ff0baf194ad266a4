//! `sim-feeder run --record FILE`: every message of the run in a `.pgaplog`
//! (`interfaces::log`), each stamped (`recv_ns`) with the simulated time of the tick at which
//! the runner published or received it.
//!
//! Order within tick t: what the runner published for t (scan, odometry, goal, then the
//! `pgap/sim/clock` tick), then the outputs it drained after every participant acknowledged t
//! (`pgap/cmd_vel`, `pgap/wheel_cmd`, `pgap/planner_status`, `pgap/trajectory`, `pgap/gaps`). Lockstep makes
//! this the order the participants saw: they run t only after its tick, and their outputs of t
//! are all in the runner's buffers once they have acknowledged it.
//!
//! `--mcap FILE` converts that log into MCAP when the run ends (`pgap_topic::mcap`, the channels
//! of `pgap-topic mcap` and the live view); without `--record` the log is a temporary
//! `FILE.pgaplog.part`, removed once converted.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use interfaces::log::{LogHeader, LogWriter};
use interfaces::msg::Message;
use interfaces::topics::TopicId;
use sim_feeder::report::RecordReport;

/// The log being written; a write error stops recording (the frames before it stay usable)
/// without ending the run.
pub struct Recorder {
    log: Option<LogWriter<BufWriter<File>>>,
    path: PathBuf,
    frames: u64,
    error: Option<String>,
}

impl Recorder {
    /// Creates the log at `path` with `header`.
    pub fn create(path: &Path, header: &LogHeader) -> Result<Self> {
        let log =
            LogWriter::create(path, header).with_context(|| format!("cannot create the log '{}'", path.display()))?;
        Ok(Self { log: Some(log), path: path.to_owned(), frames: 0, error: None })
    }

    /// Appends `msg` of `topic` at simulated time `at_ns`.
    pub fn put<T: Message>(&mut self, topic: TopicId, at_ns: u64, msg: &T) {
        let Some(log) = &mut self.log else { return };
        match log.write(topic, at_ns, msg) {
            Ok(()) => self.frames += 1,
            Err(e) => self.fail(e.to_string()),
        }
    }

    fn fail(&mut self, e: String) {
        tracing::warn!(log = %self.path.display(), error = %e, "recording stopped");
        self.error = Some(e);
        self.log = None;
    }

    /// Flushes the log and reports on it.
    pub fn finish(mut self) -> RecordReport {
        if let Some(log) = self.log.take()
            && let Err(e) = log.into_inner()
        {
            self.fail(e.to_string());
        }
        RecordReport { path: self.path.display().to_string(), frames: self.frames, error: self.error, mcap: None }
    }
}

/// An optional [`Recorder`]: recording calls are no-ops without one.
#[derive(Default)]
pub struct Rec(pub Option<Recorder>);

impl Rec {
    /// Whether a log is being written.
    pub fn active(&self) -> bool {
        self.0.is_some()
    }

    /// [`Recorder::put`] if recording.
    pub fn put<T: Message>(&mut self, topic: TopicId, at_ns: u64, msg: &T) {
        if let Some(r) = &mut self.0 {
            r.put(topic, at_ns, msg);
        }
    }

    /// [`Recorder::finish`] if recording.
    pub fn finish(&mut self) -> Option<RecordReport> {
        self.0.take().map(Recorder::finish)
    }
}

/// The `.pgaplog` the run writes: `--record`'s, else a temporary one beside `--mcap`'s file.
pub fn log_path(record: Option<&Path>, mcap: Option<&Path>) -> Option<PathBuf> {
    record.map(Path::to_owned).or_else(|| {
        mcap.map(|m| {
            let mut part = m.as_os_str().to_owned();
            part.push(".pgaplog.part");
            PathBuf::from(part)
        })
    })
}

/// With `--mcap`: converts the run's log into the MCAP file and removes a temporary log. A failed
/// conversion is reported like a failed recording, without ending the run in error.
pub fn with_mcap(report: Option<RecordReport>, keep_log: bool, mcap: Option<&Path>) -> Option<RecordReport> {
    let Some(mcap) = mcap else { return report };
    let mut report = report?;
    let log = PathBuf::from(&report.path);
    match pgap_topic::mcap::convert_file(&log, mcap, None) {
        Ok(_) => report.mcap = Some(mcap.display().to_string()),
        Err(e) => {
            tracing::warn!(error = %e, "no MCAP written");
            report.error.get_or_insert(format!("MCAP: {e}"));
        }
    }
    if !keep_log {
        if let Err(e) = std::fs::remove_file(&log) {
            tracing::warn!(log = %log.display(), error = %e, "temporary log left in place");
        }
        report.path = mcap.display().to_string();
    }
    Some(report)
}
