//! The message types exchanged over shared memory: the stable contract between processes.
//!
//! Rules every type here follows, because a vendor's driver written in C or C++ writes them too:
//! - `#[repr(C)]`, only fixed-size numeric fields and arrays, explicit `_reserved` padding so that
//!   no byte of the layout is implicit; sizes and offsets are asserted in `tests/layout.rs` and in
//!   the C header `include/pgap_messages.h`.
//! - No Rust `enum` or `bool` fields: shared memory may hold any bit pattern, so enumerations are
//!   `u32` codes with a checked conversion (`PlannerState::from_code`).
//! - SI units (metres, radians, seconds as nanoseconds), REP-103 frames: x forward, y left, z up,
//!   angles counter-clockwise. Timestamps are nanoseconds on the sender's clock: `CLOCK_REALTIME`
//!   in deployment, simulated time in lockstep runs (see [`SimClock`]).
//! - An explicit, versioned iceoryx2 type name (`pgap::LaserScan.v1`). A layout change is a new
//!   name (`.v2`), never a silent edit: iceoryx2 only compares name, size and alignment.

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Declares a message type: the struct as written, with its versioned iceoryx2 type name given
/// once (the `ZeroCopySend` derive's `#[type_name]` and [`Message::TYPE_NAME`] both come from
/// it), and its [`Message`] implementation.
macro_rules! message {
    ($type_name:tt => $(#[$meta:meta])* pub struct $name:ident $body:tt) => {
        $(#[$meta])*
        #[type_name($type_name)]
        pub struct $name $body

        impl Message for $name {
            const TYPE_NAME: &'static str = $type_name;
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
        }
    };
}

/// [`message!`] for a message that ends in a fixed-capacity array with a count field
/// (`counted_by COUNT:` before the array). Its serde form, generated here from the same field
/// list, is the plain fields as they are and then the array's valid prefix (a length and the
/// elements), so recorded logs stay compact; the count itself is kept as it was, so a malformed
/// message (a count beyond the capacity) replays faithfully.
macro_rules! counted_message {
    (
        $type_name:tt =>
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $fty:ty, )*
            counted_by $count:ident:
            $(#[$ameta:meta])* pub $array:ident : [$elem:ty; $cap:expr],
        }
    ) => {
        message! {
            $type_name =>
            $(#[$meta])*
            pub struct $name {
                $( $(#[$fmeta])* pub $field: $fty, )*
                $(#[$ameta])* pub $array: [$elem; $cap],
            }
        }

        const _: () = {
            #[derive(Serialize)]
            struct Ref<'a> {
                $( $field: &'a $fty, )*
                $array: &'a [$elem],
            }

            #[derive(Deserialize)]
            struct Owned {
                $( $field: $fty, )*
                $array: heapless::Vec<$elem, { $cap }>,
            }

            impl Serialize for $name {
                fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
                    let valid = (self.$count as usize).min($cap);
                    Ref { $( $field: &self.$field, )* $array: &self.$array[..valid] }.serialize(serializer)
                }
            }

            impl<'de> Deserialize<'de> for $name {
                fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
                    let w = Owned::deserialize(deserializer)?;
                    let mut m = Self { $( $field: w.$field, )* $array: [<$elem>::default(); $cap] };
                    m.$array[..w.$array.len()].copy_from_slice(&w.$array);
                    Ok(m)
                }
            }
        };
    };
}

/// Largest number of beams a [`LaserScan`] carries: the 3840-beam lidar of the paper's benchmark.
pub const MAX_BEAMS: usize = 3840;

/// Largest number of poses a [`Trajectory`] carries.
pub const MAX_TRAJECTORY_POSES: usize = 128;

/// Planar pose in metres and radians (yaw counter-clockwise from +x).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct Pose2D {
    /// \[m\]
    pub x: f64,
    /// \[m\]
    pub y: f64,
    /// \[rad\], counter-clockwise from the frame's x axis.
    pub yaw: f64,
}

/// Body-frame planar velocity.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct Twist2D {
    /// Forward velocity [m/s].
    pub v_x: f64,
    /// Leftward velocity [m/s] (zero for a differential-drive base).
    pub v_y: f64,
    /// Yaw rate [rad/s], counter-clockwise positive.
    pub omega: f64,
}

counted_message! { "pgap::LaserScan.v1" =>
    /// One planar laser scan, published by the lidar driver (or the simulator) on `pgap/scan`.
    ///
    /// Beam `i` (for `i < beam_count`) points at `angle_min + i * angle_increment` radians in the
    /// sensor frame, whose pose on the robot base is `mount_*`. A range is valid when it is finite and
    /// within `[range_min, range_max]`; anything else (NaN, +inf, negative, out of limits) means
    /// "no return" and is counted by the consumer, never trusted.
    #[derive(Clone, Copy, PartialEq, ZeroCopySend)]
    #[repr(C)]
    pub struct LaserScan {
        /// Acquisition time of the scan \[ns\].
        pub stamp_ns: u64,
        /// Sequence number, incremented by one per scan by the publisher.
        pub seq: u64,
        /// Sensor position on the base, x \[m\].
        pub mount_x: f32,
        /// Sensor position on the base, y \[m\].
        pub mount_y: f32,
        /// Sensor heading on the base \[rad\].
        pub mount_yaw: f32,
        /// Angle of beam 0 in the sensor frame \[rad\].
        pub angle_min: f32,
        /// Angle between consecutive beams \[rad\], > 0 (beams are counter-clockwise).
        pub angle_increment: f32,
        /// Smallest valid range \[m\].
        pub range_min: f32,
        /// Largest valid range \[m\].
        pub range_max: f32,
        /// Number of valid entries at the start of `ranges` (1..=MAX_BEAMS).
        pub beam_count: u32,
        counted_by beam_count:
        /// Ranges \[m\]; entries at and beyond `beam_count` are ignored.
        pub ranges: [f32; MAX_BEAMS],
    }
}

impl LaserScan {
    /// An empty scan (zero beams); fill it in place before publishing.
    pub const EMPTY: Self = Self {
        stamp_ns: 0,
        seq: 0,
        mount_x: 0.0,
        mount_y: 0.0,
        mount_yaw: 0.0,
        angle_min: 0.0,
        angle_increment: 0.0,
        range_min: 0.0,
        range_max: 0.0,
        beam_count: 0,
        ranges: [0.0; MAX_BEAMS],
    };

    /// The valid part of `ranges` (at most [`MAX_BEAMS`] entries even if `beam_count` is larger).
    pub fn valid_ranges(&self) -> &[f32] {
        &self.ranges[..(self.beam_count as usize).min(MAX_BEAMS)]
    }
}

impl Default for LaserScan {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl fmt::Debug for LaserScan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LaserScan")
            .field("stamp_ns", &self.stamp_ns)
            .field("seq", &self.seq)
            .field("angle_min", &self.angle_min)
            .field("angle_increment", &self.angle_increment)
            .field("range_min", &self.range_min)
            .field("range_max", &self.range_max)
            .field("beam_count", &self.beam_count)
            .finish_non_exhaustive()
    }
}

message! { "pgap::Odometry.v1" =>
    /// Odometry of the base in the `odom` frame, published on `pgap/odom`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct Odometry {
        /// Time of the estimate \[ns\].
        pub stamp_ns: u64,
        /// Sequence number.
        pub seq: u64,
        /// Pose of the base in the odom frame.
        pub pose: Pose2D,
        /// Velocity of the base in its own frame.
        pub twist: Twist2D,
    }
}

message! { "pgap::VelocityCommand.v1" =>
    /// Velocity command for the base in its own frame, published by the planner on `pgap/cmd_vel`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct VelocityCommand {
        /// Time the command was computed \[ns\].
        pub stamp_ns: u64,
        /// Sequence number.
        pub seq: u64,
        /// Forward velocity [m/s].
        pub v_x: f64,
        /// Leftward velocity [m/s]; a differential-drive base ignores it.
        pub v_y: f64,
        /// Yaw rate [rad/s].
        pub omega: f64,
    }
}

message! { "pgap::WheelCommand.v1" =>
    /// Wheel angular velocities for a differential-drive base, published by the driver shim on
    /// `pgap/wheel_cmd` (consumed by the simulator's base model).
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct WheelCommand {
        /// Time the command was computed \[ns\].
        pub stamp_ns: u64,
        /// Sequence number.
        pub seq: u64,
        /// Left wheel angular velocity [rad/s], positive drives the robot forward.
        pub left_rad_s: f64,
        /// Right wheel angular velocity [rad/s], positive drives the robot forward.
        pub right_rad_s: f64,
    }
}

message! { "pgap::WheelState.v1" =>
    /// Measured wheel positions and velocities of a differential-drive base, published on
    /// `pgap/wheel_state` by the simulator's base model (the encoders of the simulated wheels)
    /// and read by the driver shim's `sim` back end as its wheel feedback.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct WheelState {
        /// Time of the measurement \[ns\].
        pub stamp_ns: u64,
        /// Sequence number, +1 per message.
        pub seq: u64,
        /// Left wheel angle since start \[rad\], positive when driving forward (not wrapped).
        pub left_position_rad: f64,
        /// Left wheel angular velocity [rad/s], positive drives the robot forward.
        pub left_velocity_rad_s: f64,
        /// Right wheel angle since start \[rad\], positive when driving forward (not wrapped).
        pub right_position_rad: f64,
        /// Right wheel angular velocity [rad/s], positive drives the robot forward.
        pub right_velocity_rad_s: f64,
        /// Error code of the motor controller (0: none; the simulator reports 0 unless a test
        /// injects a fault).
        pub error: u32,
        /// Always zero.
        pub _reserved: u32,
    }
}

/// What a [`NavGoal`] message asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoalCommand {
    /// Navigate to the pose in the message.
    Navigate,
    /// Cancel the goal with `goal_id` (or any goal when `goal_id` is 0) and stop.
    Cancel,
}

impl GoalCommand {
    /// Wire code of the command.
    pub const fn code(self) -> u32 {
        match self {
            GoalCommand::Navigate => 0,
            GoalCommand::Cancel => 1,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(GoalCommand::Navigate),
            1 => Some(GoalCommand::Cancel),
            _ => None,
        }
    }
}

message! { "pgap::NavGoal.v1" =>
    /// Navigation goal (or cancellation), published by an operator, a mission layer or the scenario
    /// runner on `pgap/goal`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct NavGoal {
        /// Time the goal was issued \[ns\].
        pub stamp_ns: u64,
        /// Caller-chosen identifier (non-zero), echoed in [`PlannerStatus::goal_id`].
        pub goal_id: u64,
        /// Goal position in the frame `frame` names, x \[m\].
        pub x: f64,
        /// Goal position in the frame `frame` names, y \[m\].
        pub y: f64,
        /// Goal heading \[rad\]; the Potential Gap planner ignores it (position goals).
        pub yaw: f64,
        /// Distance \[m\] within which the goal counts as reached; 0 means the planner's default.
        pub tolerance: f64,
        /// [`GoalCommand`] code: 0 navigate, 1 cancel.
        pub command: u32,
        /// [`GoalFrame`] code of `x`, `y`, `yaw`: 0 odom, 1 map. This was `_reserved` (always
        /// zero) before frames existed, so an older sender's goals are odom-frame goals, as they
        /// always were; the layout and the type name are unchanged.
        #[serde(default, alias = "_reserved")]
        pub frame: u32,
    }
}

/// The frame a [`NavGoal`]'s position is given in (REP-105).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum GoalFrame {
    /// `odom`: the continuous, drifting frame of the odometry.
    Odom,
    /// `map`: the frame of the known map, located by `pgap/localization`.
    Map,
}

impl GoalFrame {
    /// Wire code of the frame.
    pub const fn code(self) -> u32 {
        match self {
            GoalFrame::Odom => 0,
            GoalFrame::Map => 1,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(GoalFrame::Odom),
            1 => Some(GoalFrame::Map),
            _ => None,
        }
    }

    /// Lower-case name used in logs.
    pub const fn name(self) -> &'static str {
        match self {
            GoalFrame::Odom => "odom",
            GoalFrame::Map => "map",
        }
    }
}

/// Bits of [`Localization::flags`].
pub mod localization_flags {
    /// The localiser re-initialised (a relocalisation, a "kidnapped robot" recovery): the
    /// transform may jump. Informational; the planner takes the transform either way.
    pub const REINITIALISED: u32 = 1 << 0;
}

message! { "pgap::Localization.v1" =>
    /// Where the odom frame lies in the map frame (REP-105 `map -> odom`), published on
    /// `pgap/localization` by an external localiser (an AMCL-like process, a fiducial system, or
    /// the simulator's ground truth). The pose of the base in the map frame is
    /// `map_from_odom * pose_odom`; the planner plans globally in the map frame with it.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct Localization {
        /// Time of the estimate \[ns\] (the odometry stamp it was computed for).
        pub stamp_ns: u64,
        /// Sequence number, +1 per message.
        pub seq: u64,
        /// The odom frame's origin and heading in the map frame: x, y \[m\], yaw \[rad\].
        pub map_from_odom: Pose2D,
        /// Confidence of the estimate in 0..=1 (1: certain; informational, not a covariance).
        pub quality: f32,
        /// Bit set of [`localization_flags`].
        pub flags: u32,
    }
}

/// Planner state codes carried in [`PlannerStatus::state`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PlannerState {
    /// No goal; the planner commands zero velocity.
    Idle,
    /// Driving towards the goal.
    Navigating,
    /// Within tolerance of the goal; stopped.
    GoalReached,
    /// No feasible trajectory this cycle; stopped while replanning.
    Blocked,
    /// The goal was given up (see [`PlannerStatus::reason`]).
    Aborted,
    /// Scan or odometry too old; stopped until fresh data returns.
    SensorStale,
    /// A fault stops the robot: internal (configuration, IPC), or the base's motor fault
    /// ([`StatusReason::DriveFault`]); stopped.
    Fault,
}

impl PlannerState {
    /// Every state, in code order.
    pub const ALL: [PlannerState; 7] = [
        PlannerState::Idle,
        PlannerState::Navigating,
        PlannerState::GoalReached,
        PlannerState::Blocked,
        PlannerState::Aborted,
        PlannerState::SensorStale,
        PlannerState::Fault,
    ];

    /// Wire code of the state.
    pub const fn code(self) -> u32 {
        match self {
            PlannerState::Idle => 0,
            PlannerState::Navigating => 1,
            PlannerState::GoalReached => 2,
            PlannerState::Blocked => 3,
            PlannerState::Aborted => 4,
            PlannerState::SensorStale => 5,
            PlannerState::Fault => 6,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(PlannerState::Idle),
            1 => Some(PlannerState::Navigating),
            2 => Some(PlannerState::GoalReached),
            3 => Some(PlannerState::Blocked),
            4 => Some(PlannerState::Aborted),
            5 => Some(PlannerState::SensorStale),
            6 => Some(PlannerState::Fault),
            _ => None,
        }
    }

    /// Lower-case name used in logs and result files.
    pub const fn name(self) -> &'static str {
        match self {
            PlannerState::Idle => "idle",
            PlannerState::Navigating => "navigating",
            PlannerState::GoalReached => "goal_reached",
            PlannerState::Blocked => "blocked",
            PlannerState::Aborted => "aborted",
            PlannerState::SensorStale => "sensor_stale",
            PlannerState::Fault => "fault",
        }
    }
}

/// Why the planner is not navigating, carried in [`PlannerStatus::reason`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum StatusReason {
    /// Nothing to report.
    None,
    /// The global planner found no path to the goal.
    NoGlobalPath,
    /// The robot made no progress for the configured time.
    NoProgress,
    /// No gap yielded a feasible trajectory for the configured time.
    NoFeasibleGap,
    /// The goal was malformed (NaN, infinite) or outside the planning grid.
    InvalidGoal,
    /// The goal was cancelled.
    Cancelled,
    /// A newer goal replaced this one.
    Preempted,
    /// The scan is older than the configured maximum age.
    ScanStale,
    /// The odometry is older than the configured maximum age.
    OdometryStale,
    /// The driver shim latched a motor fault (`pgap/drive_state`): the planner commands zero
    /// while the base reports it.
    DriveFault,
    /// A goal in the map frame, but no localisation (`pgap/localization`) was ever received:
    /// the planner waits for one (state `SensorStale`), then gives the goal up (`Aborted`).
    NoLocalization,
}

impl StatusReason {
    /// Every reason, in code order.
    pub const ALL: [StatusReason; 11] = [
        StatusReason::None,
        StatusReason::NoGlobalPath,
        StatusReason::NoProgress,
        StatusReason::NoFeasibleGap,
        StatusReason::InvalidGoal,
        StatusReason::Cancelled,
        StatusReason::Preempted,
        StatusReason::ScanStale,
        StatusReason::OdometryStale,
        StatusReason::DriveFault,
        StatusReason::NoLocalization,
    ];

    /// Wire code of the reason.
    pub const fn code(self) -> u32 {
        match self {
            StatusReason::None => 0,
            StatusReason::NoGlobalPath => 1,
            StatusReason::NoProgress => 2,
            StatusReason::NoFeasibleGap => 3,
            StatusReason::InvalidGoal => 4,
            StatusReason::Cancelled => 5,
            StatusReason::Preempted => 6,
            StatusReason::ScanStale => 7,
            StatusReason::OdometryStale => 8,
            StatusReason::DriveFault => 9,
            StatusReason::NoLocalization => 10,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(StatusReason::None),
            1 => Some(StatusReason::NoGlobalPath),
            2 => Some(StatusReason::NoProgress),
            3 => Some(StatusReason::NoFeasibleGap),
            4 => Some(StatusReason::InvalidGoal),
            5 => Some(StatusReason::Cancelled),
            6 => Some(StatusReason::Preempted),
            7 => Some(StatusReason::ScanStale),
            8 => Some(StatusReason::OdometryStale),
            9 => Some(StatusReason::DriveFault),
            10 => Some(StatusReason::NoLocalization),
            _ => None,
        }
    }

    /// Lower-case name used in logs and result files.
    pub const fn name(self) -> &'static str {
        match self {
            StatusReason::None => "none",
            StatusReason::NoGlobalPath => "no_global_path",
            StatusReason::NoProgress => "no_progress",
            StatusReason::NoFeasibleGap => "no_feasible_gap",
            StatusReason::InvalidGoal => "invalid_goal",
            StatusReason::Cancelled => "cancelled",
            StatusReason::Preempted => "preempted",
            StatusReason::ScanStale => "scan_stale",
            StatusReason::OdometryStale => "odometry_stale",
            StatusReason::DriveFault => "drive_fault",
            StatusReason::NoLocalization => "no_localization",
        }
    }
}

/// Which candidate the local planner executed in a cycle, carried in [`PlannerStatus::candidate`]:
/// what carries the navigation, cycle by cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Candidate {
    /// No local planning this cycle (no goal, goal reached, stale sensors, aborted).
    NotPlanned,
    /// A new trajectory through a gap of the perception space.
    Gap,
    /// A new trajectory of the direct-goal candidate (the straight way to a visible local goal,
    /// `planner.gaps.direct_goal`), which is not a gap.
    DirectGoal,
    /// The executing trajectory, kept (still feasible, no new one better by the margin).
    Kept,
    /// No feasible trajectory: the planner stopped or turned in place to look around.
    NoneFeasible,
    /// A velocity sample of the DWA baseline (no gaps).
    Sampled,
}

impl Candidate {
    /// Every candidate, in code order.
    pub const ALL: [Candidate; 6] = [
        Candidate::NotPlanned,
        Candidate::Gap,
        Candidate::DirectGoal,
        Candidate::Kept,
        Candidate::NoneFeasible,
        Candidate::Sampled,
    ];

    /// Wire code of the candidate.
    pub const fn code(self) -> u32 {
        match self {
            Candidate::NotPlanned => 0,
            Candidate::Gap => 1,
            Candidate::DirectGoal => 2,
            Candidate::Kept => 3,
            Candidate::NoneFeasible => 4,
            Candidate::Sampled => 5,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(Candidate::NotPlanned),
            1 => Some(Candidate::Gap),
            2 => Some(Candidate::DirectGoal),
            3 => Some(Candidate::Kept),
            4 => Some(Candidate::NoneFeasible),
            5 => Some(Candidate::Sampled),
            _ => None,
        }
    }

    /// Lower-case name used in logs and result files.
    pub const fn name(self) -> &'static str {
        match self {
            Candidate::NotPlanned => "not_planned",
            Candidate::Gap => "gap",
            Candidate::DirectGoal => "direct",
            Candidate::Kept => "kept",
            Candidate::NoneFeasible => "none",
            Candidate::Sampled => "sampled",
        }
    }
}

/// Bits of [`PlannerStatus::candidate_flags`].
pub mod candidate_flags {
    /// Nothing was feasible at the nominal clearance: the trajectories were scored at the relaxed
    /// one (`planner.scoring.relaxed_inflation_ratio`).
    pub const RELAXED: u32 = 1 << 0;
    /// No feasible trajectory, and the command is a turn in place to look around.
    pub const LOOK_AROUND: u32 = 1 << 1;
    /// The trajectory executed, new or kept, is one the direct-goal candidate gave: with
    /// [`Candidate::Kept`](super::Candidate::Kept) it tells what the robot is still following.
    pub const DIRECT_GOAL_TRAJECTORY: u32 = 1 << 2;
}

message! { "pgap::PlannerStatus.v4" =>
    /// Planner state and per-cycle figures, published every planning cycle on `pgap/planner_status`.
    ///
    /// Version 2 added `candidate` and `candidate_flags` at the end, version 3 `cycle_pool_allocs`
    /// and `cycle_loans`, version 4 `scan_age_ns` and `odom_age_ns`; every earlier offset is
    /// unchanged.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct PlannerStatus {
        /// Cycle time \[ns\].
        pub stamp_ns: u64,
        /// Number of cycles run since start.
        pub cycle: u64,
        /// Goal the state refers to (0: none).
        pub goal_id: u64,
        /// [`PlannerState`] code.
        pub state: u32,
        /// [`StatusReason`] code.
        pub reason: u32,
        /// Compute time of this cycle (receive, plan, publish) \[ns\].
        pub compute_ns: u64,
        /// Worst compute time since start \[ns\].
        pub worst_compute_ns: u64,
        /// Cycles whose compute time exceeded the cycle period, since start.
        pub deadline_overruns: u64,
        /// Heap allocations made by the planning thread in this cycle (must be 0 after warm-up).
        pub cycle_heap_allocs: u32,
        /// Gaps found in this cycle (after simplification).
        pub gaps: u32,
        /// Heap allocations by the planning thread in all cycles after warm-up.
        pub heap_allocs_after_warmup: u64,
        /// Trajectories synthesised and scored in this cycle.
        pub trajectories_evaluated: u32,
        /// Of those, the collision-free ones.
        pub trajectories_feasible: u32,
        /// Scans rejected as malformed since start.
        pub rejected_scans: u64,
        /// Odometry messages rejected as malformed since start.
        pub rejected_odometry: u64,
        /// Goals rejected as malformed since start.
        pub rejected_goals: u64,
        /// Beams read as "no return" (NaN, inf, negative, out of limits) in the last scan.
        pub invalid_beams: u32,
        /// Global replans since the goal was set.
        pub replans: u32,
        /// Straight-line distance to the goal \[m\] (NaN without goal).
        pub distance_to_goal: f64,
        /// [`Candidate`] code: the candidate executed this cycle.
        pub candidate: u32,
        /// Bit set of [`candidate_flags`].
        pub candidate_flags: u32,
        /// Small allocations the planning thread's reserved pool served in this cycle (measured like
        /// `cycle_heap_allocs`). iceoryx2 makes one per loan and nothing else may: after warm-up it
        /// equals `cycle_loans`, and any difference is an allocation on the real-time path.
        pub cycle_pool_allocs: u32,
        /// Shared-memory samples the planning thread loaned in this cycle (counted at the loan).
        pub cycle_loans: u32,
        /// Age of the scan this cycle planned with when its command was published \[ns\]: the
        /// planner's clock then minus the scan's stamp (u64::MAX: no scan yet; 0 if the stamp is
        /// ahead of the clock).
        pub scan_age_ns: u64,
        /// Age of the odometry this cycle planned with when its command was published \[ns\], as
        /// `scan_age_ns`.
        pub odom_age_ns: u64,
    }
}

impl PlannerStatus {
    /// Decoded state, `None` for an unknown code.
    pub fn planner_state(&self) -> Option<PlannerState> {
        PlannerState::from_code(self.state)
    }

    /// Decoded reason, `None` for an unknown code.
    pub fn status_reason(&self) -> Option<StatusReason> {
        StatusReason::from_code(self.reason)
    }

    /// Decoded candidate, `None` for an unknown code.
    pub fn executed_candidate(&self) -> Option<Candidate> {
        Candidate::from_code(self.candidate)
    }
}

message! { "pgap::SimClock.v1" =>
    /// Simulated time, published by the simulator on `pgap/sim/clock` in lockstep mode.
    ///
    /// Every participant runs the cycles due at `stamp_ns`, then acknowledges the tick on the
    /// `pgap/sim/ack` event service; the simulator advances only when every participant has.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct SimClock {
        /// Simulated time \[ns\].
        pub stamp_ns: u64,
        /// Tick number, +1 per step.
        pub tick: u64,
        /// Simulated time between ticks \[ns\].
        pub step_ns: u64,
    }
}

message! { "pgap::SimAck.v1" =>
    /// A lockstep participant's acknowledgement of a tick, on `pgap/sim/ack` (then the
    /// `pgap/sim/ack` event service is notified with the participant's code as event id).
    ///
    /// It says when the participant next has a cycle due, so the simulator wakes it only on the
    /// ticks it works on (the 20 Hz planner on every fifth tick of a 100 Hz simulation).
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct SimAck {
        /// Simulated time of the tick acknowledged \[ns\].
        pub stamp_ns: u64,
        /// The tick acknowledged ([`SimClock::tick`]).
        pub tick: u64,
        /// Simulated time of the participant's next due cycle \[ns\]; 0: every tick.
        pub next_due_ns: u64,
        /// The participant's code (1 planner, 2 driver shim, 3 tool).
        pub participant: u32,
        /// Always zero.
        pub _reserved: u32,
    }
}

/// One pose of a [`Trajectory`], single precision to keep the message small.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct TrajectoryPose {
    /// \[m\]
    pub x: f32,
    /// \[m\]
    pub y: f32,
    /// \[rad\]
    pub yaw: f32,
}

counted_message! { "pgap::Trajectory.v1" =>
    /// The trajectory the planner is executing, in the odom frame, on `pgap/trajectory`.
    #[derive(Clone, Copy, PartialEq, ZeroCopySend)]
    #[repr(C)]
    pub struct Trajectory {
        /// Cycle time \[ns\].
        pub stamp_ns: u64,
        /// Goal the trajectory serves.
        pub goal_id: u64,
        /// Score J(T) of the trajectory (higher is better).
        pub score: f32,
        /// Number of valid entries in `poses`.
        pub pose_count: u32,
        counted_by pose_count:
        /// Poses in the odom frame; entries at and beyond `pose_count` are ignored.
        pub poses: [TrajectoryPose; MAX_TRAJECTORY_POSES],
    }
}

impl Trajectory {
    /// An empty trajectory.
    pub const EMPTY: Self = Self {
        stamp_ns: 0,
        goal_id: 0,
        score: 0.0,
        pose_count: 0,
        poses: [TrajectoryPose { x: 0.0, y: 0.0, yaw: 0.0 }; MAX_TRAJECTORY_POSES],
    };

    /// The valid poses.
    pub fn valid_poses(&self) -> &[TrajectoryPose] {
        &self.poses[..(self.pose_count as usize).min(MAX_TRAJECTORY_POSES)]
    }
}

impl Default for Trajectory {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl fmt::Debug for Trajectory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Trajectory")
            .field("stamp_ns", &self.stamp_ns)
            .field("goal_id", &self.goal_id)
            .field("score", &self.score)
            .field("poses", &self.valid_poses())
            .finish()
    }
}

/// Largest number of gaps a [`Gaps`] message carries: `planner.gaps.max_gaps` may not exceed it.
pub const MAX_GAPS: usize = 64;

/// Bits of [`GapEntry::flags`].
pub mod gap_flags {
    /// A radial gap (its sides at very different depths); otherwise swept.
    pub const RADIAL: u32 = 1 << 0;
    /// Converted from a radial gap (the paper's radial gap conversion).
    pub const CONVERTED: u32 = 1 << 1;
    /// Closed around the goal bearing for convexity.
    pub const CLOSED: u32 = 1 << 2;
    /// Radial extension shifted the gap's polar origin (`origin_x`, `origin_y`) off the robot.
    pub const EXTENDED: u32 = 1 << 3;
    /// The local goal is visible inside the gap: its trajectory flows straight to it.
    pub const DIRECT: u32 = 1 << 4;
    /// The gap's trajectory is collision-free (at the clearance it was scored with).
    pub const FEASIBLE: u32 = 1 << 5;
    /// The planner switched to this gap's trajectory in this cycle.
    pub const CHOSEN: u32 = 1 << 6;
    /// Not a gap: the direct-goal candidate (`planner.gaps.direct_goal`), the straight way to a
    /// local goal visible outside every gap; its sides are the goal's bearing.
    pub const DIRECT_GOAL_CANDIDATE: u32 = 1 << 7;
}

/// One gap of a [`Gaps`] message, in the robot frame (`base_link`) of the cycle's pose; single
/// precision to keep the message small.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct GapEntry {
    /// Clockwise (right) side of the gap \[m\].
    pub right_x: f32,
    /// \[m\]
    pub right_y: f32,
    /// Counter-clockwise (left) side of the gap \[m\].
    pub left_x: f32,
    /// \[m\]
    pub left_y: f32,
    /// The gap's local goal \[m\].
    pub goal_x: f32,
    /// \[m\]
    pub goal_y: f32,
    /// Polar origin of the gap region: the robot (0, 0), or where radial extension moved it \[m\].
    pub origin_x: f32,
    /// \[m\]
    pub origin_y: f32,
    /// Score J(T) of the gap's trajectory (higher is better; meaningful only when feasible).
    pub score: f32,
    /// Bit set of [`gap_flags`].
    pub flags: u32,
}

/// [`Gaps::chosen`] when the planner switched to no gap this cycle.
pub const NO_GAP_CHOSEN: u32 = u32::MAX;

counted_message! { "pgap::Gaps.v1" =>
    /// The planner's reasoning in one cycle, on `pgap/gaps`: every gap it planned through (after
    /// simplification, closing, conversion and radial extension), each with its local goal, its
    /// trajectory's feasibility and score, and which one was chosen. Empty for the DWA baseline.
    #[derive(Clone, Copy, PartialEq, ZeroCopySend)]
    #[repr(C)]
    pub struct Gaps {
        /// Cycle time \[ns\] (the stamp of the cycle's `PlannerStatus`).
        pub stamp_ns: u64,
        /// Goal the gaps serve (0: none).
        pub goal_id: u64,
        /// The cycle's number (`PlannerStatus::cycle`).
        pub cycle: u64,
        /// The robot's pose in the odom frame that the gaps are relative to.
        pub pose: Pose2D,
        /// Index of the gap switched to in this cycle, or [`NO_GAP_CHOSEN`].
        pub chosen: u32,
        /// [`Candidate`] code: what the planner executed this cycle.
        pub candidate: u32,
        /// Gaps detected before simplification.
        pub raw_gaps: u32,
        /// Number of valid entries in `gaps`.
        pub gap_count: u32,
        counted_by gap_count:
        /// The gaps; entries at and beyond `gap_count` are ignored.
        pub gaps: [GapEntry; MAX_GAPS],
    }
}

impl Gaps {
    /// No gaps.
    pub const EMPTY: Self = Self {
        stamp_ns: 0,
        goal_id: 0,
        cycle: 0,
        pose: Pose2D { x: 0.0, y: 0.0, yaw: 0.0 },
        chosen: NO_GAP_CHOSEN,
        candidate: 0,
        raw_gaps: 0,
        gap_count: 0,
        gaps: [GapEntry {
            right_x: 0.0,
            right_y: 0.0,
            left_x: 0.0,
            left_y: 0.0,
            goal_x: 0.0,
            goal_y: 0.0,
            origin_x: 0.0,
            origin_y: 0.0,
            score: 0.0,
            flags: 0,
        }; MAX_GAPS],
    };

    /// The valid entries.
    pub fn valid_gaps(&self) -> &[GapEntry] {
        &self.gaps[..(self.gap_count as usize).min(MAX_GAPS)]
    }
}

impl Default for Gaps {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl fmt::Debug for Gaps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Gaps")
            .field("stamp_ns", &self.stamp_ns)
            .field("goal_id", &self.goal_id)
            .field("cycle", &self.cycle)
            .field("pose", &self.pose)
            .field("chosen", &self.chosen)
            .field("candidate", &self.candidate)
            .field("raw_gaps", &self.raw_gaps)
            .field("gaps", &self.valid_gaps())
            .finish()
    }
}

/// Most points a [`GlobalPath`] message carries; a longer path is decimated to this many.
pub const MAX_GLOBAL_PATH_POINTS: usize = 1024;

/// A point of a [`GlobalPath`], odom frame \[m\]; single precision to keep the message small.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
pub struct PathPoint {
    /// \[m\]
    pub x: f32,
    /// \[m\]
    pub y: f32,
}

counted_message! { "pgap::GlobalPath.v1" =>
    /// The global path the planner follows, on `pgap/global_path` (latched): published when a new
    /// path arrives or the path is dropped (`point_count` 0), for viewers; not an input of anything.
    #[derive(Clone, Copy, PartialEq, ZeroCopySend)]
    #[repr(C)]
    pub struct GlobalPath {
        /// Time of the cycle that took the path up \[ns\].
        pub stamp_ns: u64,
        /// Goal the path serves (0: none).
        pub goal_id: u64,
        /// Length of the whole path, start to goal \[m\].
        pub length_m: f32,
        /// Number of valid entries in `points`.
        pub point_count: u32,
        counted_by point_count:
        /// The path from the robot's position to the goal, odom frame; a path longer than
        /// [`MAX_GLOBAL_PATH_POINTS`] is decimated evenly, keeping its first and last point.
        pub points: [PathPoint; MAX_GLOBAL_PATH_POINTS],
    }
}

impl GlobalPath {
    /// No path.
    pub const EMPTY: Self = Self {
        stamp_ns: 0,
        goal_id: 0,
        length_m: 0.0,
        point_count: 0,
        points: [PathPoint { x: 0.0, y: 0.0 }; MAX_GLOBAL_PATH_POINTS],
    };

    /// The valid points.
    pub fn valid_points(&self) -> &[PathPoint] {
        &self.points[..(self.point_count as usize).min(MAX_GLOBAL_PATH_POINTS)]
    }

    /// Sets the points from `path` (odom frame \[m\]), decimated evenly to at most
    /// [`MAX_GLOBAL_PATH_POINTS`] with the first and last kept, and its length from the whole path.
    pub fn set_path(&mut self, path: &[(f64, f64)]) {
        let n = path.len();
        let kept = n.min(MAX_GLOBAL_PATH_POINTS);
        for (k, p) in self.points[..kept].iter_mut().enumerate() {
            // Index k of `kept` spread over 0..n-1 (exact integer spacing, last maps to n-1).
            let i = if kept > 1 { k * (n - 1) / (kept - 1) } else { 0 };
            *p = PathPoint { x: path[i].0 as f32, y: path[i].1 as f32 };
        }
        self.point_count = kept as u32;
        self.length_m = path.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum::<f64>() as f32;
    }
}

impl Default for GlobalPath {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl fmt::Debug for GlobalPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GlobalPath")
            .field("stamp_ns", &self.stamp_ns)
            .field("goal_id", &self.goal_id)
            .field("length_m", &self.length_m)
            .field("points", &self.valid_points())
            .finish()
    }
}

/// Flags of [`DriveState::flags`].
pub mod drive_flags {
    /// A velocity, acceleration, jerk or wheel-speed limit changed the command this cycle.
    pub const LIMITING: u32 = 1 << 0;
    /// No fresh command within the timeout: the base is braking to, or held at, zero.
    pub const WATCHDOG_TRIPPED: u32 = 1 << 1;
    /// The emergency stop is latched.
    pub const ESTOP_LATCHED: u32 = 1 << 2;
    /// The last write to the motor back end failed.
    pub const BACKEND_FAULT: u32 = 1 << 3;
    /// More than one live process publishes the commands (two planners): the shim brakes to a
    /// stop and ignores every command until one publisher is left.
    pub const COMMAND_CONFLICT: u32 = 1 << 4;
    /// A motor fault is latched ([`super::DriveState::fault`] says which): the wheels are commanded
    /// zero until the driver shim restarts.
    pub const FAULT: u32 = 1 << 5;
}

/// Why the driver shim latched a motor fault, carried in [`DriveState::fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum DriveFault {
    /// No fault.
    None,
    /// The motor controller reported an error (a non-zero axis error code).
    ControllerError,
    /// A wheel did not follow its command: the measured speed differed from the command by more
    /// than the configured bound for the configured time.
    TrackingError,
    /// No usable wheel feedback for the configured time.
    FeedbackLost,
}

impl DriveFault {
    /// Every fault, in code order.
    pub const ALL: [DriveFault; 4] =
        [DriveFault::None, DriveFault::ControllerError, DriveFault::TrackingError, DriveFault::FeedbackLost];

    /// Wire code of the fault.
    pub const fn code(self) -> u32 {
        match self {
            DriveFault::None => 0,
            DriveFault::ControllerError => 1,
            DriveFault::TrackingError => 2,
            DriveFault::FeedbackLost => 3,
        }
    }

    /// Checked conversion from the wire code.
    pub const fn from_code(code: u32) -> Option<Self> {
        match code {
            0 => Some(DriveFault::None),
            1 => Some(DriveFault::ControllerError),
            2 => Some(DriveFault::TrackingError),
            3 => Some(DriveFault::FeedbackLost),
            _ => None,
        }
    }

    /// Lower-case name used in logs.
    pub const fn name(self) -> &'static str {
        match self {
            DriveFault::None => "none",
            DriveFault::ControllerError => "controller_error",
            DriveFault::TrackingError => "tracking_error",
            DriveFault::FeedbackLost => "feedback_lost",
        }
    }
}

message! { "pgap::DriveState.v2" =>
    /// The driver shim's own state, published every control cycle on `pgap/drive_state`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct DriveState {
        /// Control cycle time \[ns\].
        pub stamp_ns: u64,
        /// Control cycles since start.
        pub cycle: u64,
        /// Applied left wheel angular velocity [rad/s].
        pub left_rad_s: f64,
        /// Applied right wheel angular velocity [rad/s].
        pub right_rad_s: f64,
        /// Applied forward velocity [m/s].
        pub v_x: f64,
        /// Applied yaw rate [rad/s].
        pub omega: f64,
        /// Bit set of [`drive_flags`].
        pub flags: u32,
        /// The latched motor fault, a [`DriveFault`] code (0: none; set with
        /// [`drive_flags::FAULT`]). Version 1 had `_reserved` (always zero) here.
        pub fault: u32,
        /// Commands rejected (non-finite, stale, from the future) since start.
        pub rejected_commands: u64,
        /// Failed writes to the motor back end since start.
        pub backend_failures: u64,
        /// Age of the command in use \[ns\] (u64::MAX when none was ever received).
        pub command_age_ns: u64,
    }
}

message! { "pgap::EmergencyStop.v1" =>
    /// Emergency stop request on `pgap/estop`: engaging stops the base at once and latches until a
    /// release is received.
    #[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
    #[repr(C)]
    pub struct EmergencyStop {
        /// Time of the request \[ns\].
        pub stamp_ns: u64,
        /// 1 engages the stop, 0 releases it; any other value engages (fail safe).
        pub engage: u32,
        /// Identifier of the requesting source (free for the integrator).
        pub source: u32,
    }
}

impl EmergencyStop {
    /// True unless the message is an explicit release (fail safe for unknown values).
    pub fn engages(&self) -> bool {
        self.engage != 0
    }
}

/// Implemented by every message type: what the IPC layer and the recorder need to know.
pub trait Message:
    ZeroCopySend + Copy + Default + fmt::Debug + Serialize + for<'de> Deserialize<'de> + 'static
{
    /// The versioned iceoryx2 type name.
    const TYPE_NAME: &'static str;
    /// Timestamp of the message \[ns\].
    fn stamp_ns(&self) -> u64;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_global_path_is_decimated_evenly_keeping_its_ends_and_its_length() {
        let mut m = GlobalPath::EMPTY;
        m.set_path(&[(0.0, 0.0), (3.0, 4.0)]);
        assert_eq!(m.valid_points(), &[PathPoint { x: 0.0, y: 0.0 }, PathPoint { x: 3.0, y: 4.0 }]);
        assert_eq!(m.length_m, 5.0);
        let long: Vec<(f64, f64)> = (0..5000).map(|i| (i as f64 * 0.01, 0.0)).collect();
        m.set_path(&long);
        let p = m.valid_points();
        assert_eq!(p.len(), MAX_GLOBAL_PATH_POINTS);
        assert_eq!((p[0].x, p[p.len() - 1].x), (0.0, 49.99));
        // Even spacing: neighbouring kept points are 4 or 5 of the 5000 apart (0.04-0.05 m).
        assert!(p.windows(2).all(|w| (0.039..0.051).contains(&(w[1].x - w[0].x))));
        assert!((m.length_m - 49.99).abs() < 1e-3);
        m.set_path(&[]);
        assert_eq!((m.point_count, m.length_m), (0, 0.0));
        m.set_path(&[(1.0, 1.0)]);
        assert_eq!(m.valid_points(), &[PathPoint { x: 1.0, y: 1.0 }]);
    }

    #[test]
    fn state_and_reason_codes_round_trip_and_reject_unknown_codes() {
        for s in PlannerState::ALL {
            assert_eq!(PlannerState::from_code(s.code()), Some(s));
        }
        for r in StatusReason::ALL {
            assert_eq!(StatusReason::from_code(r.code()), Some(r));
        }
        for c in Candidate::ALL {
            assert_eq!(Candidate::from_code(c.code()), Some(c));
        }
        assert_eq!(Candidate::from_code(6), None);
        assert_eq!(PlannerState::from_code(7), None);
        assert_eq!(StatusReason::from_code(u32::MAX), None);
        assert_eq!(GoalCommand::from_code(2), None);
        for f in [GoalFrame::Odom, GoalFrame::Map] {
            assert_eq!(GoalFrame::from_code(f.code()), Some(f));
        }
        assert_eq!(GoalFrame::from_code(2), None);
    }

    #[test]
    fn estop_with_unknown_engage_value_engages() {
        let e = EmergencyStop { engage: 7, ..Default::default() };
        assert!(e.engages());
        assert!(!EmergencyStop::default().engages());
    }

    #[test]
    fn valid_ranges_never_exceed_capacity() {
        let scan = LaserScan { beam_count: u32::MAX, ..LaserScan::EMPTY };
        assert_eq!(scan.valid_ranges().len(), MAX_BEAMS);
    }
}
