//! Differential-drive kinematics: body velocity (v, omega) to wheel angular velocities and back,
//! and per-wheel speed saturation that keeps the curvature.
//!
//! Conventions (REP-103): `v` forward [m/s], `omega` counter-clockwise [rad/s]; a positive wheel
//! speed drives its side of the robot forward. With wheel radius `r` and track width `b` (distance
//! between the wheel contact points):
//!
//! ```text
//! left  = (v - omega * b / 2) / r        v     = r * (left + right) / 2
//! right = (v + omega * b / 2) / r        omega = r * (right - left) / b
//! ```

/// Wheel angular velocities of a differential-drive base [rad/s].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelSpeeds {
    /// Left wheel [rad/s], positive drives forward.
    pub left: f64,
    /// Right wheel [rad/s], positive drives forward.
    pub right: f64,
}

impl WheelSpeeds {
    /// Both wheels stopped.
    pub const ZERO: Self = Self { left: 0.0, right: 0.0 };

    /// The faster wheel's speed magnitude [rad/s].
    pub fn max_abs(&self) -> f64 {
        self.left.abs().max(self.right.abs())
    }
}

/// Body velocity of a differential-drive base.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BodyVelocity {
    /// Forward velocity [m/s].
    pub v: f64,
    /// Yaw rate [rad/s], counter-clockwise positive.
    pub omega: f64,
}

impl BodyVelocity {
    /// Standing still.
    pub const ZERO: Self = Self { v: 0.0, omega: 0.0 };
}

/// Geometry of a differential-drive base. Construct it from validated configuration: both
/// dimensions must be finite and positive (see [`crate::config::ShimConfig::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiffDrive {
    /// Wheel radius \[m\].
    pub wheel_radius: f64,
    /// Distance between the two wheels' contact points \[m\].
    pub track_width: f64,
}

impl DiffDrive {
    /// Wheel speeds that realise `body`.
    pub fn to_wheels(&self, body: BodyVelocity) -> WheelSpeeds {
        let half = 0.5 * body.omega * self.track_width;
        WheelSpeeds { left: (body.v - half) / self.wheel_radius, right: (body.v + half) / self.wheel_radius }
    }

    /// Body velocity that `wheels` produce.
    pub fn to_body(&self, wheels: WheelSpeeds) -> BodyVelocity {
        BodyVelocity {
            v: 0.5 * self.wheel_radius * (wheels.left + wheels.right),
            omega: self.wheel_radius * (wheels.right - wheels.left) / self.track_width,
        }
    }

    /// Scales `body` down so that neither wheel exceeds `max_wheel` [rad/s]. Both components are
    /// scaled by the same factor, so the curvature `omega / v` (the path) is kept and only the
    /// speed along it drops. Returns the body velocity and whether it was scaled.
    pub fn saturate(&self, body: BodyVelocity, max_wheel: f64) -> (BodyVelocity, bool) {
        let fastest = self.to_wheels(body).max_abs();
        if fastest <= max_wheel {
            return (body, false);
        }
        // fastest > max_wheel >= 0, so the ratio is in [0, 1).
        let k = max_wheel / fastest;
        (BodyVelocity { v: body.v * k, omega: body.omega * k }, true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: DiffDrive = DiffDrive { wheel_radius: 0.035, track_width: 0.23 };

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn straight_driving_turns_both_wheels_equally() {
        let w = BASE.to_wheels(BodyVelocity { v: 0.35, omega: 0.0 });
        assert!(close(w.left, 10.0) && close(w.right, 10.0), "{w:?}");
    }

    #[test]
    fn turning_left_on_the_spot_spins_the_wheels_in_opposite_directions() {
        let w = BASE.to_wheels(BodyVelocity { v: 0.0, omega: 1.0 });
        assert!(close(w.right, 0.115 / 0.035) && close(w.left, -0.115 / 0.035), "{w:?}");
    }

    #[test]
    fn body_to_wheels_and_back_is_the_identity() {
        for (v, omega) in [(0.3, 0.0), (-0.2, 1.5), (0.0, -2.0), (0.45, -0.7), (1e-9, 3.0)] {
            let b = BASE.to_body(BASE.to_wheels(BodyVelocity { v, omega }));
            assert!(close(b.v, v) && close(b.omega, omega), "({v}, {omega}) -> {b:?}");
        }
    }

    #[test]
    fn saturation_scales_both_wheels_and_keeps_the_curvature() {
        let body = BodyVelocity { v: 1.0, omega: 4.0 };
        let (s, limited) = BASE.saturate(body, 20.0);
        assert!(limited);
        let w = BASE.to_wheels(s);
        assert!(close(w.max_abs(), 20.0), "{w:?}");
        assert!(close(s.omega / s.v, 4.0), "curvature changed: {s:?}");
    }

    #[test]
    fn speeds_within_the_wheel_limit_are_left_alone() {
        let body = BodyVelocity { v: 0.5, omega: 1.0 };
        assert_eq!(BASE.saturate(body, 20.0), (body, false));
    }
}
