//! `sim-feeder serve` as a daemon: in lockstep with this test as the only participant (sensor
//! rates on the tick grid, the lidar's beam convention, the command latency of one step), and on
//! the wall clock.

use std::process::Stdio;
use std::time::Duration;

use interfaces::clock::{CycleTimer, Participant};
use interfaces::msg::{LaserScan, Odometry, VelocityCommand};
use interfaces::{Ipc, ShutdownFlag, topics};
use pgap_tests::TestDomain;
use pgap_tests::sim::{Scratch, write_world};

#[test]
fn in_lockstep_the_daemon_publishes_on_the_tick_grid_and_follows_commands_one_step_later() {
    let mut td = TestDomain::new("svls");
    let dir = Scratch::new("serve");
    write_world(&dir.0);
    let map = dir.0.join("room.yaml");
    let ipc = Ipc::open(td.domain(), "serve-test").unwrap();
    let scans = ipc.subscriber(&topics::SCAN).unwrap();
    let odoms = ipc.subscriber(&topics::ODOM).unwrap();
    let cmds = ipc.publisher(&topics::CMD_VEL).unwrap();
    let mut timer = CycleTimer::lockstep(&ipc, Participant::Tool, Duration::from_millis(10)).unwrap();
    let mut serve = td.command("sim-feeder");
    serve
        .args([
            "serve",
            "--start",
            "1.0,3.2,0",
            "--robot",
            "unicycle",
            "--set",
            "clock.mode=lockstep",
            "--participants",
            "tool",
        ])
        .args(["--duration", "3"])
        .arg("--map")
        .arg(&map)
        .stdout(Stdio::null());
    td.spawn(&mut serve);

    let stop = ShutdownFlag::manual();
    let (mut scan_times, mut odom_log) = (Vec::new(), Vec::<(u64, Odometry)>::new());
    let mut first_scan = None::<LaserScan>;
    let mut t0 = None;
    let mut last = 0;
    while let Some(tick) = timer.wait(&stop).unwrap() {
        let start = *t0.get_or_insert(tick.now_ns);
        let since_ms = (tick.now_ns - start) / 1_000_000;
        scans
            .drain(|s| {
                scan_times.push((s.stamp_ns - start) / 1_000_000);
                first_scan.get_or_insert(*s);
            })
            .unwrap();
        odoms.drain(|o| odom_log.push((tick.now_ns, *o))).unwrap();
        // One command, computed at t0 + 500 ms: 1 m/s for as long as it is fresh (0.5 s).
        if since_ms == 500 {
            cmds.publish(&VelocityCommand { stamp_ns: tick.now_ns, seq: 1, v_x: 1.0, v_y: 0.0, omega: 0.0 }).unwrap();
        }
        timer.done().unwrap();
        last = since_ms;
        if since_ms >= 1_990 {
            break;
        }
    }
    assert_eq!(t0, Some(1_000_000_000), "simulated time starts at 1 s");
    assert!(last >= 1_990);
    // 30 Hz on the 10 ms grid: 0, 40, 70, 100, ... ms; 60 scans in 2 s.
    assert_eq!(&scan_times[..4], &[0, 40, 70, 100]);
    assert_eq!(scan_times.len(), 60, "{scan_times:?}");
    // 50 Hz: every second tick, each seen at the tick it is stamped with.
    assert_eq!(odom_log.len(), 100);
    assert!(odom_log.iter().all(|(t, o)| *t == o.stamp_ns && (o.stamp_ns - 1_000_000_000) % 20_000_000 == 0));
    // REP-117 beams: 3840 over the full turn from -pi; beam 1920 looks forward at the east wall
    // (inner face at x = 5.95 m, from x = 1.0 m).
    let s = first_scan.unwrap();
    assert_eq!(s.beam_count, 3840);
    assert!((s.angle_min + std::f32::consts::PI).abs() < 1e-6);
    assert!((s.angle_increment - std::f32::consts::TAU / 3840.0).abs() < 1e-9);
    assert!((s.ranges[1920] - 4.95).abs() < 1e-4, "{}", s.ranges[1920]);
    // The command stamped at 500 ms moves the base from the 510 ms step on: odometry at 520 ms
    // shows 10 ms of motion, and the base stops again once the command is 0.5 s old.
    let at = |ms: u64| odom_log.iter().find(|(t, _)| *t == 1_000_000_000 + ms * 1_000_000).unwrap().1;
    assert_eq!(at(500).pose.x, 1.0);
    assert_eq!(at(500).pose.y, 3.2);
    assert!((at(520).pose.x - 1.01).abs() < 1e-9, "{:?}", at(520));
    assert!((at(1_200).pose.x - 1.5).abs() < 1e-9, "{:?}", at(1_200));
    assert_eq!(at(1_980).pose.x, at(1_200).pose.x);
}

#[test]
fn on_the_wall_clock_the_daemon_streams_scans_and_stops_after_its_duration() {
    let mut td = TestDomain::new("svwall");
    let dir = Scratch::new("servewall");
    write_world(&dir.0);
    let ipc = Ipc::open(td.domain(), "serve-wall-test").unwrap();
    let scans = ipc.subscriber(&topics::SCAN).unwrap();
    let mut serve = td.command("sim-feeder");
    serve
        .args(["serve", "--start", "1.0,3.2,0", "--fov", "60", "--duration", "2"])
        .arg("--map")
        .arg(dir.0.join("room.yaml"))
        .stdout(Stdio::null());
    td.spawn(&mut serve);
    let (mut count, mut beams) = (0, 0);
    let stamp_ok = pgap_tests::eventually(Duration::from_secs(30), || {
        scans
            .drain(|s| {
                count += 1;
                beams = s.beam_count;
            })
            .unwrap();
        (count >= 5).then_some(())
    });
    assert!(stamp_ok.is_some(), "no scans from sim-feeder serve");
    assert_eq!(beams, 640, "60 degrees at the benchmark's resolution");
    let status = pgap_tests::eventually(Duration::from_secs(30), || td.children()[0].try_wait().unwrap());
    assert_eq!(status.and_then(|s| s.code()), Some(0));
}
