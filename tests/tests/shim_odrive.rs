//! The real driver-shim binary with the `odrive` back end on a pseudo-terminal: the test reads
//! the ASCII frames an ODrive would receive.

use std::time::{Duration, Instant};

use interfaces::msg::drive_flags;
use pgap_tests::TestDomain;
use pgap_tests::odrive::Pty;
use pgap_tests::shim::ShimProbe;

/// Complete frames (4 lines) in `text`, as (left turns/s, right turns/s).
fn frames(text: &str) -> Vec<(f64, f64)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i + 4 <= lines.len() {
        let l = lines[i].strip_prefix("v 0 ").and_then(|r| r.strip_suffix(" 0"));
        let r = lines[i + 1].strip_prefix("v 1 ").and_then(|r| r.strip_suffix(" 0"));
        if let (Some(l), Some(r), "u 0", "u 1") = (l, r, lines[i + 2], lines[i + 3]) {
            out.push((l.parse().unwrap(), r.parse().unwrap()));
            i += 4;
        } else {
            i += 1;
        }
    }
    out
}

#[test]
fn the_odrive_back_end_sends_velocity_setpoints_and_watchdog_feeds_and_zero_on_exit() {
    let mut td = TestDomain::new("shodr");
    let mut probe = ShimProbe::new(&td);
    let pty = Pty::open();
    let device = format!("backend.odrive.device=\"{}\"", pty.slave_path);
    td.spawn(td.command("driver-shim").args([
        "--set",
        "backend.kind=\"odrive\"",
        "--set",
        &device,
        "--set",
        "backend.odrive.right_direction=-1",
    ]));
    let mut bytes = Vec::new();
    // 0.35 m/s straight: 10 rad/s per wheel = 1.5915 turns/s, right motor mirrored.
    let reached = probe.wait_state(
        Duration::from_secs(30),
        |p| {
            p.send(0.35, 0.0);
            pty.read_now(&mut bytes);
        },
        |s| s.v_x == 0.35,
    );
    let s = reached.expect("the shim reached the command");
    assert_eq!(s.flags & drive_flags::BACKEND_FAULT, 0, "{s:?}");
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        pty.read_now(&mut bytes);
        let f = frames(&String::from_utf8_lossy(&bytes));
        if f.last() == Some(&(1.5915, -1.5915)) {
            break;
        }
        assert!(Instant::now() < deadline, "no full-speed frame; last frames {:?}", &f[f.len().saturating_sub(3)..]);
        probe.send(0.35, 0.0);
        std::thread::sleep(Duration::from_millis(10));
    }
    let text = String::from_utf8_lossy(&bytes).into_owned();
    for line in text.lines() {
        let query = line == "f 0" || line == "f 1" || line == "r axis0.error" || line == "r axis1.error";
        let ok = query || line.starts_with("v 0 ") || line.starts_with("v 1 ") || line == "u 0" || line == "u 1";
        assert!(ok, "unexpected line {line:?}");
    }
    // The ramp reached the motors: setpoints rose from zero, never above the target.
    let f = frames(&text);
    assert!(f.len() > 10);
    assert!(f.iter().all(|(l, r)| *l >= 0.0 && *l <= 1.5915 && *r == -*l));

    // SIGTERM: the last frame is zero.
    let child = &mut td.children()[0];
    // SAFETY: plain kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    assert!(child.wait().unwrap().success());
    pty.read_now(&mut bytes);
    let f = frames(&String::from_utf8_lossy(&bytes));
    assert_eq!(f.last(), Some(&(0.0, 0.0)), "zero on exit");
}
