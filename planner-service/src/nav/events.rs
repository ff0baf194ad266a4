//! What the navigator reports: events recorded in the cycle (logged outside it) and the reasons
//! it refuses an input.

use interfaces::msg::{GoalFrame, PlannerState, StatusReason};
use interfaces::validate::{GoalError, LocalizationError, OdometryError, ScanError, StampError};

use crate::global::PlanError;

/// Something worth a log line, recorded in the cycle and logged outside it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavEvent {
    /// A new goal is being pursued.
    GoalAccepted {
        /// Goal id.
        id: u64,
        /// \[m\]
        x: f64,
        /// \[m\]
        y: f64,
        /// The frame of `x`, `y`.
        frame: GoalFrame,
    },
    /// A goal message was refused.
    GoalRejected(GoalRejection),
    /// The goal was reached.
    GoalReached {
        /// Goal id.
        id: u64,
    },
    /// The goal was given up or cancelled.
    GoalEnded {
        /// Goal id.
        id: u64,
        /// Why.
        reason: StatusReason,
    },
    /// A scan was refused.
    ScanRejected(ScanRejection),
    /// An odometry message was refused.
    OdometryRejected(OdometryRejection),
    /// Odometry jumped and stayed there: accepted as a reset, perception cleared.
    OdometryReset,
    /// The state changed.
    State {
        /// New state.
        state: PlannerState,
        /// Why.
        reason: StatusReason,
    },
    /// The global planner failed.
    GlobalFailed(PlanError),
    /// The base reports a latched motor fault (`pgap/drive_state`, `DriveFault` code).
    DriveFault {
        /// The reported fault code.
        code: u32,
    },
    /// The base no longer reports a motor fault (the driver shim restarted).
    DriveFaultCleared,
    /// A localisation message (`pgap/localization`) was refused.
    LocalizationRejected(LocalizationRejection),
    /// The map -> odom transform held is older than `localization.max_age`: it stays in use.
    LocalizationStale {
        /// Its age \[ns\].
        age_ns: u64,
        /// Times it went stale since start, this one included.
        spells: u64,
    },
    /// A fresh transform arrived after a stale spell.
    LocalizationFresh,
    /// The odometry was reset: the map -> odom transform held was dropped until the localiser
    /// sends one for the new odom frame.
    LocalizationDropped,
    /// The first transform arrived: global planning moves from the odom frame to the map frame.
    LocalizationStarted {
        /// map_from_odom: x \[m\].
        x: f64,
        /// y \[m\].
        y: f64,
        /// yaw \[rad\].
        yaw: f64,
    },
    /// An input stream's clock stepped (its stamps jumped and stayed): re-anchored on it.
    ClockStep {
        /// "scan", "odometry", "goal" or "localization".
        input: &'static str,
        /// The step, positive forwards \[ns\].
        step_ns: i64,
    },
}

/// Why a goal was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GoalRejection {
    /// Malformed.
    Invalid(GoalError),
    /// Stamped too far in the past or future.
    Stamp(StampError),
    /// A cancel naming a goal that is neither active nor recent.
    UnknownCancel {
        /// The id the cancel named.
        id: u64,
        /// The active goal (0: none).
        active: u64,
    },
}

impl core::fmt::Display for GoalRejection {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid(e) => write!(f, "{e}"),
            Self::Stamp(e) => write!(f, "{e}"),
            Self::UnknownCancel { id, active: 0 } => write!(f, "cancel of goal {id}, but no goal is active"),
            Self::UnknownCancel { id, active } => write!(f, "cancel of goal {id}, but the active goal is {active}"),
        }
    }
}

/// Why a scan was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScanRejection {
    /// Malformed or implausible header.
    Invalid(ScanError),
    /// Stale, from the future, or not newer than the last.
    Stamp(StampError),
}

impl core::fmt::Display for ScanRejection {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid(e) => write!(f, "{e}"),
            Self::Stamp(e) => write!(f, "{e}"),
        }
    }
}

/// Why an odometry message was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OdometryRejection {
    /// Not finite.
    Invalid(OdometryError),
    /// Stale, from the future, or not newer than the last.
    Stamp(StampError),
    /// Moved farther than `navigation.max_odom_jump` since the last message.
    Jump,
}

impl core::fmt::Display for OdometryRejection {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid(e) => write!(f, "{e}"),
            Self::Stamp(e) => write!(f, "{e}"),
            Self::Jump => write!(f, "the pose jumped farther than navigation.max_odom_jump"),
        }
    }
}

/// Why a localisation message was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LocalizationRejection {
    /// Not finite, out of bounds, or a quality outside 0..=1.
    Invalid(LocalizationError),
    /// Older than `localization.max_age`, from the future, or not newer than the last.
    Stamp(StampError),
    /// Stamped before the last odometry reset: it maps the old odom frame.
    BeforeOdometryReset,
}

impl core::fmt::Display for LocalizationRejection {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Invalid(e) => write!(f, "{e}"),
            Self::Stamp(e) => write!(f, "{e}"),
            Self::BeforeOdometryReset => {
                f.write_str("stamped before the last odometry reset (it maps the old odom frame)")
            }
        }
    }
}
