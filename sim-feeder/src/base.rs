//! Base models: differential drive (first or second order wheel dynamics), ideal unicycle and
//! ideal holonomic base; and exact integration of a constant body twist along its arc.

use interfaces::geometry::wrap_left_open;
use interfaces::msg::{Pose2D, Twist2D};

use crate::config::{BaseConfig, Dynamics, RobotModel};

/// What the base is asked to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Stand still (no command, command timed out, or after a collision).
    Stop,
    /// Wheel angular velocities [rad/s] (differential drive).
    Wheels {
        /// Left wheel [rad/s].
        left: f64,
        /// Right wheel [rad/s].
        right: f64,
    },
    /// Body velocity (unicycle: `v_y` ignored; holonomic: all three).
    Velocity(Twist2D),
}

/// The state of a simulated base.
#[derive(Debug, Clone)]
pub struct Base {
    model: RobotModel,
    dynamics: Dynamics,
    wheel_radius: f64,
    track_width: f64,
    max_wheel_accel: f64,
    time_constant: f64,
    /// Actual wheel speeds [rad/s] (differential drive).
    wheels: [f64; 2],
    /// Wheel angles since start \[rad\] (differential drive): the encoders.
    positions: [f64; 2],
    target: Target,
}

impl Base {
    /// A base at rest.
    pub fn new(cfg: &BaseConfig) -> Self {
        Self {
            model: cfg.model,
            dynamics: cfg.dynamics,
            wheel_radius: cfg.wheel_radius,
            track_width: cfg.track_width,
            max_wheel_accel: cfg.max_wheel_accel,
            time_constant: cfg.motor_time_constant,
            wheels: [0.0; 2],
            positions: [0.0; 2],
            target: Target::Stop,
        }
    }

    /// The kinematic model.
    pub fn model(&self) -> RobotModel {
        self.model
    }

    /// Sets what the base should do from now on. A target of the wrong kind for the model
    /// (wheel speeds for a holonomic base, say) stops it.
    pub fn set_target(&mut self, target: Target) {
        let fits = matches!(
            (self.model, target),
            (_, Target::Stop)
                | (RobotModel::DiffDrive, Target::Wheels { .. })
                | (RobotModel::Unicycle | RobotModel::Holonomic, Target::Velocity(_))
        );
        self.target = if fits { target } else { Target::Stop };
    }

    /// Current wheel speeds [rad/s] (zero for the ideal models).
    pub fn wheel_speeds(&self) -> [f64; 2] {
        self.wheels
    }

    /// Wheel angles since start \[rad\] (zero for the ideal models): the exact integral of the
    /// wheel speeds, which is what an encoder counts.
    pub fn wheel_positions(&self) -> [f64; 2] {
        self.positions
    }

    /// Stops at once (a bumper hit): wheels and target to zero.
    pub fn halt(&mut self) {
        self.wheels = [0.0; 2];
        self.target = Target::Stop;
    }

    /// Advances the dynamics by `dt` seconds and returns the body twist to hold constant over
    /// that interval (the mean of the interval for the second-order model).
    pub fn advance(&mut self, dt: f64) -> Twist2D {
        match self.model {
            RobotModel::DiffDrive => {
                let goal = match self.target {
                    Target::Wheels { left, right } => [left, right],
                    _ => [0.0, 0.0],
                };
                let before = self.wheels;
                match self.dynamics {
                    Dynamics::FirstOrder => self.wheels = goal,
                    Dynamics::SecondOrder => {
                        // Exact first-order lag towards the command, then the acceleration bound.
                        let decay = if self.time_constant > 0.0 { (-dt / self.time_constant).exp() } else { 0.0 };
                        let max_dw = self.max_wheel_accel * dt;
                        for (w, g) in self.wheels.iter_mut().zip(goal) {
                            let lagged = g + (*w - g) * decay;
                            *w += (lagged - *w).clamp(-max_dw, max_dw);
                        }
                    }
                }
                let (left, right) = match self.dynamics {
                    Dynamics::FirstOrder => (self.wheels[0], self.wheels[1]),
                    // The speed changes within the interval: hold its mean.
                    Dynamics::SecondOrder => (0.5 * (before[0] + self.wheels[0]), 0.5 * (before[1] + self.wheels[1])),
                };
                self.positions[0] += left * dt;
                self.positions[1] += right * dt;
                self.wheel_twist(left, right)
            }
            RobotModel::Unicycle => match self.target {
                Target::Velocity(t) => Twist2D { v_x: t.v_x, v_y: 0.0, omega: t.omega },
                _ => Twist2D::default(),
            },
            RobotModel::Holonomic => match self.target {
                Target::Velocity(t) => t,
                _ => Twist2D::default(),
            },
        }
    }

    /// Body twist of a differential drive with the given wheel speeds [rad/s].
    pub fn wheel_twist(&self, left: f64, right: f64) -> Twist2D {
        Twist2D {
            v_x: 0.5 * self.wheel_radius * (left + right),
            v_y: 0.0,
            omega: self.wheel_radius * (right - left) / self.track_width,
        }
    }
}

/// sin(x) / x, accurate near 0.
#[inline]
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 { 1.0 - x * x / 6.0 } else { x.sin() / x }
}

/// Pose after holding the body twist `t` constant for `dt` seconds from `pose`: the exact arc
/// (a straight line when omega is 0), for any v_x, v_y.
pub fn integrate(pose: &Pose2D, t: &Twist2D, dt: f64) -> Pose2D {
    let dtheta = t.omega * dt;
    // Integral of the heading's rotation over the interval, in the stable half-angle form:
    // int_0^dt R(yaw + omega s) ds = dt sinc(dtheta / 2) R(yaw + dtheta / 2).
    let k = dt * sinc(0.5 * dtheta);
    let (s, c) = (pose.yaw + 0.5 * dtheta).sin_cos();
    Pose2D {
        x: pose.x + k * (c * t.v_x - s * t.v_y),
        y: pose.y + k * (s * t.v_x + c * t.v_y),
        yaw: wrap_left_open(pose.yaw + dtheta),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Pose2D, b: &Pose2D, tol: f64) -> bool {
        (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap_left_open(a.yaw - b.yaw).abs() < tol
    }

    #[test]
    fn a_unicycle_drives_the_closed_form_circle() {
        let cfg = BaseConfig { model: RobotModel::Unicycle, ..Default::default() };
        let mut b = Base::new(&cfg);
        let (v, w) = (0.4, 0.8);
        b.set_target(Target::Velocity(Twist2D { v_x: v, v_y: 0.3, omega: w }));
        let mut p = Pose2D { x: 1.0, y: -2.0, yaw: 0.5 };
        let start = p;
        let dt = 0.01;
        for _ in 0..300 {
            let t = b.advance(dt);
            p = integrate(&p, &t, dt);
        }
        // Circle of radius v / w about the centre left of the start pose.
        let r = v / w;
        let (cx, cy) = (start.x - r * start.yaw.sin(), start.y + r * start.yaw.cos());
        let yaw = start.yaw + w * 3.0;
        let want = Pose2D { x: cx + r * yaw.sin(), y: cy - r * yaw.cos(), yaw: wrap_left_open(yaw) };
        assert!(close(&p, &want, 1e-12), "{p:?} vs {want:?}");
    }

    #[test]
    fn a_holonomic_base_drifts_sideways_and_turns_exactly() {
        let cfg = BaseConfig { model: RobotModel::Holonomic, ..Default::default() };
        let mut b = Base::new(&cfg);
        b.set_target(Target::Velocity(Twist2D { v_x: 0.0, v_y: 0.5, omega: 0.0 }));
        let t = b.advance(2.0);
        let p = integrate(&Pose2D { x: 0.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_2 }, &t, 2.0);
        assert!(close(&p, &Pose2D { x: -1.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_2 }, 1e-12), "{p:?}");
        // With rotation, (v_x, v_y, omega) sweeps a circle of radius |v| / omega as well.
        b.set_target(Target::Velocity(Twist2D { v_x: 0.3, v_y: 0.4, omega: 1.0 }));
        let mut p = Pose2D::default();
        for _ in 0..1000 {
            let t = b.advance(0.001);
            p = integrate(&p, &t, 0.001);
        }
        let one = integrate(&Pose2D::default(), &Twist2D { v_x: 0.3, v_y: 0.4, omega: 1.0 }, 1.0);
        assert!(close(&p, &one, 1e-12), "{p:?} vs {one:?}");
        // Centre R(yaw) (-v_y, v_x) / omega = (-0.4, 0.3), radius |v| / omega = 0.5.
        assert!(((p.x + 0.4).hypot(p.y - 0.3) - 0.5).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn first_order_diff_drive_wheels_follow_the_command_and_match_the_arc() {
        let cfg = BaseConfig { dynamics: Dynamics::FirstOrder, ..Default::default() };
        let mut b = Base::new(&cfg);
        b.set_target(Target::Wheels { left: 10.0, right: 14.0 });
        let t = b.advance(0.01);
        assert_eq!(b.wheel_speeds(), [10.0, 14.0]);
        let (v, w) = (0.035 * 12.0, 0.035 * 4.0 / 0.23);
        assert!((t.v_x - v).abs() < 1e-15 && (t.omega - w).abs() < 1e-15);
        // Straight line: equal wheels.
        b.set_target(Target::Wheels { left: 10.0, right: 10.0 });
        let t = b.advance(0.01);
        let p = integrate(&Pose2D { x: 0.0, y: 0.0, yaw: 0.25 }, &t, 1.0);
        assert!((p.x - 0.35 * 0.25f64.cos()).abs() < 1e-12 && (p.y - 0.35 * 0.25f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn second_order_wheels_respect_the_acceleration_bound_and_settle_with_the_time_constant() {
        let cfg = BaseConfig::default();
        let mut b = Base::new(&cfg);
        b.set_target(Target::Wheels { left: 20.0, right: 20.0 });
        let dt = 0.001;
        // The lag wants 20/0.05 = 400 rad/s^2 at first; the bound allows 28.57.
        b.advance(dt);
        assert!((b.wheel_speeds()[0] - 28.57 * dt).abs() < 1e-12);
        let mut t = dt;
        while b.wheel_speeds()[0] < 19.99 {
            b.advance(dt);
            t += dt;
            assert!(t < 2.0, "never settles");
        }
        // Acceleration-limited for most of the way: at least 20 / 28.57 = 0.7 s.
        assert!(t > 0.69, "{t}");
        // Without a bound it is the pure lag: 63 % after one time constant.
        let mut lag = Base::new(&BaseConfig { max_wheel_accel: 1e9, ..Default::default() });
        lag.set_target(Target::Wheels { left: 10.0, right: 10.0 });
        for _ in 0..50 {
            lag.advance(dt);
        }
        let expect = 10.0 * (1.0 - (-1.0f64).exp());
        assert!((lag.wheel_speeds()[0] - expect).abs() < 1e-9, "{:?}", lag.wheel_speeds());
        lag.halt();
        assert_eq!(lag.wheel_speeds(), [0.0, 0.0]);
    }

    #[test]
    fn a_target_of_the_wrong_kind_stops_the_base() {
        let mut b = Base::new(&BaseConfig { model: RobotModel::Holonomic, ..Default::default() });
        b.set_target(Target::Wheels { left: 1.0, right: 1.0 });
        assert_eq!(b.advance(0.1), Twist2D::default());
    }

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        use std::f64::consts::PI;
        assert_eq!(wrap_left_open(PI), PI);
        assert!((wrap_left_open(-PI) - PI).abs() < 1e-15);
        assert!((wrap_left_open(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert!((wrap_left_open(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn splitting_an_arc_into_substeps_changes_nothing(
            v in -1.0f64..1.0, vy in -1.0f64..1.0, w in -3.0f64..3.0, yaw in -3.0f64..3.0, n in 1usize..50,
        ) {
            let t = Twist2D { v_x: v, v_y: vy, omega: w };
            let start = Pose2D { x: 0.3, y: -0.2, yaw };
            let whole = integrate(&start, &t, 0.5);
            let mut p = start;
            for _ in 0..n {
                p = integrate(&p, &t, 0.5 / n as f64);
            }
            prop_assert!(close(&p, &whole, 1e-9), "{:?} vs {:?}", p, whole);
        }
    }
}
