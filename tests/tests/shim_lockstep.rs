//! The real driver-shim binary on the simulator's lockstep clock: the test process is the
//! lockstep master and the planner. On simulated time every figure is exact.

use std::time::Duration;

use interfaces::ShutdownFlag;
use interfaces::clock::{LockstepMaster, Participant, ParticipantSet};
use interfaces::msg::{DriveState, drive_flags};
use pgap_tests::TestDomain;
use pgap_tests::shim::ShimProbe;

const MS: u64 = 1_000_000;
const STEP: u64 = 10 * MS;
const T0: u64 = 1_000_000_000;

#[test]
fn on_lockstep_time_commands_act_one_step_after_their_stamp_and_the_watchdog_is_exact() {
    let mut td = TestDomain::new("shlock");
    let mut probe = ShimProbe::new(&td);
    let stop = ShutdownFlag::manual();
    let mut master = LockstepMaster::new(
        &probe.ipc,
        &[Participant::DriverShim],
        Duration::from_nanos(STEP),
        Duration::from_secs(20),
    )
    .unwrap();
    td.spawn(td.command("driver-shim").args(["--set", "clock.mode=lockstep"]));
    assert_eq!(master.start(T0, Duration::from_secs(30), &stop).unwrap(), ParticipantSet::EMPTY);

    // Ticks 1..=50 carry a command "computed at t" (published before the tick, as a planner that
    // ran first would); then silence until tick 150.
    let mut states: Vec<DriveState> = Vec::new();
    for k in 1..=150u64 {
        let t = T0 + k * STEP;
        if k <= 50 {
            probe.send_at(t, 0.3, -1.0);
        }
        let report = master.tick(t, &stop).unwrap();
        assert!(report.missing.is_empty(), "driver-shim missed tick {k}");
        probe.poll();
        states.append(&mut probe.state_log);
    }
    let at =
        |k: u64| *states.iter().find(|s| s.stamp_ns == T0 + k * STEP).unwrap_or_else(|| panic!("no state at tick {k}"));
    // Stamped t, received at t: held; it acts at t + step (1 m/s^2 * 10 ms).
    assert_eq!(at(1).v_x, 0.0);
    assert!(has(&at(1), drive_flags::WATCHDOG_TRIPPED));
    assert!((at(2).v_x - 0.01).abs() < 1e-12, "{:?}", at(2));
    assert!((at(2).omega + 0.03).abs() < 1e-12, "{:?}", at(2));
    assert_eq!(at(2).command_age_ns, STEP);
    // 0.3 m/s at 1 m/s^2: 30 cycles (tick 31); 1 rad/s at 3 rad/s^2: 34 cycles (tick 35).
    assert!((at(30).v_x - 0.29).abs() < 1e-12 && at(31).v_x == 0.3, "{:?}", at(31));
    assert!(at(34).omega > -1.0 && at(35).omega == -1.0, "{:?} {:?}", at(34), at(35));
    // The last command (stamp tick 50) is used from tick 51; fresh up to an age of 0.5 s.
    assert!(!has(&at(100), drive_flags::WATCHDOG_TRIPPED) && at(100).v_x == 0.3);
    assert_eq!(at(100).command_age_ns, 500 * MS);
    let tripped = at(101);
    assert!(has(&tripped, drive_flags::WATCHDOG_TRIPPED), "{tripped:?}");
    assert!((tripped.v_x - (0.3 - 1.5 * 0.01)).abs() < 1e-12, "braking at 1.5 m/s^2: {tripped:?}");
    // 0.3 m/s at 1.5 m/s^2: 20 cycles; 1 rad/s at 3 rad/s^2: 34.
    assert!(at(119).v_x > 0.0 && at(120).v_x == 0.0, "{:?} {:?}", at(119), at(120));
    assert!(at(133).omega < 0.0 && at(134).omega == 0.0, "{:?} {:?}", at(133), at(134));
    assert_eq!((at(150).left_rad_s, at(150).right_rad_s), (0.0, 0.0));
    // One state per tick, in order, none skipped.
    let stamps: Vec<u64> = states.iter().map(|s| s.stamp_ns).collect();
    let expected: Vec<u64> = (0..=150).map(|k| T0 + k * STEP).collect();
    assert_eq!(stamps, expected);
    // The simulator's wheel commands carry the same values and the simulated stamps.
    let w = probe.wheel_log.iter().find(|w| w.stamp_ns == T0 + 31 * STEP).expect("wheel command at tick 31");
    assert!((w.left_rad_s - at(31).left_rad_s).abs() < 1e-12 && (w.right_rad_s - at(31).right_rad_s).abs() < 1e-12);
    stop.set();
}

fn has(s: &DriveState, flag: u32) -> bool {
    s.flags & flag != 0
}
