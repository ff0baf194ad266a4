//! Properties of the kinematics, the limiter and the core over random inputs.

use driver_shim::config::ShimConfig;
use driver_shim::limiter::{AxisLimits, SpeedLimiter};
use driver_shim::{BodyVelocity, CoreConfig, DiffDrive, DriveCore};
use interfaces::msg::{EmergencyStop, VelocityCommand};
use proptest::prelude::*;

const EPS: f64 = 1e-9;

fn drive() -> impl Strategy<Value = DiffDrive> {
    (0.01..0.3f64, 0.05..1.5f64).prop_map(|(wheel_radius, track_width)| DiffDrive { wheel_radius, track_width })
}

proptest! {
    #[test]
    fn wheels_and_body_velocity_round_trip(d in drive(), v in -5.0..5.0f64, omega in -20.0..20.0f64) {
        let b = d.to_body(d.to_wheels(BodyVelocity { v, omega }));
        prop_assert!((b.v - v).abs() <= EPS * (1.0 + v.abs()));
        prop_assert!((b.omega - omega).abs() <= EPS * (1.0 + omega.abs()));
    }

    #[test]
    fn saturation_never_exceeds_the_wheel_limit_and_keeps_the_curvature(
        d in drive(), v in -5.0..5.0f64, omega in -20.0..20.0f64, max in 0.1..50.0f64,
    ) {
        let body = BodyVelocity { v, omega };
        let (s, limited) = d.saturate(body, max);
        prop_assert!(d.to_wheels(s).max_abs() <= max * (1.0 + EPS));
        // Same direction in the (v, omega) plane: a non-negative multiple of the command.
        prop_assert!((s.v * omega - v * s.omega).abs() <= EPS * (1.0 + (v * omega).abs()));
        prop_assert!(s.v * v >= 0.0 && s.omega * omega >= 0.0);
        prop_assert!(s.v.abs() <= v.abs() && s.omega.abs() <= omega.abs());
        if !limited {
            prop_assert_eq!(s, body);
        }
    }

    #[test]
    fn the_limiter_respects_velocity_acceleration_and_deceleration_bounds(
        vmax in 0.1..2.0f64, accel in 0.1..5.0f64, decel in 0.1..5.0f64,
        steps in prop::collection::vec((-3.0..3.0f64, 0.001..0.05f64, 1..40usize), 1..20),
    ) {
        let mut l = SpeedLimiter::new(AxisLimits {
            max_velocity: vmax, max_acceleration: accel, max_deceleration: decel, max_jerk: f64::INFINITY,
        });
        let mut v0 = 0.0f64;
        for (target, dt, repeat) in steps {
            for _ in 0..repeat {
                let (v1, _) = l.step(target, dt);
                prop_assert!(v1.abs() <= vmax);
                if v0 * v1 >= 0.0 {
                    let dv = v1.abs() - v0.abs();
                    if dv > 0.0 {
                        prop_assert!(dv <= accel * dt * (1.0 + EPS) + EPS, "sped up {dv} in {dt}");
                    } else {
                        prop_assert!(-dv <= decel * dt * (1.0 + EPS) + EPS, "slowed {dv} in {dt}");
                    }
                } else {
                    // Through zero: brake at decel, then speed up at accel for the rest of the step.
                    let t0 = v0.abs() / decel;
                    prop_assert!(t0 <= dt * (1.0 + EPS));
                    prop_assert!(v1.abs() <= accel * (dt - t0) * (1.0 + EPS) + EPS);
                }
                v0 = v1;
            }
        }
    }

    #[test]
    fn the_jerk_limited_limiter_bounds_the_change_of_acceleration(
        vmax in 0.1..2.0f64, accel in 0.1..5.0f64, jerk in 0.5..50.0f64,
        steps in prop::collection::vec((-3.0..3.0f64, 1..60usize), 1..12),
    ) {
        // With equal acceleration and deceleration limits the bounds never conflict.
        let dt = 0.01;
        let mut l = SpeedLimiter::new(AxisLimits {
            max_velocity: vmax, max_acceleration: accel, max_deceleration: accel, max_jerk: jerk,
        });
        let (mut v0, mut a0) = (0.0f64, 0.0f64);
        for (target, repeat) in steps {
            for _ in 0..repeat {
                let (v1, _) = l.step(target, dt);
                let a1 = (v1 - v0) / dt;
                prop_assert!(v1.abs() <= vmax);
                prop_assert!(a1.abs() <= accel * (1.0 + EPS) + 1e-6);
                prop_assert!((a1 - a0).abs() <= jerk * dt * (1.0 + 1e-6) + 1e-6, "jerk {} > {jerk}", (a1 - a0) / dt);
                (v0, a0) = (v1, a1);
            }
        }
    }

    #[test]
    fn whatever_arrives_the_output_is_finite_and_within_every_limit(
        msgs in prop::collection::vec(
            (
                prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1e300), -10.0..10.0f64],
                prop_oneof![Just(f64::NEG_INFINITY), Just(1e300), -50.0..50.0f64],
                -2_000_000_000i64..200_000_000,
                0..20u8,
            ),
            1..200,
        ),
    ) {
        let config = ShimConfig::default();
        let mut core = DriveCore::new(CoreConfig::from_config(&config));
        let mut t = 1_000_000_000u64;
        for (v_x, omega, offset, kind) in msgs {
            t += 10_000_000;
            let stamp = t.saturating_add_signed(offset);
            match kind {
                0 => core.on_estop(&EmergencyStop { stamp_ns: stamp, engage: 1, source: 0 }),
                1 => core.on_estop(&EmergencyStop { stamp_ns: stamp, engage: 0, source: 0 }),
                _ => {
                    let _ = core.on_command(&VelocityCommand { stamp_ns: stamp, seq: 0, v_x, v_y: 0.0, omega }, t);
                }
            }
            let out = core.step(t);
            let s = out.state;
            prop_assert!(s.v_x.is_finite() && s.omega.is_finite());
            prop_assert!(out.wheels.left.is_finite() && out.wheels.right.is_finite());
            prop_assert!(out.wheels.max_abs() <= config.limits.max_wheel_speed * (1.0 + EPS));
            prop_assert!(s.v_x.abs() <= config.limits.max_linear_velocity);
            prop_assert!(s.omega.abs() <= config.limits.max_angular_velocity);
        }
    }
}
