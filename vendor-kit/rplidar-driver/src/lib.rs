//! A driver for the Slamtec RPLIDAR family (A1, A2, A3, S-series) over its serial protocol,
//! publishing `pgap/scan`. The library is pure: protocol framing and decoding ([`protocol`]),
//! the measurement stream with resynchronisation and timestamps ([`stream`]), revolutions to
//! `LaserScan`s ([`revolution`]) and the configuration ([`config`]). The `pgap-rplidar` binary
//! adds the serial port, reconnection, health reports and the IPC.

pub mod config;
pub mod error;
pub mod protocol;
pub mod revolution;
pub mod stream;

pub use error::{ConfigError, ProtocolError};
