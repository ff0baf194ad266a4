//! Replay of a recorded run through the navigator and the planner core, in-process, to check
//! that the recorded commands come out again.
//!
//! A lockstep log (`sim-feeder run --record`) holds, per tick, the sensor data the simulator
//! published before the tick and the outputs received after it; every `PlannerStatus` marks one
//! planning cycle at its stamp. The replay runs a cycle at each such stamp with the inputs
//! recorded since the previous cycle, in their recorded order, through the daemon's own cycle
//! ([`crate::cycle::PlannerCycle`]), and answers global requests in-line with the daemon's
//! lockstep rule (the answer to cycle k is used from cycle k + 1). The command of each cycle is compared with the
//! recorded `pgap/cmd_vel` of the same stamp, bit for bit.
//!
//! A log that starts mid-run (a flight-recorder window, `pgap-topic record` joined late) lacks
//! the planner's memory at its start: the egocircle's remembered free space, the executing
//! trajectory, the global path, the progress timers. The replay starts from an empty planner,
//! so it cannot reproduce the commands until that memory has been rebuilt from the log's own
//! inputs, and possibly never. Such a log is recognised by its first status (its planner cycle
//! counter is past 1), and a difference in it is reported as [`Verdict::PrefixUnreproducible`]
//! (with the cycle from which the commands agree again, if they do), not as a divergence: only a
//! log recorded from the planner's first cycle can show a real one.

use std::collections::HashMap;

use interfaces::log::{Frame, LogMessage};
use interfaces::msg::VelocityCommand;

use crate::config::ServiceConfig;
use crate::cycle::{InlineGlobal, PlannerCycle, QueuedInputs};
use crate::global::GlobalPlanner;

/// A cycle whose command differs from the recorded one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    /// Index of the cycle in the log (0 = first).
    pub cycle: u64,
    /// Its time \[ns\].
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
    /// The last cycle that differs.
    pub last_divergence: Option<Divergence>,
    /// Compared cycles after the last difference (all identical).
    pub identical_after_last_divergence: u64,
    /// The planner's own cycle counter in the first recorded status (1: recorded from its start).
    pub first_planner_cycle: Option<u64>,
}

/// The conclusion of a replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Every recorded command was reproduced bit for bit.
    Reproduced,
    /// A log recorded from the planner's first cycle gives a different command: the planner
    /// does not behave as it did (another build, configuration or map, or non-determinism).
    Diverged(Divergence),
    /// The log starts mid-run, at planner cycle `first_planner_cycle`, and the commands differ:
    /// the planner's memory at the window's start is not in the log, so the difference says
    /// nothing about the planner.
    PrefixUnreproducible {
        /// The planner's cycle counter at the log's first status.
        first_planner_cycle: u64,
        /// The first difference.
        first: Divergence,
        /// The replayed cycle from which every command agrees to the end of the log, if the
        /// commands agree again (at least one compared cycle after the last difference).
        agrees_from: Option<u64>,
    },
    /// Nothing to compare: no planning cycle with a recorded command.
    Empty,
}

impl Verdict {
    /// Exit code of `planner-service replay` ([`interfaces::exit`]): reproduced, diverged, the
    /// log starts mid-run and its beginning cannot be reproduced, or nothing to compare (a
    /// failure).
    pub fn exit_code(&self) -> u8 {
        use interfaces::exit;
        match self {
            Verdict::Reproduced => exit::SUCCESS,
            Verdict::Diverged(_) => exit::REPLAY_DIVERGED,
            Verdict::Empty => exit::FAILURE,
            Verdict::PrefixUnreproducible { .. } => exit::REPLAY_UNREPRODUCIBLE,
        }
    }
}

impl ReplayReport {
    /// What the replay shows.
    pub fn verdict(&self) -> Verdict {
        if self.compared == 0 {
            return Verdict::Empty;
        }
        let Some(first) = self.first_divergence else { return Verdict::Reproduced };
        match self.first_planner_cycle {
            Some(c) if c > 1 => Verdict::PrefixUnreproducible {
                first_planner_cycle: c,
                first,
                agrees_from: self
                    .last_divergence
                    .filter(|_| self.identical_after_last_divergence > 0)
                    .map(|d| d.cycle + 1),
            },
            _ => Verdict::Diverged(first),
        }
    }
}

/// Replays `frames` (a whole log, in order) with `cfg` and the global planner `global`.
pub fn replay(frames: &[Frame], cfg: &ServiceConfig, global: GlobalPlanner) -> ReplayReport {
    replay_observed(frames, cfg, global, |_, _| {})
}

/// [`replay`], handing `observe` each cycle's time and replayed command (v_x, v_y, omega).
fn replay_observed(
    frames: &[Frame],
    cfg: &ServiceConfig,
    global: GlobalPlanner,
    mut observe: impl FnMut(u64, (f64, f64, f64)),
) -> ReplayReport {
    let recorded: HashMap<u64, VelocityCommand> = frames
        .iter()
        .filter_map(|f| match &f.message {
            LogMessage::CmdVel(c) => Some((c.stamp_ns, *c)),
            _ => None,
        })
        .collect();
    let mut cycle = PlannerCycle::new(cfg);
    let mut global = InlineGlobal::new(global);
    let mut inputs = QueuedInputs::unbounded();
    let mut report = ReplayReport::default();
    for f in frames {
        match &f.message {
            LogMessage::Goal(g) => inputs.goal(g),
            LogMessage::Scan(s) => inputs.scan(s),
            LogMessage::Odom(o) => inputs.odom(o),
            LogMessage::DriveState(d) => inputs.drive_state(d),
            LogMessage::Localization(l) => inputs.localization(l),
            LogMessage::PlannerStatus(status) => {
                let now = status.stamp_ns;
                report.first_planner_cycle.get_or_insert(status.cycle);
                let out = cycle.step(now, &mut inputs, &mut global, None);
                let replayed = (out.command.v_x, out.command.v_y, out.command.omega);
                observe(now, replayed);
                if let Some(rec) = recorded.get(&now) {
                    report.compared += 1;
                    let recorded = (rec.v_x, rec.v_y, rec.omega);
                    let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
                    if same(replayed.0, recorded.0) && same(replayed.1, recorded.1) && same(replayed.2, recorded.2) {
                        report.identical += 1;
                        report.identical_after_last_divergence += 1;
                    } else {
                        let d = Divergence { cycle: report.cycles, stamp_ns: now, recorded, replayed };
                        report.first_divergence.get_or_insert(d);
                        report.last_divergence = Some(d);
                        report.identical_after_last_divergence = 0;
                    }
                }
                report.cycles += 1;
            }
            _ => {}
        }
    }
    report
}

#[cfg(test)]
mod tests {
    use interfaces::msg::{GoalCommand, LaserScan, NavGoal, Odometry, PlannerStatus, Pose2D};

    use super::*;

    const S: u64 = 1_000_000_000;
    const PERIOD: u64 = 50_000_000;

    fn frame(message: LogMessage) -> Frame {
        Frame { recv_ns: 0, message }
    }

    fn global(cfg: &ServiceConfig) -> GlobalPlanner {
        GlobalPlanner::new(&cfg.global, None, (0.0, 0.0)).unwrap()
    }

    /// A 360-beam scan at `t` with a post 1.2 m ahead-left of the start, in the frame of a robot
    /// at `x` (driving along x): it passes out of sight behind the robot.
    fn scan(t: u64, x: f64) -> LaserScan {
        let mut s = LaserScan {
            stamp_ns: t,
            angle_min: -core::f32::consts::PI,
            angle_increment: core::f32::consts::TAU / 360.0,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: 360,
            ..LaserScan::EMPTY
        };
        s.ranges[..360].fill(f32::INFINITY);
        let (px, py) = (1.2 - x, 0.6);
        let (r, a) = (px.hypot(py), py.atan2(px));
        let i = ((a + core::f64::consts::PI) / (core::f64::consts::TAU / 360.0)).round() as usize % 360;
        for k in [i, (i + 1) % 360, (i + 359) % 360] {
            s.ranges[k] = r as f32;
        }
        s
    }

    /// A recording of `cycles` cycles driving towards (6, 0): goal, then per cycle odometry,
    /// scan, status (planner cycle 1, 2, ...) and command. The commands are the replayed ones,
    /// so the whole log reproduces by construction.
    fn recording(cfg: &ServiceConfig, cycles: u64) -> Vec<Frame> {
        let mut frames = vec![frame(LogMessage::Goal(NavGoal {
            stamp_ns: S,
            goal_id: 1,
            x: 6.0,
            y: 0.0,
            command: GoalCommand::Navigate.code(),
            ..Default::default()
        }))];
        for k in 0..cycles {
            let t = S + k * PERIOD;
            let x = 0.02 * k as f64;
            frames.push(frame(LogMessage::Odom(Odometry {
                stamp_ns: t,
                pose: Pose2D { x, y: 0.0, yaw: 0.0 },
                ..Default::default()
            })));
            frames.push(frame(LogMessage::Scan(Box::new(scan(t, x)))));
            frames.push(frame(LogMessage::PlannerStatus(PlannerStatus {
                stamp_ns: t,
                cycle: k + 1,
                ..Default::default()
            })));
        }
        let mut commands = Vec::new();
        replay_observed(&frames, cfg, global(cfg), |t, c| commands.push((t, c)));
        let mut out = Vec::new();
        let mut commands = commands.into_iter();
        for f in frames {
            let status = matches!(f.message, LogMessage::PlannerStatus(_));
            out.push(f);
            if status {
                let (t, (v_x, v_y, omega)) = commands.next().unwrap();
                out.push(frame(LogMessage::CmdVel(VelocityCommand { stamp_ns: t, seq: 0, v_x, v_y, omega })));
            }
        }
        out
    }

    #[test]
    fn a_log_from_the_first_cycle_reproduces_and_a_changed_command_is_a_divergence() {
        let cfg = ServiceConfig::default();
        let mut frames = recording(&cfg, 60);
        let report = replay(&frames, &cfg, global(&cfg));
        assert_eq!((report.compared, report.identical), (60, 60));
        assert_eq!(report.verdict(), Verdict::Reproduced);
        assert_eq!(report.verdict().exit_code(), 0);
        // Recorded from the start, a different command is a real divergence.
        let cmd = frames.iter_mut().rev().find_map(|f| match &mut f.message {
            LogMessage::CmdVel(c) => Some(c),
            _ => None,
        });
        cmd.unwrap().v_x += 0.25;
        let report = replay(&frames, &cfg, global(&cfg));
        assert!(matches!(report.verdict(), Verdict::Diverged(d) if d.cycle == 59), "{:?}", report.verdict());
        assert_eq!(report.verdict().exit_code(), interfaces::exit::REPLAY_DIVERGED);
    }

    #[test]
    fn a_window_cut_from_a_run_is_reported_as_unreproducible_not_as_a_divergence() {
        let cfg = ServiceConfig::default();
        let full = recording(&cfg, 120);
        // A flight-recorder window: the last 80 cycles, the active goal first.
        let first_status = full
            .iter()
            .enumerate()
            .filter(|(_, f)| matches!(f.message, LogMessage::PlannerStatus(_)))
            .nth(40)
            .unwrap()
            .0;
        let mut goal = full[0].clone();
        if let LogMessage::Goal(g) = &mut goal.message {
            g.stamp_ns = S + 40 * PERIOD;
        }
        let mut window = vec![goal];
        window.extend(full[first_status - 2..].iter().cloned());
        let report = replay(&window, &cfg, global(&cfg));
        assert_eq!(report.first_planner_cycle, Some(41));
        assert_eq!(report.compared, 80);
        // The window's first command already differs: the planner had been driving (with its
        // memory of the post and its executing trajectory) before the window; the replay starts
        // empty. That is not a divergence of the planner.
        let v = report.verdict();
        assert!(matches!(v, Verdict::PrefixUnreproducible { first_planner_cycle: 41, .. }), "{v:?}");
        assert_eq!(v.exit_code(), interfaces::exit::REPLAY_UNREPRODUCIBLE);
    }

    #[test]
    fn a_mid_run_log_names_where_the_commands_agree_again() {
        let cfg = ServiceConfig::default();
        // No goal: the replayed command is zero. The first two recorded commands are not (the
        // planner was driving before the window), the next three are.
        let mut frames = Vec::new();
        for k in 0..5u64 {
            let t = S + k * PERIOD;
            frames.push(frame(LogMessage::PlannerStatus(PlannerStatus {
                stamp_ns: t,
                cycle: 300 + k,
                ..Default::default()
            })));
            let v_x = if k < 2 { 0.4 } else { 0.0 };
            frames.push(frame(LogMessage::CmdVel(VelocityCommand { stamp_ns: t, v_x, ..Default::default() })));
        }
        let report = replay(&frames, &cfg, global(&cfg));
        let v = report.verdict();
        assert!(
            matches!(v, Verdict::PrefixUnreproducible { first_planner_cycle: 300, first, agrees_from: Some(2) } if first.cycle == 0),
            "{v:?}"
        );
        assert_eq!(v.exit_code(), interfaces::exit::REPLAY_UNREPRODUCIBLE);
        // Still different at the end: no cycle from which it agrees.
        let last = frames.len() - 1;
        frames[last] =
            frame(LogMessage::CmdVel(VelocityCommand { stamp_ns: S + 4 * PERIOD, v_x: 0.1, ..Default::default() }));
        let v = replay(&frames, &cfg, global(&cfg)).verdict();
        assert!(matches!(v, Verdict::PrefixUnreproducible { agrees_from: None, .. }), "{v:?}");
        assert_eq!(replay(&[], &cfg, global(&cfg)).verdict(), Verdict::Empty);
    }
}
