//! The real driver-shim binary as the odometry publisher: wheel feedback in (the `sim` back
//! end's `pgap/wheel_state`, or an emulated ODrive answering its feedback queries on a
//! pseudo-terminal), `pgap/odom` out, and a second live publisher of `pgap/odom` reported.

use std::fs::File;
use std::process::Stdio;
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::{Odometry, WheelState};
use interfaces::{Ipc, topics};
use pgap_tests::odrive::Pty;
use pgap_tests::{TestDomain, eventually};

const R: f64 = 0.035;
const B: f64 = 0.23;

fn wheel_state(stamp_ns: u64, seq: u64, left: (f64, f64), right: (f64, f64)) -> WheelState {
    WheelState {
        stamp_ns,
        seq,
        left_position_rad: left.0,
        left_velocity_rad_s: left.1,
        right_position_rad: right.0,
        right_velocity_rad_s: right.1,
        error: 0,
        _reserved: 0,
    }
}

/// The closed-form pose after constant wheel speeds turned the wheels by `dl`, `dr` [rad] from
/// (x0, y0, 0).
fn arc(x0: f64, y0: f64, dl: f64, dr: f64) -> (f64, f64, f64) {
    let ds = 0.5 * R * (dl + dr);
    let th = R * (dr - dl) / B;
    if th.abs() < 1e-12 {
        return (x0 + ds, y0, 0.0);
    }
    let rad = ds / th;
    (x0 + rad * th.sin(), y0 + rad * (1.0 - th.cos()), th)
}

#[test]
fn the_sim_back_end_integrates_the_wheel_states_into_odometry_along_the_exact_arc() {
    let mut td = TestDomain::new("shodom");
    let ipc = Ipc::open(td.domain(), "odom-probe").unwrap();
    let wheels = ipc.publisher(&topics::WHEEL_STATE).unwrap();
    let odom = ipc.subscriber(&topics::ODOM).unwrap();
    td.spawn(td.command("driver-shim").args([
        "--set",
        "odometry.publish=true",
        "--set",
        "odometry.initial_x=1.0",
        "--set",
        "odometry.initial_y=2.0",
    ]));
    let mut seen: Vec<Odometry> = Vec::new();
    let mut seq = 0;
    // At rest until the shim answers: its first reading (zero angles) is the reference.
    let up = eventually(Duration::from_secs(30), || {
        seq += 1;
        wheels.publish(&wheel_state(wall_now_ns(), seq, (0.0, 0.0), (0.0, 0.0))).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        odom.drain(|o| seen.push(*o)).unwrap();
        (!seen.is_empty()).then_some(())
    });
    assert!(up.is_some(), "no odometry from the shim");
    assert_eq!((seen[0].pose.x, seen[0].pose.y, seen[0].pose.yaw), (1.0, 2.0, 0.0));
    // Constant wheel speeds (5 and 8 rad/s): a left arc, sampled wherever the cycles fall.
    let t0 = wall_now_ns();
    let mut stamps = Vec::new();
    let end = Instant::now() + Duration::from_millis(800);
    while Instant::now() < end {
        let t = wall_now_ns();
        let s = (t - t0) as f64 * 1e-9;
        seq += 1;
        wheels.publish(&wheel_state(t, seq, (5.0 * s, 5.0), (8.0 * s, 8.0))).unwrap();
        stamps.push(t);
        if seq % 20 == 0 {
            // Bad readings are rejected and change nothing.
            wheels.publish(&wheel_state(t + 1, seq, (f64::NAN, 5.0), (8.0 * s, 8.0))).unwrap();
        }
        std::thread::sleep(Duration::from_millis(7));
        odom.drain(|o| seen.push(*o)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    odom.drain(|o| seen.push(*o)).unwrap();
    let moving: Vec<&Odometry> = seen.iter().filter(|o| o.stamp_ns > t0).collect();
    assert!(moving.len() > 20, "{} odometry messages while driving", moving.len());
    for o in &moving {
        assert!(stamps.contains(&o.stamp_ns), "stamped with a reading's time: {o:?}");
        let s = (o.stamp_ns - t0) as f64 * 1e-9;
        let (x, y, yaw) = arc(1.0, 2.0, 5.0 * s, 8.0 * s);
        let p = o.pose;
        assert!(
            (p.x - x).abs() < 1e-9 && (p.y - y).abs() < 1e-9 && (p.yaw - yaw).abs() < 1e-9,
            "{o:?} vs {x} {y} {yaw}"
        );
        assert!((o.twist.v_x - R * 6.5).abs() < 1e-12 && (o.twist.omega - R * 3.0 / B).abs() < 1e-12, "{o:?}");
    }
    assert!(moving.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns && w[1].seq > w[0].seq));
}

#[test]
fn a_second_live_odometry_publisher_is_refused_at_start_and_reported_while_running() {
    let scratch = std::env::temp_dir().join(format!("pgap-shim-odom-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    // Refused at start: another live process publishes pgap/odom.
    {
        let td = TestDomain::new("shodom2");
        let ipc = Ipc::open(td.domain(), "odom-other").unwrap();
        let _other = ipc.publisher(&topics::ODOM).unwrap();
        let out = td.command("driver-shim").args(["--set", "odometry.publish=true"]).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("pgap/odom"), "{err}");
    }
    // While running: an error naming the topic.
    let mut td = TestDomain::new("shodom3");
    let log = scratch.join("shim.log");
    td.spawn(
        td.command("driver-shim")
            .args(["--set", "odometry.publish=true"])
            .env("NO_COLOR", "1")
            .stdout(Stdio::null())
            .stderr(File::create(&log).unwrap()),
    );
    let ipc = Ipc::open(td.domain(), "odom-late").unwrap();
    let drive = ipc.subscriber(&topics::DRIVE_STATE).unwrap();
    let running = eventually(Duration::from_secs(30), || {
        std::thread::sleep(Duration::from_millis(20));
        let mut any = false;
        drive.drain(|_| any = true).unwrap();
        any.then_some(())
    });
    assert!(running.is_some(), "the shim did not start");
    let _second = ipc.publisher(&topics::ODOM).unwrap();
    let reported = eventually(Duration::from_secs(10), || {
        std::thread::sleep(Duration::from_millis(100));
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        (text.contains("ERROR") && text.contains("pgap/odom")).then_some(text)
    });
    let _ = std::fs::remove_dir_all(&scratch);
    assert!(reported.is_some(), "no error naming pgap/odom");
}

/// An ODrive whose motors turn at `turns_per_s` (left, right): answers "f N" with position and
/// velocity, "r axisN.error" with 0, and takes every other line silently.
struct Emulator {
    pending: Vec<u8>,
    started: Instant,
    turns_per_s: (f64, f64),
    answered: usize,
}

impl Emulator {
    fn serve(&mut self, pty: &Pty) {
        pty.read_now(&mut self.pending);
        // One time per batch: both motors' answers to one frame's queries agree.
        let t = (self.started.elapsed().as_secs_f64() * 1e3).round() * 1e-3;
        while let Some(i) = self.pending.iter().position(|b| *b == b'\n') {
            let line: Vec<u8> = self.pending.drain(..=i).collect();
            let line = String::from_utf8_lossy(&line[..line.len() - 1]).into_owned();
            let answer = match line.as_str() {
                "f 0" => Some(format!("{:.6} {:.6}\n", self.turns_per_s.0 * t, self.turns_per_s.0)),
                "f 1" => Some(format!("{:.6} {:.6}\n", self.turns_per_s.1 * t, self.turns_per_s.1)),
                "r axis0.error" | "r axis1.error" => Some("0\n".to_owned()),
                _ => None,
            };
            if let Some(a) = answer {
                pty.write(&a);
                self.answered += 1;
            }
        }
    }
}

#[test]
fn the_odrive_back_end_reads_the_encoders_over_the_serial_link_into_odometry() {
    let mut td = TestDomain::new("shodrodo");
    let ipc = Ipc::open(td.domain(), "odrive-odom").unwrap();
    let odom = ipc.subscriber(&topics::ODOM).unwrap();
    let pty = Pty::open();
    let device = format!("backend.odrive.device=\"{}\"", pty.slave_path);
    td.spawn(td.command("driver-shim").args([
        "--set",
        "backend.kind=\"odrive\"",
        "--set",
        &device,
        "--set",
        "odometry.publish=true",
    ]));
    // Both motors at one turn per second: straight ahead at 2 pi r = 0.2199 m/s.
    let mut emu = Emulator { pending: Vec::new(), started: Instant::now(), turns_per_s: (1.0, 1.0), answered: 0 };
    let mut seen: Vec<Odometry> = Vec::new();
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end && seen.iter().filter(|o| o.pose.x > 0.05).count() < 10 {
        emu.serve(&pty);
        odom.drain(|o| seen.push(*o)).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(emu.answered > 20, "the shim asked for feedback: {} answers", emu.answered);
    let moving: Vec<&Odometry> = seen.iter().filter(|o| o.pose.x > 0.05).collect();
    assert!(moving.len() >= 10, "odometry from the encoders: {seen:?}");
    for o in &moving {
        assert!((o.twist.v_x - std::f64::consts::TAU * R).abs() < 1e-6, "{o:?}");
        let straight = o.pose.y.abs() < 1e-6 && o.pose.yaw.abs() < 1e-6 && o.twist.omega.abs() < 1e-9;
        assert!(straight, "equal wheels drive straight: {o:?}");
    }
    assert!(seen.windows(2).all(|w| w[1].stamp_ns > w[0].stamp_ns && w[1].pose.x >= w[0].pose.x));
}
