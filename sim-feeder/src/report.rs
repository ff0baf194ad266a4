//! Outcomes of a scenario run, the result file and the picture of the run.

use std::fmt::Write as _;

use serde::Serialize;

use crate::sim::{Collision, CommandCounters, PathSample};
use crate::stats::{LatencyFigures, PlannerFigures};
use crate::world::World;

/// How a run ended: exactly one per run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The ground-truth position came within the goal tolerance.
    Success,
    /// The bumper touched an obstacle.
    Collision,
    /// The planner reported the goal aborted.
    Abort,
    /// The simulated time limit passed.
    Timeout,
    /// The planner reported the goal reached and stopped there, but by ground truth the robot
    /// stayed outside the goal tolerance (its odometry drifted and nothing corrected it): it
    /// would wait for the timeout, so the run ends once the robot had time to come to rest.
    OffGoal,
    /// The run could not be completed (a process failed, or it was interrupted).
    Error,
}

impl Outcome {
    /// Process exit code of `sim-feeder run` ([`interfaces::exit`]).
    pub const fn exit_code(self) -> u8 {
        use interfaces::exit;
        match self {
            Outcome::Success => exit::SUCCESS,
            Outcome::Error => exit::FAILURE,
            Outcome::Collision => exit::RUN_COLLISION,
            Outcome::Abort => exit::RUN_ABORT,
            Outcome::Timeout => exit::RUN_TIMEOUT,
            Outcome::OffGoal => exit::RUN_OFF_GOAL,
        }
    }

    /// Every outcome, in report order.
    pub const ALL: [Outcome; 6] =
        [Outcome::Success, Outcome::Collision, Outcome::Abort, Outcome::Timeout, Outcome::OffGoal, Outcome::Error];

    /// Position in [`Outcome::ALL`].
    pub const fn index(self) -> usize {
        match self {
            Outcome::Success => 0,
            Outcome::Collision => 1,
            Outcome::Abort => 2,
            Outcome::Timeout => 3,
            Outcome::OffGoal => 4,
            Outcome::Error => 5,
        }
    }

    /// Lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Abort => "abort",
            Outcome::Timeout => "timeout",
            Outcome::OffGoal => "off_goal",
            Outcome::Error => "error",
        }
    }
}

/// What the planner reported for the run's goal, as [`judge`] needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerVerdict {
    /// Still driving (or nothing reported yet).
    Driving,
    /// It aborted the goal.
    Aborted,
    /// It reported the goal reached at least the run's settle time ago and has stopped.
    ReachedAndSettled,
}

/// Follows the planner's state for the run's goal and tells [`judge`] what it amounts to.
#[derive(Debug, Clone, Copy, Default)]
pub struct GoalWatch {
    aborted: bool,
    /// Simulated time \[s\] at which the planner started reporting the goal reached, while it does.
    reached_since_s: Option<f64>,
}

impl GoalWatch {
    /// Takes the planner's state for the goal at simulated time `elapsed_s`.
    pub fn observe(&mut self, state: interfaces::msg::PlannerState, elapsed_s: f64) {
        use interfaces::msg::PlannerState;
        self.aborted |= state == PlannerState::Aborted;
        if state == PlannerState::GoalReached {
            self.reached_since_s.get_or_insert(elapsed_s);
        } else {
            self.reached_since_s = None;
        }
    }

    /// The verdict at `elapsed_s`, the goal reached counting once `settle_s` has passed.
    pub fn verdict(&self, elapsed_s: f64, settle_s: f64) -> PlannerVerdict {
        if self.aborted {
            PlannerVerdict::Aborted
        } else if self.reached_since_s.is_some_and(|t| elapsed_s - t >= settle_s) {
            PlannerVerdict::ReachedAndSettled
        } else {
            PlannerVerdict::Driving
        }
    }
}

/// Decides the outcome at one tick from the ground truth and the planner's state; `None` while
/// the run goes on. A collision wins over everything, then success, abort, off goal and timeout.
pub fn judge(
    collided: bool,
    distance_to_goal: f64,
    tolerance: f64,
    planner: PlannerVerdict,
    elapsed_s: f64,
    timeout_s: f64,
) -> Option<Outcome> {
    if collided {
        Some(Outcome::Collision)
    } else if distance_to_goal <= tolerance {
        Some(Outcome::Success)
    } else if planner == PlannerVerdict::Aborted {
        Some(Outcome::Abort)
    } else if planner == PlannerVerdict::ReachedAndSettled {
        Some(Outcome::OffGoal)
    } else if elapsed_s >= timeout_s {
        Some(Outcome::Timeout)
    } else {
        None
    }
}

/// A point \[m\].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// \[m\]
    pub x: f64,
    /// \[m\]
    pub y: f64,
}

/// Everything `result.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// How the run ended.
    pub outcome: Outcome,
    /// What went wrong, for `error`.
    pub error: Option<String>,
    /// Scenario family.
    pub family: String,
    /// Scenario seed.
    pub seed: u64,
    /// Lidar field of view \[deg\].
    pub fov_deg: f64,
    /// Lidar beams.
    pub beams: u32,
    /// Robot model name.
    pub robot: String,
    /// Who published `pgap/odom`: "sim" (the simulator), "shim" (driver-shim, from the wheel
    /// feedback) or "external".
    pub odometry_source: String,
    /// World map file.
    pub map: String,
    /// Known map file given to the planner.
    pub known_map: String,
    /// Start pose [m, m, rad].
    pub start: [f64; 3],
    /// Goal position.
    pub goal: Point,
    /// Goal tolerance \[m\].
    pub goal_tolerance_m: f64,
    /// Further scenario columns.
    pub scenario_extra: serde_json::Map<String, serde_json::Value>,
    /// Simulated duration \[s\].
    pub sim_time_s: f64,
    /// Wall-clock duration of the simulation loop \[s\].
    pub wall_time_s: f64,
    /// sim_time_s / wall_time_s.
    pub realtime_factor: f64,
    /// Distance driven \[m\].
    pub path_length_m: f64,
    /// Smallest clearance between bumper and obstacles \[m\] (null in a world without obstacles).
    pub min_clearance_m: Option<f64>,
    /// Where and when the bumper first touched.
    pub collision: Option<CollisionReport>,
    /// Final ground-truth pose [m, m, rad].
    pub final_pose: [f64; 3],
    /// Final distance to the goal \[m\].
    pub final_distance_to_goal_m: f64,
    /// Last planner state seen for the goal (name), if any.
    pub planner_state: Option<String>,
    /// Last planner reason seen for the goal (name), if any.
    pub planner_reason: Option<String>,
    /// The planner's figures from its statuses (cycles, compute time, allocations).
    pub planner: PlannerFigures,
    /// Latencies of a run on the wall clock (`--realtime`; absent in lockstep, whose ages are
    /// simulated time).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<LatencyFigures>,
    /// Simulation steps the real-time loop was late for (`--realtime` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub late_steps: Option<u64>,
    /// Resident memory and CPU share of each process of a `--realtime` run, from its start (the
    /// daemons answering) to its end.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resources: Vec<crate::stats::ProcessFigures>,
    /// The message log of the run (`--record`), if one was written.
    pub record: Option<RecordReport>,
    /// Command input counters of the simulated base.
    pub commands: CommandCounters,
    /// Input messages rejected in the run: the planner's scans, odometry and goals and the
    /// simulated base's commands. A simulated run publishes only well-formed messages, so a
    /// non-zero count means something else published into its domain (a second simulator, a
    /// stray tool): the outcome is then not the stack's alone.
    pub rejected_inputs: u64,
    /// Lockstep steps run.
    pub steps: u64,
    /// Driven path, sampled every centimetre: [t_s, x, y, yaw].
    pub path: Vec<[f64; 4]>,
}

/// The message log of a run in `result.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecordReport {
    /// The `.pgaplog` file.
    pub path: String,
    /// Frames written.
    pub frames: u64,
    /// Why recording stopped early (the log holds the frames before it), if it did.
    pub error: Option<String>,
    /// The MCAP file written from the log (`--mcap`), if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mcap: Option<String>,
}

/// A collision in `result.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CollisionReport {
    /// Simulated time since the start \[s\].
    pub time_s: f64,
    /// \[m\]
    pub x: f64,
    /// \[m\]
    pub y: f64,
    /// \[rad\]
    pub yaw: f64,
}

impl CollisionReport {
    /// From a simulator collision, with the run's start time.
    pub fn new(c: &Collision, start_ns: u64) -> Self {
        Self { time_s: c.time_ns.saturating_sub(start_ns) as f64 * 1e-9, x: c.x, y: c.y, yaw: c.yaw }
    }
}

impl RunResult {
    /// The one-line summary printed at the end of a run.
    pub fn line(&self) -> String {
        let clearance = self.min_clearance_m.map_or("inf".to_owned(), |c| format!("{c:.3}"));
        let mut s = format!(
            "outcome={} family={} seed={} fov={} robot={} sim_time_s={:.2} wall_time_s={:.2} \
             realtime_factor={:.1} path_len_m={:.2} min_clearance_m={clearance}",
            self.outcome.name(),
            self.family,
            self.seed,
            self.fov_deg,
            self.robot,
            self.sim_time_s,
            self.wall_time_s,
            self.realtime_factor,
            self.path_length_m,
        );
        let opt = |v: Option<u32>| v.map_or("none".to_owned(), |v| v.to_string());
        let p = &self.planner;
        let _ = write!(
            s,
            " planner_cycles={} cycle_us_p50={} cycle_us_p99={} cycle_us_max={} heap_allocs_after_warmup={}",
            p.cycles,
            opt(p.cycle_us_p50),
            opt(p.cycle_us_p99),
            opt(p.cycle_us_max),
            p.heap_allocs_after_warmup.map_or("none".to_owned(), |v| v.to_string()),
        );
        if let Some(l) = &self.latency {
            for (name, q) in [
                ("scan_to_command", l.scan_to_command),
                ("scan_arrival_to_command", l.scan_arrival_to_command),
                ("command_to_wheel", l.command_to_wheel),
                ("odom_to_command", l.odom_to_command),
            ] {
                if let Some(q) = q {
                    let _ =
                        write!(s, " {name}_us_p50={} {name}_us_p99={} {name}_us_max={}", q.p50_us, q.p99_us, q.max_us);
                }
            }
            let _ = write!(s, " late_steps={}", self.late_steps.unwrap_or(0));
        }
        for r in &self.resources {
            let _ = write!(
                s,
                " {0}_rss_kib={1}/{2} {0}_cpu_share={3:.3}",
                r.name, r.rss_start_kib, r.rss_end_kib, r.cpu_share_of_one_core
            );
        }
        if self.rejected_inputs > 0 {
            let _ = write!(s, " rejected_inputs={}", self.rejected_inputs);
        }
        if let Some(c) = &self.collision {
            let _ = write!(s, " collision_x={:.3} collision_y={:.3} collision_t_s={:.2}", c.x, c.y, c.time_s);
        }
        if let Some(e) = &self.error {
            let _ = write!(s, " error={e:?}");
        }
        s
    }

    /// `result.json` text.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| format!("{{\"outcome\":\"error\",\"error\":{:?}}}", e.to_string()))
    }
}

/// Path samples as `[t_s, x, y, yaw]` rows.
pub fn path_rows(path: &[PathSample]) -> Vec<[f64; 4]> {
    path.iter().map(|p| [p.t_s, p.x, p.y, p.yaw]).collect()
}

/// What the picture of a run shows.
#[derive(Debug, Clone, Copy)]
pub struct Picture<'a> {
    /// The world.
    pub world: &'a World,
    /// Driven path.
    pub path: &'a [PathSample],
    /// Start pose [m, m, rad].
    pub start: [f64; 3],
    /// Goal.
    pub goal: Point,
    /// Goal tolerance \[m\].
    pub goal_tolerance: f64,
    /// Bumper radius drawn at the start and the collision \[m\].
    pub robot_radius: f64,
    /// Collision point, if any.
    pub collision: Option<Point>,
    /// Planner trajectories (map frame), drawn faintly.
    pub trajectories: &'a [Vec<Point>],
    /// Title line.
    pub title: &'a str,
}

/// Renders the picture as SVG: the map (occupied cells merged into row runs), the driven path,
/// start, goal, collision point and the planner's trajectories. y grows upwards as in the map.
pub fn render_svg(p: &Picture<'_>) -> String {
    let m = p.world.map();
    let res = m.resolution();
    let (x0, y0, x1, y1) = p.world.bounds();
    let (w, h) = (x1 - x0, y1 - y0);
    let px_per_m = (1200.0 / w.max(h)).clamp(10.0, 200.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="{x0} {} {w} {}">"##,
        w * px_per_m,
        (h + 0.06 * h) * px_per_m,
        -y1 - 0.06 * h,
        h + 0.06 * h,
    );
    let _ = writeln!(s, r##"<rect x="{x0}" y="{}" width="{w}" height="{}" fill="white"/>"##, -y1 - 0.06 * h, h * 1.06);
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" font-size="{}" font-family="sans-serif">{}</text>"##,
        x0 + 0.01 * w,
        -y1 - 0.015 * h,
        0.03 * h,
        escape(p.title)
    );
    // World coordinates, y up.
    let _ = writeln!(s, r##"<g transform="scale(1,-1)">"##);
    let _ = writeln!(
        s,
        r##"<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="none" stroke="#bbb" stroke-width="{}"/>"##,
        0.002 * w
    );
    // Occupied cells in cell units, merged into horizontal runs.
    let _ = write!(s, r##"<path transform="translate({x0} {y0}) scale({res})" fill="black" d=""##);
    for iy in 0..m.height() as i64 {
        let mut ix = 0i64;
        while ix < m.width() as i64 {
            if p.world.is_occupied(ix, iy) {
                let start = ix;
                while ix < m.width() as i64 && p.world.is_occupied(ix, iy) {
                    ix += 1;
                }
                let _ = write!(s, "M{start} {iy}h{}v1h-{}z", ix - start, ix - start);
            } else {
                ix += 1;
            }
        }
    }
    let _ = writeln!(s, r##""/>"##);
    let stroke = 0.004 * w.max(h);
    for t in p.trajectories {
        if t.len() > 1 {
            let _ = writeln!(
                s,
                r##"<polyline fill="none" stroke="#6fa8dc" stroke-opacity="0.5" stroke-width="{:.4}" points="{}"/>"##,
                0.5 * stroke,
                points(t.iter().map(|q| (q.x, q.y)))
            );
        }
    }
    let _ = writeln!(
        s,
        r##"<circle cx="{}" cy="{}" r="{}" fill="none" stroke="#2e7d32" stroke-width="{stroke:.4}"/>"##,
        p.goal.x, p.goal.y, p.goal_tolerance
    );
    let _ = writeln!(
        s,
        r##"<circle cx="{}" cy="{}" r="{}" fill="#1565c0" fill-opacity="0.4" stroke="#1565c0" stroke-width="{stroke:.4}"/>"##,
        p.start[0], p.start[1], p.robot_radius
    );
    let (sy, cy) = p.start[2].sin_cos();
    let _ = writeln!(
        s,
        r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#1565c0" stroke-width="{stroke:.4}"/>"##,
        p.start[0],
        p.start[1],
        p.start[0] + 2.0 * p.robot_radius * cy,
        p.start[1] + 2.0 * p.robot_radius * sy
    );
    if p.path.len() > 1 {
        let _ = writeln!(
            s,
            r##"<polyline fill="none" stroke="#e65100" stroke-width="{stroke:.4}" points="{}"/>"##,
            points(p.path.iter().map(|q| (q.x, q.y)))
        );
    }
    if let Some(c) = p.collision {
        let _ = writeln!(
            s,
            r##"<circle cx="{}" cy="{}" r="{}" fill="#c62828" fill-opacity="0.5" stroke="#c62828" stroke-width="{stroke:.4}"/>"##,
            c.x, c.y, p.robot_radius
        );
    }
    let _ = writeln!(s, "</g>\n</svg>");
    s
}

fn points(it: impl Iterator<Item = (f64, f64)>) -> String {
    let mut s = String::new();
    for (x, y) in it {
        let _ = write!(s, "{x:.3},{y:.3} ");
    }
    s.trim_end().to_owned()
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::map::{FREE, OCCUPIED, OccupancyMap};

    #[test]
    fn outcomes_have_the_documented_exit_codes_and_precedence() {
        let codes: Vec<u8> = Outcome::ALL.map(Outcome::exit_code).into();
        assert_eq!(codes, [0, 10, 11, 12, 13, 1]);
        assert!(Outcome::ALL.iter().enumerate().all(|(i, o)| o.index() == i));
        let (driving, aborted, settled) =
            (PlannerVerdict::Driving, PlannerVerdict::Aborted, PlannerVerdict::ReachedAndSettled);
        assert_eq!(judge(true, 0.1, 0.5, aborted, 700.0, 600.0), Some(Outcome::Collision));
        assert_eq!(judge(false, 0.5, 0.5, aborted, 700.0, 600.0), Some(Outcome::Success));
        // A robot that coasted into the tolerance after the planner stopped it succeeded.
        assert_eq!(judge(false, 0.5, 0.5, settled, 700.0, 600.0), Some(Outcome::Success));
        assert_eq!(judge(false, 0.6, 0.5, aborted, 700.0, 600.0), Some(Outcome::Abort));
        assert_eq!(judge(false, 0.6, 0.5, settled, 700.0, 600.0), Some(Outcome::OffGoal));
        assert_eq!(judge(false, 0.6, 0.5, settled, 10.0, 600.0), Some(Outcome::OffGoal));
        assert_eq!(judge(false, 0.6, 0.5, driving, 600.0, 600.0), Some(Outcome::Timeout));
        assert_eq!(judge(false, 0.6, 0.5, driving, 599.99, 600.0), None);
    }

    #[test]
    fn the_goal_counts_as_reached_only_once_the_robot_had_time_to_settle() {
        use interfaces::msg::PlannerState;
        let mut w = GoalWatch::default();
        w.observe(PlannerState::Navigating, 1.0);
        assert_eq!(w.verdict(1.0, 2.0), PlannerVerdict::Driving);
        w.observe(PlannerState::GoalReached, 10.0);
        w.observe(PlannerState::GoalReached, 11.0);
        assert_eq!(w.verdict(11.9, 2.0), PlannerVerdict::Driving);
        assert_eq!(w.verdict(12.0, 2.0), PlannerVerdict::ReachedAndSettled);
        // A goal the planner takes up again (its odometry moved) starts the wait afresh.
        w.observe(PlannerState::Navigating, 12.5);
        w.observe(PlannerState::GoalReached, 13.0);
        assert_eq!(w.verdict(14.0, 2.0), PlannerVerdict::Driving);
        w.observe(PlannerState::Aborted, 14.0);
        w.observe(PlannerState::GoalReached, 14.1);
        assert_eq!(w.verdict(20.0, 2.0), PlannerVerdict::Aborted);
    }

    #[test]
    fn the_picture_shows_map_runs_path_goal_and_collision() {
        let mut m = OccupancyMap::new(10, 5, 0.1, -0.5, 0.0, FREE);
        for ix in 2..6 {
            m.set(ix, 3, OCCUPIED);
        }
        m.set(8, 0, OCCUPIED);
        let world = World::from_map(m);
        let path =
            [PathSample { t_s: 0.0, x: -0.4, y: 0.1, yaw: 0.0 }, PathSample { t_s: 1.0, x: 0.2, y: 0.2, yaw: 0.0 }];
        let traj = vec![vec![Point { x: 0.0, y: 0.0 }, Point { x: 0.1, y: 0.1 }]];
        let svg = render_svg(&Picture {
            world: &world,
            path: &path,
            start: [-0.4, 0.1, 0.0],
            goal: Point { x: 0.4, y: 0.4 },
            goal_tolerance: 0.05,
            robot_radius: 0.02,
            collision: Some(Point { x: 0.2, y: 0.2 }),
            trajectories: &traj,
            title: "dense <0>",
        });
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("M2 3h4v1h-4z") && svg.contains("M8 0h1v1h-1z"), "{svg}");
        assert!(svg.contains("-0.400,0.100 0.200,0.200"));
        assert!(svg.contains("#c62828") && svg.contains("dense &lt;0&gt;"));
        assert_eq!(svg.matches("<polyline").count(), 2);
    }
}
