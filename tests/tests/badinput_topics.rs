//! Bad-input campaign against the three real daemons on the wall clock: while the robot drives
//! through the Sector world, this test publishes malformed messages on every topic of the domain
//! (next to the real publishers). Every daemon must keep running and publishing, count each
//! rejection (`PlannerStatus.rejected_*`, `DriveState.rejected_commands`, the simulator's command
//! counters), keep the robot within its limits and off the walls, and exit cleanly at the end
//! without a single panic.
//!
//! Each bad message is sent alone and repeated until the counter moves (a subscriber buffer of 4
//! may lose a sample when a daemon is descheduled), so each kind of defect is shown to be counted.
//!
//! The other tests feed the planner themselves (no simulator, odometry standing still) to show
//! that scans which say nothing about free space, or whose header is implausible, never make the
//! robot move; and that a second planner, a second shim or a second publisher of the commands
//! stops the base instead of steering it.

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, Publisher, topics};
use pgap_tests::fault::{GOAL, Role, START, Stack, UP};

const S: u64 = 1_000_000_000;
const MS: u64 = 1_000_000;

/// A well-formed 360-beam scan stamped now, 3 m all round.
fn good_scan() -> LaserScan {
    pgap_tests::ring_scan(wall_now_ns(), 1, 3.0)
}

/// Publishers on every topic. The command topics (`pgap/cmd_vel`, `pgap/wheel_cmd`) get theirs
/// only for their section: a second live publisher of a command makes the shim stop the base.
struct Injector {
    scan: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    goal: Publisher<NavGoal>,
    estop: Publisher<EmergencyStop>,
    status: Publisher<PlannerStatus>,
    trajectory: Publisher<Trajectory>,
    drive: Publisher<DriveState>,
    clock: Publisher<SimClock>,
    ipc: Ipc,
}

impl Injector {
    fn new(s: &Stack) -> Self {
        let ipc = Ipc::open(s.domain(), "bad-publisher").unwrap();
        Self {
            scan: ipc.publisher(&topics::SCAN).unwrap(),
            odom: ipc.publisher(&topics::ODOM).unwrap(),
            goal: ipc.publisher(&topics::GOAL).unwrap(),
            estop: ipc.publisher(&topics::ESTOP).unwrap(),
            status: ipc.publisher(&topics::PLANNER_STATUS).unwrap(),
            trajectory: ipc.publisher(&topics::TRAJECTORY).unwrap(),
            drive: ipc.publisher(&topics::DRIVE_STATE).unwrap(),
            clock: ipc.publisher(&topics::SIM_CLOCK).unwrap(),
            ipc,
        }
    }
}

fn conflict(d: &DriveState) -> bool {
    d.flags & drive_flags::COMMAND_CONFLICT != 0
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

/// A named mutation of a good message.
type Case<M> = (&'static str, fn(&mut M));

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
    let bad_scans: [(&str, Mutate); 24] = [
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
        // Finite but implausible: beams collapse onto one bearing or vanish.
        ("angle_min 1e30", |m| m.angle_min = 1e30),
        ("mount_yaw 3e38", |m| m.mount_yaw = 3e38),
        ("mount_x 1e38", |m| m.mount_x = 1e38),
        ("angle_increment 1e-45", |m| m.angle_increment = 1e-45),
        ("a 59-degree field of view", |m| m.angle_increment = 59f32.to_radians() / 360.0),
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
    let bad_odom: [Case<Odometry>; 12] = [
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
        // Finite but beyond any base: taken as a reset after two, the distance became NaN.
        ("x 1e308", |o| o.pose.x = 1e308),
        ("omega 1e9", |o| o.twist.omega = 1e9),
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
    let bad_goals: [Case<NavGoal>; 12] = [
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
        ("cancel of a goal never sent", |g| g.command = GoalCommand::Cancel.code()),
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
    // This publisher is a second live publisher of the commands: the shim stops the base (and
    // still checks and counts every command it receives) until it is gone.
    let cmd = inj.ipc.publisher(&topics::CMD_VEL).unwrap();
    let bad_cmds: [Case<VelocityCommand>; 9] = [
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
            cmd.publish(&c).unwrap();
        });
    }
    // Finite but absurd: not rejected, but not used either (the limits hold over the whole run,
    // checked below).
    for _ in 0..5 {
        cmd.publish(&VelocityCommand { stamp_ns: wall_now_ns(), seq: 8, v_x: 1e6, v_y: 0.0, omega: -1e6 }).unwrap();
        s.pump(Duration::from_millis(30));
    }
    assert!(s.pump_until(Duration::from_secs(10), |s| s.drive().is_some_and(|d| conflict(&d))), "{:?}", s.drive());
    assert!(s.wait_base_at_rest(Duration::from_secs(10)), "the base did not stop with two command publishers");
    drop(cmd);
    assert!(s.pump_until(Duration::from_secs(10), |s| s.drive().is_some_and(|d| !conflict(&d))), "{:?}", s.drive());

    // --- pgap/wheel_cmd (to the simulated base), counted by the simulator ----------------------
    // A second wheel publisher is a conflict too: the shim stops commanding and reports it.
    let wheel = inj.ipc.publisher(&topics::WHEEL_CMD).unwrap();
    for w in [
        WheelCommand { stamp_ns: wall_now_ns(), seq: 1, left_rad_s: f64::NAN, right_rad_s: 0.0 },
        WheelCommand { stamp_ns: wall_now_ns(), seq: 2, left_rad_s: 0.0, right_rad_s: f64::INFINITY },
        WheelCommand { stamp_ns: wall_now_ns(), seq: 3, left_rad_s: 1e6, right_rad_s: -1e6 },
        WheelCommand { stamp_ns: 0, seq: 4, left_rad_s: 1.0, right_rad_s: 1.0 },
    ] {
        wheel.publish(&w).unwrap();
        s.pump(Duration::from_millis(50));
    }
    assert!(s.pump_until(Duration::from_secs(10), |s| s.drive().is_some_and(|d| conflict(&d))), "{:?}", s.drive());
    drop(wheel);
    assert!(s.pump_until(Duration::from_secs(10), |s| s.drive().is_some_and(|d| !conflict(&d))), "{:?}", s.drive());

    // --- topics nobody in the stack reads: garbage must not disturb their real publishers ------
    inj.clock.publish(&SimClock { stamp_ns: u64::MAX, tick: u64::MAX, step_ns: 0 }).unwrap();
    inj.status
        .publish(&PlannerStatus { state: u32::MAX, cycle: u64::MAX, distance_to_goal: f64::NAN, ..Default::default() })
        .unwrap();
    inj.drive.publish(&DriveState { fault: u32::MAX, v_x: f64::NAN, ..Default::default() }).unwrap();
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
    assert!(end.rejected_scans - start.rejected_scans >= 24, "{end:?}");
    assert!(end.rejected_odometry - start.rejected_odometry >= 12, "{end:?}");
    assert!(end.rejected_goals - start.rejected_goals >= 12, "{end:?}");
    assert!(end_drive.rejected_commands - start_drive.rejected_commands >= 9, "{end_drive:?}");
    assert_eq!(end.heap_allocs_after_warmup, 0, "bad input made the planning cycle allocate");
    let checked = pgap_tests::check_cycle_allocations(s.logs.status.iter().map(|(_, st)| st))
        .unwrap_or_else(|e| panic!("bad input made the planning cycle allocate: {e}"));
    assert!(checked > 0);
    assert_eq!(end_drive.flags & drive_flags::COMMAND_CONFLICT, 0, "{end_drive:?}");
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
    let shim_log = s.log_text(Role::Shim);
    assert!(
        shim_log.lines().any(|l| l.contains("more than one live process publishes the drive commands")),
        "driver-shim did not report the second command publisher"
    );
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
        .rfind(|l| l.contains("rejected velocity commands"))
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

/// What the feeder thread publishes as the scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Feed {
    /// 360 beams of +inf: nothing within range, all free.
    Free,
    /// Every range -1.0 (invalid).
    AllNegative,
    /// Every range below range_min.
    AllTooClose,
    /// A free scan with `angle_min` = 1e30.
    AngleMin,
    /// A free scan with `mount_yaw` = 3e38.
    MountYaw,
    /// A free scan with `mount_x` = 1e38.
    MountX,
    /// A free scan with `angle_increment` = 1e-45.
    Increment,
    /// A free scan of 360 beams over 59 degrees.
    Narrow,
}

impl Feed {
    const ALL: [Feed; 8] = [
        Feed::Free,
        Feed::AllNegative,
        Feed::AllTooClose,
        Feed::AngleMin,
        Feed::MountYaw,
        Feed::MountX,
        Feed::Increment,
        Feed::Narrow,
    ];

    fn scan(self, stamp_ns: u64, seq: u64) -> LaserScan {
        let mut m = pgap_tests::ring_scan(stamp_ns, seq, f32::INFINITY);
        match self {
            Feed::Free => {}
            Feed::AllNegative => m.ranges[..360].fill(-1.0),
            Feed::AllTooClose => m.ranges[..360].fill(0.5 * m.range_min),
            Feed::AngleMin => m.angle_min = 1e30,
            Feed::MountYaw => m.mount_yaw = 3e38,
            Feed::MountX => m.mount_x = 1e38,
            Feed::Increment => m.angle_increment = 1e-45,
            Feed::Narrow => m.angle_increment = 59f32.to_radians() / 360.0,
        }
        m
    }
}

/// Stands in for the lidar and the base: odometry standing still at the scenario's start and a
/// scan of the current [`Feed`], at 25 Hz, from its own thread (the stack's probe keeps pumping).
struct Feeder {
    feed: Arc<AtomicU8>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Feeder {
    fn start(s: &Stack, feed: Feed) -> Self {
        let domain = s.domain().clone();
        let f = Arc::new(AtomicU8::new(feed as u8));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = std::thread::spawn({
            let (f, stop) = (Arc::clone(&f), Arc::clone(&stop));
            move || {
                let ipc = Ipc::open(&domain, "still-base").unwrap();
                let scans = ipc.publisher(&topics::SCAN).unwrap();
                let odom = ipc.publisher(&topics::ODOM).unwrap();
                let mut seq = 0;
                while !stop.load(Ordering::Relaxed) {
                    seq += 1;
                    let now = wall_now_ns();
                    odom.publish(&Odometry { stamp_ns: now, seq, pose: START, ..Default::default() }).unwrap();
                    let m = Feed::ALL[f.load(Ordering::Relaxed) as usize].scan(now, seq);
                    scans.publish_with(|slot| *slot = m).unwrap();
                    std::thread::sleep(Duration::from_millis(40));
                }
            }
        });
        Self { feed: f, stop, thread: Some(thread) }
    }

    fn set(&self, feed: Feed) {
        self.feed.store(feed as u8, Ordering::Relaxed);
    }
}

impl Drop for Feeder {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Planner and shim without a simulator, fed still odometry and free scans, with a goal 3 m
/// ahead of the start: the setup in which the planner drives.
fn still_stack(tag: &str) -> (Stack, Feeder) {
    let mut s = Stack::new(tag);
    s.spawn(Role::Planner);
    s.spawn(Role::Shim);
    let feeder = Feeder::start(&s, Feed::Free);
    s.wait_up(Role::Planner, 0);
    s.wait_up(Role::Shim, 0);
    (s, feeder)
}

/// The planner's forward commands (v_x) received since `from` (index into the command log).
fn forward_commands(s: &Stack, from: usize) -> Vec<f64> {
    s.logs.cmd[from..].iter().map(|(_, c)| c.v_x).collect()
}

/// Sends a goal 3 m ahead of the start and waits until the planner takes it.
fn goal_ahead(s: &mut Stack) -> u64 {
    let id = s.new_goal_id();
    let g = NavGoal { goal_id: id, x: START.x + 3.0, y: START.y, tolerance: 0.3, ..Default::default() };
    assert!(s.send_goal_msg(g, UP), "the planner did not take the goal:\n{}", s.log_text(Role::Planner));
    id
}

// Issue 11.2: invalid beams once counted as observed free space and the planner drove at about
// 0.48 m/s on such scans. Now an invalid beam leaves its egocircle bin as it was, and a scan with
// no informative beam at all is rejected like any other malformed scan.
#[test]
fn a_scan_without_a_single_valid_beam_never_moves_the_robot() {
    for feed in [Feed::AllNegative, Feed::AllTooClose] {
        let (mut s, feeder) = still_stack("noval");
        feeder.set(feed);
        s.pump(Duration::from_millis(500));
        let from = s.logs.cmd.len();
        let id = goal_ahead(&mut s);
        s.pump(Duration::from_secs(3));
        let st = s.status().unwrap();
        assert_eq!(st.goal_id, id);
        let v = forward_commands(&s, from);
        assert!(v.len() > 20, "{feed:?}: {} commands in 3 s", v.len());
        assert!(v.iter().all(|v| *v == 0.0), "{feed:?}: the planner drove on a scan that shows nothing: {v:?}");
        assert!(s.logs.drive.iter().all(|(_, d)| d.v_x == 0.0), "{feed:?}: the shim moved the base");
        // Such a scan is rejected as a whole (it says nothing), so the scan goes stale: the
        // counted rejection, the logged reason and the stale state are the safe outcome.
        assert!(st.rejected_scans >= 20, "{feed:?}: {st:?}");
        assert_eq!(st.planner_state(), Some(PlannerState::SensorStale), "{feed:?}: {st:?}");
        let log = s.log_text(Role::Planner);
        assert!(
            log.lines().any(|l| l.contains("scan rejected") && l.contains("none of the 360 beams")),
            "{feed:?}: no 'scan rejected' line with the reason"
        );
        drop(feeder);
        for (role, status) in s.terminate_all(Duration::from_secs(20)) {
            assert!(status.is_some_and(|x| x.success()), "{role:?}: {status:?}\n{}", s.log_text(role));
        }
    }
}

#[test]
fn implausible_scan_headers_are_rejected_with_the_reason_and_stop_the_robot() {
    let (mut s, feeder) = still_stack("implau");
    goal_ahead(&mut s);
    // With free scans the planner drives (odometry stands still: the base never arrives).
    assert!(
        s.pump_until(Duration::from_secs(30), |s| s.logs.cmd.last().is_some_and(|(_, c)| c.v_x > 0.1)),
        "the planner does not drive in the reference setup:\n{}",
        s.log_text(Role::Planner)
    );
    let cases = [
        (Feed::AngleMin, "angle_min"),
        (Feed::MountYaw, "mount_yaw"),
        (Feed::MountX, "mount offset"),
        (Feed::Increment, "minimum of 60"),
        (Feed::Narrow, "minimum of 60"),
    ];
    for (feed, reason) in cases {
        let before = s.status().unwrap().rejected_scans;
        feeder.set(feed);
        // Scan stale after 0.3 s without an accepted scan: the planner commands zero.
        let stopped = s.pump_until(Duration::from_secs(10), |s| {
            s.status().is_some_and(|st| {
                st.planner_state() == Some(PlannerState::SensorStale)
                    && st.status_reason() == Some(StatusReason::ScanStale)
            })
        });
        assert!(stopped, "{feed:?}: the planner went on with implausible scans: {:?}", s.status());
        let from = s.logs.cmd.len();
        s.pump(Duration::from_secs(1));
        let v = forward_commands(&s, from);
        assert!(!v.is_empty() && v.iter().all(|v| *v == 0.0), "{feed:?}: commands {v:?}");
        let st = s.status().unwrap();
        assert!(
            st.rejected_scans >= before + 10,
            "{feed:?}: {} rejections in over a second",
            st.rejected_scans - before
        );
        let log = s.log_text(Role::Planner);
        assert!(
            log.lines().any(|l| l.contains("scan rejected") && l.contains(reason)),
            "{feed:?}: no 'scan rejected' line naming '{reason}'"
        );
        // Good scans again: it drives again.
        feeder.set(Feed::Free);
        assert!(
            s.pump_until(Duration::from_secs(30), |s| s.logs.cmd.last().is_some_and(|(_, c)| c.v_x > 0.1)),
            "{feed:?}: no driving after good scans returned: {:?}",
            s.status()
        );
    }
    drop(feeder);
    for (role, status) in s.terminate_all(Duration::from_secs(20)) {
        assert!(status.is_some_and(|x| x.success()), "{role:?}: {status:?}\n{}", s.log_text(role));
    }
    assert!(s.panics().is_empty(), "{:?}", s.panics());
}

/// Runs `bin` in the stack's domain with default settings and returns its exit status and
/// standard error, killing it after `timeout`.
fn run_second(s: &Stack, bin: &str, timeout: Duration) -> (Option<std::process::ExitStatus>, String) {
    run_in(s.domain(), bin, &[], timeout)
}

/// Runs `bin` with `args` in `domain`; returns its exit status (None: killed after `timeout`)
/// and standard error.
fn run_in(
    domain: &interfaces::Domain,
    bin: &str,
    args: &[&str],
    timeout: Duration,
) -> (Option<std::process::ExitStatus>, String) {
    let mut child = Command::new(pgap_tests::bin(bin))
        .args(args)
        .env("PGAP_DOMAIN", domain.name())
        .env("PGAP_IPC_ROOT", domain.root())
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let end = Instant::now() + timeout;
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break Some(st);
        }
        if Instant::now() > end {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    (status, err)
}

#[test]
fn a_second_planner_or_shim_is_refused_and_a_second_command_publisher_stops_the_base() {
    let mut s = Stack::new("second");
    s.start_all();
    s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot did not start driving");

    // A second planner and a second shim in the domain refuse to start, with the reason.
    for bin in ["planner-service", "driver-shim"] {
        let (status, err) = run_second(&s, bin, Duration::from_secs(60));
        let status = status.unwrap_or_else(|| panic!("a second {bin} kept running"));
        assert!(!status.success(), "a second {bin} exited with {status}");
        assert!(err.contains("refusing to start") && err.contains("another live process"), "{bin}: {err}");
        s.pump(Duration::from_millis(100));
    }
    assert!(s.drive_on(UP), "the refused second processes disturbed the stack");

    // Another process publishing commands next to the planner (0.44 and 0 alternating, as two
    // planners did): the shim stops the base and says why; when it is gone, driving resumes.
    let ipc = Ipc::open(s.domain(), "second-planner").unwrap();
    let rogue = ipc.publisher(&topics::CMD_VEL).unwrap();
    let started = Instant::now();
    let mut k = 0u64;
    let mut stopped = None;
    while started.elapsed() < Duration::from_secs(20) {
        k += 1;
        let v_x = if k.is_multiple_of(2) { 0.44 } else { 0.0 };
        rogue.publish(&VelocityCommand { stamp_ns: wall_now_ns(), seq: k, v_x, v_y: 0.0, omega: 0.0 }).unwrap();
        s.pump(Duration::from_millis(25));
        let at_rest = s.logs.odom.last().is_some_and(|(_, o)| o.twist.v_x.abs() < 0.01 && o.twist.omega.abs() < 0.01);
        if s.drive().is_some_and(|d| conflict(&d) && d.v_x == 0.0) && at_rest {
            stopped = Some(started.elapsed());
            break;
        }
    }
    let stopped = stopped.unwrap_or_else(|| panic!("the base was not stopped: {:?}", s.drive()));
    // Once stopped it stays stopped while both publish.
    let from = s.logs.drive.len();
    for _ in 0..40 {
        k += 1;
        rogue.publish(&VelocityCommand { stamp_ns: wall_now_ns(), seq: k, v_x: 0.44, v_y: 0.0, omega: 0.0 }).unwrap();
        s.pump(Duration::from_millis(25));
    }
    for (_, d) in &s.logs.drive[from..] {
        assert!(conflict(d) && d.v_x == 0.0 && d.left_rad_s == 0.0, "{d:?}");
    }
    eprintln!("a second command publisher stopped the base after {:.2} s", stopped.as_secs_f64());
    drop(rogue);
    assert!(s.drive_on(UP), "no driving after the second publisher left: {:?}", s.drive());
    assert!(s.drive().is_some_and(|d| !conflict(&d)));

    for (role, status) in s.terminate_all(Duration::from_secs(20)) {
        assert!(status.is_some_and(|x| x.success()), "{role:?}: {status:?}\n{}", s.log_text(role));
    }
    let shim_log = s.log_text(Role::Shim);
    assert!(shim_log.contains("more than one live process publishes the drive commands"), "{shim_log}");
    assert!(shim_log.contains("one publisher of the drive commands again"), "{shim_log}");
    assert!(s.panics().is_empty(), "{:?}", s.panics());
}

#[test]
fn a_run_with_an_intruding_publisher_reports_its_rejections_in_the_result() {
    use pgap_tests::sim::{Scratch, Script, attached_run, write_world};
    let td = pgap_tests::TestDomain::new("intrud");
    let dir = Scratch::new("intrude");
    let csv = write_world(&dir.0);
    // Another process publishing into the run's domain (a second simulator, a stray tool): here
    // non-finite commands for the simulated unicycle, which the base rejects.
    let stop = Arc::new(AtomicBool::new(false));
    let intruder = std::thread::spawn({
        let (domain, stop) = (td.domain().clone(), Arc::clone(&stop));
        move || {
            let ipc = Ipc::open(&domain, "intruder").unwrap();
            let cmd = ipc.publisher(&topics::CMD_VEL).unwrap();
            let mut seq = 0;
            while !stop.load(Ordering::Relaxed) {
                seq += 1;
                let c = VelocityCommand { stamp_ns: wall_now_ns(), seq, v_x: f64::NAN, v_y: 0.0, omega: 0.0 };
                cmd.publish(&c).unwrap();
                std::thread::sleep(Duration::from_millis(2));
            }
            seq
        }
    });
    let out = dir.0.join("out");
    let (o, r) = attached_run(&td, &csv, 0, &out, Script::Drive, &[]);
    stop.store(true, Ordering::Relaxed);
    let sent = intruder.join().unwrap();
    let line = String::from_utf8_lossy(&o.stdout).into_owned();
    let rejected = r["rejected_inputs"].as_u64().unwrap();
    assert!(rejected > 0, "{sent} intruding commands, none reported: {line}\n{r}");
    assert_eq!(rejected, r["commands"]["not_finite"].as_u64().unwrap(), "{r}");
    assert!(line.contains(&format!("rejected_inputs={rejected}")), "{line}");
    assert!(r["planner"].get("rejected_scans").is_some(), "{r}");
}

#[test]
fn a_second_shim_on_the_same_serial_device_refuses_to_start() {
    // A pseudo-terminal stands in for the ODrive's serial port.
    // SAFETY: plain libc calls on a descriptor we own; `name` is a valid buffer of its length.
    let (master, device) = unsafe {
        let master = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
        assert!(master >= 0, "posix_openpt");
        assert_eq!(libc::grantpt(master), 0);
        assert_eq!(libc::unlockpt(master), 0);
        let mut name = [0 as libc::c_char; 128];
        assert_eq!(libc::ptsname_r(master, name.as_mut_ptr(), name.len()), 0);
        (master, std::ffi::CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned())
    };
    let kind = "backend.kind=\"odrive\"".to_owned();
    let dev = format!("backend.odrive.device={device:?}");
    let args = ["--set", kind.as_str(), "--set", dev.as_str()];
    let mut s = Stack::new("serial");
    s.extra_args(Role::Shim, &args);
    s.spawn(Role::Shim);
    s.wait_up(Role::Shim, 0);
    assert!(s.log_text(Role::Shim).contains("ODrive port open"), "{}", s.log_text(Role::Shim));
    let (status, err) = run_in(s.domain(), "driver-shim", &args, Duration::from_secs(60));
    let status = status.expect("a second shim on the same port kept running");
    assert!(!status.success(), "{status}");
    assert!(err.contains("in use by another process") && err.contains("refusing to start"), "{err}");
    assert!(s.alive(Role::Shim), "the first shim died:\n{}", s.log_text(Role::Shim));
    for (role, status) in s.terminate_all(Duration::from_secs(20)) {
        assert!(status.is_some_and(|x| x.success()), "{role:?}: {status:?}\n{}", s.log_text(role));
    }
    // SAFETY: closing our own descriptor once.
    unsafe { libc::close(master) };
}
