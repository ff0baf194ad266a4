//! `sim-feeder run`: one scenario end to end, in lockstep, with exactly one outcome.
//!
//! Order of every exit path: the simulator's IPC node is closed, the children are stopped and
//! reaped, then the run's private domain is removed; only then are the results written.
//!
//! The runner drains every topic it reads once per tick, after the participants acknowledged
//! it: it sees every planner status (one per planning cycle, for the planner's figures) and,
//! with `--record`, logs every message in tick order (see `record`).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use std::ops::ControlFlow;

use interfaces::clock::{CycleTimer, LockstepMaster, Participant, wall_now_ns};
use interfaces::log::LogHeader;
use interfaces::map::OccupancyMap;
use interfaces::msg::{
    DriveState, Gaps, GlobalPath, GoalCommand, GoalFrame, Localization, NavGoal, Odometry, PlannerState, PlannerStatus,
    SimClock, StatusReason, Trajectory, VelocityCommand,
};
use interfaces::topics::TopicId;
use interfaces::{Domain, Ipc, Publisher, ShutdownFlag, Subscriber, topics};
use sim_feeder::config::{LocalizerSource, RobotModel};
use sim_feeder::localizer::GroundTruthLocalizer;
use sim_feeder::lockstep::{LockstepDriver, Participants, Pipeline, SensorFrame};
use sim_feeder::report::{self, CollisionReport, GoalWatch, Outcome, Picture, Point, RecordReport, RunResult};
use sim_feeder::scenario::{self, Scenario};
use sim_feeder::sim::SIM_START_NS;
use sim_feeder::stats::{LatencyFigures, LatencyTally, PlannerFigures, PlannerTally};
use sim_feeder::{Sim, SimConfig, World};

use super::children::Children;
use super::ports::{Received, RobotPorts};
use super::record::{self, Rec, Recorder};
use super::resources::Resources;
use super::{LOCKSTEP, RunArgs, default_participants};
use interfaces::cli::DaemonArgs;
use interfaces::exit::{self, ConfigProblem};
use sim_feeder::stats::ProcessFigures;

/// Goal id of a run in its private domain (echoed in the planner's status).
const GOAL_ID: u64 = 1;

/// Goal id of a run: 1 in a private domain; with --attach one no earlier run used, so that a
/// status latched from an earlier run (say "aborted" for goal 1) is not taken for this one's.
fn goal_id(private: bool) -> u64 {
    if private { GOAL_ID } else { (interfaces::clock::wall_now_ns() / 1000).max(2) }
}
/// One planner trajectory is kept for the picture per this much simulated time [ns].
const TRAJECTORY_SAMPLE_NS: u64 = 1_000_000_000;
/// How long the children get to stop after SIGTERM.
const STOP_GRACE: Duration = Duration::from_secs(5);

pub fn run(args: &RunArgs, daemon: &DaemonArgs, cfg: SimConfig) -> Result<u8> {
    let check_only = daemon.check_config;
    // The scenario and its maps are part of the run's configuration: their errors are
    // configuration errors (exit code 3), reported before anything starts.
    let (sc, known_map, mut sim) = prepare(args, &cfg).map_err(|e| ConfigProblem(format!("{e:#}")))?;
    if check_only && args.attach {
        // The daemons' domain this run would join.
        daemon.resolve_domain(&cfg.ipc)?;
    }
    if check_only {
        println!(
            "configuration OK: scenario {} {} of '{}' ({} robot, {} degree lidar of {} beams, step {} ms, timeout {} s)",
            sc.family,
            sc.seed,
            args.scenarios.display(),
            cfg.base.model.name(),
            cfg.lidar.fov_deg,
            cfg.lidar.beam_count(),
            cfg.clock.step_ms,
            cfg.run.timeout_s
        );
        return Ok(exit::SUCCESS);
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", sc.family, sc.seed)));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create the output directory '{}'", out.display()))?;
    let stop = ShutdownFlag::install()?;
    for w in cfg.realtime.apply_to_current_thread() {
        tracing::warn!("{w}");
    }

    let (domain, private) =
        if args.attach { (daemon.resolve_domain(&cfg.ipc)?, false) } else { (private_domain()?, true) };
    let participants =
        if args.participants.is_empty() { default_participants(cfg.base.model) } else { args.participants.clone() };
    tracing::info!(
        domain = domain.name(),
        scenario = %format!("{} {}", sc.family, sc.seed),
        robot = cfg.base.model.name(),
        participants = ?participants.iter().map(|p| p.name()).collect::<Vec<_>>(),
        "starting run"
    );

    // Declared before the children so that, also when unwinding, the children stop first.
    let planner_args = planner_args(args, &cfg, &known_map, &out);
    let goal_id = goal_id(private);
    let mut rec = Rec::default();
    if let Some(path) = &record::log_path(args.record.as_deref(), args.mcap.as_deref()) {
        let mut header = LogHeader::new("sim-feeder run", domain.name());
        if private {
            // As planner-service got them (replay runs in-process, whatever the clock mode).
            header.planner_args = planner_args.clone();
        }
        header.note = format!(
            "scenario {} {} of {}; robot {}; fov {} deg; goal ({}, {}) id {goal_id}{}",
            sc.family,
            sc.seed,
            args.scenarios.display(),
            cfg.base.model.name(),
            cfg.lidar.fov_deg,
            sc.goal.0,
            sc.goal.1,
            if private { "" } else { "; attached to running daemons" }
        );
        rec.0 = Some(Recorder::create(path, &header)?);
    }

    let cleanup = PrivateDomain(private.then(|| domain.clone()));
    let mut children = Children::default();
    let mut spawned =
        if private { spawn_children(args, &cfg, &sc, &planner_args, &domain, &out, &mut children) } else { Ok(()) };
    let mut processes = children.pids();
    processes.push(("sim-feeder".to_owned(), std::process::id()));
    // The viewer is not one of the stack's processes: spawned after their pids were taken.
    if let (Ok(()), Some(port)) = (&spawned, args.foxglove) {
        spawned = spawn_viewer(args, port, &known_map, &domain, &out, &mut children);
    }
    let watch = Watch::start(children, stop.clone());
    let ended = match spawned {
        Ok(()) if args.realtime => {
            drive_realtime(goal_id, &cfg, &sc, &domain, &processes, &mut sim, &stop, &watch.abort, &mut rec)
        }
        Ok(()) => drive(goal_id, &cfg, &sc, &domain, &participants, &mut sim, &stop, &watch.abort, &mut rec),
        Err(e) => Ended::error(format!("{e:#}"), Vec::new(), 0, Duration::ZERO),
    };
    let record = record::with_mcap(rec.finish(), args.record.is_some(), args.mcap.as_deref());
    let (mut children, child_exit) = watch.finish();
    children.stop(STOP_GRACE);
    drop(children);
    drop(cleanup);
    let mut ended = ended;
    if let (Outcome::Error, Some(why)) = (ended.outcome, child_exit) {
        ended.error = Some(match ended.error.take() {
            Some(e) if e != ABORTED => format!("{e} ({why})"),
            _ => why,
        });
    }
    if let (Outcome::Error, true, Some(e)) = (ended.outcome, private, ended.error.as_mut()) {
        e.push_str(&format!(" [the children's logs are in {}]", out.display()));
    }
    let result = build_result(&cfg, &sc, &known_map, &sim, &ended, record);
    write_outputs(&out, &result, &sim, &sc, &cfg, &ended.trajectories)?;
    println!("{}", result.line());
    Ok(result.outcome.exit_code())
}

/// The scenario, its known map (absolute) and the simulation at its start.
fn prepare(args: &RunArgs, cfg: &SimConfig) -> Result<(Scenario, PathBuf, Sim)> {
    let scenarios = scenario::load_scenarios(&args.scenarios)?;
    let sc = scenario::find(&scenarios, &args.family, args.seed, &args.scenarios)?.clone();
    let world = World::load(&sc.map)?;
    let known_map = std::fs::canonicalize(&sc.known_map)
        .with_context(|| format!("known map '{}' of scenario {} {}", sc.known_map.display(), sc.family, sc.seed))?;
    // The planner loads it too; checking here gives the error before anything starts.
    OccupancyMap::load(&known_map)?;
    let sim = Sim::new(world, cfg, sc.start, args.seed, SIM_START_NS)?;
    Ok((sc, known_map, sim))
}

/// A fresh domain for one run: a unique short name (unix socket paths are limited to about 100
/// bytes), its root in memory where possible (`interfaces::domain::scratch_base`).
fn private_domain() -> Result<Domain> {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    let name = format!("sf{:x}{:05x}", std::process::id(), nanos & 0xfffff);
    let domain = Domain::new(&name, interfaces::domain::scratch_base().join(format!("pgap-{name}")))?;
    domain.remove_leftovers();
    Ok(domain)
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_owned()).to_string()
}

/// planner-service's arguments: the preset of the robot model, lockstep, the known map, its
/// flight recorder writing into the run's directory (not the user's state directory), then each
/// --planner-set as its --set.
fn planner_args(args: &RunArgs, cfg: &SimConfig, known_map: &Path, out: &Path) -> Vec<String> {
    let preset = if cfg.base.model == RobotModel::Holonomic { "holonomic" } else { "nonholonomic" };
    let mut planner = vec!["--preset".to_owned(), preset.to_owned()];
    if !args.realtime {
        planner.extend(["--set".to_owned(), LOCKSTEP.to_owned()]);
    }
    planner.extend([
        "--set".to_owned(),
        format!("global.known_map={}", toml_string(&known_map.to_string_lossy())),
        "--set".to_owned(),
        format!("flight_recorder.directory={}", toml_string(&out.join("incidents").to_string_lossy())),
    ]);
    planner.extend(args.children.planner_set.iter().flat_map(|s| ["--set".to_owned(), s.clone()]));
    planner
}

/// The directory of the daemons' executables: --bin-dir, else sim-feeder's own.
fn bin_dir(args: &RunArgs) -> Result<PathBuf> {
    Ok(match &args.children.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .context("cannot find the sim-feeder executable (use --bin-dir)")?
            .parent()
            .map(Path::to_path_buf)
            .context("the sim-feeder executable has no directory (use --bin-dir)")?,
    })
}

/// `--foxglove PORT`: the live Foxglove view of the run, with the known map.
fn spawn_viewer(
    args: &RunArgs,
    port: u16,
    known_map: &Path,
    domain: &Domain,
    out: &Path,
    children: &mut Children,
) -> Result<()> {
    let viewer = ["foxglove".to_owned(), "--port".to_owned(), port.to_string(), "--map".to_owned()];
    let viewer: Vec<String> = viewer.into_iter().chain([known_map.to_string_lossy().into_owned()]).collect();
    children.spawn("pgap-topic", &bin_dir(args)?, &viewer, domain, out.join("pgap-topic.log"))?;
    eprintln!("sim-feeder: live view on ws://127.0.0.1:{port} (Foxglove, layout docs/foxglove-layout.json)");
    Ok(())
}

fn spawn_children(
    args: &RunArgs,
    cfg: &SimConfig,
    sc: &Scenario,
    planner: &[String],
    domain: &Domain,
    out: &Path,
    children: &mut Children,
) -> Result<()> {
    let bin_dir = bin_dir(args)?;
    if cfg.base.model == RobotModel::DiffDrive {
        // The same settings pgap-inproc's in-process shim gets.
        // On the wall clock (--realtime) the shim keeps its own clock.
        // With odometry.source = "shim" the shim integrates the wheels into pgap/odom, from the
        // start pose (the odom frame is the map frame at the start, as with the sim's odometry).
        let shim: Vec<String> = cfg
            .shim_settings()
            .into_iter()
            .chain(cfg.shim_odometry_settings(sc.start))
            .filter(|s| !(args.realtime && s == LOCKSTEP))
            .chain(args.children.shim_set.iter().cloned())
            .flat_map(|s| ["--set".to_owned(), s])
            .collect();
        children.spawn("driver-shim", &bin_dir, &shim, domain, out.join("driver-shim.log"))?;
    }
    children.spawn("planner-service", &bin_dir, planner, domain, out.join("planner-service.log"))
}

/// Removes the run's private domain when dropped (after the children, see `run`).
struct PrivateDomain(Option<Domain>);

impl Drop for PrivateDomain {
    fn drop(&mut self) {
        if let Some(d) = &self.0 {
            d.remove_leftovers();
        }
    }
}

/// Watches the children on a thread while the run goes on: a child that exits, or a shutdown
/// request, sets `abort`, which makes the lockstep master stop waiting at once.
struct Watch {
    abort: ShutdownFlag,
    done: Arc<AtomicBool>,
    handle: Option<JoinHandle<(Children, Option<String>)>>,
}

impl Watch {
    fn start(mut children: Children, stop: ShutdownFlag) -> Self {
        let abort = ShutdownFlag::manual();
        let done = Arc::new(AtomicBool::new(false));
        let handle = std::thread::spawn({
            let (abort, done) = (abort.clone(), Arc::clone(&done));
            move || {
                let mut exit = None;
                while !done.load(Ordering::Relaxed) {
                    if stop.is_set() {
                        abort.set();
                    }
                    if exit.is_none() {
                        exit = children.exited();
                        if exit.is_some() {
                            abort.set();
                        }
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                (children, exit)
            }
        });
        Self { abort, done, handle: Some(handle) }
    }

    /// Stops watching and hands the children back, with the first exit seen.
    fn finish(mut self) -> (Children, Option<String>) {
        self.done.store(true, Ordering::Relaxed);
        match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r,
            _ => (Children::default(), Some("the child watcher failed".into())),
        }
    }
}

impl Drop for Watch {
    /// Unwinding past a running watch still stops the children (dropping them stops them).
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Placeholder error of a run stopped by the watcher; replaced by the child's exit status.
const ABORTED: &str = "aborted";

/// How the simulation loop ended.
struct Ended {
    outcome: Outcome,
    error: Option<String>,
    trajectories: Vec<Vec<Point>>,
    steps: u64,
    wall: Duration,
    planner_state: Option<PlannerState>,
    planner_reason: Option<StatusReason>,
    planner: PlannerFigures,
    /// On the wall clock (--realtime) only.
    latency: Option<LatencyFigures>,
    /// Steps the real-time loop was late for (--realtime only).
    late_steps: u64,
    /// Memory and CPU of the run's processes (--realtime only).
    resources: Vec<ProcessFigures>,
}

impl Ended {
    /// How a simulation loop that ran with `view` ended: its outcome, or its error.
    fn of_loop(r: Result<Outcome>, stop: &ShutdownFlag, view: &mut PlannerView, steps: u64, wall: Duration) -> Self {
        let (outcome, error) = match r {
            Ok(o) => (o, None),
            // A signal also interrupts the lockstep wait, which the IPC layer reports as an error.
            Err(_) if stop.is_set() => (Outcome::Error, Some("interrupted".to_owned())),
            Err(e) => (Outcome::Error, Some(format!("{e:#}"))),
        };
        Self {
            outcome,
            error,
            trajectories: std::mem::take(&mut view.trajectories),
            steps,
            wall,
            planner_state: view.state,
            planner_reason: view.reason,
            planner: view.tally.figures(),
            latency: None,
            late_steps: 0,
            resources: Vec::new(),
        }
    }

    fn error(message: String, trajectories: Vec<Vec<Point>>, steps: u64, wall: Duration) -> Self {
        Self {
            outcome: Outcome::Error,
            error: Some(message),
            trajectories,
            steps,
            wall,
            planner_state: None,
            planner_reason: None,
            planner: PlannerFigures::default(),
            latency: None,
            late_steps: 0,
            resources: Vec::new(),
        }
    }
}

/// What the loop learnt from the planner.
#[derive(Default)]
struct PlannerView {
    goal_id: u64,
    acknowledged: bool,
    /// A status of any goal arrived: the planner is up.
    alive: bool,
    watch: GoalWatch,
    state: Option<PlannerState>,
    reason: Option<StatusReason>,
    trajectories: Vec<Vec<Point>>,
    next_trajectory_ns: u64,
    /// Every cycle's figures, whatever goal it served.
    tally: PlannerTally,
    /// Latencies (meaningful on the wall clock).
    latency: LatencyTally,
}

impl PlannerView {
    /// Takes a status of the planner, arrived at simulated time `elapsed_s`.
    fn status(&mut self, s: &PlannerStatus, elapsed_s: f64) {
        self.alive = true;
        self.tally.status(s);
        self.latency.status(s);
        if s.goal_id != self.goal_id {
            return;
        }
        self.acknowledged = true;
        self.state = s.planner_state();
        self.reason = s.status_reason();
        if let Some(state) = self.state {
            self.watch.observe(state, elapsed_s);
        }
    }

    /// Keeps one trajectory per sampling period, moved from the odom frame into the map frame.
    fn trajectory(&mut self, t: &Trajectory, sim: &Sim) {
        if t.goal_id != self.goal_id || sim.now_ns() < self.next_trajectory_ns {
            return;
        }
        self.next_trajectory_ns = sim.now_ns() + TRAJECTORY_SAMPLE_NS;
        let (truth, odom) = (sim.truth(), sim.odom_pose());
        let (s, c) = (truth.yaw - odom.yaw).sin_cos();
        let points = t
            .valid_poses()
            .iter()
            .map(|p| (p.x as f64 - odom.x, p.y as f64 - odom.y))
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .map(|(x, y)| Point { x: truth.x + c * x - s * y, y: truth.y + s * x + c * y })
            .collect();
        self.trajectories.push(points);
    }
}

#[allow(clippy::too_many_arguments)]
fn drive(
    goal_id: u64,
    cfg: &SimConfig,
    sc: &Scenario,
    domain: &Domain,
    participants: &[Participant],
    sim: &mut Sim,
    stop: &ShutdownFlag,
    abort: &ShutdownFlag,
    rec: &mut Rec,
) -> Ended {
    let mut view = PlannerView { goal_id, ..Default::default() };
    let mut driver = LockstepDriver::new(Pipeline::Ahead);
    let mut wall = Instant::now();
    let r = RunParticipants::open(cfg, sc, domain, participants, sim.model(), stop, abort, &mut view, &mut wall, rec)
        .and_then(|mut p| driver.run(sim, &mut p));
    Ended::of_loop(r, stop, &mut view, driver.steps(), wall.elapsed())
}

/// `--realtime`: the simulation on the wall clock, like `serve`, with the daemons on their own
/// clocks; the same ports, goal and outcome rules as in lockstep.
#[allow(clippy::too_many_arguments)]
fn drive_realtime(
    goal_id: u64,
    cfg: &SimConfig,
    sc: &Scenario,
    domain: &Domain,
    processes: &[(String, u32)],
    sim: &mut Sim,
    stop: &ShutdownFlag,
    abort: &ShutdownFlag,
    rec: &mut Rec,
) -> Ended {
    let mut view = PlannerView { goal_id, ..Default::default() };
    let mut wall = Instant::now();
    let (mut steps, mut late_steps) = (0u64, 0u64);
    let mut resources = None;
    let r = RunParticipants::open(cfg, sc, domain, &[], sim.model(), stop, abort, &mut view, &mut wall, rec)
        .and_then(|mut p| p.run_realtime(sim, processes, &mut resources, &mut steps, &mut late_steps));
    if late_steps > 0 {
        tracing::warn!(late_steps, "the real-time loop was late: simulated time fell behind the wall clock");
    }
    Ended {
        latency: Some(view.latency.figures()),
        late_steps,
        resources: resources.map(|r: Resources| r.finish()).unwrap_or_default(),
        ..Ended::of_loop(r, stop, &mut view, steps, wall.elapsed())
    }
}

/// The daemons of a run as the lockstep driver's participants: the robot's topics, the goal,
/// the planner's outputs, the recorder, and the outcome rules.
struct RunParticipants<'a> {
    cfg: &'a SimConfig,
    sc: &'a Scenario,
    stop: &'a ShutdownFlag,
    abort: &'a ShutdownFlag,
    view: &'a mut PlannerView,
    /// Reset when every participant has joined: the run's wall time excludes the start-up.
    wall: &'a mut Instant,
    rec: &'a mut Rec,
    /// None on the wall clock (--realtime).
    master: Option<LockstepMaster>,
    robot: RobotPorts,
    /// On the wall clock with the driver shim: its drive states, for the command-to-wheel latency.
    drive_states: Option<Subscriber<DriveState>>,
    goals: Publisher<NavGoal>,
    status: Subscriber<PlannerStatus>,
    trajectories: Subscriber<Trajectory>,
    /// Recording only: the planner's commands also where the base takes wheel commands.
    cmd_vel: Option<Subscriber<VelocityCommand>>,
    /// Recording only: the clock ticks exactly as the lockstep master published them.
    clock: Option<Subscriber<SimClock>>,
    /// Recording only: the odometry another process (the shim) publishes.
    odom: Option<Subscriber<Odometry>>,
    /// Recording only: the planner's gaps of each cycle (what the live view and MCAP show).
    gaps: Option<Subscriber<Gaps>>,
    global_path: Option<Subscriber<GlobalPath>>,
    /// Recording only: the shim's drive state (what the planner reads for motor faults).
    drive_log: Option<Subscriber<DriveState>>,
    /// `[localizer] source = "ground-truth"`: the odometry the planner receives, the
    /// localiser, its publisher, and the transform to publish with the next tick's sensor data.
    localizer: Option<RunLocalizer>,
    last_tick: u64,
    /// The time of the last tick published.
    tick_ns: u64,
    /// Declared last: the ports above are closed before the node.
    _ipc: Ipc,
}

impl<'a> RunParticipants<'a> {
    #[allow(clippy::too_many_arguments)]
    fn open(
        cfg: &'a SimConfig,
        sc: &'a Scenario,
        domain: &Domain,
        participants: &[Participant],
        model: RobotModel,
        stop: &'a ShutdownFlag,
        abort: &'a ShutdownFlag,
        view: &'a mut PlannerView,
        wall: &'a mut Instant,
        rec: &'a mut Rec,
    ) -> Result<Self> {
        let ipc = Ipc::open(domain, "sim-feeder")?;
        let ack_timeout = Duration::from_secs_f64(cfg.clock.ack_timeout_s);
        Ok(Self {
            robot: RobotPorts::open(&ipc, cfg)?,
            goals: ipc.publisher(&topics::GOAL)?,
            status: ipc.subscriber(&topics::PLANNER_STATUS)?,
            trajectories: ipc.subscriber(&topics::TRAJECTORY)?,
            cmd_vel: (rec.active() && model == RobotModel::DiffDrive)
                .then(|| ipc.subscriber(&topics::CMD_VEL))
                .transpose()?,
            clock: rec.active().then(|| ipc.subscriber(&topics::SIM_CLOCK)).transpose()?,
            odom: (rec.active() && !cfg.sim_publishes_odometry()).then(|| ipc.subscriber(&topics::ODOM)).transpose()?,
            gaps: rec.active().then(|| ipc.subscriber(&topics::GAPS)).transpose()?,
            global_path: rec.active().then(|| ipc.subscriber(&topics::GLOBAL_PATH)).transpose()?,
            drive_log: (rec.active() && model == RobotModel::DiffDrive)
                .then(|| ipc.subscriber(&topics::DRIVE_STATE))
                .transpose()?,
            master: if cfg.clock.mode == interfaces::config::ClockMode::Lockstep {
                Some(LockstepMaster::new(&ipc, participants, Duration::from_nanos(cfg.step_ns()), ack_timeout)?)
            } else {
                None
            },
            drive_states: (cfg.clock.mode == interfaces::config::ClockMode::Wall && model == RobotModel::DiffDrive)
                .then(|| ipc.subscriber(&topics::DRIVE_STATE))
                .transpose()?,
            localizer: match cfg.localizer.source {
                LocalizerSource::None => None,
                LocalizerSource::GroundTruth => Some(RunLocalizer {
                    odom: ipc.subscriber(&topics::ODOM)?,
                    publisher: ipc.publisher(&topics::LOCALIZATION)?,
                    localizer: GroundTruthLocalizer::new(cfg.localizer.rate_hz),
                    pending: None,
                }),
            },
            last_tick: 0,
            tick_ns: SIM_START_NS,
            cfg,
            sc,
            stop,
            abort,
            view,
            wall,
            rec,
            _ipc: ipc,
        })
    }

    fn master(&mut self) -> Result<&mut LockstepMaster> {
        self.master.as_mut().context("lockstep step on the wall clock")
    }

    /// The wall-clock loop of `--realtime`: once the daemons answer, simulated time restarts on
    /// the wall clock and steps with it; each step takes in the commands that arrived during it.
    fn run_realtime(
        &mut self,
        sim: &mut Sim,
        processes: &[(String, u32)],
        resources: &mut Option<Resources>,
        steps: &mut u64,
        late_steps: &mut u64,
    ) -> Result<Outcome> {
        let timeout = Duration::from_secs_f64(self.cfg.clock.start_timeout_s);
        let started = Instant::now();
        let mut shim_seen = self.drive_states.is_none();
        while !(self.view.alive && shim_seen) {
            if self.abort.is_set() {
                return Err(stopped(self.stop));
            }
            if started.elapsed() > timeout {
                bail!("the daemons did not start within {} s", self.cfg.clock.start_timeout_s);
            }
            let view = &mut *self.view;
            self.status.drain(|s| view.status(s, 0.0))?;
            if let Some(d) = &self.drive_states {
                d.drain(|_| shim_seen = true)?;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        // The timer's first wait returns at once: take it now, so that the data of time t + step
        // is published at t + step on the wall clock, not a step early.
        // The daemons are up: what they hold now is their start-up memory.
        *resources = Some(Resources::start(processes));
        let mut timer = CycleTimer::wall(Duration::from_nanos(self.cfg.step_ns()));
        timer.wait(self.stop)?;
        sim.restart_clock(wall_now_ns());
        let mut sensors = SensorFrame::default();
        sensors.take_due(sim);
        self.publish(sim.now_ns(), &sensors)?;
        *self.wall = Instant::now();
        while let Some(tick) = timer.wait(self.stop)? {
            let now = sim.now_ns();
            self.tick(now)?;
            if let Some(d) = &self.drive_states {
                let latency = &mut self.view.latency;
                d.drain(|m| latency.drive_state(m))?;
            }
            if let ControlFlow::Break(outcome) = self.collect(now, sim)? {
                return Ok(outcome);
            }
            // Keep simulated time on the wall clock: integrate the steps a late cycle missed.
            *late_steps += tick.skipped;
            for _ in 0..=tick.skipped {
                sim.step();
                *steps += 1;
            }
            sensors.take_due(sim);
            self.publish(sim.now_ns(), &sensors)?;
            if let Some(scan) = sensors.scan() {
                let stamp = scan.stamp_ns;
                self.view.latency.scan_published(stamp, wall_now_ns().saturating_sub(stamp));
            }
        }
        Err(stopped(self.stop))
    }

    fn record_ticks(&mut self, at_ns: u64) -> Result<()> {
        if let Some(c) = &self.clock {
            // The master repeats tick 1 until everyone has joined: keep each tick once.
            let (rec, last_tick) = (&mut *self.rec, &mut self.last_tick);
            c.drain(|m| {
                if m.tick > *last_tick {
                    *last_tick = m.tick;
                    rec.put(TopicId::SimClock, at_ns, m);
                }
            })?;
        }
        Ok(())
    }

    fn goal(&self, stamp_ns: u64) -> NavGoal {
        // The scenario's goal is in the world's (the map's) frame; without a localiser the
        // planner takes it as an odom-frame goal (the two frames agree at the start).
        let frame = if self.localizer.is_some() { GoalFrame::Map } else { GoalFrame::Odom };
        NavGoal {
            stamp_ns,
            goal_id: self.view.goal_id,
            x: self.sc.goal.0,
            y: self.sc.goal.1,
            yaw: 0.0,
            tolerance: self.cfg.run.goal_tolerance,
            command: GoalCommand::Navigate.code(),
            frame: frame.code(),
        }
    }
}

impl Participants for RunParticipants<'_> {
    type Done = Outcome;
    type Error = anyhow::Error;

    fn publish(&mut self, tick_ns: u64, sensors: &SensorFrame) -> Result<()> {
        self.robot.publish(sensors);
        // The transform computed from the last tick's odometry: published before this tick
        // starts, so the planner has it in this tick in every run.
        if let Some(l) = self.localizer.as_mut()
            && let Some(m) = l.pending.take()
        {
            l.publisher.publish(&m)?;
            self.rec.put(TopicId::Localization, tick_ns, &m);
        }
        if let Some(scan) = sensors.scan() {
            self.rec.put(TopicId::Scan, tick_ns, scan);
        }
        if let Some(o) = &sensors.odom
            && self.cfg.sim_publishes_odometry()
        {
            self.rec.put(TopicId::Odom, tick_ns, o);
        }
        if let Some(w) = &sensors.wheels {
            self.rec.put(TopicId::WheelState, tick_ns, w);
        }
        Ok(())
    }

    fn start(&mut self, tick_ns: u64) -> Result<()> {
        let c = &self.cfg.clock;
        let (timeout, abort) = (Duration::from_secs_f64(c.start_timeout_s), self.abort);
        // Every participant subscribed before any runs the first tick, with the first tick's
        // sensor data (published before they may have subscribed) handed to them.
        let joining = Instant::now();
        self.master()?.await_subscribers(timeout, abort);
        self.robot.deliver_history()?;
        if let Some(l) = &self.localizer {
            l.publisher.deliver_history()?;
        }
        let missing = self.master()?.start(tick_ns, timeout.saturating_sub(joining.elapsed()), abort)?;
        self.record_ticks(tick_ns)?;
        if self.abort.is_set() {
            return Err(stopped(self.stop));
        }
        if !missing.is_empty() {
            bail!("lockstep participants {missing} did not join within {} s", c.start_timeout_s);
        }
        *self.wall = Instant::now();
        Ok(())
    }

    fn tick(&mut self, tick_ns: u64) -> Result<()> {
        // The goal follows the start tick: by then every participant has run a cycle, so its
        // subscribers exist and the goal arrives at the same step in every run (goals have no
        // history, so one published earlier could reach a slow starter or not). The planner may
        // also subscribe late: repeat until it answers.
        if !self.view.acknowledged {
            let g = self.goal(tick_ns);
            self.goals.publish(&g)?;
            self.rec.put(TopicId::Goal, tick_ns, &g);
        }
        let abort = self.abort;
        if let Some(m) = self.master.as_mut() {
            m.publish_tick(tick_ns, abort)?;
        }
        self.tick_ns = tick_ns;
        self.record_ticks(tick_ns)
    }

    fn wait(&mut self) -> Result<()> {
        let abort = self.abort;
        let report = self.master()?.wait_acks(abort)?;
        if self.abort.is_set() {
            return Err(stopped(self.stop));
        }
        if !report.missing.is_empty() {
            bail!(
                "lockstep participants {} did not acknowledge the step at t = {:.2} s within {} s",
                report.missing,
                (self.tick_ns - SIM_START_NS) as f64 * 1e-9,
                self.cfg.clock.ack_timeout_s
            );
        }
        Ok(())
    }

    fn collect(&mut self, tick_ns: u64, sim: &mut Sim) -> Result<ControlFlow<Outcome>> {
        // Every participant has finished the tick: its output is in our buffers (and the
        // simulation is one step ahead of it).
        let (rec, view) = (&mut *self.rec, &mut *self.view);
        if let Some(c) = &self.cmd_vel {
            c.drain(|m| rec.put(TopicId::CmdVel, tick_ns, m))?;
        }
        if let Some(o) = &self.odom {
            o.drain(|m| rec.put(TopicId::Odom, tick_ns, m))?;
        }
        if let Some(d) = &self.drive_log {
            d.drain(|m| rec.put(TopicId::DriveState, tick_ns, m))?;
        }
        if let Some(l) = self.localizer.as_mut() {
            l.collect(sim)?;
        }
        self.robot.receive_commands_with(sim, |c| match c {
            Received::Wheels(m) => rec.put(TopicId::WheelCmd, tick_ns, m),
            Received::Velocity(m) => rec.put(TopicId::CmdVel, tick_ns, m),
        });
        let elapsed_s = sim.elapsed_s();
        self.status.drain(|s| {
            rec.put(TopicId::PlannerStatus, tick_ns, s);
            view.status(s, elapsed_s);
        })?;
        self.trajectories.drain(|t| {
            rec.put(TopicId::Trajectory, tick_ns, t);
            view.trajectory(t, sim);
        })?;
        if let Some(g) = &self.gaps {
            g.drain(|m| rec.put(TopicId::Gaps, tick_ns, m))?;
        }
        if let Some(p) = &self.global_path {
            p.drain(|m| rec.put(TopicId::GlobalPath, tick_ns, m))?;
        }
        let truth = sim.truth();
        let (sc, run) = (self.sc, &self.cfg.run);
        let to_goal = (truth.x - sc.goal.0).hypot(truth.y - sc.goal.1);
        let judged = report::judge(
            sim.collision().is_some(),
            to_goal,
            run.goal_tolerance,
            view.watch.verdict(sim.elapsed_s(), run.settle_s),
            sim.elapsed_s(),
            run.timeout_s,
        );
        if let Some(outcome) = judged {
            return Ok(ControlFlow::Break(outcome));
        }
        if self.abort.is_set() {
            return Err(stopped(self.stop));
        }
        Ok(ControlFlow::Continue(()))
    }
}

/// The ground-truth localiser of a run and its ports.
struct RunLocalizer {
    /// The odometry the planner receives (the shim's, or the simulator's own).
    odom: Subscriber<Odometry>,
    publisher: Publisher<Localization>,
    localizer: GroundTruthLocalizer,
    pending: Option<Localization>,
}

impl RunLocalizer {
    /// Every participant finished the tick: the ground truth of the simulation's time, and the
    /// transform for the newest odometry of the tick, if one is due.
    fn collect(&mut self, sim: &Sim) -> Result<()> {
        self.localizer.truth(sim.now_ns(), sim.truth());
        let mut newest = None;
        self.odom.drain(|o| newest = Some(*o))?;
        if let Some(o) = newest
            && let Some(m) = self.localizer.localize(&o)
        {
            self.pending = Some(m);
        }
        Ok(())
    }
}

fn stopped(stop: &ShutdownFlag) -> anyhow::Error {
    if stop.is_set() { anyhow::anyhow!("interrupted") } else { anyhow::anyhow!(ABORTED) }
}

fn build_result(
    cfg: &SimConfig,
    sc: &Scenario,
    known_map: &Path,
    sim: &Sim,
    e: &Ended,
    record: Option<RecordReport>,
) -> RunResult {
    let stats = sim.stats();
    let truth = sim.truth();
    let wall_s = e.wall.as_secs_f64();
    let sim_s = sim.elapsed_s();
    RunResult {
        outcome: e.outcome,
        error: e.error.clone(),
        family: sc.family.clone(),
        seed: sc.seed,
        fov_deg: cfg.lidar.fov_deg,
        beams: cfg.lidar.beam_count(),
        robot: cfg.base.model.name().to_owned(),
        odometry_source: if cfg.sim_publishes_odometry() { "sim" } else { cfg.odometry.source.name() }.to_owned(),
        map: sc.map.display().to_string(),
        known_map: known_map.display().to_string(),
        start: [sc.start.x, sc.start.y, sc.start.yaw],
        goal: Point { x: sc.goal.0, y: sc.goal.1 },
        goal_tolerance_m: cfg.run.goal_tolerance,
        scenario_extra: sc.extra.iter().map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone()))).collect(),
        sim_time_s: sim_s,
        wall_time_s: wall_s,
        realtime_factor: if wall_s > 0.0 { sim_s / wall_s } else { 0.0 },
        path_length_m: stats.path_length_m,
        min_clearance_m: stats.min_clearance_m.is_finite().then_some(stats.min_clearance_m),
        collision: stats.collision.map(|c| CollisionReport::new(&c, sim.start_ns())),
        final_pose: [truth.x, truth.y, truth.yaw],
        final_distance_to_goal_m: (truth.x - sc.goal.0).hypot(truth.y - sc.goal.1),
        planner_state: e.planner_state.map(|s| s.name().to_owned()),
        planner_reason: e.planner_reason.map(|r| r.name().to_owned()),
        planner: e.planner.clone(),
        latency: e.latency,
        late_steps: e.latency.map(|_| e.late_steps),
        resources: e.resources.clone(),
        record,
        commands: stats.commands,
        rejected_inputs: {
            let c = &stats.commands;
            e.planner.rejected_inputs() + c.not_finite + c.implausible + c.wrong_kind + c.out_of_order
        },
        steps: e.steps,
        path: report::path_rows(&sim.path()),
    }
}

fn write_outputs(
    out: &Path,
    result: &RunResult,
    sim: &Sim,
    sc: &Scenario,
    cfg: &SimConfig,
    traj: &[Vec<Point>],
) -> Result<()> {
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write '{}'", path.display()))
    };
    write("result.json", &result.to_json())?;
    let title = format!(
        "{} {} | {} | fov {} | {} | {:.1} s | {:.2} m",
        sc.family,
        sc.seed,
        result.outcome.name(),
        cfg.lidar.fov_deg,
        result.robot,
        result.sim_time_s,
        result.path_length_m
    );
    let svg = report::render_svg(&Picture {
        world: sim.world(),
        path: &sim.path(),
        start: result.start,
        goal: result.goal,
        goal_tolerance: cfg.run.goal_tolerance,
        robot_radius: sim.footprint().circumscribed_radius(),
        collision: result.collision.map(|c| Point { x: c.x, y: c.y }),
        trajectories: traj,
        title: &title,
    });
    write("run.svg", &svg)
}
