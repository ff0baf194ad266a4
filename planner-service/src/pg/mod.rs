//! The Potential Gap local planner core (Xu, Feng, Vela: "Potential Gap: Using Reactive Policies
//! to Guarantee Safe Navigation"), pure and allocation-free after construction.
//!
//! Stages, one module each, in the order of a cycle:
//! [`egocircle`] (perception space) → [`gap`] (detection, swept gap prioritisation) →
//! [`manip`] (closing, radial conversion, radial extension, gap goal) → [`field`] (potential
//! field with circulation, forward integration) → [`score`] (perception-space collision check,
//! J(T)) → [`planner`] (selection, switching) → [`control`] (trajectory controller, nonholonomic
//! conversion, projection operator, limits). [`config`] holds every parameter.

pub mod config;
pub mod control;
pub mod egocircle;
pub mod field;
pub mod gap;
pub mod geom;
pub mod manip;
pub mod planner;
pub mod score;

pub use config::{PgConfig, Preset};
pub use control::Command;
pub use geom::{Pose, V2};
pub use planner::{Decision, PlanInput, PlanOutput, Planner};
