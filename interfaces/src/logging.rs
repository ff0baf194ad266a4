//! Logging set-up shared by every binary: `tracing` to standard error, filtered by `RUST_LOG`
//! (default `info`). iceoryx2 logs through the same subscriber (its `tracing` feature) after its
//! own level filter, which follows the same default here.
//!
//! Colour only on a terminal: ANSI escapes are off when stderr is not a terminal (a log file, a
//! pipe, the journal) and whenever `NO_COLOR` is set to a non-empty value.
//!
//! Under systemd (stderr is the journal stream named by `JOURNAL_STREAM`) the lines stay in the
//! same `fmt` format, structured fields as `key=value` in the message, but without the timestamp
//! (journald stamps each line itself) and with the sd-daemon(3) priority prefix (`<3>` error,
//! `<4>` warning, `<6>` info, `<7>` debug), which journald turns into the entry's priority, so
//! `journalctl -p warning` works. Chosen over a native journald sender: one output path to test,
//! and nothing is lost when the line is read back as text by `journalctl -o cat` or a collector.

use std::io::IsTerminal;

use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::format::{FormatEvent, FormatFields, Writer};
use tracing_subscriber::fmt::{FmtContext, format};
use tracing_subscriber::registry::LookupSpan;

/// How the process's standard error is set up for logging.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Output {
    /// ANSI colour codes.
    pub ansi: bool,
    /// stderr is connected to journald: priority prefixes, no timestamps.
    pub journal: bool,
}

impl Output {
    /// Decides from the environment and from what stderr is.
    pub fn detect() -> Self {
        let journal = std::env::var("JOURNAL_STREAM").ok().is_some_and(|v| stderr_is_journal_stream(&v));
        let no_color = std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty());
        Self::decide(std::io::stderr().is_terminal(), no_color, journal)
    }

    fn decide(terminal: bool, no_color: bool, journal: bool) -> Self {
        Self { ansi: terminal && !no_color && !journal, journal }
    }
}

/// Whether stderr is the stream `JOURNAL_STREAM` (`DEVICE:INODE`, see systemd.exec(5)) names.
/// A process whose stderr was redirected elsewhere, or a child that inherited the variable with
/// another stderr, is not logging to the journal.
fn stderr_is_journal_stream(value: &str) -> bool {
    let Some((dev, ino)) = value.split_once(':') else { return false };
    let (Ok(dev), Ok(ino)) = (dev.parse::<u64>(), ino.parse::<u64>()) else { return false };
    // SAFETY: fstat on fd 2 writes only into `st`, which is zero-initialised plain data.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(2, &mut st) } != 0 {
        return false;
    }
    st.st_dev as u64 == dev && st.st_ino as u64 == ino
}

/// The sd-daemon(3) priority of a level.
fn priority(level: &Level) -> u8 {
    match *level {
        Level::ERROR => 3,
        Level::WARN => 4,
        Level::INFO => 6,
        _ => 7,
    }
}

/// Prefixes each event with its journald priority and formats it with the inner format.
struct JournalPriority<F>(F);

impl<S, N, F> FormatEvent<S, N> for JournalPriority<F>
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
    F: FormatEvent<S, N>,
{
    fn format_event(&self, ctx: &FmtContext<'_, S, N>, mut writer: Writer<'_>, event: &Event<'_>) -> std::fmt::Result {
        write!(writer, "<{}>", priority(event.metadata().level()))?;
        self.0.format_event(ctx, writer, event)
    }
}

/// Installs the global subscriber. Call once, first thing in `main`.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let out = Output::detect();
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(out.ansi);
    let _ = if out.journal {
        builder.event_format(JournalPriority(format().without_time().with_ansi(false))).try_init()
    } else {
        builder.try_init()
    };
    // iceoryx2 filters before handing events to `tracing`: let warnings through, and more when
    // the operator asks for it.
    let level = match std::env::var("IOX2_LOG_LEVEL").ok().as_deref() {
        Some("trace") => iceoryx2::prelude::LogLevel::Trace,
        Some("debug") => iceoryx2::prelude::LogLevel::Debug,
        Some("info") => iceoryx2::prelude::LogLevel::Info,
        Some("error") => iceoryx2::prelude::LogLevel::Error,
        _ => iceoryx2::prelude::LogLevel::Warn,
    };
    iceoryx2::prelude::set_log_level(level);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_only_on_a_terminal_without_no_color() {
        assert!(Output::decide(true, false, false).ansi);
        assert!(!Output::decide(false, false, false).ansi, "a file or a pipe gets no escapes");
        assert!(!Output::decide(true, true, false).ansi, "NO_COLOR");
        let journal = Output::decide(false, false, true);
        assert!(!journal.ansi && journal.journal);
    }

    #[test]
    fn journal_stream_must_name_this_stderr() {
        // SAFETY: as above.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::fstat(2, &mut st) }, 0);
        let mine = format!("{}:{}", st.st_dev, st.st_ino);
        assert!(stderr_is_journal_stream(&mine));
        assert!(!stderr_is_journal_stream(&format!("{}:{}", st.st_dev, st.st_ino + 1)));
        for bad in ["", "12", "a:b", "1:2:3", ":"] {
            assert!(!stderr_is_journal_stream(bad), "{bad}");
        }
    }

    #[test]
    fn priorities_follow_sd_daemon() {
        assert_eq!(priority(&Level::ERROR), 3);
        assert_eq!(priority(&Level::WARN), 4);
        assert_eq!(priority(&Level::INFO), 6);
        assert_eq!(priority(&Level::TRACE), 7);
    }
}
