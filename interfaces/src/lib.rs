//! The contract between the Potential Gap processes, and the one IPC layer they all use.
//!
//! - [`msg`]: the `#[repr(C)]` message types (the layout a vendor's C or C++ driver writes; see
//!   `include/pgap_messages.h` and docs/INTERFACES.md).
//! - [`topics`]: topic names and QoS, defined once.
//! - [`validate`]: checks every consumer applies to what it receives.
//! - [`domain`], [`ipc`]: domains, nodes, publishers, subscribers, events, shutdown.
//! - [`clock`]: fixed-rate cycles on the wall clock or the simulator's lockstep clock.
//! - [`rt`]: the counting allocator with its reserved pool, and real-time process set-up.
//! - [`config`]: TOML loading in layers (defaults, file, overrides), errors naming the field.
//! - [`geometry`]: planar geometry shared by the planner and the simulator.
//! - [`map`]: ROS map_server maps (YAML + PNG/PGM), for the simulator and the global planner.
//! - [`log`]: the record/replay log format.
//! - [`logging`]: `tracing` set-up shared by the binaries.
#![warn(missing_docs)]

pub mod clock;
pub mod config;
pub mod domain;
pub mod error;
pub mod geometry;
pub mod ipc;
pub mod log;
pub mod logging;
pub mod map;
pub mod msg;
pub mod rt;
pub mod topics;
pub mod validate;

pub use domain::{Domain, IpcConfig};
pub use error::IpcError;
pub use ipc::{Ipc, Publisher, ShutdownFlag, Subscriber};
