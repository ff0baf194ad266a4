//! Navigation around the local planner: goals, input checks, stale sensors, global paths and
//! local goals, progress and abort. Pure: time comes in as an argument, and global planning is
//! an exchange of [`GlobalRequest`] and [`GlobalResult`] that the caller carries out (on another
//! thread in the daemon, in-line in replay and tests).
//!
//! One file per job: `local_planner` ([`LocalPlanner`], the enum over both planners),
//! `alignment` ([`Alignment`], the optional map -> odom transform),
//! `global_link` (request, result, [`run_global`]), `events` ([`NavEvent`] and the rejections) and
//! `navigator` ([`Navigator`]).

mod alignment;
mod events;
mod global_link;
mod local_planner;
mod navigator;

pub use alignment::{Alignment, Freshness};
pub use events::{GoalRejection, LocalizationRejection, NavEvent, OdometryRejection, ScanRejection};
pub use global_link::{GlobalOutcome, GlobalRequest, GlobalResult, ScanPoint, run_global};
pub use local_planner::LocalPlanner;
pub use navigator::{MAX_PATH_POINTS, NavOutput, Navigator};
