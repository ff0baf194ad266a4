//! Replay of a recorded run through the navigator and the planner core, in-process, to check
//! that the recorded commands come out again.
//!
//! A lockstep log (`sim-feeder run --record`) holds, per tick, the sensor data the simulator
//! published before the tick and the outputs received after it; every `PlannerStatus` marks one
//! planning cycle at its stamp. The replay runs a cycle at each such stamp with the inputs
//! recorded since the previous cycle, in their recorded order, exactly as the daemon drains its
//! subscribers, and answers global requests in-line with the daemon's lockstep rule (the answer
//! to cycle k is used from cycle k + 1). The command of each cycle is compared with the
//! recorded `pgap/cmd_vel` of the same stamp, bit for bit.

use std::collections::HashMap;

use interfaces::log::{Frame, LogMessage};
use interfaces::msg::{LaserScan, NavGoal, Odometry, VelocityCommand};

use crate::config::ServiceConfig;
use crate::global::GlobalPlanner;
use crate::nav::{GlobalResult, MAX_PATH_POINTS, Navigator, run_global};

/// A cycle whose command differs from the recorded one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    /// Index of the cycle in the log (0 = first).
    pub cycle: u64,
    /// Its time [ns].
    pub stamp_ns: u64,
    /// The recorded command (v_x, v_y, omega).
    pub recorded: (f64, f64, f64),
    /// The replayed command.
    pub replayed: (f64, f64, f64),
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReplayReport {
    /// Planning cycles replayed.
    pub cycles: u64,
    /// Of those, cycles with a recorded command to compare with.
    pub compared: u64,
    /// Of those, identical.
    pub identical: u64,
    /// The first cycle that differs.
    pub first_divergence: Option<Divergence>,
}

#[derive(Default)]
struct Inputs {
    goals: Vec<NavGoal>,
    scans: Vec<LaserScan>,
    odometry: Vec<Odometry>,
}

/// Replays `frames` (a whole log, in order) with `cfg` and the global planner `global`.
pub fn replay(frames: &[Frame], cfg: &ServiceConfig, mut global: GlobalPlanner) -> ReplayReport {
    let recorded: HashMap<u64, VelocityCommand> = frames
        .iter()
        .filter_map(|f| match &f.message {
            LogMessage::CmdVel(c) => Some((c.stamp_ns, *c)),
            _ => None,
        })
        .collect();
    let mut nav = Navigator::new(cfg);
    let mut result = GlobalResult::new(MAX_PATH_POINTS);
    let mut answer_pending = false;
    let mut inputs = Inputs::default();
    let mut scan = Box::new(LaserScan::EMPTY);
    let mut report = ReplayReport::default();
    for f in frames {
        match &f.message {
            LogMessage::Goal(g) => inputs.goals.push(*g),
            LogMessage::Scan(s) => inputs.scans.push(**s),
            LogMessage::Odom(o) => inputs.odometry.push(*o),
            LogMessage::PlannerStatus(status) => {
                let now = status.stamp_ns;
                if answer_pending {
                    nav.accept_global(&result);
                    answer_pending = false;
                }
                for g in inputs.goals.drain(..) {
                    nav.on_goal(&g, now);
                }
                let mut have_scan = false;
                for s in inputs.scans.drain(..) {
                    if nav.check_scan(&s, now).is_ok() {
                        *scan = s;
                        have_scan = true;
                    }
                }
                for o in inputs.odometry.drain(..) {
                    let _ = nav.take_odometry(&o, now);
                }
                let out = nav.cycle(now, have_scan.then_some(&*scan));
                if let Some(req) = nav.take_request() {
                    run_global(&mut global, req, &mut result);
                    answer_pending = true;
                }
                if let Some(rec) = recorded.get(&now) {
                    report.compared += 1;
                    let replayed = (out.command.v_x, out.command.v_y, out.command.omega);
                    let recorded = (rec.v_x, rec.v_y, rec.omega);
                    let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
                    if same(replayed.0, recorded.0) && same(replayed.1, recorded.1) && same(replayed.2, recorded.2) {
                        report.identical += 1;
                    } else if report.first_divergence.is_none() {
                        report.first_divergence =
                            Some(Divergence { cycle: report.cycles, stamp_ns: now, recorded, replayed });
                    }
                }
                report.cycles += 1;
            }
            _ => {}
        }
    }
    report
}
