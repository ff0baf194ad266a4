//! Topic names and quality of service, defined once for every process.
//!
//! Every topic is an iceoryx2 publish-subscribe service with safe overflow: a subscriber that
//! falls behind loses the oldest samples, never blocks a publisher. Consumers that need the newest
//! value drain their buffer each cycle; consumers that must see every message (goals, status) get
//! a deeper buffer. A `max_publishers` above one leaves room for a restarted process whose dead
//! predecessor has not been cleaned up yet, and for diagnostic tools.

use core::marker::PhantomData;

use crate::msg::Message;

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
    /// Every publish also notifies the event service of the topic's name (event id 0), so that a
    /// reader can block until a message arrives ([`crate::Ipc::arrival_listener`]) instead of
    /// polling: the scan that starts a scan-triggered planning cycle.
    pub notify_arrival: bool,
}

/// Latest-value sensor streams: a late subscriber gets the newest sample at once.
pub const SENSOR_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 1,
    subscriber_buffer: 4,
    safe_overflow: true,
    notify_arrival: false,
};

/// Scans: a sensor stream whose arrival is notified, so that the planner can start its cycle on
/// it (`[clock] trigger = "scan"`).
pub const SCAN_QOS: Qos = Qos { notify_arrival: true, ..SENSOR_QOS };

/// Commands: never replayed to a late subscriber (an old command must not move the robot).
pub const COMMAND_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 0,
    subscriber_buffer: 4,
    safe_overflow: true,
    notify_arrival: false,
};

/// Events that must all be seen (goals, status transitions): deeper buffers.
pub const EVENT_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 0,
    subscriber_buffer: 16,
    safe_overflow: true,
    notify_arrival: false,
};

/// Latched state: a late subscriber gets the last value (e-stop, status, drive state).
pub const LATCHED_QOS: Qos = Qos {
    max_publishers: 4,
    max_subscribers: 8,
    max_nodes: 16,
    history_size: 1,
    subscriber_buffer: 16,
    safe_overflow: true,
    notify_arrival: false,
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

/// The topic table, written once: every other list of topics (the constants below, [`TopicId`]
/// and its tables, the log format's per-topic code in `log.rs`, `pgap-topic`) is generated from
/// it. Adding a topic is one row here plus its message type in `msg.rs`.
///
/// A row is `Variant = code, CONSTANT, "service/name", MessageType, QOS, Holder;`:
/// - `code` is the topic's byte in recorded logs: stable, never reused;
/// - `Holder` is how a decoded log message holds the type (`Box` for the large ones, so that
///   [`crate::log::LogMessage`] stays small; `Inline` otherwise).
///
/// The macro hands the table to `$then!`, which generates what it needs from the rows.
macro_rules! topic_table {
    ($then:ident) => {
        $then! {
            /// Lidar scans (driver or simulator → planner).
            Scan = 0, SCAN, "pgap/scan", $crate::msg::LaserScan, SCAN_QOS, Box;
            /// Odometry (base or simulator → planner).
            Odom = 1, ODOM, "pgap/odom", $crate::msg::Odometry, SENSOR_QOS, Inline;
            /// Velocity commands (planner → driver shim).
            CmdVel = 2, CMD_VEL, "pgap/cmd_vel", $crate::msg::VelocityCommand, COMMAND_QOS, Inline;
            /// Wheel commands (driver shim → simulated base).
            WheelCmd = 3, WHEEL_CMD, "pgap/wheel_cmd", $crate::msg::WheelCommand, COMMAND_QOS, Inline;
            /// Navigation goals and cancellations (operator → planner).
            Goal = 4, GOAL, "pgap/goal", $crate::msg::NavGoal, EVENT_QOS, Inline;
            /// Planner state and per-cycle figures (planner → anyone).
            PlannerStatus = 5, PLANNER_STATUS, "pgap/planner_status", $crate::msg::PlannerStatus, LATCHED_QOS, Inline;
            /// Trajectory being executed (planner → anyone).
            Trajectory = 6, TRAJECTORY, "pgap/trajectory", $crate::msg::Trajectory, SENSOR_QOS, Box;
            /// Driver shim state (shim → anyone).
            DriveState = 7, DRIVE_STATE, "pgap/drive_state", $crate::msg::DriveState, LATCHED_QOS, Inline;
            /// Emergency stop requests (anyone → shim).
            Estop = 8, ESTOP, "pgap/estop", $crate::msg::EmergencyStop, LATCHED_QOS, Inline;
            /// Simulated time (simulator → lockstep participants).
            SimClock = 9, SIM_CLOCK, "pgap/sim/clock", $crate::msg::SimClock, SENSOR_QOS, Inline;
            /// The planner's gaps, local goals and scores per cycle (planner → anyone).
            Gaps = 10, GAPS, "pgap/gaps", $crate::msg::Gaps, SENSOR_QOS, Box;
            /// The global path in use, when it changes (planner → viewers).
            GlobalPath = 11, GLOBAL_PATH, "pgap/global_path", $crate::msg::GlobalPath, LATCHED_QOS, Box;
            /// Measured wheel positions and velocities (simulated base → driver shim).
            WheelState = 12, WHEEL_STATE, "pgap/wheel_state", $crate::msg::WheelState, SENSOR_QOS, Inline;
            /// Simulated time for the late lockstep participants (the planner), published once
            /// every other participant finished the tick (simulator → planner).
            SimClockLate = 13, SIM_CLOCK_LATE, "pgap/sim/clock_late", $crate::msg::SimClock, SENSOR_QOS, Inline;
            /// Lockstep acknowledgements with each participant's next due time (participants →
            /// simulator); every one must be seen.
            SimAck = 14, SIM_ACK, "pgap/sim/ack", $crate::msg::SimAck, EVENT_QOS, Inline;
            /// The map -> odom transform (external localiser or simulator → planner).
            Localization = 15, LOCALIZATION, "pgap/localization", $crate::msg::Localization, SENSOR_QOS, Inline;
        }
    };
}
pub(crate) use topic_table;

/// Code run for one topic with its message type known: [`TopicId::visit`] calls [`visit`]
/// with the typed topic of an id, so code that handles every topic (echo, record, publish) is
/// written once, generically, and never lists the topics.
///
/// [`visit`]: TopicVisitor::visit
pub trait TopicVisitor {
    /// What a visit returns.
    type Output;
    /// Called with the topic `id` and its typed constant.
    fn visit<T: Message>(&mut self, id: TopicId, topic: &'static Topic<T>) -> Self::Output;
}

macro_rules! define_topics {
    ($( $(#[$doc:meta])* $variant:ident = $code:literal, $konst:ident, $name:literal, $msg:ty, $qos:ident, $holder:ident; )*) => {
        $(
            $(#[$doc])*
            pub const $konst: Topic<$msg> = Topic::new($name, $qos);
        )*

        /// Identifies a topic at run time (recorder frames, diagnostics); the discriminant is
        /// the topic's code in recorded logs.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum TopicId {
            $(
                #[doc = concat!("`", $name, "`")]
                $variant = $code,
            )*
        }

        impl TopicId {
            /// Number of topics.
            pub const COUNT: usize = [$(TopicId::$variant),*].len();

            /// Every topic, in code order.
            pub const ALL: [TopicId; Self::COUNT] = [$(TopicId::$variant),*];

            /// Stable one-byte code (recorded logs).
            pub const fn code(self) -> u8 {
                self as u8
            }

            /// Checked conversion from the code.
            pub const fn from_code(code: u8) -> Option<Self> {
                match code {
                    $($code => Some(TopicId::$variant),)*
                    _ => None,
                }
            }

            /// The iceoryx2 service name.
            pub const fn name(self) -> &'static str {
                match self {
                    $(TopicId::$variant => $konst.name,)*
                }
            }

            /// The versioned message type name.
            pub const fn type_name(self) -> &'static str {
                match self {
                    $(TopicId::$variant => $konst.type_name(),)*
                }
            }

            /// The topic's quality of service.
            pub const fn qos(self) -> Qos {
                match self {
                    $(TopicId::$variant => $konst.qos,)*
                }
            }

            /// Size of the message in shared memory \[bytes\].
            pub const fn message_size(self) -> usize {
                match self {
                    $(TopicId::$variant => core::mem::size_of::<$msg>(),)*
                }
            }

            /// Runs `visitor` with the typed topic of this id.
            pub fn visit<V: TopicVisitor>(self, visitor: &mut V) -> V::Output {
                match self {
                    $(TopicId::$variant => visitor.visit(self, &$konst),)*
                }
            }
        }
    };
}

topic_table!(define_topics);

/// Event service the simulator notifies after publishing each [`SIM_CLOCK`] tick.
pub const SIM_CLOCK_EVENT: &str = "pgap/sim/clock";
/// Event service the simulator notifies after publishing each [`SIM_CLOCK_LATE`] tick.
pub const SIM_CLOCK_LATE_EVENT: &str = "pgap/sim/clock_late";
/// Event service lockstep participants notify (event id = participant code) when a tick is done.
pub const SIM_ACK_EVENT: &str = "pgap/sim/ack";

impl TopicId {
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

    /// Checks one topic's message type through the visitor.
    struct TypeNames;

    impl TopicVisitor for TypeNames {
        type Output = ();
        fn visit<T: Message>(&mut self, id: TopicId, topic: &'static Topic<T>) {
            // SAFETY: `type_name` only returns the static name given to the derive.
            let iceoryx2_name = unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() };
            assert_eq!(iceoryx2_name, T::TYPE_NAME, "{}", id.name());
            assert_eq!(id.type_name(), T::TYPE_NAME);
            assert_eq!((id.name(), id.qos()), (topic.name, topic.qos));
            assert_eq!(id.message_size(), core::mem::size_of::<T>());
        }
    }

    #[test]
    fn every_topic_visits_its_own_typed_constant_and_type_name() {
        for t in TopicId::ALL {
            t.visit(&mut TypeNames);
        }
        assert_eq!(TopicId::PlannerStatus.type_name(), "pgap::PlannerStatus.v4");
        assert_eq!(TopicId::Trajectory.message_size(), 1_560);
    }

    #[test]
    fn commands_are_never_replayed_to_late_subscribers() {
        assert_eq!(CMD_VEL.qos.history_size, 0);
        assert_eq!(WHEEL_CMD.qos.history_size, 0);
        assert_eq!(GOAL.qos.history_size, 0);
        const { assert!(ESTOP.qos.history_size >= 1, "a restarted shim must see a latched e-stop") };
    }
}
