//! The simulator's topics, shared by `serve` and `run`: sensor publishers and the command input
//! of the simulated base, all through `interfaces::ipc`.

use anyhow::Result;
use interfaces::msg::{LaserScan, Odometry, VelocityCommand, WheelCommand, WheelState};
use interfaces::{Ipc, Publisher, Subscriber, topics};
use sim_feeder::Sim;
use sim_feeder::SimConfig;
use sim_feeder::config::RobotModel;
use sim_feeder::lockstep::SensorFrame;

/// The simulated robot's side of the IPC.
pub struct RobotPorts {
    scan: Publisher<LaserScan>,
    /// `None` when another process publishes the odometry (`odometry.source`).
    odom: Option<Publisher<Odometry>>,
    /// The wheel encoders (differential drive).
    wheels: Option<Publisher<WheelState>>,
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
    /// the differential drive, `pgap/cmd_vel` otherwise). `pgap/odom` only when the simulator
    /// publishes the odometry ([`SimConfig::sim_publishes_odometry`]), `pgap/wheel_state` for
    /// the differential drive.
    pub fn open(ipc: &Ipc, cfg: &SimConfig) -> Result<Self> {
        let model = cfg.base.model;
        let input = match model {
            RobotModel::DiffDrive => Input::Wheels(ipc.subscriber(&topics::WHEEL_CMD)?),
            RobotModel::Unicycle | RobotModel::Holonomic => Input::Velocity(ipc.subscriber(&topics::CMD_VEL)?),
        };
        Ok(Self {
            scan: ipc.publisher(&topics::SCAN)?,
            odom: if cfg.sim_publishes_odometry() { Some(ipc.publisher(&topics::ODOM)?) } else { None },
            wheels: if model == RobotModel::DiffDrive { Some(ipc.publisher(&topics::WHEEL_STATE)?) } else { None },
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

    /// Hands the last sensor samples to subscribers that appeared since they were published
    /// (the sensor topics keep one), without publishing anew.
    pub fn deliver_history(&self) -> Result<()> {
        self.scan.deliver_history()?;
        if let Some(p) = &self.odom {
            p.deliver_history()?;
        }
        if let Some(p) = &self.wheels {
            p.deliver_history()?;
        }
        Ok(())
    }

    /// Publishes the sensor data of `sensors` that is due.
    pub fn publish(&mut self, sensors: &SensorFrame) {
        if let Some(scan) = sensors.scan()
            && self.scan.publish_with(|s| *s = *scan).is_err()
        {
            self.publish_failures += 1;
        }
        // The wheels first: in lockstep the shim integrates them into the odometry of this tick.
        if let (Some(w), Some(p)) = (&sensors.wheels, &self.wheels)
            && p.publish(w).is_err()
        {
            self.publish_failures += 1;
        }
        if let (Some(o), Some(p)) = (&sensors.odom, &self.odom)
            && p.publish(o).is_err()
        {
            self.publish_failures += 1;
        }
    }
}
