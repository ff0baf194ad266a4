//! Fault injection with the three real daemons on the wall clock (`sim-feeder serve` on the
//! bundled Sector world, planner-service with its known map, driver-shim with the simulator back
//! end): SIGKILL of each daemon while the robot drives, and a restart.
//!
//! Timing bounds are on the daemons' own stamps (the shim's `command_age_ns`, the planner's status
//! stamps), never on the test's sleeps, and generous: the machine is shared.

use std::time::{Duration, Instant};

use interfaces::msg::{PlannerState, StatusReason};
use pgap_tests::fault::{CMD_TIMEOUT_S, GOAL, Role, Stack, UP, WORST_BRAKING_S, watchdog_tripped};

/// Slack on top of timeout + braking for the cycle granularity and a busy machine [s].
const SLACK_S: f64 = 0.5;

fn assert_clean(s: &Stack) {
    let collisions = s.collisions();
    assert!(collisions.is_empty(), "collisions: {collisions:?}");
    let panics = s.panics();
    assert!(panics.is_empty(), "panics: {panics:?}");
    let clearance = s.min_clearance();
    assert!(clearance > 0.0, "the bumper touched an obstacle in odometry (ground truth): {clearance}");
    eprintln!("min clearance over the run: {clearance:.3} m");
}

/// Starts the stack, sends the Sector 0 goal and waits until the robot drives at some speed.
fn driving(tag: &str) -> (Stack, u64) {
    let mut s = Stack::new(tag);
    s.start_all();
    let id = s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot did not start driving; planner log:\n{}", s.log_text(Role::Planner));
    let fast = s.pump_until(UP, |s| s.drive().is_some_and(|d| d.v_x > 0.15));
    assert!(fast, "the robot never drove faster than 0.15 m/s: {:?}", s.drive());
    (s, id)
}

#[test]
fn kill9_of_the_planner_the_shim_watchdog_stops_the_base_and_a_restarted_planner_navigates_again() {
    let (mut s, first_goal) = driving("fkplan");
    let moving = s.drive().unwrap();
    let killed = Instant::now();
    s.kill9(Role::Planner);
    assert!(s.wait_base_at_rest(Duration::from_secs(20)), "the base did not come to rest: {:?}", s.odom());
    s.pump(Duration::from_millis(300));

    // The shim stopped on its own: watchdog tripped, within the command timeout plus braking.
    let stop = s.watchdog_stop_after(killed).expect("a drive state at rest after the kill");
    let after_s = stop.command_age_ns as f64 * 1e-9;
    eprintln!(
        "driving at v={:.2} m/s omega={:.2} rad/s; at rest {:.3} s after the last command (bound {:.3} s)",
        moving.v_x,
        moving.omega,
        after_s,
        CMD_TIMEOUT_S + WORST_BRAKING_S + SLACK_S
    );
    assert!(watchdog_tripped(&stop), "at rest without the watchdog: {stop:?}");
    assert!(after_s <= CMD_TIMEOUT_S + WORST_BRAKING_S + SLACK_S, "stopped {after_s} s after the last command");
    // It stays at rest: commands have no history, a restarted planner starts idle.
    let restarted = Instant::now();
    let generation = s.restart(Role::Planner);
    s.wait_up(Role::Planner, generation);
    let log = s.log_of(Role::Planner, generation);
    assert!(log.contains("removed resources of dead processes"), "no dead-node cleanup logged:\n{log}");
    s.pump(Duration::from_millis(500));
    let st = s.status().unwrap();
    assert_eq!((st.planner_state(), st.goal_id), (Some(PlannerState::Idle), 0), "{st:?}");
    for (t, d) in &s.logs.drive {
        if *t >= restarted {
            assert!(d.v_x == 0.0 && d.omega == 0.0, "moved without a goal after the restart: {d:?}");
        }
    }

    // A new goal id: navigation resumes.
    let id = s.send_goal(GOAL.0, GOAL.1);
    assert_ne!(id, first_goal);
    assert!(s.drive_on(UP), "no navigation after the restart; log:\n{}", s.log_text(Role::Planner));
    assert!(s.pump_until(UP, |s| s.drive().is_some_and(|d| d.v_x > 0.05)), "the shim does not drive again");
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died");
    }
    assert_clean(&s);
}

#[test]
fn kill9_of_the_simulator_makes_the_planner_stop_as_sensor_stale_until_it_is_back() {
    let (mut s, goal) = driving("fksim");
    let last_odom = s.odom().unwrap().stamp_ns;
    let killed = Instant::now();
    s.kill9(Role::Sim);
    let stale = s.pump_until(Duration::from_secs(20), |s| {
        s.status().is_some_and(|st| st.planner_state() == Some(PlannerState::SensorStale))
    });
    assert!(stale, "the planner never reported sensor_stale: {:?}", s.status());
    let first = s
        .logs
        .status
        .iter()
        .find(|(t, st)| *t >= killed && st.planner_state() == Some(PlannerState::SensorStale))
        .map(|(_, st)| *st)
        .unwrap();
    let reason = first.status_reason().unwrap();
    assert!(matches!(reason, StatusReason::ScanStale | StatusReason::OdometryStale), "{first:?}");
    assert_eq!(first.goal_id, goal, "the goal is kept while the sensors are stale");
    let detect_s = first.stamp_ns.saturating_sub(last_odom) as f64 * 1e-9;
    eprintln!("sensor_stale ({}) {detect_s:.3} s after the last odometry (max age 0.3 s)", reason.name());
    assert!(detect_s < 0.3 + 2.0, "stale detected only after {detect_s} s");

    // While stale, every command is zero and the shim brings the base to rest.
    s.pump(Duration::from_millis(1500));
    let mut zero = 0;
    for (_, c) in &s.logs.cmd {
        if c.stamp_ns >= first.stamp_ns {
            assert_eq!((c.v_x, c.v_y, c.omega), (0.0, 0.0, 0.0), "a command while stale: {c:?}");
            zero += 1;
        }
    }
    assert!(zero >= 10, "only {zero} commands while stale");
    for (t, st) in &s.logs.status {
        if *t > killed && st.stamp_ns >= first.stamp_ns {
            assert_eq!(st.planner_state(), Some(PlannerState::SensorStale), "{st:?}");
        }
    }
    assert!(s.pump_until(Duration::from_secs(10), |s| { s.drive().is_some_and(|d| d.v_x == 0.0 && d.omega == 0.0) }));

    // The simulator is back (where the base stood): navigation resumes by itself.
    let generation = s.restart(Role::Sim);
    s.wait_up(Role::Sim, generation);
    let resumed = s.pump_until(UP, |s| {
        s.status().is_some_and(|st| st.planner_state() == Some(PlannerState::Navigating) && st.goal_id == goal)
            && s.moving()
    });
    assert!(
        resumed,
        "no navigation after the simulator restart: {:?}; log:\n{}",
        s.status(),
        s.log_text(Role::Planner)
    );
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died");
    }
    assert_clean(&s);
}

#[test]
fn kill9_and_restart_of_the_driver_shim_leaves_no_stale_resources_and_the_base_obeys_again() {
    let (mut s, goal) = driving("fkshim");
    s.kill9(Role::Shim);
    // The simulated motor controller zeroes the wheels 0.5 s after the last wheel command (as an
    // ODrive's own watchdog would).
    assert!(s.wait_base_at_rest(Duration::from_secs(20)), "the base did not stop without its shim: {:?}", s.odom());
    let generation = s.restart(Role::Shim);
    s.wait_up(Role::Shim, generation);
    let log = s.log_of(Role::Shim, generation);
    assert!(log.contains("removed resources of dead processes"), "no dead-node cleanup logged:\n{log}");
    let errors: Vec<&str> = log.lines().filter(|l| l.contains("ERROR") || l.contains("error:")).collect();
    assert!(errors.is_empty(), "the restarted shim reports errors: {errors:?}\n{log}");
    // The base obeys the planner again.
    let obeys = s.pump_until(UP, |s| s.drive().is_some_and(|d| d.v_x > 0.05 && d.cycle < 100_000) && s.moving());
    assert!(obeys, "the base does not drive after the shim restart: {:?} {:?}", s.drive(), s.odom());
    let st = s.status().unwrap();
    assert_eq!(st.goal_id, goal);
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died");
    }
    assert_clean(&s);
}
