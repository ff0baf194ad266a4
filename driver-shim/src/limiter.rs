//! Velocity, acceleration and jerk limiting of one velocity component (linear or angular), in
//! the manner of ros2_controllers' speed limiter but with a separate deceleration limit and a
//! jerk limit that never overshoots its target.
//!
//! Per step of `dt` seconds, in this order of priority (a later rule never breaks an earlier):
//! 1. the output velocity stays within `±max_velocity`;
//! 2. the change of velocity stays within the acceleration bound: `max_deceleration` while the
//!    speed magnitude shrinks, `max_acceleration` while it grows (a step that crosses zero brakes
//!    at the deceleration limit down to zero and accelerates from there);
//! 3. the change of acceleration stays within `max_jerk * dt`, and the acceleration towards the
//!    target is no more than can still be ramped back to zero, at the jerk limit, by the time the
//!    target is reached: a jerk-limited ramp lands on its target instead of oscillating around
//!    it. Rule 3 gives way to rule 2 only when the acceleration bound itself changes (at a change
//!    of direction with `max_acceleration != max_deceleration`).

/// Limits of one velocity component. Construct from validated configuration: every field must
/// be positive and not NaN; only `max_jerk` may be infinite (no jerk limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits {
    /// Largest speed magnitude [m/s or rad/s].
    pub max_velocity: f64,
    /// Largest rate of change while the speed magnitude grows [m/s^2 or rad/s^2].
    pub max_acceleration: f64,
    /// Largest rate of change while the speed magnitude shrinks [m/s^2 or rad/s^2].
    pub max_deceleration: f64,
    /// Largest rate of change of the acceleration [m/s^3 or rad/s^3]; infinite for none.
    pub max_jerk: f64,
}

/// Stateful limiter of one velocity component: remembers the last output velocity and the last
/// acceleration (for the jerk limit).
#[derive(Debug, Clone, Copy)]
pub struct SpeedLimiter {
    limits: AxisLimits,
    velocity: f64,
    acceleration: f64,
    before: f64,
}

/// The acceleration (or deceleration) at rest in relative terms: below this the limiter calls a
/// value "reached" rather than "limited" (rounding of `v + (t - v) / dt * dt`).
const REACHED_EPS: f64 = 1e-12;

impl SpeedLimiter {
    /// A limiter at rest.
    pub fn new(limits: AxisLimits) -> Self {
        Self { limits, velocity: 0.0, acceleration: 0.0, before: 0.0 }
    }

    /// The limits in use.
    pub fn limits(&self) -> &AxisLimits {
        &self.limits
    }

    /// Last output velocity.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }

    /// Acceleration of the last step.
    pub fn acceleration(&self) -> f64 {
        self.acceleration
    }

    /// Forgets the motion: velocity and acceleration zero (the base was stopped without limits,
    /// by the emergency stop).
    pub fn reset(&mut self) {
        *self = Self::new(self.limits);
    }

    /// Moves the output velocity towards `target` for a step of `dt` seconds and returns the new
    /// velocity and whether a limit changed it. A `dt` that is not positive (time stood still or
    /// went backwards) holds the velocity.
    pub fn step(&mut self, target: f64, dt: f64) -> (f64, bool) {
        self.before = self.velocity;
        // NaN targets are rejected upstream; map one to a stop anyway rather than poison the state.
        let target = if target.is_nan() { 0.0 } else { target };
        // Also catches a NaN dt.
        if dt.is_nan() || dt <= 0.0 {
            self.acceleration = 0.0;
            return (self.velocity, target != self.velocity);
        }
        let l = self.limits;
        let v = self.velocity;
        let goal = target.clamp(-l.max_velocity, l.max_velocity);
        let (a_lo, a_hi) = self.acceleration_bounds(dt);
        let ideal = (goal - v) / dt;
        let mut a = ideal.clamp(a_lo, a_hi);
        if l.max_jerk.is_finite() {
            let delta = l.max_jerk * dt;
            let dv = goal - v;
            if dv > 0.0 {
                a = a.min(ramp_acceleration(dv, delta, dt));
            } else if dv < 0.0 {
                a = a.max(-ramp_acceleration(-dv, delta, dt));
            }
            // Stay on a profile that can still stop at the velocity limits.
            a = a.min(ramp_acceleration(l.max_velocity - v, delta, dt));
            a = a.max(-ramp_acceleration(l.max_velocity + v, delta, dt));
            a = a.clamp(self.acceleration - delta, self.acceleration + delta).clamp(a_lo, a_hi);
        }
        let reached = a == ideal;
        let out = if reached { goal } else { (v + a * dt).clamp(-l.max_velocity, l.max_velocity) };
        self.velocity = out;
        self.acceleration = (out - v) / dt;
        let limited = goal != target || (!reached && (out - goal).abs() > REACHED_EPS * (1.0 + goal.abs()));
        (out, limited)
    }

    /// Replaces the output of the last [`step`](Self::step) by `velocity` (the wheel-speed
    /// saturation scaled it), so that the next step starts from what was really applied.
    pub fn override_last(&mut self, velocity: f64, dt: f64) {
        self.velocity = velocity;
        self.acceleration = if dt > 0.0 { (velocity - self.before) / dt } else { 0.0 };
    }

    /// Range of accelerations allowed this step by the acceleration and deceleration limits.
    fn acceleration_bounds(&self, dt: f64) -> (f64, f64) {
        let l = &self.limits;
        let v = self.velocity;
        // Towards +: speeding up if v >= 0, else braking down to zero first.
        let a_hi =
            if v >= 0.0 { l.max_acceleration } else { crossing_bound(-v, l.max_deceleration, l.max_acceleration, dt) };
        let a_lo =
            if v <= 0.0 { -l.max_acceleration } else { -crossing_bound(v, l.max_deceleration, l.max_acceleration, dt) };
        (a_lo, a_hi)
    }
}

/// Largest mean acceleration over `dt` for a speed `speed > 0` that brakes at `decel` to zero and
/// then speeds up at `accel` in the other direction.
fn crossing_bound(speed: f64, decel: f64, accel: f64, dt: f64) -> f64 {
    let t_zero = speed / decel;
    if t_zero >= dt { decel } else { (speed + accel * (dt - t_zero)) / dt }
}

/// Largest acceleration `a >= 0` towards a target `dv >= 0` away such that stepping at `a` and
/// then lowering the acceleration by `delta` per step of `dt` down to zero gains at most `dv`:
/// `a * dt + dt * sum_{i >= 1} max(a - i * delta, 0) <= dv`. The gain is continuous and increasing
/// in `a`, so bisection finds it; 64 halvings reach the resolution of f64.
fn ramp_acceleration(dv: f64, delta: f64, dt: f64) -> f64 {
    if dv.is_nan() || dv <= 0.0 {
        return 0.0;
    }
    let gain = |a: f64| {
        // Number of later steps with a positive acceleration: i * delta < a.
        let n = ((a / delta).ceil() - 1.0).max(0.0);
        a * dt + dt * (n * a - delta * n * (n + 1.0) * 0.5)
    };
    let (mut lo, mut hi) = (0.0, dv / dt);
    if gain(hi) <= dv {
        return hi;
    }
    for _ in 0..64 {
        let mid = 0.5 * (lo + hi);
        if gain(mid) <= dv {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    fn limits(jerk: f64) -> AxisLimits {
        AxisLimits { max_velocity: 0.5, max_acceleration: 1.0, max_deceleration: 1.5, max_jerk: jerk }
    }

    fn run(l: &mut SpeedLimiter, target: f64, steps: usize) -> Vec<f64> {
        (0..steps).map(|_| l.step(target, DT).0).collect()
    }

    #[test]
    fn velocity_is_clamped_to_the_limit() {
        let mut l = SpeedLimiter::new(limits(f64::INFINITY));
        let out = run(&mut l, 3.0, 200);
        assert_eq!(*out.last().unwrap(), 0.5);
        assert!(out.iter().all(|v| *v <= 0.5));
        let (_, limited) = l.step(3.0, DT);
        assert!(limited, "a clamped command is reported as limited");
        let (v, limited) = l.step(0.5, DT);
        assert_eq!((v, limited), (0.5, false));
    }

    #[test]
    fn acceleration_ramps_at_the_limit() {
        let mut l = SpeedLimiter::new(limits(f64::INFINITY));
        let (v, limited) = l.step(0.5, DT);
        assert!((v - 0.01).abs() < 1e-12 && limited, "{v}");
        let out = run(&mut l, 0.5, 60);
        // 0.5 m/s at 1 m/s^2 takes 0.5 s = 50 steps.
        assert!((out[48] - 0.5).abs() < 1e-9, "{}", out[48]);
        assert!((out[47] - 0.49).abs() < 1e-9, "{}", out[47]);
    }

    #[test]
    fn deceleration_uses_its_own_limit() {
        let mut l = SpeedLimiter::new(limits(f64::INFINITY));
        run(&mut l, 0.5, 100);
        let (v, _) = l.step(0.0, DT);
        assert!((v - 0.485).abs() < 1e-12, "{v}");
        // 0.5 m/s at 1.5 m/s^2 stops in 1/3 s: 34 steps.
        let out = run(&mut l, 0.0, 40);
        let stopped = out.iter().position(|v| *v == 0.0).unwrap();
        assert_eq!(stopped, 32, "{out:?}");
    }

    #[test]
    fn reversing_brakes_at_the_deceleration_limit_then_accelerates() {
        let mut l = SpeedLimiter::new(limits(f64::INFINITY));
        l.velocity = 0.006;
        // Zero is reached after 0.006 / 1.5 s; the rest of the step accelerates at 1.0 m/s^2.
        let (out, limited) = l.step(-0.5, DT);
        let t0 = 0.006 / 1.5;
        assert!((out + 1.0 * (DT - t0)).abs() < 1e-12, "{out}");
        assert!(limited);
        let (next, _) = l.step(-0.5, DT);
        assert!((next - out + 0.01).abs() < 1e-12, "then plain acceleration: {next}");
    }

    #[test]
    fn jerk_limit_bounds_the_change_of_acceleration_and_lands_on_the_target() {
        let jerk = 10.0;
        let mut l = SpeedLimiter::new(AxisLimits { max_deceleration: 1.0, ..limits(jerk) });
        let mut prev_a = 0.0;
        let mut prev_v = 0.0;
        for i in 0..300 {
            let (v, _) = l.step(0.3, DT);
            let a = (v - prev_v) / DT;
            assert!((a - prev_a).abs() <= jerk * DT + 1e-9, "step {i}: a {prev_a} -> {a}");
            assert!(a.abs() <= 1.0 + 1e-9, "step {i}: a = {a}");
            assert!(v <= 0.3 + 1e-12, "step {i}: overshoot to {v}");
            prev_a = a;
            prev_v = v;
        }
        assert!((prev_v - 0.3).abs() < 1e-9, "settled at {prev_v}");
        assert!(prev_a.abs() < 1e-9);
    }

    #[test]
    fn a_step_without_elapsed_time_holds_the_velocity() {
        let mut l = SpeedLimiter::new(limits(f64::INFINITY));
        run(&mut l, 0.2, 50);
        let before = l.velocity();
        assert_eq!(l.step(0.5, 0.0).0, before);
        assert_eq!(l.step(0.5, -1.0).0, before);
    }

    #[test]
    fn ramp_acceleration_never_overshoots() {
        for (dv, delta) in [(0.3, 0.1), (1e-6, 0.1), (5.0, 0.001), (0.01, 10.0)] {
            let a = ramp_acceleration(dv, delta, DT);
            let n = ((a / delta).ceil() - 1.0).max(0.0);
            let gain = a * DT + DT * (n * a - delta * n * (n + 1.0) * 0.5);
            assert!(gain <= dv * (1.0 + 1e-12), "dv {dv}: gain {gain}");
            assert!(a > 0.0);
        }
        assert_eq!(ramp_acceleration(0.0, 0.1, DT), 0.0);
        assert_eq!(ramp_acceleration(-1.0, 0.1, DT), 0.0);
    }
}
