//! The simulation core: world, base, lidar, odometry and bumper stepped on a fixed time grid.
//! No I/O and no clock of its own: the caller publishes what [`Sim::take_due`] says, feeds the
//! commands it received, and calls [`Sim::step`] once per tick.
//!
//! Determinism: the motion over `[t, t + step]` uses the newest command whose stamp is strictly
//! earlier than `t` (interfaces::clock), and every random draw comes from seeded streams whose use
//! does not depend on timing. Two runs fed the same commands produce identical trajectories.

use interfaces::geometry::Footprint;
use interfaces::msg::{LaserScan, Odometry, Pose2D, Twist2D, VelocityCommand, WheelCommand, WheelState};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;
use serde::Serialize;

use crate::base::{Base, Target, integrate};
use crate::config::{FeedbackFault, FootprintShape, OdometryConfig, RobotModel, SimConfig, WheelFeedbackConfig};
use crate::error::SimError;
use crate::lidar::Lidar;
use crate::world::World;
use interfaces::geometry::wrap_left_open;

/// Simulated time of the first tick \[ns\]: 1 s, so that a stamp of 0 always means "unset".
pub const SIM_START_NS: u64 = 1_000_000_000;

/// Commands beyond these magnitudes are malformed rather than ambitious, and are rejected.
pub const MAX_PLAUSIBLE_SPEED: f64 = 20.0;
/// [rad/s] of the base's yaw rate.
pub const MAX_PLAUSIBLE_YAW_RATE: f64 = 50.0;
/// [rad/s] of a wheel.
pub const MAX_PLAUSIBLE_WHEEL_SPEED: f64 = 1000.0;

/// RNG stream of the odometry noise.
const ODOM_STREAM: u64 = 2;
/// RNG stream of the wheel encoder noise.
const WHEEL_STREAM: u64 = 4;
/// Commands kept while waiting for their time (a command is used once its stamp is in the past).
const INBOX_CAPACITY: usize = 16;
/// The recorded path gets a new sample after this much motion [m] or turn [rad].
const PATH_SAMPLE_DISTANCE: f64 = 0.01;
const PATH_SAMPLE_TURN: f64 = 0.05;

/// Why a command was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandRejection {
    /// A value is NaN or infinite.
    #[error("the command is not finite")]
    NotFinite,
    /// A value is beyond what any base could do (see `MAX_PLAUSIBLE_*`).
    #[error("the command exceeds the plausibility limits")]
    Implausible,
    /// The base model takes the other kind of command (wheels versus body velocity).
    #[error("the {0} base does not take this kind of command")]
    WrongKind(&'static str),
    /// Not newer than the command already in use.
    #[error("the command is older than the one in use")]
    OutOfOrder,
}

/// A bumper contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Collision {
    /// Simulated time of first contact \[ns\].
    pub time_ns: u64,
    /// Ground-truth pose of the base at first contact.
    pub x: f64,
    /// \[m\]
    pub y: f64,
    /// \[rad\]
    pub yaw: f64,
}

/// One sample of the driven (ground-truth) path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathSample {
    /// Simulated time since the start \[s\].
    pub t_s: f64,
    /// \[m\]
    pub x: f64,
    /// \[m\]
    pub y: f64,
    /// \[rad\]
    pub yaw: f64,
}

/// Counters of the command input, reported at the end of a run (never logged per tick).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CommandCounters {
    /// Commands accepted into the inbox.
    pub accepted: u64,
    /// Rejected: not finite.
    pub not_finite: u64,
    /// Rejected: beyond the plausibility limits.
    pub implausible: u64,
    /// Rejected: wrong kind for the base model.
    pub wrong_kind: u64,
    /// Rejected: older than the command in use.
    pub out_of_order: u64,
    /// Dropped because too many commands were waiting for their time.
    pub overflowed: u64,
    /// Times the base stopped because its command had timed out.
    pub timeouts: u64,
}

/// Figures of a run so far.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunStats {
    /// Distance driven by the ground truth \[m\].
    pub path_length_m: f64,
    /// Smallest clearance between footprint and obstacles so far \[m\] (0 after a collision;
    /// infinite in a world without obstacles).
    pub min_clearance_m: f64,
    /// The first bumper contact, if any.
    pub collision: Option<Collision>,
    /// Command input counters.
    pub commands: CommandCounters,
}

/// What is due for publication at the current time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Due {
    /// A lidar scan.
    pub scan: bool,
    /// An odometry message.
    pub odom: bool,
}

/// A rate on the tick grid: due at the first tick at or after each nominal time, so the mean
/// rate is exact and nothing drifts.
#[derive(Debug, Clone)]
struct Schedule {
    start_ns: u64,
    period_ns: f64,
    k: u64,
}

impl Schedule {
    fn new(start_ns: u64, rate_hz: f64) -> Self {
        Self { start_ns, period_ns: 1.0e9 / rate_hz, k: 0 }
    }

    fn nominal(&self, k: u64) -> u64 {
        self.start_ns + (k as f64 * self.period_ns).round() as u64
    }

    fn take(&mut self, now_ns: u64) -> bool {
        if now_ns < self.nominal(self.k) {
            return false;
        }
        while self.nominal(self.k) <= now_ns {
            self.k += 1;
        }
        true
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Command {
    stamp_ns: u64,
    target: Target,
}

/// The simulation.
#[derive(Debug, Clone)]
pub struct Sim {
    world: World,
    footprint: Footprint,
    lidar: Lidar,
    base: Base,
    step_ns: u64,
    substeps: u32,
    command_timeout_ns: u64,
    start_ns: u64,
    now_ns: u64,
    truth: Pose2D,
    odom: Pose2D,
    odom_twist: Twist2D,
    odom_cfg: OdometryConfig,
    odom_noise: Option<(Normal<f64>, Normal<f64>)>,
    odom_rng: ChaCha8Rng,
    scan_schedule: Schedule,
    odom_schedule: Schedule,
    scan_seq: u64,
    odom_seq: u64,
    wheel_cfg: WheelFeedbackConfig,
    wheel_rng: ChaCha8Rng,
    wheel_seq: u64,
    /// The left wheel's angle when an injected stall began.
    stalled_left: Option<f64>,
    inbox: Vec<Command>,
    active: Option<Command>,
    timed_out: bool,
    counters: CommandCounters,
    path_length: f64,
    min_clearance: f64,
    collision: Option<Collision>,
    path: Vec<PathSample>,
}

impl Sim {
    /// A simulation of `world` with the robot at `start` at time `start_ns`, every noise source
    /// seeded from `seed`. `cfg` must have passed [`SimConfig::validate`].
    pub fn new(world: World, cfg: &SimConfig, start: Pose2D, seed: u64, start_ns: u64) -> Result<Self, SimError> {
        cfg.validate()?;
        if !(start.x.is_finite() && start.y.is_finite() && start.yaw.is_finite()) {
            return Err(SimError::Pose { what: "start pose", message: format!("{start:?} is not finite") });
        }
        let footprint = match cfg.footprint.shape {
            FootprintShape::Circle => Footprint::Circle { radius: cfg.footprint.radius },
            FootprintShape::Rectangle => Footprint::Rectangle {
                front: 0.5 * cfg.footprint.length,
                rear: 0.5 * cfg.footprint.length,
                half_width: 0.5 * cfg.footprint.width,
            },
        };
        let o = &cfg.odometry;
        let odom_noise = if o.linear_noise_std > 0.0 || o.angular_noise_std > 0.0 {
            let n = |s: f64, f: &str| Normal::new(0.0, s).map_err(|e| SimError::Config(format!("odometry.{f}: {e}")));
            Some((n(o.linear_noise_std, "linear_noise_std")?, n(o.angular_noise_std, "angular_noise_std")?))
        } else {
            None
        };
        let mut odom_rng = ChaCha8Rng::seed_from_u64(seed);
        odom_rng.set_stream(ODOM_STREAM);
        let mut wheel_rng = ChaCha8Rng::seed_from_u64(seed);
        wheel_rng.set_stream(WHEEL_STREAM);
        let start = Pose2D { yaw: wrap_left_open(start.yaw), ..start };
        let mut sim = Self {
            lidar: Lidar::new(&cfg.lidar, seed)?,
            base: Base::new(&cfg.base),
            footprint,
            step_ns: cfg.step_ns(),
            substeps: cfg.base.substeps,
            command_timeout_ns: (cfg.base.command_timeout_s * 1e9) as u64,
            start_ns,
            now_ns: start_ns,
            truth: start,
            odom: start,
            odom_twist: Twist2D::default(),
            odom_cfg: o.clone(),
            odom_noise,
            odom_rng,
            scan_schedule: Schedule::new(start_ns, cfg.lidar.rate_hz),
            odom_schedule: Schedule::new(start_ns, o.rate_hz),
            scan_seq: 0,
            odom_seq: 0,
            wheel_cfg: cfg.wheel_feedback.clone(),
            wheel_rng,
            wheel_seq: 0,
            stalled_left: None,
            inbox: Vec::with_capacity(INBOX_CAPACITY),
            active: None,
            timed_out: false,
            counters: CommandCounters::default(),
            path_length: 0.0,
            min_clearance: f64::INFINITY,
            collision: None,
            path: vec![PathSample { t_s: 0.0, x: start.x, y: start.y, yaw: start.yaw }],
            world,
        };
        if sim.world.collides(&sim.footprint, &start) {
            sim.collision = Some(Collision { time_ns: start_ns, x: start.x, y: start.y, yaw: start.yaw });
            sim.min_clearance = 0.0;
        } else {
            sim.min_clearance = sim.world.clearance(&sim.footprint, &start, f64::INFINITY);
        }
        Ok(sim)
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The lidar.
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// The bumper footprint.
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }

    /// The base model.
    pub fn model(&self) -> RobotModel {
        self.base.model()
    }

    /// Current simulated time \[ns\].
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// Time of the first tick \[ns\].
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// Moves the start of the clock to `start_ns` before the first step. A wall-clock simulation
    /// anchors its clock when its loop starts, not when it was built: loading the map and joining
    /// the domain can take hundreds of milliseconds on a loaded board, and every message stamped
    /// from an earlier anchor would reach the planner that much older (and be refused as stale).
    /// Returns false, changing nothing, once the simulation has stepped.
    pub fn restart_clock(&mut self, start_ns: u64) -> bool {
        if self.now_ns != self.start_ns || self.scan_schedule.k != 0 || self.odom_schedule.k != 0 {
            return false;
        }
        self.start_ns = start_ns;
        self.now_ns = start_ns;
        self.scan_schedule.start_ns = start_ns;
        self.odom_schedule.start_ns = start_ns;
        if let Some(c) = self.collision.as_mut() {
            c.time_ns = start_ns;
        }
        true
    }

    /// Simulated time since the start \[s\].
    pub fn elapsed_s(&self) -> f64 {
        (self.now_ns - self.start_ns) as f64 * 1e-9
    }

    /// Simulated time per step \[ns\].
    pub fn step_ns(&self) -> u64 {
        self.step_ns
    }

    /// Ground-truth pose (for evaluation; never published to the planner).
    pub fn truth(&self) -> Pose2D {
        self.truth
    }

    /// Pose in the odom frame (equal to the ground truth without odometry noise).
    pub fn odom_pose(&self) -> Pose2D {
        self.odom
    }

    /// The first bumper contact, if any.
    pub fn collision(&self) -> Option<Collision> {
        self.collision
    }

    /// Figures of the run so far.
    pub fn stats(&self) -> RunStats {
        RunStats {
            path_length_m: self.path_length,
            min_clearance_m: self.min_clearance,
            collision: self.collision,
            commands: self.counters,
        }
    }

    /// The driven path, sampled every centimetre of motion (and the current pose last).
    pub fn path(&self) -> Vec<PathSample> {
        let mut p = self.path.clone();
        let now = self.sample();
        if p.last() != Some(&now) {
            p.push(now);
        }
        p
    }

    /// What to publish at the current time; call once per tick, before [`Sim::fill_scan`] and
    /// [`Sim::odometry`].
    pub fn take_due(&mut self) -> Due {
        Due { scan: self.scan_schedule.take(self.now_ns), odom: self.odom_schedule.take(self.now_ns) }
    }

    /// Writes the scan of the current time into `out` (in place: a scan is 15 kB).
    pub fn fill_scan(&mut self, out: &mut LaserScan) {
        self.scan_seq += 1;
        let pose = self.truth;
        self.lidar.fill(&self.world, &pose, self.now_ns, self.scan_seq, out);
    }

    /// The odometry message of the current time.
    pub fn odometry(&mut self) -> Odometry {
        self.odom_seq += 1;
        Odometry { stamp_ns: self.now_ns, seq: self.odom_seq, pose: self.odom, twist: self.odom_twist }
    }

    /// The wheel encoders' reading at the current time (differential drive only; `None` for
    /// the ideal models), with the configured encoder noise (seeded; drawn only when set).
    pub fn wheel_state(&mut self) -> Option<WheelState> {
        if self.base.model() != RobotModel::DiffDrive {
            return None;
        }
        let fault = if self.now_ns.saturating_sub(self.start_ns) >= (self.wheel_cfg.fault_at_s * 1e9).round() as u64 {
            self.wheel_cfg.fault
        } else {
            FeedbackFault::None
        };
        if fault == FeedbackFault::Lost {
            return None;
        }
        self.wheel_seq += 1;
        let (p, w) = (self.base.wheel_positions(), self.base.wheel_speeds());
        let mut m = [p[0], w[0], p[1], w[1]];
        if fault == FeedbackFault::StallLeft {
            // The left encoder holds the angle it had when the stall began.
            let held = *self.stalled_left.get_or_insert(p[0]);
            m[0] = held;
            m[1] = 0.0;
        }
        let c = &self.wheel_cfg;
        for (i, x) in m.iter_mut().enumerate() {
            let std = if i % 2 == 0 { c.position_noise_std } else { c.velocity_noise_std };
            if std > 0.0 {
                // A positive, finite standard deviation: the distribution exists.
                if let Ok(n) = Normal::new(0.0, std) {
                    *x += self.wheel_rng.sample(n);
                }
            }
        }
        Some(WheelState {
            stamp_ns: self.now_ns,
            seq: self.wheel_seq,
            left_position_rad: m[0],
            left_velocity_rad_s: m[1],
            right_position_rad: m[2],
            right_velocity_rad_s: m[3],
            error: if fault == FeedbackFault::ControllerError { self.wheel_cfg.fault_error_code } else { 0 },
            _reserved: 0,
        })
    }

    /// Offers a wheel command (differential drive).
    pub fn push_wheel_command(&mut self, cmd: &WheelCommand) -> Result<(), CommandRejection> {
        let result = self.check_wheel(cmd).map(|()| Command {
            stamp_ns: cmd.stamp_ns,
            target: Target::Wheels { left: cmd.left_rad_s, right: cmd.right_rad_s },
        });
        self.accept(result)
    }

    /// Offers a body velocity command (unicycle, holonomic).
    pub fn push_velocity_command(&mut self, cmd: &VelocityCommand) -> Result<(), CommandRejection> {
        let result = self.check_velocity(cmd).map(|()| Command {
            stamp_ns: cmd.stamp_ns,
            target: Target::Velocity(Twist2D { v_x: cmd.v_x, v_y: cmd.v_y, omega: cmd.omega }),
        });
        self.accept(result)
    }

    fn check_wheel(&self, cmd: &WheelCommand) -> Result<(), CommandRejection> {
        if self.base.model() != RobotModel::DiffDrive {
            return Err(CommandRejection::WrongKind(self.base.model().name()));
        }
        if !(cmd.left_rad_s.is_finite() && cmd.right_rad_s.is_finite()) {
            return Err(CommandRejection::NotFinite);
        }
        if cmd.left_rad_s.abs() > MAX_PLAUSIBLE_WHEEL_SPEED || cmd.right_rad_s.abs() > MAX_PLAUSIBLE_WHEEL_SPEED {
            return Err(CommandRejection::Implausible);
        }
        Ok(())
    }

    fn check_velocity(&self, cmd: &VelocityCommand) -> Result<(), CommandRejection> {
        if self.base.model() == RobotModel::DiffDrive {
            return Err(CommandRejection::WrongKind(self.base.model().name()));
        }
        interfaces::validate::check_velocity_command(cmd).map_err(|_| CommandRejection::NotFinite)?;
        if cmd.v_x.abs() > MAX_PLAUSIBLE_SPEED
            || cmd.v_y.abs() > MAX_PLAUSIBLE_SPEED
            || cmd.omega.abs() > MAX_PLAUSIBLE_YAW_RATE
        {
            return Err(CommandRejection::Implausible);
        }
        Ok(())
    }

    fn accept(&mut self, cmd: Result<Command, CommandRejection>) -> Result<(), CommandRejection> {
        let cmd = cmd.and_then(|c| match self.active {
            Some(a) if c.stamp_ns <= a.stamp_ns => Err(CommandRejection::OutOfOrder),
            _ => Ok(c),
        });
        match cmd {
            Ok(c) => {
                if self.inbox.len() == INBOX_CAPACITY {
                    // Keep the newest: drop the oldest waiting command.
                    self.inbox.remove(0);
                    self.counters.overflowed += 1;
                }
                self.inbox.push(c);
                self.counters.accepted += 1;
                Ok(())
            }
            Err(e) => {
                match e {
                    CommandRejection::NotFinite => self.counters.not_finite += 1,
                    CommandRejection::Implausible => self.counters.implausible += 1,
                    CommandRejection::WrongKind(_) => self.counters.wrong_kind += 1,
                    CommandRejection::OutOfOrder => self.counters.out_of_order += 1,
                }
                Err(e)
            }
        }
    }

    /// Makes the newest command stamped strictly before `now` the active one.
    fn select_command(&mut self, now: u64) {
        let mut newest: Option<Command> = self.active;
        self.inbox.retain(|c| {
            if c.stamp_ns < now {
                if newest.is_none_or(|n| c.stamp_ns >= n.stamp_ns) {
                    newest = Some(*c);
                }
                false
            } else {
                true
            }
        });
        self.active = newest;
    }

    /// Integrates from the current time to the next tick.
    pub fn step(&mut self) {
        let now = self.now_ns;
        self.select_command(now);
        let target = match self.active {
            _ if self.collision.is_some() => Target::Stop,
            Some(c) if now - c.stamp_ns.min(now) <= self.command_timeout_ns => {
                self.timed_out = false;
                c.target
            }
            Some(_) => {
                if !self.timed_out {
                    self.timed_out = true;
                    self.counters.timeouts += 1;
                }
                Target::Stop
            }
            None => Target::Stop,
        };
        self.base.set_target(target);
        let noise = self.draw_odometry_noise();
        let dt = self.step_ns as f64 * 1e-9 / self.substeps as f64;
        for k in 0..self.substeps {
            if self.collision.is_some() {
                break;
            }
            let wheel_twist = self.base.advance(dt);
            let twist = self.ground_twist(wheel_twist);
            let next = integrate(&self.truth, &twist, dt);
            if self.world.collides(&self.footprint, &next) {
                let hit = self.first_contact(&twist, dt);
                let pose = integrate(&self.truth, &twist, hit);
                self.advance_odometry(&twist, noise, hit);
                self.path_length += twist.v_x.hypot(twist.v_y) * hit;
                self.truth = pose;
                let time_ns = now + ((k as f64 * dt + hit) * 1e9).round() as u64;
                self.collision = Some(Collision { time_ns, x: pose.x, y: pose.y, yaw: pose.yaw });
                self.min_clearance = 0.0;
                self.base.halt();
                self.odom_twist = Twist2D::default();
                break;
            }
            self.advance_odometry(&twist, noise, dt);
            self.path_length += twist.v_x.hypot(twist.v_y) * dt;
            self.truth = next;
            if self.min_clearance > 0.0 {
                self.min_clearance = self.world.clearance(&self.footprint, &next, self.min_clearance);
            }
        }
        self.now_ns = now + self.step_ns;
        self.record_path();
    }

    /// The motion over ground of a wheel twist: with slip, the base moves by the unslipped part
    /// of the wheels' rotation only.
    fn ground_twist(&self, t: Twist2D) -> Twist2D {
        let k = 1.0 - self.wheel_cfg.slip;
        if k == 1.0 || self.base.model() != RobotModel::DiffDrive {
            t
        } else {
            Twist2D { v_x: t.v_x * k, v_y: t.v_y * k, omega: t.omega * k }
        }
    }

    /// Earliest time in `(0, dt]` at which the footprint, moving with `twist` from the current
    /// pose, touches an obstacle (bisection to well below a micrometre).
    fn first_contact(&self, twist: &Twist2D, dt: f64) -> f64 {
        let (mut free, mut hit) = (0.0, dt);
        for _ in 0..48 {
            let mid = 0.5 * (free + hit);
            if self.world.collides(&self.footprint, &integrate(&self.truth, twist, mid)) {
                hit = mid;
            } else {
                free = mid;
            }
        }
        hit
    }

    /// Draws this step's odometry noise (linear, sideways, angular); none without noise.
    fn draw_odometry_noise(&mut self) -> [f64; 3] {
        match &self.odom_noise {
            Some((lin, ang)) => [self.odom_rng.sample(lin), self.odom_rng.sample(lin), self.odom_rng.sample(ang)],
            None => [0.0; 3],
        }
    }

    /// Integrates the odometry pose with the measured twist: scale error, bias and noise act
    /// only while the base moves (wheel odometry reads zero at standstill).
    fn advance_odometry(&mut self, twist: &Twist2D, noise: [f64; 3], dt: f64) {
        let measured = if self.odom_cfg.is_exact() || *twist == Twist2D::default() {
            *twist
        } else {
            let k = 1.0 + self.odom_cfg.linear_scale_error;
            let v_y = if self.base.model() == RobotModel::Holonomic { twist.v_y * k + noise[1] } else { 0.0 };
            Twist2D { v_x: twist.v_x * k + noise[0], v_y, omega: twist.omega + self.odom_cfg.angular_bias + noise[2] }
        };
        self.odom = integrate(&self.odom, &measured, dt);
        self.odom_twist = measured;
    }

    fn sample(&self) -> PathSample {
        PathSample { t_s: self.elapsed_s(), x: self.truth.x, y: self.truth.y, yaw: self.truth.yaw }
    }

    fn record_path(&mut self) {
        let s = self.sample();
        let moved = self.path.last().is_none_or(|l| {
            (s.x - l.x).hypot(s.y - l.y) >= PATH_SAMPLE_DISTANCE
                || wrap_left_open(s.yaw - l.yaw).abs() >= PATH_SAMPLE_TURN
        });
        if moved || self.collision.is_some_and(|c| c.time_ns + self.step_ns > self.now_ns) {
            self.path.push(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Dynamics;
    use interfaces::map::{FREE, OCCUPIED, OccupancyMap};

    /// A 10 m x 10 m room (0.05 m cells, origin at (0, 0)) with border walls and a wall at
    /// x in [8, 8.05].
    fn room() -> World {
        let mut m = OccupancyMap::new(200, 200, 0.05, 0.0, 0.0, FREE);
        for i in 0..200 {
            for (x, y) in [(160, i), (0, i), (i, 0), (i, 199)] {
                m.set(x, y, OCCUPIED);
            }
        }
        World::from_map(m)
    }

    fn cfg(model: RobotModel) -> SimConfig {
        let mut c = SimConfig::default();
        c.base.model = model;
        c.lidar.beams = Some(360);
        c
    }

    fn vel(stamp_ns: u64, v_x: f64, omega: f64) -> VelocityCommand {
        VelocityCommand { stamp_ns, seq: 0, v_x, v_y: 0.0, omega }
    }

    #[test]
    fn sensors_are_due_on_the_tick_grid_at_their_rates() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        let (mut scans, mut odoms) = (Vec::new(), Vec::new());
        for _ in 0..100 {
            let due = sim.take_due();
            if due.scan {
                scans.push((sim.now_ns() - SIM_START_NS) / 1_000_000);
            }
            if due.odom {
                odoms.push((sim.now_ns() - SIM_START_NS) / 1_000_000);
            }
            sim.step();
        }
        assert_eq!(&scans[..7], &[0, 40, 70, 100, 140, 170, 200]);
        assert_eq!(scans.len(), 30, "30 Hz over one second");
        assert_eq!(odoms.len(), 50);
        assert!(odoms.iter().all(|t| t % 20 == 0));
    }

    #[test]
    fn a_restarted_clock_stamps_from_the_new_start_and_only_before_the_first_step() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        let later = SIM_START_NS + 338_000_000;
        assert!(sim.restart_clock(later));
        assert_eq!((sim.start_ns(), sim.now_ns(), sim.odometry().stamp_ns), (later, later, later));
        assert!(sim.take_due().scan, "the first scan is due at the new start");
        sim.step();
        assert!(!sim.take_due().scan, "the next scan keeps its 30 Hz spacing from the new start");
        assert!(!sim.restart_clock(SIM_START_NS), "a stepped simulation keeps its clock");
        assert_eq!(sim.now_ns(), later + sim.step_ns());
    }

    #[test]
    fn a_command_acts_from_the_first_tick_strictly_after_its_stamp() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        let t0 = sim.now_ns();
        sim.push_velocity_command(&vel(t0, 1.0, 0.0)).unwrap();
        sim.step(); // [t0, t0 + 10 ms]: the command stamped t0 is not yet in the past.
        assert_eq!(sim.truth().x, 2.0);
        sim.step(); // [t0 + 10 ms, t0 + 20 ms] at 1 m/s.
        assert!((sim.truth().x - 2.01).abs() < 1e-12, "{:?}", sim.truth());
        assert_eq!(sim.odom_pose(), sim.truth(), "odom equals ground truth without noise");
    }

    #[test]
    fn the_base_stops_when_commands_stop_arriving() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        sim.push_velocity_command(&vel(sim.now_ns(), 0.5, 0.0)).unwrap();
        for _ in 0..100 {
            sim.step();
        }
        // Moving from t0 + 10 ms until the command is older than 0.5 s: 0.5 s at 0.5 m/s.
        assert!((sim.truth().x - 2.25).abs() < 1e-9, "{:?}", sim.truth());
        assert_eq!(sim.stats().commands.timeouts, 1);
    }

    #[test]
    fn malformed_and_stale_commands_are_counted_and_never_move_the_base() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Holonomic), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS)
                .unwrap();
        let t = sim.now_ns();
        assert_eq!(sim.push_velocity_command(&vel(t, f64::NAN, 0.0)), Err(CommandRejection::NotFinite));
        assert_eq!(sim.push_velocity_command(&vel(t, 1e6, 0.0)), Err(CommandRejection::Implausible));
        let w = WheelCommand { stamp_ns: t, seq: 0, left_rad_s: 1.0, right_rad_s: 1.0 };
        assert!(matches!(sim.push_wheel_command(&w), Err(CommandRejection::WrongKind(_))));
        sim.push_velocity_command(&vel(t, 0.1, 0.0)).unwrap();
        sim.step();
        sim.step();
        assert_eq!(sim.push_velocity_command(&vel(t, 0.2, 0.0)), Err(CommandRejection::OutOfOrder));
        let c = sim.stats().commands;
        assert_eq!((c.not_finite, c.implausible, c.wrong_kind, c.out_of_order, c.accepted), (1, 1, 1, 1, 1));
        // A command stamped 0 ("unset") is long timed out.
        let mut idle =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 2.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        idle.push_velocity_command(&vel(0, 1.0, 0.0)).unwrap();
        idle.step();
        idle.step();
        assert_eq!(idle.truth().x, 2.0);
    }

    #[test]
    fn driving_into_the_wall_records_the_first_contact_and_stops() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 7.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        for k in 0..300 {
            let t = sim.now_ns();
            sim.push_velocity_command(&vel(t, 0.5, 0.0)).unwrap();
            sim.step();
            if k > 250 {
                assert!(sim.collision().is_some());
            }
        }
        let c = sim.collision().expect("a collision");
        // Contact when the 0.2 m bumper reaches the wall face at x = 8: centre at 7.8.
        assert!((c.x - 7.8).abs() < 1e-6, "{c:?}");
        // It started moving at t0 + 10 ms, at 0.5 m/s: 0.8 m takes 1.6 s.
        let t = (c.time_ns - SIM_START_NS) as f64 * 1e-9;
        assert!((t - 1.61).abs() < 1e-6, "{t}");
        assert_eq!(sim.truth().x, c.x, "the base stays where it hit");
        let s = sim.stats();
        assert_eq!(s.min_clearance_m, 0.0);
        assert!((s.path_length_m - 0.8).abs() < 1e-6, "{}", s.path_length_m);
    }

    #[test]
    fn clearance_and_path_length_are_tracked() {
        let mut sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 6.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        assert!((sim.stats().min_clearance_m - 1.8).abs() < 1e-9);
        for _ in 0..101 {
            let t = sim.now_ns();
            sim.push_velocity_command(&vel(t, 1.0, 0.0)).unwrap();
            sim.step();
        }
        // One second at 1 m/s after the first step: 1.0 m closer to the wall.
        let s = sim.stats();
        assert!((s.path_length_m - 1.0).abs() < 1e-9, "{}", s.path_length_m);
        assert!((s.min_clearance_m - 0.8).abs() < 1e-9, "{}", s.min_clearance_m);
    }

    #[test]
    fn a_start_inside_an_obstacle_is_a_collision_at_time_zero() {
        let sim =
            Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D { x: 7.9, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        assert_eq!(sim.collision().map(|c| c.time_ns), Some(SIM_START_NS));
    }

    /// A scripted command sequence: a slalom with time-varying wheel speeds.
    fn scripted_run(seed: u64, noisy: bool) -> (Vec<Pose2D>, Vec<Vec<f32>>) {
        let mut c = cfg(RobotModel::DiffDrive);
        c.base.dynamics = Dynamics::SecondOrder;
        if noisy {
            c.lidar.noise_std = 0.01;
            c.odometry.linear_noise_std = 0.02;
            c.odometry.angular_noise_std = 0.05;
        }
        let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, seed, SIM_START_NS).unwrap();
        let mut scan = LaserScan::EMPTY;
        let (mut poses, mut scans) = (Vec::new(), Vec::new());
        for k in 0..400u64 {
            let due = sim.take_due();
            if due.scan {
                sim.fill_scan(&mut scan);
                scans.push(scan.valid_ranges().to_vec());
            }
            if due.odom {
                poses.push(sim.odometry().pose);
            }
            let phase = k as f64 * 0.02;
            let cmd = WheelCommand {
                stamp_ns: sim.now_ns(),
                seq: k,
                left_rad_s: 10.0 + 5.0 * phase.sin(),
                right_rad_s: 10.0 - 5.0 * phase.sin(),
            };
            sim.push_wheel_command(&cmd).unwrap();
            sim.step();
            poses.push(sim.truth());
        }
        (poses, scans)
    }

    #[test]
    fn two_runs_with_the_same_seed_are_identical() {
        let a = scripted_run(3, true);
        let b = scripted_run(3, true);
        assert_eq!(a, b);
        let c = scripted_run(4, true);
        assert_ne!(a.1, c.1, "another seed, other noise");
        let exact = scripted_run(3, false);
        assert!(exact.0.iter().any(|p| p.x > 1.5), "the robot moved");
    }

    fn wheels(stamp_ns: u64, left: f64, right: f64) -> WheelCommand {
        WheelCommand { stamp_ns, seq: 0, left_rad_s: left, right_rad_s: right }
    }

    #[test]
    fn the_wheel_state_counts_the_wheels_rotation_and_moves_with_the_truth() {
        let mut c = cfg(RobotModel::DiffDrive);
        c.base.dynamics = Dynamics::FirstOrder;
        let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        let first = sim.wheel_state().unwrap();
        assert_eq!((first.stamp_ns, first.seq, first.left_position_rad, first.error), (SIM_START_NS, 1, 0.0, 0));
        sim.push_wheel_command(&wheels(sim.now_ns(), 10.0, 10.0)).unwrap();
        for _ in 0..41 {
            sim.step();
        }
        // Moving from the second step on: 40 steps of 10 ms at 10 rad/s (within the command timeout).
        let w = sim.wheel_state().unwrap();
        assert_eq!(w.stamp_ns, sim.now_ns());
        assert!((w.left_position_rad - 4.0).abs() < 1e-9 && (w.right_position_rad - 4.0).abs() < 1e-9, "{w:?}");
        assert_eq!((w.left_velocity_rad_s, w.right_velocity_rad_s), (10.0, 10.0));
        // Without slip the ground moved by radius x angle.
        assert!((sim.truth().x - 1.0 - 0.035 * 4.0).abs() < 1e-9, "{:?}", sim.truth());
        let mut ideal = Sim::new(room(), &cfg(RobotModel::Unicycle), Pose2D::default(), 0, SIM_START_NS).unwrap();
        assert_eq!(ideal.wheel_state(), None, "no wheels on the ideal models");
    }

    #[test]
    fn injected_feedback_faults_start_at_their_time() {
        let run = |fault: FeedbackFault| {
            let mut c = cfg(RobotModel::DiffDrive);
            c.base.dynamics = Dynamics::FirstOrder;
            c.wheel_feedback.fault = fault;
            c.wheel_feedback.fault_at_s = 0.2;
            c.wheel_feedback.fault_error_code = 0x40;
            let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
            let mut states = Vec::new();
            for _ in 0..40 {
                sim.push_wheel_command(&wheels(sim.now_ns(), 10.0, 10.0)).unwrap();
                sim.step();
                states.push(sim.wheel_state());
            }
            states
        };
        let before = |s: &[Option<WheelState>]| s[..19].iter().all(|w| w.is_some_and(|w| w.error == 0));
        let lost = run(FeedbackFault::Lost);
        assert!(before(&lost) && lost[19..].iter().all(Option::is_none), "{lost:?}");
        let err = run(FeedbackFault::ControllerError);
        assert!(before(&err) && err[19..].iter().all(|w| w.unwrap().error == 0x40), "{err:?}");
        let stall = run(FeedbackFault::StallLeft);
        assert!(before(&stall));
        let after: Vec<WheelState> = stall[19..].iter().map(|w| w.unwrap()).collect();
        assert!(after.iter().all(|w| w.left_velocity_rad_s == 0.0 && w.right_velocity_rad_s == 10.0), "{after:?}");
        assert!(after.iter().all(|w| w.left_position_rad == after[0].left_position_rad));
        assert!(after.last().unwrap().right_position_rad > after[0].right_position_rad);
    }

    #[test]
    fn slip_moves_the_base_less_than_the_encoders_count() {
        let mut c = cfg(RobotModel::DiffDrive);
        c.base.dynamics = Dynamics::FirstOrder;
        c.wheel_feedback.slip = 0.1;
        let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        sim.push_wheel_command(&wheels(sim.now_ns(), 10.0, 10.0)).unwrap();
        for _ in 0..41 {
            sim.step();
        }
        let w = sim.wheel_state().unwrap();
        assert!((w.left_position_rad - 4.0).abs() < 1e-9, "{w:?}");
        assert!((sim.truth().x - 1.0 - 0.9 * 0.035 * 4.0).abs() < 1e-9, "{:?}", sim.truth());
    }

    #[test]
    fn encoder_noise_is_seeded_and_off_by_default() {
        let run = |seed: u64, noise: f64| {
            let mut c = cfg(RobotModel::DiffDrive);
            c.wheel_feedback.position_noise_std = noise;
            c.wheel_feedback.velocity_noise_std = noise;
            let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, seed, SIM_START_NS).unwrap();
            sim.push_wheel_command(&wheels(sim.now_ns(), 5.0, 8.0)).unwrap();
            (0..50)
                .map(|_| {
                    sim.step();
                    sim.wheel_state().unwrap()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7, 0.01), run(7, 0.01));
        assert_ne!(run(7, 0.01), run(8, 0.01));
        let (exact, noisy) = (run(7, 0.0), run(7, 0.01));
        assert_ne!(exact, noisy);
        assert_eq!(run(8, 0.0), exact, "without noise the seed changes nothing");
        let err = exact.iter().zip(&noisy).map(|(a, b)| (a.left_position_rad - b.left_position_rad).abs());
        assert!(err.fold(0.0, f64::max) < 0.06, "noise of 0.01 rad is not accumulated");
    }

    #[test]
    fn odometry_drift_separates_odom_from_ground_truth() {
        let mut c = cfg(RobotModel::Unicycle);
        c.odometry.angular_bias = 0.05;
        let mut sim = Sim::new(room(), &c, Pose2D { x: 1.0, y: 5.0, yaw: 0.0 }, 0, SIM_START_NS).unwrap();
        for _ in 0..300 {
            let t = sim.now_ns();
            sim.push_velocity_command(&vel(t, 0.5, 0.0)).unwrap();
            sim.step();
        }
        let (truth, odom) = (sim.truth(), sim.odom_pose());
        assert!(truth.yaw.abs() < 1e-12 && (odom.yaw - 0.05 * 2.99).abs() < 1e-9, "{odom:?}");
        assert!(odom.y > truth.y + 0.05, "{odom:?}");
    }
}
