//! The contract between the Potential Gap processes, and the one IPC layer they all use.
//!
//! - [`msg`]: the `#[repr(C)]` message types (the layout a vendor's C or C++ driver writes; see
//!   `include/pgap_messages.h` and docs/INTERFACES.md).
//! - [`topics`]: topic names and QoS, defined once in a table from which `TopicId`, the log's
//!   per-topic code and `pgap-topic`'s dispatch are generated.
//! - [`validate`]: checks every consumer applies to what it receives.
//! - [`domain`], [`ipc`]: domains, nodes, publishers, subscribers, events, shutdown.
//! - [`clock`]: fixed-rate cycles on the wall clock or the simulator's lockstep clock.
//! - [`rt`]: the counting allocator with its reserved pool, and real-time process set-up.
//! - [`config`]: TOML loading in layers (defaults, file, overrides), every error with its file
//!   position or `--set` argument and the field.
//! - [`cli`]: the command-line options every daemon shares.
//! - [`exit`]: the exit codes of every binary.
//! - [`geometry`]: planar geometry shared by the planner and the simulator.
//! - [`map`]: ROS map_server maps (YAML + PNG/PGM), for the simulator and the global planner.
//! - [`log`]: the record/replay log format.
//! - [`logging`]: `tracing` set-up shared by the binaries.
//! - [`service`]: systemd notification (READY, STOPPING, the watchdog fed by the cycle).

pub mod cli;
pub mod clock;
pub mod config;
pub mod domain;
pub mod error;
pub mod exit;
pub mod geometry;
pub mod ipc;
pub mod log;
pub mod logging;
pub mod map;
pub mod msg;
pub mod params;
pub mod rt;
pub mod service;
pub mod topics;
pub mod validate;

pub use domain::{Domain, IpcConfig};
pub use error::IpcError;
pub use ipc::{Ipc, Publisher, ShutdownFlag, Subscriber};
