//! The local planner behind the navigator, one enum over Potential Gap and the DWA baseline so
//! that both see the same inputs and the navigator stays the same.

use interfaces::msg::{Candidate, LaserScan};

use crate::config::{LocalPlannerKind, ServiceConfig};
use crate::dwa::DwaPlanner;
use crate::geometry::Pose;
use crate::perception::{Egocircle, ScanStats};
use crate::pg::{Decision, PlanInput, PlanOutput, Planner};

/// The local planner behind the navigator: Potential Gap, or the DWA baseline.
#[derive(Debug)]
pub enum LocalPlanner {
    /// Potential Gap.
    PotentialGap(Box<Planner>),
    /// The dynamic window approach.
    Dwa(Box<DwaPlanner>),
}

impl LocalPlanner {
    /// The planner `cfg` selects.
    pub fn new(cfg: &ServiceConfig) -> Self {
        match cfg.local_planner {
            LocalPlannerKind::PotentialGap => Self::PotentialGap(Box::new(Planner::new(cfg.planner.clone()))),
            LocalPlannerKind::Dwa => {
                Self::Dwa(Box::new(DwaPlanner::new(cfg.planner.clone(), cfg.dwa.clone(), 1.0 / cfg.rate_hz)))
            }
        }
    }

    /// Runs one planning cycle.
    pub fn plan(&mut self, input: &PlanInput<'_>) -> PlanOutput {
        match self {
            Self::PotentialGap(p) => *p.plan(input),
            Self::Dwa(p) => *p.plan(input),
        }
    }

    /// Updates perception without planning.
    pub fn observe(&mut self, scan: Option<&LaserScan>, pose: Pose) -> ScanStats {
        match self {
            Self::PotentialGap(p) => p.observe(scan, pose),
            Self::Dwa(p) => p.observe(scan, pose),
        }
    }

    /// The egocircle.
    pub fn egocircle(&self) -> &Egocircle {
        match self {
            Self::PotentialGap(p) => p.egocircle(),
            Self::Dwa(p) => p.egocircle(),
        }
    }

    /// The executing trajectory, odom frame.
    pub fn executing(&self) -> &[Pose] {
        match self {
            Self::PotentialGap(p) => p.executing(),
            Self::Dwa(p) => p.executing(),
        }
    }

    /// Forgets the executing trajectory.
    pub fn reset_trajectory(&mut self) {
        match self {
            Self::PotentialGap(p) => p.reset_trajectory(),
            Self::Dwa(p) => p.reset_trajectory(),
        }
    }

    /// Forgets everything, perception included.
    pub fn reset(&mut self) {
        match self {
            Self::PotentialGap(p) => p.reset(),
            Self::Dwa(p) => p.reset(),
        }
    }

    /// Which candidate a cycle of this planner with output `plan` executed.
    pub fn candidate(&self, plan: &PlanOutput) -> Candidate {
        match (plan.decision, self) {
            (Decision::NoFeasibleGap, _) => Candidate::NoneFeasible,
            (Decision::Kept, _) => Candidate::Kept,
            (Decision::Switched { .. }, Self::Dwa(_)) => Candidate::Sampled,
            (Decision::Switched { .. }, Self::PotentialGap(_)) if plan.direct_goal => Candidate::DirectGoal,
            (Decision::Switched { .. }, Self::PotentialGap(_)) => Candidate::Gap,
        }
    }

    /// The Potential Gap planner, if that is the one in use (diagnostics).
    pub fn potential_gap(&self) -> Option<&Planner> {
        match self {
            Self::PotentialGap(p) => Some(p),
            Self::Dwa(_) => None,
        }
    }
}
