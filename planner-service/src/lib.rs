//! Potential Gap planning: the pure planner core ([`pg`]), the global planner ([`global`]), and
//! the pieces the `planner-service` daemon wires to iceoryx2.
//!
//! Nothing in this library does I/O, IPC or reads a clock: benchmarks, property tests and replay
//! call it in-process.

pub mod global;
pub mod pg;
