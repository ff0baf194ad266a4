//! Probe for the driver-shim integration tests: the test process plays planner and operator
//! (publishes `pgap/cmd_vel` and `pgap/estop`) and records what the shim publishes
//! (`pgap/drive_state`, `pgap/wheel_cmd`).

use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::{DriveState, EmergencyStop, VelocityCommand, WheelCommand};
use interfaces::{Ipc, Publisher, Subscriber, topics};

use crate::TestDomain;

/// The test side of a running driver-shim.
pub struct ShimProbe {
    /// The probe's node (also for a `LockstepMaster`).
    pub ipc: Ipc,
    commands: Publisher<VelocityCommand>,
    estop: Publisher<EmergencyStop>,
    states: Subscriber<DriveState>,
    wheels: Subscriber<WheelCommand>,
    seq: u64,
    /// Every drive state received, in order.
    pub state_log: Vec<DriveState>,
    /// Every wheel command received, in order.
    pub wheel_log: Vec<WheelCommand>,
}

impl ShimProbe {
    /// Joins the test domain with publishers and subscribers for the shim's topics. Create it
    /// before spawning the shim so that nothing the shim publishes is missed.
    pub fn new(td: &TestDomain) -> Self {
        let ipc = Ipc::open(td.domain(), "shim-probe").expect("probe node");
        Self {
            commands: ipc.publisher(&topics::CMD_VEL).expect("cmd_vel publisher"),
            estop: ipc.publisher(&topics::ESTOP).expect("estop publisher"),
            states: ipc.subscriber(&topics::DRIVE_STATE).expect("drive_state subscriber"),
            wheels: ipc.subscriber(&topics::WHEEL_CMD).expect("wheel_cmd subscriber"),
            ipc,
            seq: 0,
            state_log: Vec::new(),
            wheel_log: Vec::new(),
        }
    }

    /// Records everything received since the last call.
    pub fn poll(&mut self) {
        let (states, wheels) = (&mut self.state_log, &mut self.wheel_log);
        self.states.drain(|s| states.push(*s)).expect("drain drive_state");
        self.wheels.drain(|w| wheels.push(*w)).expect("drain wheel_cmd");
    }

    /// Publishes a velocity command stamped `stamp_ns`.
    pub fn send_at(&mut self, stamp_ns: u64, v_x: f64, omega: f64) {
        self.seq += 1;
        let cmd = VelocityCommand { stamp_ns, seq: self.seq, v_x, v_y: 0.0, omega };
        self.commands.publish(&cmd).expect("publish cmd_vel");
    }

    /// Publishes a velocity command stamped now (wall clock) and returns the stamp.
    pub fn send(&mut self, v_x: f64, omega: f64) -> u64 {
        let stamp = wall_now_ns();
        self.send_at(stamp, v_x, omega);
        stamp
    }

    /// Engages (true) or releases (false) the e-stop.
    pub fn estop(&self, engage: bool) {
        let msg = EmergencyStop { stamp_ns: wall_now_ns(), engage: u32::from(engage), source: 42 };
        self.estop.publish(&msg).expect("publish estop");
    }

    /// For `duration`, every `period`: calls `each`, then records what arrived.
    pub fn run_for(&mut self, duration: Duration, period: Duration, mut each: impl FnMut(&mut Self)) {
        let end = Instant::now() + duration;
        while Instant::now() < end {
            each(self);
            std::thread::sleep(period);
            self.poll();
        }
    }

    /// Polls until a drive state satisfying `pred` arrives (returned) or `timeout` passes. While
    /// waiting, `each` runs every 10 ms (e.g. to keep sending commands).
    pub fn wait_state(
        &mut self,
        timeout: Duration,
        mut each: impl FnMut(&mut Self),
        mut pred: impl FnMut(&DriveState) -> bool,
    ) -> Option<DriveState> {
        let end = Instant::now() + timeout;
        let mut seen = self.state_log.len();
        while Instant::now() < end {
            each(self);
            std::thread::sleep(Duration::from_millis(10));
            self.poll();
            if let Some(s) = self.state_log[seen..].iter().find(|s| pred(s)) {
                return Some(*s);
            }
            seen = self.state_log.len();
        }
        None
    }
}

/// Removes ANSI colour sequences from a log text.
pub fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // CSI: ESC [ parameters final-byte
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}
