//! planner-service on the wall clock while its inputs' clock steps: this test plays lidar and
//! odometry and steps their stamps by +1 h and then by -2 h (to -1 h) mid-run, as a board
//! without a real-time clock does when NTP syncs late. The planner rejects the jumped messages
//! until the new clock held for the maximum age, re-anchors on it and navigates on; stale data
//! still stops it.

use std::fs::File;
use std::process::Stdio;
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, Publisher, Subscriber, topics};
use pgap_tests::TestDomain;
use pgap_tests::ring_scan_open_ahead as scan;

const HOUR: i64 = 3_600_000_000_000;

struct Feed {
    scans: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    status: Subscriber<PlannerStatus>,
    cmds: Subscriber<VelocityCommand>,
    seq: u64,
    /// Added to every stamp: the inputs' clock against the planner's [ns].
    offset: i64,
    statuses: Vec<PlannerStatus>,
}

impl Feed {
    fn stamp(&self) -> u64 {
        (wall_now_ns() as i64 + self.offset) as u64
    }

    /// Feeds for `secs` at 20 Hz (scans only `with_scan`); the last status and command.
    fn run(&mut self, secs: f64, with_scan: bool) -> (PlannerStatus, VelocityCommand) {
        let (mut status, mut cmd) = (None, None);
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs_f64(secs) {
            self.seq += 1;
            let t = self.stamp();
            if with_scan {
                let s = scan(t, self.seq);
                self.scans.publish_with(|m| *m = s).unwrap();
            }
            self.odom.publish(&Odometry { stamp_ns: t, seq: self.seq, ..Default::default() }).unwrap();
            std::thread::sleep(Duration::from_millis(50));
            let statuses = &mut self.statuses;
            self.status
                .drain(|s| {
                    status = Some(*s);
                    statuses.push(*s);
                })
                .unwrap();
            self.cmds.drain(|c| cmd = Some(*c)).unwrap();
        }
        (status.expect("a status"), cmd.expect("a command"))
    }
}

impl Feed {
    /// Feeds in steps of 0.25 s until `pred` holds for the last status and command, at most
    /// `secs` (a loaded machine may starve this process or the planner for a while).
    fn run_until(
        &mut self,
        secs: f64,
        with_scan: bool,
        mut pred: impl FnMut(&PlannerStatus, &VelocityCommand) -> bool,
    ) -> (PlannerStatus, VelocityCommand) {
        let started = Instant::now();
        loop {
            let (s, c) = self.run(0.25, with_scan);
            if pred(&s, &c) || started.elapsed() > Duration::from_secs_f64(secs) {
                return (s, c);
            }
        }
    }
}

fn navigating(s: &PlannerStatus, c: &VelocityCommand) -> bool {
    s.planner_state() == Some(PlannerState::Navigating) && moving(c)
}

fn moving(c: &VelocityCommand) -> bool {
    c.v_x > 0.0 || c.omega != 0.0
}

#[test]
fn a_step_of_the_inputs_clock_by_an_hour_either_way_neither_stops_the_robot_nor_passes_stale_data() {
    let dir = pgap_tests::sim::Scratch::new("clockstep");
    let log = dir.0.join("planner.log");
    let mut td = TestDomain::new("clkstp");
    td.spawn(
        td.command("planner-service")
            .args(["--set", "rate_hz=20"])
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(File::create(&log).unwrap()),
    );
    let ipc = Ipc::open(td.domain(), "clock-step").unwrap();
    let mut feed = Feed {
        scans: ipc.publisher(&topics::SCAN).unwrap(),
        odom: ipc.publisher(&topics::ODOM).unwrap(),
        status: ipc.subscriber(&topics::PLANNER_STATUS).unwrap(),
        cmds: ipc.subscriber(&topics::CMD_VEL).unwrap(),
        seq: 0,
        offset: 0,
        statuses: Vec::new(),
    };
    let goals = ipc.publisher(&topics::GOAL).unwrap();
    let started = Instant::now();
    let goal = NavGoal { goal_id: 7, x: 4.0, y: 0.0, tolerance: 0.3, ..Default::default() };
    loop {
        goals.publish(&NavGoal { stamp_ns: feed.stamp(), ..goal }).unwrap();
        let (s, c) = feed.run(0.3, true);
        if s.planner_state() == Some(PlannerState::Navigating) && moving(&c) {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "not navigating: {s:?}");
    }

    for (step, offset) in [("+1 h", HOUR), ("-2 h", -HOUR)] {
        // The inputs' clock steps: within a few messages the robot navigates on.
        let before = feed.statuses.last().unwrap().rejected_scans;
        feed.offset = offset;
        let (s, c) = feed.run_until(10.0, true, navigating);
        assert_eq!(s.planner_state(), Some(PlannerState::Navigating), "{step}: {s:?}");
        assert!(moving(&c), "{step}: {c:?}");
        assert_eq!(s.goal_id, 7, "{step}: the goal is kept");
        let rejected = s.rejected_scans - before;
        // Rejected until the new clock held for the maximum age (0.3 s at 20 Hz: about 7).
        assert!((1..=40).contains(&rejected), "{step}: {rejected} scans rejected at the step");
        // The input's ages are on the new anchor, not an hour off.
        assert!(s.scan_age_ns < 500_000_000, "{step}: {s:?}");

        // Stale data is still stale: scans stop (a burst of old ones arrives instead) and
        // the robot stops.
        let rejected_before = feed.statuses.last().unwrap().rejected_scans;
        let old = feed.stamp() - 2_000_000_000;
        for k in 0..4 {
            feed.seq += 1;
            let s = scan(old + k * 50_000_000, feed.seq);
            feed.scans.publish_with(|m| *m = s).unwrap();
        }
        let (s, c) = feed.run_until(10.0, false, |s, c| {
            s.planner_state() == Some(PlannerState::SensorStale) && (c.v_x, c.omega) == (0.0, 0.0)
        });
        assert_eq!(s.planner_state(), Some(PlannerState::SensorStale), "{step}: {s:?}");
        // The old scans did not pass: all four rejected. (The reason may be the odometry's when
        // this process is starved on a loaded machine.)
        assert_eq!(s.rejected_scans - rejected_before, 4, "{step}: {s:?}");
        assert!(
            matches!(s.status_reason(), Some(StatusReason::ScanStale | StatusReason::OdometryStale)),
            "{step}: {s:?}"
        );
        assert_eq!((c.v_x, c.omega), (0.0, 0.0), "{step}");
        // Fresh scans again: navigating.
        let (s, c) = feed.run_until(10.0, true, navigating);
        assert_eq!(s.planner_state(), Some(PlannerState::Navigating), "{step}: {s:?}");
        assert!(moving(&c), "{step}: {c:?}");
    }
    let text = std::fs::read_to_string(&log).unwrap();
    let steps = text.lines().filter(|l| l.contains("clock stepped")).count();
    assert!(steps >= 4, "scan and odometry steps logged twice each:\n{text}");
}
