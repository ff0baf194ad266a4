//! The lockstep driver: the one order in which the simulation steps, hands out its sensor data,
//! lets the participants run a tick and takes their commands. `sim-feeder run` and `sim-feeder
//! serve` drive the daemons through it over iceoryx2, `pgap-inproc` drives the planner and shim
//! cores in one process; each supplies a [`Participants`] and the driver never touches I/O.
//!
//! One tick at simulated time `t`: the sensor data due at `t` is published, the participants are
//! started on `t`, and once they have all finished, their output (the commands) goes into the
//! simulation. Where the step from `t` to the next tick falls is the [`Pipeline`].

use std::ops::ControlFlow;

use interfaces::msg::{LaserScan, Odometry, WheelState};

use crate::Sim;

/// When the simulation computes the step after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pipeline {
    /// After the tick's commands arrived: the motion over `[t, t + step]` follows the commands
    /// computed at `t` (`serve`, `pgap-inproc`).
    Off,
    /// While the participants run the tick: the motion over `[t, t + step]` uses only commands
    /// stamped before `t`, so the step and its ray casting overlap the participants' compute
    /// (`run`, whose outcomes the benchmark reports).
    Ahead,
}

/// The sensor data due at one simulated time, computed into memory reserved once.
#[derive(Debug)]
pub struct SensorFrame {
    /// A scan is due; it is in [`SensorFrame::scan_msg`].
    pub scan: bool,
    /// The last scan computed (boxed: a scan is 15 kB).
    pub scan_msg: Box<LaserScan>,
    /// Odometry, if due.
    pub odom: Option<Odometry>,
    /// The wheel encoders' reading (every step, differential drive only).
    pub wheels: Option<WheelState>,
}

impl Default for SensorFrame {
    fn default() -> Self {
        Self { scan: false, scan_msg: Box::new(LaserScan::EMPTY), odom: None, wheels: None }
    }
}

impl SensorFrame {
    /// Takes from `sim` what is due at its current time (ray casting included).
    pub fn take_due(&mut self, sim: &mut Sim) {
        let due = sim.take_due();
        self.scan = due.scan;
        if due.scan {
            sim.fill_scan(&mut self.scan_msg);
        }
        self.odom = due.odom.then(|| sim.odometry());
        self.wheels = sim.wheel_state();
    }

    /// The scan, if one is due.
    pub fn scan(&self) -> Option<&LaserScan> {
        self.scan.then_some(&*self.scan_msg)
    }
}

/// The other side of lockstep: the processes (or in-process cores) that run each tick.
pub trait Participants {
    /// What ends a run (an outcome, or a stop request).
    type Done;
    /// What a failure is.
    type Error;

    /// Hands out the sensor data of the tick at `tick_ns` (what the participants read at it).
    fn publish(&mut self, tick_ns: u64, sensors: &SensorFrame) -> Result<(), Self::Error>;

    /// Runs the first tick, at `tick_ns`: returns once every participant has joined and run it.
    fn start(&mut self, tick_ns: u64) -> Result<(), Self::Error>;

    /// Starts the tick at `tick_ns`: the participants run their cycles of it.
    fn tick(&mut self, tick_ns: u64) -> Result<(), Self::Error>;

    /// Returns once every participant has finished the last tick started.
    fn wait(&mut self) -> Result<(), Self::Error>;

    /// Takes the participants' output of the tick at `tick_ns` (their commands into `sim`) and
    /// says whether the run goes on.
    fn collect(&mut self, tick_ns: u64, sim: &mut Sim) -> Result<ControlFlow<Self::Done>, Self::Error>;
}

/// Steps a simulation in lockstep with its participants.
#[derive(Debug)]
pub struct LockstepDriver {
    pipeline: Pipeline,
    sensors: SensorFrame,
    steps: u64,
}

impl LockstepDriver {
    /// A driver with its sensor memory reserved; the loop itself allocates nothing.
    pub fn new(pipeline: Pipeline) -> Self {
        Self { pipeline, sensors: SensorFrame::default(), steps: 0 }
    }

    /// Simulation steps computed so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Runs `sim` with `participants` from the simulation's current time until
    /// [`Participants::collect`] ends it, or a participant fails.
    pub fn run<P: Participants>(&mut self, sim: &mut Sim, participants: &mut P) -> Result<P::Done, P::Error> {
        // The participants run their first cycle on the sensor data of the start time.
        let mut tick_ns = sim.now_ns();
        self.sensors.take_due(sim);
        participants.publish(tick_ns, &self.sensors)?;
        participants.start(tick_ns)?;
        if self.pipeline == Pipeline::Ahead {
            self.advance(sim);
        }
        loop {
            if let ControlFlow::Break(done) = participants.collect(tick_ns, sim)? {
                return Ok(done);
            }
            if self.pipeline == Pipeline::Off {
                self.advance(sim);
            }
            tick_ns = sim.now_ns();
            participants.publish(tick_ns, &self.sensors)?;
            participants.tick(tick_ns)?;
            if self.pipeline == Pipeline::Ahead {
                self.advance(sim);
            }
            participants.wait()?;
        }
    }

    /// One step, and the sensor data due after it.
    fn advance(&mut self, sim: &mut Sim) {
        sim.step();
        self.steps += 1;
        self.sensors.take_due(sim);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;
    use crate::config::{RobotModel, SimConfig};
    use crate::sim::SIM_START_NS;
    use interfaces::map::{FREE, OccupancyMap};
    use interfaces::msg::{Pose2D, VelocityCommand};

    /// What the fake saw, in order: (call, tick or simulation time in ms since the start).
    #[derive(Debug, Default)]
    struct Fake {
        calls: Vec<(&'static str, u64)>,
        /// The time of the last tick started: the command of that tick is stamped with it.
        started_ms: u64,
        /// Ticks to run before `collect` ends the run.
        ticks: u64,
        fail_at_tick: Option<u64>,
    }

    fn ms(ns: u64) -> u64 {
        (ns - SIM_START_NS) / 1_000_000
    }

    impl Participants for Fake {
        type Done = &'static str;
        type Error = String;

        fn publish(&mut self, tick_ns: u64, sensors: &SensorFrame) -> Result<(), String> {
            // Odometry is due at every tick here, stamped with the tick's time.
            assert_eq!(sensors.odom.map(|o| o.stamp_ns), Some(tick_ns));
            self.calls.push(("publish", ms(tick_ns)));
            Ok(())
        }

        fn start(&mut self, tick_ns: u64) -> Result<(), String> {
            self.calls.push(("start", ms(tick_ns)));
            self.started_ms = ms(tick_ns);
            Ok(())
        }

        fn tick(&mut self, tick_ns: u64) -> Result<(), String> {
            self.calls.push(("tick", ms(tick_ns)));
            self.started_ms = ms(tick_ns);
            if self.fail_at_tick == Some(ms(tick_ns)) { Err(format!("failed at {}", ms(tick_ns))) } else { Ok(()) }
        }

        fn wait(&mut self) -> Result<(), String> {
            self.calls.push(("wait", 0));
            Ok(())
        }

        fn collect(&mut self, tick_ns: u64, sim: &mut Sim) -> Result<ControlFlow<&'static str>, String> {
            // Where the simulation stands when the tick's output arrives tells the pipelining.
            self.calls.push(("collect", ms(sim.now_ns())));
            assert_eq!(ms(tick_ns), self.started_ms);
            if self.calls.iter().filter(|c| c.0 == "collect").count() as u64 > self.ticks {
                return Ok(ControlFlow::Break("done"));
            }
            let cmd = VelocityCommand { stamp_ns: tick_ns, seq: self.ticks, v_x: 0.1, v_y: 0.0, omega: 0.0 };
            sim.push_velocity_command(&cmd).map_err(|e| format!("{e:?}"))?;
            Ok(ControlFlow::Continue(()))
        }
    }

    fn sim() -> Sim {
        let world = World::from_map(OccupancyMap::new(100, 100, 0.05, -2.5, -2.5, FREE));
        let mut c = SimConfig::default();
        c.base.model = RobotModel::Unicycle;
        c.lidar.beams = Some(36);
        // Odometry at every 10 ms step.
        c.odometry.rate_hz = 100.0;
        Sim::new(world, &c, Pose2D::default(), 0, SIM_START_NS).unwrap()
    }

    #[test]
    fn without_pipelining_the_step_follows_the_ticks_commands() {
        let mut fake = Fake { ticks: 2, ..Fake::default() };
        let mut driver = LockstepDriver::new(Pipeline::Off);
        let mut s = sim();
        assert_eq!(driver.run(&mut s, &mut fake), Ok("done"));
        #[rustfmt::skip]
        let want = [
            ("publish", 0), ("start", 0), ("collect", 0),
            ("publish", 10), ("tick", 10), ("wait", 0), ("collect", 10),
            ("publish", 20), ("tick", 20), ("wait", 0), ("collect", 20),
        ];
        assert_eq!(fake.calls, want);
        assert_eq!(driver.steps(), 2);
    }

    #[test]
    fn pipelined_the_step_after_a_tick_is_computed_before_its_commands_arrive() {
        let mut fake = Fake { ticks: 2, ..Fake::default() };
        let mut driver = LockstepDriver::new(Pipeline::Ahead);
        let mut s = sim();
        assert_eq!(driver.run(&mut s, &mut fake), Ok("done"));
        #[rustfmt::skip]
        let want = [
            ("publish", 0), ("start", 0), ("collect", 10),
            ("publish", 10), ("tick", 10), ("wait", 0), ("collect", 20),
            ("publish", 20), ("tick", 20), ("wait", 0), ("collect", 30),
        ];
        assert_eq!(fake.calls, want);
        assert_eq!(driver.steps(), 3);
    }

    #[test]
    fn a_participants_failure_ends_the_run_with_its_error_and_the_steps_so_far() {
        let mut fake = Fake { ticks: 10, fail_at_tick: Some(20), ..Fake::default() };
        let mut driver = LockstepDriver::new(Pipeline::Off);
        assert_eq!(driver.run(&mut sim(), &mut fake), Err("failed at 20".to_owned()));
        assert_eq!(driver.steps(), 2);
        assert_eq!(fake.calls.last(), Some(&("tick", 20)));
    }
}
