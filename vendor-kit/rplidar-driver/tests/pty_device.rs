//! The real pgap-rplidar binary against an emulated RPLIDAR on a pseudo-terminal, feeding a real
//! planner-service: the emulator answers the protocol's requests and streams a ring of walls 2.5 m
//! away with an opening ahead, then corrupts bytes, stalls its stream, and is unplugged (its
//! pseudo-terminal closed and its device name removed) and plugged in again. The driver keeps
//! publishing through corruption, restarts a stalled device, reconnects to a replugged one, and
//! the planner reports the scan stale while there is none.

use std::ffi::CStr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering::SeqCst};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::{LaserScan, NavGoal, Odometry, PlannerState, PlannerStatus, StatusReason};
use interfaces::{Ipc, topics, validate};
use pgap_tests::TestDomain;
use rplidar_driver::protocol::{Cabin, Capsule, Descriptor, FULL_TURN_Q6, Measurement, encode_capsule, encode_node};

/// What the test asks of the emulated device, and what it saw.
#[derive(Default)]
struct Control {
    plugged: AtomicBool,
    corrupt: AtomicBool,
    stall: AtomicBool,
    stop: AtomicBool,
    scan_requests: AtomicU32,
    health_requests: AtomicU32,
    last_pwm: AtomicU32,
}

/// The world as the device sees it: device angle clockwise [deg] → distance [mm] (0: no return).
fn world_mm(angle_cw_deg: f64) -> u32 {
    let ccw = -angle_cw_deg.to_radians();
    let a = ccw.sin().atan2(ccw.cos());
    if a.abs() < 0.5 { 0 } else { 2500 }
}

struct Pty {
    master: libc::c_int,
}

impl Pty {
    /// A new pseudo-terminal whose slave is reachable as `link`.
    fn open(link: &Path) -> Self {
        // SAFETY: plain libc calls on a descriptor we own; `name` is a valid buffer of its length.
        unsafe {
            let master = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
            assert!(master >= 0, "posix_openpt");
            assert_eq!(libc::grantpt(master), 0);
            assert_eq!(libc::unlockpt(master), 0);
            let mut name = [0 as libc::c_char; 128];
            assert_eq!(libc::ptsname_r(master, name.as_mut_ptr(), name.len()), 0);
            let slave = CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned();
            let _ = std::fs::remove_file(link);
            std::os::unix::fs::symlink(slave, link).unwrap();
            Self { master }
        }
    }

    fn read(&self, out: &mut Vec<u8>) {
        let mut buf = [0u8; 1024];
        loop {
            // SAFETY: `buf` is valid for writes of its length. EIO (no slave open) reads as empty.
            let n = unsafe { libc::read(self.master, buf.as_mut_ptr().cast(), buf.len()) };
            if n <= 0 {
                return;
            }
            out.extend_from_slice(&buf[..n as usize]);
        }
    }

    fn write(&self, bytes: &[u8]) {
        let mut off = 0;
        let deadline = Instant::now() + Duration::from_millis(200);
        while off < bytes.len() && Instant::now() < deadline {
            // SAFETY: the slice is valid for reads of its length.
            let n = unsafe { libc::write(self.master, bytes[off..].as_ptr().cast(), bytes.len() - off) };
            if n > 0 {
                off += n as usize;
            } else {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        // SAFETY: closing our own descriptor once.
        unsafe { libc::close(self.master) };
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Streaming {
    Off,
    Standard,
    Express,
}

/// The emulated device: 10 revolutions per second; standard scan 360 nodes per turn, express
/// 720 measurements per turn (a capsule every 16 degrees).
fn emulator(link: PathBuf, ctl: Arc<Control>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut pty: Option<Pty> = None;
        let mut req = Vec::new();
        let mut streaming = Streaming::Off;
        let mut phase_q6: f64 = 0.0; // device angle of the next measurement
        let mut last = Instant::now();
        let mut counter = 0u64;
        while !ctl.stop.load(SeqCst) {
            std::thread::sleep(Duration::from_millis(5));
            let want = ctl.plugged.load(SeqCst);
            if want && pty.is_none() {
                pty = Some(Pty::open(&link));
                streaming = Streaming::Off;
                req.clear();
            } else if !want && pty.is_some() {
                let _ = std::fs::remove_file(&link);
                pty = None;
            }
            let Some(p) = pty.as_ref() else { continue };
            p.read(&mut req);
            // Requests: A5 cmd [size payload checksum].
            while let Some(i) = req.iter().position(|b| *b == 0xA5) {
                req.drain(..i);
                if req.len() < 2 {
                    break;
                }
                let cmd = req[1];
                let len = if cmd & 0x80 != 0 {
                    if req.len() < 3 {
                        break;
                    }
                    4 + req[2] as usize
                } else {
                    2
                };
                if req.len() < len {
                    break;
                }
                let frame: Vec<u8> = req.drain(..len).collect();
                match cmd {
                    0x25 | 0x40 => streaming = Streaming::Off,
                    0x52 => {
                        ctl.health_requests.fetch_add(1, SeqCst);
                        p.write(&Descriptor::HEALTH.encode());
                        p.write(&[0, 0, 0]);
                    }
                    0x50 => {
                        p.write(&Descriptor::INFO.encode());
                        let mut info = [0u8; 20];
                        info[..4].copy_from_slice(&[0x18, 29, 1, 7]);
                        info[4..].copy_from_slice(b"EMULATED-RPLIDAR");
                        p.write(&info);
                    }
                    0x20 => {
                        ctl.scan_requests.fetch_add(1, SeqCst);
                        ctl.stall.store(false, SeqCst);
                        p.write(&Descriptor::SCAN.encode());
                        streaming = Streaming::Standard;
                    }
                    0x82 => {
                        ctl.scan_requests.fetch_add(1, SeqCst);
                        ctl.stall.store(false, SeqCst);
                        p.write(&Descriptor::EXPRESS_SCAN.encode());
                        streaming = Streaming::Express;
                    }
                    0xF0 if frame.len() >= 5 => {
                        ctl.last_pwm.store(u32::from(u16::from_le_bytes([frame[3], frame[4]])), SeqCst);
                    }
                    _ => {}
                }
            }
            // Measurements for the time that passed: 10 turns per second.
            let dt = last.elapsed().as_secs_f64().min(0.05);
            last = Instant::now();
            if streaming == Streaming::Off || ctl.stall.load(SeqCst) {
                continue;
            }
            let mut out = Vec::new();
            let step_q6 = if streaming == Streaming::Standard { 64.0 } else { 32.0 };
            let per_unit = if streaming == Streaming::Standard { 1.0 } else { 32.0 };
            let mut budget = dt * 10.0 * f64::from(FULL_TURN_Q6) / step_q6 / per_unit;
            while budget >= 1.0 {
                budget -= 1.0;
                counter += 1;
                let a = phase_q6.rem_euclid(f64::from(FULL_TURN_Q6));
                if streaming == Streaming::Standard {
                    let start = a < step_q6;
                    let mm = world_mm(a / 64.0);
                    let m = Measurement {
                        angle_q6: a as u32,
                        distance_q2: mm * 4,
                        quality: if mm > 0 { 40 } else { 0 },
                        start,
                    };
                    out.extend_from_slice(&encode_node(&m));
                    phase_q6 += step_q6;
                } else {
                    let mut cabins = [Cabin::default(); 16];
                    for (k, c) in cabins.iter_mut().enumerate() {
                        let a1 = (a + (2 * k) as f64 * step_q6) / 64.0;
                        let a2 = (a + (2 * k + 1) as f64 * step_q6) / 64.0;
                        *c = Cabin {
                            distance1_mm: world_mm(a1) as u16,
                            distance2_mm: world_mm(a2) as u16,
                            ..Default::default()
                        };
                    }
                    let cap = Capsule { start_angle_q6: a as u16, new_scan: false, cabins };
                    out.extend_from_slice(&encode_capsule(&cap));
                    phase_q6 += 32.0 * step_q6;
                }
                // Line noise: every 40th unit a flipped byte and a spurious one.
                if ctl.corrupt.load(SeqCst) && counter.is_multiple_of(40) {
                    let n = out.len();
                    out[n - 3] ^= 0x5A;
                    out.insert(n - 1, 0xA5);
                }
            }
            // Keep the fractional budget by moving the clock back.
            last -= Duration::from_secs_f64(budget / (10.0 * f64::from(FULL_TURN_Q6) / step_q6 / per_unit));
            p.write(&out);
        }
        let _ = std::fs::remove_file(&link);
    })
}

/// The test's side of the stack: odometry at 20 Hz, a goal, and what the planner and the driver
/// publish.
struct Rig {
    odom: interfaces::Publisher<Odometry>,
    goals: interfaces::Publisher<NavGoal>,
    status: interfaces::Subscriber<PlannerStatus>,
    scans: interfaces::Subscriber<LaserScan>,
    last_status: Option<PlannerStatus>,
    scans_seen: Vec<LaserScan>,
    /// Wall time each scan was received [ns].
    received_ns: Vec<u64>,
    seq: u64,
}

impl Rig {
    /// Feeds odometry and the goal until `pred` holds; panics after `timeout` with `what`.
    fn until(&mut self, what: &str, timeout: Duration, mut pred: impl FnMut(&Rig) -> bool) {
        let started = Instant::now();
        loop {
            self.seq += 1;
            let now = wall_now_ns();
            self.odom.publish(&Odometry { stamp_ns: now, seq: self.seq, ..Default::default() }).unwrap();
            if self.last_status.is_some_and(|s| s.goal_id != 77) {
                let g = NavGoal { stamp_ns: now, goal_id: 77, x: 4.0, tolerance: 0.3, ..Default::default() };
                self.goals.publish(&g).unwrap();
            }
            self.status.drain(|s| self.last_status = Some(*s)).unwrap();
            let got = wall_now_ns();
            self.scans
                .drain(|s| {
                    self.scans_seen.push(*s);
                    self.received_ns.push(got);
                })
                .unwrap();
            if pred(self) {
                return;
            }
            assert!(started.elapsed() < timeout, "{what}: last status {:?}", self.last_status);
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn state(&self) -> Option<PlannerState> {
        self.last_status.and_then(|s| s.planner_state())
    }

    fn stale_scan(&self) -> bool {
        self.last_status.is_some_and(|s| {
            s.planner_state() == Some(PlannerState::SensorStale) && s.status_reason() == Some(StatusReason::ScanStale)
        })
    }
}

/// Beam of a counter-clockwise angle [rad] in a 360-beam scan from -pi.
fn beam(a: f64) -> usize {
    ((a + core::f64::consts::PI) / core::f64::consts::TAU * 360.0).round() as usize % 360
}

fn check_scan_shape(s: &LaserScan, tolerance_beams: usize) {
    validate::check_scan(s).unwrap();
    assert_eq!((s.beam_count, s.mount_x, s.mount_y, s.mount_yaw), (360, 0.1, 0.0, 0.05), "{s:?}");
    // Walls at 2.5 m all around but for the opening ahead (|a| < 0.5 rad): no return there.
    let bad = s.valid_ranges().iter().filter(|r| r.is_finite() && (**r - 2.5).abs() > 0.01).count();
    assert!(bad <= tolerance_beams, "{bad} beams are neither wall nor opening");
    assert!(s.ranges[beam(0.0)].is_infinite(), "the opening ahead");
    assert!((s.ranges[beam(1.57)] - 2.5).abs() < 0.01, "the wall on the left");
    assert!((s.ranges[beam(-2.0)] - 2.5).abs() < 0.01, "a wall behind on the right");
}

fn run(mode: &str) {
    let mut td = TestDomain::new(if mode == "express" { "rplex" } else { "rplst" });
    let dir = std::env::temp_dir().join(format!("pgap-rplidar-{}-{mode}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("rplidar");
    let ctl = Arc::new(Control::default());
    ctl.plugged.store(true, SeqCst);
    let device = emulator(link.clone(), Arc::clone(&ctl));
    let incidents = dir.join("incidents");
    td.spawn(
        td.command("planner-service")
            .args(["--set", "rate_hz=20", "--set"])
            .arg(format!("flight_recorder.directory=\"{}\"", incidents.display())),
    );
    td.spawn(td.command("pgap-rplidar").args([
        "--set",
        &format!("device.path=\"{}\"", link.display()),
        "--set",
        &format!("device.mode=\"{mode}\""),
        "--set",
        "device.motor=\"pwm\"",
        "--set",
        "device.spin_up=0",
        "--set",
        "device.stall_timeout=0.5",
        "--set",
        "device.reconnect_interval=0.2",
        "--set",
        "scan.beams=360",
        "--set",
        "scan.min_samples=200",
        "--set",
        "mount.x=0.1",
        "--set",
        "mount.yaw=0.05",
    ]));
    let ipc = Ipc::open(td.domain(), "rplidar-test").unwrap();
    let mut rig = Rig {
        odom: ipc.publisher(&topics::ODOM).unwrap(),
        goals: ipc.publisher(&topics::GOAL).unwrap(),
        status: ipc.subscriber(&topics::PLANNER_STATUS).unwrap(),
        scans: ipc.subscriber(&topics::SCAN).unwrap(),
        last_status: None,
        scans_seen: Vec::new(),
        received_ns: Vec::new(),
        seq: 0,
    };
    let long = Duration::from_secs(60);

    // Connected: the driver asked for health, set the motor, started the scan, and the planner
    // navigates on its scans.
    rig.until("navigating on the driver's scans", long, |r| r.state() == Some(PlannerState::Navigating));
    rig.until("a few scans", long, |r| r.scans_seen.len() >= 5);
    assert!(ctl.health_requests.load(SeqCst) >= 1);
    assert_eq!(ctl.last_pwm.load(SeqCst), 660, "SET_MOTOR_PWM with the configured duty");
    for s in &rig.scans_seen {
        check_scan_shape(s, 0);
    }
    for w in rig.scans_seen.windows(2) {
        assert!(w[1].seq > w[0].seq && w[1].stamp_ns > w[0].stamp_ns, "seq and stamps increase");
        // 10 revolutions per second: stamps (first measurements) about 100 ms apart.
        let dt = (w[1].stamp_ns - w[0].stamp_ns) as f64 / (w[1].seq - w[0].seq) as f64;
        assert!((0.05e9..0.2e9).contains(&dt), "revolution period {dt} ns");
    }
    // Stamped with the revolution's first measurement, not at publication: the emulator paces a
    // revolution over at least 100 ms of wall time, so every scan is received well after its stamp.
    for (s, got) in rig.scans_seen.iter().zip(&rig.received_ns) {
        let age = got.saturating_sub(s.stamp_ns);
        assert!(age >= 50_000_000, "scan {} received {age} ns after its stamp", s.seq);
    }
    let s = rig.last_status.unwrap();
    assert_eq!(s.rejected_scans, 0);

    // Corrupted bytes: scans keep coming and stay right (a lucky garbage node may cost a beam).
    ctl.corrupt.store(true, SeqCst);
    let before = rig.scans_seen.len();
    rig.until("scans through line noise", long, |r| r.scans_seen.len() >= before + 10);
    for s in &rig.scans_seen[before + 1..] {
        check_scan_shape(s, 2);
    }
    ctl.corrupt.store(false, SeqCst);
    assert_eq!(rig.state(), Some(PlannerState::Navigating));

    // A stalled stream: the planner goes stale, the driver restarts the device, scans return.
    let requests = ctl.scan_requests.load(SeqCst);
    ctl.stall.store(true, SeqCst);
    let t = Instant::now();
    rig.until("scan stale while the stream stalls", long, Rig::stale_scan);
    let stale_after = t.elapsed();
    rig.until("navigating again after the stall", long, |r| r.state() == Some(PlannerState::Navigating));
    // Reported, not asserted (a shared machine): how long the stall cost.
    eprintln!("{mode}: stall -> planner stale {stale_after:?}, -> navigating again {:?}", t.elapsed());
    assert!(ctl.scan_requests.load(SeqCst) > requests, "the driver restarted the scan");

    // Unplugged: stale while away, reconnected once the device is back.
    let requests = ctl.scan_requests.load(SeqCst);
    ctl.plugged.store(false, SeqCst);
    rig.until("scan stale while unplugged", long, Rig::stale_scan);
    let away = rig.scans_seen.len();
    rig.until("a second unplugged", long, {
        let t = Instant::now();
        move |_| t.elapsed() > Duration::from_secs(1)
    });
    assert!(rig.stale_scan());
    assert!(rig.scans_seen.len() <= away + 1, "no scans without a device");
    assert!(td.children()[1].try_wait().unwrap().is_none(), "the driver is still running");
    ctl.plugged.store(true, SeqCst);
    let t = Instant::now();
    rig.until("navigating after the replug", long, |r| r.state() == Some(PlannerState::Navigating));
    eprintln!("{mode}: replug -> navigating again {:?}", t.elapsed());
    assert!(ctl.scan_requests.load(SeqCst) > requests, "the driver reconnected");
    let n = rig.scans_seen.len();
    rig.until("scans after the replug", long, |r| r.scans_seen.len() >= n + 3);
    for s in &rig.scans_seen[n + 1..] {
        check_scan_shape(s, 0);
    }
    assert_eq!(rig.last_status.unwrap().rejected_scans, 0);

    ctl.stop.store(true, SeqCst);
    device.join().unwrap();
    drop(td);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn standard_scan_through_noise_stall_and_unplug() {
    run("standard");
}

#[test]
fn express_scan_through_noise_stall_and_unplug() {
    run("express");
}
