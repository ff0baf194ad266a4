//! planner-service on the wall clock, fed by this test as its lidar and odometry: a stale scan
//! stops the robot (zero command, state "sensor stale") until fresh data returns.

use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, topics};
use pgap_tests::TestDomain;
use pgap_tests::ring_scan_open_ahead as scan;

struct Feed {
    scans: interfaces::Publisher<LaserScan>,
    odom: interfaces::Publisher<Odometry>,
    seq: u64,
    /// Every status received.
    statuses: Vec<PlannerStatus>,
}

impl Feed {
    fn tick(&mut self, with_scan: bool) {
        self.seq += 1;
        let now = wall_now_ns();
        if with_scan {
            let s = scan(now, self.seq);
            self.scans.publish_with(|m| *m = s).unwrap();
        }
        self.odom.publish(&Odometry { stamp_ns: now, seq: self.seq, ..Default::default() }).unwrap();
    }
}

/// Feeds for `secs` seconds at 20 Hz and returns the last status and command seen.
fn feed_for(
    feed: &mut Feed,
    secs: f64,
    with_scan: bool,
    status: &interfaces::Subscriber<PlannerStatus>,
    cmds: &interfaces::Subscriber<VelocityCommand>,
) -> (Option<PlannerStatus>, Option<VelocityCommand>) {
    let (mut last_status, mut last_cmd) = (None, None);
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs_f64(secs) {
        feed.tick(with_scan);
        status
            .drain(|s| {
                last_status = Some(*s);
                feed.statuses.push(*s);
            })
            .unwrap();
        cmds.drain(|c| last_cmd = Some(*c)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    (last_status, last_cmd)
}

#[test]
fn a_stale_scan_stops_the_robot_until_fresh_data_returns() {
    let mut td = TestDomain::new("stale");
    td.spawn(td.command("planner-service").args(["--set", "rate_hz=20"]));
    let ipc = Ipc::open(td.domain(), "stale-test").unwrap();
    let mut feed = Feed {
        scans: ipc.publisher(&topics::SCAN).unwrap(),
        odom: ipc.publisher(&topics::ODOM).unwrap(),
        seq: 0,
        statuses: Vec::new(),
    };
    let goals = ipc.publisher(&topics::GOAL).unwrap();
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    let cmds = ipc.subscriber(&topics::CMD_VEL).unwrap();

    // Wait for the planner, then give it a goal through the opening ahead.
    let started = Instant::now();
    loop {
        let (s, _) = feed_for(&mut feed, 0.2, true, &status, &cmds);
        if s.is_some() {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "planner-service did not start");
    }
    let goal = NavGoal { goal_id: 42, x: 4.0, y: 0.0, tolerance: 0.3, ..Default::default() };
    let (mut s, mut c) = (None, None);
    let started = Instant::now();
    while s.is_none_or(|s: PlannerStatus| s.planner_state() != Some(PlannerState::Navigating)) {
        goals.publish(&NavGoal { stamp_ns: wall_now_ns(), ..goal }).unwrap();
        (s, c) = feed_for(&mut feed, 0.3, true, &status, &cmds);
        assert!(started.elapsed() < Duration::from_secs(30), "goal not taken: {s:?}");
    }
    // Navigating: the command moves the robot.
    let (s, c2) = feed_for(&mut feed, 1.0, true, &status, &cmds);
    let s = s.unwrap();
    assert_eq!(s.planner_state(), Some(PlannerState::Navigating), "{s:?}");
    assert_eq!(s.goal_id, 42);
    let c2 = c2.or(c).unwrap();
    assert!(c2.v_x > 0.0 || c2.omega != 0.0, "moving: {c2:?}");

    // Scans stop, odometry goes on: within the 0.3 s age and a cycle the robot is stopped.
    let (s, c) = feed_for(&mut feed, 1.0, false, &status, &cmds);
    let s = s.unwrap();
    assert_eq!(s.planner_state(), Some(PlannerState::SensorStale), "{s:?}");
    assert_eq!(s.status_reason(), Some(StatusReason::ScanStale));
    let c = c.unwrap();
    assert_eq!((c.v_x, c.v_y, c.omega), (0.0, 0.0, 0.0));

    // Fresh scans: navigation resumes on its own.
    let (s, c) = feed_for(&mut feed, 1.0, true, &status, &cmds);
    assert_eq!(s.unwrap().planner_state(), Some(PlannerState::Navigating));
    let c = c.unwrap();
    assert!(c.v_x > 0.0 || c.omega != 0.0, "moving again: {c:?}");

    // Odometry stops too: stale again, for the other reason.
    let started = Instant::now();
    let mut last = None;
    while started.elapsed() < Duration::from_secs(1) {
        status
            .drain(|s| {
                last = Some(*s);
                feed.statuses.push(*s);
            })
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let last = last.unwrap();
    assert_eq!(last.planner_state(), Some(PlannerState::SensorStale));
    assert_eq!(last.status_reason(), Some(StatusReason::OdometryStale));
    assert_eq!(last.heap_allocs_after_warmup, 0, "the running daemon allocates nothing per cycle");
    // Navigating, stopped and stale cycles alike: nothing but the loans' own small allocations.
    let checked = pgap_tests::check_cycle_allocations(&feed.statuses).unwrap();
    assert!(checked >= 40, "only {checked} statuses after warm-up were received");
}
