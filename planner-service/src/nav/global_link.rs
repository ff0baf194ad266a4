//! The navigator's link to the global planner: a request (the goal and the egocircle's view) and
//! its answer (the path), exchanged by the caller, on another thread in the daemon, in-line in
//! replay and tests. Both are sized at construction and copied without allocating.

use crate::fixed::FixedVec;
use crate::global::{self, PlanError};

/// Points of a scan for the global planner: (point in the odom frame \[m\], is a return).
pub type ScanPoint = ((f64, f64), bool);

/// What the navigator asks the global planner to do.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalRequest {
    /// Increases with every request; 0 is "none".
    pub seq: u64,
    /// The goal it serves.
    pub goal_id: u64,
    /// Robot position, odom frame \[m\].
    pub start: (f64, f64),
    /// Goal position, odom frame \[m\].
    pub goal: (f64, f64),
    /// Origin of the rays in `points` \[m\].
    pub sensor_origin: (f64, f64),
    /// The egocircle's view: returns to mark, free rays to clear.
    pub points: FixedVec<ScanPoint>,
}

impl GlobalRequest {
    /// An empty request with room for `points` scan points.
    pub fn new(points: usize) -> Self {
        Self {
            seq: 0,
            goal_id: 0,
            start: (0.0, 0.0),
            goal: (0.0, 0.0),
            sensor_origin: (0.0, 0.0),
            points: FixedVec::with_capacity(points),
        }
    }

    /// Copies `other` into `self` without allocating (`clone_from` of a derived `Clone` would).
    pub fn assign_from(&mut self, other: &Self) {
        self.seq = other.seq;
        self.goal_id = other.goal_id;
        self.start = other.start;
        self.goal = other.goal;
        self.sensor_origin = other.sensor_origin;
        let _ = self.points.copy_from(other.points.as_slice());
    }
}

/// Outcome of a global plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GlobalOutcome {
    /// A path was found.
    Planned,
    /// No path, with the planner's reason.
    Failed(PlanError),
}

/// The global planner's answer to a [`GlobalRequest`].
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalResult {
    /// The request answered (0: none yet).
    pub request_seq: u64,
    /// The goal it serves.
    pub goal_id: u64,
    /// What happened.
    pub outcome: GlobalOutcome,
    /// The path, start to goal, odom frame \[m\].
    pub path: FixedVec<(f64, f64)>,
}

impl GlobalResult {
    /// An empty result with room for `points` path points.
    pub fn new(points: usize) -> Self {
        Self {
            request_seq: 0,
            goal_id: 0,
            outcome: GlobalOutcome::Failed(PlanError::NoPath),
            path: FixedVec::with_capacity(points),
        }
    }
}

/// Runs a request on `planner` and writes the answer into `out` (allocation-free).
pub fn run_global(planner: &mut global::GlobalPlanner, req: &GlobalRequest, out: &mut GlobalResult) {
    planner.update_obstacles(req.sensor_origin, req.points.as_slice().iter().copied());
    out.request_seq = req.seq;
    out.goal_id = req.goal_id;
    match planner.plan(req.start, req.goal) {
        Ok(path) => {
            let _ = out.path.copy_from(path);
            out.outcome = GlobalOutcome::Planned;
        }
        Err(e) => {
            out.path.clear();
            out.outcome = GlobalOutcome::Failed(e);
        }
    }
}
