//! The control core: (time, received messages) -> wheel speeds and drive state, with the
//! watchdog, the e-stop latch and the limits. Pure: time is an argument, nothing is read or sent.
//!
//! Each cycle the daemon calls, in this order:
//! 1. [`DriveCore::on_estop`] for every e-stop message received,
//! 2. [`DriveCore::on_command`] for every velocity command received,
//! 3. [`DriveCore::step`] with the cycle time, which returns what to send to the motors.
//!
//! Rules:
//! - A command that is not finite, older than `cmd_timeout`, stamped more than
//!   `max_future_stamp` ahead, or not newer than the last accepted one is rejected and counted.
//! - Determinism: an accepted command is held until the first cycle whose time is strictly later
//!   than its stamp, so in lockstep a command computed at `t` acts at `t + period` whichever
//!   process ran first.
//! - Watchdog: when the command in use is older than `cmd_timeout` (or none was ever received),
//!   the target is zero and the limiter brakes at the deceleration limits.
//! - E-stop: an engaging message zeroes the wheels in the same cycle, without ramp, drops every
//!   held command, and latches; only commands received after a release move the base again.
//! - Motor fault ([`DriveCore::latch_fault`], from the fault monitor): like the e-stop, zero at
//!   once without ramp, but latched until the process restarts (no message clears it).

use interfaces::msg::{DriveFault, DriveState, EmergencyStop, VelocityCommand, drive_flags};
use interfaces::validate::{self, StampError, StampPolicy};
use thiserror::Error;

use crate::config::ShimConfig;
use crate::kinematics::{BodyVelocity, DiffDrive, WheelSpeeds};
use crate::limiter::{AxisLimits, SpeedLimiter};

/// A step longer than this many periods is treated as this long: a jump of the wall clock (or a
/// stalled process) must not allow a jump of velocity.
pub const MAX_DT_PERIODS: u64 = 5;

/// Commands held until their time has come (more than the subscriber buffer of 4).
const HELD_CAPACITY: usize = 8;

/// Everything the core needs, derived from a validated [`ShimConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreConfig {
    /// Control period \[ns\].
    pub period_ns: u64,
    /// Base geometry.
    pub drive: DiffDrive,
    /// Linear velocity limits.
    pub linear: AxisLimits,
    /// Angular velocity limits.
    pub angular: AxisLimits,
    /// Wheel speed limit [rad/s].
    pub max_wheel_speed: f64,
    /// Command timeout \[ns\].
    pub cmd_timeout_ns: u64,
    /// Allowed lead of a command stamp over the cycle time \[ns\].
    pub max_future_ns: u64,
    /// Start with the e-stop latched.
    pub start_latched: bool,
}

impl CoreConfig {
    /// The core's view of a configuration; call [`ShimConfig::validate`] first.
    pub fn from_config(c: &ShimConfig) -> Self {
        Self {
            period_ns: c.period_ns(),
            drive: c.drive(),
            linear: c.linear_limits(),
            angular: c.angular_limits(),
            max_wheel_speed: c.limits.max_wheel_speed,
            cmd_timeout_ns: (c.watchdog.cmd_timeout * 1e9).round() as u64,
            max_future_ns: (c.watchdog.max_future_stamp * 1e9).round() as u64,
            start_latched: c.estop.start_latched,
        }
    }
}

/// Why a velocity command was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Rejection {
    /// A component is NaN or infinite.
    #[error("velocity command is not finite")]
    NotFinite,
    /// Older than the command timeout.
    #[error("velocity command is {age_ns} ns old, more than the {max_ns} ns timeout")]
    Stale {
        /// Age at reception \[ns\].
        age_ns: u64,
        /// The timeout \[ns\].
        max_ns: u64,
    },
    /// Stamped too far in the future.
    #[error("velocity command is stamped {ahead_ns} ns in the future, more than the allowed {max_ns} ns")]
    Future {
        /// Lead over the cycle time \[ns\].
        ahead_ns: u64,
        /// Allowed lead \[ns\].
        max_ns: u64,
    },
    /// Not newer than the last accepted command (duplicate, or a second publisher).
    #[error("velocity command stamped {stamp_ns} ns is not newer than the last accepted one ({last_ns} ns)")]
    OutOfOrder {
        /// Its stamp \[ns\].
        stamp_ns: u64,
        /// Stamp of the last accepted command \[ns\].
        last_ns: u64,
    },
}

/// Counts since start, for the drive state and the periodic log summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Control cycles run.
    pub cycles: u64,
    /// Commands accepted.
    pub accepted: u64,
    /// Commands rejected as not finite.
    pub rejected_not_finite: u64,
    /// Commands rejected as older than the timeout.
    pub rejected_stale: u64,
    /// Commands rejected as stamped too far ahead.
    pub rejected_future: u64,
    /// Commands rejected as not newer than the last accepted one.
    pub rejected_out_of_order: u64,
    /// Valid commands dropped because the e-stop was latched.
    pub ignored_while_estopped: u64,
    /// Valid commands dropped while a motor fault was latched.
    pub ignored_while_faulted: u64,
    /// Valid commands dropped while more than one process published commands.
    pub ignored_while_conflicting: u64,
    /// Times a second live command publisher appeared (transitions to a conflict).
    pub command_conflicts: u64,
    /// Commands dropped because more were held than fit (newer ones replaced them).
    pub held_overflow: u64,
    /// Times the cycle clock stepped back (wall-clock correction, restarted simulation).
    pub clock_steps_back: u64,
    /// Times the watchdog tripped (transitions from a fresh command to none).
    pub watchdog_trips: u64,
    /// E-stop engagements (transitions to latched).
    pub estop_engagements: u64,
    /// Cycles in which a limit changed the command.
    pub limited_cycles: u64,
}

impl Counters {
    /// All rejected commands.
    pub fn rejected(&self) -> u64 {
        self.rejected_not_finite + self.rejected_stale + self.rejected_future + self.rejected_out_of_order
    }
}

/// What one cycle sends to the motors and publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// Wheel speeds to command [rad/s].
    pub wheels: WheelSpeeds,
    /// Drive state to publish; the back-end fields are filled by [`CycleOutput::with_backend`].
    pub state: DriveState,
}

impl CycleOutput {
    /// Adds the back end's health after this cycle's write.
    pub fn with_backend(mut self, last_write_failed: bool, failures: u64) -> DriveState {
        if last_write_failed {
            self.state.flags |= drive_flags::BACKEND_FAULT;
        }
        self.state.backend_failures = failures;
        self.state
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Held {
    stamp_ns: u64,
    body: BodyVelocity,
}

/// The control core of the driver shim.
#[derive(Debug, Clone)]
pub struct DriveCore {
    cfg: CoreConfig,
    policy: StampPolicy,
    linear: SpeedLimiter,
    angular: SpeedLimiter,
    /// Accepted commands not yet applied, oldest first, stamps strictly increasing.
    held: [Held; HELD_CAPACITY],
    held_len: usize,
    /// The command in use (possibly expired).
    active: Option<Held>,
    last_accepted_ns: Option<u64>,
    /// Stamp of the last command applied, kept through an e-stop for the age report.
    last_applied_ns: Option<u64>,
    estop_latched: bool,
    /// The latched motor fault (`DriveFault::None`: none).
    fault: DriveFault,
    inhibited: bool,
    conflict: bool,
    was_fresh: bool,
    last_now_ns: Option<u64>,
    /// Latest cycle time seen by `on_command` or `step`, to notice a clock stepping back.
    latest_now_ns: Option<u64>,
    applied: BodyVelocity,
    counters: Counters,
}

impl DriveCore {
    /// A core at rest, without command, e-stop released (or latched with `start_latched`).
    pub fn new(cfg: CoreConfig) -> Self {
        Self {
            cfg,
            policy: StampPolicy { max_age_ns: cfg.cmd_timeout_ns, max_future_ns: cfg.max_future_ns },
            linear: SpeedLimiter::new(cfg.linear),
            angular: SpeedLimiter::new(cfg.angular),
            held: [Held { stamp_ns: 0, body: BodyVelocity::ZERO }; HELD_CAPACITY],
            held_len: 0,
            active: None,
            last_accepted_ns: None,
            last_applied_ns: None,
            estop_latched: cfg.start_latched,
            fault: DriveFault::None,
            inhibited: false,
            conflict: false,
            was_fresh: false,
            last_now_ns: None,
            latest_now_ns: None,
            applied: BodyVelocity::ZERO,
            counters: Counters::default(),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &CoreConfig {
        &self.cfg
    }

    /// Counts since start.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// True while the e-stop is latched.
    pub fn estop_latched(&self) -> bool {
        self.estop_latched
    }

    /// The body velocity applied by the last cycle.
    pub fn applied(&self) -> BodyVelocity {
        self.applied
    }

    /// Latches a motor fault: from the next [`step`](Self::step) on the wheels are commanded
    /// zero at once (no ramp) and the drive state carries the flag and the cause, until the
    /// process restarts. The first cause is kept.
    pub fn latch_fault(&mut self, cause: DriveFault) {
        if self.fault != DriveFault::None || cause == DriveFault::None {
            return;
        }
        self.fault = cause;
        self.held_len = 0;
        self.active = None;
    }

    /// The latched motor fault (`DriveFault::None`: none).
    pub fn fault(&self) -> DriveFault {
        self.fault
    }

    /// Makes the next [`step`](Self::step) brake towards zero as if no command were fresh (the
    /// daemon calls it when it could not read the e-stop topic: without knowing whether a stop
    /// was requested, the base must not keep driving).
    pub fn inhibit(&mut self) {
        self.inhibited = true;
    }

    /// Sets whether more than one live process publishes commands (the daemon finds out through
    /// the IPC layer). While set, no command is used: the base brakes to a stop at the limits,
    /// every command is still checked and counted but none is accepted, and after the conflict
    /// a fresh command is needed to drive again. Not latched: it clears when one publisher is
    /// left.
    pub fn set_command_conflict(&mut self, conflict: bool) {
        if conflict && !self.conflict {
            self.counters.command_conflicts += 1;
        }
        if conflict {
            self.held_len = 0;
            self.active = None;
        }
        self.conflict = conflict;
    }

    /// True while more than one live process publishes commands.
    pub fn command_conflict(&self) -> bool {
        self.conflict
    }

    /// Handles an e-stop message: engaging (any `engage` other than 0) stops the base in the
    /// coming cycle without ramp and latches; 0 releases the latch.
    pub fn on_estop(&mut self, msg: &EmergencyStop) {
        if msg.engages() {
            if !self.estop_latched {
                self.counters.estop_engagements += 1;
            }
            self.estop_latched = true;
            self.held_len = 0;
            self.active = None;
            self.linear.reset();
            self.angular.reset();
            self.applied = BodyVelocity::ZERO;
        } else {
            self.estop_latched = false;
        }
    }

    /// Notices the cycle clock stepping back: stamps from before the step no longer order
    /// anything, or every new command would be rejected as out of order until the clock caught
    /// up. The command in use is then "from the future" and no longer fresh (see `step`).
    fn note_time(&mut self, now_ns: u64) {
        if self.latest_now_ns.is_some_and(|t| now_ns < t) {
            self.last_accepted_ns = None;
            self.held_len = 0;
            self.counters.clock_steps_back += 1;
        }
        self.latest_now_ns = Some(now_ns);
    }

    /// Validates a velocity command received in the cycle at `now_ns` and holds it until it is
    /// due. A rejected command is counted and changes nothing else.
    pub fn on_command(&mut self, cmd: &VelocityCommand, now_ns: u64) -> Result<(), Rejection> {
        self.note_time(now_ns);
        if validate::check_velocity_command(cmd).is_err() {
            self.counters.rejected_not_finite += 1;
            return Err(Rejection::NotFinite);
        }
        if let Err(e) = self.policy.check(cmd.stamp_ns, now_ns, self.last_accepted_ns) {
            return Err(match e {
                StampError::Stale { age_ns, max_ns } => {
                    self.counters.rejected_stale += 1;
                    Rejection::Stale { age_ns, max_ns }
                }
                StampError::Future { ahead_ns, max_ns } => {
                    self.counters.rejected_future += 1;
                    Rejection::Future { ahead_ns, max_ns }
                }
                StampError::OutOfOrder { stamp_ns, last_ns } => {
                    self.counters.rejected_out_of_order += 1;
                    Rejection::OutOfOrder { stamp_ns, last_ns }
                }
            });
        }
        if self.estop_latched {
            self.counters.ignored_while_estopped += 1;
            return Ok(());
        }
        if self.fault != DriveFault::None {
            self.counters.ignored_while_faulted += 1;
            return Ok(());
        }
        if self.conflict {
            // Which of the publishers sent it is unknown: neither may steer. The stamps still
            // order the stream, so a command older than the last one is rejected as before.
            self.counters.ignored_while_conflicting += 1;
            self.last_accepted_ns = Some(cmd.stamp_ns);
            return Ok(());
        }
        self.counters.accepted += 1;
        self.last_accepted_ns = Some(cmd.stamp_ns);
        let held = Held { stamp_ns: cmd.stamp_ns, body: BodyVelocity { v: cmd.v_x, omega: cmd.omega } };
        if self.held_len == HELD_CAPACITY {
            // Drop the oldest: a newer command supersedes it anyway.
            self.held.copy_within(1.., 0);
            self.held_len -= 1;
            self.counters.held_overflow += 1;
        }
        self.held[self.held_len] = held;
        self.held_len += 1;
        Ok(())
    }

    /// Runs the cycle at `now_ns` (the timer's clock, the same clock as the command stamps).
    pub fn step(&mut self, now_ns: u64) -> CycleOutput {
        self.note_time(now_ns);
        let dt_ns = match self.last_now_ns {
            None => self.cfg.period_ns,
            // The timer runs on a monotonic clock; only the stamps jump with the wall clock. A
            // step back (or none) is still one cycle of real time.
            Some(last) if now_ns > last => (now_ns - last).min(MAX_DT_PERIODS * self.cfg.period_ns),
            Some(_) => self.cfg.period_ns,
        };
        let dt = dt_ns as f64 * 1e-9;
        self.last_now_ns = Some(now_ns);
        self.counters.cycles += 1;

        // Apply the newest held command that is due (stamp strictly before now).
        let due = self.held[..self.held_len].iter().rposition(|h| h.stamp_ns < now_ns);
        if let Some(i) = due {
            self.active = Some(self.held[i]);
            self.last_applied_ns = Some(self.held[i].stamp_ns);
            self.held.copy_within(i + 1..self.held_len, 0);
            self.held_len -= i + 1;
        }

        // Fresh: stamped before now (a clock that stepped back makes it future, hence not fresh)
        // and no older than the timeout.
        let fresh = self.active.filter(|c| c.stamp_ns < now_ns && now_ns - c.stamp_ns <= self.cfg.cmd_timeout_ns);
        let mut flags = 0;
        if self.conflict {
            flags |= drive_flags::COMMAND_CONFLICT;
        }
        let mut limited = false;
        if self.fault != DriveFault::None {
            flags |= drive_flags::FAULT;
        }
        if self.estop_latched {
            flags |= drive_flags::ESTOP_LATCHED;
        }
        if self.estop_latched || self.fault != DriveFault::None {
            self.inhibited = false;
            self.linear.reset();
            self.angular.reset();
            self.applied = BodyVelocity::ZERO;
        } else {
            let usable = if core::mem::take(&mut self.inhibited) { None } else { fresh };
            let target = match usable {
                Some(c) => {
                    // Saturate the command itself so that its curvature is kept in steady state.
                    let (t, sat) = self.cfg.drive.saturate(c.body, self.cfg.max_wheel_speed);
                    limited |= sat;
                    t
                }
                None => {
                    flags |= drive_flags::WATCHDOG_TRIPPED;
                    BodyVelocity::ZERO
                }
            };
            let (v, lim_v) = self.linear.step(target.v, dt);
            let (omega, lim_w) = self.angular.step(target.omega, dt);
            limited |= lim_v | lim_w;
            // While v and omega ramp at their own rates the pair can leave the wheel limits for
            // a moment: saturate the output too (the actuator limit wins over the ramp).
            let (out, sat) = self.cfg.drive.saturate(BodyVelocity { v, omega }, self.cfg.max_wheel_speed);
            if sat {
                limited = true;
                self.linear.override_last(out.v, dt);
                self.angular.override_last(out.omega, dt);
            }
            self.applied = out;
        }
        if fresh.is_none() && self.was_fresh {
            self.counters.watchdog_trips += 1;
        }
        self.was_fresh = fresh.is_some();
        if limited {
            flags |= drive_flags::LIMITING;
            self.counters.limited_cycles += 1;
        }
        let wheels = self.cfg.drive.to_wheels(self.applied);
        CycleOutput {
            wheels,
            state: DriveState {
                stamp_ns: now_ns,
                cycle: self.counters.cycles,
                left_rad_s: wheels.left,
                right_rad_s: wheels.right,
                v_x: self.applied.v,
                omega: self.applied.omega,
                flags,
                fault: self.fault.code(),
                rejected_commands: self.counters.rejected(),
                backend_failures: 0,
                command_age_ns: self.last_applied_ns.map_or(u64::MAX, |s| now_ns.saturating_sub(s)),
            },
        }
    }
}
