//! The Potential Gap local planner (Xu, Feng, Vela: "Potential Gap: Using Reactive Policies to
//! Guarantee Safe Navigation"), pure and allocation-free after construction.
//!
//! Stages, one module each, in the order of a cycle, after the shared egocircle
//! ([`crate::perception`]): [`gap`] (detection, swept gap prioritisation) → [`manipulation`]
//! (closing, radial conversion, radial extension, gap goal) → [`field`] (potential field with
//! circulation, forward integration) → [`score`] (J(T), with the perception-space collision check)
//! → [`planner`] (selection, switching) → [`control`] (trajectory controller, output limits), whose
//! command passes through the shared safety layer ([`crate::safety`]). [`config`] holds every
//! parameter.

pub mod config;
pub mod control;
pub mod field;
pub mod gap;
pub mod manipulation;
pub mod planner;
pub mod score;

pub use config::{PgConfig, Preset};
pub use planner::{Decision, PlanInput, PlanOutput, Planner};
