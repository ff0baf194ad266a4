//! The whole stack in one process, without IPC: the simulator core, the navigator (with the
//! global planner run in-line) and the driver shim's control core, stepped by the lockstep
//! driver of `sim-feeder serve` (`sim_feeder::lockstep`, not pipelined), the planner through the
//! daemon's own cycle (`planner_service::cycle::PlannerCycle`) with the inputs its subscribers
//! would hold, the shim core with the configuration `sim-feeder run` gives the shim process. A
//! development tool for diagnosing and comparing configurations quickly; the real benchmark runs
//! the real processes.

use std::convert::Infallible;
use std::ops::ControlFlow;
use std::path::Path;

use driver_shim::config::ShimConfig;
use driver_shim::control::{CoreConfig, DriveCore};
use interfaces::map::OccupancyMap;
use interfaces::msg::{GoalCommand, NavGoal, VelocityCommand, WheelCommand};
use planner_service::config::ServiceConfig;
use planner_service::cycle::{InlineGlobal, PlannerCycle, QueuedInputs};
use planner_service::global::GlobalPlanner;
use planner_service::nav::Navigator;
use sim_feeder::config::{RobotModel, SimConfig};
use sim_feeder::lockstep::{LockstepDriver, Participants, Pipeline, SensorFrame};
use sim_feeder::report::{self, GoalWatch, Outcome, Picture, Point};
use sim_feeder::scenario::Scenario;
use sim_feeder::sim::SIM_START_NS;
use sim_feeder::{Sim, World};

/// What one in-process run produced.
#[derive(Debug, Clone)]
pub struct InprocRun {
    /// The outcome.
    pub outcome: Outcome,
    /// Simulated time \[s\].
    pub sim_time_s: f64,
    /// Driven path length \[m\].
    pub path_len_m: f64,
    /// Smallest footprint clearance \[m\].
    pub min_clearance_m: f64,
    /// The planner's last state and reason.
    pub planner: String,
    /// The picture, with the last global path drawn.
    pub svg: String,
}

/// The driver-shim configuration of a simulated run of `sim_cfg`: the settings `sim-feeder run`
/// gives the shim process ([`SimConfig::shim_settings`]), then `extra` (`KEY=VALUE`, as its
/// `--shim-set`).
pub fn shim_config(sim_cfg: &SimConfig, extra: &[String]) -> anyhow::Result<ShimConfig> {
    let mut sets = sim_cfg.shim_settings();
    sets.extend_from_slice(extra);
    Ok(ShimConfig::load(None, &sets)?)
}

/// Runs `sc` with `planner` (the planner-service configuration), `shim` (the driver shim's, see
/// [`shim_config`]) and `sim` (the simulator's).
pub fn run(
    sc: &Scenario,
    planner: &ServiceConfig,
    shim: &ShimConfig,
    sim_cfg: &SimConfig,
    seed: u64,
) -> anyhow::Result<InprocRun> {
    run_with_snapshots(sc, planner, shim, sim_cfg, seed, &[], &mut |_, _| {})
}

/// [`run`], calling `snap(time_s, svg)` with a [`snapshot_svg`] at the first planning cycle at or
/// after each of `at_s` (simulated seconds since the start).
pub fn run_with_snapshots(
    sc: &Scenario,
    planner: &ServiceConfig,
    shim: &ShimConfig,
    sim_cfg: &SimConfig,
    seed: u64,
    at_s: &[f64],
    snap: &mut dyn FnMut(f64, String),
) -> anyhow::Result<InprocRun> {
    let mut snaps: Vec<f64> = at_s.to_vec();
    snaps.sort_by(f64::total_cmp);
    let world = World::load(&sc.map)?;
    let known = OccupancyMap::load(&sc.known_map)?;
    let mut sim = Sim::new(world, sim_cfg, sc.start, seed, SIM_START_NS)?;
    let mut stack = Stack {
        global: InlineGlobal::new(GlobalPlanner::new(&planner.global, Some(&known), (0.0, 0.0))?),
        cycle: PlannerCycle::new(planner),
        inputs: QueuedInputs::like_subscribers(),
        answered: 0,
        shim: DriveCore::new(CoreConfig::from_config(shim)),
        model: sim.model(),
        period_ns: (1e9 / planner.rate_hz) as u64,
        next_plan: SIM_START_NS,
        seq: 0,
        goal: NavGoal {
            stamp_ns: SIM_START_NS,
            goal_id: 1,
            x: sc.goal.0,
            y: sc.goal.1,
            yaw: 0.0,
            tolerance: sim_cfg.run.goal_tolerance,
            command: GoalCommand::Navigate.code(),
            frame: 0,
        },
        goal_tolerance: sim_cfg.run.goal_tolerance,
        timeout_s: sim_cfg.run.timeout_s,
        settle_s: sim_cfg.run.settle_s,
        watch: GoalWatch::default(),
        planner_state: String::new(),
        last_path: Vec::new(),
        planned: false,
        velocity: None,
        wheels: None,
        snaps: snaps.into_iter().peekable(),
        snap,
    };
    let outcome = match LockstepDriver::new(Pipeline::Off).run(&mut sim, &mut stack) {
        Ok(outcome) => outcome,
        Err(never) => match never {},
    };
    let stats = sim.stats();
    let path = sim.path();
    let title = format!(
        "{} {} | {} (in-process) | {:.1} s | {}",
        sc.family,
        sc.seed,
        outcome.name(),
        sim.elapsed_s(),
        stack.planner_state
    );
    let collision = sim.collision().map(|c| Point { x: c.x, y: c.y });
    let global_path: Vec<Point> = stack.last_path.iter().map(|&(x, y)| Point { x, y }).collect();
    let mut svg = report::render_svg(&Picture {
        world: sim.world(),
        path: &path,
        start: [sc.start.x, sc.start.y, sc.start.yaw],
        goal: Point { x: sc.goal.0, y: sc.goal.1 },
        goal_tolerance: sim_cfg.run.goal_tolerance,
        robot_radius: sim.footprint().circumscribed_radius(),
        collision,
        trajectories: &[],
        title: &title,
    });
    // The global path on top, dashed.
    if let Some(end) = svg.rfind("</svg>") {
        let pts: Vec<String> = global_path.iter().map(|p| format!("{:.3},{:.3}", p.x, -p.y)).collect();
        svg.insert_str(
            end,
            &format!(r##"<polyline points="{}" fill="none" stroke="#8a2be2" stroke-width="0.06" stroke-dasharray="0.2 0.15"/>"##, pts.join(" ")),
        );
    }
    Ok(InprocRun {
        outcome,
        sim_time_s: sim.elapsed_s(),
        path_len_m: stats.path_length_m,
        min_clearance_m: stats.min_clearance_m,
        planner: stack.planner_state,
        svg,
    })
}

/// The planner and shim cores as lockstep participants: each tick runs the planner's cycle when
/// it is due and the shim's every tick, on what the subscribers would hold.
struct Stack<'a> {
    global: InlineGlobal,
    cycle: PlannerCycle,
    /// What the planner's subscribers would hold at its next cycle.
    inputs: QueuedInputs,
    answered: u64,
    shim: DriveCore,
    model: RobotModel,
    period_ns: u64,
    next_plan: u64,
    seq: u64,
    goal: NavGoal,
    goal_tolerance: f64,
    timeout_s: f64,
    settle_s: f64,
    watch: GoalWatch,
    planner_state: String,
    last_path: Vec<(f64, f64)>,
    /// The tick's outputs, handed to the simulation in `collect`.
    planned: bool,
    velocity: Option<VelocityCommand>,
    wheels: Option<WheelCommand>,
    snaps: std::iter::Peekable<std::vec::IntoIter<f64>>,
    snap: &'a mut dyn FnMut(f64, String),
}

impl Participants for Stack<'_> {
    type Done = Outcome;
    type Error = Infallible;

    fn publish(&mut self, _tick_ns: u64, sensors: &SensorFrame) -> Result<(), Infallible> {
        // The sensor data of this tick reaches the planner's inputs before its cycle at this
        // tick, as in the real lockstep run.
        if let Some(scan) = sensors.scan() {
            self.inputs.scan(scan);
        }
        if let Some(o) = &sensors.odom {
            self.inputs.odom(o);
        }
        Ok(())
    }

    fn start(&mut self, tick_ns: u64) -> Result<(), Infallible> {
        self.tick(tick_ns)
    }

    fn tick(&mut self, now: u64) -> Result<(), Infallible> {
        self.planned = now >= self.next_plan;
        if self.planned {
            self.next_plan += self.period_ns;
            if self.seq == 0 {
                self.inputs.goal(&NavGoal { stamp_ns: now, ..self.goal });
            }
            // The daemon's own cycle.
            let out = self.cycle.step(now, &mut self.inputs, &mut self.global, None);
            let result = self.global.last();
            if result.request_seq != self.answered {
                self.answered = result.request_seq;
                if !result.path.as_slice().is_empty() {
                    self.last_path.clear();
                    self.last_path.extend_from_slice(result.path.as_slice());
                }
            }
            self.seq += 1;
            let cmd = VelocityCommand {
                stamp_ns: now,
                seq: self.seq,
                v_x: out.command.v_x,
                v_y: out.command.v_y,
                omega: out.command.omega,
            };
            self.planner_state = format!("{}/{}", out.state.name(), out.reason.name());
            self.watch.observe(out.state, (now - SIM_START_NS) as f64 * 1e-9);
            match self.model {
                RobotModel::DiffDrive => {
                    let _ = self.shim.on_command(&cmd, now);
                }
                _ => self.velocity = Some(cmd),
            }
        }
        if self.model == RobotModel::DiffDrive {
            let w = self.shim.step(now).wheels;
            self.wheels = Some(WheelCommand { stamp_ns: now, seq: self.seq, left_rad_s: w.left, right_rad_s: w.right });
        }
        Ok(())
    }

    fn wait(&mut self) -> Result<(), Infallible> {
        // The cores ran to completion in `tick`.
        Ok(())
    }

    fn collect(&mut self, _tick_ns: u64, sim: &mut Sim) -> Result<ControlFlow<Outcome>, Infallible> {
        if self.planned
            && let Some(&t) = self.snaps.peek()
            && sim.elapsed_s() >= t
        {
            self.snaps.next();
            (self.snap)(sim.elapsed_s(), snapshot_svg(sim.world(), self.cycle.nav(), sim.truth(), &self.last_path));
        }
        if let Some(cmd) = self.velocity.take() {
            let _ = sim.push_velocity_command(&cmd);
        }
        if let Some(w) = self.wheels.take() {
            let _ = sim.push_wheel_command(&w);
        }
        let truth = sim.truth();
        let to_goal = (truth.x - self.goal.x).hypot(truth.y - self.goal.y);
        let judged = report::judge(
            sim.collision().is_some(),
            to_goal,
            self.goal_tolerance,
            self.watch.verdict(sim.elapsed_s(), self.settle_s),
            sim.elapsed_s(),
            self.timeout_s,
        );
        Ok(judged.map_or(ControlFlow::Continue(()), ControlFlow::Break))
    }
}

/// Loads the scenarios of `csv`.
pub fn scenarios(csv: &Path) -> anyhow::Result<Vec<Scenario>> {
    Ok(sim_feeder::scenario::load_scenarios(csv)?)
}

/// A close-up SVG of the planner's view at one cycle: world cells around the robot, the
/// egocircle's points, every gap (gap lines from its polar origin, the curve, its goal), every
/// trajectory (green feasible, red not), the local goal and the global path. World frame.
pub fn snapshot_svg(world: &World, nav: &Navigator, truth: interfaces::msg::Pose2D, path: &[(f64, f64)]) -> String {
    use std::fmt::Write as _;
    let Some(pose) = nav.pose() else {
        return String::new();
    };
    // Draw in the world frame: odom == map in these runs (no drift configured).
    let (cx, cy) = (truth.x, truth.y);
    let r = 4.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="800" height="800" viewBox="{} {} {} {}">"##,
        cx - r,
        -cy - r,
        2.0 * r,
        2.0 * r
    );
    let _ = writeln!(
        s,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="white"/>"##,
        cx - r,
        -cy - r,
        2.0 * r,
        2.0 * r
    );
    let m = world.map();
    let res = m.resolution();
    let (ix0, iy0) = m.cell_of(cx - r, cy - r);
    let (ix1, iy1) = m.cell_of(cx + r, cy + r);
    for iy in iy0..=iy1 {
        for ix in ix0..=ix1 {
            if m.is_occupied(ix, iy) {
                let (x, y) = m.cell_center(ix, iy);
                let _ = write!(
                    s,
                    r##"<rect x="{:.3}" y="{:.3}" width="{res}" height="{res}" fill="#999"/>"##,
                    x - res / 2.0,
                    -y - res / 2.0
                );
            }
        }
    }
    let pts: Vec<String> = path.iter().map(|p| format!("{:.3},{:.3}", p.0, -p.1)).collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#8a2be2" stroke-width="0.03" stroke-dasharray="0.1 0.08"/>"##,
        pts.join(" ")
    );
    let w = |p: planner_service::geometry::V2| pose.apply(p);
    if let Some(pg) = nav.planner().potential_gap() {
        let ego = pg.egocircle();
        for k in 0..ego.bins() as isize {
            if let Some(p) = ego.point(k) {
                let q = w(p);
                let _ = write!(s, r##"<circle cx="{:.3}" cy="{:.3}" r="0.025" fill="blue"/>"##, q.x, -q.y);
            }
        }
        for (i, g) in pg.gaps().iter().enumerate() {
            let (o, a, b, goal) = (w(g.origin), w(g.p1), w(g.p2), w(g.goal));
            let _ = writeln!(
                s,
                r##"<line x1="{:.3}" y1="{:.3}" x2="{:.3}" y2="{:.3}" stroke="orange" stroke-width="0.02"/>"##,
                o.x, -o.y, a.x, -a.y
            );
            let _ = writeln!(
                s,
                r##"<line x1="{:.3}" y1="{:.3}" x2="{:.3}" y2="{:.3}" stroke="orange" stroke-width="0.02"/>"##,
                o.x, -o.y, b.x, -b.y
            );
            let _ = writeln!(
                s,
                r##"<line x1="{:.3}" y1="{:.3}" x2="{:.3}" y2="{:.3}" stroke="darkorange" stroke-width="0.04"/>"##,
                a.x, -a.y, b.x, -b.y
            );
            let _ = writeln!(s, r##"<circle cx="{:.3}" cy="{:.3}" r="0.05" fill="darkorange"/>"##, goal.x, -goal.y);
            let sc = pg.scores().get(i);
            let color = if sc.is_some_and(|s| s.feasible) { "green" } else { "red" };
            let t: Vec<String> = pg
                .trajectory(i)
                .iter()
                .map(|p| {
                    let q = w(p.pos());
                    format!("{:.3},{:.3}", q.x, -q.y)
                })
                .collect();
            let _ = writeln!(
                s,
                r##"<polyline points="{}" fill="none" stroke="{color}" stroke-width="0.025"/>"##,
                t.join(" ")
            );
            if let Some(at) = sc.and_then(|s| s.collision_at)
                && let Some(p) = pg.trajectory(i).get(at)
            {
                let q = w(p.pos());
                let _ = writeln!(
                    s,
                    r##"<circle cx="{:.3}" cy="{:.3}" r="0.2" fill="none" stroke="red" stroke-width="0.01"/>"##,
                    q.x, -q.y
                );
            }
            if let Some(sc) = sc {
                let _ = writeln!(
                    s,
                    r##"<text x="{:.3}" y="{:.3}" font-size="0.15">{i}: {:.1}{}{}</text>"##,
                    goal.x,
                    -goal.y,
                    sc.value,
                    if g.converted { " c" } else { "" },
                    if g.direct { " d" } else { "" }
                );
            }
        }
        let ex: Vec<String> = pg.executing().iter().map(|p| format!("{:.3},{:.3}", p.x, -p.y)).collect();
        let _ =
            writeln!(s, r##"<polyline points="{}" fill="none" stroke="black" stroke-width="0.015"/>"##, ex.join(" "));
    }
    if let Some(lg) = nav.local_goal() {
        let _ = writeln!(
            s,
            r##"<circle cx="{:.3}" cy="{:.3}" r="0.08" fill="none" stroke="magenta" stroke-width="0.03"/>"##,
            lg.x, -lg.y
        );
    }
    let (sy, cyaw) = truth.yaw.sin_cos();
    let _ = writeln!(
        s,
        r##"<circle cx="{:.3}" cy="{:.3}" r="0.2" fill="none" stroke="black" stroke-width="0.02"/>"##,
        truth.x, -truth.y
    );
    let _ = writeln!(
        s,
        r##"<line x1="{:.3}" y1="{:.3}" x2="{:.3}" y2="{:.3}" stroke="black" stroke-width="0.03"/>"##,
        truth.x,
        -truth.y,
        truth.x + 0.3 * cyaw,
        -(truth.y + 0.3 * sy)
    );
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use driver_shim::config::BackendKind;
    use interfaces::config::ClockMode;

    #[test]
    fn the_in_process_shim_has_the_settings_of_the_shim_process_then_the_extra_ones() {
        let mut sim = SimConfig::default();
        sim.base.wheel_radius = 0.11;
        sim.base.track_width = 0.4;
        let shim = shim_config(&sim, &["limits.max_linear_velocity=0.3".into()]).unwrap();
        assert_eq!((shim.kinematics.wheel_radius, shim.kinematics.track_width), (0.11, 0.4));
        assert_eq!((shim.clock.mode, shim.backend.kind), (ClockMode::Lockstep, BackendKind::Sim));
        assert_eq!(shim.limits.max_linear_velocity, 0.3);
        let bad = shim_config(&sim, &["limits.max_linear_velocity=-1".into()]).unwrap_err().to_string();
        assert!(bad.contains("limits.max_linear_velocity"), "{bad}");
    }
}
