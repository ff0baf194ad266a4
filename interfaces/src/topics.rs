//! Topic names and quality of service, defined once for every process.
//!
//! Every topic is an iceoryx2 publish-subscribe service with safe overflow: a subscriber that
//! falls behind loses the oldest samples, never blocks a publisher. Consumers that need the newest
//! value drain their buffer each cycle; consumers that must see every message (goals, status) get
//! a deeper buffer. A `max_publishers` above one leaves room for a restarted process whose dead
//! predecessor has not been cleaned up yet, and for diagnostic tools.

use core::marker::PhantomData;

use crate::msg::{
    DriveState, EmergencyStop, LaserScan, Message, NavGoal, Odometry, PlannerStatus, SimClock, Trajectory,
    VelocityCommand, WheelCommand,
};

/// Quality of service of a publish-subscribe topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers the topic admits at once.
    pub max_publishers: usize,
    /// Subscribers the topic admits at once.
    pub max_subscribers: usize,
    /// Nodes (processes) that may open the topic at once.
    pub max_nodes: usize,
    /// Samples a new subscriber receives from before it connected (0: none).
    pub history_size: usize,
    /// Samples a subscriber buffers between two reads.
    pub subscriber_buffer: usize,
    /// When a subscriber's buffer is full the oldest sample is replaced (never blocks).
    pub safe_overflow: bool,
}

/// Latest-value sensor streams: a late subscriber gets the newest sample at once.
pub const SENSOR_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 1,
    subscriber_buffer: 4,
    safe_overflow: true,
};

/// Commands: never replayed to a late subscriber (an old command must not move the robot).
pub const COMMAND_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 0,
    subscriber_buffer: 4,
    safe_overflow: true,
};

/// Events that must all be seen (goals, status transitions): deeper buffers.
pub const EVENT_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 0,
    subscriber_buffer: 16,
    safe_overflow: true,
};

/// Latched state: a late subscriber gets the last value (e-stop, status, drive state).
pub const LATCHED_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 1,
    subscriber_buffer: 16,
    safe_overflow: true,
};

/// A typed topic: its service name and QoS.
#[derive(Debug)]
pub struct Topic<T: Message> {
    /// iceoryx2 service name.
    pub name: &'static str,
    /// Quality of service.
    pub qos: Qos,
    _message: PhantomData<fn() -> T>,
}

impl<T: Message> Topic<T> {
    /// A topic named `name` with `qos` (the project's topics are the constants below).
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Self { name, qos, _message: PhantomData }
    }

    /// The topic's versioned message type name.
    pub const fn type_name(&self) -> &'static str {
        T::TYPE_NAME
    }
}

/// Lidar scans (driver or simulator → planner).
pub const SCAN: Topic<LaserScan> = Topic::new("pgap/scan", SENSOR_QOS);
/// Odometry (base or simulator → planner).
pub const ODOM: Topic<Odometry> = Topic::new("pgap/odom", SENSOR_QOS);
/// Velocity commands (planner → driver shim).
pub const CMD_VEL: Topic<VelocityCommand> = Topic::new("pgap/cmd_vel", COMMAND_QOS);
/// Wheel commands (driver shim → simulated base).
pub const WHEEL_CMD: Topic<WheelCommand> = Topic::new("pgap/wheel_cmd", COMMAND_QOS);
/// Navigation goals and cancellations (operator → planner).
pub const GOAL: Topic<NavGoal> = Topic::new("pgap/goal", EVENT_QOS);
/// Planner state and per-cycle figures (planner → anyone).
pub const PLANNER_STATUS: Topic<PlannerStatus> = Topic::new("pgap/planner_status", LATCHED_QOS);
/// Trajectory being executed (planner → anyone).
pub const TRAJECTORY: Topic<Trajectory> = Topic::new("pgap/trajectory", SENSOR_QOS);
/// Driver shim state (shim → anyone).
pub const DRIVE_STATE: Topic<DriveState> = Topic::new("pgap/drive_state", LATCHED_QOS);
/// Emergency stop requests (anyone → shim).
pub const ESTOP: Topic<EmergencyStop> = Topic::new("pgap/estop", LATCHED_QOS);
/// Simulated time (simulator → lockstep participants).
pub const SIM_CLOCK: Topic<SimClock> = Topic::new("pgap/sim/clock", SENSOR_QOS);

/// Event service the simulator notifies after publishing each [`SIM_CLOCK`] tick.
pub const SIM_CLOCK_EVENT: &str = "pgap/sim/clock";
/// Event service lockstep participants notify (event id = participant code) when a tick is done.
pub const SIM_ACK_EVENT: &str = "pgap/sim/ack";

/// Identifies a topic at run time (recorder frames, diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TopicId {
    /// [`SCAN`]
    Scan,
    /// [`ODOM`]
    Odom,
    /// [`CMD_VEL`]
    CmdVel,
    /// [`WHEEL_CMD`]
    WheelCmd,
    /// [`GOAL`]
    Goal,
    /// [`PLANNER_STATUS`]
    PlannerStatus,
    /// [`TRAJECTORY`]
    Trajectory,
    /// [`DRIVE_STATE`]
    DriveState,
    /// [`ESTOP`]
    Estop,
    /// [`SIM_CLOCK`]
    SimClock,
}

impl TopicId {
    /// Every topic, in code order.
    pub const ALL: [TopicId; 10] = [
        TopicId::Scan,
        TopicId::Odom,
        TopicId::CmdVel,
        TopicId::WheelCmd,
        TopicId::Goal,
        TopicId::PlannerStatus,
        TopicId::Trajectory,
        TopicId::DriveState,
        TopicId::Estop,
        TopicId::SimClock,
    ];

    /// Stable one-byte code (recorded logs).
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Checked conversion from the code.
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    /// The iceoryx2 service name.
    pub const fn name(self) -> &'static str {
        match self {
            TopicId::Scan => SCAN.name,
            TopicId::Odom => ODOM.name,
            TopicId::CmdVel => CMD_VEL.name,
            TopicId::WheelCmd => WHEEL_CMD.name,
            TopicId::Goal => GOAL.name,
            TopicId::PlannerStatus => PLANNER_STATUS.name,
            TopicId::Trajectory => TRAJECTORY.name,
            TopicId::DriveState => DRIVE_STATE.name,
            TopicId::Estop => ESTOP.name,
            TopicId::SimClock => SIM_CLOCK.name,
        }
    }

    /// The versioned message type name.
    pub const fn type_name(self) -> &'static str {
        match self {
            TopicId::Scan => SCAN.type_name(),
            TopicId::Odom => ODOM.type_name(),
            TopicId::CmdVel => CMD_VEL.type_name(),
            TopicId::WheelCmd => WHEEL_CMD.type_name(),
            TopicId::Goal => GOAL.type_name(),
            TopicId::PlannerStatus => PLANNER_STATUS.type_name(),
            TopicId::Trajectory => TRAJECTORY.type_name(),
            TopicId::DriveState => DRIVE_STATE.type_name(),
            TopicId::Estop => ESTOP.type_name(),
            TopicId::SimClock => SIM_CLOCK.type_name(),
        }
    }

    /// Looks a topic up by its service name or its short name (`scan`, `cmd_vel`, ...).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| {
            let full = t.name();
            full == name || full.rsplit('/').next() == Some(name)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_codes_and_names_are_unique_and_round_trip() {
        for (i, t) in TopicId::ALL.into_iter().enumerate() {
            assert_eq!(t.code() as usize, i);
            assert_eq!(TopicId::from_code(t.code()), Some(t));
            assert_eq!(TopicId::parse(t.name()), Some(t));
            for u in TopicId::ALL.into_iter().skip(i + 1) {
                assert_ne!(t.name(), u.name());
            }
        }
        assert_eq!(TopicId::parse("cmd_vel"), Some(TopicId::CmdVel));
        assert_eq!(TopicId::parse("clock"), Some(TopicId::SimClock));
        assert_eq!(TopicId::from_code(200), None);
    }

    #[test]
    fn commands_are_never_replayed_to_late_subscribers() {
        assert_eq!(CMD_VEL.qos.history_size, 0);
        assert_eq!(WHEEL_CMD.qos.history_size, 0);
        assert_eq!(GOAL.qos.history_size, 0);
        assert!(ESTOP.qos.history_size >= 1, "a restarted shim must see a latched e-stop");
    }
}
