//! The dynamic window approach (DWA), the baseline local planner users would otherwise pick, in
//! the style of Nav2's DWB: velocity samples within the dynamic window reachable in one control
//! period, forward rollouts of each, critics on obstacles, goal distance, goal alignment, distance
//! to the global path and speed, lowest total cost wins. A sample must move the robot and pass the
//! arc guard unchanged; with none left it turns in place to look, the same recovery as Potential
//! Gap ([`LookAround`]).
//!
//! It sees the world through the same egocircle as Potential Gap (same field of view handling,
//! same perception-space collision check), and sits behind the same navigator, global planner and
//! safety rules, so the two compare on the local planning alone. Allocation-free after
//! construction.

use interfaces::config_section;
use interfaces::msg::LaserScan;
use interfaces::params::{RangeError, Section};

use crate::fixed::FixedVec;
use crate::geometry::{Pose, V2, bearing, rotate, wrap};
use crate::perception::{Egocircle, ScanStats};
use crate::pg::config::{Kinematics, PgConfig};
use crate::pg::{Decision, PlanInput, PlanOutput};
use crate::safety::{Command, LookAround, arc_guard, guard_command};

config_section! {
    /// `[dwa]`: the DWA baseline's parameters.
    #[derive(Debug, Clone, PartialEq)]
    pub struct DwaConfig {
        /// Forward velocity samples.
        pub vx_samples: usize = 20, closed(2, 100);
        /// Lateral velocity samples (holonomic robots only).
        pub vy_samples: usize = 5, closed(1, 50);
        /// Yaw rate samples.
        pub omega_samples: usize = 20, closed(2, 100);
        /// Rollout duration [s].
        pub sim_time: f64 = 1.7, left_open(0.0, 10.0);
        /// Rollout step [s], at most sim_time.
        pub sim_step: f64 = 0.1, left_open(0.0, 1.0);
        /// Forward acceleration limit of the dynamic window [m/s^2].
        pub acc_lim_x: f64 = 1.0, left_open(0.0, 20.0);
        /// Lateral acceleration limit [m/s^2].
        pub acc_lim_y: f64 = 1.0, left_open(0.0, 20.0);
        /// Yaw acceleration limit [rad/s^2].
        pub acc_lim_theta: f64 = 3.0, left_open(0.0, 50.0);
        /// Weight of the rollout end's distance to the local goal [1/m].
        pub goal_distance_scale: f64 = 24.0, closed(0.0, 1000.0);
        /// Weight of the end heading's misalignment with the local goal [1/rad].
        pub goal_align_scale: f64 = 8.0, closed(0.0, 1000.0);
        /// Weight of the rollout end's distance to the global path [1/m] (DWB's PathDist; 0
        /// turns the path critic off, and without a path it costs nothing).
        pub path_distance_scale: f64 = 16.0, closed(0.0, 1000.0);
        /// Weight of the obstacle cost.
        pub obstacle_scale: f64 = 4.0, closed(0.0, 1000.0);
        /// Obstacles farther than this from a rollout pose cost nothing [m].
        pub obstacle_range: f64 = 0.6, left_open(0.0, 5.0);
        /// Reward per unit of forward speed [s/m].
        pub speed_scale: f64 = 2.0, closed(0.0, 1000.0);
    }
}

impl DwaConfig {
    /// Pushes every value out of range and the broken `sim_step <= sim_time` rule, each named
    /// `dwa.<field>`.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        self.check_ranges("dwa", out);
        self.check_rules(out);
    }

    /// The rules that relate fields, which a range per field cannot express.
    pub fn check_rules(&self, out: &mut Vec<RangeError>) {
        if self.sim_step > self.sim_time {
            out.push(RangeError::rule(
                "dwa.sim_step",
                self.sim_step,
                format!("at most dwa.sim_time = {}", self.sim_time),
            ));
        }
    }

    /// [`check`](Self::check) as one result: the first problem, or `Ok`.
    pub fn validate(&self) -> Result<(), RangeError> {
        let mut out = Vec::new();
        self.check(&mut out);
        out.into_iter().next().map_or(Ok(()), Err)
    }
}

/// The DWA planner with its buffers.
#[derive(Debug, Clone)]
pub struct DwaPlanner {
    pg: PgConfig,
    cfg: DwaConfig,
    period: f64,
    ego: Egocircle,
    rollout: FixedVec<Pose>,
    best: FixedVec<Pose>,
    /// The chosen rollout, odom frame.
    executing: FixedVec<Pose>,
    /// The part of the global path the path critic measures against, robot frame (scratch).
    path: FixedVec<V2>,
    look: LookAround,
    last_pose: Option<Pose>,
    last_command: Command,
    output: PlanOutput,
}

/// Path points the path critic keeps per cycle: the window from the robot to the local goal, a
/// few metres of path at the global grid's resolution.
const PATH_WINDOW: usize = 512;

impl DwaPlanner {
    /// A planner using the robot, egocircle, scoring margin and limits of `pg`, the DWA
    /// parameters `cfg`, for a control period of `period` seconds.
    pub fn new(pg: PgConfig, cfg: DwaConfig, period: f64) -> Self {
        let steps = (cfg.sim_time / cfg.sim_step).ceil() as usize + 2;
        let mut ego = Egocircle::new(pg.egocircle.bins, pg.egocircle.max_depth);
        ego.set_self_radius(pg.robot.footprint.inscribed_radius(), pg.egocircle.unknown_free);
        Self {
            ego,
            rollout: FixedVec::with_capacity(steps),
            best: FixedVec::with_capacity(steps),
            executing: FixedVec::with_capacity(steps),
            path: FixedVec::with_capacity(PATH_WINDOW),
            look: LookAround::default(),
            last_pose: None,
            last_command: Command::STOP,
            output: PlanOutput::default(),
            period,
            pg,
            cfg,
        }
    }

    /// The egocircle after the last cycle.
    pub fn egocircle(&self) -> &Egocircle {
        &self.ego
    }

    /// The chosen rollout, odom frame.
    pub fn executing(&self) -> &[Pose] {
        &self.executing
    }

    /// Forgets the chosen rollout and ends a look-around (a new goal, a cancel).
    pub fn reset_trajectory(&mut self) {
        self.executing.clear();
        self.last_command = Command::STOP;
        self.look.end();
    }

    /// Forgets everything, the egocircle included.
    pub fn reset(&mut self) {
        self.reset_trajectory();
        self.ego.clear();
        self.last_pose = None;
    }

    /// Moves the egocircle by the odometry and ingests `scan` without planning.
    pub fn observe(&mut self, scan: Option<&LaserScan>, pose: Pose) -> ScanStats {
        let delta = self.last_pose.map_or(Pose::default(), |l| l.relative(&pose));
        self.last_pose = Some(pose);
        self.ego.update(&delta, scan, self.pg.robot.footprint.circumscribed_radius())
    }

    /// Rolls out (v_x, v_y, omega) from the robot (origin) into `self.rollout`; false on
    /// collision.
    fn roll(&mut self, c: Command) -> bool {
        self.rollout.clear();
        let mut p = Pose::default();
        let _ = self.rollout.push(p);
        let steps = (self.cfg.sim_time / self.cfg.sim_step).round() as usize;
        let dt = self.cfg.sim_step;
        let margin = self.pg.scoring.collision_margin;
        let known_horizon = self.pg.egocircle.known_horizon;
        let mut along = 0.0;
        for _ in 0..steps {
            // Exact arc for the unicycle part, the lateral velocity rotated along.
            let v = V2::new(c.v_x, c.v_y);
            let dth = c.omega * dt;
            let step = if dth.abs() < 1e-9 {
                v * dt
            } else {
                let (s, k) = (dth.sin(), 1.0 - dth.cos());
                V2::new(v.x * s - v.y * k, v.x * k + v.y * s) / c.omega
            };
            let d = rotate(step, p.yaw);
            p = Pose::new(p.x + d.x, p.y + d.y, wrap(p.yaw + dth));
            along += d.norm();
            let (_, hit) = self.ego.check_pose_along(&p, &self.pg.robot.footprint, margin, 0.0, along, known_horizon);
            if hit {
                return false;
            }
            let _ = self.rollout.push(p);
        }
        true
    }

    fn cost(&self, c: Command, goal: V2) -> f64 {
        let cfg = &self.cfg;
        let end = *self.rollout.last().unwrap_or(&Pose::default());
        let to_goal = goal - end.pos();
        let distance = to_goal.norm();
        let align = if distance > 0.2 { wrap(bearing(to_goal) - end.yaw).abs() } else { 0.0 };
        let r = self.pg.robot.footprint.inscribed_radius();
        let mut obstacle = 0.0;
        for p in self.rollout.iter().skip(1) {
            let (d, _) = self.ego.nearest(p.pos(), cfg.obstacle_range);
            if d < cfg.obstacle_range {
                obstacle += (-3.0 * (d - r).max(0.0)).exp();
            }
        }
        obstacle /= self.rollout.len().max(1) as f64;
        let path = if self.path.is_empty() { 0.0 } else { distance_to_polyline(end.pos(), &self.path) };
        cfg.goal_distance_scale * distance
            + cfg.goal_align_scale * align
            + cfg.obstacle_scale * obstacle
            + cfg.path_distance_scale * path
            - cfg.speed_scale * c.v_x
    }

    /// Keeps, in the robot frame, the global path from its point nearest the robot on, up to
    /// the first point farther from the robot than the local goal (plus half a metre): the part
    /// the robot is to follow now, not a later pass of the same route nearby.
    fn path_window(&mut self, input: &PlanInput<'_>) {
        self.path.clear();
        if self.cfg.path_distance_scale == 0.0 {
            return;
        }
        let robot = input.pose.pos();
        let d2 = |p: &(f64, f64)| (p.0 - robot.x).powi(2) + (p.1 - robot.y).powi(2);
        let Some(first) = input.path.iter().enumerate().min_by(|a, b| d2(a.1).total_cmp(&d2(b.1))).map(|(i, _)| i)
        else {
            return;
        };
        let reach = (input.local_goal - robot).norm() + 0.5;
        let to_robot = input.pose.inverse();
        for p in &input.path[first..] {
            if d2(p).sqrt() > reach || self.path.push(to_robot.apply(V2::new(p.0, p.1))).is_err() {
                break;
            }
        }
    }

    /// Runs one cycle: samples the dynamic window around the current velocity, rolls each
    /// sample out, and commands the cheapest collision-free one.
    pub fn plan(&mut self, input: &PlanInput<'_>) -> &PlanOutput {
        let scan = self.observe(input.scan, input.pose);
        let goal = input.pose.inverse().apply(input.local_goal);
        self.path_window(input);
        let lim = &self.pg.limits;
        let holonomic = self.pg.robot.kinematics == Kinematics::Holonomic;
        // The window: what the base can reach within one control period from its velocity.
        let now = input.velocity;
        let (ax, ay, at) =
            (self.cfg.acc_lim_x * self.period, self.cfg.acc_lim_y * self.period, self.cfg.acc_lim_theta * self.period);
        let vx_min = if holonomic { -lim.max_v_x } else { 0.0 };
        let vx = ((now.v_x - ax).max(vx_min), (now.v_x + ax).min(lim.max_v_x));
        let vy =
            if holonomic { ((now.v_y - ay).max(-lim.max_v_y), (now.v_y + ay).min(lim.max_v_y)) } else { (0.0, 0.0) };
        let om = ((now.omega - at).max(-lim.max_omega), (now.omega + at).min(lim.max_omega));
        let samples = |lo: f64, hi: f64, n: usize, k: usize| {
            if n <= 1 || hi <= lo { 0.5 * (lo + hi) } else { lo + (hi - lo) * k as f64 / (n - 1) as f64 }
        };
        let nvy = if holonomic { self.cfg.vy_samples } else { 1 };
        let mut best: Option<(f64, Command)> = None;
        let (mut evaluated, mut feasible) = (0u32, 0u32);
        for i in 0..self.cfg.vx_samples {
            for j in 0..nvy {
                for k in 0..self.cfg.omega_samples {
                    let c = Command {
                        v_x: samples(vx.0, vx.1, self.cfg.vx_samples, i),
                        v_y: samples(vy.0, vy.1, nvy, j),
                        omega: samples(om.0, om.1, self.cfg.omega_samples, k),
                    };
                    // Turning in place is the look-around's, as with Potential Gap, whose
                    // trajectories all move the robot.
                    if c.v_x == 0.0 && c.v_y == 0.0 {
                        continue;
                    }
                    evaluated += 1;
                    if !self.roll(c) {
                        continue;
                    }
                    feasible += 1;
                    let cost = self.cost(c, goal);
                    // A sample the arc guard would slow down is not the motion it costs: beside
                    // an obstacle the guard stopped the winner every cycle and the robot stood
                    // still facing its goal. Checked only for a new best, which is rare.
                    if best.is_none_or(|(b, _)| cost < b) && arc_guard(c, &self.ego, &self.pg) == c {
                        best = Some((cost, c));
                        self.best.copy_from(&self.rollout);
                    }
                }
            }
        }
        self.executing.clear();
        let (command, decision, score) = match best {
            Some((cost, c)) => {
                self.look.end();
                for p in self.best.iter() {
                    let _ = self.executing.push(input.pose.compose(p));
                }
                // The same safety layer as Potential Gap's commands.
                (guard_command(c, &self.ego, &self.pg), Decision::Switched { gap: 0 }, -cost)
            }
            None => {
                let turn = self.look.command(&self.ego, &self.pg.robot.footprint, goal, self.pg.control.look_omega);
                (turn, Decision::NoFeasibleGap, f64::NEG_INFINITY)
            }
        };
        self.last_command = command;
        self.output = PlanOutput {
            command,
            decision,
            raw_gaps: 0,
            gaps: 0,
            trajectories: evaluated,
            feasible,
            best_score: score,
            executing_score: score,
            scan,
            relaxed: false,
            direct_goal: false,
        };
        &self.output
    }
}

/// Distance from `p` to the polyline through `points` (to the point itself for one point).
fn distance_to_polyline(p: V2, points: &[V2]) -> f64 {
    let mut best = points.first().map_or(f64::INFINITY, |q| (p - q).norm());
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ab = b - a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
        best = best.min((p - (a + ab * t)).norm());
    }
    best
}

#[cfg(test)]
mod tests {
    use core::f64::consts::PI;

    use super::*;

    fn planner() -> DwaPlanner {
        let mut p = DwaPlanner::new(PgConfig::default(), DwaConfig::default(), 0.05);
        p.ego.set_known_free(5.0, 0.2);
        p
    }

    fn input(goal: V2, velocity: Command) -> PlanInput<'static> {
        PlanInput { scan: None, pose: Pose::default(), local_goal: goal, velocity, path: &[] }
    }

    #[test]
    fn defaults_validate_and_bad_values_name_the_field() {
        DwaConfig::default().validate().unwrap();
        let c = DwaConfig { sim_step: 0.0, ..DwaConfig::default() };
        assert_eq!(c.validate().unwrap_err().field, "dwa.sim_step");
    }

    #[test]
    fn in_open_space_it_accelerates_towards_the_goal_within_the_window() {
        let mut p = planner();
        let cruising = Command { v_x: 0.3, v_y: 0.0, omega: 0.0 };
        let out = *p.plan(&input(V2::new(3.0, 0.0), cruising));
        assert_eq!(out.decision, Decision::Switched { gap: 0 });
        assert!(out.command.v_x >= 0.3 && out.command.v_x <= 0.3 + 0.05 + 1e-9, "{:?}", out.command);
        assert!(out.command.omega.abs() < 0.2);
    }

    /// A wall `distance` ahead, across the bins within 60 of straight ahead.
    fn wall_ahead(p: &mut DwaPlanner, distance: f64) {
        for k in -60..=60 {
            let i = p.ego.index_of(0.0) as isize + k;
            let a = p.ego.angle(i);
            if a.cos() > 0.1 {
                p.ego.set_bin(i, distance / a.cos(), 0.2);
            }
        }
    }

    #[test]
    fn the_path_critic_pulls_the_rollouts_towards_the_global_path() {
        // The local goal straight ahead, the path bowing to the left on its way there.
        let path: Vec<(f64, f64)> =
            (0..=40).map(|k| k as f64 * 0.05).map(|x| (x, 0.6 * (x * PI / 2.0).sin())).collect();
        // Cruising and already turning left a little: the window spans 0.15 to 0.45 rad/s. The
        // goal critics off, so that the path critic alone decides the turn.
        let moving = Command { v_x: 0.3, v_y: 0.0, omega: 0.3 };
        let cfg = DwaConfig { goal_distance_scale: 0.0, goal_align_scale: 0.0, ..DwaConfig::default() };
        let mut p = DwaPlanner::new(PgConfig::default(), cfg.clone(), 0.05);
        p.ego.set_known_free(5.0, 0.2);
        let following = *p.plan(&PlanInput { path: &path, ..input(V2::new(2.0, 0.0), moving) });
        let end = *p.executing().last().unwrap();
        let straight = path.iter().map(|q| (q.0 - 0.6).hypot(q.1)).fold(f64::INFINITY, f64::min);
        assert!(following.command.omega > 0.3, "turns onto the path: {:?}", following.command);
        assert!(
            distance_to_polyline(end.pos(), &p.path) < straight - 0.1,
            "the rollout ends nearer the path than going straight would: {end:?}"
        );
        let mut off = DwaPlanner::new(PgConfig::default(), DwaConfig { path_distance_scale: 0.0, ..cfg }, 0.05);
        off.ego.set_known_free(5.0, 0.2);
        let ignored = *off.plan(&PlanInput { path: &path, ..input(V2::new(2.0, 0.0), moving) });
        let plain = *off.plan(&input(V2::new(2.0, 0.0), moving));
        assert_eq!(ignored.command, plain.command, "scale 0: the path costs nothing");
    }
    #[test]
    fn the_path_window_starts_at_the_point_nearest_the_robot_and_ends_past_the_local_goal() {
        let mut p = planner();
        // A path that passes the robot, goes 4 m on and comes back 1 m to its left.
        let path = [(-1.0, 0.0), (0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (4.0, 0.0), (4.0, 1.0), (0.0, 1.0)];
        p.path_window(&PlanInput { path: &path, ..input(V2::new(2.0, 0.0), Command::STOP) });
        assert_eq!(p.path.as_slice(), &[V2::new(0.0, 0.0), V2::new(1.0, 0.0), V2::new(2.0, 0.0)]);
        assert!((distance_to_polyline(V2::new(1.5, 0.4), &p.path) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn with_every_sample_blocked_it_turns_in_place_to_look_like_potential_gap() {
        let mut p = planner();
        wall_ahead(&mut p, 0.3);
        let cruising = Command { v_x: 0.3, v_y: 0.0, omega: 0.0 };
        let out = *p.plan(&input(V2::new(0.0, 3.0), cruising));
        assert_eq!(out.decision, Decision::NoFeasibleGap, "{out:?}");
        assert_eq!(out.command, Command { v_x: 0.0, v_y: 0.0, omega: p.pg.control.look_omega }, "towards the goal");
        let mut off = DwaPlanner::new(PgConfig::default(), DwaConfig::default(), 0.05);
        off.pg.control.look_omega = 0.0;
        off.ego.set_known_free(5.0, 0.2);
        wall_ahead(&mut off, 0.3);
        assert_eq!(off.plan(&input(V2::new(0.0, 3.0), cruising)).command, Command::STOP, "recovery off");
    }

    #[test]
    fn beside_an_obstacle_it_moves_as_it_planned_or_turns_to_look_but_never_stands_still() {
        // Standing still, a post just clear of the body behind on the right: every forward
        // sample closes on it at first, so the arc guard would stop each of them. Before, the
        // winner was stopped every cycle and the robot stood facing its goal for good.
        let mut p = planner();
        let i = p.ego.index_of(-71f64.to_radians()) as isize;
        p.ego.set_bin(i, 0.22, 0.2);
        let out = *p.plan(&input(V2::new(0.7, 0.0), Command::STOP));
        let c = out.command;
        assert_eq!(arc_guard(c, &p.ego, &p.pg), c, "the command is what the planner chose: {out:?}");
        let turning_to_look = out.decision == Decision::NoFeasibleGap && c.omega.abs() == p.pg.control.look_omega;
        assert!(turning_to_look || (c.v_x > 0.0 && out.decision == Decision::Switched { gap: 0 }), "{out:?}");
    }

    #[test]
    fn a_wall_ahead_makes_it_turn_or_stop_but_never_hit_it() {
        let mut p = planner();
        wall_ahead(&mut p, 0.45);
        let out = *p.plan(&input(V2::new(3.0, 0.0), Command { v_x: 0.2, v_y: 0.0, omega: 0.0 }));
        if out.decision != Decision::NoFeasibleGap {
            let end = p.executing().last().unwrap();
            assert!(end.x < 0.45 - 0.2, "rollout stays clear of the wall: {end:?}");
        }
    }
}
