//! The control core driven with synthetic time, like ros2_controllers' diff_drive_controller
//! tests: every timing is exact and deterministic.

use driver_shim::config::ShimConfig;
use driver_shim::{CoreConfig, DriveCore, Rejection};
use interfaces::msg::{DriveState, EmergencyStop, VelocityCommand, drive_flags};

const MS: u64 = 1_000_000;
const PERIOD: u64 = 10 * MS;
/// Simulated time starts at 1 s (0 means "unset").
const T0: u64 = 1_000_000_000;

fn core() -> DriveCore {
    DriveCore::new(CoreConfig::from_config(&ShimConfig::default()))
}

fn cmd(stamp_ns: u64, v_x: f64, omega: f64) -> VelocityCommand {
    VelocityCommand { stamp_ns, seq: 0, v_x, v_y: 0.0, omega }
}

fn engage(on: bool) -> EmergencyStop {
    EmergencyStop { stamp_ns: 0, engage: u32::from(on), source: 1 }
}

/// Runs cycles from `from` (inclusive) to `to` (exclusive), re-sending `v` each cycle stamped one
/// period earlier (as a planner running in lockstep would), and returns the states.
fn drive(c: &mut DriveCore, from: u64, to: u64, v: f64, omega: f64) -> Vec<DriveState> {
    let mut out = Vec::new();
    let mut t = from;
    while t < to {
        c.on_command(&cmd(t - PERIOD, v, omega), t).unwrap();
        out.push(c.step(t).state);
        t += PERIOD;
    }
    out
}

fn has(s: &DriveState, flag: u32) -> bool {
    s.flags & flag != 0
}

#[test]
fn without_any_command_the_wheels_stay_still_and_the_watchdog_is_tripped() {
    let mut c = core();
    let s = c.step(T0).state;
    assert_eq!((s.left_rad_s, s.right_rad_s, s.v_x, s.omega), (0.0, 0.0, 0.0, 0.0));
    assert!(has(&s, drive_flags::WATCHDOG_TRIPPED));
    assert_eq!(s.command_age_ns, u64::MAX);
    assert_eq!(s.cycle, 1);
}

#[test]
fn a_command_is_applied_from_the_first_cycle_strictly_later_than_its_stamp() {
    let mut c = core();
    c.step(T0 - PERIOD);
    // Stamped exactly at the cycle time: held.
    c.on_command(&cmd(T0, 0.1, 0.0), T0).unwrap();
    let s = c.step(T0).state;
    assert_eq!(s.v_x, 0.0);
    assert!(has(&s, drive_flags::WATCHDOG_TRIPPED));
    // One period later it acts (limited by the acceleration: 1 m/s^2 * 10 ms).
    let s = c.step(T0 + PERIOD).state;
    assert!((s.v_x - 0.01).abs() < 1e-12, "{s:?}");
    assert!(!has(&s, drive_flags::WATCHDOG_TRIPPED));
    assert_eq!(s.command_age_ns, PERIOD);
}

#[test]
fn the_outcome_does_not_depend_on_whether_a_command_arrives_in_its_own_cycle_or_the_next() {
    // The planner computes a command at every t; the shim sees it either in the cycle at t
    // (planner ran first) or in the cycle at t + period (shim ran first). Both must agree.
    let run = |early: bool| {
        let mut c = core();
        let mut states = Vec::new();
        for k in 0..60u64 {
            let t = T0 + k * PERIOD;
            let v = 0.01 * k as f64;
            if early {
                c.on_command(&cmd(t, v, -0.5 * v), t).unwrap();
            } else if k > 0 {
                let prev = T0 + (k - 1) * PERIOD;
                let pv = 0.01 * (k - 1) as f64;
                c.on_command(&cmd(prev, pv, -0.5 * pv), t).unwrap();
            }
            states.push(c.step(t).state);
        }
        states
    };
    assert_eq!(run(true), run(false));
}

#[test]
fn body_velocity_becomes_wheel_speeds_through_the_kinematics() {
    let mut c = core();
    let s = drive(&mut c, T0, T0 + 2_000 * MS, 0.35, 1.0);
    let last = s.last().unwrap();
    assert!((last.v_x - 0.35).abs() < 1e-12 && (last.omega - 1.0).abs() < 1e-12, "{last:?}");
    // left = (v - omega b / 2) / r, right = (v + omega b / 2) / r
    assert!((last.left_rad_s - (0.35 - 0.115) / 0.035).abs() < 1e-9, "{last:?}");
    assert!((last.right_rad_s - (0.35 + 0.115) / 0.035).abs() < 1e-9, "{last:?}");
    assert!(!has(last, drive_flags::LIMITING), "steady state within limits is not limited");
    assert!(has(&s[0], drive_flags::LIMITING), "the ramp is limiting");
}

#[test]
fn velocities_are_clamped_to_the_configured_limits() {
    let mut c = core();
    let s = drive(&mut c, T0, T0 + 3_000 * MS, 2.0, 0.0);
    assert_eq!(s.last().unwrap().v_x, 0.5);
    assert!(has(s.last().unwrap(), drive_flags::LIMITING));
    let mut c = core();
    // Pure rotation: the wheel limit (20 rad/s -> 6.09 rad/s of yaw) is not reached at 2 rad/s.
    let s = drive(&mut c, T0, T0 + 3_000 * MS, 0.0, -9.0);
    assert_eq!(s.last().unwrap().omega, -2.0);
}

#[test]
fn linear_and_angular_acceleration_are_limited() {
    let mut c = core();
    // 1.5 rad/s keeps the faster wheel below 20 rad/s, so only the ramps limit.
    let s = drive(&mut c, T0, T0 + 1_000 * MS, 0.5, 1.5);
    let mut prev = (0.0, 0.0);
    for st in &s {
        let a = (st.v_x - prev.0) / 0.01;
        let alpha = (st.omega - prev.1) / 0.01;
        assert!(a <= 1.0 + 1e-9, "linear acceleration {a}");
        assert!(alpha <= 3.0 + 1e-9, "angular acceleration {alpha}");
        prev = (st.v_x, st.omega);
    }
    // 0.5 m/s at 1 m/s^2 and 1.5 rad/s at 3 rad/s^2: both reached after 50 cycles.
    assert!((s[48].v_x - 0.49).abs() < 1e-9 && s[49].v_x == 0.5, "{} {}", s[48].v_x, s[49].v_x);
    assert!((s[48].omega - 1.47).abs() < 1e-9 && s[49].omega == 1.5, "{} {}", s[48].omega, s[49].omega);
}

#[test]
fn deceleration_has_its_own_limit() {
    let mut c = core();
    drive(&mut c, T0, T0 + 1_000 * MS, 0.5, 0.0);
    let s = drive(&mut c, T0 + 1_000 * MS, T0 + 1_100 * MS, 0.0, 0.0);
    assert!((s[0].v_x - 0.485).abs() < 1e-12, "1.5 m/s^2 * 10 ms: {}", s[0].v_x);
}

#[test]
fn jerk_is_limited_when_configured() {
    let mut config = ShimConfig::default();
    config.limits.max_linear_jerk = Some(10.0);
    let mut c = DriveCore::new(CoreConfig::from_config(&config));
    let s = drive(&mut c, T0, T0 + 2_000 * MS, 0.5, 0.0);
    let (mut v0, mut a0) = (0.0, 0.0);
    for st in &s {
        let a = (st.v_x - v0) / 0.01;
        assert!((a - a0).abs() <= 10.0 * 0.01 + 1e-9, "jerk {}", (a - a0) / 0.01);
        assert!(st.v_x <= 0.5);
        (v0, a0) = (st.v_x, a);
    }
    assert_eq!(s.last().unwrap().v_x, 0.5);
}

#[test]
fn saturation_scales_both_wheels_and_keeps_the_commanded_curvature() {
    let mut config = ShimConfig::default();
    config.limits.max_angular_velocity = 10.0;
    config.limits.max_angular_acceleration = 50.0;
    let mut c = DriveCore::new(CoreConfig::from_config(&config));
    // v 0.4, omega 4: right wheel (0.4 + 0.46) / 0.035 = 24.6 rad/s > 20.
    let s = drive(&mut c, T0, T0 + 3_000 * MS, 0.4, 4.0);
    let last = s.last().unwrap();
    assert!((last.right_rad_s - 20.0).abs() < 1e-9, "{last:?}");
    assert!((last.omega / last.v_x - 10.0).abs() < 1e-9, "curvature {}", last.omega / last.v_x);
    assert!(has(last, drive_flags::LIMITING));
    for st in &s {
        assert!(st.left_rad_s.abs().max(st.right_rad_s.abs()) <= 20.0 + 1e-9, "{st:?}");
    }
}

#[test]
fn the_watchdog_brakes_to_zero_within_the_deceleration_limit_after_the_timeout() {
    let mut c = core();
    // The last cycle of `drive` runs at 990 ms with a command stamped one period earlier.
    let last_stamp = T0 + 980 * MS;
    drive(&mut c, T0, T0 + 1_000 * MS, 0.5, 1.0);
    // No command from here on. Still fresh up to and including age == timeout.
    let mut t = T0 + 1_000 * MS;
    let mut prev = c.applied();
    let mut tripped_at = None;
    let mut stopped_at = None;
    while t < T0 + 3_000 * MS {
        let s = c.step(t).state;
        let tripped = has(&s, drive_flags::WATCHDOG_TRIPPED);
        if t - last_stamp <= 500 * MS {
            assert!(!tripped, "tripped early at age {} ms", (t - last_stamp) / MS);
            assert_eq!(s.v_x, 0.5);
        } else {
            assert!(tripped, "not tripped at age {} ms", (t - last_stamp) / MS);
            tripped_at.get_or_insert(t);
            let decel = (prev.v - s.v_x) / 0.01;
            let ang = (prev.omega - s.omega) / 0.01;
            assert!(decel <= 1.5 + 1e-9 && ang <= 3.0 + 1e-9, "braking {decel} m/s^2, {ang} rad/s^2");
            if s.v_x == 0.0 && s.omega == 0.0 && stopped_at.is_none() {
                stopped_at = Some(t);
            }
        }
        prev = c.applied();
        assert_eq!(s.command_age_ns, t - last_stamp);
        t += PERIOD;
    }
    let tripped_at = tripped_at.unwrap();
    assert_eq!(tripped_at - last_stamp, 510 * MS, "first cycle past the timeout");
    // 0.5 m/s at 1.5 m/s^2 needs 1/3 s: 34 cycles, the first of them the tripping cycle.
    let stop = stopped_at.expect("stopped");
    assert!(stop - tripped_at <= 340 * MS, "stopped {} ms after tripping", (stop - tripped_at) / MS);
    assert_eq!(c.counters().watchdog_trips, 1);
}

#[test]
fn a_fresh_command_after_a_watchdog_stop_drives_again() {
    let mut c = core();
    drive(&mut c, T0, T0 + 500 * MS, 0.3, 0.0);
    for k in 0..100 {
        c.step(T0 + 500 * MS + k * PERIOD);
    }
    assert_eq!(c.applied().v, 0.0);
    let s = drive(&mut c, T0 + 1_500 * MS, T0 + 2_500 * MS, 0.3, 0.0);
    assert_eq!(s.last().unwrap().v_x, 0.3);
    assert!(!has(s.last().unwrap(), drive_flags::WATCHDOG_TRIPPED));
}

#[test]
fn non_finite_commands_are_rejected_and_counted() {
    let mut c = core();
    drive(&mut c, T0, T0 + 200 * MS, 0.2, 0.0);
    let t = T0 + 200 * MS;
    for bad in [
        cmd(t - 5 * MS, f64::NAN, 0.0),
        cmd(t - 5 * MS, 0.1, f64::INFINITY),
        cmd(t - 5 * MS, f64::NEG_INFINITY, 0.0),
        VelocityCommand { v_y: f64::NAN, ..cmd(t - 5 * MS, 0.1, 0.0) },
    ] {
        assert_eq!(c.on_command(&bad, t), Err(Rejection::NotFinite));
    }
    let s = c.step(t).state;
    assert_eq!(s.rejected_commands, 4);
    assert_eq!(c.counters().rejected_not_finite, 4);
    assert!(s.v_x.is_finite() && s.left_rad_s.is_finite() && s.right_rad_s.is_finite());
    assert!((s.v_x - 0.2).abs() < 1e-12, "the last good command stays in use: {s:?}");
}

#[test]
fn stale_future_and_repeated_commands_are_rejected_and_counted() {
    let mut c = core();
    let t = T0 + 1_000 * MS;
    c.step(t - PERIOD);
    assert!(matches!(c.on_command(&cmd(t - 501 * MS, 0.3, 0.0), t), Err(Rejection::Stale { .. })));
    assert!(matches!(c.on_command(&cmd(0, 0.3, 0.0), t), Err(Rejection::Stale { .. })));
    assert!(matches!(c.on_command(&cmd(t + 101 * MS, 0.3, 0.0), t), Err(Rejection::Future { .. })));
    // Within the limits: accepted (exactly at the timeout is still fresh).
    c.on_command(&cmd(t - 500 * MS, 0.3, 0.0), t).unwrap();
    assert!(matches!(c.on_command(&cmd(t - 500 * MS, 0.3, 0.0), t), Err(Rejection::OutOfOrder { .. })));
    assert!(matches!(c.on_command(&cmd(t - 600 * MS, 0.3, 0.0), t), Err(Rejection::Stale { .. })));
    let s = c.step(t).state;
    assert_eq!(s.rejected_commands, 5);
    let k = c.counters();
    assert_eq!((k.rejected_stale, k.rejected_future, k.rejected_out_of_order), (3, 1, 1));
    // The accepted one is exactly at the timeout: still fresh in this cycle, expired in the next.
    assert!((s.v_x - 0.01).abs() < 1e-12, "{s:?}");
    assert!(has(&c.step(t + PERIOD).state, drive_flags::WATCHDOG_TRIPPED));
}

#[test]
fn a_command_from_a_clock_that_stepped_back_does_not_freeze_the_watchdog() {
    let mut c = core();
    drive(&mut c, T0 + 10_000 * MS, T0 + 11_000 * MS, 0.4, 0.0);
    assert_eq!(c.applied().v, 0.4);
    // The wall clock steps back by 5 s: the command in use is now "from the future".
    let s = c.step(T0 + 6_000 * MS).state;
    assert!(has(&s, drive_flags::WATCHDOG_TRIPPED), "{s:?}");
    assert!(s.v_x < 0.4);
}

#[test]
fn a_clock_jump_forward_does_not_allow_a_velocity_jump() {
    let mut c = core();
    c.step(T0);
    c.on_command(&cmd(T0 + 3_600_000 * MS - PERIOD, 0.5, 0.0), T0 + 3_600_000 * MS).unwrap();
    let s = c.step(T0 + 3_600_000 * MS).state;
    // At most MAX_DT_PERIODS periods of acceleration.
    assert!(s.v_x <= 1.0 * 0.05 + 1e-12, "{}", s.v_x);
}

#[test]
fn the_estop_stops_at_once_and_latches_until_released() {
    let mut c = core();
    drive(&mut c, T0, T0 + 1_000 * MS, 0.5, 1.0);
    let t = T0 + 1_000 * MS;
    c.on_estop(&engage(true));
    c.on_command(&cmd(t - PERIOD, 0.5, 1.0), t).unwrap();
    let s = c.step(t).state;
    assert_eq!((s.v_x, s.omega, s.left_rad_s, s.right_rad_s), (0.0, 0.0, 0.0, 0.0), "no ramp: {s:?}");
    assert!(has(&s, drive_flags::ESTOP_LATCHED));
    // Commands keep coming; the latch holds.
    let s = drive(&mut c, t + PERIOD, t + 2_000 * MS, 0.5, 1.0);
    assert!(s.iter().all(|s| s.v_x == 0.0 && s.omega == 0.0 && has(s, drive_flags::ESTOP_LATCHED)));
    assert_eq!(c.counters().rejected(), 0, "ignored while latched, not rejected");
    // Released: the held commands are gone; the next fresh one drives again, ramped from zero.
    let t = t + 2_000 * MS;
    c.on_estop(&engage(false));
    let s = c.step(t).state;
    assert!(!has(&s, drive_flags::ESTOP_LATCHED));
    assert_eq!(s.v_x, 0.0);
    let s = drive(&mut c, t + PERIOD, t + 2 * PERIOD, 0.5, 0.0);
    assert!((s[0].v_x - 0.01).abs() < 1e-12, "{:?}", s[0]);
    assert_eq!(c.counters().estop_engagements, 1);
}

#[test]
fn an_estop_with_an_unknown_engage_value_engages() {
    let mut c = core();
    drive(&mut c, T0, T0 + 500 * MS, 0.3, 0.0);
    c.on_estop(&EmergencyStop { stamp_ns: 0, engage: 0xdead, source: 0 });
    assert!(c.estop_latched());
    assert_eq!(c.step(T0 + 500 * MS).state.v_x, 0.0);
}

#[test]
fn a_latched_estop_seen_at_start_up_keeps_the_base_still() {
    let mut c = core();
    c.on_estop(&engage(true));
    let s = drive(&mut c, T0, T0 + 500 * MS, 0.3, 0.0);
    assert!(s.iter().all(|s| s.v_x == 0.0 && has(s, drive_flags::ESTOP_LATCHED)));
}

#[test]
fn the_backend_health_is_reported_in_the_state() {
    let mut c = core();
    let out = c.step(T0);
    let s = out.with_backend(true, 3);
    assert!(has(&s, drive_flags::BACKEND_FAULT));
    assert_eq!(s.backend_failures, 3);
    let s = c.step(T0 + PERIOD).with_backend(false, 3);
    assert!(!has(&s, drive_flags::BACKEND_FAULT));
}

#[test]
fn an_inhibited_cycle_brakes_like_the_watchdog() {
    let mut c = core();
    drive(&mut c, T0, T0 + 1_000 * MS, 0.5, 0.0);
    let t = T0 + 1_000 * MS;
    c.on_command(&cmd(t - PERIOD, 0.5, 0.0), t).unwrap();
    c.inhibit();
    let s = c.step(t).state;
    assert!(has(&s, drive_flags::WATCHDOG_TRIPPED));
    assert!((s.v_x - 0.485).abs() < 1e-12, "{s:?}");
    // Only for that cycle.
    let s = drive(&mut c, t + PERIOD, t + 2 * PERIOD, 0.5, 0.0);
    assert!(!has(&s[0], drive_flags::WATCHDOG_TRIPPED));
}

#[test]
fn with_start_latched_the_base_waits_for_a_release() {
    let mut config = ShimConfig::default();
    config.estop.start_latched = true;
    let mut c = DriveCore::new(CoreConfig::from_config(&config));
    let s = drive(&mut c, T0, T0 + 300 * MS, 0.3, 0.0);
    assert!(s.iter().all(|s| s.v_x == 0.0 && has(s, drive_flags::ESTOP_LATCHED)));
    c.on_estop(&engage(false));
    let s = drive(&mut c, T0 + 300 * MS, T0 + 400 * MS, 0.3, 0.0);
    assert!(s.last().unwrap().v_x > 0.0);
}

#[test]
fn after_the_clock_steps_back_new_commands_are_accepted_again() {
    let mut c = core();
    drive(&mut c, T0 + 10_000 * MS, T0 + 11_000 * MS, 0.4, 0.0);
    // A restarted simulation (or a wall-clock correction) starts over at T0.
    let s = drive(&mut c, T0, T0 + 1_000 * MS, 0.2, 0.0);
    assert_eq!(c.counters().rejected(), 0, "not out of order: {:?}", c.counters());
    assert_eq!(c.counters().clock_steps_back, 1);
    assert_eq!(s.last().unwrap().v_x, 0.2);
}

#[test]
fn a_command_conflict_brakes_to_a_stop_counts_the_commands_and_needs_a_fresh_one_after() {
    let mut c = core();
    let states = drive(&mut c, T0, T0 + 2000 * MS, 0.4, 0.0);
    assert!((states.last().unwrap().v_x - 0.4).abs() < 1e-9, "cruising first");
    c.set_command_conflict(true);
    assert_eq!(c.counters().command_conflicts, 1);
    // Both planners keep sending: checked, counted, not used; the base brakes at the limits.
    let mut t = T0 + 2000 * MS;
    let mut last = states[states.len() - 1];
    for k in 0..200u64 {
        let v = if k % 2 == 0 { 0.44 } else { 0.0 };
        assert_eq!(c.on_command(&cmd(t - PERIOD, v, 0.0), t), Ok(()));
        let s = c.step(t).state;
        assert!(has(&s, drive_flags::COMMAND_CONFLICT), "{s:?}");
        assert!(s.v_x <= last.v_x + 1e-12, "never speeds up: {s:?} after {last:?}");
        last = s;
        t += PERIOD;
    }
    assert_eq!((last.v_x, last.omega), (0.0, 0.0), "stopped within 2 s");
    assert_eq!(c.counters().ignored_while_conflicting, 200);
    // A bad command is still a counted rejection.
    let before = c.counters().rejected();
    assert!(c.on_command(&cmd(t - PERIOD, f64::NAN, 0.0), t).is_err());
    assert_eq!(c.counters().rejected(), before + 1);
    // One publisher left: the next fresh command drives again (no latch).
    c.set_command_conflict(false);
    let s = c.step(t).state;
    assert!(!has(&s, drive_flags::COMMAND_CONFLICT) && s.v_x == 0.0, "{s:?}");
    let states = drive(&mut c, t + PERIOD, t + 1000 * MS, 0.3, 0.0);
    assert!(states.last().unwrap().v_x > 0.25, "{:?}", states.last());
    assert_eq!(c.counters().command_conflicts, 1);
}

#[test]
fn a_motor_fault_stops_at_once_and_latches_through_an_estop_release() {
    use interfaces::msg::DriveFault;
    let mut c = core();
    let states = drive(&mut c, T0, T0 + 500 * MS, 0.3, 0.0);
    assert!(states.last().unwrap().v_x > 0.2);
    c.latch_fault(DriveFault::TrackingError);
    // A second cause does not replace the first.
    c.latch_fault(DriveFault::FeedbackLost);
    let t = T0 + 500 * MS;
    c.on_command(&cmd(t - PERIOD, 0.3, 0.0), t).unwrap();
    let s = c.step(t).state;
    assert_eq!((s.left_rad_s, s.right_rad_s, s.v_x), (0.0, 0.0, 0.0), "zero at once, no ramp");
    assert!(has(&s, drive_flags::FAULT));
    assert_eq!(DriveFault::from_code(s.fault), Some(DriveFault::TrackingError));
    assert_eq!(c.counters().ignored_while_faulted, 1);
    // An e-stop and its release do not clear a motor fault.
    c.on_estop(&engage(true));
    c.on_estop(&engage(false));
    let after = drive(&mut c, t + PERIOD, t + 300 * MS, 0.3, 0.0);
    assert!(after.iter().all(|s| s.v_x == 0.0 && has(s, drive_flags::FAULT) && s.fault == 2), "{after:?}");
}
