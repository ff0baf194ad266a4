//! The daemon around the navigator (binary only): iceoryx2 ports through `interfaces::ipc`, the
//! fixed-rate planning cycle, the global planner's thread, and the log thread.
//!
//! Threads:
//! - planning (the main thread, real-time): receive, plan, publish, at `rate_hz`, with no heap
//!   allocation, no lock, no blocking I/O and no log formatting;
//! - global: runs the navigator's global requests (A* on the grid), exchanged through lock-free
//!   triple buffers; in lockstep the planning thread waits for the answer at the start of its
//!   next cycle, so the answer to the request of cycle k is used from cycle k + 1 in every run;
//! - log: formats the events the planning thread queued in a fixed-capacity lock-free queue;
//! - recorder: writes the flight recorder's ring to an incident log when the planning thread
//!   hands it over (the planning thread records into a spare ring meanwhile).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;
use heapless::spsc::Queue;
use interfaces::clock::{CycleTimer, Participant};
use interfaces::ipc::{PublisherWatch, WatchChange};
use interfaces::msg::{
    Gaps, GlobalPath, LaserScan, PlannerState, PlannerStatus, StatusReason, Trajectory, VelocityCommand,
};
use interfaces::rt::{self, AllocWindow, CycleSample, CycleStats};
use interfaces::{Domain, Ipc, IpcError, Publisher, ShutdownFlag, Subscriber, topics};
use planner_service::config::{ClockMode, CycleTrigger, ServiceConfig};
use planner_service::cycle::{self as glue, AllocCounts, CycleFigures, CycleInputs, PlannerCycle, ThreadGlobal};
use planner_service::flight::{FlightRecorder, IncidentGate, IncidentKind, prune_incident_logs};
use planner_service::global::GlobalPlanner;
use planner_service::nav::{GlobalRequest, GlobalResult, MAX_PATH_POINTS, NavEvent, NavOutput, run_global};
use triple_buffer::triple_buffer;

/// How often the live publishers of `pgap/odom` are counted again while more than one is
/// registered [ns].
const ODOM_PUBLISHER_CHECK_NS: u64 = 1_000_000_000;

/// Capacity of the log queue [records].
const LOG_QUEUE: usize = 512;

struct Ports {
    scan: Subscriber<interfaces::msg::LaserScan>,
    odom: Subscriber<interfaces::msg::Odometry>,
    goal: Subscriber<interfaces::msg::NavGoal>,
    drive: Subscriber<interfaces::msg::DriveState>,
    /// Optional: without a localiser nothing arrives and the map is the odom frame.
    localization: Subscriber<interfaces::msg::Localization>,
    cmd: Publisher<VelocityCommand>,
    status: Publisher<PlannerStatus>,
    trajectory: Publisher<Trajectory>,
    gaps: Publisher<Gaps>,
    global_path: Publisher<GlobalPath>,
}

impl Ports {
    fn open(ipc: &Ipc) -> Result<Self, IpcError> {
        Ok(Self {
            scan: ipc.subscriber(&topics::SCAN)?,
            odom: ipc.subscriber(&topics::ODOM)?,
            goal: ipc.subscriber(&topics::GOAL)?,
            drive: ipc.subscriber(&topics::DRIVE_STATE)?,
            localization: ipc.subscriber(&topics::LOCALIZATION)?,
            cmd: ipc.publisher(&topics::CMD_VEL)?,
            status: ipc.publisher(&topics::PLANNER_STATUS)?,
            trajectory: ipc.publisher(&topics::TRAJECTORY)?,
            gaps: ipc.publisher(&topics::GAPS)?,
            global_path: ipc.publisher(&topics::GLOBAL_PATH)?,
        })
    }
}

/// What the planning thread reports to the log thread.
#[derive(Debug, Clone, Copy)]
enum Record {
    Nav(NavEvent),
    /// An IPC call failed (`what` names it); the count is of all such failures.
    IpcFailure {
        what: &'static str,
        failures: u64,
    },
    /// The first cycle after warm-up that allocated on the heap.
    HeapAllocation {
        cycle: u64,
        allocs: u64,
    },
    /// The first cycle after warm-up whose pool allocations exceeded its loans: a small
    /// allocation on the real-time path that the pool served.
    PoolAllocation {
        cycle: u64,
        pool: u64,
        loans: u64,
    },
    /// Periodic figures.
    Summary(Summary),
    /// More than one live process publishes `pgap/odom` (`Some(live)`), or one again (`None`).
    OdomPublishers(Option<usize>),
    /// The global planner did not answer within the lockstep wait.
    GlobalLate {
        seq: u64,
    },
    /// The flight recorder handed its ring to the writer.
    Incident(Incident),
}

#[derive(Debug, Clone, Copy, Default)]
struct Summary {
    cycles: u64,
    worst_ns: u64,
    overruns: u64,
    heap_after_warmup: u64,
    pool_allocs: u64,
    state: Option<PlannerState>,
    /// Incidents the flight recorder did not write (within `min_interval`, or no ring free).
    incidents_not_written: u64,
}

/// The cycle's inputs straight from the subscribers, in the order [`PlannerCycle::step`] takes
/// them; a failed receive is remembered for the log.
struct Drain<'a> {
    ports: &'a Ports,
    failed: Option<&'static str>,
}

impl CycleInputs for Drain<'_> {
    fn goals(&mut self, take: &mut dyn FnMut(&interfaces::msg::NavGoal)) {
        if self.ports.goal.drain(|g| take(g)).is_err() {
            self.failed = Some("receive pgap/goal");
        }
    }

    fn scans(&mut self, take: &mut dyn FnMut(&LaserScan)) {
        if self.ports.scan.drain(|s| take(s)).is_err() {
            self.failed = Some("receive pgap/scan");
        }
    }

    fn odometry(&mut self, take: &mut dyn FnMut(&interfaces::msg::Odometry)) {
        if self.ports.odom.drain(|o| take(o)).is_err() {
            self.failed = Some("receive pgap/odom");
        }
    }

    fn drive_states(&mut self, take: &mut dyn FnMut(&interfaces::msg::DriveState)) {
        // Only the newest matters (the latched fault): only it is handed on.
        let mut newest = None;
        if self.ports.drive.drain(|d| newest = Some(*d)).is_err() {
            self.failed = Some("receive pgap/drive_state");
        }
        if let Some(d) = &newest {
            take(d);
        }
    }

    fn localizations(&mut self, take: &mut dyn FnMut(&interfaces::msg::Localization)) {
        // Only the newest transform is used; handing on one per cycle is also what the flight
        // recorder keeps, so that a replay sees the same.
        let mut newest = None;
        if self.ports.localization.drain(|l| newest = Some(*l)).is_err() {
            self.failed = Some("receive pgap/localization");
        }
        if let Some(l) = &newest {
            take(l);
        }
    }
}

/// Runs the daemon until SIGINT or SIGTERM.
pub fn run(cfg: ServiceConfig, global: GlobalPlanner, domain: Domain) -> Result<()> {
    let shutdown = ShutdownFlag::install()?;
    let ipc = Ipc::open(&domain, "planner-service")?;
    let ports = Ports::open(&ipc)?;
    // Two planners in one domain would alternate their commands at the shim (which also stops
    // the base on seeing two): the second refuses to start. A dead predecessor's publisher, not
    // yet cleaned up, is not counted.
    let live = ports.cmd.live_publishers()?;
    if live > 1 {
        anyhow::bail!(
            "another live process publishes {} in domain '{}' (a second planner-service?): refusing to start",
            topics::CMD_VEL.name,
            domain.name()
        );
    }
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let mut timer = match (cfg.clock.mode, cfg.clock.trigger) {
        (ClockMode::Wall, CycleTrigger::Timer) => CycleTimer::wall(period),
        (ClockMode::Wall, CycleTrigger::Scan) => CycleTimer::scan_triggered(&ipc, period)?,
        // The simulator's ticks start every cycle: both triggers plan on the same ticks.
        (ClockMode::Lockstep, _) => CycleTimer::lockstep(&ipc, Participant::Planner, period)?,
    };
    // systemd: READY now that every topic is open; the watchdog is fed by the cycle's timer.
    let mut service = interfaces::service::Service::from_env("planner-service");
    timer.set_heartbeat(service.heartbeat());
    tracing::info!(
        domain = domain.name(),
        rate_hz = cfg.rate_hz,
        clock = ?cfg.clock.mode,
        trigger = cfg.clock.trigger.name(),
        kinematics = ?cfg.planner.robot.kinematics,
        "planner-service started"
    );
    service.ready(&format!("planning at {} Hz in domain {}", cfg.rate_hz, domain.name()))?;
    let planner = PlannerCycle::new(&cfg);
    let (req_in, req_out) = triple_buffer(&GlobalRequest::new(cfg.planner.egocircle.bins));
    let (res_in, res_out) = triple_buffer(&GlobalResult::new(MAX_PATH_POINTS));
    let mut queue: Box<Queue<Record, LOG_QUEUE>> = Box::new(Queue::new());
    let (producer, consumer) = queue.split();
    let threads_stop = AtomicBool::new(false);
    let global_answered = AtomicU64::new(0);

    // Flight recorder: two rings reserved now; one records, the other may be with the writer.
    let fr = &cfg.flight_recorder;
    let cycles = if fr.enabled { (fr.seconds * cfg.rate_hz).ceil() as usize } else { 0 };
    let mut to_writer: Queue<Handoff, 2> = Queue::new();
    let mut from_writer: Queue<Box<FlightRecorder>, 2> = Queue::new();
    let (ring_out, ring_in) = to_writer.split();
    let (spare_out, spare_in) = from_writer.split();
    let mut spare_out = spare_out;
    let active = if fr.enabled {
        let _ = spare_out.enqueue(Box::new(FlightRecorder::new(cycles)));
        Some(Box::new(FlightRecorder::new(cycles)))
    } else {
        None
    };
    let signal = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&signal))?;
    let incident_dir = fr.resolved_directory();
    let keep_bytes = (fr.keep_mib * 1024.0 * 1024.0) as u64;
    let planner_args: Vec<String> = std::env::args().skip(1).collect();
    let domain_name = domain.name().to_owned();

    std::thread::scope(|s| {
        let cycle_thread = std::thread::current();
        let worker = std::thread::Builder::new()
            .name("pgap-global".into())
            .spawn_scoped(s, || global_thread(global, req_out, res_in, &threads_stop, &global_answered, cycle_thread))?
            .thread()
            .clone();
        std::thread::Builder::new().name("pgap-log".into()).spawn_scoped(s, || log_thread(consumer, &threads_stop))?;
        std::thread::Builder::new().name("pgap-recorder".into()).spawn_scoped(s, || {
            let to = IncidentDir { path: &incident_dir, keep_bytes };
            recorder_thread(ring_in, spare_out, &threads_stop, &to, &planner_args, &domain_name)
        })?;
        let mut cycle = Cycle {
            cfg: &cfg,
            ports: &ports,
            timer,
            planner,
            global: ThreadGlobal { requests: req_in, results: res_out, worker: worker.clone() },
            log: producer,
            global_answered: &global_answered,
            trajectory: Box::new(Trajectory::EMPTY),
            gaps: Box::new(Gaps::EMPTY),
            global_path: (Box::new(GlobalPath::EMPTY), 0),
            input_ages_ns: (u64::MAX, u64::MAX),
            stats: Stats {
                cycle: CycleStats::new(rt::warmup::PLANNER),
                reported_allocation: false,
                reported_pool_allocation: false,
                carry: AllocCounts::default(),
                ipc_failures: 0,
                last_summary_ns: 0,
                last_state: None,
            },
            seq: 0,
            odom_watch: PublisherWatch::new(1, ODOM_PUBLISHER_CHECK_NS),
            nav_clock: NavClock::new(cfg.clock.mode == ClockMode::Lockstep),
            flight: Flight {
                active,
                to_writer: ring_out,
                from_writer: spare_in,
                signal,
                command: VelocityCommand::default(),
                last_v_x: 0.0,
                last_state: None,
                sudden_stop_speed: fr.sudden_stop_speed,
                gate: IncidentGate::new(fr.min_interval),
            },
        };
        let result = cycle.run(&shutdown);
        service.stopping();
        // Leave the base stopped whatever happened.
        let _ =
            ports.cmd.publish(&VelocityCommand { stamp_ns: interfaces::clock::wall_now_ns(), ..Default::default() });
        threads_stop.store(true, Ordering::Relaxed);
        worker.unpark();
        tracing::info!(
            cycles = cycle.stats.cycle.cycles,
            worst_us = cycle.stats.cycle.worst_ns / 1000,
            overruns = cycle.stats.cycle.overruns,
            heap_allocs_after_warmup = cycle.stats.cycle.heap_after_warmup,
            incidents_not_written = cycle.flight.gate.not_written,
            "planner-service stopped"
        );
        result
    })
}

#[derive(Debug)]
struct Stats {
    cycle: CycleStats,
    reported_allocation: bool,
    reported_pool_allocation: bool,
    /// What the previous cycle's status publish did, counted in this cycle.
    carry: AllocCounts,
    ipc_failures: u64,
    last_summary_ns: u64,
    last_state: Option<PlannerState>,
}

struct Cycle<'a, 'q> {
    cfg: &'a ServiceConfig,
    ports: &'a Ports,
    timer: CycleTimer,
    planner: PlannerCycle,
    global: ThreadGlobal,
    log: heapless::spsc::Producer<'q, Record>,
    global_answered: &'a AtomicU64,
    trajectory: Box<Trajectory>,
    gaps: Box<Gaps>,
    /// The last global path published, with the navigator's path version it showed.
    global_path: (Box<GlobalPath>, u64),
    /// Ages of the scan and odometry of the last command at its publish ([`glue::input_ages`]).
    input_ages_ns: (u64, u64),
    stats: Stats,
    seq: u64,
    flight: Flight<'q>,
    /// One process may publish the odometry (the simulator, the driver shim or the base).
    odom_watch: PublisherWatch,
    nav_clock: NavClock,
}

/// The navigator's clock. In lockstep the simulated time; on the wall clock `CLOCK_MONOTONIC`
/// carried onto the wall clock's epoch at start, so that it reads like the stamps of the inputs
/// but never steps: a step of the wall clock (NTP syncing late on a board without a real-time
/// clock) then neither fires the goal's timers nor freezes them, and the inputs' stamps are
/// re-anchored per stream (`interfaces::validate::StreamClock`).
struct NavClock {
    lockstep: bool,
    wall_at_start: u64,
    started: Instant,
}

impl NavClock {
    fn new(lockstep: bool) -> Self {
        Self { lockstep, wall_at_start: interfaces::clock::wall_now_ns(), started: Instant::now() }
    }

    /// The navigator's time for a tick at `tick_ns`.
    fn now(&self, tick_ns: u64) -> u64 {
        if self.lockstep {
            tick_ns
        } else {
            self.wall_at_start.saturating_add(self.started.elapsed().as_nanos() as u64)
        }
    }
}

/// Why the flight recorder wrote a log.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Incident {
    Aborted(StatusReason),
    SuddenStop,
    Signal,
}

impl Incident {
    fn name(self) -> String {
        match self {
            Incident::Aborted(r) => format!("aborted-{}", r.name()),
            Incident::SuddenStop => "sudden-stop".into(),
            Incident::Signal => "signal".into(),
        }
    }
}

type Handoff = (Box<FlightRecorder>, Incident, Option<interfaces::msg::NavGoal>);

/// The planning thread's side of the flight recorder.
struct Flight<'q> {
    active: Option<Box<FlightRecorder>>,
    to_writer: heapless::spsc::Producer<'q, Handoff>,
    from_writer: heapless::spsc::Consumer<'q, Box<FlightRecorder>>,
    signal: Arc<AtomicBool>,
    command: VelocityCommand,
    last_v_x: f64,
    last_state: Option<PlannerState>,
    sudden_stop_speed: f64,
    gate: IncidentGate,
}

/// Where the recorder writes incident logs, and how much of them it keeps there.
struct IncidentDir<'a> {
    path: &'a std::path::Path,
    keep_bytes: u64,
}

impl Cycle<'_, '_> {
    fn run(&mut self, shutdown: &ShutdownFlag) -> Result<()> {
        for w in self.cfg.realtime.apply_to_current_thread() {
            tracing::warn!("{w}");
        }
        rt::use_reserved_pool();
        let period_ns = self.timer.period_ns();
        while let Some(tick) = self.timer.wait(shutdown)? {
            self.await_global_in_lockstep();
            let window = AllocWindow::start();
            let started = Instant::now();
            let now = tick.now_ns;
            // The navigator's clock: ages, ordering and its timers on it; the stamps of what
            // the cycle publishes stay on the tick's clock (the wall clock, as the shim's).
            let nav_now = self.nav_clock.now(now);
            let out = self.step(nav_now);
            self.publish(now, &out);
            let compute_ns = started.elapsed().as_nanos() as u64;
            let allocs = AllocCounts::since(&window).plus(std::mem::take(&mut self.stats.carry));
            let sample = CycleSample {
                duration_ns: compute_ns,
                overran: compute_ns > period_ns,
                skipped: tick.skipped,
                heap: allocs.heap,
                pool: allocs.pool,
            };
            if self.stats.cycle.record(sample) {
                if allocs.heap > 0 && !self.stats.reported_allocation {
                    self.stats.reported_allocation = true;
                    self.queue(Record::HeapAllocation { cycle: self.stats.cycle.cycles, allocs: allocs.heap });
                }
                if allocs.unexplained_pool() > 0 && !self.stats.reported_pool_allocation {
                    self.stats.reported_pool_allocation = true;
                    let (cycle, pool, loans) = (self.stats.cycle.cycles, allocs.pool, allocs.loans);
                    self.queue(Record::PoolAllocation { cycle, pool, loans });
                }
            }
            // The status, the gaps and a changed global path are published after the timed
            // part; what they allocate and loan counts in the next cycle.
            let status_window = AllocWindow::start();
            self.publish_status(now, &out, compute_ns, allocs);
            self.publish_gaps(now, &out);
            self.publish_global_path(now);
            self.stats.carry = AllocCounts::since(&status_window);
            self.after_cycle(nav_now, &out);
            self.timer.done()?;
        }
        Ok(())
    }

    fn queue(&mut self, r: Record) {
        // A full queue drops the record: the log thread is behind, the cycle must not wait.
        let _ = self.log.enqueue(r);
    }

    fn ipc_failed(&mut self, what: &'static str) {
        self.stats.ipc_failures += 1;
        let failures = self.stats.ipc_failures;
        // Report the first failures and then every 1000th, not every cycle.
        if failures <= 5 || failures.is_multiple_of(1000) {
            self.queue(Record::IpcFailure { what, failures });
        }
    }

    /// Receive and plan: the one planning cycle over the subscribers.
    fn step(&mut self, now: u64) -> NavOutput {
        // The flight recorder keeps a copy of every input the cycle drains.
        let rec = self.flight.active.as_mut().map(|f| f.begin(now));
        let mut inputs = Drain { ports: self.ports, failed: None };
        let out = self.planner.step(now, &mut inputs, &mut self.global, rec);
        if let Some(what) = inputs.failed {
            self.ipc_failed(what);
        }
        out
    }

    fn publish(&mut self, now: u64, out: &NavOutput) {
        self.seq += 1;
        let cmd = glue::command_message(now, self.seq, out);
        self.flight.command = cmd;
        if self.ports.cmd.publish(&cmd).is_err() {
            self.ipc_failed("publish pgap/cmd_vel");
        }
        // The inputs' ages as the command leaves, on the navigator's clock: on the wall clock
        // the compute time is in them; in lockstep they are simulated time, the same in every run.
        let at = self.nav_clock.now(now);
        self.input_ages_ns = glue::input_ages(self.planner.nav(), at);
        glue::fill_trajectory(&mut self.trajectory, now, out, self.planner.nav());
        let t = &*self.trajectory;
        if self.ports.trajectory.publish_with(|m| *m = *t).is_err() {
            self.ipc_failed("publish pgap/trajectory");
        }
    }

    fn publish_status(&mut self, now: u64, out: &NavOutput, compute_ns: u64, allocs: AllocCounts) {
        let figures = CycleFigures {
            cycle: self.stats.cycle.cycles,
            compute_ns,
            worst_compute_ns: self.stats.cycle.worst_ns,
            deadline_overruns: self.stats.cycle.overruns,
            allocs,
            heap_allocs_after_warmup: self.stats.cycle.heap_after_warmup,
            input_ages_ns: self.input_ages_ns,
        };
        let s = glue::status_message(now, out, self.planner.nav(), &figures);
        if let Some(f) = self.flight.active.as_mut()
            && let Some(r) = f.records_mut_last()
        {
            r.outputs(&self.flight.command, &s);
        }
        if self.ports.status.publish(&s).is_err() {
            self.ipc_failed("publish pgap/planner_status");
        }
    }

    fn publish_gaps(&mut self, now: u64, out: &NavOutput) {
        glue::fill_gaps(&mut self.gaps, now, self.stats.cycle.cycles, out, self.planner.nav());
        let g = &*self.gaps;
        if self.ports.gaps.publish_with(|m| *m = *g).is_err() {
            self.ipc_failed("publish pgap/gaps");
        }
    }

    /// Publishes the navigator's global path when it changed since the last publish (latched:
    /// a viewer that connects later gets the last one).
    fn publish_global_path(&mut self, now: u64) {
        let nav = self.planner.nav();
        let (msg, shown) = &mut self.global_path;
        if nav.path_version() == *shown {
            return;
        }
        *shown = nav.path_version();
        msg.stamp_ns = now;
        msg.goal_id = nav.active_goal().map_or(0, |g| g.goal_id);
        msg.set_path(nav.path());
        let m = &**msg;
        if self.ports.global_path.publish_with(|out| *out = *m).is_err() {
            self.ipc_failed("publish pgap/global_path");
        }
    }

    /// Outside the measured cycle: hand events to the log thread and periodic figures.
    fn after_cycle(&mut self, now: u64, out: &NavOutput) {
        // A second live odometry publisher (listing the nodes only while more than one is
        // registered, so a restarting publisher's dead predecessor is told apart).
        let odom = &self.ports.odom;
        match self.odom_watch.update(odom.registered_publishers(), now, || odom.live_publishers()) {
            Some(WatchChange::Conflict(live)) => self.queue(Record::OdomPublishers(Some(live))),
            Some(WatchChange::Cleared) => self.queue(Record::OdomPublishers(None)),
            None => {}
        }
        let log = &mut self.log;
        self.planner.nav_mut().drain_events(|e| {
            let _ = log.enqueue(Record::Nav(e));
        });
        self.check_incident(now, out);
        if self.stats.last_state != Some(out.state) || now.saturating_sub(self.stats.last_summary_ns) >= 10_000_000_000
        {
            self.stats.last_state = Some(out.state);
            self.stats.last_summary_ns = now;
            let summary = Summary {
                cycles: self.stats.cycle.cycles,
                worst_ns: self.stats.cycle.worst_ns,
                overruns: self.stats.cycle.overruns,
                heap_after_warmup: self.stats.cycle.heap_after_warmup,
                pool_allocs: self.stats.cycle.pool_allocs,
                state: Some(out.state),
                incidents_not_written: self.flight.gate.not_written,
            };
            self.queue(Record::Summary(summary));
        }
    }

    /// Hands the flight recorder's ring to the writer on an incident: a goal aborted, a sudden
    /// stop from speed while navigating (each at most once per `min_interval`), or SIGUSR1.
    /// Recording goes on in the spare ring.
    fn check_incident(&mut self, now: u64, out: &NavOutput) {
        let f = &mut self.flight;
        let moving = f.last_v_x >= f.sudden_stop_speed;
        let braked = f.command.v_x == 0.0 && moving;
        f.last_v_x = f.command.v_x;
        let reason = if out.state == PlannerState::Aborted && f.last_state != Some(PlannerState::Aborted) {
            Some(Incident::Aborted(out.reason))
        } else if braked && matches!(out.state, PlannerState::Navigating | PlannerState::Blocked) {
            Some(Incident::SuddenStop)
        } else if f.signal.swap(false, Ordering::Relaxed) {
            Some(Incident::Signal)
        } else {
            None
        };
        f.last_state = Some(out.state);
        let Some(reason) = reason else { return };
        let kind = match reason {
            Incident::Aborted(_) => Some(IncidentKind::Aborted),
            Incident::SuddenStop => Some(IncidentKind::SuddenStop),
            Incident::Signal => None,
        };
        if kind.is_some_and(|k| !f.gate.admit(k, now)) {
            return;
        }
        let Some(ring) = f.active.take() else {
            // Both rings are with the writer: this incident overlaps the last one's window.
            f.gate.lost();
            return;
        };
        let goal = self.planner.nav().active_goal();
        if let Err((ring, _, _)) = f.to_writer.enqueue((ring, reason, goal)) {
            f.active = Some(ring);
            f.gate.lost();
            return;
        }
        f.active = f.from_writer.dequeue();
        if let Some(k) = kind {
            f.gate.written(k, now);
        }
        let _ = self.log.enqueue(Record::Incident(reason));
    }

    /// In lockstep, the answer to the global request of one cycle is used at the next, in every
    /// run: wait for it (the global thread had the simulated time in between to compute it).
    fn await_global_in_lockstep(&mut self) {
        let awaiting = self.planner.nav().awaiting();
        if self.timer.is_lockstep() && awaiting != 0 {
            let started = Instant::now();
            while self.global_answered.load(Ordering::Acquire) < awaiting {
                if started.elapsed() > Duration::from_secs(30) {
                    self.queue(Record::GlobalLate { seq: awaiting });
                    break;
                }
                // The global thread wakes this one when it answers.
                std::thread::park_timeout(Duration::from_millis(1));
            }
        }
    }
}

fn global_thread(
    mut planner: GlobalPlanner,
    mut requests: triple_buffer::Output<GlobalRequest>,
    mut results: triple_buffer::Input<GlobalResult>,
    stop: &AtomicBool,
    answered: &AtomicU64,
    cycle_thread: std::thread::Thread,
) {
    let mut last = 0;
    while !stop.load(Ordering::Relaxed) {
        requests.update();
        let req = requests.peek_output_buffer();
        if req.seq != 0 && req.seq != last {
            last = req.seq;
            run_global(&mut planner, req, results.input_buffer_mut());
            results.publish();
            answered.store(last, Ordering::Release);
            // In lockstep the planning thread may be waiting for this answer.
            cycle_thread.unpark();
        } else {
            // Until the next request (which wakes it) or, at the latest, a look at `stop`.
            std::thread::park_timeout(GLOBAL_IDLE_CHECK);
        }
    }
}

/// How long the idle global thread sleeps before it looks at the stop flag again; requests and
/// the stop itself wake it at once.
const GLOBAL_IDLE_CHECK: Duration = Duration::from_millis(100);

/// Writes the rings the planning thread hands over as incident logs, and hands them back.
fn recorder_thread(
    mut rings: heapless::spsc::Consumer<'_, Handoff>,
    mut spares: heapless::spsc::Producer<'_, Box<FlightRecorder>>,
    stop: &AtomicBool,
    to: &IncidentDir<'_>,
    planner_args: &[String],
    domain: &str,
) {
    let dir = to.path;
    loop {
        while let Some((mut ring, reason, goal)) = rings.dequeue() {
            let mut header = interfaces::log::LogHeader::new("planner-service flight recorder", domain);
            header.planner_args = planner_args.to_vec();
            header.note = format!("incident: {}", reason.name());
            let path = dir.join(format!("incident-{}-{}.pgaplog", header.created_unix_ns, reason.name()));
            let written = std::fs::create_dir_all(dir)
                .map_err(interfaces::log::LogError::from)
                .and_then(|()| std::fs::File::create(&path).map_err(interfaces::log::LogError::from))
                .and_then(|f| ring.write_log(std::io::BufWriter::new(f), &header, goal).map(|_| ()));
            match written {
                Ok(()) => {
                    tracing::warn!(path = %path.display(), cycles = ring.len(), "flight recorder log written");
                    match prune_incident_logs(dir, to.keep_bytes, &path) {
                        Ok(0) => {}
                        Ok(deleted) => {
                            tracing::info!(deleted, "oldest incident logs deleted (flight_recorder.keep_mib)")
                        }
                        Err(e) => tracing::error!(dir = %dir.display(), "cannot prune the incident logs: {e}"),
                    }
                }
                Err(e) => {
                    tracing::error!(path = %path.display(), "cannot write the flight recorder log: {e}")
                }
            }
            ring.clear();
            if spares.enqueue(ring).is_err() {
                tracing::error!("flight recorder: no room to return a ring");
            }
        }
        if stop.load(Ordering::Relaxed) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn log_thread(mut records: heapless::spsc::Consumer<'_, Record>, stop: &AtomicBool) {
    loop {
        while let Some(r) = records.dequeue() {
            log(r);
        }
        if stop.load(Ordering::Relaxed) {
            while let Some(r) = records.dequeue() {
                log(r);
            }
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn log(r: Record) {
    match r {
        Record::Nav(e) => match e {
            NavEvent::GoalAccepted { id, x, y, frame } => {
                tracing::info!(goal = id, x, y, frame = frame.name(), "goal accepted")
            }
            NavEvent::GoalRejected(why) => tracing::warn!(%why, "goal rejected"),
            NavEvent::GoalReached { id } => tracing::info!(goal = id, "goal reached"),
            NavEvent::GoalEnded { id, reason } => match reason {
                StatusReason::Cancelled | StatusReason::Preempted => {
                    tracing::info!(goal = id, reason = reason.name(), "goal ended")
                }
                _ => tracing::warn!(goal = id, reason = reason.name(), "goal aborted"),
            },
            NavEvent::ScanRejected(why) => tracing::warn!(%why, "scan rejected"),
            NavEvent::OdometryRejected(why) => tracing::warn!(%why, "odometry rejected"),
            NavEvent::OdometryReset => {
                tracing::warn!("odometry jumped and stayed: taken as a reset, perception cleared")
            }
            NavEvent::State { state, reason } => {
                tracing::info!(state = state.name(), reason = reason.name(), "state")
            }
            NavEvent::GlobalFailed(e) => tracing::warn!("global planning failed: {e}"),
            NavEvent::DriveFault { code } => tracing::error!(
                fault = interfaces::msg::DriveFault::from_code(code).map_or("unknown", |f| f.name()),
                code,
                "the base reports a latched motor fault (pgap/drive_state): commanding zero until it clears"
            ),
            NavEvent::DriveFaultCleared => tracing::info!("the base no longer reports a motor fault"),
            NavEvent::LocalizationRejected(why) => tracing::warn!(%why, "localization rejected"),
            NavEvent::LocalizationStarted { x, y, yaw } => tracing::info!(
                x,
                y,
                yaw,
                "first map -> odom transform on pgap/localization: global planning in the map frame"
            ),
            NavEvent::LocalizationStale { age_ns, spells } => tracing::warn!(
                age_s = age_ns as f64 * 1e-9,
                spells,
                "the map -> odom transform is older than localization.max_age: the last one stays in use"
            ),
            NavEvent::LocalizationFresh => tracing::info!("the map -> odom transform is fresh again"),
            NavEvent::LocalizationDropped => tracing::warn!(
                "odometry reset: the map -> odom transform was dropped until the localiser sends one for the new frame"
            ),
            NavEvent::ClockStep { input, step_ns } => tracing::warn!(
                input,
                step_s = step_ns as f64 * 1e-9,
                "the input's clock stepped (its stamps jumped and stayed): ordering and ages re-anchored on it"
            ),
        },
        Record::IpcFailure { what, failures } => tracing::error!(what, failures, "IPC call failed"),
        Record::HeapAllocation { cycle, allocs } => {
            tracing::error!(cycle, allocs, "heap allocation in the planning cycle after warm-up")
        }
        Record::PoolAllocation { cycle, pool, loans } => tracing::error!(
            cycle,
            pool,
            loans,
            "small allocation in the planning cycle after warm-up: more pool allocations than loans"
        ),
        Record::Summary(s) => tracing::info!(
            cycles = s.cycles,
            worst_us = s.worst_ns / 1000,
            overruns = s.overruns,
            heap_allocs_after_warmup = s.heap_after_warmup,
            pool_allocs = s.pool_allocs,
            state = s.state.map(|x| x.name()),
            incidents_not_written = s.incidents_not_written,
            "cycle figures"
        ),
        Record::OdomPublishers(Some(live)) => tracing::error!(
            topic = topics::ODOM.name,
            publishers = live,
            "more than one live process publishes pgap/odom (the simulator, the driver shim, the base?): \
             their poses interleave; only one may publish it (sim-feeder odometry.source, driver-shim \
             odometry.publish)"
        ),
        Record::OdomPublishers(None) => tracing::info!(topic = topics::ODOM.name, "one publisher of pgap/odom again"),
        Record::GlobalLate { seq } => {
            tracing::error!(seq, "global planner did not answer within 30 s")
        }
        Record::Incident(i) => {
            tracing::warn!(reason = %i.name(), "incident: writing the flight recorder's log")
        }
    }
}
