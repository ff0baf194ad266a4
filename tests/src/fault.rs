//! Harness of the fault-injection, bad-input, load and security tests (tests/tests/fault_*.rs,
//! badinput_*.rs, security_*.rs): the three real daemons on the wall clock in one
//! [`TestDomain`] (`sim-feeder serve` on a bundled world, planner-service with the world's known
//! map, driver-shim with the simulator back end), each of them killable with SIGKILL and
//! restartable, and a probe that records what they publish.
//!
//! Every process writes its standard error to its own log file (one per start), so a test can
//! look for panics, collisions (sim-feeder logs "bumper hit") and error lines afterwards.
//! Odometry of the default simulator has no noise, so it is the ground truth of the base.

use std::fs::File;
use std::io::Read;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::geometry::Footprint;
use interfaces::msg::{
    DriveState, NavGoal, Odometry, PlannerState, PlannerStatus, Pose2D, VelocityCommand, drive_flags,
};
use interfaces::{Ipc, Publisher, Subscriber, topics};
use sim_feeder::World;

use crate::TestDomain;
use crate::shim::strip_ansi;
use crate::sim::Scratch;

/// The world of the fault tests (bundled with the repository) and its known map.
pub const WORLD: &str = "worlds/sector.yaml";
/// The known map the planner plans on.
pub const KNOWN_MAP: &str = "worlds/sector_known.yaml";
/// Start pose of scenario sector 0.
pub const START: Pose2D = Pose2D { x: -9.0, y: 6.1996, yaw: 0.0 };
/// Goal of scenario sector 0.
pub const GOAL: (f64, f64) = (9.0, 4.6432);

/// Bumper radius of the simulator's default footprint \[m\].
pub const BUMPER_RADIUS: f64 = 0.2;
/// The shim's default command timeout \[s\].
pub const CMD_TIMEOUT_S: f64 = 0.5;
/// Worst braking time of the shim's default limits: 0.5 m/s at 1.5 m/s^2, 2 rad/s at 3 rad/s^2 \[s\].
pub const WORST_BRAKING_S: f64 = 2.0 / 3.0;

/// Generous time for a daemon to start (debug build, loaded machine).
pub const UP: Duration = Duration::from_secs(90);

/// One of the three daemons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// `sim-feeder serve`
    Sim,
    /// `planner-service`
    Planner,
    /// `driver-shim`
    Shim,
}

impl Role {
    /// Every role, in start order.
    pub const ALL: [Role; 3] = [Role::Sim, Role::Planner, Role::Shim];

    /// The binary.
    pub const fn bin(self) -> &'static str {
        match self {
            Role::Sim => "sim-feeder",
            Role::Planner => "planner-service",
            Role::Shim => "driver-shim",
        }
    }

    fn index(self) -> usize {
        match self {
            Role::Sim => 0,
            Role::Planner => 1,
            Role::Shim => 2,
        }
    }
}

/// A small deterministic generator (SplitMix64) for seeded fault schedules.
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn range_f64(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// What the probe received, each with the test's receive time.
#[derive(Debug, Default)]
pub struct Logs {
    /// Planner status messages (foreign ones, with an unknown state code, are left out).
    pub status: Vec<(Instant, PlannerStatus)>,
    /// Velocity commands on pgap/cmd_vel (the planner's and any other publisher's).
    pub cmd: Vec<(Instant, VelocityCommand)>,
    /// Drive states (foreign ones, with an unknown `fault` code, are left out).
    pub drive: Vec<(Instant, DriveState)>,
    /// Odometry.
    pub odom: Vec<(Instant, Odometry)>,
}

struct Probe {
    status: Subscriber<PlannerStatus>,
    cmd: Subscriber<VelocityCommand>,
    drive: Subscriber<DriveState>,
    odom: Subscriber<Odometry>,
    goal: Publisher<NavGoal>,
    // Last: the node outlives its ports.
    _ipc: Ipc,
}

/// The running stack.
pub struct Stack {
    td: TestDomain,
    logs_dir: Scratch,
    map: PathBuf,
    known: PathBuf,
    probe: Probe,
    /// Index into the domain's children of each role's current process.
    current: [Option<usize>; 3],
    /// Log files of every start of each role, in order.
    log_files: [Vec<PathBuf>; 3],
    /// Extra command-line arguments per role.
    extra: [Vec<String>; 3],
    /// Start pose of the next sim-feeder start.
    sim_start: Pose2D,
    /// Everything received so far.
    pub logs: Logs,
    next_goal_id: u64,
    /// The goal the stack was last sent (id, x, y).
    pub goal: Option<(u64, f64, f64)>,
}

impl Stack {
    /// A fresh domain with the probe, no process started yet.
    pub fn new(tag: &str) -> Self {
        let td = TestDomain::new(tag);
        let ipc = Ipc::open(td.domain(), "fault-probe").expect("probe node");
        let probe = Probe {
            status: ipc.subscriber(&topics::PLANNER_STATUS).expect("status subscriber"),
            cmd: ipc.subscriber(&topics::CMD_VEL).expect("cmd_vel subscriber"),
            drive: ipc.subscriber(&topics::DRIVE_STATE).expect("drive_state subscriber"),
            odom: ipc.subscriber(&topics::ODOM).expect("odom subscriber"),
            goal: ipc.publisher(&topics::GOAL).expect("goal publisher"),
            _ipc: ipc,
        };
        let root = crate::repo_root();
        Self {
            td,
            logs_dir: Scratch::new(tag),
            map: root.join(WORLD),
            known: root.join(KNOWN_MAP),
            probe,
            current: [None; 3],
            log_files: Default::default(),
            extra: Default::default(),
            sim_start: START,
            logs: Logs::default(),
            next_goal_id: 1,
            goal: None,
        }
    }

    /// Adds command-line arguments for every later start of `role`.
    pub fn extra_args(&mut self, role: Role, args: &[&str]) -> &mut Self {
        self.extra[role.index()].extend(args.iter().map(|a| a.to_string()));
        self
    }

    /// The test domain.
    pub fn domain(&self) -> &interfaces::Domain {
        self.td.domain()
    }

    /// Starts the three daemons and waits until each publishes (odometry, planner status, drive
    /// state).
    pub fn start_all(&mut self) {
        for role in Role::ALL {
            self.spawn(role);
        }
        for role in Role::ALL {
            self.wait_up(role, 0);
        }
    }

    /// Starts `role` (after a kill: a new process) and returns the number of this start (0 first).
    pub fn spawn(&mut self, role: Role) -> usize {
        assert!(self.current[role.index()].is_none(), "{role:?} is already running");
        let n = self.log_files[role.index()].len();
        let log = self.logs_dir.0.join(format!("{}.{n}.log", role.bin()));
        let mut cmd = self.td.command(role.bin());
        cmd.env("RUST_LOG", "info").env("NO_COLOR", "1").stdout(Stdio::null());
        cmd.stderr(File::create(&log).expect("log file"));
        match role {
            Role::Sim => {
                let s = self.sim_start;
                cmd.arg("serve").arg("--map").arg(&self.map).arg(format!("--start={},{},{}", s.x, s.y, s.yaw));
                // The simulator's odometry: the faults injected here are the processes', and
                // the shim's odometry would tie the planner's inputs to the shim's life.
                cmd.args(["--set", "odometry.source=\"sim\""]);
            }
            Role::Planner => {
                cmd.arg("--set").arg(format!("global.known_map={:?}", self.known.display().to_string()));
            }
            // A killed simulator takes the wheel feedback with it, and a restarted one starts
            // with its wheels at rest under a moving command: no motor faults to latch here,
            // the faults injected are the processes'.
            Role::Shim => {
                cmd.args(["--set", "faults.feedback_lost=false", "--set", "faults.tracking_time_s=10"]);
            }
        }
        cmd.args(&self.extra[role.index()]);
        self.td.spawn(&mut cmd);
        self.current[role.index()] = Some(self.td.children().len() - 1);
        self.log_files[role.index()].push(log);
        n
    }

    /// Waits until the start `generation` of `role` publishes; panics after [`UP`].
    pub fn wait_up(&mut self, role: Role, generation: usize) {
        let since = Instant::now();
        let up = self.pump_until(UP, |s| {
            let fresh = |t: &Instant| *t >= since;
            match role {
                Role::Sim => s.logs.odom.iter().rev().take(3).any(|(t, _)| fresh(t)),
                // A restarted daemon counts its cycles from 1 again.
                Role::Planner => {
                    s.logs.status.iter().rev().take(3).any(|(t, st)| fresh(t) && (generation == 0 || st.cycle < 200))
                }
                Role::Shim => {
                    s.logs.drive.iter().rev().take(3).any(|(t, d)| fresh(t) && (generation == 0 || d.cycle < 1000))
                }
            }
        });
        if !up {
            panic!("{role:?} (start {generation}) did not publish within {UP:?}; log:\n{}", self.log_text(role));
        }
    }

    fn child(&mut self, role: Role) -> &mut std::process::Child {
        let i = self.current[role.index()].unwrap_or_else(|| panic!("{role:?} is not running"));
        &mut self.td.children()[i]
    }

    /// Process id of the running `role`.
    pub fn pid(&mut self, role: Role) -> u32 {
        self.child(role).id()
    }

    /// True while the current process of `role` runs.
    pub fn alive(&mut self, role: Role) -> bool {
        self.current[role.index()].is_some() && self.child(role).try_wait().expect("try_wait").is_none()
    }

    /// SIGKILL to `role`; waits for it and checks that the signal ended it.
    pub fn kill9(&mut self, role: Role) {
        self.poll();
        let child = self.child(role);
        // SAFETY: kill(2) on the pid of our own child, which has not been waited for.
        assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGKILL) }, 0);
        let status = child.wait().expect("wait for the killed child");
        assert_eq!(status.signal(), Some(libc::SIGKILL), "{role:?} ended otherwise: {status}");
        self.current[role.index()] = None;
    }

    /// Restarts `role` after a kill; sim-feeder restarts where the base was (the last odometry,
    /// which is ground truth), as a simulated robot would not move while its simulator is down.
    pub fn restart(&mut self, role: Role) -> usize {
        if role == Role::Sim
            && let Some((_, o)) = self.logs.odom.last()
        {
            self.sim_start = o.pose;
        }
        self.spawn(role)
    }

    /// SIGTERM to every running process; returns their exit statuses (None: did not exit within
    /// `timeout`, then killed).
    pub fn terminate_all(&mut self, timeout: Duration) -> Vec<(Role, Option<ExitStatus>)> {
        let mut out = Vec::new();
        for role in Role::ALL {
            if self.current[role.index()].is_none() {
                continue;
            }
            let child = self.child(role);
            // SAFETY: kill(2) on the pid of our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        }
        for role in Role::ALL {
            if self.current[role.index()].is_none() {
                continue;
            }
            let deadline = Instant::now() + timeout;
            let status = loop {
                match self.child(role).try_wait().expect("try_wait") {
                    Some(s) => break Some(s),
                    None if Instant::now() > deadline => {
                        let _ = self.child(role).kill();
                        let _ = self.child(role).wait();
                        break None;
                    }
                    None => std::thread::sleep(Duration::from_millis(20)),
                }
            };
            self.current[role.index()] = None;
            out.push((role, status));
        }
        out
    }

    /// Records everything received since the last call.
    pub fn poll(&mut self) {
        let now = Instant::now();
        let l = &mut self.logs;
        let p = &self.probe;
        p.status
            .drain(|s| {
                if s.planner_state().is_some() {
                    l.status.push((now, *s));
                }
            })
            .expect("drain status");
        p.cmd.drain(|c| l.cmd.push((now, *c))).expect("drain cmd_vel");
        p.drive
            .drain(|d| {
                if interfaces::msg::DriveFault::from_code(d.fault).is_some() {
                    l.drive.push((now, *d));
                }
            })
            .expect("drain drive_state");
        p.odom.drain(|o| l.odom.push((now, *o))).expect("drain odom");
    }

    /// Polls every 10 ms for `d`.
    pub fn pump(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            std::thread::sleep(Duration::from_millis(10));
            self.poll();
        }
    }

    /// Polls every 10 ms until `pred` holds (true) or `timeout` passes (false).
    pub fn pump_until(&mut self, timeout: Duration, mut pred: impl FnMut(&Self) -> bool) -> bool {
        let end = Instant::now() + timeout;
        loop {
            self.poll();
            if pred(self) {
                return true;
            }
            if Instant::now() > end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The newest planner status.
    pub fn status(&self) -> Option<PlannerStatus> {
        self.logs.status.last().map(|(_, s)| *s)
    }

    /// The newest drive state.
    pub fn drive(&self) -> Option<DriveState> {
        self.logs.drive.last().map(|(_, d)| *d)
    }

    /// The newest odometry.
    pub fn odom(&self) -> Option<Odometry> {
        self.logs.odom.last().map(|(_, o)| *o)
    }

    /// A fresh goal id.
    pub fn new_goal_id(&mut self) -> u64 {
        let id = self.next_goal_id;
        self.next_goal_id += 1;
        id
    }

    /// Publishes `goal` (stamped now) every 200 ms until a planner status names its id; true if
    /// one did within `timeout`.
    pub fn send_goal_msg(&mut self, goal: NavGoal, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        let from = self.logs.status.len();
        while Instant::now() < end {
            let g = NavGoal { stamp_ns: wall_now_ns(), ..goal };
            self.probe.goal.publish(&g).expect("publish goal");
            let seen = self.pump_until(Duration::from_millis(200), |s| {
                s.logs.status[from.min(s.logs.status.len())..].iter().any(|(_, st)| st.goal_id == goal.goal_id)
            });
            if seen {
                return true;
            }
        }
        false
    }

    /// Sends a navigation goal with a new id to (x, y); panics if the planner does not take it.
    pub fn send_goal(&mut self, x: f64, y: f64) -> u64 {
        let id = self.new_goal_id();
        let goal = NavGoal { goal_id: id, x, y, tolerance: 0.5, ..Default::default() };
        assert!(
            self.send_goal_msg(goal, UP),
            "the planner did not take goal {id}; log:\n{}",
            self.log_text(Role::Planner)
        );
        self.goal = Some((id, x, y));
        id
    }

    /// Sends the goal of scenario sector 0, or back to its start if the base is nearer that goal.
    pub fn send_far_goal(&mut self) -> u64 {
        let (x, y) = match self.odom() {
            Some(o)
                if (o.pose.x - GOAL.0).hypot(o.pose.y - GOAL.1) < (o.pose.x - START.x).hypot(o.pose.y - START.y) =>
            {
                (START.x, START.y)
            }
            _ => GOAL,
        };
        self.send_goal(x, y)
    }

    /// True when the newest odometry (received within 0.5 s) shows the base moving.
    pub fn moving(&self) -> bool {
        self.logs.odom.last().is_some_and(|(t, o)| {
            t.elapsed() < Duration::from_millis(500) && (o.twist.v_x.abs() > 0.05 || o.twist.omega.abs() > 0.1)
        })
    }

    /// Waits until the planner navigates and the base moves; re-sends a goal when the planner
    /// has none (restarted, reached, aborted). True if that happened within `timeout`.
    pub fn drive_on(&mut self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            let state = self.status().and_then(|s| s.planner_state());
            let has_goal = self.goal.is_some_and(|(id, _, _)| self.status().is_some_and(|s| s.goal_id == id));
            match state {
                Some(PlannerState::Navigating) if has_goal && self.moving() => return true,
                Some(PlannerState::Idle | PlannerState::GoalReached | PlannerState::Aborted) | None => {
                    self.send_far_goal();
                }
                Some(_) if !has_goal => {
                    self.send_far_goal();
                }
                _ => {}
            }
            self.pump(Duration::from_millis(100));
        }
        false
    }

    /// The text of every log of `role` so far (colour codes removed).
    pub fn log_text(&self, role: Role) -> String {
        let mut text = String::new();
        for (n, p) in self.log_files[role.index()].iter().enumerate() {
            let mut s = String::new();
            if let Ok(mut f) = File::open(p) {
                let _ = f.read_to_string(&mut s);
            }
            text.push_str(&format!("----- {} start {n} -----\n", role.bin()));
            text.push_str(&strip_ansi(&s));
        }
        text
    }

    /// The text of one start's log.
    pub fn log_of(&self, role: Role, generation: usize) -> String {
        let mut s = String::new();
        if let Ok(mut f) = File::open(&self.log_files[role.index()][generation]) {
            let _ = f.read_to_string(&mut s);
        }
        strip_ansi(&s)
    }

    /// Log lines of any process that report a panic.
    pub fn panics(&self) -> Vec<String> {
        Role::ALL
            .iter()
            .flat_map(|r| {
                self.log_text(*r).lines().filter(|l| l.contains("panicked")).map(str::to_owned).collect::<Vec<_>>()
            })
            .collect()
    }

    /// Log lines of sim-feeder that report a collision: a bumper hit while running, or a start
    /// pose (after a restart) that touches an obstacle.
    pub fn collisions(&self) -> Vec<String> {
        self.log_text(Role::Sim)
            .lines()
            .filter(|l| l.contains("bumper hit") || l.contains("touches an obstacle"))
            .map(str::to_owned)
            .collect()
    }

    /// Smallest clearance of the bumper over every odometry pose received \[m\] (0 on contact).
    pub fn min_clearance(&self) -> f64 {
        let world = World::load(&self.map).expect("the world loads");
        let fp = Footprint::Circle { radius: BUMPER_RADIUS };
        self.logs.odom.iter().map(|(_, o)| world.clearance(&fp, &o.pose, f64::INFINITY)).fold(f64::INFINITY, f64::min)
    }

    /// The first drive state received after `since` with the base at rest (zero wheels, zero
    /// velocity). After the commands stopped, its `command_age_ns` is the time from the last
    /// command the shim applied to the stop, on the shim's own clock.
    pub fn watchdog_stop_after(&self, since: Instant) -> Option<DriveState> {
        self.logs
            .drive
            .iter()
            .filter(|(t, _)| *t >= since)
            .map(|(_, d)| *d)
            .find(|d| d.v_x == 0.0 && d.omega == 0.0 && d.left_rad_s == 0.0 && d.right_rad_s == 0.0)
    }

    /// Waits until the base is at rest in odometry (|v| < 0.01 m/s, |omega| < 0.01 rad/s).
    pub fn wait_base_at_rest(&mut self, timeout: Duration) -> bool {
        self.pump_until(timeout, |s| {
            s.logs.odom.last().is_some_and(|(_, o)| o.twist.v_x.abs() < 0.01 && o.twist.omega.abs() < 0.01)
        })
    }

    /// Directory of the logs.
    pub fn logs_dir(&self) -> &Path {
        &self.logs_dir.0
    }
}

/// True if the drive state says the watchdog holds the base (no fresh command).
pub fn watchdog_tripped(d: &DriveState) -> bool {
    d.flags & drive_flags::WATCHDOG_TRIPPED != 0
}

/// Percentile `p` (0..=100) of `v` (sorted in place); 0 for an empty slice.
pub fn percentile(v: &mut [u64], p: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    let i = ((p / 100.0) * (v.len() - 1) as f64).round() as usize;
    v[i.min(v.len() - 1)]
}
