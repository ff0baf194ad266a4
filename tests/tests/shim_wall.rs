//! The real driver-shim binary on the wall clock in an isolated domain: the test process
//! publishes velocity commands and e-stops and watches pgap/wheel_cmd and pgap/drive_state.
//!
//! Timing assertions use the shim's own cycle stamps (`DriveState::stamp_ns`) against the command
//! stamps, never the test's wall-clock durations, so a loaded machine cannot make them flaky.

use std::io::Read;
use std::process::Stdio;
use std::time::Duration;

use interfaces::msg::{DriveState, drive_flags};
use pgap_tests::TestDomain;
use pgap_tests::shim::{ShimProbe, strip_ansi};

const MS: u64 = 1_000_000;
const UP: Duration = Duration::from_secs(30);
const R: f64 = 0.035;
const HALF_TRACK: f64 = 0.115;

fn has(s: &DriveState, flag: u32) -> bool {
    s.flags & flag != 0
}

/// Spawns the shim with `args` and waits for its first drive state.
fn start(td: &mut TestDomain, probe: &mut ShimProbe, args: &[&str]) {
    td.spawn(td.command("driver-shim").args(args));
    let up = probe.wait_state(UP, |_| {}, |_| true);
    assert!(up.is_some(), "driver-shim published no drive state within {UP:?}");
}

#[test]
fn velocity_commands_become_wheel_commands_and_drive_state() {
    let mut td = TestDomain::new("shdrv");
    let mut probe = ShimProbe::new(&td);
    start(&mut td, &mut probe, &[]);
    let first = probe.state_log[0];
    assert!(has(&first, drive_flags::WATCHDOG_TRIPPED), "no command yet: {first:?}");
    assert_eq!((first.left_rad_s, first.right_rad_s), (0.0, 0.0));

    let reached = probe.wait_state(
        UP,
        |p| {
            p.send(0.3, 0.5);
        },
        |s| s.v_x == 0.3 && s.omega == 0.5,
    );
    let s = reached.expect("the commanded velocity is reached");
    assert!((s.left_rad_s - (0.3 - 0.5 * HALF_TRACK) / R).abs() < 1e-9, "{s:?}");
    assert!((s.right_rad_s - (0.3 + 0.5 * HALF_TRACK) / R).abs() < 1e-9, "{s:?}");
    assert_eq!(s.flags, 0, "within limits, fresh, no e-stop, back end fine: {s:?}");
    assert!(s.command_age_ns < 500 * MS);
    // The sim back end published the same wheel speeds.
    probe.run_for(Duration::from_millis(100), Duration::from_millis(10), |p| {
        p.send(0.3, 0.5);
    });
    let w = *probe.wheel_log.last().expect("wheel commands on pgap/wheel_cmd");
    assert!((w.left_rad_s - s.left_rad_s).abs() < 1e-9 && (w.right_rad_s - s.right_rad_s).abs() < 1e-9, "{w:?}");
    // The ramp up was limited at 1 m/s^2.
    for pair in probe.state_log.windows(2) {
        let dt = (pair[1].stamp_ns - pair[0].stamp_ns) as f64 * 1e-9;
        assert!(pair[1].v_x - pair[0].v_x <= 1.0 * dt + 1e-9, "{pair:?}");
    }
}

#[test]
fn without_fresh_commands_the_watchdog_stops_the_wheels_within_timeout_and_braking() {
    let mut td = TestDomain::new("shwd");
    let mut probe = ShimProbe::new(&td);
    start(&mut td, &mut probe, &[]);
    let mut last_stamp = 0;
    let full = probe.wait_state(UP, |p| last_stamp = p.send(0.5, 0.0), |s| s.v_x == 0.5);
    assert!(full.is_some(), "never reached 0.5 m/s");
    last_stamp = probe.send(0.5, 0.0);
    let from = probe.state_log.len();
    // Silence; wait for zero wheels.
    let stopped =
        probe.wait_state(UP, |_| {}, |s| s.stamp_ns > last_stamp && s.left_rad_s == 0.0 && s.right_rad_s == 0.0);
    let stopped = stopped.expect("the watchdog stopped the wheels");
    probe.run_for(Duration::from_millis(200), Duration::from_millis(10), |_| {});
    // Timeout 0.5 s, then 0.5 m/s at 1.5 m/s^2 = 0.333 s, plus the cycle granularity and room
    // for a cycle delayed by a busy machine (a stall longer than 5 periods brakes as 5 periods).
    let after = stopped.stamp_ns - last_stamp;
    assert!(after <= 500 * MS + 334 * MS + 100 * MS, "stopped {} ms after the last command", after / MS);
    assert!(after > 500 * MS, "stopped before the timeout: {} ms", after / MS);
    let states = &probe.state_log[from..];
    for s in states.iter().filter(|s| s.stamp_ns > last_stamp) {
        let age = s.stamp_ns - last_stamp;
        if age < 490 * MS {
            assert!(!has(s, drive_flags::WATCHDOG_TRIPPED), "tripped at {} ms: {s:?}", age / MS);
        }
        if age > 510 * MS {
            assert!(has(s, drive_flags::WATCHDOG_TRIPPED), "not tripped at {} ms: {s:?}", age / MS);
        }
        if s.stamp_ns >= stopped.stamp_ns {
            assert_eq!((s.left_rad_s, s.right_rad_s), (0.0, 0.0), "stays stopped");
        }
    }
    for pair in states.windows(2) {
        let dt = (pair[1].stamp_ns - pair[0].stamp_ns) as f64 * 1e-9;
        assert!(pair[0].v_x - pair[1].v_x <= 1.5 * dt + 1e-9, "braked harder than 1.5 m/s^2: {pair:?}");
    }
}

#[test]
fn absurd_and_stale_commands_are_rejected_and_counted_and_do_not_move_the_wheels() {
    let mut td = TestDomain::new("shnan");
    let mut probe = ShimProbe::new(&td);
    start(&mut td, &mut probe, &[]);
    let before = probe.state_log.last().unwrap().rejected_commands;
    assert_eq!(before, 0);
    // One at a time: the command topic buffers 4 samples per subscriber and drops the oldest.
    let bad: [(i64, f64, f64); 5] = [
        (0, f64::NAN, 0.0),
        (0, 0.1, f64::INFINITY),
        (0, f64::NEG_INFINITY, f64::NAN),
        (-2_000, 0.2, 0.0), // stale
        (60_000, 0.2, 0.0), // far in the future
    ];
    for (offset_ms, v, omega) in bad {
        let stamp = interfaces::clock::wall_now_ns().saturating_add_signed(offset_ms * MS as i64);
        probe.send_at(stamp, v, omega);
        probe.run_for(Duration::from_millis(30), Duration::from_millis(10), |_| {});
    }
    let counted = probe.wait_state(UP, |_| {}, |s| s.rejected_commands >= 5);
    let s = counted.expect("all five rejections counted");
    assert_eq!(s.rejected_commands, 5);
    probe.run_for(Duration::from_millis(200), Duration::from_millis(10), |_| {});
    for s in &probe.state_log {
        assert_eq!((s.left_rad_s, s.right_rad_s), (0.0, 0.0), "a rejected command moved the wheels: {s:?}");
        assert!(has(s, drive_flags::WATCHDOG_TRIPPED));
    }
    assert!(probe.wheel_log.iter().all(|w| w.left_rad_s == 0.0 && w.right_rad_s == 0.0));
}

#[test]
fn the_estop_stops_at_once_latches_while_commands_continue_and_releases() {
    let mut td = TestDomain::new("shes");
    let mut probe = ShimProbe::new(&td);
    start(&mut td, &mut probe, &[]);
    let moving = probe.wait_state(
        UP,
        |p| {
            p.send(0.4, 0.0);
        },
        |s| s.v_x == 0.4,
    );
    assert!(moving.is_some());
    probe.estop(true);
    let latched = probe.wait_state(
        UP,
        |p| {
            p.send(0.4, 0.0);
        },
        |s| has(s, drive_flags::ESTOP_LATCHED),
    );
    let latched = latched.expect("the e-stop latched");
    assert_eq!((latched.left_rad_s, latched.right_rad_s, latched.v_x), (0.0, 0.0, 0.0), "no ramp: {latched:?}");
    // Commands keep coming for a while: nothing moves.
    let from = probe.state_log.len();
    probe.run_for(Duration::from_millis(500), Duration::from_millis(20), |p| {
        p.send(0.4, 0.0);
    });
    for s in &probe.state_log[from..] {
        assert!(has(s, drive_flags::ESTOP_LATCHED) && s.v_x == 0.0 && s.left_rad_s == 0.0, "{s:?}");
    }
    assert!(probe.wheel_log.last().is_some_and(|w| w.left_rad_s == 0.0 && w.right_rad_s == 0.0));
    // Released: fresh commands drive again, ramped from zero.
    probe.estop(false);
    let again = probe.wait_state(
        UP,
        |p| {
            p.send(0.4, 0.0);
        },
        |s| !has(s, drive_flags::ESTOP_LATCHED) && s.v_x > 0.0,
    );
    let again = again.expect("driving after the release");
    assert!(again.v_x <= 0.05, "ramped from zero after the release: {again:?}");
    assert_eq!(again.rejected_commands, 0);
}

#[test]
fn with_start_latched_a_restarted_shim_does_not_drive_before_a_release() {
    // An e-stop source that is always present (heart-beating its state at 10 Hz) and engaged
    // before the shim starts. iceoryx2 hands the latched message to the new subscriber only on
    // the source's next publish, so `estop.start_latched` closes the window before that.
    let mut td = TestDomain::new("shesr");
    let mut probe = ShimProbe::new(&td);
    probe.estop(true);
    start(&mut td, &mut probe, &["--set", "estop.start_latched=true"]);
    let mut beat = 0u32;
    let mut heartbeat = |p: &mut ShimProbe, engage: bool| {
        beat += 1;
        if beat.is_multiple_of(10) {
            p.estop(engage);
        }
        p.send(0.3, 0.0);
    };
    probe.run_for(Duration::from_millis(600), Duration::from_millis(10), |p| heartbeat(p, true));
    assert!(probe.state_log.len() > 10);
    for s in &probe.state_log {
        assert!(has(s, drive_flags::ESTOP_LATCHED) && s.v_x == 0.0 && s.left_rad_s == 0.0, "{s:?}");
    }
    let driving = probe.wait_state(UP, |p| heartbeat(p, false), |s| s.v_x > 0.0);
    assert!(driving.is_some_and(|s| !has(&s, drive_flags::ESTOP_LATCHED)), "{driving:?}");
}

#[test]
fn sigterm_sends_zero_to_the_motors_and_the_cycle_made_no_heap_allocation() {
    let mut td = TestDomain::new("shterm");
    let mut probe = ShimProbe::new(&td);
    let mut cmd = td.command("driver-shim");
    cmd.env("RUST_LOG", "info").env("NO_COLOR", "1").stderr(Stdio::piped());
    td.spawn(&mut cmd);
    assert!(probe.wait_state(UP, |_| {}, |_| true).is_some(), "driver-shim is not up");
    // Drive for a while (well past the warm-up cycles), still moving when the signal comes.
    let moving = probe.wait_state(
        UP,
        |p| {
            p.send(0.3, 1.0);
        },
        |s| s.cycle > 300 && s.v_x == 0.3,
    );
    assert!(moving.is_some());
    let child = &mut td.children()[0];
    // SAFETY: plain kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().expect("wait for driver-shim");
    let mut log = String::new();
    child.stderr.take().unwrap().read_to_string(&mut log).unwrap();
    let log = strip_ansi(&log);
    assert!(status.success(), "exit status {status}; log:\n{log}");
    probe.poll();
    let last = probe.wheel_log.last().expect("wheel commands");
    assert_eq!((last.left_rad_s, last.right_rad_s), (0.0, 0.0), "the last wheel command is zero");
    let state = probe.state_log.last().unwrap();
    assert_eq!((state.left_rad_s, state.right_rad_s), (0.0, 0.0));
    assert!(log.contains("zero command sent to the motors"), "{log}");
    let summary =
        log.lines().find(|l| l.contains("driver-shim stopped")).unwrap_or_else(|| panic!("no summary:\n{log}"));
    assert!(summary.contains("heap_allocs_after_warmup=0 "), "{summary}");
    eprintln!("{summary}");
}
