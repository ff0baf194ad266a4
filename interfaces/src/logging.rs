//! Logging set-up shared by every binary: `tracing` to standard error, filtered by `RUST_LOG`
//! (default `info`). iceoryx2 logs through the same subscriber (its `tracing` feature) after its
//! own level filter, which follows the same default here.

use tracing_subscriber::EnvFilter;

/// Installs the global subscriber. Call once, first thing in `main`.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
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
