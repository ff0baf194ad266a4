//! Bad-input campaign against the three real daemons on the wall clock: while the robot drives
//! through the Sector world, this test publishes malformed messages on every topic of the domain
//! (next to the real publishers). Every daemon must keep running and publishing, count each
//! rejection (`PlannerStatus.rejected_*`, `DriveState.rejected_commands`, the simulator's command
//! counters), keep the robot within its limits and off the walls, and exit cleanly at the end
//! without a single panic.
//!
//! Each bad message is sent alone and repeated until the counter moves (a subscriber buffer of 4
//! may lose a sample when a daemon is descheduled), so each kind of defect is shown to be counted.

use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, Publisher, topics};
use pgap_tests::fault::{GOAL, Role, Stack, UP};

const S: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

/// A well-formed 360-beam scan stamped now, 3 m all round.
fn good_scan() -> LaserScan {
    pgap_tests::ring_scan(wall_now_ns(), 1, 3.0)
}

struct Injector {
    scan: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    goal: Publisher<NavGoal>,
    cmd: Publisher<VelocityCommand>,
    estop: Publisher<EmergencyStop>,
    wheel: Publisher<WheelCommand>,
    status: Publisher<PlannerStatus>,
    trajectory: Publisher<Trajectory>,
    drive: Publisher<DriveState>,
    clock: Publisher<SimClock>,
    _ipc: Ipc,
}

impl Injector {
    fn new(s: &Stack) -> Self {
        let ipc = Ipc::open(s.domain(), "bad-publisher").unwrap();
        Self {
            scan: ipc.publisher(&topics::SCAN).unwrap(),
            odom: ipc.publisher(&topics::ODOM).unwrap(),
            goal: ipc.publisher(&topics::GOAL).unwrap(),
            cmd: ipc.publisher(&topics::CMD_VEL).unwrap(),
            estop: ipc.publisher(&topics::ESTOP).unwrap(),
            wheel: ipc.publisher(&topics::WHEEL_CMD).unwrap(),
            status: ipc.publisher(&topics::PLANNER_STATUS).unwrap(),
            trajectory: ipc.publisher(&topics::TRAJECTORY).unwrap(),
            drive: ipc.publisher(&topics::DRIVE_STATE).unwrap(),
            clock: ipc.publisher(&topics::SIM_CLOCK).unwrap(),
            _ipc: ipc,
        }
    }
}

/// Sends with `send` (again every second, at most 10 times) until `counter` exceeds its value
/// before the first send; returns how often it was sent.
fn counted(s: &mut Stack, what: &str, counter: fn(&Stack) -> u64, mut send: impl FnMut(&Stack)) -> u32 {
    s.pump(Duration::from_millis(60));
    let before = counter(s);
    for attempt in 1..=10 {
        send(s);
        if s.pump_until(Duration::from_secs(1), |s| counter(s) > before) {
            return attempt;
        }
    }
    panic!("{what}: never counted as rejected (counter stays {before})");
}

fn rejected_scans(s: &Stack) -> u64 {
    s.status().map_or(0, |st| st.rejected_scans)
}
fn rejected_odometry(s: &Stack) -> u64 {
    s.status().map_or(0, |st| st.rejected_odometry)
}
fn rejected_goals(s: &Stack) -> u64 {
    s.status().map_or(0, |st| st.rejected_goals)
}
fn rejected_commands(s: &Stack) -> u64 {
    s.drive().map_or(0, |d| d.rejected_commands)
}

#[test]
fn malformed_messages_on_every_topic_are_rejected_counted_and_survived() {
    let mut s = Stack::new("badin");
    s.start_all();
    let inj = Injector::new(&s);
    s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot did not start driving");
    let start = s.status().unwrap();
    let start_drive = s.drive().unwrap();

    // --- pgap/scan: whole-message defects are rejected and counted ---------------------------
    type Mutate = fn(&mut LaserScan);
    let bad_scans: [(&str, Mutate); 19] = [
        ("beam_count 0", |m| m.beam_count = 0),
        ("beam_count above capacity", |m| m.beam_count = MAX_BEAMS as u32 + 1),
        ("beam_count u32::MAX", |m| m.beam_count = u32::MAX),
        ("angle_increment 0", |m| m.angle_increment = 0.0),
        ("angle_increment negative", |m| m.angle_increment = -0.01),
        ("angle_increment NaN", |m| m.angle_increment = f32::NAN),
        ("angle_increment inf", |m| m.angle_increment = f32::INFINITY),
        ("angle_min NaN", |m| m.angle_min = f32::NAN),
        ("more than a full turn", |m| {
            m.beam_count = MAX_BEAMS as u32;
            m.angle_increment = 0.01;
        }),
        ("range_min NaN", |m| m.range_min = f32::NAN),
        ("range_max inf", |m| m.range_max = f32::INFINITY),
        ("range_min above range_max", |m| (m.range_min, m.range_max) = (5.0, 1.0)),
        ("range_min negative", |m| m.range_min = -1.0),
        ("mount NaN", |m| m.mount_x = f32::NAN),
        ("stamp 60 s ahead", |m| m.stamp_ns += 60 * S),
        ("stamp 5 s old", |m| m.stamp_ns -= 5 * S),
        ("stamp 0", |m| m.stamp_ns = 0),
        ("stamp u64::MAX", |m| m.stamp_ns = u64::MAX),
        ("stamp going backwards", |m| m.stamp_ns -= 150 * MS),
    ];
    for (what, mutate) in bad_scans {
        counted(&mut s, what, rejected_scans, |_| {
            let mut m = good_scan();
            mutate(&mut m);
            inj.scan.publish_with(|slot| *slot = m).unwrap();
        });
    }
    // Bad beams in a well-formed scan are not a rejection: they read as "no return" and are
    // counted per scan (the simulator's next scan replaces this one within 33 ms).
    // The simulator's own scans have their own (different) count of no-return beams: look for a
    // cycle that planned on this scan.
    let mut seen_invalid = 0;
    for _ in 0..20 {
        let from = s.logs.status.len();
        let mut m = good_scan();
        for (i, r) in m.ranges[..360].iter_mut().enumerate() {
            *r = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, 0.01, 7.0, 3.0][i % 7];
        }
        inj.scan.publish_with(|slot| *slot = m).unwrap();
        s.pump(Duration::from_millis(120));
        seen_invalid =
            s.logs.status[from..].iter().map(|(_, st)| st.invalid_beams).find(|&n| n == 309).unwrap_or(seen_invalid);
        // 360 beams, 6 of every 7 bad (7.0 is beyond range_max).
        if seen_invalid == 309 {
            break;
        }
    }
    assert_eq!(seen_invalid, 309, "NaN, inf, negative and out-of-limit ranges are counted as invalid beams");

    // --- pgap/odom ---------------------------------------------------------------------------
    let bad_odom: [(&str, fn(&mut Odometry)); 10] = [
        ("pose NaN", |o| o.pose.x = f64::NAN),
        ("yaw inf", |o| o.pose.yaw = f64::INFINITY),
        ("twist NaN", |o| o.twist.v_x = f64::NAN),
        ("omega -inf", |o| o.twist.omega = f64::NEG_INFINITY),
        ("stamp 60 s ahead", |o| o.stamp_ns += 60 * S),
        ("stamp 5 s old", |o| o.stamp_ns -= 5 * S),
        ("stamp 0", |o| o.stamp_ns = 0),
        ("stamp u64::MAX", |o| o.stamp_ns = u64::MAX),
        ("stamp going backwards", |o| o.stamp_ns -= 150 * MS),
        ("a 5 m jump", |o| o.pose.x += 5.0),
    ];
    for (what, mutate) in bad_odom {
        counted(&mut s, what, rejected_odometry, |s| {
            let mut o = s.odom().unwrap();
            o.stamp_ns = wall_now_ns();
            mutate(&mut o);
            inj.odom.publish(&o).unwrap();
        });
    }

    // --- pgap/goal: malformed goals are rejected and the current goal goes on ----------------
    let goal_id = s.goal.unwrap().0;
    let bad_goals: [(&str, fn(&mut NavGoal)); 11] = [
        ("x NaN", |g| g.x = f64::NAN),
        ("y inf", |g| g.y = f64::INFINITY),
        ("tolerance negative", |g| g.tolerance = -1.0),
        ("tolerance NaN", |g| g.tolerance = f64::NAN),
        ("goal id 0", |g| g.goal_id = 0),
        ("command code 7", |g| g.command = 7),
        ("command code u32::MAX", |g| g.command = u32::MAX),
        ("stamp 60 s ahead", |g| g.stamp_ns += 60 * S),
        ("stamp an hour old", |g| g.stamp_ns -= 3600 * S),
        ("stamp 0", |g| g.stamp_ns = 0),
        ("stamp u64::MAX", |g| g.stamp_ns = u64::MAX),
    ];
    for (k, (what, mutate)) in bad_goals.into_iter().enumerate() {
        counted(&mut s, what, rejected_goals, |_| {
            let mut g =
                NavGoal { stamp_ns: wall_now_ns(), goal_id: 1000 + k as u64, x: 1.0, y: 1.0, ..Default::default() };
            mutate(&mut g);
            inj.goal.publish(&g).unwrap();
        });
    }
    let st = s.status().unwrap();
    assert_eq!(st.goal_id, goal_id, "a rejected goal replaced the current one: {st:?}");
    assert!(matches!(st.planner_state(), Some(PlannerState::Navigating | PlannerState::Blocked)), "{st:?}");

    // --- pgap/cmd_vel (to the shim) -------------------------------------------------------------
    let bad_cmds: [(&str, fn(&mut VelocityCommand)); 9] = [
        ("v_x NaN", |c| c.v_x = f64::NAN),
        ("omega inf", |c| c.omega = f64::INFINITY),
        ("v_y -inf", |c| c.v_y = f64::NEG_INFINITY),
        ("all NaN", |c| (c.v_x, c.v_y, c.omega) = (f64::NAN, f64::NAN, f64::NAN)),
        ("stamp 2 s old", |c| c.stamp_ns -= 2 * S),
        ("stamp 60 s ahead", |c| c.stamp_ns += 60 * S),
        ("stamp 0", |c| c.stamp_ns = 0),
        ("stamp u64::MAX", |c| c.stamp_ns = u64::MAX),
        ("stamp going backwards", |c| c.stamp_ns -= 200 * MS),
    ];
    for (what, mutate) in bad_cmds {
        counted(&mut s, what, rejected_commands, |_| {
            let mut c = VelocityCommand { stamp_ns: wall_now_ns(), seq: 7, v_x: 0.3, v_y: 0.0, omega: 0.0 };
            mutate(&mut c);
            inj.cmd.publish(&c).unwrap();
        });
    }
    // Finite but absurd: accepted, and the limits hold (checked over the whole run below).
    for _ in 0..5 {
        inj.cmd.publish(&VelocityCommand { stamp_ns: wall_now_ns(), seq: 8, v_x: 1e6, v_y: 0.0, omega: -1e6 }).unwrap();
        s.pump(Duration::from_millis(30));
    }

    // --- pgap/wheel_cmd (to the simulated base), counted by the simulator ----------------------
    for w in [
        WheelCommand { stamp_ns: wall_now_ns(), seq: 1, left_rad_s: f64::NAN, right_rad_s: 0.0 },
        WheelCommand { stamp_ns: wall_now_ns(), seq: 2, left_rad_s: 0.0, right_rad_s: f64::INFINITY },
        WheelCommand { stamp_ns: wall_now_ns(), seq: 3, left_rad_s: 1e6, right_rad_s: -1e6 },
        WheelCommand { stamp_ns: 0, seq: 4, left_rad_s: 1.0, right_rad_s: 1.0 },
    ] {
        inj.wheel.publish(&w).unwrap();
        s.pump(Duration::from_millis(50));
    }

    // --- topics nobody in the stack reads: garbage must not disturb their real publishers ------
    inj.clock.publish(&SimClock { stamp_ns: u64::MAX, tick: u64::MAX, step_ns: 0 }).unwrap();
    inj.status
        .publish(&PlannerStatus { state: u32::MAX, cycle: u64::MAX, distance_to_goal: f64::NAN, ..Default::default() })
        .unwrap();
    inj.drive.publish(&DriveState { _reserved: u32::MAX, v_x: f64::NAN, ..Default::default() }).unwrap();
    inj.trajectory
        .publish_with(|t| {
            t.pose_count = u32::MAX;
            t.score = f32::NAN;
            t.poses.fill(TrajectoryPose { x: f32::NAN, y: f32::INFINITY, yaw: -1e30 });
        })
        .unwrap();

    // --- pgap/estop with garbage values: any non-zero engage stops at once and latches --------
    assert!(s.drive_on(UP), "driving again before the e-stop test");
    let engaged_at = Instant::now();
    inj.estop.publish(&EmergencyStop { stamp_ns: u64::MAX, engage: 0xDEAD_BEEF, source: u32::MAX }).unwrap();
    let latched =
        s.pump_until(Duration::from_secs(10), |s| s.drive().is_some_and(|d| d.flags & drive_flags::ESTOP_LATCHED != 0));
    assert!(latched, "the garbage e-stop did not latch: {:?}", s.drive());
    let first = s
        .logs
        .drive
        .iter()
        .find(|(t, d)| *t >= engaged_at && d.flags & drive_flags::ESTOP_LATCHED != 0)
        .map(|(_, d)| *d)
        .unwrap();
    assert_eq!(
        (first.v_x, first.omega, first.left_rad_s, first.right_rad_s),
        (0.0, 0.0, 0.0, 0.0),
        "no ramp: {first:?}"
    );
    inj.estop.publish(&EmergencyStop { stamp_ns: 0, engage: 2, source: 0 }).unwrap();
    assert!(s.wait_base_at_rest(Duration::from_secs(10)), "the base did not stop under the e-stop");
    let from = s.logs.drive.len();
    s.pump(Duration::from_millis(800));
    for (_, d) in &s.logs.drive[from..] {
        assert!(d.flags & drive_flags::ESTOP_LATCHED != 0 && d.v_x == 0.0 && d.left_rad_s == 0.0, "{d:?}");
    }
    inj.estop.publish(&EmergencyStop { stamp_ns: 0, engage: 0, source: 0 }).unwrap();
    assert!(
        s.pump_until(UP, |s| s.drive().is_some_and(|d| d.flags & drive_flags::ESTOP_LATCHED == 0 && d.v_x > 0.05)),
        "no driving after the release: {:?}",
        s.drive()
    );

    // --- unreachable goals: accepted, then aborted, and the robot stops ----------------------
    for (x, y) in [(1e9, 1e9), (-1e300, 1e300)] {
        let id = s.new_goal_id();
        let g = NavGoal { goal_id: id, x, y, tolerance: 0.5, ..Default::default() };
        assert!(s.send_goal_msg(g, UP), "goal ({x}, {y}) not answered");
        let aborted = s.pump_until(UP, |s| {
            s.status().is_some_and(|st| st.goal_id == id && st.planner_state() == Some(PlannerState::Aborted))
        });
        assert!(aborted, "unreachable goal ({x}, {y}) not aborted: {:?}", s.status());
        assert_eq!(s.status().unwrap().status_reason(), Some(StatusReason::InvalidGoal));
        assert!(s.wait_base_at_rest(Duration::from_secs(10)), "the base did not stop after the abort");
    }
    // A good goal afterwards is followed.
    s.goal = None;
    assert!(s.drive_on(UP), "no navigation after the bad goals");

    // --- every daemon is alive, still publishing, and counted what it rejected -----------------
    s.pump(Duration::from_secs(1));
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died:\n{}", s.log_text(role));
    }
    let fresh = |t: Option<&Instant>| t.is_some_and(|t| t.elapsed() < Duration::from_millis(500));
    assert!(fresh(s.logs.status.last().map(|(t, _)| t)), "planner-service stopped publishing");
    assert!(fresh(s.logs.drive.last().map(|(t, _)| t)), "driver-shim stopped publishing");
    assert!(fresh(s.logs.odom.last().map(|(t, _)| t)), "sim-feeder stopped publishing");
    let end = s.status().unwrap();
    let end_drive = s.drive().unwrap();
    assert!(end.rejected_scans - start.rejected_scans >= 19, "{end:?}");
    assert!(end.rejected_odometry - start.rejected_odometry >= 10, "{end:?}");
    assert!(end.rejected_goals - start.rejected_goals >= 11, "{end:?}");
    assert!(end_drive.rejected_commands - start_drive.rejected_commands >= 9, "{end_drive:?}");
    assert_eq!(end.heap_allocs_after_warmup, 0, "bad input made the planning cycle allocate");
    eprintln!(
        "rejected: scans {}, odometry {}, goals {}, commands {}",
        end.rejected_scans - start.rejected_scans,
        end.rejected_odometry - start.rejected_odometry,
        end.rejected_goals - start.rejected_goals,
        end_drive.rejected_commands - start_drive.rejected_commands
    );
    // The shim never applied more than its limits, whatever it was sent.
    for (_, d) in &s.logs.drive {
        assert!(d.v_x.abs() <= 0.5 + 1e-9 && d.omega.abs() <= 2.0 + 1e-9, "beyond the limits: {d:?}");
        assert!(d.left_rad_s.abs() <= 20.0 + 1e-9 && d.right_rad_s.abs() <= 20.0 + 1e-9, "{d:?}");
    }
    let collisions = s.collisions();
    assert!(collisions.is_empty(), "collision: {collisions:?}");
    assert!(s.min_clearance() > 0.0);

    // --- orderly exit, no panic ----------------------------------------------------------------
    drop(inj);
    for (role, status) in s.terminate_all(Duration::from_secs(20)) {
        let status = status.unwrap_or_else(|| panic!("{role:?} did not exit on SIGTERM"));
        assert!(status.success(), "{role:?} exited with {status}:\n{}", s.log_text(role));
    }
    let panics = s.panics();
    assert!(panics.is_empty(), "panics: {panics:?}");
    // Each rejection is logged: the planner one line per rejected message, the shim a summary of
    // the second's rejections with the running total.
    let planner_log = s.log_text(Role::Planner);
    for (what, n) in [
        ("scan rejected", end.rejected_scans),
        ("odometry rejected", end.rejected_odometry),
        ("goal rejected", end.rejected_goals),
    ] {
        let lines = planner_log.lines().filter(|l| l.contains(what)).count() as u64;
        // (At least: a rejection after the last status received may add a line.)
        assert!(lines >= n, "planner-service logged {lines} '{what}' lines for {n} rejections");
    }
    let shim_log = s.log_text(Role::Shim);
    let total: u64 = shim_log
        .lines()
        .filter(|l| l.contains("rejected velocity commands"))
        .last()
        .and_then(|l| l.split("total=").nth(1))
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .expect("driver-shim logs its rejections");
    assert_eq!(total, end_drive.rejected_commands, "driver-shim's logged total");
    let sim_log = s.log_text(Role::Sim);
    let summary = sim_log.lines().find(|l| l.contains("simulator stopped")).expect("the simulator's summary");
    let rejected: u64 = summary
        .split("commands_rejected=")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .expect("commands_rejected in the summary");
    assert!(rejected >= 4, "the simulator counted {rejected} bad wheel commands: {summary}");
}
