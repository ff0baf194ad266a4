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

#[allow(clippy::field_reassign_with_default, reason = "being rewritten in parallel (issue 13); fix after the merge")]
#[allow(
    rustdoc::broken_intra_doc_links,
    reason = "units such as [m] read as links; being rewritten in parallel (issue 13), escape after the merge"
)]
pub mod config;
#[allow(
    rustdoc::broken_intra_doc_links,
    reason = "units such as [m] read as links; being rewritten in parallel (issue 13), escape after the merge"
)]
pub mod cycle;
#[allow(
    rustdoc::broken_intra_doc_links,
    reason = "units such as [m] read as links; being rewritten in parallel (issue 13), escape after the merge"
)]
pub mod dwa;
pub mod fixed;
pub mod flight;
pub mod geometry;
pub mod global;
pub mod nav;
pub mod perception;
pub mod pg;
#[allow(
    rustdoc::broken_intra_doc_links,
    reason = "units such as [m] read as links; being rewritten in parallel (issue 13), escape after the merge"
)]
pub mod replay;
pub mod safety;
