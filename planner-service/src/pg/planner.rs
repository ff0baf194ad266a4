//! One planning cycle: egocircle update, gaps, one trajectory per gap, scoring, switching, and
//! the command. All buffers are allocated in [`Planner::new`]; [`Planner::plan`] never touches
//! the heap.

use interfaces::msg::LaserScan;

use super::config::{Footprint, PgConfig};
use super::control::{nearest_pose, track, track_guarded};
use super::field::{GapField, integrate, set_headings};
use super::gap::{self, Gap};
use super::manipulation::{self, PlanGap};
use super::score::{Score, score_with};
use crate::fixed::FixedVec;
use crate::geometry::{Pose, V2};
use crate::perception::{Egocircle, ScanStats};
use crate::safety::{Command, LookAround};

/// Inputs of one cycle.
#[derive(Debug, Clone, Copy)]
pub struct PlanInput<'a> {
    /// A scan received since the last cycle, if any.
    pub scan: Option<&'a LaserScan>,
    /// The robot's pose in the odom frame.
    pub pose: Pose,
    /// The local goal in the odom frame (from the global path, or the goal itself).
    pub local_goal: V2,
    /// The robot's velocity from odometry (robot frame); used by velocity-space planners.
    pub velocity: Command,
    /// The global path in the odom frame, empty without one. Potential Gap plans to the local
    /// goal alone, as in the paper; the DWA baseline's path critic follows the path (as Nav2's
    /// DWB does).
    pub path: &'a [(f64, f64)],
}

/// What the planner decided this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Switched to the best new trajectory, through gap `gap` (index into [`Planner::gaps`]).
    Switched {
        /// The gap.
        gap: usize,
    },
    /// Kept the executing trajectory: still feasible and no new one better by the margin.
    Kept,
    /// No feasible trajectory: the command is zero; the service replans or aborts.
    NoFeasibleGap,
}

/// The result of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanOutput {
    /// Velocity command in the robot frame.
    pub command: Command,
    /// What was decided.
    pub decision: Decision,
    /// Raw gaps detected.
    pub raw_gaps: u32,
    /// Gaps after simplification and manipulation (one trajectory each).
    pub gaps: u32,
    /// Trajectories synthesised and scored.
    pub trajectories: u32,
    /// Of those, feasible.
    pub feasible: u32,
    /// Score of the best new trajectory (-inf if none is feasible).
    pub best_score: f64,
    /// Score of the executing trajectory after this cycle (-inf if none).
    pub executing_score: f64,
    /// What the scan update did.
    pub scan: ScanStats,
    /// Nothing was feasible at the nominal clearance; trajectories were scored at the relaxed
    /// one.
    pub relaxed: bool,
    /// The trajectory switched to is the direct-goal candidate, not a gap's.
    pub direct_goal: bool,
}

impl Default for PlanOutput {
    fn default() -> Self {
        Self {
            command: Command::STOP,
            decision: Decision::NoFeasibleGap,
            raw_gaps: 0,
            gaps: 0,
            trajectories: 0,
            feasible: 0,
            best_score: f64::NEG_INFINITY,
            executing_score: f64::NEG_INFINITY,
            scan: ScanStats::default(),
            relaxed: false,
            direct_goal: false,
        }
    }
}

/// The Potential Gap planner with all its buffers.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: PgConfig,
    ego: Egocircle,
    raw: FixedVec<Gap>,
    simplified: FixedVec<Gap>,
    gaps: FixedVec<PlanGap>,
    trajectories: Vec<FixedVec<Pose>>,
    scores: FixedVec<Score>,
    /// The executing trajectory, odom frame.
    executing: FixedVec<Pose>,
    /// The executing trajectory in the robot frame (scratch).
    local: FixedVec<Pose>,
    last_pose: Option<Pose>,
    /// Index in `gaps` of the direct-goal candidate of the last plan, if it was added.
    direct_at: Option<usize>,
    output: PlanOutput,
    /// The recovery with no feasible trajectory.
    look: LookAround,
}

impl Planner {
    /// A planner for `cfg` (which must be valid: see [`PgConfig::validate`]).
    pub fn new(cfg: PgConfig) -> Self {
        let n = cfg.egocircle.bins;
        let max_gaps = cfg.gaps.max_gaps;
        let max_poses = cfg.trajectory.max_poses;
        let mut ego = Egocircle::new(n, cfg.egocircle.max_depth);
        ego.set_self_radius(cfg.robot.footprint.inscribed_radius(), cfg.egocircle.unknown_free);
        Self {
            ego,
            // A raw gap needs at least one bin on each side: at most N of them.
            raw: FixedVec::with_capacity(n),
            simplified: FixedVec::with_capacity(n),
            gaps: FixedVec::with_capacity(max_gaps),
            trajectories: (0..max_gaps).map(|_| FixedVec::with_capacity(max_poses)).collect(),
            scores: FixedVec::with_capacity(max_gaps),
            executing: FixedVec::with_capacity(max_poses),
            local: FixedVec::with_capacity(max_poses),
            last_pose: None,
            direct_at: None,
            output: PlanOutput::default(),
            look: LookAround::default(),
            cfg,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &PgConfig {
        &self.cfg
    }

    /// Forgets the executing trajectory and ends a look-around (a new goal, a cancel): the next
    /// sweep starts towards the new goal.
    pub fn reset_trajectory(&mut self) {
        self.executing.clear();
        self.look.end();
    }

    /// Forgets everything, the egocircle included (after a sensor outage or an odometry jump).
    pub fn reset(&mut self) {
        self.reset_trajectory();
        self.ego.clear();
        self.last_pose = None;
    }

    /// The egocircle after the last cycle.
    pub fn egocircle(&self) -> &Egocircle {
        &self.ego
    }

    /// Raw gaps of the last cycle.
    pub fn raw_gaps(&self) -> &[Gap] {
        &self.raw
    }

    /// Manipulated gaps of the last cycle (one trajectory each, same order).
    pub fn gaps(&self) -> &[PlanGap] {
        &self.gaps
    }

    /// Trajectory `k` of the last cycle, robot frame at planning time. Its poses' headings are
    /// set only where the planner needed them: on the trajectory switched to, and on every one
    /// for a rectangular footprint (0 otherwise).
    pub fn trajectory(&self, k: usize) -> &[Pose] {
        self.trajectories.get(k).map_or(&[], |t| t.as_slice())
    }

    /// Scores of the last cycle's trajectories.
    pub fn scores(&self) -> &[Score] {
        &self.scores
    }

    /// The executing trajectory, odom frame.
    pub fn executing(&self) -> &[Pose] {
        &self.executing
    }

    /// Index in [`Planner::gaps`] of the last plan's direct-goal candidate (not a gap), if added.
    pub fn direct_goal_index(&self) -> Option<usize> {
        self.direct_at
    }

    /// The odom-frame pose of the last update: the robot frame the gaps and trajectories are in.
    pub fn pose(&self) -> Option<Pose> {
        self.last_pose
    }

    /// The last cycle's result.
    pub fn output(&self) -> &PlanOutput {
        &self.output
    }

    /// Moves the egocircle by the odometry and ingests `scan` without planning (keeps the
    /// perception current while the robot is idle or stopped).
    pub fn observe(&mut self, scan: Option<&LaserScan>, pose: Pose) -> ScanStats {
        let delta = self.last_pose.map_or(Pose::default(), |l| l.relative(&pose));
        self.last_pose = Some(pose);
        let inflation = self.cfg.robot.footprint.circumscribed_radius();
        self.ego.update(&delta, scan, inflation)
    }

    /// Runs one planning cycle.
    pub fn plan(&mut self, input: &PlanInput<'_>) -> &PlanOutput {
        let scan = self.observe(input.scan, input.pose);
        let to_robot = input.pose.inverse();
        let goal = to_robot.apply(input.local_goal);
        let direct_at = self.find_gaps(goal).then(|| self.gaps.len() - 1);
        self.direct_at = direct_at;

        // One trajectory per gap, scored.
        let traj_cfg = &self.cfg.trajectory;
        // Scoring a disc needs no headings; a rectangle turns with them.
        let turns_with_robot = !matches!(self.cfg.robot.footprint, Footprint::Circle { .. });
        self.scores.clear();
        let mut best: Option<usize> = None;
        let mut feasible = 0u32;
        for k in 0..self.gaps.len() {
            let g = &self.gaps[k];
            let out = &mut self.trajectories[k];
            integrate(&GapField::new(g, traj_cfg.sigma), V2::zeros(), traj_cfg, out);
            if turns_with_robot {
                set_headings(out.as_mut_slice());
            }
            let mut s = score_with(out, &self.ego, goal, &self.cfg, self.cfg.scoring.inflation_ratio);
            if !s.feasible && g.direct && g.through != g.goal {
                // The straight way to the goal, visible at its own bearing, passes an obstacle
                // beside it within the clearance (a wall's end): go through the gap's curve
                // instead, as for a goal outside the gap (FAILURE-ANALYSIS.md cause 12).
                let g = &mut self.gaps[k];
                g.goal = g.through;
                g.direct = false;
                integrate(&GapField::new(g, traj_cfg.sigma), V2::zeros(), traj_cfg, out);
                if turns_with_robot {
                    set_headings(out.as_mut_slice());
                }
                s = score_with(out, &self.ego, goal, &self.cfg, self.cfg.scoring.inflation_ratio);
            }
            let _ = self.scores.push(s);
            if s.feasible {
                feasible += 1;
                if best.is_none_or(|b| s.value > self.scores[b].value) {
                    best = Some(k);
                }
            }
        }

        // Nothing feasible at the nominal clearance: among clutter the gaps may be just too
        // narrow for it. Score again at the relaxed clearance; the footprint check and the arc
        // guard still hold.
        let mut relaxed = false;
        if best.is_none() && self.cfg.scoring.relaxed_inflation_ratio < self.cfg.scoring.inflation_ratio {
            relaxed = true;
            let ratio = self.cfg.scoring.relaxed_inflation_ratio;
            for k in 0..self.scores.len() {
                let s = score_with(&self.trajectories[k], &self.ego, goal, &self.cfg, ratio);
                self.scores[k] = s;
                if s.feasible {
                    feasible += 1;
                    if best.is_none_or(|b| s.value > self.scores[b].value) {
                        best = Some(k);
                    }
                }
            }
        }

        // The executing trajectory, in the robot frame, trimmed to the poses ahead.
        self.local.clear();
        for p in self.executing.iter() {
            let _ = self.local.push(to_robot.compose(p));
        }
        if !self.local.is_empty() {
            let near = nearest_pose(&self.local);
            let keep = self.local.len() - near;
            self.local.as_mut_slice().copy_within(near.., 0);
            self.local.truncate(keep);
        }
        let min_len = self.cfg.control.lookahead_poses + 2;
        let ratio = if relaxed { self.cfg.scoring.relaxed_inflation_ratio } else { self.cfg.scoring.inflation_ratio };
        let exec = if self.local.len() >= min_len {
            score_with(&self.local, &self.ego, goal, &self.cfg, ratio)
        } else {
            Score::NONE
        };

        let best_score = best.map_or(f64::NEG_INFINITY, |b| self.scores[b].value);
        let decision = match best {
            Some(b) => {
                // Switching rule: keep the executing trajectory unless the new one is better by a
                // margin proportional to the number of poses compared.
                let margin = self.cfg.scoring.switch_margin * self.cfg.scoring.poses.min(self.local.len()) as f64;
                if exec.feasible && best_score <= exec.value + margin {
                    Decision::Kept
                } else {
                    Decision::Switched { gap: b }
                }
            }
            None if exec.feasible => Decision::Kept,
            None => Decision::NoFeasibleGap,
        };

        let (command, executing_score) = match decision {
            Decision::Switched { gap } => {
                self.look.end();
                self.executing.clear();
                if !turns_with_robot {
                    set_headings(self.trajectories[gap].as_mut_slice());
                }
                for p in self.trajectories[gap].iter() {
                    let _ = self.executing.push(input.pose.compose(p));
                }
                (track(&self.trajectories[gap], &self.ego, &self.cfg), best_score)
            }
            Decision::Kept => {
                self.look.end();
                let (command, guard_stopped) = track_guarded(&self.local, &self.ego, &self.cfg);
                // Store the trimmed trajectory back so it keeps shrinking as the robot advances,
                // unless the arc guard had to stop the robot on it: then it leads nowhere, and
                // the next cycle must choose afresh. A turn in place towards it is progress.
                self.executing.clear();
                if !(guard_stopped && self.local.len() > min_len) {
                    for p in self.local.iter() {
                        let _ = self.executing.push(input.pose.compose(p));
                    }
                }
                (command, exec.value)
            }
            Decision::NoFeasibleGap => {
                self.executing.clear();
                (
                    self.look.command(&self.ego, &self.cfg.robot.footprint, goal, self.cfg.control.look_omega),
                    f64::NEG_INFINITY,
                )
            }
        };
        // Validation admits any finite pose and goal, but near f64::MAX the frame transforms
        // overflow and the geometry turns NaN: never hand on a non-finite command, stop instead.
        let command = if command.v_x.is_finite() && command.v_y.is_finite() && command.omega.is_finite() {
            command
        } else {
            Command::STOP
        };

        self.output = PlanOutput {
            command,
            decision,
            raw_gaps: self.raw.len() as u32,
            gaps: self.gaps.len() as u32,
            trajectories: self.scores.len() as u32,
            feasible,
            best_score,
            executing_score,
            scan,
            relaxed,
            direct_goal: matches!(decision, Decision::Switched { gap } if Some(gap) == direct_at),
        };
        &self.output
    }

    /// Gap detection, simplification and manipulation for the local goal `goal` (robot frame);
    /// true when the direct-goal candidate was added (it is then the last).
    fn find_gaps(&mut self, goal: V2) -> bool {
        build_gaps(&self.ego, goal, &self.cfg, &mut self.raw, &mut self.simplified, &mut self.gaps)
    }
}

/// The gap pipeline of one cycle, for the local goal `goal` (robot frame): detection into `raw`,
/// swept gap prioritisation into `simplified` (or the open-space gap when no bin holds a point),
/// then per gap closing, radial conversion, radial extension and the gap goal into `out`, plus
/// the direct-goal candidate if configured; true when that candidate was added (it is then the
/// last). Public so that property tests check exactly what the planner runs.
pub fn build_gaps(
    ego: &Egocircle,
    goal: V2,
    cfg: &PgConfig,
    raw: &mut FixedVec<Gap>,
    simplified: &mut FixedVec<Gap>,
    out: &mut FixedVec<PlanGap>,
) -> bool {
    let r_ins = cfg.robot.inscribed_radius;
    let tau_alpha = cfg.gaps.tau_alpha;
    let has_endpoints = gap::detect(ego, r_ins, tau_alpha, raw);
    if has_endpoints {
        let merge_bins = ((cfg.gaps.merge_angle / ego.bin_width()).round() as usize).max(1);
        gap::simplify(ego, raw, r_ins, merge_bins, cfg.gaps.merge_distance, tau_alpha, simplified);
    } else {
        simplified.clear();
        let _ = simplified.push(manipulation::open_space_gap(ego, goal, cfg));
    }
    out.clear();
    for g in simplified.iter() {
        if out.is_full() {
            break;
        }
        if let Some(pg) = manipulation::build(ego, g, goal, cfg) {
            let _ = out.push(pg);
        }
    }
    if cfg.gaps.direct_goal
        && !out.iter().any(|g| g.direct)
        && let Some(pg) = manipulation::direct_goal(ego, goal)
    {
        if out.push(pg).is_err() {
            // Full: the direct way matters more than the last gap.
            let last = out.len() - 1;
            out[last] = pg;
        }
        return true;
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::bearing;
    use crate::perception::test_scans::full_scan;
    use core::f64::consts::PI;

    #[test]
    fn a_cloned_planner_plans_like_the_original() {
        // Cloned before its first cycle, when every buffer is empty: a clone that kept only the
        // length as capacity would refuse every gap and trajectory pose.
        let mut original = Planner::new(PgConfig::default());
        let mut copy = original.clone();
        // A wall 2 m away except for an opening ahead.
        let scan = full_scan(720, 10.0, |a| if a.abs() < 0.4 { f32::INFINITY } else { 2.0 });
        let input = PlanInput {
            scan: Some(&scan),
            pose: Pose::default(),
            local_goal: V2::new(5.0, 0.0),
            velocity: Command::STOP,
            path: &[],
        };
        let expected = *original.plan(&input);
        let got = *copy.plan(&input);
        assert!(expected.feasible > 0 && !original.executing().is_empty(), "{expected:?}");
        assert_eq!(got, expected);
        assert_eq!(copy.executing(), original.executing());
    }

    #[test]
    fn a_blocked_straight_way_to_a_goal_inside_a_gap_falls_back_to_the_gaps_curve() {
        // A gap from a wall 1 m away (bearings -2 to -1) to a wall's end 0.4 m away at bearing
        // 0.5. The goal, 2 m away at bearing -0.12, is inside the inset gap and visible at its
        // own bearing (the end's inflation reaches down to -0.02), but the straight way passes
        // the end at 0.233 m, within the 0.24 m clearance of the trajectory check.
        let mut cfg = PgConfig::holonomic();
        cfg.gaps.direct_goal = false;
        cfg.gaps.close_angle = PI;
        // The gap as detected: radial extension would move its origin behind the robot.
        cfg.gaps.radial_extension = false;
        let mut planner = Planner::new(cfg);
        let scan = full_scan(3840, 5.0, |a| {
            if (0.5..2.0).contains(&a) {
                0.4
            } else if (-2.0..-1.0).contains(&a) {
                1.0
            } else {
                f32::INFINITY
            }
        });
        let goal = V2::new(2.0 * (-0.12f64).cos(), 2.0 * (-0.12f64).sin());
        let input = PlanInput {
            scan: Some(&scan),
            pose: Pose::default(),
            local_goal: goal,
            velocity: Command::STOP,
            path: &[],
        };
        planner.plan(&input);
        let k = planner
            .gaps()
            .iter()
            .position(|g| g.p2.norm() < 0.41 && (bearing(g.p2) - 0.5).abs() < 0.02)
            .expect("the gap ending at the wall's end");
        let g = planner.gaps()[k];
        assert!(!g.direct && g.goal == g.through && g.goal != goal, "through the curve: {g:?}");
        // Where the straight way keeps its clearance, the goal is taken directly.
        let clear = V2::new(2.0 * (-0.4f64).cos(), 2.0 * (-0.4f64).sin());
        planner.plan(&PlanInput { local_goal: clear, ..input });
        assert!(planner.gaps().iter().any(|g| g.direct && g.goal == clear), "{:?}", planner.gaps());
    }

    #[test]
    fn a_new_goal_ends_the_look_around() {
        // Walled in 0.3 m all round: nothing is feasible, so the planner turns to look.
        let mut planner = Planner::new(PgConfig::default());
        let scan = full_scan(720, 10.0, |_| 0.3);
        let input = PlanInput {
            scan: Some(&scan),
            pose: Pose::default(),
            local_goal: V2::new(0.0, -5.0),
            velocity: Command::STOP,
            path: &[],
        };
        assert_eq!(planner.plan(&input).decision, Decision::NoFeasibleGap);
        assert!(planner.look.in_episode());
        planner.reset_trajectory();
        assert!(!planner.look.in_episode(), "the next sweep starts towards the new goal");
    }
}
