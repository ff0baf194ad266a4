//! Wheel odometry: measured wheel angles integrated into the pose of the base in the odom frame,
//! by exact arc integration (as ROS's `diff_drive_controller` does), and the body twist from the
//! measured wheel velocities. Pure: the readings carry their stamps, nothing reads a clock.
//!
//! Between two readings each wheel turned by `d_left`, `d_right` \[rad\]. With wheel radius `r`
//! and track width `b` the base moved `ds = r (d_left + d_right) / 2` along its path and turned
//! by `dθ = r (d_right - d_left) / b`. Wheel speeds constant over the interval (all two readings
//! can tell) drive an arc of that length and turn, whose chord is
//!
//! ```text
//! x += ds sinc(dθ / 2) cos(yaw + dθ / 2)      (sinc(u) = sin(u) / u, 1 at u = 0)
//! y += ds sinc(dθ / 2) sin(yaw + dθ / 2)
//! ```
//!
//! which is `diff_drive_controller`'s exact update `R (sin(yaw + dθ) - sin(yaw))` with
//! `R = ds / dθ`, written without its division by `dθ`, so a straight line needs no special
//! case.
//!
//! Bad input is counted and rejected, never integrated: a reading that is not finite, one
//! stamped before the last one accepted, or one implying a wheel faster than the plausible
//! bound (an encoder glitch or a controller reset). A reading with the stamp of the last one is
//! the same reading again and changes nothing.

use core::f64::consts::PI;

use thiserror::Error;

use crate::kinematics::{BodyVelocity, DiffDrive, WheelSpeeds};

/// One reading of both wheels' encoders.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelReading {
    /// Time of the measurement \[ns\].
    pub stamp_ns: u64,
    /// Left wheel angle \[rad\], positive forward (not wrapped).
    pub left_position: f64,
    /// Right wheel angle \[rad\], positive forward (not wrapped).
    pub right_position: f64,
    /// Measured wheel velocities [rad/s].
    pub velocity: WheelSpeeds,
}

/// Planar pose in the odom frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OdomPose {
    /// \[m\]
    pub x: f64,
    /// \[m\]
    pub y: f64,
    /// \[rad\] in (-pi, pi].
    pub yaw: f64,
}

/// Why a reading was not integrated.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ReadingRejection {
    /// A position or velocity is NaN or infinite.
    #[error("wheel reading is not finite")]
    NotFinite,
    /// Stamped before the last reading accepted.
    #[error("wheel reading stamped {stamp_ns} ns is older than the last one ({last_ns} ns)")]
    OutOfOrder {
        /// Its stamp \[ns\].
        stamp_ns: u64,
        /// The last accepted stamp \[ns\].
        last_ns: u64,
    },
    /// The wheel angles moved faster than any wheel can turn (or a velocity reads faster): the
    /// reading becomes the new reference, its motion is not integrated.
    #[error("wheel reading implies {speed_rad_s} rad/s, more than the plausible {max_rad_s} rad/s")]
    Implausible {
        /// The implied wheel speed [rad/s].
        speed_rad_s: f64,
        /// The bound [rad/s].
        max_rad_s: f64,
    },
}

/// Counts of readings since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OdometryCounters {
    /// Readings integrated (the first one only sets the reference).
    pub accepted: u64,
    /// Rejected as not finite.
    pub rejected_not_finite: u64,
    /// Rejected as older than the last one.
    pub rejected_out_of_order: u64,
    /// Rejected as implausibly fast.
    pub rejected_implausible: u64,
    /// Readings stamped more than [`CLOCK_STEP_NS`] before the last: the clock stamping them
    /// stepped back; integrated all the same (counted apart, not rejected).
    pub clock_steps_back: u64,
}

/// A reading older than the last by more than this is taken as a step of the clock that stamps
/// the readings (the wall clock set back), not as a late reading \[ns\]: rejecting it would
/// stop the odometry until the clock caught up again, an hour after an NTP step of an hour.
pub const CLOCK_STEP_NS: u64 = 1_000_000_000;

impl OdometryCounters {
    /// All rejected readings.
    pub fn rejected(&self) -> u64 {
        self.rejected_not_finite + self.rejected_out_of_order + self.rejected_implausible
    }
}

/// The odometry estimate after a reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomEstimate {
    /// Stamp of the reading it is computed from \[ns\].
    pub stamp_ns: u64,
    /// Pose in the odom frame.
    pub pose: OdomPose,
    /// Body velocity from the measured wheel velocities.
    pub twist: BodyVelocity,
}

/// Integrates wheel readings into odometry.
#[derive(Debug, Clone)]
pub struct WheelOdometry {
    drive: DiffDrive,
    max_wheel_speed: f64,
    pose: OdomPose,
    last: Option<WheelReading>,
    twist: BodyVelocity,
    counters: OdometryCounters,
}

/// sin(u) / u, accurate near 0.
fn sinc(u: f64) -> f64 {
    if u.abs() < 1e-4 { 1.0 - u * u / 6.0 } else { u.sin() / u }
}

/// `yaw` wrapped into (-pi, pi].
fn wrap(yaw: f64) -> f64 {
    let w = (yaw + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI { PI } else { w }
}

/// The pose after the wheels turned by `d_left`, `d_right` \[rad\] from `pose` at constant speeds.
pub fn integrate_arc(drive: &DiffDrive, pose: OdomPose, d_left: f64, d_right: f64) -> OdomPose {
    let r = drive.wheel_radius;
    let ds = 0.5 * r * (d_left + d_right);
    let dtheta = r * (d_right - d_left) / drive.track_width;
    let k = ds * sinc(0.5 * dtheta);
    let (s, c) = (pose.yaw + 0.5 * dtheta).sin_cos();
    OdomPose { x: pose.x + k * c, y: pose.y + k * s, yaw: wrap(pose.yaw + dtheta) }
}

impl WheelOdometry {
    /// Odometry of `drive` starting at `start`; readings implying a wheel faster than
    /// `max_wheel_speed` [rad/s] are rejected.
    pub fn new(drive: DiffDrive, max_wheel_speed: f64, start: OdomPose) -> Self {
        Self {
            drive,
            max_wheel_speed,
            pose: OdomPose { yaw: wrap(start.yaw), ..start },
            last: None,
            twist: BodyVelocity::ZERO,
            counters: OdometryCounters::default(),
        }
    }

    /// Counts since start.
    pub fn counters(&self) -> &OdometryCounters {
        &self.counters
    }

    /// The current pose.
    pub fn pose(&self) -> OdomPose {
        self.pose
    }

    /// Takes a reading. Returns the new estimate, `Ok(None)` for a repeat of the last reading,
    /// or the rejection (counted; the pose is unchanged).
    pub fn update(&mut self, r: &WheelReading) -> Result<Option<OdomEstimate>, ReadingRejection> {
        let values = [r.left_position, r.right_position, r.velocity.left, r.velocity.right];
        if !values.iter().all(|v| v.is_finite()) {
            self.counters.rejected_not_finite += 1;
            return Err(ReadingRejection::NotFinite);
        }
        let Some(last) = self.last else {
            self.last = Some(*r);
            self.counters.accepted += 1;
            self.twist = self.drive.to_body(r.velocity);
            return Ok(Some(self.estimate(r.stamp_ns)));
        };
        if r.stamp_ns == last.stamp_ns {
            return Ok(None);
        }
        let stepped_back = last.stamp_ns - r.stamp_ns.min(last.stamp_ns) > CLOCK_STEP_NS;
        if r.stamp_ns < last.stamp_ns && !stepped_back {
            self.counters.rejected_out_of_order += 1;
            return Err(ReadingRejection::OutOfOrder { stamp_ns: r.stamp_ns, last_ns: last.stamp_ns });
        }
        let (d_left, d_right) = (r.left_position - last.left_position, r.right_position - last.right_position);
        let implied = if stepped_back {
            // No interval to judge the angles by: the measured speeds alone. The angles are
            // absolute, so the arc needs none.
            self.counters.clock_steps_back += 1;
            r.velocity.max_abs()
        } else {
            let dt = (r.stamp_ns - last.stamp_ns) as f64 * 1e-9;
            (d_left.abs().max(d_right.abs()) / dt).max(r.velocity.max_abs())
        };
        if implied > self.max_wheel_speed {
            // A reset or a glitch: start again from this reading rather than reject every
            // reading after a reset.
            self.last = Some(*r);
            self.counters.rejected_implausible += 1;
            return Err(ReadingRejection::Implausible { speed_rad_s: implied, max_rad_s: self.max_wheel_speed });
        }
        self.pose = integrate_arc(&self.drive, self.pose, d_left, d_right);
        self.twist = self.drive.to_body(r.velocity);
        self.last = Some(*r);
        self.counters.accepted += 1;
        Ok(Some(self.estimate(r.stamp_ns)))
    }

    fn estimate(&self, stamp_ns: u64) -> OdomEstimate {
        OdomEstimate { stamp_ns, pose: self.pose, twist: self.twist }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const BASE: DiffDrive = DiffDrive { wheel_radius: 0.035, track_width: 0.23 };

    fn reading(stamp_ns: u64, left: f64, right: f64) -> WheelReading {
        WheelReading { stamp_ns, left_position: left, right_position: right, velocity: WheelSpeeds::ZERO }
    }

    fn close(a: OdomPose, b: OdomPose, tol: f64) -> bool {
        (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap(a.yaw - b.yaw).abs() < tol
    }

    #[test]
    fn the_first_reading_is_the_reference_and_a_repeat_changes_nothing() {
        let start = OdomPose { x: 1.0, y: 2.0, yaw: 0.5 };
        let mut o = WheelOdometry::new(BASE, 100.0, start);
        let e = o.update(&reading(10, 123.0, -4.0)).unwrap().unwrap();
        assert_eq!((e.stamp_ns, e.pose), (10, start));
        assert_eq!(o.update(&reading(10, 500.0, 500.0)), Ok(None));
        assert_eq!(o.pose(), start);
    }

    #[test]
    fn equal_wheel_turns_drive_straight_along_the_heading() {
        let mut o = WheelOdometry::new(BASE, 100.0, OdomPose { x: 0.0, y: 0.0, yaw: 0.25 });
        o.update(&reading(0, 0.0, 0.0)).unwrap();
        let e = o.update(&reading(1_000_000_000, 10.0, 10.0)).unwrap().unwrap();
        let want = OdomPose { x: 0.35 * 0.25f64.cos(), y: 0.35 * 0.25f64.sin(), yaw: 0.25 };
        assert!(close(e.pose, want, 1e-12), "{:?}", e.pose);
    }

    #[test]
    fn opposite_wheel_turns_rotate_in_place() {
        let mut o = WheelOdometry::new(BASE, 100.0, OdomPose::default());
        o.update(&reading(0, 0.0, 0.0)).unwrap();
        // A quarter turn counter-clockwise: each wheel covers (pi / 2) * b / 2 of arc.
        let d = (PI / 2.0) * 0.5 * BASE.track_width / BASE.wheel_radius;
        let e = o.update(&reading(1_000_000_000, -d, d)).unwrap().unwrap();
        assert!(close(e.pose, OdomPose { x: 0.0, y: 0.0, yaw: PI / 2.0 }, 1e-12), "{:?}", e.pose);
    }

    #[test]
    fn the_twist_comes_from_the_measured_wheel_velocities() {
        let mut o = WheelOdometry::new(BASE, 100.0, OdomPose::default());
        let r = WheelReading { velocity: WheelSpeeds { left: 10.0, right: 14.0 }, ..reading(0, 0.0, 0.0) };
        let e = o.update(&r).unwrap().unwrap();
        assert!((e.twist.v - 0.035 * 12.0).abs() < 1e-12 && (e.twist.omega - 0.035 * 4.0 / 0.23).abs() < 1e-12);
    }

    #[test]
    fn bad_readings_are_counted_and_never_integrated() {
        let mut o = WheelOdometry::new(BASE, 50.0, OdomPose::default());
        o.update(&reading(1_000, 0.0, 0.0)).unwrap();
        assert_eq!(o.update(&reading(2_000, f64::NAN, 0.0)), Err(ReadingRejection::NotFinite));
        let inf =
            WheelReading { velocity: WheelSpeeds { left: f64::INFINITY, right: 0.0 }, ..reading(2_000, 0.0, 0.0) };
        assert_eq!(o.update(&inf), Err(ReadingRejection::NotFinite));
        assert!(matches!(o.update(&reading(500, 0.1, 0.1)), Err(ReadingRejection::OutOfOrder { .. })));
        // 1 rad in 10 ms is 100 rad/s, over the bound of 50.
        let jump = reading(10_001_000, 1.0, 0.0);
        assert!(matches!(o.update(&jump), Err(ReadingRejection::Implausible { .. })));
        assert_eq!(o.pose(), OdomPose::default());
        // The jumped reading is the new reference: motion after it is integrated.
        let e = o.update(&reading(1_010_001_000, 1.0 + 10.0, 10.0)).unwrap().unwrap();
        assert!((e.pose.x - 0.35).abs() < 1e-12, "{:?}", e.pose);
        let c = o.counters();
        assert_eq!((c.rejected_not_finite, c.rejected_out_of_order, c.rejected_implausible, c.accepted), (2, 1, 1, 2));
        assert_eq!(c.rejected(), 4);
    }

    #[test]
    fn a_clock_stepping_back_an_hour_does_not_stop_the_odometry() {
        const H: u64 = 3_600_000_000_000;
        let mut o = WheelOdometry::new(BASE, 50.0, OdomPose::default());
        o.update(&reading(10 * H, 0.0, 0.0)).unwrap();
        o.update(&reading(10 * H + 10_000_000, 0.1, 0.1)).unwrap();
        // Stamped an hour earlier: integrated, counted as a step, not rejected.
        let e = o.update(&reading(9 * H + 20_000_000, 0.2, 0.2)).unwrap().unwrap();
        assert!((e.pose.x - 0.035 * 0.2).abs() < 1e-12, "{:?}", e.pose);
        assert_eq!(e.stamp_ns, 9 * H + 20_000_000);
        let e = o.update(&reading(9 * H + 30_000_000, 0.3, 0.3)).unwrap().unwrap();
        assert!((e.pose.x - 0.035 * 0.3).abs() < 1e-12, "{:?}", e.pose);
        let c = o.counters();
        assert_eq!((c.clock_steps_back, c.rejected()), (1, 0));
    }

    proptest! {
        /// Constant wheel speeds drive an exact circle: the pose after one long interval is
        /// the closed-form arc, and any split into readings gives the same pose.
        #[test]
        fn constant_wheel_speeds_drive_the_exact_arc_whatever_the_reading_rate(
            left in -20.0f64..20.0, right in -20.0f64..20.0, yaw in -3.0f64..3.0, n in 1u64..60,
        ) {
            let start = OdomPose { x: 0.5, y: -1.0, yaw };
            let t = 1.5;
            let mut whole = WheelOdometry::new(BASE, 100.0, start);
            whole.update(&reading(0, 0.0, 0.0)).unwrap();
            let end = whole.update(&reading(1_500_000_000, left * t, right * t)).unwrap().unwrap().pose;
            // Closed form: v, omega constant.
            let (v, w) = (0.5 * BASE.wheel_radius * (left + right), BASE.wheel_radius * (right - left) / BASE.track_width);
            let want = if w.abs() < 1e-9 {
                OdomPose { x: start.x + v * t * yaw.cos(), y: start.y + v * t * yaw.sin(), yaw }
            } else {
                let rad = v / w;
                OdomPose {
                    x: start.x + rad * ((yaw + w * t).sin() - yaw.sin()),
                    y: start.y - rad * ((yaw + w * t).cos() - yaw.cos()),
                    yaw: wrap(yaw + w * t),
                }
            };
            prop_assert!(close(end, want, 1e-9), "{:?} vs {:?}", end, want);
            let mut split = WheelOdometry::new(BASE, 100.0, start);
            split.update(&reading(0, 0.0, 0.0)).unwrap();
            for k in 1..=n {
                let s = t * k as f64 / n as f64;
                split.update(&reading((s * 1e9).round() as u64, left * s, right * s)).unwrap();
            }
            prop_assert!(close(split.pose(), end, 1e-9), "{:?} vs {:?}", split.pose(), end);
        }

        /// Equal wheel angles drive a straight line whose length is radius times angle; equal
        /// and opposite ones turn in place by 2 r angle / b.
        #[test]
        fn straight_line_and_rotation_in_place_limits(d in -50.0f64..50.0, yaw in -3.0f64..3.0) {
            let start = OdomPose { x: 0.0, y: 0.0, yaw };
            let line = integrate_arc(&BASE, start, d, d);
            prop_assert!(((line.x.hypot(line.y)) - (BASE.wheel_radius * d).abs()).abs() < 1e-9);
            prop_assert!(wrap(line.yaw - yaw).abs() < 1e-12);
            let spin = integrate_arc(&BASE, start, -d, d);
            prop_assert!(spin.x.abs() < 1e-12 && spin.y.abs() < 1e-12);
            prop_assert!(wrap(spin.yaw - wrap(yaw + 2.0 * BASE.wheel_radius * d / BASE.track_width)).abs() < 1e-9);
        }
    }
}
