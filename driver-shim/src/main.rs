//! driver-shim: the last process before the motors. Subscribes to velocity commands, applies the
//! limits, the watchdog and the e-stop latch (the pure core of the library), and commands the
//! wheels through a back end, at a fixed rate on the wall clock or the simulator's lockstep clock.

mod backend;
mod telemetry;

use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::Ordering::Relaxed;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use driver_shim::config::{BackendKind, ShimConfig};
use driver_shim::faults::{FaultMonitor, FeedbackSample};
use driver_shim::odometry::{OdomEstimate, WheelOdometry};
use driver_shim::{CoreConfig, DriveCore, WheelSpeeds};
use interfaces::cli::DaemonArgs;
use interfaces::clock::{CycleTimer, Participant, wall_now_ns};
use interfaces::config::ClockMode;
use interfaces::ipc::PublisherWatch;
use interfaces::msg::{Odometry, Pose2D, Twist2D};
use interfaces::rt::{self, AllocWindow, CycleSample, CycleStats, RtAllocator};
use interfaces::{Domain, Ipc, ShutdownFlag, topics};

use crate::backend::odrive_serial::OdriveSerial;
use crate::backend::sim::SimBackend;
use crate::backend::{Backend, BackendError};
use crate::telemetry::{Reporter, Telemetry};

#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

/// How long the shutdown waits for the zero command to reach the motors.
const STOP_TIMEOUT: Duration = Duration::from_millis(500);

/// How often the live publishers of the command topics are counted again while more than one is
/// registered [ns] (a change of the registered count is checked at once).
const PUBLISHER_CHECK_NS: u64 = 200_000_000;

#[derive(Parser, Debug)]
#[command(
    name = "driver-shim",
    version,
    about = "Turns velocity commands into wheel commands, with limits, a command watchdog and an e-stop latch",
    long_about = "Turns velocity commands (pgap/cmd_vel) into wheel speeds for a differential-drive \
        base, at a fixed rate, and publishes its state on pgap/drive_state.\n\n\
        Every command passes the configured velocity, acceleration, jerk and wheel-speed limits. A \
        command that is NaN, infinite, too old or stamped in the future is rejected and counted; \
        without a fresh command for watchdog.cmd_timeout the base brakes to a stop; an engaging \
        message on pgap/estop stops the wheels at once and latches until a release (engage = 0).\n\n\
        Back ends: \"sim\" publishes pgap/wheel_cmd for the simulator, \"odrive\" drives an ODrive \
        over a serial port (driver-shim/README.md). With the simulator's lockstep clock: --set \
        clock.mode=lockstep. Start a configuration from `driver-shim --print-default-config > \
        shim.toml`.\n\n\
        Exit codes: 0 done, 1 runtime failure, 2 usage error, 3 configuration error (README.md, \
        \"Exit codes\").\n\n\
        Examples:\n  \
        driver-shim --print-default-config\n  \
        driver-shim --check-config --config deploy/config/driver-shim.toml\n  \
        driver-shim --config deploy/config/driver-shim.toml --set backend.kind=sim\n  \
        driver-shim --set clock.mode=lockstep --set limits.max_linear_velocity=0.3"
)]
struct Cli {
    #[command(flatten)]
    args: DaemonArgs,
}

fn main() -> ExitCode {
    interfaces::exit::require_cpu("driver-shim");
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => interfaces::exit::report("driver-shim", &e),
    }
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    let args = &cli.args;
    if args.print_default_config {
        print!("{}", ShimConfig::default().annotated());
        return Ok(());
    }
    interfaces::logging::init();
    let config = ShimConfig::load(args.config.as_deref(), &args.set)?;
    // The domain as start-up resolves it (flags, environment, file): name, root, lengths.
    let domain = args.resolve_domain(&config.ipc)?;
    if args.check_config {
        println!(
            "configuration OK: {} Hz on the {} clock, back end {}, limits {} m/s and {} rad/s, command timeout {} s, \
             e-stop {}; domain '{}' at '{}'",
            config.rate_hz,
            config.clock.mode_name(),
            config.backend.kind.name(),
            config.limits.max_linear_velocity,
            config.limits.max_angular_velocity,
            config.watchdog.cmd_timeout,
            if config.estop.start_latched { "latched at start" } else { "released at start" },
            domain.name(),
            domain.root().display()
        );
        return Ok(());
    }
    run(&domain, &config)
}

fn run(domain: &Domain, config: &ShimConfig) -> Result<()> {
    let shutdown = ShutdownFlag::install()?;
    let ipc = Ipc::open(domain, "driver-shim")?;
    // Subscribe to the e-stop first: its history hands a restarted shim a latched stop.
    let estop = ipc.subscriber(&topics::ESTOP)?;
    let commands = ipc.subscriber(&topics::CMD_VEL)?;
    let state_pub = ipc.publisher(&topics::DRIVE_STATE)?;
    let mut backend: Box<dyn Backend> = match config.backend.kind {
        BackendKind::Sim => {
            let wheels = ipc.publisher(&topics::WHEEL_CMD)?;
            let feedback = ipc.subscriber(&topics::WHEEL_STATE)?;
            // Two shims would both command the simulated wheels.
            let live = wheels.live_publishers()?;
            if live > 1 {
                bail!(
                    "another live process publishes {} in domain '{}' (a second driver-shim?): refusing to start",
                    topics::WHEEL_CMD.name,
                    domain.name()
                );
            }
            Box::new(SimBackend::new(wheels, feedback))
        }
        BackendKind::Odrive => {
            let o = &config.backend.odrive;
            let (b, err) = OdriveSerial::new(o);
            match err {
                None => {
                    tracing::info!(device = %o.device.display(), baud = o.baud, "ODrive port open")
                }
                // Held exclusively by another process: two shims would interleave setpoints.
                Some(nix::errno::Errno::EBUSY) => bail!(
                    "the serial port '{}' is in use by another process (a second driver-shim?): refusing to start",
                    o.device.display()
                ),
                Some(e) => tracing::warn!(
                    device = %o.device.display(),
                    error = %e,
                    "cannot open the ODrive port; retrying every {} s", o.reopen_interval
                ),
            }
            Box::new(b)
        }
    };
    // The odometry: only one live process may publish it.
    let odom_pub = if config.odometry.publish {
        let p = ipc.publisher(&topics::ODOM)?;
        let live = p.live_publishers()?;
        if live > 1 {
            bail!(
                "another live process publishes {} in domain '{}' (the simulator, the base or a second driver-shim?): \
                 refusing to start with odometry.publish = true",
                topics::ODOM.name,
                domain.name()
            );
        }
        Some(p)
    } else {
        None
    };
    let period = Duration::from_nanos(config.period_ns());
    let mut timer = if config.clock.mode == ClockMode::Lockstep {
        if config.backend.kind != BackendKind::Sim {
            tracing::warn!("lockstep with a real motor back end: the motors follow simulated time");
        }
        CycleTimer::lockstep(&ipc, Participant::DriverShim, period)?
    } else {
        CycleTimer::wall(period)
    };
    // systemd: the watchdog is fed by the cycle's timer; READY once the cycle is about to start.
    let mut service = interfaces::service::Service::from_env("driver-shim");
    timer.set_heartbeat(service.heartbeat());
    tracing::info!(
        domain = domain.name(),
        backend = backend.name(),
        rate_hz = config.rate_hz,
        clock = if timer.is_lockstep() { "lockstep" } else { "wall" },
        "driver-shim running"
    );

    let telemetry = Arc::new(Telemetry::default());
    let reporter = Reporter::start(Arc::clone(&telemetry)).context("starting the reporter thread")?;
    service.ready(&format!("driving at {} Hz, back end {}", config.rate_hz, backend.name()))?;
    for w in config.realtime.apply_to_current_thread() {
        tracing::warn!("realtime: {w}");
    }
    rt::use_reserved_pool();

    let mut core = DriveCore::new(CoreConfig::from_config(config));
    let mut faults = FaultMonitor::new(config.fault_config());
    // What the wheels were last told: the command this cycle's feedback answers.
    let mut last_sent = WheelSpeeds::ZERO;
    let mut odometry =
        WheelOdometry::new(config.drive(), config.odometry.max_plausible_wheel_speed, config.initial_pose());
    let mut odom_seq = 0u64;
    let mut odom_watch = PublisherWatch::new(1, PUBLISHER_CHECK_NS);
    let mut stats = LoopStats { cycle: CycleStats::new(rt::warmup::DRIVER_SHIM), ..LoopStats::default() };
    // One planner may command the base, and one shim the simulated wheels.
    let mut cmd_watch = PublisherWatch::new(1, PUBLISHER_CHECK_NS);
    let mut wheel_watch = PublisherWatch::new(1, PUBLISHER_CHECK_NS);
    let monotonic = Instant::now();
    let mut last_now = wall_now_ns();
    let result = loop {
        let tick = match timer.wait(&shutdown) {
            Ok(Some(t)) => t,
            Ok(None) => break Ok(()),
            Err(e) => break Err(anyhow::Error::new(e).context("waiting for the next cycle")),
        };
        let window = AllocWindow::start();
        let started = Instant::now();
        let now = tick.now_ns;
        last_now = now;
        // The fault monitor's clock: simulated time in lockstep, else CLOCK_MONOTONIC (the
        // wall clock may step; the tick's time is the wall clock, for the command stamps).
        let mono_now = if timer.is_lockstep() { now } else { monotonic.elapsed().as_nanos() as u64 };
        stats.skipped += tick.skipped;

        // --- the cycle: no allocation, no lock, no blocking call, no formatting ---
        if estop.drain(|m| core.on_estop(m)).is_err() {
            // Not knowing whether a stop was requested: do not keep driving.
            core.inhibit();
            stats.ipc_errors += 1;
        }
        if commands
            .drain(|c| {
                let _ = core.on_command(c, now);
            })
            .is_err()
        {
            stats.ipc_errors += 1;
        }
        let mut sample = None;
        match backend.poll_feedback(now) {
            Ok(Some(f)) => {
                stats.feedback_samples += 1;
                sample = Some(FeedbackSample { measured: f.reading.velocity, error: f.error });
                if let Ok(Some(e)) = odometry.update(&f.reading)
                    && let Some(p) = &odom_pub
                {
                    odom_seq += 1;
                    if p.publish(&odometry_message(&e, odom_seq)).is_err() {
                        stats.ipc_errors += 1;
                    }
                }
            }
            Ok(None) => {}
            Err(_) => stats.ipc_errors += 1,
        }
        if let Some(f) = faults.update(mono_now, last_sent, sample) {
            // Stops the wheels in this very cycle; the reporter logs it.
            core.latch_fault(f.cause);
            stats.fault = Some(f);
        }
        let out = core.step(now);
        let sent = backend.send(now, out.wheels);
        last_sent = out.wheels;
        if let Err(e) = sent {
            stats.backend_failures += 1;
            stats.backend_last_error = BackendError::to_code(Some(e));
        }
        let state = out.with_backend(sent.is_err(), stats.backend_failures);
        if state_pub.publish(&state).is_err() {
            stats.ipc_errors += 1;
        }
        if timer.done().is_err() {
            stats.ipc_errors += 1;
        }
        // --- end of the cycle ---

        let cycle_ns = started.elapsed().as_nanos() as u64;
        let counters = core.counters();
        // Skipped periods are counted apart (`skipped_cycles`), and the shim has no deadline of
        // its own to overrun: only the allocations and the worst time are taken from the stats.
        stats.cycle.record(CycleSample {
            duration_ns: cycle_ns,
            heap: window.heap_allocs(),
            pool: window.pool_allocs(),
            ..Default::default()
        });
        let t = &telemetry;
        t.cycles.store(counters.cycles, Relaxed);
        t.skipped_cycles.store(stats.skipped, Relaxed);
        t.accepted.store(counters.accepted, Relaxed);
        t.rejected_not_finite.store(counters.rejected_not_finite, Relaxed);
        t.rejected_stale.store(counters.rejected_stale, Relaxed);
        t.rejected_future.store(counters.rejected_future, Relaxed);
        t.rejected_out_of_order.store(counters.rejected_out_of_order, Relaxed);
        t.ignored_while_estopped.store(counters.ignored_while_estopped, Relaxed);
        t.watchdog_trips.store(counters.watchdog_trips, Relaxed);
        t.clock_steps_back.store(counters.clock_steps_back, Relaxed);
        t.estop_engagements.store(counters.estop_engagements, Relaxed);
        t.flags.store(u64::from(state.flags), Relaxed);
        t.backend_failures.store(stats.backend_failures, Relaxed);
        t.backend_error.store(BackendError::to_code(sent.err()), Relaxed);
        t.backend_last_error.store(stats.backend_last_error, Relaxed);
        t.ipc_errors.store(stats.ipc_errors, Relaxed);
        t.heap_allocs_after_warmup.store(stats.cycle.heap_after_warmup, Relaxed);
        t.worst_cycle_heap_allocs.store(stats.cycle.worst_cycle_heap, Relaxed);
        t.pool_allocs.store(stats.cycle.pool_allocs, Relaxed);
        t.worst_cycle_ns.store(stats.cycle.worst_after_warmup_ns, Relaxed);

        // Outside the cycle: a second live publisher of the commands (or of the wheel commands)
        // stops the base from the next cycle on. Counting live publishers lists nodes, so it runs
        // only while more than one is registered (a restarting planner's dead predecessor is
        // told apart within a cycle).
        let mono_ns = monotonic.elapsed().as_nanos() as u64;
        let cmd_change = cmd_watch.update(commands.registered_publishers(), mono_ns, || commands.live_publishers());
        let wheel_change = match backend.registered_publishers() {
            Some(n) => wheel_watch.update(n, mono_ns, || backend.live_publishers().unwrap_or(Ok(n))),
            None => None,
        };
        if cmd_change.is_some() || wheel_change.is_some() {
            core.set_command_conflict(cmd_watch.conflict() || wheel_watch.conflict());
            t.command_conflicts.store(core.counters().command_conflicts, Relaxed);
            t.cmd_vel_publishers.store(cmd_watch.live() as u64, Relaxed);
            t.wheel_cmd_publishers.store(wheel_watch.live() as u64, Relaxed);
            t.command_conflict.store(u64::from(core.command_conflict()), Relaxed);
        }
        t.ignored_while_conflicting.store(core.counters().ignored_while_conflicting, Relaxed);
        t.ignored_while_faulted.store(core.counters().ignored_while_faulted, Relaxed);
        t.feedback_not_finite.store(faults.not_finite(), Relaxed);
        if let Some(f) = stats.fault.take() {
            t.fault_error_code.store(u64::from(f.error_code), Relaxed);
            t.fault_tracking_error.store(f.tracking_error.to_bits(), Relaxed);
            t.fault.store(u64::from(f.cause.code()), Relaxed);
        }
        let o = odometry.counters();
        t.feedback_samples.store(stats.feedback_samples, Relaxed);
        t.odometry_rejected_not_finite.store(o.rejected_not_finite, Relaxed);
        t.odometry_rejected_out_of_order.store(o.rejected_out_of_order, Relaxed);
        t.odometry_rejected_implausible.store(o.rejected_implausible, Relaxed);
        t.odometry_published.store(odom_seq, Relaxed);
        t.odometry_clock_steps.store(o.clock_steps_back, Relaxed);
        if let Some(f) = backend.feedback_counts() {
            t.feedback_late.store(f.late, Relaxed);
            t.feedback_missing.store(f.missing, Relaxed);
            t.feedback_malformed.store(f.malformed, Relaxed);
        }
        // A second live publisher of the odometry: the planner would see two poses. Reported
        // as an error (the reporter names the topic); a restarting predecessor is told apart.
        if let Some(p) = &odom_pub
            && odom_watch.update(p.registered_publishers(), mono_ns, || p.live_publishers()).is_some()
        {
            t.odom_publishers.store(odom_watch.live() as u64, Relaxed);
            t.odom_conflict.store(u64::from(odom_watch.conflict()), Relaxed);
        }
    };

    service.stopping();
    // Orderly stop: zero to the motors (and in the published state) before anything else.
    let stop_now = if timer.is_lockstep() { last_now } else { wall_now_ns() };
    let stopped = backend.stop(stop_now, STOP_TIMEOUT);
    let mut last = interfaces::msg::DriveState { stamp_ns: stop_now, ..Default::default() };
    last.cycle = core.counters().cycles;
    last.rejected_commands = core.counters().rejected();
    last.backend_failures = stats.backend_failures + u64::from(stopped.is_err());
    last.command_age_ns = u64::MAX;
    if core.estop_latched() {
        last.flags |= interfaces::msg::drive_flags::ESTOP_LATCHED;
    }
    if core.command_conflict() {
        last.flags |= interfaces::msg::drive_flags::COMMAND_CONFLICT;
    }
    if core.fault() != interfaces::msg::DriveFault::None {
        last.flags |= interfaces::msg::drive_flags::FAULT;
        last.fault = core.fault().code();
    }
    let _ = state_pub.publish(&last);
    drop(reporter);
    match stopped {
        Ok(()) => tracing::info!(backend = backend.name(), "zero command sent to the motors"),
        Err(e) => {
            tracing::error!(backend = backend.name(), error = %e, "could not send the zero command")
        }
    }
    let k = core.counters();
    tracing::info!(
        cycles = k.cycles,
        heap_allocs_after_warmup = stats.cycle.heap_after_warmup,
        worst_cycle_heap_allocs = stats.cycle.worst_cycle_heap,
        pool_allocs = stats.cycle.pool_allocs,
        worst_cycle_us = stats.cycle.worst_after_warmup_ns / 1000,
        accepted = k.accepted,
        rejected = k.rejected(),
        backend_failures = stats.backend_failures,
        feedback_samples = stats.feedback_samples,
        odometry_published = odom_seq,
        odometry_rejected = odometry.counters().rejected(),
        fault = core.fault().name(),
        "driver-shim stopped"
    );
    if result.is_ok() && stopped.is_err() {
        bail!("the zero command did not reach the motors");
    }
    result
}

/// The odometry message of an estimate.
fn odometry_message(e: &OdomEstimate, seq: u64) -> Odometry {
    Odometry {
        stamp_ns: e.stamp_ns,
        seq,
        pose: Pose2D { x: e.pose.x, y: e.pose.y, yaw: e.pose.yaw },
        twist: Twist2D { v_x: e.twist.v, v_y: 0.0, omega: e.twist.omega },
    }
}

/// Counts kept by the loop itself (the core keeps the others).
#[derive(Debug, Default)]
struct LoopStats {
    feedback_samples: u64,
    skipped: u64,
    ipc_errors: u64,
    backend_failures: u64,
    backend_last_error: u64,
    /// A fault that tripped in this cycle, for the telemetry.
    fault: Option<driver_shim::faults::Fault>,
    cycle: CycleStats,
}
