//! Potential Gap planning: the pure planner core ([`pg`]), the global planner ([`global`]), the
//! navigation logic around them ([`nav`]), the DWA baseline ([`dwa`]), log replay ([`replay`]) and the service configuration ([`config`]). The
//! `planner-service` binary wires them to iceoryx2.
//!
//! Nothing in this library does I/O, IPC or reads a clock: benchmarks, property tests and replay
//! call it in-process.

pub mod config;
pub mod cycle;
pub mod dwa;
pub mod flight;
pub mod global;
pub mod nav;
pub mod pg;
pub mod replay;
