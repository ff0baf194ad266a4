//! The daemons speak systemd's notification protocol (`Type=notify`, `WatchdogSec=`), checked
//! against a test double of the service manager: a unix datagram socket named by
//! `NOTIFY_SOCKET`, with `WATCHDOG_USEC` set as systemd sets it.
//!
//! Each daemon sends `READY=1` only once its topics are open, then `WATCHDOG=1` at half the
//! watchdog timeout while its cycle runs; frozen with SIGSTOP it falls silent for longer than the
//! timeout (systemd would restart it), after SIGCONT it pings again, and SIGTERM brings
//! `STOPPING=1` and a clean exit. The logs carry no ANSI escapes when stderr is not a terminal
//! (or `NO_COLOR` is set), and under the journal they carry journald priority prefixes with the
//! fields intact.

use std::os::unix::fs::MetadataExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use interfaces::{Ipc, topics};
use pgap_tests::TestDomain;
use pgap_tests::sim::{Scratch, write_world};

/// The watchdog timeout the double announces; pings are due every half of it.
const WATCHDOG: Duration = Duration::from_millis(1000);
/// Start-up of a debug build on a loaded machine.
const START: Duration = Duration::from_secs(30);

/// systemd's side of `sd_notify`: every datagram with its arrival time.
struct NotifyDouble {
    path: PathBuf,
    rx: Receiver<(Instant, String)>,
}

impl NotifyDouble {
    fn bind(dir: &Path) -> Self {
        let path = dir.join("notify.sock");
        let _ = std::fs::remove_file(&path);
        let socket = UnixDatagram::bind(&path).expect("bind the notify socket");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = socket.recv(&mut buf) {
                let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                if tx.send((Instant::now(), text)).is_err() {
                    break;
                }
            }
        });
        Self { path, rx }
    }

    /// Sets the variables systemd would set for a `Type=notify` unit with `WatchdogSec=`.
    fn configure(&self, cmd: &mut Command) {
        cmd.env("NOTIFY_SOCKET", &self.path).env("WATCHDOG_USEC", WATCHDOG.as_micros().to_string());
    }

    /// Messages until one contains `line` (as a line); panics after `timeout`.
    fn wait_for(&self, line: &str, timeout: Duration) -> (Instant, Vec<String>) {
        let deadline = Instant::now() + timeout;
        let mut seen = Vec::new();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.rx.recv_timeout(left) {
                Ok((at, msg)) => {
                    let hit = msg.lines().any(|l| l == line);
                    seen.push(msg);
                    if hit {
                        return (at, seen);
                    }
                }
                Err(RecvTimeoutError::Timeout) => panic!("no {line} within {timeout:?}; received {seen:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("notify socket closed"),
            }
        }
    }

    /// Every message that arrives within `d`.
    fn collect(&self, d: Duration) -> Vec<(Instant, String)> {
        let deadline = Instant::now() + d;
        let mut out = Vec::new();
        while let Ok(m) = self.rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
            out.push(m);
        }
        out
    }
}

fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: plain kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, sig) }, 0, "kill({sig})");
}

fn pings(msgs: &[(Instant, String)]) -> Vec<Instant> {
    msgs.iter().filter(|(_, m)| m.lines().any(|l| l == "WATCHDOG=1")).map(|(t, _)| *t).collect()
}

fn largest_gap(from: Instant, pings: &[Instant]) -> Duration {
    let mut last = from;
    let mut gap = Duration::ZERO;
    for &p in pings {
        gap = gap.max(p - last);
        last = p;
    }
    gap
}

fn wait_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(Instant::now() < deadline, "no exit within {timeout:?} of SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The whole life cycle of one daemon under the double. `topics_open` runs right after READY=1
/// and checks, without waiting, that the daemon's topics exist.
fn life_cycle(td: &mut TestDomain, double: &NotifyDouble, mut cmd: Command, topics_open: impl FnOnce(&Ipc)) {
    double.configure(&mut cmd);
    cmd.stdout(Stdio::null()).stderr(Stdio::null());
    let spawned = Instant::now();
    td.spawn(&mut cmd);

    let (ready_at, before) = double.wait_for("READY=1", START);
    assert!(before.iter().all(|m| !m.lines().any(|l| l == "WATCHDOG=1")), "a watchdog ping before READY=1: {before:?}");
    assert!(before.last().unwrap().lines().any(|l| l.starts_with("STATUS=")), "READY=1 comes with a STATUS=");
    let ipc = Ipc::open(td.domain(), "notify-test").unwrap();
    topics_open(&ipc);
    eprintln!("READY=1 {:?} after spawn", ready_at - spawned);

    // Running: a ping every half timeout, never a gap systemd would act on.
    let running = double.collect(WATCHDOG * 3);
    let p = pings(&running);
    assert!(p.len() >= 4, "pings in 3 timeouts while running: {running:?}");
    let gap = largest_gap(ready_at, &p);
    assert!(gap < WATCHDOG, "a gap of {gap:?} between pings while running (timeout {WATCHDOG:?})");

    // Frozen: silence for longer than the timeout (a ping already on its way may still arrive,
    // and the receiving thread may stamp it late on a loaded machine).
    let child = td.children().last_mut().unwrap();
    signal(child, libc::SIGSTOP);
    let stopped_at = Instant::now();
    let last_ping = *p.last().unwrap();
    let frozen = double.collect(WATCHDOG * 5 / 2);
    let late = pings(&frozen);
    assert!(
        late.iter().all(|t| *t < stopped_at + Duration::from_millis(250)),
        "pings while frozen: {:?}",
        late.iter().map(|t| *t - stopped_at).collect::<Vec<_>>()
    );
    let silence = Instant::now() - late.last().copied().unwrap_or(last_ping);
    assert!(silence > WATCHDOG, "silent for {silence:?} only: systemd would not have restarted it");

    // Thawed: pinging again within a timeout or so.
    let child = td.children().last_mut().unwrap();
    signal(child, libc::SIGCONT);
    let (resumed, _) = double.wait_for("WATCHDOG=1", WATCHDOG * 3);
    eprintln!("pinging again {:?} after SIGCONT", resumed.elapsed());

    // Orderly stop.
    let child = td.children().last_mut().unwrap();
    signal(child, libc::SIGTERM);
    double.wait_for("STOPPING=1", Duration::from_secs(10));
    let status = wait_exit(child, Duration::from_secs(10));
    assert!(status.success(), "exit after SIGTERM: {status:?}");
    let after = double.collect(Duration::from_millis(200));
    assert!(pings(&after).is_empty(), "pings after STOPPING=1: {after:?}");
}

fn live_publishers<T: interfaces::msg::Message>(ipc: &Ipc, topic: &interfaces::topics::Topic<T>) -> usize {
    let sub = ipc.subscriber(topic).unwrap();
    sub.live_publishers().unwrap()
}

#[test]
fn planner_service_notifies_ready_feeds_the_watchdog_and_stops_cleanly() {
    let mut td = TestDomain::new("sdpl");
    let dir = Scratch::new("sdnotify-planner");
    let double = NotifyDouble::bind(&dir.0);
    let cmd = td.command("planner-service");
    life_cycle(&mut td, &double, cmd, |ipc| {
        for (name, n) in [
            ("cmd_vel", live_publishers(ipc, &topics::CMD_VEL)),
            ("planner_status", live_publishers(ipc, &topics::PLANNER_STATUS)),
            ("trajectory", live_publishers(ipc, &topics::TRAJECTORY)),
        ] {
            assert_eq!(n, 1, "pgap/{name} has no publisher at READY=1");
        }
    });
}

#[test]
fn driver_shim_notifies_ready_feeds_the_watchdog_and_stops_cleanly() {
    let mut td = TestDomain::new("sdsh");
    let dir = Scratch::new("sdnotify-shim");
    let double = NotifyDouble::bind(&dir.0);
    let cmd = td.command("driver-shim");
    life_cycle(&mut td, &double, cmd, |ipc| {
        assert_eq!(live_publishers(ipc, &topics::DRIVE_STATE), 1, "pgap/drive_state open at READY=1");
        assert_eq!(live_publishers(ipc, &topics::WHEEL_CMD), 1, "pgap/wheel_cmd open at READY=1");
    });
}

#[test]
fn sim_feeder_serve_notifies_ready_feeds_the_watchdog_and_stops_cleanly() {
    let mut td = TestDomain::new("sdsim");
    let dir = Scratch::new("sdnotify-sim");
    write_world(&dir.0);
    let double = NotifyDouble::bind(&dir.0);
    let mut cmd = td.command("sim-feeder");
    cmd.args(["serve", "--start", "1.0,3.2,0", "--robot", "unicycle", "--map"]).arg(dir.0.join("room.yaml"));
    life_cycle(&mut td, &double, cmd, |ipc| {
        assert_eq!(live_publishers(ipc, &topics::SCAN), 1, "pgap/scan open at READY=1");
        assert_eq!(live_publishers(ipc, &topics::ODOM), 1, "pgap/odom open at READY=1");
    });
}

/// In lockstep a participant's cycle waits for the simulator's ticks: a paused simulator is not
/// the planner's fault and restarting it would not help, so the planner keeps pinging while it
/// waits; likewise the simulator keeps pinging while it waits for a frozen participant's
/// acknowledgement (it drops the participant itself after its ack timeout).
#[test]
fn in_lockstep_a_paused_simulator_or_participant_does_not_starve_the_others_watchdog() {
    let mut td = TestDomain::new("sdls");
    let dir = Scratch::new("sdnotify-lockstep");
    write_world(&dir.0);
    let (sim_dir, planner_dir) = (dir.0.join("sim"), dir.0.join("planner"));
    std::fs::create_dir_all(&sim_dir).unwrap();
    std::fs::create_dir_all(&planner_dir).unwrap();
    let (sim_double, planner_double) = (NotifyDouble::bind(&sim_dir), NotifyDouble::bind(&planner_dir));
    let mut sim = td.command("sim-feeder");
    sim.args([
        "serve",
        "--set",
        "clock.mode=lockstep",
        "--participants",
        "planner",
        "--start",
        "1.0,3.2,0",
        "--robot",
        "unicycle",
    ])
    .arg("--map")
    .arg(dir.0.join("room.yaml"))
    .stdout(Stdio::null())
    .stderr(Stdio::null());
    sim_double.configure(&mut sim);
    td.spawn(&mut sim);
    sim_double.wait_for("READY=1", START);
    let mut planner = td.command("planner-service");
    planner.args(["--set", "clock.mode=lockstep"]).stdout(Stdio::null()).stderr(Stdio::null());
    planner_double.configure(&mut planner);
    td.spawn(&mut planner);
    planner_double.wait_for("READY=1", START);

    let steady = |double: &NotifyDouble, what: &str| {
        let from = Instant::now();
        let msgs = double.collect(WATCHDOG * 3);
        let p = pings(&msgs);
        assert!(p.len() >= 4, "{what}: pings in 3 timeouts: {msgs:?}");
        let gap = largest_gap(from, &p);
        assert!(gap < WATCHDOG, "{what}: a gap of {gap:?} between pings");
    };
    // The planner runs on the simulator's ticks: its status advances, and stands still while the
    // simulator is paused (the pings then come from the waiting cycle, not from cycles run).
    let ipc = Ipc::open(td.domain(), "notify-test").unwrap();
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    let newest_cycle = || {
        let mut cycle = None;
        status.drain(|s| cycle = Some(s.cycle)).unwrap();
        cycle
    };
    steady(&planner_double, "planner in lockstep");
    assert!(newest_cycle().is_some_and(|c| c > 0), "the planner ran lockstep cycles");

    signal(&td.children()[0], libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(100));
    let _ = newest_cycle();
    steady(&planner_double, "planner while the simulator is paused");
    assert_eq!(newest_cycle(), None, "no planner cycle while the simulator is paused");
    signal(&td.children()[0], libc::SIGCONT);

    // Drain what the simulator sent meanwhile, then freeze the planner.
    sim_double.collect(Duration::from_millis(10));
    signal(&td.children()[1], libc::SIGSTOP);
    steady(&sim_double, "simulator while the planner is frozen");
    signal(&td.children()[1], libc::SIGCONT);
}

/// Without a terminal the log has no colour codes; under the journal (stderr is the stream that
/// `JOURNAL_STREAM` names) each line starts with its journald priority and keeps its fields.
#[test]
fn logs_have_no_ansi_escapes_off_a_terminal_and_journal_priorities_under_journald() {
    let dir = Scratch::new("sdlog");
    for journal in [false, true] {
        let mut td = TestDomain::new("sdlog");
        let log = dir.0.join(format!("planner-{journal}.log"));
        let file = std::fs::File::create(&log).unwrap();
        let meta = file.metadata().unwrap();
        let mut cmd = td.command("planner-service");
        cmd.env("RUST_LOG", "info").env_remove("NO_COLOR").stdout(Stdio::null()).stderr(file);
        if journal {
            cmd.env("JOURNAL_STREAM", format!("{}:{}", meta.dev(), meta.ino()));
        } else {
            // A stream of another file: not the journal.
            cmd.env("JOURNAL_STREAM", format!("{}:{}", meta.dev(), meta.ino() + 1));
        }
        td.spawn(&mut cmd);
        let started = pgap_tests::eventually(START, || {
            let text = std::fs::read_to_string(&log).ok()?;
            text.contains("planner-service started").then_some(())
        });
        assert!(started.is_some(), "no start-up line in {}", log.display());
        let child = td.children().last_mut().unwrap();
        signal(child, libc::SIGTERM);
        wait_exit(child, Duration::from_secs(10));
        let bytes = std::fs::read(&log).unwrap();
        assert!(!bytes.contains(&0x1b), "ESC in the log: {}", String::from_utf8_lossy(&bytes));
        let text = String::from_utf8(bytes).unwrap();
        let line = text.lines().find(|l| l.contains("planner-service started")).unwrap();
        assert!(line.contains("rate_hz=20"), "fields intact: {line}");
        if journal {
            assert!(line.starts_with("<6>"), "info priority prefix: {line}");
            assert!(text.lines().all(|l| l.starts_with('<')), "every line prefixed: {text}");
        } else {
            assert!(!line.starts_with('<'), "no priority prefix off the journal: {line}");
        }
    }
}

/// The lidar driver reports READY=1 once pgap/scan is open, even with its device absent (it keeps
/// reconnecting by itself), and STOPPING=1 on SIGTERM. Its unit has no watchdog.
#[test]
fn pgap_rplidar_notifies_ready_without_its_device_and_stopping_on_sigterm() {
    let mut td = TestDomain::new("sdlid");
    let dir = Scratch::new("sdnotify-lidar");
    let double = NotifyDouble::bind(&dir.0);
    let mut cmd = td.command("pgap-rplidar");
    cmd.arg("--set")
        .arg(format!("device.path=\"{}\"", dir.0.join("no-such-tty").display()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .env("NOTIFY_SOCKET", &double.path);
    td.spawn(&mut cmd);
    double.wait_for("READY=1", START);
    let ipc = Ipc::open(td.domain(), "notify-test").unwrap();
    assert_eq!(live_publishers(&ipc, &topics::SCAN), 1, "pgap/scan open at READY=1");
    let child = td.children().last_mut().unwrap();
    signal(child, libc::SIGTERM);
    double.wait_for("STOPPING=1", Duration::from_secs(10));
    assert!(wait_exit(child, Duration::from_secs(10)).success());
}

/// On a terminal the log is coloured, unless `NO_COLOR` is set (no-color.org).
#[test]
fn a_terminal_gets_colour_unless_no_color_is_set() {
    for no_color in [false, true] {
        let (mut master, mut slave) = (0, 0);
        // SAFETY: openpty writes the two descriptors; null name, termios and winsize are allowed.
        let rc =
            unsafe { libc::openpty(&mut master, &mut slave, std::ptr::null_mut(), std::ptr::null(), std::ptr::null()) };
        assert_eq!(rc, 0, "openpty");
        // SAFETY: both descriptors were just opened and are owned here alone.
        let (master, slave) = unsafe {
            use std::os::fd::FromRawFd;
            (std::fs::File::from_raw_fd(master), std::os::fd::OwnedFd::from_raw_fd(slave))
        };
        let mut td = TestDomain::new("sdtty");
        let mut cmd = td.command("planner-service");
        cmd.env("RUST_LOG", "info").env_remove("JOURNAL_STREAM").stdout(Stdio::null()).stderr(Stdio::from(slave));
        if no_color {
            cmd.env("NO_COLOR", "1");
        } else {
            cmd.env_remove("NO_COLOR");
        }
        td.spawn(&mut cmd);
        // The command holds our copy of the terminal's slave side; the child has its own.
        drop(cmd);
        // Read the master side until the start-up line has arrived.
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            use std::io::Read;
            let mut master = master;
            let mut buf = [0u8; 4096];
            while let Ok(n) = master.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        let deadline = Instant::now() + START;
        let mut seen = Vec::new();
        while !String::from_utf8_lossy(&seen).contains("planner-service started") {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left) {
                Ok(bytes) => seen.extend(bytes),
                Err(_) => panic!("no start-up line on the terminal: {}", String::from_utf8_lossy(&seen)),
            }
        }
        let child = td.children().last_mut().unwrap();
        signal(child, libc::SIGTERM);
        wait_exit(child, Duration::from_secs(10));
        let escapes = seen.contains(&0x1b);
        assert_eq!(escapes, !no_color, "NO_COLOR set: {no_color}; log: {:?}", String::from_utf8_lossy(&seen));
    }
}
