//! Helpers of the sim-feeder integration tests (tests/tests/sim_*.rs): a small world and scenario
//! file written on the fly, and a stand-in for the planner that takes part in lockstep as
//! `Participant::Tool` (test code only: the product has no fake planner).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;

use interfaces::clock::{CycleTimer, Participant};
use interfaces::msg::{NavGoal, Odometry, PlannerState, PlannerStatus, VelocityCommand};
use interfaces::{Domain, Ipc, ShutdownFlag, topics};

use crate::TestDomain;

/// A scratch directory removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    /// A fresh directory; `tag` names it.
    pub fn new(tag: &str) -> Self {
        let n = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
        let d = std::env::temp_dir().join(format!("pgap-simrun-{}-{tag}-{n}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A 6 m x 4 m room (0.05 m cells, origin (0, 0)) with border walls and a wall at x in [4, 4.1]
/// for y below 2.5 m, written as PGM + YAML, and a scenario file using it.
pub fn write_world(dir: &Path) -> PathBuf {
    let (w, h) = (120usize, 80usize);
    let mut pixels = vec![254u8; w * h];
    for row in 0..h {
        let iy = h - 1 - row;
        for ix in 0..w {
            let border = ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1;
            let wall = (80..82).contains(&ix) && iy < 50;
            if border || wall {
                pixels[row * w + ix] = 0;
            }
        }
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend_from_slice(&pixels);
    std::fs::write(dir.join("room.pgm"), pgm).unwrap();
    let yaml = "image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n";
    std::fs::write(dir.join("room.yaml"), yaml).unwrap();
    let csv = dir.join("scenarios.csv");
    let mut f = std::fs::File::create(&csv).unwrap();
    writeln!(f, "family,seed,map,known_map,start_x,start_y,start_yaw,goal_x,goal_y,note").unwrap();
    // 0: open path along y = 3.2; 1: straight into the wall at x = 4.
    writeln!(f, "room,0,room.yaml,room.yaml,1.0,3.2,0.0,5.0,3.2,open").unwrap();
    writeln!(f, "room,1,room.yaml,room.yaml,1.0,1.0,0.0,5.0,1.0,blocked").unwrap();
    csv
}

/// What the stand-in planner does each cycle.
#[derive(Clone, Copy)]
pub enum Script {
    /// Steer to the goal with a proportional law on odometry.
    Drive,
    /// Drive straight ahead at 0.5 m/s whatever happens.
    Ram,
    /// Report the goal aborted after one simulated second.
    Abort,
    /// Acknowledge the goal and stand still.
    Idle,
}

/// Plays the planner in lockstep (20 Hz) until `stop`; returns the commands it sent.
pub fn fake_planner(domain: Domain, stop: ShutdownFlag, script: Script) -> Vec<VelocityCommand> {
    let ipc = Ipc::open(&domain, "fake-planner").unwrap();
    let odom_sub = ipc.subscriber(&topics::ODOM).unwrap();
    let goal_sub = ipc.subscriber(&topics::GOAL).unwrap();
    let cmd_pub = ipc.publisher(&topics::CMD_VEL).unwrap();
    let status_pub = ipc.publisher(&topics::PLANNER_STATUS).unwrap();
    let mut timer = CycleTimer::lockstep(&ipc, Participant::Tool, Duration::from_millis(50)).unwrap();
    let (mut goal, mut odom, mut first) = (None::<NavGoal>, None::<Odometry>, None::<u64>);
    let mut sent = Vec::new();
    while let Some(tick) = timer.wait(&stop).unwrap() {
        goal_sub.drain(|g| goal = Some(*g)).unwrap();
        odom_sub.drain(|o| odom = Some(*o)).unwrap();
        let t0 = *first.get_or_insert(tick.now_ns);
        if let (Some(g), Some(o)) = (goal, odom) {
            let state = match script {
                Script::Abort if tick.now_ns >= t0 + 1_000_000_000 => PlannerState::Aborted,
                _ => PlannerState::Navigating,
            };
            let status =
                PlannerStatus { stamp_ns: tick.now_ns, goal_id: g.goal_id, state: state.code(), ..Default::default() };
            status_pub.publish(&status).unwrap();
            let (v, w) = match script {
                Script::Drive => {
                    let (dx, dy) = (g.x - o.pose.x, g.y - o.pose.y);
                    let err = (dy.atan2(dx) - o.pose.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    (0.4 * (1.0 - err.abs()).max(0.0), 1.5 * err)
                }
                Script::Ram => (0.5, 0.0),
                Script::Abort | Script::Idle => (0.0, 0.0),
            };
            let cmd = VelocityCommand { stamp_ns: tick.now_ns, seq: sent.len() as u64, v_x: v, v_y: 0.0, omega: w };
            cmd_pub.publish(&cmd).unwrap();
            sent.push(cmd);
        }
        timer.done().unwrap();
    }
    sent
}

/// Runs `sim-feeder run --attach` on family `room` with the unicycle robot and the stand-in
/// planner as the only participant; returns the output and `result.json`.
pub fn attached_run(
    td: &TestDomain,
    csv: &Path,
    seed: u64,
    out: &Path,
    script: Script,
    extra: &[&str],
) -> (Output, serde_json::Value) {
    attached_run_with(td, csv, seed, out, script, "unicycle", "tool", extra)
}

/// [`attached_run`] with another robot model and participant list (e.g. "diff-drive" with
/// "tool,driver-shim" when a real driver shim runs in the domain).
#[allow(clippy::too_many_arguments)]
pub fn attached_run_with(
    td: &TestDomain,
    csv: &Path,
    seed: u64,
    out: &Path,
    script: Script,
    robot: &str,
    participants: &str,
    extra: &[&str],
) -> (Output, serde_json::Value) {
    let stop = ShutdownFlag::manual();
    let planner = std::thread::spawn({
        let (domain, stop) = (td.domain().clone(), stop.clone());
        move || fake_planner(domain, stop, script)
    });
    let mut cmd = td.command("sim-feeder");
    cmd.args(["run", "--attach", "--participants", participants, "--robot", robot, "--family", "room"])
        .arg("--scenarios")
        .arg(csv)
        .args(["--seed", &seed.to_string()])
        .arg("--out")
        .arg(out)
        .args(extra);
    let output = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).output().expect("run sim-feeder");
    stop.set();
    planner.join().unwrap();
    let text = std::fs::read_to_string(out.join("result.json"))
        .unwrap_or_else(|e| panic!("no result.json ({e}); stderr: {}", String::from_utf8_lossy(&output.stderr)));
    (output, serde_json::from_str(&text).unwrap())
}
