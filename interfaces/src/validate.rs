//! Validation of received messages, shared by every consumer.
//!
//! Shared memory can hold anything a buggy or hostile publisher wrote, so every consumer checks
//! each message before use and counts what it rejects. Whole-message defects (a header that makes
//! the data meaningless) reject the message; defects of single beams only mark those beams as
//! "no return".
//!
//! Two layers: [`check_scan`] and [`check_odometry`] check that a message is well-formed (its
//! numbers finite, its beams indexable); [`check_scan_bounds`] and [`check_odometry_bounds`]
//! add the physical bounds a real sensor and base cannot leave (a mount within metres of the
//! base, angles within one turn, a field of view of at least 60 degrees, speeds of a ground
//! robot). The navigator applies the bounds: a finite but absurd header (an `angle_min` of
//! 1e30 rad, an increment of 1e-45 rad) makes the beams collapse onto one bearing or vanish.

use core::f32::consts::{PI, TAU};

use thiserror::Error;

use crate::msg::{GoalCommand, GoalFrame, LaserScan, Localization, MAX_BEAMS, NavGoal, Odometry, VelocityCommand};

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
    /// The sensor is mounted farther from the base origin than [`MAX_MOUNT_OFFSET`].
    #[error("the sensor mount offset ({0}, {1}) m is more than {max} m from the base", max = MAX_MOUNT_OFFSET)]
    MountOffset(f32, f32),
    /// `mount_yaw` is beyond one turn.
    #[error("mount_yaw {0} rad is beyond one turn")]
    MountYaw(f32),
    /// `angle_min` is beyond one turn.
    #[error("angle_min {0} rad is beyond one turn")]
    AngleMinRange(f32),
    /// `beam_count * angle_increment` is below [`MIN_FIELD_OF_VIEW`].
    #[error("{beams} beams of angle_increment {increment} rad cover {fov_deg} degrees, less than the minimum of 60")]
    NarrowFieldOfView {
        /// `beam_count`.
        beams: u32,
        /// `angle_increment` \[rad\].
        increment: f32,
        /// `beam_count * angle_increment` \[deg\].
        fov_deg: f32,
    },
    /// Not one beam carries information: every range is NaN or a finite value outside
    /// `[range_min, range_max]`. Such a scan says nothing about obstacles or free space (a
    /// blinded or failing sensor), so it must not count as a fresh scan.
    #[error("none of the {0} beams is a return, +inf (nothing in range) or -inf (too close)")]
    NoInformation(u32),
}

/// Largest offset of the sensor from the base origin, in x and in y \[m\]: a few metres, more than
/// any ground robot this planner drives.
pub const MAX_MOUNT_OFFSET: f32 = 5.0;
/// Largest magnitude of `angle_min` and `mount_yaw` \[rad\]: one turn.
pub const MAX_SCAN_ANGLE: f32 = TAU;
/// Smallest field of view, `beam_count * angle_increment` \[rad\]: the documented 60 degrees.
pub const MIN_FIELD_OF_VIEW: f32 = PI / 3.0;
/// Relative slack of the field-of-view bounds for the rounding of `f32` increments.
const FOV_SLACK: f32 = 1e-4;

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
    if span > TAU * (1.0 + FOV_SLACK) {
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

/// Checks the header of a scan as [`check_scan`] does, and against the physical bounds: mount
/// within [`MAX_MOUNT_OFFSET`] of the base, `angle_min` and `mount_yaw` within one turn, and an
/// increment that gives the declared beam count a field of view of at least
/// [`MIN_FIELD_OF_VIEW`] (`beam_count * angle_increment`; each beam covers one increment); and
/// at least one beam that carries information ([`ScanError::NoInformation`]).
pub fn check_scan_bounds(scan: &LaserScan) -> Result<(), ScanError> {
    check_scan(scan)?;
    if !(scan.mount_x.abs() <= MAX_MOUNT_OFFSET && scan.mount_y.abs() <= MAX_MOUNT_OFFSET) {
        return Err(ScanError::MountOffset(scan.mount_x, scan.mount_y));
    }
    if scan.mount_yaw.abs() > MAX_SCAN_ANGLE {
        return Err(ScanError::MountYaw(scan.mount_yaw));
    }
    if scan.angle_min.abs() > MAX_SCAN_ANGLE {
        return Err(ScanError::AngleMinRange(scan.angle_min));
    }
    let fov = scan.beam_count as f32 * scan.angle_increment;
    if fov < MIN_FIELD_OF_VIEW * (1.0 - FOV_SLACK) {
        return Err(ScanError::NarrowFieldOfView {
            beams: scan.beam_count,
            increment: scan.angle_increment,
            fov_deg: fov.to_degrees(),
        });
    }
    let ranges = &scan.ranges[..scan.beam_count as usize];
    if !ranges.iter().any(|&r| r.is_infinite() || beam_is_valid(scan, r)) {
        return Err(ScanError::NoInformation(scan.beam_count));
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
    /// A position beyond [`MAX_ODOM_POSITION`] or a yaw beyond [`MAX_ODOM_YAW`].
    #[error("the odometry pose ({0}, {1}, yaw {2}) is beyond the physical bounds")]
    PoseRange(f64, f64, f64),
    /// A speed beyond [`MAX_ODOM_SPEED`].
    #[error("the odometry twist (v_x {0}, v_y {1}, omega {2}) is beyond the physical bounds")]
    TwistRange(f64, f64, f64),
}

/// Largest odometry coordinate \[m\]: 1000 km from the odom origin. Beyond it the planner's
/// arithmetic (differences of positions) loses all precision or overflows.
pub const MAX_ODOM_POSITION: f64 = 1e6;
/// Largest odometry yaw magnitude \[rad\]: an unwrapped yaw may grow, but not without bound.
pub const MAX_ODOM_YAW: f64 = 1e6;
/// Largest odometry speed component [m/s, rad/s].
pub const MAX_ODOM_SPEED: f64 = 100.0;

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

/// Checks odometry as [`check_odometry`] does, and against the physical bounds
/// [`MAX_ODOM_POSITION`], [`MAX_ODOM_YAW`] and [`MAX_ODOM_SPEED`].
pub fn check_odometry_bounds(odom: &Odometry) -> Result<(), OdometryError> {
    check_odometry(odom)?;
    let p = &odom.pose;
    if !(p.x.abs() <= MAX_ODOM_POSITION && p.y.abs() <= MAX_ODOM_POSITION && p.yaw.abs() <= MAX_ODOM_YAW) {
        return Err(OdometryError::PoseRange(p.x, p.y, p.yaw));
    }
    let t = &odom.twist;
    if !(t.v_x.abs() <= MAX_ODOM_SPEED && t.v_y.abs() <= MAX_ODOM_SPEED && t.omega.abs() <= MAX_ODOM_SPEED) {
        return Err(OdometryError::TwistRange(t.v_x, t.v_y, t.omega));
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
    /// The frame code is neither odom (0) nor map (1).
    #[error("unknown goal frame code {0} (0: odom, 1: map)")]
    Frame(u32),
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
    if GoalFrame::from_code(goal.frame).is_none() {
        return Err(GoalError::Frame(goal.frame));
    }
    Ok(command)
}

/// Why a [`Localization`] message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum LocalizationError {
    /// A component of the transform is NaN or infinite.
    #[error("the map -> odom transform ({0}, {1}, yaw {2}) is not finite")]
    NotFinite(f64, f64, f64),
    /// The transform is beyond [`MAX_ODOM_POSITION`] or [`MAX_ODOM_YAW`].
    #[error("the map -> odom transform ({0}, {1}, yaw {2}) is beyond the physical bounds")]
    Range(f64, f64, f64),
    /// The quality is NaN or outside 0..=1.
    #[error("the localization quality {0} is not within 0..=1")]
    Quality(f32),
}

/// Checks a localisation message: a finite transform within the odometry's bounds (the
/// planner's arithmetic composes the two) and a quality within 0..=1.
pub fn check_localization(loc: &Localization) -> Result<(), LocalizationError> {
    let t = &loc.map_from_odom;
    if !(t.x.is_finite() && t.y.is_finite() && t.yaw.is_finite()) {
        return Err(LocalizationError::NotFinite(t.x, t.y, t.yaw));
    }
    if !(t.x.abs() <= MAX_ODOM_POSITION && t.y.abs() <= MAX_ODOM_POSITION && t.yaw.abs() <= MAX_ODOM_YAW) {
        return Err(LocalizationError::Range(t.x, t.y, t.yaw));
    }
    if !(0.0..=1.0).contains(&loc.quality) {
        return Err(LocalizationError::Quality(loc.quality));
    }
    Ok(())
}

/// Why a message's timestamp was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum StampError {
    /// Older than the allowed age.
    #[error("the message is {age_ns} ns old, more than the allowed {max_ns} ns")]
    Stale {
        /// Age of the message \[ns\].
        age_ns: u64,
        /// Allowed age \[ns\].
        max_ns: u64,
    },
    /// Stamped further in the future than clock skew explains.
    #[error("the message is stamped {ahead_ns} ns in the future, more than the allowed {max_ns} ns")]
    Future {
        /// How far ahead of the receiver's clock \[ns\].
        ahead_ns: u64,
        /// Allowed lead \[ns\].
        max_ns: u64,
    },
    /// Not newer than the last accepted message of the same stream.
    #[error("the stamp {stamp_ns} ns is not after the last accepted {last_ns} ns")]
    OutOfOrder {
        /// Stamp of the message \[ns\].
        stamp_ns: u64,
        /// Stamp of the last accepted message \[ns\].
        last_ns: u64,
    },
}

/// Timestamp policy of one input stream: how old and how far ahead a message may be, and whether
/// it must be newer than the last accepted one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StampPolicy {
    /// Largest accepted age \[ns\].
    pub max_age_ns: u64,
    /// Largest accepted lead over the receiver's clock \[ns\] (clock skew between processes).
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

/// What [`StreamClock::check`] found for an accepted message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamStamp {
    /// The message's stamp carried onto the receiver's clock \[ns\]: what its age is measured
    /// from (never later than the receive time).
    pub local_stamp_ns: u64,
    /// The publisher's clock stepped by this much and the stream was re-anchored on it \[ns\]
    /// (0: no step).
    pub clock_step_ns: i64,
}

/// How much the publisher's clock may drift against the receiver's before its offset estimate
/// follows [1]: 1000 ppm, ten times a cheap crystal's.
const DRIFT: i128 = 1000;

/// The timestamps of one input stream, held against the receiver's clock across steps of the
/// publisher's (or the receiver's) wall clock.
///
/// A message is judged by its stamp *relative to the stream's offset* (stamp minus receive time
/// of the freshest message, which follows a slow drift), not by the raw difference of two
/// processes' clocks: a stream whose clock steps, forwards or backwards by an hour, would
/// otherwise be rejected as future or stale (or out of order) until the clocks agree again,
/// which stops the robot for that hour. A message that jumps by more than the policy allows is
/// rejected; when the stream keeps to the new offset, in order, for the policy's maximum age of
/// receive time, the clock stepped: the stream is re-anchored on the new offset and the step
/// reported (the robot stands for that moment). Old data does not pass that way: a burst of
/// buffered messages spans a cycle or two, and a single late message is not followed by more.
/// A publisher lagging steadily by more than the maximum age cannot be told from one whose
/// clock is off by as much: its data is taken after the same wait, and its freshness is then
/// judged by arrival. The first message is held against the receiver's clock itself (the same
/// host).
/// Ordering is by stamp within the stream, and restarts with a step.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamClock {
    /// Stamp minus receive time of the freshest message (0 before: the receiver's clock), and
    /// when it was received; drifting down by [`DRIFT`] \[ns\].
    offset: Option<(i128, u64)>,
    last_stamp: Option<u64>,
    /// A rejected jump not yet confirmed: the newest such message's offset and stamp, and since
    /// when (receive time) the stream keeps to that offset.
    candidate: Option<(i128, u64, u64)>,
    steps: u64,
}

impl StreamClock {
    /// Clock steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Checks a message stamped `stamp_ns`, received at `local_ns` on the receiver's clock.
    pub fn check(&mut self, policy: &StampPolicy, stamp_ns: u64, local_ns: u64) -> Result<StreamStamp, StampError> {
        let off = i128::from(stamp_ns) - i128::from(local_ns);
        // The expected offset of a fresh message now: the freshest one's, allowed to drift.
        // Before the first message: the receiver's clock itself (the same host).
        let (o, at) = *self.offset.get_or_insert((0, local_ns));
        let reference = o - (i128::from(local_ns.saturating_sub(at)) / DRIFT);
        let d = off - reference;
        let verdict = if d > i128::from(policy.max_future_ns) {
            Err(StampError::Future { ahead_ns: clamp_u64(d), max_ns: policy.max_future_ns })
        } else if -d > i128::from(policy.max_age_ns) {
            Err(StampError::Stale { age_ns: clamp_u64(-d), max_ns: policy.max_age_ns })
        } else {
            match self.last_stamp {
                Some(last_ns) if stamp_ns <= last_ns => return Err(StampError::OutOfOrder { stamp_ns, last_ns }),
                _ => Ok(()),
            }
        };
        match verdict {
            Ok(()) => {
                self.candidate = None;
                if off > reference {
                    self.offset = Some((off, local_ns));
                }
                self.last_stamp = Some(stamp_ns);
                // Carried onto the receiver's clock; a message ahead of the reference is "now".
                let local_stamp_ns = clamp_u64(i128::from(local_ns) + d.min(0));
                Ok(StreamStamp { local_stamp_ns, clock_step_ns: 0 })
            }
            Err(e) => {
                // A step holds when the stream keeps to the new offset, in order, for the
                // allowed age of local time: a burst of buffered old messages spans a cycle or
                // two, and a single late message is not followed by more.
                let held = self.candidate.and_then(|(c_off, c_stamp, since)| {
                    ((off - c_off).abs() <= i128::from(policy.max_age_ns) && stamp_ns > c_stamp).then_some(since)
                });
                let since = held.unwrap_or(local_ns);
                if local_ns.saturating_sub(since) < policy.max_age_ns.max(1) {
                    self.candidate = Some((off, stamp_ns, since));
                    return Err(e);
                }
                self.candidate = None;
                self.offset = Some((off, local_ns));
                self.last_stamp = Some(stamp_ns);
                self.steps += 1;
                let step = d.clamp(i128::from(i64::MIN), i128::from(i64::MAX)) as i64;
                Ok(StreamStamp { local_stamp_ns: local_ns, clock_step_ns: step })
            }
        }
    }
}

fn clamp_u64(v: i128) -> u64 {
    v.clamp(0, i128::from(u64::MAX)) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: StampPolicy = StampPolicy { max_age_ns: 300_000_000, max_future_ns: 100_000_000 };
    const H: u64 = 3_600_000_000_000;
    const MS: u64 = 1_000_000;

    /// A 20 Hz stream received 10 ms after its stamps, from `t0`, `n` messages.
    fn feed(c: &mut StreamClock, t0: u64, n: u64, offset: i128) -> Vec<Result<StreamStamp, StampError>> {
        (0..n)
            .map(|k| {
                let local = t0 + k * 50 * MS;
                c.check(&P, (i128::from(local - 10 * MS) + offset) as u64, local)
            })
            .collect()
    }

    #[test]
    fn a_stream_on_the_receivers_clock_is_accepted_with_its_age() {
        let mut c = StreamClock::default();
        let r = feed(&mut c, 10 * H, 100, 0);
        assert!(r.iter().all(|x| x.is_ok_and(|s| s.clock_step_ns == 0)));
        // Held against the receiver's clock (the reference drifting by 1000 ppm meanwhile).
        assert_eq!(r[0].unwrap().local_stamp_ns, 10 * H - 10 * MS);
        let age = 10 * H + 250 * MS - r[5].unwrap().local_stamp_ns;
        assert!((9 * MS..=10 * MS).contains(&age), "{age}");
        // Stale, from the future, repeated: rejected.
        let local = 10 * H + 5000 * MS;
        assert!(matches!(c.check(&P, local - 400 * MS, local), Err(StampError::Stale { .. })));
        assert!(matches!(c.check(&P, local + 200 * MS, local + MS), Err(StampError::Future { .. })));
        assert!(c.check(&P, local, local + 2 * MS).is_ok());
        assert!(matches!(c.check(&P, local, local + 3 * MS), Err(StampError::OutOfOrder { .. })));
    }

    #[test]
    fn a_publisher_clock_stepping_an_hour_either_way_is_rejected_once_then_re_anchored() {
        for jump in [H as i128, -(H as i128), -2 * H as i128] {
            let mut c = StreamClock::default();
            assert!(feed(&mut c, 10 * H, 20, 0).iter().all(Result::is_ok));
            let after = feed(&mut c, 10 * H + 1000 * MS, 20, jump);
            // Rejected until the new offset held for the maximum age (0.3 s: 6 periods).
            assert!(after[..6].iter().all(Result::is_err), "{jump}: {after:?}");
            let step = after[6].unwrap();
            assert!((i128::from(step.clock_step_ns) - jump).abs() < i128::from(20 * MS), "{jump}: {step:?}");
            assert_eq!(step.local_stamp_ns, 10 * H + 1300 * MS, "fresh at its receive time");
            assert!(after[7..].iter().all(|x| x.is_ok_and(|s| s.clock_step_ns == 0)), "{jump}: {after:?}");
            assert_eq!(c.steps(), 1);
        }
    }

    #[test]
    fn old_messages_are_not_taken_for_a_clock_step() {
        let mut c = StreamClock::default();
        assert!(feed(&mut c, 10 * H, 20, 0).iter().all(Result::is_ok));
        // A burst of buffered messages 2 s old, received over two cycles: none passes.
        let local = 10 * H + 3000 * MS;
        for k in 0..6 {
            assert!(c.check(&P, local - 2000 * MS + k * 50 * MS, local + (k / 3) * 50 * MS).is_err());
        }
        // One late message among fresh ones: rejected, and the fresh ones go on.
        assert!(c.check(&P, local - 1000 * MS, local + 10 * MS).is_err());
        assert!(c.check(&P, local + 10 * MS, local + 20 * MS).is_ok());
        assert_eq!(c.steps(), 0);
    }

    #[test]
    fn a_slowly_drifting_publisher_clock_stays_accepted() {
        // 500 ppm slow for an hour: 1.8 s behind at the end.
        let mut c = StreamClock::default();
        for k in 0..72_000u64 {
            let local = 10 * H + k * 50 * MS;
            let stamp = local - 10 * MS - (k * 50 * MS) / 2000;
            assert!(c.check(&P, stamp, local).is_ok(), "message {k}");
        }
    }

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

    /// A mutation of a good scan and the field its error must name.
    type ScanCase = (fn(&mut LaserScan), &'static str);

    #[test]
    fn malformed_scan_headers_are_rejected_with_the_field_named() {
        let cases: [ScanCase; 8] = [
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
    fn implausible_scan_headers_are_rejected_with_the_field_named() {
        assert_eq!(check_scan_bounds(&good_scan()), Ok(()));
        let cases: [ScanCase; 9] = [
            (|s| s.angle_min = 1e30, "angle_min"),
            (|s| s.angle_min = -7.0, "angle_min"),
            (|s| s.mount_yaw = 3e38, "mount_yaw"),
            (|s| s.mount_x = 1e38, "mount offset"),
            (|s| s.mount_y = -5.5, "mount offset"),
            (|s| s.angle_increment = 1e-45, "less than the minimum of 60"),
            // 59 degrees of 360 beams.
            (|s| s.angle_increment = 59f32.to_radians() / 360.0, "less than the minimum of 60"),
            (|s| s.beam_count = 1, "less than the minimum of 60"),
            // The structural checks come first.
            (|s| s.mount_x = f32::NAN, "not finite"),
        ];
        for (mutate, field) in cases {
            let mut s = good_scan();
            mutate(&mut s);
            assert!(check_scan(&s).is_ok() || field == "not finite", "{field}: well-formed");
            let err = check_scan_bounds(&s).expect_err(field);
            assert!(err.to_string().contains(field), "{err} should name {field}");
        }
    }

    #[test]
    fn plausible_narrow_and_offset_scans_pass_the_bounds() {
        // 60 degrees over 640 beams, both conventions: (n - 1) and n increments span the view.
        for increment in [60f32.to_radians() / 639.0, 60f32.to_radians() / 640.0] {
            let s = LaserScan {
                angle_min: -30f32.to_radians(),
                angle_increment: increment,
                beam_count: 640,
                ..good_scan()
            };
            assert_eq!(check_scan_bounds(&s), Ok(()), "{increment}");
        }
        let s =
            LaserScan { mount_x: 0.3, mount_y: -0.1, mount_yaw: core::f32::consts::PI, angle_min: 0.0, ..good_scan() };
        assert_eq!(check_scan_bounds(&s), Ok(()));
    }

    #[test]
    fn a_scan_without_one_informative_beam_is_rejected_and_one_informative_beam_suffices() {
        let mut s = good_scan();
        for r in [-1.0, f32::NAN, 0.5 * s.range_min, s.range_max + 1.0] {
            s.ranges[..360].fill(r);
            assert_eq!(check_scan_bounds(&s), Err(ScanError::NoInformation(360)), "{r}");
        }
        // One return, one "nothing in range" or one "too close" is information.
        for r in [2.0, f32::INFINITY, f32::NEG_INFINITY] {
            s.ranges[..360].fill(-1.0);
            s.ranges[359] = r;
            assert_eq!(check_scan_bounds(&s), Ok(()), "{r}");
        }
    }

    #[test]
    fn odometry_beyond_the_physical_bounds_is_rejected() {
        let mut o = Odometry::default();
        o.pose.x = 12.5;
        o.twist.v_x = 0.5;
        assert_eq!(check_odometry_bounds(&o), Ok(()));
        o.pose.x = 1e308;
        assert!(matches!(check_odometry_bounds(&o), Err(OdometryError::PoseRange(..))));
        assert_eq!(check_odometry(&o), Ok(()), "finite, hence well-formed");
        o.pose.x = 0.0;
        o.twist.omega = -1e9;
        assert!(matches!(check_odometry_bounds(&o), Err(OdometryError::TwistRange(..))));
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
        assert_eq!(check_goal(&NavGoal { frame: GoalFrame::Map.code(), ..g }), Ok(GoalCommand::Navigate));
        let err = check_goal(&NavGoal { frame: 2, ..g }).unwrap_err();
        assert_eq!(err, GoalError::Frame(2));
        assert!(err.to_string().contains("frame"), "{err}");
        let cancel = NavGoal { command: GoalCommand::Cancel.code(), x: f64::NAN, ..Default::default() };
        assert_eq!(check_goal(&cancel), Ok(GoalCommand::Cancel));
    }

    #[test]
    fn localizations_must_be_finite_bounded_and_of_a_quality_within_0_1() {
        let mut l = Localization { quality: 1.0, ..Default::default() };
        l.map_from_odom.x = 3.0;
        assert_eq!(check_localization(&l), Ok(()));
        for bad in [f64::NAN, f64::INFINITY] {
            let mut m = l;
            m.map_from_odom.yaw = bad;
            assert!(matches!(check_localization(&m), Err(LocalizationError::NotFinite(..))), "{bad}");
        }
        let mut m = l;
        m.map_from_odom.y = 1e300;
        assert!(matches!(check_localization(&m), Err(LocalizationError::Range(..))));
        for q in [f32::NAN, -0.1, 1.5] {
            assert!(matches!(
                check_localization(&Localization { quality: q, ..l }),
                Err(LocalizationError::Quality(_))
            ));
        }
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
