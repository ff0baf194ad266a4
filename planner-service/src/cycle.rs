//! The planning cycle, without its IPC: [`PlannerCycle::step`] takes in what the cycle received
//! (goals, then scans, then odometry: the order in which the daemon drains its subscribers),
//! exchanges with the global planner, runs the navigator, and the helpers below build the
//! messages the cycle publishes. The daemon, `replay` and `pgap-inproc` all run this one cycle
//! and differ only in where the inputs come from ([`CycleInputs`]) and how the global planner is
//! reached ([`GlobalLink`]); replay's bit-exactness and pgap-inproc's "same ordering" rest on it.
//! The in-process allocation test runs it for many cycles, so that everything the real-time
//! thread does outside iceoryx2 is checked to allocate nothing.

use interfaces::msg::{
    Candidate, DriveState, GapEntry, Gaps, LaserScan, Localization, MAX_GAPS, MAX_TRAJECTORY_POSES, NO_GAP_CHOSEN,
    NavGoal, Odometry, PlannerStatus, Pose2D, Trajectory, TrajectoryPose, VelocityCommand, gap_flags,
};
use interfaces::rt::AllocWindow;
use interfaces::topics::{EVENT_QOS, SENSOR_QOS};

use crate::config::ServiceConfig;
use crate::flight::CycleRecord;
use crate::global::GlobalPlanner;
use crate::nav::{GlobalRequest, GlobalResult, MAX_PATH_POINTS, NavOutput, Navigator, run_global};

/// The inputs of one cycle, each kind handed over in arrival order. The daemon drains its
/// subscribers here; replay and pgap-inproc hand over what they queued since the last cycle.
pub trait CycleInputs {
    /// Every goal received since the last cycle.
    fn goals(&mut self, take: &mut dyn FnMut(&NavGoal));
    /// Every scan received since the last cycle.
    fn scans(&mut self, take: &mut dyn FnMut(&LaserScan));
    /// Every odometry message received since the last cycle.
    fn odometry(&mut self, take: &mut dyn FnMut(&Odometry));
    /// Every driver-shim state received since the last cycle (none by default: a source
    /// without a base).
    fn drive_states(&mut self, _take: &mut dyn FnMut(&DriveState)) {}
    /// The localisation received since the last cycle (none by default: no localiser, the map
    /// is the odom frame).
    fn localizations(&mut self, _take: &mut dyn FnMut(&Localization)) {}
}

/// The planning thread's side of the global planner.
pub trait GlobalLink {
    /// An answer that arrived since the last cycle.
    fn answer(&mut self) -> Option<&GlobalResult>;
    /// Hands the navigator's request over.
    fn request(&mut self, req: &GlobalRequest);
}

/// The global planner on its own thread, exchanged through lock-free triple buffers (the
/// daemon). In lockstep the daemon waits for the answer before the cycle (`Navigator::awaiting`).
pub struct ThreadGlobal {
    /// Requests to the global thread.
    pub requests: triple_buffer::Input<GlobalRequest>,
    /// Its answers.
    pub results: triple_buffer::Output<GlobalResult>,
    /// The global thread, woken by each request (it sleeps until then).
    pub worker: std::thread::Thread,
}

impl GlobalLink for ThreadGlobal {
    fn answer(&mut self) -> Option<&GlobalResult> {
        if self.results.update() { Some(self.results.peek_output_buffer()) } else { None }
    }

    fn request(&mut self, req: &GlobalRequest) {
        self.requests.input_buffer_mut().assign_from(req);
        self.requests.publish();
        // No system call unless the thread is asleep; a few requests per second.
        self.worker.unpark();
    }
}

/// The global planner run in-line at the request; the answer is taken at the next cycle, which
/// is the daemon's lockstep rule (replay, pgap-inproc).
pub struct InlineGlobal {
    planner: GlobalPlanner,
    result: GlobalResult,
    pending: bool,
}

impl InlineGlobal {
    /// Around `planner`.
    pub fn new(planner: GlobalPlanner) -> Self {
        Self { planner, result: GlobalResult::new(MAX_PATH_POINTS), pending: false }
    }

    /// The last answer computed.
    pub fn last(&self) -> &GlobalResult {
        &self.result
    }
}

impl GlobalLink for InlineGlobal {
    fn answer(&mut self) -> Option<&GlobalResult> {
        std::mem::take(&mut self.pending).then_some(&self.result)
    }

    fn request(&mut self, req: &GlobalRequest) {
        run_global(&mut self.planner, req, &mut self.result);
        self.pending = true;
    }
}

/// Inputs queued between cycles (replay, pgap-inproc), not for the real-time thread.
#[derive(Debug, Default)]
pub struct QueuedInputs {
    goals: Vec<NavGoal>,
    scans: Vec<LaserScan>,
    odometry: Vec<Odometry>,
    drive: Vec<DriveState>,
    localization: Vec<Localization>,
    /// Per kind, the subscriber buffer to imitate: beyond it the oldest is lost (safe overflow).
    limits: Option<(usize, usize)>,
}

impl QueuedInputs {
    /// Keeps everything (a log holds what the planner received).
    pub fn unbounded() -> Self {
        Self::default()
    }

    /// Loses the oldest beyond the daemon's subscriber buffers (`interfaces::topics`), as the
    /// daemon does when more arrives between two cycles than its subscribers hold.
    pub fn like_subscribers() -> Self {
        Self { limits: Some((EVENT_QOS.subscriber_buffer, SENSOR_QOS.subscriber_buffer)), ..Self::default() }
    }

    /// A goal arrived.
    pub fn goal(&mut self, g: &NavGoal) {
        self.goals.push(*g);
        if let Some((events, _)) = self.limits {
            trim(&mut self.goals, events);
        }
    }

    /// A scan arrived.
    pub fn scan(&mut self, s: &LaserScan) {
        self.scans.push(*s);
        if let Some((_, sensors)) = self.limits {
            trim(&mut self.scans, sensors);
        }
    }

    /// Odometry arrived.
    pub fn odom(&mut self, o: &Odometry) {
        self.odometry.push(*o);
        if let Some((_, sensors)) = self.limits {
            trim(&mut self.odometry, sensors);
        }
    }
}

impl QueuedInputs {
    /// A driver-shim state arrived (only the newest matters: the latched fault).
    pub fn drive_state(&mut self, d: &DriveState) {
        self.drive.clear();
        self.drive.push(*d);
    }

    /// A localisation arrived (only the newest is handed on, as the daemon does).
    pub fn localization(&mut self, l: &Localization) {
        self.localization.clear();
        self.localization.push(*l);
    }
}

fn trim<T>(v: &mut Vec<T>, keep: usize) {
    if v.len() > keep {
        v.drain(..v.len() - keep);
    }
}

impl CycleInputs for QueuedInputs {
    fn goals(&mut self, take: &mut dyn FnMut(&NavGoal)) {
        self.goals.drain(..).for_each(|g| take(&g));
    }

    fn scans(&mut self, take: &mut dyn FnMut(&LaserScan)) {
        self.scans.drain(..).for_each(|s| take(&s));
    }

    fn odometry(&mut self, take: &mut dyn FnMut(&Odometry)) {
        self.odometry.drain(..).for_each(|o| take(&o));
    }

    fn drive_states(&mut self, take: &mut dyn FnMut(&DriveState)) {
        self.drive.drain(..).for_each(|d| take(&d));
    }

    fn localizations(&mut self, take: &mut dyn FnMut(&Localization)) {
        self.localization.drain(..).for_each(|l| take(&l));
    }
}

/// The navigator and what the cycle keeps between cycles (the newest accepted scan).
pub struct PlannerCycle {
    nav: Navigator,
    scan: Box<LaserScan>,
}

impl PlannerCycle {
    /// Sized from `cfg`, before the first cycle.
    pub fn new(cfg: &ServiceConfig) -> Self {
        Self { nav: Navigator::new(cfg), scan: Box::new(LaserScan::EMPTY) }
    }

    /// The navigator.
    pub fn nav(&self) -> &Navigator {
        &self.nav
    }

    /// The navigator, e.g. to drain its events.
    pub fn nav_mut(&mut self) -> &mut Navigator {
        &mut self.nav
    }

    /// One cycle at `now_ns`: the global answer that arrived, then the inputs (goals, scans,
    /// odometry, drive state, localisation, each copied to `rec`, the flight recorder's record of the cycle), then the
    /// navigator with the newest accepted scan of this cycle, then the global request it made.
    pub fn step(
        &mut self,
        now_ns: u64,
        inputs: &mut impl CycleInputs,
        global: &mut impl GlobalLink,
        mut rec: Option<&mut CycleRecord>,
    ) -> NavOutput {
        let nav = &mut self.nav;
        if let Some(answer) = global.answer() {
            nav.accept_global(answer);
        }
        inputs.goals(&mut |g| take_goal(nav, rec.as_deref_mut(), g, now_ns));
        let mut have_scan = false;
        let latest = &mut *self.scan;
        inputs.scans(&mut |s| have_scan |= take_scan(nav, rec.as_deref_mut(), s, now_ns, latest));
        inputs.odometry(&mut |o| take_odometry(nav, rec.as_deref_mut(), o, now_ns));
        inputs.drive_states(&mut |d| take_drive_state(nav, rec.as_deref_mut(), d));
        inputs.localizations(&mut |l| take_localization(nav, rec.as_deref_mut(), l, now_ns));
        let out = nav.cycle(now_ns, have_scan.then_some(&*self.scan));
        if let Some(req) = nav.take_request() {
            global.request(req);
        }
        out
    }
}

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

/// A driver-shim state the cycle received: recorded, then to the navigator.
pub fn take_drive_state(nav: &mut Navigator, rec: Option<&mut CycleRecord>, d: &DriveState) {
    if let Some(r) = rec {
        r.drive_state(d);
    }
    nav.take_drive_state(d);
}

/// A localisation the cycle received: recorded, then to the navigator (a rejection is counted
/// and reported by the navigator itself).
pub fn take_localization(nav: &mut Navigator, rec: Option<&mut CycleRecord>, l: &Localization, now_ns: u64) {
    if let Some(r) = rec {
        r.localization(l);
    }
    let _ = nav.take_localization(l, now_ns);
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

/// Fills `g` with the gaps the planner planned through in this cycle (none when it did not plan,
/// or for the DWA baseline), in the robot frame of the cycle's pose, with each trajectory's
/// feasibility and score and the one switched to.
pub fn fill_gaps(g: &mut Gaps, now_ns: u64, cycle: u64, out: &NavOutput, nav: &Navigator) {
    g.stamp_ns = now_ns;
    g.goal_id = out.goal_id;
    g.cycle = cycle;
    g.candidate = out.candidate.code();
    g.chosen = NO_GAP_CHOSEN;
    g.gap_count = 0;
    g.raw_gaps = 0;
    let pg = match nav.planner().potential_gap() {
        Some(pg) if !matches!(out.candidate, Candidate::NotPlanned | Candidate::Sampled) => pg,
        _ => return,
    };
    let pose = pg.pose().unwrap_or_default();
    g.pose = Pose2D { x: pose.x, y: pose.y, yaw: pose.yaw };
    g.raw_gaps = pg.output().raw_gaps;
    let chosen = match pg.output().decision {
        crate::pg::Decision::Switched { gap } => Some(gap),
        _ => None,
    };
    let scores = pg.scores();
    for (k, gap) in pg.gaps().iter().enumerate().take(MAX_GAPS) {
        let score = scores.get(k);
        let mut flags = 0;
        for (set, bit) in [
            (gap.source.radial, gap_flags::RADIAL),
            (gap.converted, gap_flags::CONVERTED),
            (gap.closed, gap_flags::CLOSED),
            (gap.extended, gap_flags::EXTENDED),
            (gap.direct, gap_flags::DIRECT),
            (score.is_some_and(|s| s.feasible), gap_flags::FEASIBLE),
            (chosen == Some(k), gap_flags::CHOSEN),
            (pg.direct_goal_index() == Some(k), gap_flags::DIRECT_GOAL_CANDIDATE),
        ] {
            if set {
                flags |= bit;
            }
        }
        g.gaps[k] = GapEntry {
            right_x: gap.p1.x as f32,
            right_y: gap.p1.y as f32,
            left_x: gap.p2.x as f32,
            left_y: gap.p2.y as f32,
            goal_x: gap.goal.x as f32,
            goal_y: gap.goal.y as f32,
            origin_x: gap.origin.x as f32,
            origin_y: gap.origin.y as f32,
            score: score.map_or(f32::NEG_INFINITY, |s| s.value as f32),
            flags,
        };
        g.gap_count += 1;
    }
    if let Some(k) = chosen.filter(|&k| k < g.gap_count as usize) {
        g.chosen = k as u32;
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
    /// Compute time of this cycle \[ns\].
    pub compute_ns: u64,
    /// Worst compute time since start \[ns\].
    pub worst_compute_ns: u64,
    /// Deadline overruns since start.
    pub deadline_overruns: u64,
    /// Allocations and loans of this cycle.
    pub allocs: AllocCounts,
    /// Heap allocations in all cycles after warm-up.
    pub heap_allocs_after_warmup: u64,
    /// Ages of the scan and odometry planned with when the command was published ([`input_ages`]).
    pub input_ages_ns: (u64, u64),
}

/// Ages at `at_ns` of the scan and the odometry the navigator planned with \[ns\]: u64::MAX for
/// an input never received, 0 for a stamp ahead of `at_ns` (the sender's clock is ahead).
pub fn input_ages(nav: &Navigator, at_ns: u64) -> (u64, u64) {
    let age = |stamp: Option<u64>| stamp.map_or(u64::MAX, |t| at_ns.saturating_sub(t));
    let (scan, odom) = nav.input_stamps();
    (age(scan), age(odom))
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
        invalid_beams: nav.scan_invalid_beams(),
        replans: nav.replans(),
        distance_to_goal: out.distance_to_goal,
        candidate: out.candidate.code(),
        candidate_flags: out.candidate_flags(),
        cycle_pool_allocs: u32_of(f.allocs.pool),
        cycle_loans: u32_of(f.allocs.loans),
        scan_age_ns: f.input_ages_ns.0,
        odom_age_ns: f.input_ages_ns.1,
    }
}
