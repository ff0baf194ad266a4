//! Potential Gap planning: the pure local planners side by side, Potential Gap ([`pg`]) and the
//! DWA baseline ([`dwa`]), over what they share: perception ([`perception`]: the egocircle and
//! the perception-space collision check), the safety layer ([`safety`]: projection operator,
//! nonholonomic conversion, arc guard), fixed-capacity containers ([`fixed`]) and planar geometry
//! ([`geometry`]). Around them: the global planner ([`global`]), the navigation logic ([`nav`]),
//! the flight recorder ([`flight`]), log replay ([`replay`]) and the service configuration
//! ([`config`]). The `planner-service` binary wires them to iceoryx2.
//!
//! Nothing in this library does I/O, IPC or reads a clock: benchmarks, property tests and replay
//! call it in-process.

pub mod config;
pub mod cycle;
pub mod dwa;
pub mod fixed;
pub mod flight;
pub mod geometry;
pub mod global;
pub mod nav;
pub mod perception;
pub mod pg;
pub mod replay;
pub mod safety;
