//! Validation of received messages, shared by every consumer.
//!
//! Shared memory can hold anything a buggy or hostile publisher wrote, so every consumer checks
//! each message before use and counts what it rejects. Whole-message defects (a header that makes
//! the data meaningless) reject the message; defects of single beams only mark those beams as
//! "no return".

use core::f32::consts::TAU;

use thiserror::Error;

use crate::msg::{GoalCommand, LaserScan, MAX_BEAMS, NavGoal, Odometry, VelocityCommand};

/// Why a [`LaserScan`] was rejected as a whole.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ScanError {
    /// `beam_count` is zero or above the message capacity.
    #[error("beam_count {0} is outside 1..={max}", max = MAX_BEAMS)]
    BeamCount(u32),
    /// `angle_increment` is zero, negative or not finite.
    #[error("angle_increment {0} rad is not a positive finite number")]
    AngleIncrement(f32),
    /// `angle_min` is not finite.
    #[error("angle_min {0} rad is not finite")]
    AngleMin(f32),
    /// The beams span more than a full turn.
    #[error("the beams span {0} rad, more than a full turn")]
    FieldOfView(f32),
    /// `range_min`/`range_max` are not finite with `0 <= range_min < range_max`.
    #[error("range limits [{0}, {1}] m are not finite with 0 <= range_min < range_max")]
    RangeLimits(f32, f32),
    /// The sensor mount pose is not finite.
    #[error("the sensor mount pose is not finite")]
    MountPose,
}

/// Checks the header of a scan. Individual ranges are checked with [`beam_is_valid`].
pub fn check_scan(scan: &LaserScan) -> Result<(), ScanError> {
    if scan.beam_count == 0 || scan.beam_count as usize > MAX_BEAMS {
        return Err(ScanError::BeamCount(scan.beam_count));
    }
    if !(scan.angle_increment.is_finite() && scan.angle_increment > 0.0) {
        return Err(ScanError::AngleIncrement(scan.angle_increment));
    }
    if !scan.angle_min.is_finite() {
        return Err(ScanError::AngleMin(scan.angle_min));
    }
    // n beams cover (n - 1) increments; allow one increment of slack for full-turn scanners that
    // report n * increment = 2 pi.
    let span = (scan.beam_count - 1) as f32 * scan.angle_increment;
    if span > TAU * (1.0 + 1e-4) {
        return Err(ScanError::FieldOfView(span));
    }
    let (lo, hi) = (scan.range_min, scan.range_max);
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi) {
        return Err(ScanError::RangeLimits(lo, hi));
    }
    if !(scan.mount_x.is_finite() && scan.mount_y.is_finite() && scan.mount_yaw.is_finite()) {
        return Err(ScanError::MountPose);
    }
    Ok(())
}

/// True when `range` is a usable return of `scan` (finite, within the scan's limits).
#[inline]
pub fn beam_is_valid(scan: &LaserScan, range: f32) -> bool {
    range.is_finite() && range >= scan.range_min && range <= scan.range_max
}

/// Why an [`Odometry`] message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum OdometryError {
    /// A pose component is NaN or infinite.
    #[error("the odometry pose is not finite")]
    Pose,
    /// A twist component is NaN or infinite.
    #[error("the odometry twist is not finite")]
    Twist,
}

/// Checks that every number of an odometry message is finite.
pub fn check_odometry(odom: &Odometry) -> Result<(), OdometryError> {
    let p = &odom.pose;
    if !(p.x.is_finite() && p.y.is_finite() && p.yaw.is_finite()) {
        return Err(OdometryError::Pose);
    }
    let t = &odom.twist;
    if !(t.v_x.is_finite() && t.v_y.is_finite() && t.omega.is_finite()) {
        return Err(OdometryError::Twist);
    }
    Ok(())
}

/// Why a [`VelocityCommand`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum CommandError {
    /// A velocity component is NaN or infinite.
    #[error("the velocity command is not finite (v_x {0}, v_y {1}, omega {2})")]
    NotFinite(f64, f64, f64),
}

/// Checks that a velocity command is finite.
pub fn check_velocity_command(cmd: &VelocityCommand) -> Result<(), CommandError> {
    if cmd.v_x.is_finite() && cmd.v_y.is_finite() && cmd.omega.is_finite() {
        Ok(())
    } else {
        Err(CommandError::NotFinite(cmd.v_x, cmd.v_y, cmd.omega))
    }
}

/// Why a [`NavGoal`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum GoalError {
    /// The command code is neither navigate nor cancel.
    #[error("unknown goal command code {0}")]
    Command(u32),
    /// A navigate request with goal id 0.
    #[error("goal id 0 is reserved")]
    ZeroId,
    /// The position is NaN or infinite.
    #[error("the goal position ({0}, {1}) is not finite")]
    Position(f64, f64),
    /// The tolerance is negative, NaN or infinite.
    #[error("the goal tolerance {0} m is not a finite number >= 0")]
    Tolerance(f64),
}

/// Checks a goal message and returns what it asks for.
pub fn check_goal(goal: &NavGoal) -> Result<GoalCommand, GoalError> {
    let command = GoalCommand::from_code(goal.command).ok_or(GoalError::Command(goal.command))?;
    if command == GoalCommand::Cancel {
        return Ok(command);
    }
    if goal.goal_id == 0 {
        return Err(GoalError::ZeroId);
    }
    if !(goal.x.is_finite() && goal.y.is_finite()) {
        return Err(GoalError::Position(goal.x, goal.y));
    }
    if !(goal.tolerance.is_finite() && goal.tolerance >= 0.0) {
        return Err(GoalError::Tolerance(goal.tolerance));
    }
    Ok(command)
}

/// Why a message's timestamp was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum StampError {
    /// Older than the allowed age.
    #[error("the message is {age_ns} ns old, more than the allowed {max_ns} ns")]
    Stale {
        /// Age of the message [ns].
        age_ns: u64,
        /// Allowed age [ns].
        max_ns: u64,
    },
    /// Stamped further in the future than clock skew explains.
    #[error("the message is stamped {ahead_ns} ns in the future, more than the allowed {max_ns} ns")]
    Future {
        /// How far ahead of the receiver's clock [ns].
        ahead_ns: u64,
        /// Allowed lead [ns].
        max_ns: u64,
    },
    /// Not newer than the last accepted message of the same stream.
    #[error("the stamp {stamp_ns} ns is not after the last accepted {last_ns} ns")]
    OutOfOrder {
        /// Stamp of the message [ns].
        stamp_ns: u64,
        /// Stamp of the last accepted message [ns].
        last_ns: u64,
    },
}

/// Timestamp policy of one input stream: how old and how far ahead a message may be, and whether
/// it must be newer than the last accepted one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StampPolicy {
    /// Largest accepted age [ns].
    pub max_age_ns: u64,
    /// Largest accepted lead over the receiver's clock [ns] (clock skew between processes).
    pub max_future_ns: u64,
}

impl StampPolicy {
    /// Checks `stamp_ns` against the receiver's clock `now_ns` and the last accepted stamp.
    pub fn check(&self, stamp_ns: u64, now_ns: u64, last_ns: Option<u64>) -> Result<(), StampError> {
        if stamp_ns > now_ns {
            let ahead_ns = stamp_ns - now_ns;
            if ahead_ns > self.max_future_ns {
                return Err(StampError::Future { ahead_ns, max_ns: self.max_future_ns });
            }
        } else {
            let age_ns = now_ns - stamp_ns;
            if age_ns > self.max_age_ns {
                return Err(StampError::Stale { age_ns, max_ns: self.max_age_ns });
            }
        }
        match last_ns {
            Some(last_ns) if stamp_ns <= last_ns => Err(StampError::OutOfOrder { stamp_ns, last_ns }),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good_scan() -> LaserScan {
        let mut s = LaserScan {
            stamp_ns: 1,
            angle_min: -core::f32::consts::PI,
            angle_increment: TAU / 360.0,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: 360,
            ..LaserScan::EMPTY
        };
        s.ranges[..360].fill(2.0);
        s
    }

    #[test]
    fn a_well_formed_full_turn_scan_is_accepted() {
        assert_eq!(check_scan(&good_scan()), Ok(()));
    }

    #[test]
    fn malformed_scan_headers_are_rejected_with_the_field_named() {
        let cases: [(fn(&mut LaserScan), &str); 8] = [
            (|s| s.beam_count = 0, "beam_count"),
            (|s| s.beam_count = MAX_BEAMS as u32 + 1, "beam_count"),
            (|s| s.angle_increment = 0.0, "angle_increment"),
            (|s| s.angle_increment = -0.01, "angle_increment"),
            (|s| s.angle_min = f32::NAN, "angle_min"),
            (|s| s.angle_increment = 0.1, "span"),
            (|s| s.range_max = f32::INFINITY, "range limits"),
            (|s| s.mount_yaw = f32::NAN, "mount"),
        ];
        for (mutate, field) in cases {
            let mut s = good_scan();
            mutate(&mut s);
            let err = check_scan(&s).expect_err(field);
            assert!(err.to_string().contains(field), "{err} should name {field}");
        }
    }

    #[test]
    fn bad_beams_are_not_valid_returns() {
        let s = good_scan();
        for r in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, 0.01, 5.5] {
            assert!(!beam_is_valid(&s, r), "{r}");
        }
        assert!(beam_is_valid(&s, 0.05));
        assert!(beam_is_valid(&s, 5.0));
    }

    #[test]
    fn goals_are_checked_and_cancel_needs_no_position() {
        let g = NavGoal { goal_id: 1, x: 1.0, y: 2.0, ..Default::default() };
        assert_eq!(check_goal(&g), Ok(GoalCommand::Navigate));
        assert!(matches!(check_goal(&NavGoal { x: f64::NAN, ..g }), Err(GoalError::Position(..))));
        assert!(matches!(check_goal(&NavGoal { goal_id: 0, ..g }), Err(GoalError::ZeroId)));
        assert!(matches!(check_goal(&NavGoal { tolerance: -1.0, ..g }), Err(GoalError::Tolerance(_))));
        assert!(matches!(check_goal(&NavGoal { command: 9, ..g }), Err(GoalError::Command(9))));
        let cancel = NavGoal { command: GoalCommand::Cancel.code(), x: f64::NAN, ..Default::default() };
        assert_eq!(check_goal(&cancel), Ok(GoalCommand::Cancel));
    }

    #[test]
    fn stamp_policy_rejects_stale_future_and_repeated_stamps() {
        let p = StampPolicy { max_age_ns: 100, max_future_ns: 10 };
        assert_eq!(p.check(1000, 1050, Some(900)), Ok(()));
        assert_eq!(p.check(1000, 1005, None), Ok(()));
        assert_eq!(p.check(800, 1000, None), Err(StampError::Stale { age_ns: 200, max_ns: 100 }));
        assert_eq!(p.check(1100, 1000, None), Err(StampError::Future { ahead_ns: 100, max_ns: 10 }));
        assert_eq!(p.check(1000, 1000, Some(1000)), Err(StampError::OutOfOrder { stamp_ns: 1000, last_ns: 1000 }));
    }

    #[test]
    fn non_finite_odometry_and_commands_are_rejected() {
        let mut o = Odometry::default();
        assert_eq!(check_odometry(&o), Ok(()));
        o.twist.omega = f64::INFINITY;
        assert_eq!(check_odometry(&o), Err(OdometryError::Twist));
        o.pose.x = f64::NAN;
        assert_eq!(check_odometry(&o), Err(OdometryError::Pose));
        let c = VelocityCommand { v_x: f64::NAN, ..Default::default() };
        assert!(check_velocity_command(&c).is_err());
    }
}
