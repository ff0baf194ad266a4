//! A driver for the Slamtec RPLIDAR family (A1, A2, A3, S-series) over its serial protocol,
//! publishing `pgap/scan`. The library is pure: protocol framing and decoding ([`protocol`]),
//! the measurement stream with resynchronisation and timestamps ([`stream`]), revolutions to
//! `LaserScan`s ([`revolution`]) and the configuration ([`config`]). The `pgap-rplidar` binary
//! adds the serial port, reconnection, health reports and the IPC.

#[allow(
    rustdoc::broken_intra_doc_links,
    reason = "units such as [m] read as links; being rewritten in parallel (issue 13), escape after the merge"
)]
pub mod config;
pub mod error;
pub mod protocol;
pub mod revolution;
pub mod stream;

pub use error::{ConfigError, ProtocolError};
