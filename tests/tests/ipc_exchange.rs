//! Two real processes in an isolated domain exchange every message type, and a topic opened with
//! an incompatible type or QoS fails with an error that names it.

use std::time::{Duration, Instant};

use interfaces::msg::*;
use interfaces::topics::{self, Qos, Topic};
use interfaces::{Ipc, Publisher};
use pgap_tests::TestDomain;

/// Publishes `msg` until the `pgap-topic echo` child prints it, and returns what it printed.
fn echo_round_trip<T: Message + PartialEq>(td: &mut TestDomain, ipc: &Ipc, topic: &'static Topic<T>, msg: T) {
    let short = topic.name.rsplit('/').next().unwrap();
    let lines = td.spawn_lines(td.command("pgap-topic").args(["echo", short, "--count", "1", "--timeout", "30"]));
    let publisher: Publisher<T> = ipc.publisher(topic).unwrap();
    let started = Instant::now();
    let line = loop {
        publisher.publish(&msg).unwrap();
        if let Some(line) = lines.next_within(Duration::from_millis(50)) {
            break line;
        }
        assert!(started.elapsed() < Duration::from_secs(30), "no echo on {}", topic.name);
    };
    let back: T = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{}: {e}: {line}", topic.name));
    assert_eq!(back, msg, "{} changed on the way", topic.name);
}

#[test]
fn every_message_type_crosses_from_this_process_to_another() {
    let mut td = TestDomain::new("xchg");
    let ipc = Ipc::open(td.domain(), "exchange-test").unwrap();

    let mut scan = LaserScan {
        stamp_ns: 11,
        seq: 1,
        mount_x: 0.1,
        angle_min: -1.0,
        angle_increment: 0.001,
        range_min: 0.05,
        range_max: 5.0,
        beam_count: MAX_BEAMS as u32,
        ..LaserScan::EMPTY
    };
    for (i, r) in scan.ranges.iter_mut().enumerate() {
        *r = (i % 97) as f32 * 0.05;
    }
    echo_round_trip(&mut td, &ipc, &topics::SCAN, scan);
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::ODOM,
        Odometry {
            stamp_ns: 12,
            seq: 2,
            pose: Pose2D { x: 1.0, y: 2.0, yaw: 0.5 },
            twist: Twist2D { v_x: 0.3, v_y: 0.0, omega: 0.1 },
        },
    );
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::CMD_VEL,
        VelocityCommand { stamp_ns: 13, seq: 3, v_x: 0.4, v_y: 0.0, omega: -0.2 },
    );
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::WHEEL_CMD,
        WheelCommand { stamp_ns: 14, seq: 4, left_rad_s: 3.0, right_rad_s: 4.0 },
    );
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::GOAL,
        NavGoal { stamp_ns: 15, goal_id: 9, x: 8.0, y: -1.5, yaw: 0.0, tolerance: 0.5, command: 0, frame: 0 },
    );
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::PLANNER_STATUS,
        PlannerStatus {
            stamp_ns: 16,
            cycle: 5,
            goal_id: 9,
            state: PlannerState::Navigating.code(),
            compute_ns: 123_000,
            gaps: 3,
            trajectories_evaluated: 3,
            trajectories_feasible: 2,
            distance_to_goal: 4.25,
            ..Default::default()
        },
    );
    let mut traj = Trajectory { stamp_ns: 17, goal_id: 9, score: -2.5, pose_count: 2, ..Trajectory::EMPTY };
    traj.poses[1] = TrajectoryPose { x: 0.5, y: 0.25, yaw: 0.125 };
    echo_round_trip(&mut td, &ipc, &topics::TRAJECTORY, traj);
    echo_round_trip(
        &mut td,
        &ipc,
        &topics::DRIVE_STATE,
        DriveState {
            stamp_ns: 18,
            cycle: 6,
            left_rad_s: 1.0,
            right_rad_s: 1.5,
            v_x: 0.2,
            omega: 0.1,
            flags: drive_flags::LIMITING,
            ..Default::default()
        },
    );
    echo_round_trip(&mut td, &ipc, &topics::ESTOP, EmergencyStop { stamp_ns: 19, engage: 1, source: 7 });
    echo_round_trip(&mut td, &ipc, &topics::SIM_CLOCK, SimClock { stamp_ns: 20, tick: 2, step_ns: 10_000_000 });
}

#[test]
fn messages_published_by_another_process_arrive_intact() {
    let mut td = TestDomain::new("rev");
    let ipc = Ipc::open(td.domain(), "reverse-test").unwrap();
    let goals = ipc.subscriber(&topics::GOAL).unwrap();
    let scans = ipc.subscriber(&topics::SCAN).unwrap();

    let goal = NavGoal { stamp_ns: 5, goal_id: 3, x: -2.0, y: 7.5, yaw: 1.0, tolerance: 0.25, command: 0, frame: 0 };
    let mut scan = LaserScan {
        stamp_ns: 6,
        seq: 8,
        angle_min: -0.5,
        angle_increment: 0.01,
        range_min: 0.1,
        range_max: 4.0,
        beam_count: 100,
        ..LaserScan::EMPTY
    };
    scan.ranges[..100].iter_mut().enumerate().for_each(|(i, r)| *r = 0.5 + i as f32 * 0.01);
    for json in [serde_json::to_string(&goal).unwrap(), serde_json::to_string(&scan).unwrap()] {
        let topic = if json.contains("goal_id") { "goal" } else { "scan" };
        td.spawn(td.command("pgap-topic").args(["pub", topic, &json, "--repeat", "200", "--rate", "50"]));
    }
    let (mut got_goal, mut got_scan) = (None, None);
    let ok = pgap_tests::eventually(Duration::from_secs(30), || {
        goals.drain(|g| got_goal = Some(*g)).unwrap();
        let mut s = LaserScan::EMPTY;
        if scans.latest_into(&mut s).unwrap() {
            got_scan = Some(s);
        }
        (got_goal.is_some() && got_scan.is_some()).then_some(())
    });
    assert!(ok.is_some(), "nothing arrived from pgap-topic pub");
    assert_eq!(got_goal.unwrap(), goal);
    assert_eq!(got_scan.unwrap(), scan);
}

#[test]
fn opening_a_topic_with_an_incompatible_type_or_qos_names_the_topic() {
    let mut td = TestDomain::new("incmp");
    let ipc = Ipc::open(td.domain(), "incompatible-test").unwrap();
    // Another process owns pgap/scan with the real LaserScan type; make sure it is up first.
    let scan = LaserScan { stamp_ns: 0, angle_increment: 0.01, range_max: 5.0, beam_count: 1, ..LaserScan::EMPTY };
    let json = serde_json::to_string(&scan).unwrap();
    td.spawn(td.command("pgap-topic").args(["pub", "scan", &json, "--repeat", "3000", "--rate", "100"]));
    let sub = ipc.subscriber(&topics::SCAN).unwrap();
    let mut s = LaserScan::EMPTY;
    assert!(
        pgap_tests::eventually(Duration::from_secs(30), || sub.latest_into(&mut s).unwrap().then_some(())).is_some()
    );

    static WRONG_TYPE: Topic<Odometry> = Topic::new("pgap/scan", topics::SENSOR_QOS);
    let err = ipc.subscriber(&WRONG_TYPE).unwrap_err().to_string();
    assert!(err.contains("'pgap/scan'"), "{err}");
    assert!(err.contains("pgap::Odometry.v1"), "{err}");
    assert!(err.contains("different message type"), "{err}");

    static WRONG_OVERFLOW: Topic<LaserScan> =
        Topic::new("pgap/scan", Qos { safe_overflow: false, ..topics::SENSOR_QOS });
    let err = ipc.publisher(&WRONG_OVERFLOW).unwrap_err().to_string();
    assert!(err.contains("'pgap/scan'") && err.contains("overflow"), "{err}");

    static TOO_DEEP: Topic<LaserScan> = Topic::new("pgap/scan", Qos { history_size: 64, ..topics::SENSOR_QOS });
    let err = ipc.subscriber(&TOO_DEEP).unwrap_err().to_string();
    assert!(err.contains("'pgap/scan'") && err.contains("QoS"), "{err}");
}
