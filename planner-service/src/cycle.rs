//! The daemon's planning cycle around the navigator, without its IPC: taking in what the cycle
//! received, and building the messages it publishes. The daemon calls these between its
//! subscribers and publishers; the in-process allocation test runs them for many cycles, so
//! that everything the real-time thread does outside iceoryx2 is checked to allocate nothing.

use interfaces::msg::{
    LaserScan, MAX_TRAJECTORY_POSES, NavGoal, Odometry, PlannerStatus, Trajectory, TrajectoryPose, VelocityCommand,
};
use interfaces::rt::AllocWindow;

use crate::flight::CycleRecord;
use crate::nav::{NavOutput, Navigator};

/// A goal the cycle received: to the flight recorder's record of the cycle, then the navigator.
pub fn take_goal(nav: &mut Navigator, rec: Option<&mut CycleRecord>, goal: &NavGoal, now_ns: u64) {
    if let Some(r) = rec {
        r.goal(goal);
    }
    nav.on_goal(goal, now_ns);
}

/// A scan the cycle received: recorded, checked, and kept in `latest` if the navigator accepts
/// it (true then).
pub fn take_scan(
    nav: &mut Navigator,
    rec: Option<&mut CycleRecord>,
    scan: &LaserScan,
    now_ns: u64,
    latest: &mut LaserScan,
) -> bool {
    if let Some(r) = rec {
        r.scan(scan);
    }
    if nav.check_scan(scan, now_ns).is_ok() {
        *latest = *scan;
        true
    } else {
        false
    }
}

/// An odometry message the cycle received: recorded, then to the navigator (a rejection is
/// counted and reported by the navigator itself).
pub fn take_odometry(nav: &mut Navigator, rec: Option<&mut CycleRecord>, odom: &Odometry, now_ns: u64) {
    if let Some(r) = rec {
        r.odometry(odom);
    }
    let _ = nav.take_odometry(odom, now_ns);
}

/// The velocity command of a cycle.
pub fn command_message(now_ns: u64, seq: u64, out: &NavOutput) -> VelocityCommand {
    VelocityCommand { stamp_ns: now_ns, seq, v_x: out.command.v_x, v_y: out.command.v_y, omega: out.command.omega }
}

/// Fills `t` with the navigator's executing trajectory, thinned to the message's capacity.
pub fn fill_trajectory(t: &mut Trajectory, now_ns: u64, out: &NavOutput, nav: &Navigator) {
    let poses = nav.planner().executing();
    let step = poses.len().div_ceil(MAX_TRAJECTORY_POSES).max(1);
    t.stamp_ns = now_ns;
    t.goal_id = out.goal_id;
    t.score = out.plan.executing_score as f32;
    t.pose_count = 0;
    for p in poses.iter().step_by(step).take(MAX_TRAJECTORY_POSES) {
        t.poses[t.pose_count as usize] = TrajectoryPose { x: p.x as f32, y: p.y as f32, yaw: p.yaw as f32 };
        t.pose_count += 1;
    }
}

/// Allocations and loans of the planning thread over a measured stretch of a cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AllocCounts {
    /// Allocations that reached the heap.
    pub heap: u64,
    /// Small allocations the reserved pool served.
    pub pool: u64,
    /// Samples loaned from iceoryx2 (each makes one small allocation).
    pub loans: u64,
}

impl AllocCounts {
    /// What the thread did since `window` started.
    pub fn since(window: &AllocWindow) -> Self {
        Self { heap: window.heap_allocs(), pool: window.pool_allocs(), loans: window.loans() }
    }

    /// Both stretches together.
    pub fn plus(self, other: Self) -> Self {
        Self { heap: self.heap + other.heap, pool: self.pool + other.pool, loans: self.loans + other.loans }
    }

    /// Small allocations beyond the loans' own: any is an allocation on the real-time path that
    /// the pool hid (its count, 0 when the figures agree).
    pub fn unexplained_pool(&self) -> u64 {
        self.pool.saturating_sub(self.loans)
    }
}

/// The figures of a cycle the status reports besides the navigator's.
#[derive(Debug, Clone, Copy, Default)]
pub struct CycleFigures {
    /// Cycles run since start, this one included.
    pub cycle: u64,
    /// Compute time of this cycle [ns].
    pub compute_ns: u64,
    /// Worst compute time since start [ns].
    pub worst_compute_ns: u64,
    /// Deadline overruns since start.
    pub deadline_overruns: u64,
    /// Allocations and loans of this cycle.
    pub allocs: AllocCounts,
    /// Heap allocations in all cycles after warm-up.
    pub heap_allocs_after_warmup: u64,
}

/// The status of a cycle.
pub fn status_message(now_ns: u64, out: &NavOutput, nav: &Navigator, f: &CycleFigures) -> PlannerStatus {
    let u32_of = |v: u64| v.min(u32::MAX as u64) as u32;
    PlannerStatus {
        stamp_ns: now_ns,
        cycle: f.cycle,
        goal_id: out.goal_id,
        state: out.state.code(),
        reason: out.reason.code(),
        compute_ns: f.compute_ns,
        worst_compute_ns: f.worst_compute_ns,
        deadline_overruns: f.deadline_overruns,
        cycle_heap_allocs: u32_of(f.allocs.heap),
        gaps: out.plan.gaps,
        heap_allocs_after_warmup: f.heap_allocs_after_warmup,
        trajectories_evaluated: out.plan.trajectories,
        trajectories_feasible: out.plan.feasible,
        rejected_scans: nav.rejected_scans(),
        rejected_odometry: nav.rejected_odometry(),
        rejected_goals: nav.rejected_goals(),
        invalid_beams: out.invalid_beams,
        replans: nav.replans(),
        distance_to_goal: out.distance_to_goal,
        candidate: out.candidate.code(),
        candidate_flags: out.candidate_flags(),
        cycle_pool_allocs: u32_of(f.allocs.pool),
        cycle_loans: u32_of(f.allocs.loans),
    }
}
