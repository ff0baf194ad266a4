//! The simulator's topics, shared by `serve` and `run`: sensor publishers and the command input
//! of the simulated base, all through `interfaces::ipc`.

use anyhow::Result;
use interfaces::msg::{LaserScan, Odometry, VelocityCommand, WheelCommand};
use interfaces::{Ipc, Publisher, Subscriber, topics};
use sim_feeder::Sim;
use sim_feeder::config::RobotModel;

/// The simulated robot's side of the IPC.
pub struct RobotPorts {
    scan: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    input: Input,
    /// Publishing failures (reported at the end, never logged per tick).
    pub publish_failures: u64,
    /// Receive failures.
    pub receive_failures: u64,
}

/// A command the base received.
#[derive(Debug, Clone, Copy)]
pub enum Received<'a> {
    /// From `pgap/wheel_cmd`.
    Wheels(&'a WheelCommand),
    /// From `pgap/cmd_vel`.
    Velocity(&'a VelocityCommand),
}

enum Input {
    Wheels(Subscriber<WheelCommand>),
    Velocity(Subscriber<VelocityCommand>),
}

impl RobotPorts {
    /// Opens the sensor topics and the command topic the base model takes (`pgap/wheel_cmd` for
    /// the differential drive, `pgap/cmd_vel` otherwise).
    pub fn open(ipc: &Ipc, model: RobotModel) -> Result<Self> {
        let input = match model {
            RobotModel::DiffDrive => Input::Wheels(ipc.subscriber(&topics::WHEEL_CMD)?),
            RobotModel::Unicycle | RobotModel::Holonomic => Input::Velocity(ipc.subscriber(&topics::CMD_VEL)?),
        };
        Ok(Self {
            scan: ipc.publisher(&topics::SCAN)?,
            odom: ipc.publisher(&topics::ODOM)?,
            input,
            publish_failures: 0,
            receive_failures: 0,
        })
    }

    /// Hands every received command to the simulation (which validates and counts them).
    pub fn receive_commands(&mut self, sim: &mut Sim) {
        self.receive_commands_with(sim, |_| {});
    }

    /// [`RobotPorts::receive_commands`], showing each command to `seen` first (the recorder).
    pub fn receive_commands_with(&mut self, sim: &mut Sim, mut seen: impl FnMut(Received<'_>)) {
        let r = match &self.input {
            Input::Wheels(s) => s.drain(|c| {
                seen(Received::Wheels(c));
                let _ = sim.push_wheel_command(c);
            }),
            Input::Velocity(s) => s.drain(|c| {
                seen(Received::Velocity(c));
                let _ = sim.push_velocity_command(c);
            }),
        };
        if r.is_err() {
            self.receive_failures += 1;
        }
    }

    /// Publishes the sensor data due at the simulation's current time.
    pub fn publish_due(&mut self, sim: &mut Sim) {
        let due = sim.take_due();
        if due.scan && self.scan.publish_with(|s| sim.fill_scan(s)).is_err() {
            self.publish_failures += 1;
        }
        if due.odom && self.odom.publish(&sim.odometry()).is_err() {
            self.publish_failures += 1;
        }
    }

    /// Computes the sensor data due at the simulation's current time (ray casting included)
    /// into `next`, to be published later by [`RobotPorts::publish_prepared`].
    pub fn prepare_due(sim: &mut Sim, next: &mut Prepared) {
        let due = sim.take_due();
        next.scan = due.scan;
        if due.scan {
            sim.fill_scan(&mut next.scan_msg);
        }
        next.odom = due.odom.then(|| sim.odometry());
    }

    /// Publishes what [`RobotPorts::prepare_due`] computed.
    pub fn publish_prepared(&mut self, next: &Prepared) {
        if next.scan && self.scan.publish_with(|s| *s = *next.scan_msg).is_err() {
            self.publish_failures += 1;
        }
        if let Some(o) = &next.odom
            && self.odom.publish(o).is_err()
        {
            self.publish_failures += 1;
        }
    }
}

/// Sensor data of the next step, computed ahead while the participants run the current one.
#[derive(Debug)]
pub struct Prepared {
    /// A scan is due.
    pub scan: bool,
    /// The scan.
    pub scan_msg: Box<interfaces::msg::LaserScan>,
    /// Odometry, if due.
    pub odom: Option<interfaces::msg::Odometry>,
}

impl Default for Prepared {
    fn default() -> Self {
        Self { scan: false, scan_msg: Box::new(interfaces::msg::LaserScan::EMPTY), odom: None }
    }
}
