//! `sim-feeder serve`: the simulator as a standalone daemon, in real time or in lockstep.

use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use interfaces::cli::DaemonArgs;
use interfaces::clock::{CycleTimer, LockstepMaster, ParticipantSet, wall_now_ns};
use interfaces::config::ClockMode;
use interfaces::exit::{self, ConfigProblem};
use interfaces::msg::Pose2D;
use interfaces::rt::{self, AllocWindow, CycleSample, CycleStats};
use interfaces::{Ipc, ShutdownFlag};
use sim_feeder::lockstep::{LockstepDriver, Participants, Pipeline, SensorFrame};
use sim_feeder::sim::SIM_START_NS;
use sim_feeder::{Sim, SimConfig, World};

use super::ports::RobotPorts;
use super::{ServeArgs, default_participants};

fn parse_pose(s: &str) -> Result<Pose2D> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--start '{s}': expected X,Y,YAW in metres and radians"))?;
    match v[..] {
        [x, y, yaw] if v.iter().all(|c| c.is_finite()) => Ok(Pose2D { x, y, yaw }),
        _ => bail!("--start '{s}': expected three finite numbers X,Y,YAW"),
    }
}

pub fn serve(args: &ServeArgs, daemon: &DaemonArgs, cfg: SimConfig) -> Result<u8> {
    let lockstep = cfg.clock.mode == ClockMode::Lockstep;
    let start_ns = if lockstep { SIM_START_NS } else { wall_now_ns() };
    // The start pose and the map are configuration: their errors are configuration errors.
    let mut sim = parse_pose(&args.start)
        .and_then(|start| Ok(Sim::new(World::load(&args.map)?, &cfg, start, args.seed, start_ns)?))
        .map_err(|e| ConfigProblem(format!("{e:#}")))?;
    if let Some(c) = sim.collision() {
        tracing::warn!(x = c.x, y = c.y, "the start pose touches an obstacle: the base will not move");
    }
    // Before the check's exit: a domain that start-up would refuse fails the check too.
    let domain = daemon.resolve_domain(&cfg.ipc)?;
    if daemon.check_config {
        println!(
            "configuration OK: map '{}', {} robot, {} degree lidar of {} beams, {} clock with steps of {} ms; domain '{}' \
             at '{}'",
            args.map.display(),
            cfg.base.model.name(),
            cfg.lidar.fov_deg,
            cfg.lidar.beam_count(),
            cfg.clock.mode.name(),
            cfg.clock.step_ms,
            domain.name(),
            domain.root().display()
        );
        return Ok(exit::SUCCESS);
    }
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        bail!("--duration {d}: must be a positive number of seconds");
    }
    let stop = ShutdownFlag::install()?;
    for w in cfg.realtime.apply_to_current_thread() {
        tracing::warn!("{w}");
    }
    // As in the other daemons: the small allocations of iceoryx2's loans come from the pool.
    rt::use_reserved_pool();
    let mut cycles = CycleStats::new(rt::warmup::SIM);
    let ipc = Ipc::open(&domain, "sim-feeder")?;
    let mut robot = RobotPorts::open(&ipc, &cfg)?;
    // systemd: READY once the robot's topics (and in lockstep the clock) are open; the watchdog
    // is fed by the stepping loop.
    let mut service = interfaces::service::Service::from_env("sim-feeder");
    let status = format!("simulating {} in domain {}", args.map.display(), domain.name());
    let step = Duration::from_nanos(cfg.step_ns());
    let end_ns = args.duration.map(|d| end_time_ns(start_ns, d));
    let wall = Instant::now();
    let mut collision_reported = sim.collision().is_some();
    let mut dropped = Vec::new();
    let mut late_steps = 0u64;
    tracing::info!(
        domain = domain.name(),
        map = %args.map.display(),
        robot = cfg.base.model.name(),
        clock = cfg.clock.mode.name(),
        beams = sim.lidar().beam_count(),
        "simulator serving"
    );

    let mut sensors = SensorFrame::default();
    if lockstep {
        let participants =
            if args.participants.is_empty() { default_participants(cfg.base.model) } else { args.participants.clone() };
        let mut master =
            LockstepMaster::new(&ipc, &participants, step, Duration::from_secs_f64(cfg.clock.ack_timeout_s))?;
        master.set_heartbeat(service.heartbeat());
        service.ready(&status)?;
        let mut daemons = Daemons {
            master,
            robot: &mut robot,
            stop: &stop,
            cfg: &cfg,
            end_ns,
            start_ns,
            tick_ns: start_ns,
            dropped: &mut dropped,
            cycles: &mut cycles,
            meter: None,
            collision_reported: &mut collision_reported,
        };
        LockstepDriver::new(Pipeline::Off).run(&mut sim, &mut daemons)?;
    } else {
        let mut timer = CycleTimer::wall(step);
        timer.set_heartbeat(service.heartbeat());
        service.ready(&status)?;
        // Sim time is wall time from here on, whatever the set-up cost. The timer's first wait
        // returns at once: take it first, so that the data of time t + step is published at
        // t + step, not a step early (stamped in the future).
        timer.wait(&stop)?;
        sim.restart_clock(wall_now_ns());
        sensors.take_due(&mut sim);
        robot.publish(&sensors);
        while let Some(tick) = timer.wait(&stop)? {
            let meter = Meter::start();
            robot.receive_commands(&mut sim);
            // Keep simulated time on the wall clock: integrate the steps a late cycle missed.
            late_steps += tick.skipped;
            for _ in 0..=tick.skipped {
                sim.step();
            }
            sensors.take_due(&mut sim);
            robot.publish(&sensors);
            cycles.record(meter.sample(cfg.step_ns(), tick.skipped));
            report_collision(&sim, &mut collision_reported);
            if end_ns.is_some_and(|e| sim.now_ns() >= e) {
                break;
            }
        }
    }

    service.stopping();
    let s = sim.stats();
    let c = s.commands;
    tracing::info!(
        sim_time_s = sim.elapsed_s(),
        wall_time_s = wall.elapsed().as_secs_f64(),
        path_length_m = s.path_length_m,
        min_clearance_m = s.min_clearance_m,
        collided = s.collision.is_some(),
        commands_accepted = c.accepted,
        commands_rejected = c.not_finite + c.implausible + c.wrong_kind + c.out_of_order,
        commands_overflowed = c.overflowed,
        command_timeouts = c.timeouts,
        late_steps,
        cycles = cycles.cycles,
        worst_cycle_us = cycles.worst_after_warmup_ns / 1000,
        overruns = cycles.overruns,
        heap_allocs_after_warmup = cycles.heap_after_warmup,
        worst_cycle_heap_allocs = cycles.worst_cycle_heap,
        pool_allocs = cycles.pool_allocs,
        publish_failures = robot.publish_failures,
        receive_failures = robot.receive_failures,
        dropped_participants = ?dropped,
        "simulator stopped"
    );
    Ok(0)
}

/// The lockstep participants of `serve`, whoever they are: a participant that stops
/// acknowledging is reported and left out, so a crash does not hang the simulation
/// (`interfaces::clock`); a stop request or the end of `--duration` ends the run.
struct Daemons<'a> {
    master: LockstepMaster,
    robot: &'a mut RobotPorts,
    stop: &'a ShutdownFlag,
    cfg: &'a SimConfig,
    end_ns: Option<u64>,
    start_ns: u64,
    /// The time of the last tick published.
    tick_ns: u64,
    dropped: &'a mut Vec<String>,
    cycles: &'a mut CycleStats,
    /// The simulator's own work is its cycle (from the commands' arrival to the tick's
    /// publication); the wait for the participants is not.
    meter: Option<Meter>,
    collision_reported: &'a mut bool,
}

impl Participants for Daemons<'_> {
    type Done = ();
    type Error = anyhow::Error;

    fn publish(&mut self, _tick_ns: u64, sensors: &SensorFrame) -> Result<()> {
        self.robot.publish(sensors);
        Ok(())
    }

    fn start(&mut self, tick_ns: u64) -> Result<()> {
        let timeout = Duration::from_secs_f64(self.cfg.clock.start_timeout_s);
        // As `run`: every participant subscribed, with the first tick's sensor data, before any
        // runs the first tick.
        let joining = std::time::Instant::now();
        self.master.await_subscribers(timeout, self.stop);
        self.robot.deliver_history()?;
        let missing = match self.master.start(tick_ns, timeout.saturating_sub(joining.elapsed()), self.stop) {
            // A signal interrupts the wait, which the IPC layer reports as an error.
            Err(_) if self.stop.is_set() => ParticipantSet::EMPTY,
            r => r?,
        };
        if !missing.is_empty() && !self.stop.is_set() {
            tracing::warn!(%missing, "lockstep participants did not join; going on without them");
            self.master.forget(missing);
            self.dropped.push(missing.to_string());
        }
        Ok(())
    }

    fn tick(&mut self, tick_ns: u64) -> Result<()> {
        match self.master.publish_tick(tick_ns, self.stop) {
            // `collect` ends the run.
            Err(_) if self.stop.is_set() => return Ok(()),
            r => r?,
        }
        self.tick_ns = tick_ns;
        if let Some(m) = self.meter.take() {
            self.cycles.record(m.sample(self.cfg.step_ns(), 0));
        }
        Ok(())
    }

    fn wait(&mut self) -> Result<()> {
        let report = match self.master.wait_acks(self.stop) {
            Err(_) if self.stop.is_set() => return Ok(()),
            r => r?,
        };
        if !report.missing.is_empty() && !self.stop.is_set() {
            let t_s = (self.tick_ns - self.start_ns) as f64 * 1e-9;
            tracing::warn!(missing = %report.missing, t_s, "participants stopped acknowledging; going on without them");
            self.master.forget(report.missing);
            self.dropped.push(report.missing.to_string());
        }
        Ok(())
    }

    fn collect(&mut self, _tick_ns: u64, sim: &mut Sim) -> Result<ControlFlow<()>> {
        report_collision(sim, self.collision_reported);
        if self.stop.is_set() || self.end_ns.is_some_and(|e| sim.now_ns() >= e) {
            return Ok(ControlFlow::Break(()));
        }
        self.meter = Some(Meter::start());
        self.robot.receive_commands(sim);
        Ok(ControlFlow::Continue(()))
    }
}

/// One simulation cycle being measured, for [`CycleStats`].
struct Meter {
    window: AllocWindow,
    started: Instant,
}

impl Meter {
    fn start() -> Self {
        Self { window: AllocWindow::start(), started: Instant::now() }
    }

    /// The cycle so far, against the step period `step_ns`, after `skipped` missed periods.
    fn sample(&self, step_ns: u64, skipped: u64) -> CycleSample {
        let duration_ns = self.started.elapsed().as_nanos() as u64;
        CycleSample {
            duration_ns,
            overran: duration_ns > step_ns,
            skipped,
            heap: self.window.heap_allocs(),
            pool: self.window.pool_allocs(),
        }
    }
}

/// When a run of `duration_s` (positive) from `start_ns` ends [ns]. A duration beyond the range
/// of the clock (`1e300`) runs until the clock's end instead of wrapping round to the start.
fn end_time_ns(start_ns: u64, duration_s: f64) -> u64 {
    // `as` saturates: 1e300 s is u64::MAX ns.
    start_ns.saturating_add((duration_s * 1e9) as u64)
}

/// Logs the first collision once (an event, not a per-tick message).
fn report_collision(sim: &Sim, reported: &mut bool) {
    if !*reported && let Some(c) = sim.collision() {
        *reported = true;
        tracing::warn!(
            x = c.x,
            y = c.y,
            t_s = (c.time_ns - sim.start_ns()) as f64 * 1e-9,
            "bumper hit: the base stopped"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_huge_duration_runs_until_the_end_of_the_clock_instead_of_ending_at_once() {
        let start = 1_700_000_000_000_000_000;
        assert_eq!(end_time_ns(start, 2.5), start + 2_500_000_000);
        assert_eq!(end_time_ns(start, 1e300), u64::MAX);
        assert_eq!(end_time_ns(start, 1e11), u64::MAX);
    }

    #[test]
    fn start_poses_parse_or_name_the_option() {
        assert_eq!(parse_pose("-9, 6.2,0").unwrap(), Pose2D { x: -9.0, y: 6.2, yaw: 0.0 });
        for bad in ["1,2", "1,2,x", "1,2,inf", ""] {
            assert!(format!("{:#}", parse_pose(bad).unwrap_err()).contains("--start"), "{bad}");
        }
    }
}
