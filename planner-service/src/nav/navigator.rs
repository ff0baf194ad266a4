//! The navigator: goals, input checks, stale sensors, global paths and local goals, progress and
//! abort, around the local planner.

use interfaces::msg::{
    Candidate, DriveState, GoalCommand, GoalFrame, LaserScan, Localization, NavGoal, Odometry, PlannerState,
    StatusReason, candidate_flags, drive_flags,
};
use interfaces::validate::{self, StampError, StampPolicy, StreamClock};

use super::alignment::{Alignment, Freshness};
use super::events::{GoalRejection, LocalizationRejection, NavEvent, OdometryRejection, ScanRejection};
use super::global_link::{GlobalOutcome, GlobalRequest, GlobalResult};
use super::local_planner::LocalPlanner;
use crate::config::ServiceConfig;
use crate::fixed::FixedVec;
use crate::geometry::{Pose, V2, dir};
use crate::global::{self, PlanError};
use crate::pg::{Decision, PlanInput, PlanOutput};
use crate::safety::Command;

#[derive(Debug, Clone, Copy)]
struct ActiveGoal {
    id: u64,
    /// Position in `frame` \[m\].
    x: f64,
    y: f64,
    frame: GoalFrame,
    /// When the goal was accepted (a map-frame goal waits for a localisation from then).
    accepted_ns: u64,
    tolerance: f64,
    /// Smallest distance still to go seen so far (along the global path when there is one).
    best_to_go: f64,
    last_progress_ns: u64,
}

/// The result of one navigation cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavOutput {
    /// Command for the base (robot frame).
    pub command: Command,
    /// State after the cycle.
    pub state: PlannerState,
    /// Why, where it matters.
    pub reason: StatusReason,
    /// Goal the state refers to.
    pub goal_id: u64,
    /// Distance to the goal \[m\] (NaN without one).
    pub distance_to_goal: f64,
    /// The local planner's figures (zero when it did not run).
    pub plan: PlanOutput,
    /// The local planner ran this cycle.
    pub planned: bool,
    /// Beams read as no return in the scan of this cycle.
    pub invalid_beams: u32,
    /// The candidate executed ([`Candidate::NotPlanned`] when the local planner did not run).
    pub candidate: Candidate,
    /// The trajectory executed, new or kept, came from the direct-goal candidate.
    pub direct_goal_trajectory: bool,
}

impl NavOutput {
    /// [`candidate_flags`] of the cycle, from the plan and the command finally given.
    pub fn candidate_flags(&self) -> u32 {
        let mut f = 0;
        if self.planned && self.plan.relaxed {
            f |= candidate_flags::RELAXED;
        }
        if self.candidate == Candidate::NoneFeasible && self.command.omega != 0.0 {
            f |= candidate_flags::LOOK_AROUND;
        }
        if self.direct_goal_trajectory {
            f |= candidate_flags::DIRECT_GOAL_TRAJECTORY;
        }
        f
    }
}

/// Navigation state and the local planner.
#[derive(Debug)]
pub struct Navigator {
    cfg: crate::config::NavConfig,
    replan_period_ns: u64,
    lookahead: f64,
    planner: LocalPlanner,
    odom_twist: Command,
    goal: Option<ActiveGoal>,
    status_goal: u64,
    state: PlannerState,
    reason: StatusReason,
    recent_ids: heapless::Deque<u64, 16>,
    odom: Option<(u64, Pose)>,
    jump_candidate: Option<Pose>,
    /// The newest accepted scan's stamp carried onto the navigator's clock (its age).
    scan_stamp: Option<u64>,
    /// The newest accepted odometry's stamp carried onto the navigator's clock.
    odom_local: Option<u64>,
    /// Each input stream's stamps against the navigator's clock, across clock steps.
    scan_clock: StreamClock,
    odom_clock: StreamClock,
    goal_clock: StreamClock,
    /// The global path in the odom frame (what the local planner follows), converted from
    /// `path_planned` with the transform of `path_alignment`.
    path: FixedVec<(f64, f64)>,
    /// The global path as planned: in the map frame when a transform is held, else odom.
    path_planned: FixedVec<(f64, f64)>,
    /// The [`Alignment::version`] `path` was converted with.
    path_alignment: u64,
    /// The map -> odom transform from `pgap/localization` (identity without one).
    alignment: Alignment,
    /// How long a map-frame goal waits for a first transform \[ns\].
    localization_wait_ns: u64,
    /// Path length from the start of `path` to each of its points [m].
    path_length: FixedVec<f64>,
    have_path: bool,
    /// A new path arrived since the last cycle.
    path_changed: bool,
    /// Counts the changes of [`Navigator::path`] (a new path, or the path dropped).
    path_version: u64,
    global_failures: u32,
    request: GlobalRequest,
    request_due: bool,
    last_request_ns: u64,
    awaiting: u64,
    /// See [`Navigator::scan_invalid_beams`].
    scan_invalid_beams: u32,
    blocked_since: Option<u64>,
    local_goal: Option<V2>,
    rejected_scans: u64,
    rejected_odometry: u64,
    rejected_goals: u64,
    replans: u32,
    /// The executing trajectory came from the direct-goal candidate (what a kept cycle follows).
    executing_direct: bool,
    /// The base's latched motor fault, from the newest `pgap/drive_state` (`None`: none).
    drive_fault: Option<u32>,
    events: FixedVec<NavEvent>,
}

/// Capacity of the global path buffer \[points\].
pub const MAX_PATH_POINTS: usize = 16_384;

impl Navigator {
    /// A navigator for `cfg` (validated).
    pub fn new(cfg: &ServiceConfig) -> Self {
        let bins = cfg.planner.egocircle.bins;
        let lookahead = if cfg.navigation.lookahead > 0.0 {
            cfg.navigation.lookahead
        } else {
            0.9 * cfg.planner.egocircle.max_depth
        };
        Self {
            cfg: cfg.navigation.clone(),
            replan_period_ns: (cfg.global.replan_period * 1e9) as u64,
            lookahead,
            planner: LocalPlanner::new(cfg),
            odom_twist: Command::STOP,
            goal: None,
            status_goal: 0,
            state: PlannerState::Idle,
            reason: StatusReason::None,
            recent_ids: heapless::Deque::new(),
            odom: None,
            jump_candidate: None,
            scan_stamp: None,
            odom_local: None,
            scan_clock: StreamClock::default(),
            odom_clock: StreamClock::default(),
            goal_clock: StreamClock::default(),
            path: FixedVec::with_capacity(MAX_PATH_POINTS),
            path_planned: FixedVec::with_capacity(MAX_PATH_POINTS),
            path_alignment: 0,
            alignment: Alignment::new(cfg),
            localization_wait_ns: (cfg.localization.wait_timeout * 1e9) as u64,
            path_length: FixedVec::with_capacity(MAX_PATH_POINTS),
            have_path: false,
            path_changed: false,
            path_version: 0,
            global_failures: 0,
            request: GlobalRequest::new(bins),
            request_due: false,
            last_request_ns: 0,
            awaiting: 0,
            scan_invalid_beams: 0,
            blocked_since: None,
            local_goal: None,
            rejected_scans: 0,
            rejected_odometry: 0,
            rejected_goals: 0,
            replans: 0,
            executing_direct: false,
            drive_fault: None,
            events: FixedVec::with_capacity(64),
        }
    }

    fn event(&mut self, e: NavEvent) {
        let _ = self.events.push(e);
    }

    /// Events recorded since the last call (the daemon logs them outside the cycle).
    pub fn drain_events(&mut self, mut f: impl FnMut(NavEvent)) {
        for e in self.events.iter() {
            f(*e);
        }
        self.events.clear();
    }

    /// The local planner.
    pub fn planner(&self) -> &LocalPlanner {
        &self.planner
    }

    /// The global path in use (odom frame).
    pub fn path(&self) -> &[(f64, f64)] {
        if self.have_path { self.path.as_slice() } else { &[] }
    }

    /// Changes whenever [`Navigator::path`] does (for publishing it only when it changed).
    pub fn path_version(&self) -> u64 {
        self.path_version
    }

    fn drop_path(&mut self) {
        if self.have_path {
            self.have_path = false;
            self.path_version += 1;
        }
    }

    /// Scans rejected since start.
    pub fn rejected_scans(&self) -> u64 {
        self.rejected_scans
    }

    /// Odometry messages rejected since start.
    pub fn rejected_odometry(&self) -> u64 {
        self.rejected_odometry
    }

    /// Goals rejected since start.
    pub fn rejected_goals(&self) -> u64 {
        self.rejected_goals
    }

    /// Global replans requested for the current goal.
    pub fn replans(&self) -> u32 {
        self.replans
    }

    /// The goal being pursued, as a navigate message (flight recorder logs start with it).
    pub fn active_goal(&self) -> Option<NavGoal> {
        self.goal.map(|g| NavGoal {
            stamp_ns: 0,
            goal_id: g.id,
            x: g.x,
            y: g.y,
            yaw: 0.0,
            tolerance: g.tolerance,
            command: 0,
            frame: g.frame.code(),
        })
    }

    /// The map -> odom transform held (identity, `None`, without a localiser).
    pub fn alignment(&self) -> &Alignment {
        &self.alignment
    }

    /// Localisation messages rejected since start.
    pub fn rejected_localizations(&self) -> u64 {
        self.alignment.rejected()
    }

    /// Checks and takes a localisation message (`pgap/localization`). Rejections are counted and
    /// reported; the transform is used from this cycle on.
    pub fn take_localization(&mut self, loc: &Localization, now_ns: u64) -> Result<(), LocalizationRejection> {
        let first = !self.alignment.is_known();
        match self.alignment.take(loc, now_ns) {
            Ok(t) => {
                self.note_step("localization", t.clock_step_ns);
                if first {
                    let m = &loc.map_from_odom;
                    self.event(NavEvent::LocalizationStarted { x: m.x, y: m.y, yaw: m.yaw });
                }
                Ok(())
            }
            Err(e) => {
                self.event(NavEvent::LocalizationRejected(e));
                Err(e)
            }
        }
    }

    /// The goal's position in the odom frame with the transform held; `None` for a map-frame
    /// goal before any transform arrived.
    fn goal_in_odom(&self, g: &ActiveGoal) -> Option<V2> {
        let p = V2::new(g.x, g.y);
        match g.frame {
            GoalFrame::Odom => Some(p),
            GoalFrame::Map => self.alignment.is_known().then(|| self.alignment.to_odom(p)),
        }
    }

    /// Re-derives the odom-frame path from the planned one when the transform changed.
    fn convert_path(&mut self) {
        self.path_alignment = self.alignment.version();
        let _ = self.path.copy_from(self.path_planned.as_slice());
        if self.alignment.is_known() {
            for p in self.path.as_mut_slice() {
                let q = self.alignment.to_odom(V2::new(p.0, p.1));
                *p = (q.x, q.y);
            }
        }
    }

    /// True if `id` is the active goal or one of the recently received ones (a cancel naming it
    /// is not a mistake).
    pub fn knows_goal(&self, id: u64) -> bool {
        self.goal.is_some_and(|g| g.id == id) || self.recent_ids.iter().any(|&r| r == id)
    }

    /// The local goal of the last planning cycle (odom frame).
    pub fn local_goal(&self) -> Option<V2> {
        self.local_goal
    }

    /// The latest accepted odometry pose.
    pub fn pose(&self) -> Option<Pose> {
        self.odom.map(|(_, p)| p)
    }

    /// Stamps of the newest accepted scan and odometry \[ns\], carried onto the navigator's
    /// clock: what the next plan uses, and what its age is measured from.
    pub fn input_stamps(&self) -> (Option<u64>, Option<u64>) {
        (self.scan_stamp, self.odom_local)
    }

    /// Steps of the input streams' clocks taken so far (scan, odometry and goals).
    pub fn clock_steps(&self) -> u64 {
        self.scan_clock.steps() + self.odom_clock.steps() + self.goal_clock.steps() + self.alignment.clock_steps()
    }

    fn stamp_policy(&self) -> StampPolicy {
        StampPolicy {
            max_age_ns: (self.cfg.max_sensor_age * 1e9) as u64,
            max_future_ns: (self.cfg.max_future * 1e9) as u64,
        }
    }

    /// Checks a received scan; `Ok` if it may be used this cycle. Rejections are counted.
    pub fn check_scan(&mut self, scan: &LaserScan, now_ns: u64) -> Result<(), ScanRejection> {
        let policy = self.stamp_policy();
        let r = validate::check_scan_bounds(scan)
            .map_err(ScanRejection::Invalid)
            .and_then(|_| self.scan_clock.check(&policy, scan.stamp_ns, now_ns).map_err(ScanRejection::Stamp));
        match r {
            Ok(t) => {
                self.scan_stamp = Some(t.local_stamp_ns);
                self.note_step("scan", t.clock_step_ns);
                Ok(())
            }
            Err(e) => {
                self.rejected_scans += 1;
                self.event(NavEvent::ScanRejected(e));
                Err(e)
            }
        }
    }

    /// Checks and takes a received odometry message. Rejections are counted.
    pub fn take_odometry(&mut self, odom: &Odometry, now_ns: u64) -> Result<(), OdometryRejection> {
        validate::check_odometry_bounds(odom).map_err(OdometryRejection::Invalid).inspect_err(|&e| {
            self.rejected_odometry += 1;
            self.event(NavEvent::OdometryRejected(e));
        })?;
        // The stamp is checked on a copy of the stream's clock: a jumped pose rejected below
        // must not move the clock on.
        let mut clock = self.odom_clock;
        let stamp = match clock.check(&self.stamp_policy(), odom.stamp_ns, now_ns) {
            Ok(t) => t,
            Err(e) => {
                self.odom_clock = clock;
                let e = OdometryRejection::Stamp(e);
                self.rejected_odometry += 1;
                self.event(NavEvent::OdometryRejected(e));
                return Err(e);
            }
        };
        let pose = Pose::new(odom.pose.x, odom.pose.y, odom.pose.yaw);
        if let Some((_, prev)) = self.odom
            && (pose.pos() - prev.pos()).norm() > self.cfg.max_odom_jump
        {
            // A single jump is rejected; a second message agreeing with the jumped pose means
            // the odometry was reset: accept it, and forget what was seen in the old frame.
            let agrees = self.jump_candidate.is_some_and(|c| (c.pos() - pose.pos()).norm() <= self.cfg.max_odom_jump);
            if !agrees {
                self.jump_candidate = Some(pose);
                self.rejected_odometry += 1;
                self.event(NavEvent::OdometryRejected(OdometryRejection::Jump));
                return Err(OdometryRejection::Jump);
            }
            self.planner.reset();
            self.drop_path();
            self.request_due = self.goal.is_some();
            self.event(NavEvent::OdometryReset);
            if self.alignment.forget(stamp.local_stamp_ns) {
                self.event(NavEvent::LocalizationDropped);
            }
        }
        self.jump_candidate = None;
        self.odom_clock = clock;
        self.note_step("odometry", stamp.clock_step_ns);
        self.odom = Some((odom.stamp_ns, pose));
        self.odom_local = Some(stamp.local_stamp_ns);
        self.odom_twist = Command { v_x: odom.twist.v_x, v_y: odom.twist.v_y, omega: odom.twist.omega };
        Ok(())
    }

    /// Takes the driver shim's state: while it reports a latched motor fault
    /// (`drive_flags::FAULT`) the navigator commands zero and reports
    /// [`StatusReason::DriveFault`]; a state without the flag (a restarted shim) clears it. The
    /// flag decides, whatever the code says: an unknown fault code is still a fault.
    pub fn take_drive_state(&mut self, d: &DriveState) {
        let fault = (d.flags & drive_flags::FAULT != 0).then_some(d.fault);
        if fault != self.drive_fault {
            self.event(match fault {
                Some(code) => NavEvent::DriveFault { code },
                None => NavEvent::DriveFaultCleared,
            });
        }
        self.drive_fault = fault;
    }

    /// The base's latched motor fault code, if it reports one.
    pub fn drive_fault(&self) -> Option<u32> {
        self.drive_fault
    }

    /// Handles a goal message (navigate or cancel). Rejections are counted. Re-sent goals (an
    /// id seen recently) are ignored, so a sender may repeat a goal until it shows in the status.
    pub fn on_goal(&mut self, goal: &NavGoal, now_ns: u64) {
        let command = match validate::check_goal(goal) {
            Ok(c) => c,
            Err(e) => {
                self.rejected_goals += 1;
                self.event(NavEvent::GoalRejected(GoalRejection::Invalid(e)));
                return;
            }
        };
        let policy = StampPolicy {
            max_age_ns: (self.cfg.max_goal_age * 1e9) as u64,
            max_future_ns: (self.cfg.max_future * 1e9) as u64,
        };
        // Goals are ordered by id, not by stamp: a repeated stamp is no rejection.
        match self.goal_clock.check(&policy, goal.stamp_ns, now_ns) {
            Ok(t) => self.note_step("goal", t.clock_step_ns),
            Err(StampError::OutOfOrder { .. }) => {}
            Err(e) => {
                self.rejected_goals += 1;
                self.event(NavEvent::GoalRejected(GoalRejection::Stamp(e)));
                return;
            }
        }
        match command {
            GoalCommand::Cancel => {
                let active = self.goal.map_or(0, |g| g.id);
                if active != 0 && (goal.goal_id == 0 || goal.goal_id == active) {
                    self.end_goal(StatusReason::Cancelled, PlannerState::Idle);
                } else if goal.goal_id != 0 && !self.knows_goal(goal.goal_id) {
                    // A cancel that names a goal this planner never had is a sender's mistake
                    // worth seeing; a repeated cancel of a finished goal (or a "cancel any" with
                    // nothing active) is idempotent, like a re-sent goal.
                    self.rejected_goals += 1;
                    self.event(NavEvent::GoalRejected(GoalRejection::UnknownCancel { id: goal.goal_id, active }));
                }
            }
            GoalCommand::Navigate => {
                if self.recent_ids.iter().any(|&id| id == goal.goal_id) {
                    return;
                }
                if self.recent_ids.is_full() {
                    self.recent_ids.pop_front();
                }
                let _ = self.recent_ids.push_back(goal.goal_id);
                if self.goal.is_some() {
                    self.end_goal(StatusReason::Preempted, PlannerState::Idle);
                }
                let tolerance = if goal.tolerance > 0.0 { goal.tolerance } else { self.cfg.goal_tolerance };
                // check_goal accepted the frame code.
                let frame = GoalFrame::from_code(goal.frame).unwrap_or(GoalFrame::Odom);
                self.goal = Some(ActiveGoal {
                    id: goal.goal_id,
                    x: goal.x,
                    y: goal.y,
                    frame,
                    accepted_ns: now_ns,
                    tolerance,
                    best_to_go: f64::INFINITY,
                    last_progress_ns: now_ns,
                });
                self.status_goal = goal.goal_id;
                self.planner.reset_trajectory();
                self.drop_path();
                self.global_failures = 0;
                self.replans = 0;
                self.blocked_since = None;
                self.request_due = true;
                // An answer still outstanding for an older goal must not delay this one's plan.
                self.awaiting = 0;
                self.set_state(PlannerState::Navigating, StatusReason::None);
                self.event(NavEvent::GoalAccepted { id: goal.goal_id, x: goal.x, y: goal.y, frame });
            }
        }
    }

    /// Reports a step of an input stream's clock (`step_ns` 0: none).
    fn note_step(&mut self, input: &'static str, step_ns: i64) {
        if step_ns != 0 {
            self.event(NavEvent::ClockStep { input, step_ns });
        }
    }

    fn set_state(&mut self, state: PlannerState, reason: StatusReason) {
        if state != self.state || reason != self.reason {
            self.state = state;
            self.reason = reason;
            self.event(NavEvent::State { state, reason });
        }
    }

    fn end_goal(&mut self, reason: StatusReason, state: PlannerState) {
        if let Some(g) = self.goal.take() {
            // A reached goal has its own event; `GoalEnded` is for the goals that were not.
            if state != PlannerState::GoalReached {
                self.event(NavEvent::GoalEnded { id: g.id, reason });
            }
            self.status_goal = g.id;
        }
        self.planner.reset_trajectory();
        self.drop_path();
        self.awaiting = 0;
        self.set_state(state, reason);
    }

    /// Takes the global planner's answer (ignored unless it is for the current goal).
    pub fn accept_global(&mut self, result: &GlobalResult) {
        if result.request_seq != 0 && result.request_seq == self.awaiting {
            self.awaiting = 0;
        }
        let Some(g) = self.goal else { return };
        if result.request_seq == 0 || result.goal_id != g.id {
            return;
        }
        match result.outcome {
            GlobalOutcome::Planned => {
                // Planned in the map frame when a transform is held: into odom for the local
                // planner (a rigid motion: the lengths below are the same in both frames).
                let _ = self.path_planned.copy_from(result.path.as_slice());
                self.convert_path();
                self.path_length.clear();
                let mut total = 0.0;
                let mut prev: Option<(f64, f64)> = None;
                for &p in self.path.as_slice() {
                    if let Some(q) = prev {
                        total += (p.0 - q.0).hypot(p.1 - q.1);
                    }
                    let _ = self.path_length.push(total);
                    prev = Some(p);
                }
                self.have_path = true;
                self.path_changed = true;
                self.path_version += 1;
                self.global_failures = 0;
            }
            GlobalOutcome::Failed(e) => {
                self.global_failures += 1;
                self.event(NavEvent::GlobalFailed(e));
                let give_up =
                    matches!(e, PlanError::GoalOutsideGrid { .. }) || self.global_failures >= self.cfg.global_failures;
                if give_up {
                    let reason = match e {
                        PlanError::GoalOutsideGrid { .. } | PlanError::GoalInObstacle { .. } => {
                            StatusReason::InvalidGoal
                        }
                        _ => StatusReason::NoGlobalPath,
                    };
                    self.end_goal(reason, PlannerState::Aborted);
                }
            }
        }
    }

    /// The global request produced by the last cycle, if one is due: the caller runs it and
    /// hands the answer to [`Navigator::accept_global`] before the next cycle.
    pub fn take_request(&mut self) -> Option<&GlobalRequest> {
        if self.request.seq != 0 && self.awaiting == self.request.seq && self.request_due {
            self.request_due = false;
            Some(&self.request)
        } else {
            None
        }
    }

    /// Sequence of the request whose answer is outstanding (0: none).
    pub fn awaiting(&self) -> u64 {
        self.awaiting
    }

    /// Runs one cycle at `now_ns` with the newest accepted scan (if a new one arrived).
    pub fn cycle(&mut self, now_ns: u64, scan: Option<&LaserScan>) -> NavOutput {
        let out = self.cycle_with(now_ns, scan);
        if scan.is_some() {
            self.scan_invalid_beams = out.invalid_beams;
        }
        out
    }

    /// Beams read as "no return" in the last scan a cycle took in (`PlannerStatus`: the count
    /// stays until the next scan, so that a cycle without a new scan does not read 0).
    pub fn scan_invalid_beams(&self) -> u32 {
        self.scan_invalid_beams
    }

    fn cycle_with(&mut self, now_ns: u64, scan: Option<&LaserScan>) -> NavOutput {
        let max_age = (self.cfg.max_sensor_age * 1e9) as u64;
        let stale = |stamp: Option<u64>| stamp.is_none_or(|s| now_ns.saturating_sub(s) > max_age);
        let odom_stale = stale(self.odom_local);
        let scan_stale = stale(self.scan_stamp);
        match self.alignment.check_age(now_ns) {
            Some(Freshness::BecameStale { age_ns }) => {
                let spells = self.alignment.stale_spells();
                self.event(NavEvent::LocalizationStale { age_ns, spells });
            }
            Some(Freshness::Fresh) => self.event(NavEvent::LocalizationFresh),
            None => {}
        }
        if self.have_path && self.path_alignment != self.alignment.version() {
            // A new correction: the path keeps its place in the map, so its odom one moves. It is
            // published again if it did (a rigid motion that keeps both ends in place moves
            // nothing; a localiser resending the same transform changes nothing).
            let ends = |p: &[(f64, f64)]| (p.first().copied(), p.last().copied());
            let before = ends(self.path.as_slice());
            self.convert_path();
            if ends(self.path.as_slice()) != before {
                self.path_version += 1;
            }
        }
        let mut out = NavOutput {
            command: Command::STOP,
            state: self.state,
            reason: self.reason,
            goal_id: self.status_goal,
            distance_to_goal: f64::NAN,
            plan: PlanOutput::default(),
            planned: false,
            invalid_beams: 0,
            candidate: Candidate::NotPlanned,
            direct_goal_trajectory: false,
        };

        if self.drive_fault.is_some() {
            // The base cannot follow: stop, keep the goal and freeze its timers (like stale
            // sensors) until the shim restarts without the fault; perception stays current.
            if let Some(g) = &mut self.goal {
                g.last_progress_ns = now_ns;
            }
            self.blocked_since = None;
            self.set_state(PlannerState::Fault, StatusReason::DriveFault);
            if let (Some((_, pose)), Some(scan)) = (self.odom, scan) {
                out.invalid_beams = self.planner.observe(Some(scan), pose).invalid_beams;
            }
            out.state = self.state;
            out.reason = self.reason;
            return out;
        }
        if odom_stale || scan_stale {
            // Stop until fresh data returns; the goal stays, and its timers do not run.
            if let Some(g) = &mut self.goal {
                g.last_progress_ns = now_ns;
            }
            self.blocked_since = None;
            let reason = if odom_stale { StatusReason::OdometryStale } else { StatusReason::ScanStale };
            self.set_state(PlannerState::SensorStale, reason);
            if let (Some((_, pose)), Some(scan)) = (self.odom, scan) {
                out.invalid_beams = self.planner.observe(Some(scan), pose).invalid_beams;
            }
            out.state = self.state;
            out.reason = self.reason;
            return out;
        }
        let Some((_, pose)) = self.odom else {
            return out;
        };

        let Some(goal) = self.goal else {
            // Idle or finished: keep perception current, command zero.
            if self.state == PlannerState::SensorStale || self.reason == StatusReason::DriveFault {
                self.set_state(PlannerState::Idle, StatusReason::None);
            }
            out.invalid_beams = self.planner.observe(scan, pose).invalid_beams;
            out.state = self.state;
            out.reason = self.reason;
            return out;
        };
        let Some(goal_p) = self.goal_in_odom(&goal) else {
            // A map-frame goal and no localisation yet: no guess (odom is not the map); stop,
            // keep perception current, and give the goal up if none arrives in time.
            if now_ns.saturating_sub(goal.accepted_ns) > self.localization_wait_ns {
                self.end_goal(StatusReason::NoLocalization, PlannerState::Aborted);
            } else {
                if let Some(g) = &mut self.goal {
                    g.last_progress_ns = now_ns;
                }
                self.set_state(PlannerState::SensorStale, StatusReason::NoLocalization);
            }
            out.invalid_beams = self.planner.observe(scan, pose).invalid_beams;
            out.state = self.state;
            out.reason = self.reason;
            return out;
        };
        // The goal in odom, converted with the newest transform every cycle, so that it follows
        // the correction; distances are the same in both frames, so "reached" is judged in the
        // goal's own frame.
        let distance = (goal_p - pose.pos()).norm();
        out.distance_to_goal = distance;
        if !distance.is_finite() {
            // A goal near the largest f64: no arithmetic towards it means anything.
            self.end_goal(StatusReason::InvalidGoal, PlannerState::Aborted);
            out.state = self.state;
            out.reason = self.reason;
            return out;
        }

        if distance <= goal.tolerance {
            self.end_goal(StatusReason::None, PlannerState::GoalReached);
            self.event(NavEvent::GoalReached { id: goal.id });
            out.invalid_beams = self.planner.observe(scan, pose).invalid_beams;
            out.state = self.state;
            out.reason = self.reason;
            out.goal_id = goal.id;
            return out;
        }
        // Progress is measured along the global path: a route may lead away from the goal before
        // it turns back. A new, longer path (a detour around something newly seen) becomes the
        // new reference without restarting the timer.
        let to_go = self.to_go_along_path(pose.pos()).unwrap_or(distance);
        let new_path = core::mem::take(&mut self.path_changed);
        if let Some(g) = &mut self.goal {
            if new_path && to_go > g.best_to_go {
                g.best_to_go = to_go;
            }
            if to_go < g.best_to_go - self.cfg.progress_distance || g.best_to_go.is_infinite() {
                g.best_to_go = to_go;
                g.last_progress_ns = now_ns;
            } else if now_ns.saturating_sub(g.last_progress_ns) > (self.cfg.progress_timeout * 1e9) as u64 {
                self.end_goal(StatusReason::NoProgress, PlannerState::Aborted);
                out.state = self.state;
                out.reason = self.reason;
                return out;
            }
        }

        // The local goal: the farthest clear global-path point within reach, else the goal's
        // direction clamped to the reach.
        let to_robot = pose.inverse();
        let ego = self.planner.egocircle();
        let local_goal = if self.have_path {
            let path = self.path.as_slice();
            let robot = (pose.x, pose.y);
            global::local_goal(path, robot, self.lookahead, |p| ego.is_visible(to_robot.apply(V2::new(p.0, p.1))))
                .or_else(|| global::local_goal(path, robot, self.lookahead, |_| true))
                .map(|p| V2::new(p.0, p.1))
        } else {
            None
        };
        let local_goal = local_goal.unwrap_or_else(|| {
            let d = goal_p - pose.pos();
            if distance > self.lookahead { pose.pos() + d * (self.lookahead / distance) } else { goal_p }
        });

        self.local_goal = Some(local_goal);
        let path = if self.have_path { self.path.as_slice() } else { &[] };
        let plan = self.planner.plan(&PlanInput { scan, pose, local_goal, velocity: self.odom_twist, path });
        out.plan = plan;
        out.planned = true;
        out.candidate = self.planner.candidate(&plan);
        // A kept trajectory is only ever one switched to earlier (an emptied one cannot be kept).
        match out.candidate {
            Candidate::Kept => {}
            c => self.executing_direct = c == Candidate::DirectGoal,
        }
        out.direct_goal_trajectory = self.executing_direct;
        out.invalid_beams = plan.scan.invalid_beams;
        out.command = plan.command;

        let blocked = plan.decision == Decision::NoFeasibleGap;
        let since_request = now_ns.saturating_sub(self.last_request_ns);
        if blocked {
            let since = *self.blocked_since.get_or_insert(now_ns);
            if now_ns.saturating_sub(since) > (self.cfg.blocked_timeout * 1e9) as u64 {
                self.end_goal(StatusReason::NoFeasibleGap, PlannerState::Aborted);
                out.state = self.state;
                out.reason = self.reason;
                out.command = Command::STOP;
                return out;
            }
            self.set_state(PlannerState::Blocked, StatusReason::NoFeasibleGap);
            // Replan at once when blocked, but not more often than a quarter period.
            if since_request >= self.replan_period_ns / 4 {
                self.request_due = true;
            }
        } else {
            self.blocked_since = None;
            self.set_state(PlannerState::Navigating, StatusReason::None);
        }
        if since_request >= self.replan_period_ns {
            self.request_due = true;
        }
        if self.request_due && self.awaiting == 0 {
            self.fill_request(goal.id, pose, goal_p, now_ns);
        } else {
            self.request_due = false;
        }
        out.state = self.state;
        out.reason = self.reason;
        out
    }

    /// Distance still to go from `p` along the global path (from its nearest point), or `None`
    /// without a path.
    fn to_go_along_path(&self, p: V2) -> Option<f64> {
        if !self.have_path {
            return None;
        }
        let path = self.path.as_slice();
        let lengths = self.path_length.as_slice();
        let (mut best, mut at) = (f64::INFINITY, 0);
        for (i, q) in path.iter().enumerate() {
            let d = (q.0 - p.x).hypot(q.1 - p.y);
            if d < best {
                best = d;
                at = i;
            }
        }
        let total = *lengths.last()?;
        Some(total - lengths[at] + best)
    }

    /// The request in the planning frame: the map frame when a transform is held (where the
    /// known map is, and where what the sensor sees goes into the grid), else odom.
    fn fill_request(&mut self, goal_id: u64, pose: Pose, goal: V2, now_ns: u64) {
        let ego = self.planner.egocircle();
        let a = &self.alignment;
        let r = &mut self.request;
        r.seq += 1;
        r.goal_id = goal_id;
        let start = a.to_map(pose.pos());
        let goal = a.to_map(goal);
        r.start = (start.x, start.y);
        r.goal = (goal.x, goal.y);
        r.sensor_origin = (start.x, start.y);
        r.points.clear();
        for k in 0..ego.bins() as isize {
            let (local, hit) = match ego.point(k) {
                Some(p) => (p, true),
                None => (dir(ego.angle(k)) * ego.max_depth(), false),
            };
            let w = a.to_map(pose.apply(local));
            let _ = r.points.push(((w.x, w.y), hit));
        }
        self.awaiting = r.seq;
        self.last_request_ns = now_ns;
        self.replans += 1;
        self.request_due = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::LocalPlannerKind;
    use interfaces::msg::{Pose2D, Twist2D};
    use interfaces::validate::OdometryError;

    const S: u64 = 1_000_000_000;

    fn odom(t: u64, x: f64, y: f64) -> Odometry {
        Odometry { stamp_ns: t, seq: 0, pose: Pose2D { x, y, yaw: 0.0 }, twist: Twist2D::default() }
    }

    fn empty_scan(t: u64) -> LaserScan {
        let mut s = LaserScan {
            stamp_ns: t,
            angle_min: -core::f32::consts::PI,
            angle_increment: core::f32::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: 360,
            ..LaserScan::EMPTY
        };
        s.ranges[..360].fill(f32::INFINITY);
        s
    }

    fn goal(id: u64, x: f64, y: f64, t: u64) -> NavGoal {
        NavGoal { stamp_ns: t, goal_id: id, x, y, yaw: 0.0, tolerance: 0.0, command: 0, frame: 0 }
    }

    fn nav() -> Navigator {
        Navigator::new(&ServiceConfig::default())
    }

    #[test]
    fn without_sensors_the_state_is_sensor_stale_and_the_command_zero() {
        let mut n = nav();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        let out = n.cycle(S, None);
        assert_eq!(out.state, PlannerState::SensorStale);
        assert_eq!(out.command, Command::STOP);
    }

    #[test]
    fn a_stale_scan_stops_the_robot_until_fresh_data_returns() {
        let mut n = nav();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        let scan = empty_scan(S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        n.check_scan(&scan, S).unwrap();
        let out = n.cycle(S, Some(&scan));
        assert_eq!(out.state, PlannerState::Navigating);
        assert!(out.command.v_x > 0.0 || out.command.omega != 0.0);
        // 0.4 s later only odometry is fresh.
        let t = S + 400_000_000;
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let out = n.cycle(t, None);
        assert_eq!((out.state, out.reason), (PlannerState::SensorStale, StatusReason::ScanStale));
        assert_eq!(out.command, Command::STOP);
        let scan = empty_scan(t);
        n.check_scan(&scan, t).unwrap();
        assert_eq!(n.cycle(t, Some(&scan)).state, PlannerState::Navigating);
    }

    #[test]
    fn a_motor_fault_of_the_base_stops_and_is_reported_until_the_base_clears_it() {
        let mut n = nav();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        let scan = empty_scan(S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        n.check_scan(&scan, S).unwrap();
        assert_eq!(n.cycle(S, Some(&scan)).state, PlannerState::Navigating);
        let faulted = DriveState { flags: drive_flags::FAULT, fault: 2, ..Default::default() };
        n.take_drive_state(&faulted);
        let t = S + 50_000_000;
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let scan = empty_scan(t);
        n.check_scan(&scan, t).unwrap();
        let out = n.cycle(t, Some(&scan));
        assert_eq!((out.state, out.reason), (PlannerState::Fault, StatusReason::DriveFault));
        assert_eq!(out.command, Command::STOP);
        // An unknown code with the flag is a fault too; a state without the flag clears it.
        n.take_drive_state(&DriveState { flags: drive_flags::FAULT, fault: 77, ..Default::default() });
        assert_eq!(n.drive_fault(), Some(77));
        n.take_drive_state(&DriveState { fault: 77, ..Default::default() });
        let t = t + 50_000_000;
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let scan = empty_scan(t);
        n.check_scan(&scan, t).unwrap();
        assert_eq!(n.cycle(t, Some(&scan)).state, PlannerState::Navigating);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        assert!(events.contains(&NavEvent::DriveFault { code: 2 }) && events.contains(&NavEvent::DriveFaultCleared));
    }

    #[test]
    fn reaching_the_goal_stops_and_reports_it() {
        let mut n = nav();
        n.on_goal(&goal(7, 0.3, 0.0, S), S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        let out = n.cycle(S, Some(&scan));
        assert_eq!((out.state, out.goal_id), (PlannerState::GoalReached, 7));
        assert_eq!(out.command, Command::STOP);
        // The same goal re-sent is ignored.
        n.on_goal(&goal(7, 0.3, 0.0, S), S);
        assert_eq!(n.cycle(S, None).state, PlannerState::GoalReached);
    }

    #[test]
    fn malformed_and_stale_inputs_are_rejected_and_counted() {
        let mut n = nav();
        n.on_goal(&goal(1, f64::NAN, 0.0, S), S);
        n.on_goal(&goal(2, 1.0, 0.0, S + 60 * S), S);
        assert_eq!(n.rejected_goals(), 2);
        let mut bad = empty_scan(S);
        bad.beam_count = 0;
        assert!(n.check_scan(&bad, S).is_err());
        assert!(n.check_scan(&empty_scan(S - 2 * S / 3), S).is_err(), "stale");
        assert_eq!(n.rejected_scans(), 2);
        assert!(n.take_odometry(&odom(S, f64::INFINITY, 0.0), S).is_err());
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        assert!(n.take_odometry(&odom(S - 1, 0.0, 0.0), S).is_err(), "backwards");
        assert_eq!(n.rejected_odometry(), 2);
    }

    #[test]
    fn an_odometry_jump_is_rejected_once_then_taken_as_a_reset() {
        let mut n = nav();
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        assert_eq!(n.take_odometry(&odom(S + 10, 50.0, 0.0), S + 10), Err(OdometryRejection::Jump));
        assert_eq!(n.pose().unwrap().x, 0.0);
        n.take_odometry(&odom(S + 20, 50.01, 0.0), S + 20).unwrap();
        assert_eq!(n.pose().unwrap().x, 50.01);
    }

    #[test]
    fn repeated_global_failures_abort_the_goal_with_the_reason() {
        let mut n = nav();
        n.on_goal(&goal(3, 5.0, 0.0, S), S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        for i in 0..3 {
            let t = S + i * S;
            n.take_odometry(&odom(t + 1, 0.0, 0.0), t + 1).unwrap();
            let s = empty_scan(t + 1);
            n.check_scan(&s, t + 1).unwrap();
            n.cycle(t + 1, Some(&s));
            let seq = n.take_request().expect("a request").seq;
            let mut r = GlobalResult::new(16);
            r.request_seq = seq;
            r.goal_id = 3;
            r.outcome = GlobalOutcome::Failed(PlanError::NoPath);
            n.accept_global(&r);
        }
        let out = n.cycle(3 * S, None);
        assert_eq!((out.state, out.reason), (PlannerState::Aborted, StatusReason::NoGlobalPath));
    }

    #[test]
    fn every_cycle_reports_the_candidate_it_executed() {
        let mut n = nav();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        // Without sensor data nothing is planned.
        let out = n.cycle(S, None);
        assert_eq!((out.candidate, out.candidate_flags()), (Candidate::NotPlanned, 0));
        // Open space: a new trajectory through the open-space gap, then it is kept.
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        let out = n.cycle(S, Some(&scan));
        assert_eq!((out.candidate, out.candidate_flags()), (Candidate::Gap, 0), "{:?}", out.plan);
        let t = S + 50_000_000;
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let out = n.cycle(t, None);
        assert_eq!((out.candidate, out.candidate_flags()), (Candidate::Kept, 0), "a kept gap trajectory");
        // Enclosed at 0.3 m: nothing is feasible; the flag tells a look-around turn from a stop.
        let mut boxed = empty_scan(t);
        boxed.ranges[..360].fill(0.3);
        n.check_scan(&boxed, t).unwrap();
        let out = n.cycle(t, Some(&boxed));
        assert_eq!(out.candidate, Candidate::NoneFeasible, "{:?}", out.plan);
        let looking = out.candidate_flags() & candidate_flags::LOOK_AROUND != 0;
        assert_eq!(looking, out.command.omega != 0.0, "{:?}", out.command);
        // The goal reached: not planned again.
        n.on_goal(&goal(2, 0.1, 0.0, t), t);
        assert_eq!(n.cycle(t, None).candidate, Candidate::NotPlanned);
        // A goal 1 m ahead of a long wall lies in no gap: the direct-goal candidate leads there,
        // and the kept cycles after it say that they follow it.
        let mut n = nav();
        n.on_goal(&goal(3, 1.0, 0.0, S), S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let mut wall = empty_scan(S);
        for (i, r) in wall.ranges[..360].iter_mut().enumerate() {
            let c = (-core::f64::consts::PI + i as f64 * core::f64::consts::TAU / 360.0).cos();
            if c > 0.3 {
                *r = (1.5 / c) as f32;
            }
        }
        n.check_scan(&wall, S).unwrap();
        let out = n.cycle(S, Some(&wall));
        assert_eq!(out.candidate, Candidate::DirectGoal, "{:?}", out.plan);
        assert_ne!(out.candidate_flags() & candidate_flags::DIRECT_GOAL_TRAJECTORY, 0);
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let out = n.cycle(t, None);
        assert_eq!(out.candidate, Candidate::Kept);
        assert_ne!(out.candidate_flags() & candidate_flags::DIRECT_GOAL_TRAJECTORY, 0, "kept, still the direct one");
        // DWA's trajectories are velocity samples, not gaps.
        let mut d = Navigator::new(&ServiceConfig { local_planner: LocalPlannerKind::Dwa, ..Default::default() });
        d.on_goal(&goal(1, 3.0, 0.0, S), S);
        d.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        d.check_scan(&scan, S).unwrap();
        assert_eq!(d.cycle(S, Some(&scan)).candidate, Candidate::Sampled);
    }

    #[test]
    fn cancel_stops_and_a_new_goal_preempts() {
        let mut n = nav();
        n.on_goal(&goal(1, 5.0, 0.0, S), S);
        n.on_goal(&goal(2, 5.0, 1.0, S), S);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        assert!(events.contains(&NavEvent::GoalEnded { id: 1, reason: StatusReason::Preempted }));
        n.on_goal(&NavGoal { command: GoalCommand::Cancel.code(), stamp_ns: S, ..Default::default() }, S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        let out = n.cycle(S, Some(&scan));
        assert_eq!((out.state, out.reason, out.goal_id), (PlannerState::Idle, StatusReason::Cancelled, 2));
    }

    #[test]
    fn a_reached_goal_is_reported_as_reached_not_as_ended() {
        let mut n = nav();
        n.on_goal(&goal(7, 0.3, 0.0, S), S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        assert_eq!(n.cycle(S, Some(&scan)).state, PlannerState::GoalReached);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        assert!(events.contains(&NavEvent::GoalReached { id: 7 }), "{events:?}");
        assert!(!events.iter().any(|e| matches!(e, NavEvent::GoalEnded { .. })), "{events:?}");
    }

    #[test]
    fn a_cancel_for_an_unknown_goal_is_counted_and_reported() {
        let mut n = nav();
        let cancel =
            |id| NavGoal { command: GoalCommand::Cancel.code(), goal_id: id, stamp_ns: S, ..Default::default() };
        n.on_goal(&goal(4, 5.0, 0.0, S), S);
        n.on_goal(&cancel(99), S);
        assert_eq!(n.rejected_goals(), 1);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        let why = GoalRejection::UnknownCancel { id: 99, active: 4 };
        assert!(events.contains(&NavEvent::GoalRejected(why)), "{events:?}");
        assert_eq!(why.to_string(), "cancel of goal 99, but the active goal is 4");
        assert!(n.active_goal().is_some(), "the active goal goes on");
        // The real cancel works, and repeating it (or "cancel any" when idle) is idempotent.
        n.on_goal(&cancel(4), S);
        n.on_goal(&cancel(4), S);
        n.on_goal(&cancel(0), S);
        assert!(n.active_goal().is_none());
        assert_eq!(n.rejected_goals(), 1);
    }

    #[test]
    fn odometry_beyond_the_physical_bounds_is_rejected_and_the_robot_stops() {
        let mut n = nav();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        let scan = empty_scan(S);
        n.check_scan(&scan, S).unwrap();
        assert_eq!(n.cycle(S, Some(&scan)).state, PlannerState::Navigating);
        // Twice, so that the jump rule would have taken it as a reset.
        for k in 1..=2 {
            let t = S + k * 50_000_000;
            assert!(matches!(
                n.take_odometry(&odom(t, 1e308, 0.0), t),
                Err(OdometryRejection::Invalid(OdometryError::PoseRange(..)))
            ));
        }
        assert_eq!(n.rejected_odometry(), 2);
        assert_eq!(n.pose().unwrap().x, 0.0);
        let t = S + 400_000_000;
        let scan = empty_scan(t);
        n.check_scan(&scan, t).unwrap();
        let out = n.cycle(t, Some(&scan));
        assert_eq!((out.state, out.reason), (PlannerState::SensorStale, StatusReason::OdometryStale));
        assert_eq!(out.command, Command::STOP);
    }

    fn loc(t: u64, x: f64, y: f64, yaw: f64) -> Localization {
        Localization { stamp_ns: t, seq: 0, map_from_odom: Pose2D { x, y, yaw }, quality: 1.0, flags: 0 }
    }

    fn map_goal(id: u64, x: f64, y: f64, t: u64) -> NavGoal {
        NavGoal { frame: GoalFrame::Map.code(), ..goal(id, x, y, t) }
    }

    /// Fresh odometry at the odom origin and an empty scan at `t`, then a cycle.
    fn step(n: &mut Navigator, t: u64) -> NavOutput {
        n.take_odometry(&odom(t, 0.0, 0.0), t).unwrap();
        let scan = empty_scan(t);
        n.check_scan(&scan, t).unwrap();
        n.cycle(t, Some(&scan))
    }

    #[test]
    fn a_map_frame_goal_without_localization_waits_then_aborts_with_the_reason() {
        let mut n = nav();
        n.on_goal(&map_goal(1, 3.0, 0.0, S), S);
        let out = step(&mut n, S);
        assert_eq!((out.state, out.reason), (PlannerState::SensorStale, StatusReason::NoLocalization));
        assert_eq!(out.command, Command::STOP);
        assert!(n.take_request().is_none(), "no global plan on a guess");
        // The default wait is 5 s.
        let out = step(&mut n, S + 5 * S + 1);
        assert_eq!((out.state, out.reason, out.goal_id), (PlannerState::Aborted, StatusReason::NoLocalization, 1));
        // An unknown frame code is rejected and counted.
        n.on_goal(&NavGoal { frame: 7, ..goal(2, 1.0, 0.0, 6 * S) }, 6 * S);
        assert_eq!(n.rejected_goals(), 1);
    }

    #[test]
    fn a_map_frame_goal_is_followed_in_odom_through_the_latest_transform() {
        let mut n = nav();
        // The odom frame lies 1 m ahead of the map's origin: the map goal (1.3, 0) is 0.3 m
        // ahead of the robot at the odom origin; as an odom goal it would be 1.3 m away.
        n.take_localization(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        n.on_goal(&map_goal(1, 1.3, 0.0, S), S);
        let out = step(&mut n, S);
        assert_eq!(out.state, PlannerState::GoalReached, "{out:?}");
        assert!((out.distance_to_goal - 0.3).abs() < 1e-12);
        let mut n = nav();
        n.take_localization(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        n.on_goal(&goal(2, 1.3, 0.0, S), S);
        let out = step(&mut n, S);
        assert_eq!(out.state, PlannerState::Navigating, "an odom goal stays where it was given");
        assert!((out.distance_to_goal - 1.3).abs() < 1e-12);
        // A map goal 3 m ahead of the map origin; the correction then turns the odom frame a
        // quarter left about the map origin: the goal is now 3 m to the robot's right in odom.
        let mut n = nav();
        n.take_localization(&loc(S, 0.0, 0.0, 0.0), S).unwrap();
        n.on_goal(&map_goal(3, 3.0, 0.0, S), S);
        assert!((step(&mut n, S).distance_to_goal - 3.0).abs() < 1e-12);
        let t = S + 50_000_000;
        n.take_localization(&loc(t, 0.0, 0.0, core::f64::consts::FRAC_PI_2), t).unwrap();
        step(&mut n, t);
        let lg = n.local_goal().unwrap();
        assert!(lg.y < -1.0 && lg.x.abs() < 1e-9, "the local goal follows the corrected goal: {lg:?}");
    }

    #[test]
    fn with_a_transform_the_global_planner_works_in_the_map_frame_and_the_path_comes_back_in_odom() {
        let mut n = nav();
        // The odom frame at (2, 1) in the map, turned a quarter left.
        n.take_localization(&loc(S, 2.0, 1.0, core::f64::consts::FRAC_PI_2), S).unwrap();
        n.on_goal(&goal(1, 3.0, 0.0, S), S);
        step(&mut n, S);
        let req = n.take_request().expect("a request").clone();
        assert!((req.start.0 - 2.0).abs() < 1e-12 && (req.start.1 - 1.0).abs() < 1e-12, "{:?}", req.start);
        assert!((req.goal.0 - 2.0).abs() < 1e-12 && (req.goal.1 - 4.0).abs() < 1e-12, "{:?}", req.goal);
        assert_eq!(req.sensor_origin, req.start);
        // In open space the egocircle's free rays end at its depth around the robot's map position.
        let depth = n.planner().egocircle().max_depth();
        assert!(req.points.as_slice().iter().all(|((x, y), _)| ((x - 2.0).hypot(y - 1.0) - depth).abs() < 1e-9));
        // The planner answers in the map frame; the navigator follows the path in odom.
        let mut r = GlobalResult::new(16);
        r.request_seq = req.seq;
        r.goal_id = 1;
        r.outcome = GlobalOutcome::Planned;
        let _ = r.path.copy_from(&[(2.0, 1.0), (2.0, 2.5), (2.0, 4.0)]);
        n.accept_global(&r);
        let planned = n.path_version();
        let odom_path: Vec<(f64, f64)> = n.path().to_vec();
        for (p, want) in odom_path.iter().zip([(0.0, 0.0), (1.5, 0.0), (3.0, 0.0)]) {
            assert!((p.0 - want.0).abs() < 1e-12 && (p.1 - want.1).abs() < 1e-12, "{odom_path:?}");
        }
        // A correction of 0.5 m along map x (odom -y) moves the path in odom, not in the map.
        let t = S + 50_000_000;
        n.take_localization(&loc(t, 2.5, 1.0, core::f64::consts::FRAC_PI_2), t).unwrap();
        step(&mut n, t);
        let moved = n.path()[2];
        assert!((moved.0 - 3.0).abs() < 1e-12 && (moved.1 - 0.5).abs() < 1e-12, "{moved:?}");
        assert_ne!(n.path_version(), planned, "the moved path is published again");
        // The same correction again moves nothing: no new version.
        let moved_version = n.path_version();
        let t = t + 50_000_000;
        n.take_localization(&loc(t, 2.5, 1.0, core::f64::consts::FRAC_PI_2), t).unwrap();
        step(&mut n, t);
        assert_eq!(n.path_version(), moved_version);
    }

    #[test]
    fn an_odometry_reset_drops_the_transform_of_the_old_frame() {
        let mut n = nav();
        n.take_odometry(&odom(S, 0.0, 0.0), S).unwrap();
        n.take_localization(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        // The base restarts its odometry at the origin while standing 30 m away.
        assert!(n.take_odometry(&odom(S + 10, 30.0, 0.0), S + 10).is_err());
        n.take_odometry(&odom(S + 20, 30.0, 0.0), S + 20).unwrap();
        assert!(!n.alignment().is_known());
        // A transform the localiser computed before the reset arrives late and is refused.
        assert_eq!(
            n.take_localization(&loc(S + 15, 1.0, 0.0, 0.0), S + 30),
            Err(LocalizationRejection::BeforeOdometryReset)
        );
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        assert!(events.iter().any(|e| matches!(e, NavEvent::LocalizationDropped)), "{events:?}");
        n.take_localization(&loc(S + 40, -29.0, 0.0, 0.0), S + 40).unwrap();
        assert!(n.alignment().is_known());
    }

    #[test]
    fn a_stale_transform_stays_in_use_and_is_reported_and_bad_ones_are_counted() {
        let mut n = nav();
        n.take_localization(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        assert!(n.take_localization(&loc(S + 1, f64::NAN, 0.0, 0.0), S + 1).is_err());
        assert!(n.take_localization(&loc(S, 1.0, 0.0, 0.0), S + 2).is_err(), "repeated stamp");
        assert_eq!(n.rejected_localizations(), 2);
        n.on_goal(&map_goal(1, 4.0, 0.0, S), S);
        step(&mut n, S);
        // 3 s later (max_age 2 s): still the last transform, reported stale once.
        let t = 4 * S;
        let out = step(&mut n, t);
        assert_eq!(out.state, PlannerState::Navigating);
        assert!((out.distance_to_goal - 3.0).abs() < 1e-12, "{}", out.distance_to_goal);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        assert_eq!(events.iter().filter(|e| matches!(e, NavEvent::LocalizationStale { .. })).count(), 1);
        assert!(events.iter().any(|e| matches!(e, NavEvent::LocalizationStarted { .. })));
        assert_eq!(events.iter().filter(|e| matches!(e, NavEvent::LocalizationRejected(_))).count(), 2);
        assert_eq!(n.alignment().stale_spells(), 1);
    }

    #[test]
    fn implausible_scan_headers_are_rejected_counted_and_named() {
        let mut n = nav();
        let cases: [fn(&mut LaserScan); 4] =
            [|s| s.angle_min = 1e30, |s| s.mount_yaw = 3e38, |s| s.mount_x = 1e38, |s| s.angle_increment = 1e-45];
        for (k, mutate) in cases.iter().enumerate() {
            let mut s = empty_scan(S + k as u64);
            mutate(&mut s);
            let err = n.check_scan(&s, S + k as u64).expect_err("implausible");
            assert!(matches!(err, ScanRejection::Invalid(_)), "{err}");
        }
        assert_eq!(n.rejected_scans(), 4);
        let mut events = Vec::new();
        n.drain_events(|e| events.push(e));
        let texts: Vec<String> = events
            .iter()
            .filter_map(|e| match e {
                NavEvent::ScanRejected(why) => Some(why.to_string()),
                _ => None,
            })
            .collect();
        assert_eq!(texts.len(), 4);
        for (text, word) in texts.iter().zip(["angle_min", "mount_yaw", "mount offset", "minimum of 60"]) {
            assert!(text.contains(word), "{text} should name {word}");
        }
    }
}
