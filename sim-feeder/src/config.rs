//! The simulator's configuration: one TOML file in layers (see `interfaces::config::layered`).
//!
//! Every parameter is documented with its unit and default; [`SimConfig::validate`] checks
//! ranges and consistency, and its error names the field.

use interfaces::IpcConfig;
use interfaces::config::ClockMode;
use interfaces::msg::MAX_BEAMS;
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Angular resolution of the benchmark's sensors: 3840 beams over 360 degrees (and 640 over 60).
pub const BEAMS_PER_DEGREE: f64 = 3840.0 / 360.0;

/// The defaults as a commented TOML file (`sim-feeder --print-default-config`). A test checks it
/// parses to exactly [`SimConfig::default`] and names every key.
pub const DEFAULT_CONFIG_TOML: &str = r#"# sim-feeder configuration: every parameter with its unit and default.
# Layers: these defaults, then --config FILE, then --set KEY=VALUE (e.g. --set lidar.noise_std=0.01).

[ipc]
# Domain name (letters, digits, '-', '_'; at most 24). PGAP_DOMAIN / --domain override it.
domain = "pgap"
# iceoryx2 root directory of the domain; default $XDG_RUNTIME_DIR/pgap/<domain> or
# /run/pgap/<domain>. PGAP_IPC_ROOT / --ipc-root override it.
# root_path = "/run/pgap/pgap"

[realtime]
# Lock all memory (mlockall) [bool].
lock_memory = false
# SCHED_FIFO priority of the simulation thread, 1..=99; 0 keeps the normal scheduler.
fifo_priority = 0
# CPU to pin the simulation thread to; unset: none.
# cpu = 1

[clock]
# "wall" (real time) or "lockstep" (simulated time; waits for every participant each step).
# `sim-feeder run` always runs in lockstep; for `serve`: --set clock.mode=lockstep.
mode = "wall"
# Simulated time per step [ms], 1..=100. Sensors are published on this grid.
step_ms = 10
# Lockstep: wall time a participant may take to acknowledge a step [s].
ack_timeout_s = 10.0
# Lockstep: wall time to wait for every participant to join [s].
start_timeout_s = 60.0

[lidar]
# Number of beams, 2..=3840. Unset: round(fov_deg * 3840 / 360), i.e. 3840 for 360 degrees and
# 640 for 60 (the benchmark's sensors).
# beams = 3840
# Field of view [deg], 60..=360, centred on the sensor's forward axis.
fov_deg = 360.0
# Smallest range [m]; closer returns read -inf.
range_min = 0.05
# Largest range [m]; no return within it reads +inf.
range_max = 5.0
# Scan rate [Hz], at most the step rate.
rate_hz = 30.0
# Standard deviation of the Gaussian range noise [m] (seeded).
noise_std = 0.0
# Probability that a beam is dropped (reads NaN, an erroneous measurement per REP-117), 0..<1,
# drawn per beam and scan (seeded).
dropout = 0.0
# Sensor pose on the base: forward [m], left [m], heading [rad].
mount_x = 0.0
mount_y = 0.0
mount_yaw = 0.0

[base]
# "diff-drive" (takes pgap/wheel_cmd), "unicycle" or "holonomic" (take pgap/cmd_vel).
model = "diff-drive"
# Wheel dynamics of diff-drive: "first-order" (speed = command) or "second-order".
dynamics = "second-order"
# Wheel radius [m] and track width [m]; must match the driver shim (Kobuki).
wheel_radius = 0.035
track_width = 0.23
# Second order: largest wheel acceleration [rad/s^2] (1 m/s^2 at the rim).
max_wheel_accel = 28.57
# Second order: motor time constant [s].
motor_time_constant = 0.05
# Wheels go to zero when the command in use is older than this [s] (simulated time).
command_timeout_s = 0.5
# Integration substeps per step (exact arcs), 1..=1000.
substeps = 10

[odometry]
# Publication rate [Hz], at most the step rate.
rate_hz = 50.0
# White noise on the measured forward/sideways speed [m/s] and yaw rate [rad/s], drawn once per
# step (seeded); noise, scale error and bias act only while the base moves.
linear_noise_std = 0.0
angular_noise_std = 0.0
# Scale error of the measured speeds [1] (0.01 reads 1 % fast) and yaw-rate bias [rad/s].
linear_scale_error = 0.0
angular_bias = 0.0

[footprint]
# Bumper: "circle" (radius [m]) or "rectangle" (length x width [m], centred, along the base).
shape = "circle"
radius = 0.2
length = 0.4
width = 0.4

[run]
# Success within this distance of the goal [m]; also the goal tolerance sent to the planner.
goal_tolerance = 0.5
# Timeout in simulated time [s].
timeout_s = 600.0
"#;

/// The whole configuration of `sim-feeder`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Domain and iceoryx2 root directory (shared by every daemon).
    pub ipc: IpcConfig,
    /// Memory locking, priority and CPU of the simulation thread (shared by every daemon).
    pub realtime: RealtimeConfig,
    /// Simulated time and lockstep.
    pub clock: ClockConfig,
    /// The simulated lidar.
    pub lidar: LidarConfig,
    /// The simulated base.
    pub base: BaseConfig,
    /// Odometry published to the planner.
    pub odometry: OdometryConfig,
    /// The bumper footprint used for collisions and clearance.
    pub footprint: FootprintConfig,
    /// Scenario outcome rules (`sim-feeder run`).
    pub run: RunConfig,
}

/// `[clock]`: simulated time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// "wall" (real time) or "lockstep" (simulated time, waits for every participant each
    /// step). `sim-feeder run` always runs in lockstep. Default "wall".
    pub mode: ClockMode,
    /// Simulated time per step [ms], 1..=100. Sensors are published on this grid. Default 10.
    pub step_ms: u64,
    /// Lockstep: wall time a participant may take to acknowledge one step before it is reported
    /// missing [s], > 0. Default 10.
    pub ack_timeout_s: f64,
    /// Lockstep: wall time to wait for every participant to join at start [s], > 0. Default 60.
    pub start_timeout_s: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self { mode: ClockMode::Wall, step_ms: 10, ack_timeout_s: 10.0, start_timeout_s: 60.0 }
    }
}

/// `[lidar]`: the simulated planar lidar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// Number of beams, 2..=3840. Unset (the default): the benchmark's angular resolution,
    /// round(fov_deg * 3840 / 360), i.e. 3840 beams for 360 degrees and 640 for 60.
    pub beams: Option<u32>,
    /// Field of view [deg], 60..=360, centred on the sensor's forward axis. Default 360.
    pub fov_deg: f64,
    /// Smallest range the sensor reports [m], >= 0; closer returns read -inf. Default 0.05.
    pub range_min: f64,
    /// Largest range [m], > range_min; no return within it reads +inf. Default 5.0.
    pub range_max: f64,
    /// Scan rate [Hz], > 0 and at most the step rate. Default 30.
    pub rate_hz: f64,
    /// Standard deviation of the Gaussian range noise [m], >= 0 (seeded). Default 0.
    pub noise_std: f64,
    /// Probability that a beam is dropped: it reads NaN (REP-117: an erroneous measurement),
    /// whatever it would have hit; 0..<1, drawn per beam and scan (seeded). Default 0.
    pub dropout: f64,
    /// Sensor position on the base, forward [m]. Default 0.
    pub mount_x: f64,
    /// Sensor position on the base, left [m]. Default 0.
    pub mount_y: f64,
    /// Sensor heading on the base [rad]. Default 0.
    pub mount_yaw: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            beams: None,
            fov_deg: 360.0,
            range_min: 0.05,
            range_max: 5.0,
            rate_hz: 30.0,
            noise_std: 0.0,
            dropout: 0.0,
            mount_x: 0.0,
            mount_y: 0.0,
            mount_yaw: 0.0,
        }
    }
}

impl LidarConfig {
    /// The beam count in use: `beams`, or the benchmark's resolution for `fov_deg`.
    pub fn beam_count(&self) -> u32 {
        self.beams.unwrap_or_else(|| ((self.fov_deg * BEAMS_PER_DEGREE).round() as u32).clamp(2, MAX_BEAMS as u32))
    }
}

/// Sensor and odometry imperfections as a whole, selectable in a bench (`--noise`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoisePreset {
    /// Exact odometry and lidar (the defaults).
    None,
    /// A real base on a real floor; see [`NoisePreset::overrides`].
    Realistic,
}

impl NoisePreset {
    /// Name on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            NoisePreset::None => "none",
            NoisePreset::Realistic => "realistic",
        }
    }

    /// The preset as configuration overrides (`KEY=VALUE`), applied before `--set`.
    ///
    /// `realistic`: wheel slip makes odometry read 1.5 % more travel than driven, with white
    /// noise of 0.02 m/s and 0.03 rad/s per 10 ms step on the measured speeds (a random walk of
    /// about 2 mm and 0.2 degrees in 10 s); 1 cm Gaussian range noise; 0.5 % of the beams
    /// dropped (about 3 of the 640 beams of a 60-degree scan, 19 of 3840 at 360 degrees).
    pub const fn overrides(self) -> &'static [&'static str] {
        match self {
            NoisePreset::None => &[],
            NoisePreset::Realistic => &[
                "odometry.linear_scale_error=0.015",
                "odometry.linear_noise_std=0.02",
                "odometry.angular_noise_std=0.03",
                "lidar.noise_std=0.01",
                "lidar.dropout=0.005",
            ],
        }
    }
}

/// Which kinematic model the simulated base follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotModel {
    /// Differential drive driven by `pgap/wheel_cmd` (through the driver shim).
    DiffDrive,
    /// Ideal unicycle (v, omega) driven by `pgap/cmd_vel`.
    Unicycle,
    /// Ideal holonomic base (v_x, v_y, omega) driven by `pgap/cmd_vel`.
    Holonomic,
}

impl RobotModel {
    /// Name used on the command line and in results.
    pub const fn name(self) -> &'static str {
        match self {
            RobotModel::DiffDrive => "diff-drive",
            RobotModel::Unicycle => "unicycle",
            RobotModel::Holonomic => "holonomic",
        }
    }
}

/// Wheel dynamics of the differential-drive model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Dynamics {
    /// Wheel speeds equal the command at once.
    FirstOrder,
    /// Wheel speeds follow the command through a motor time constant, with bounded acceleration.
    SecondOrder,
}

/// `[base]`: the simulated base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseConfig {
    /// Kinematic model: "diff-drive", "unicycle" or "holonomic". Default "diff-drive".
    pub model: RobotModel,
    /// Wheel dynamics of "diff-drive": "first-order" or "second-order". Default "second-order".
    pub dynamics: Dynamics,
    /// Wheel radius [m], > 0 (must match the driver shim). Default 0.035 (Kobuki).
    pub wheel_radius: f64,
    /// Distance between the wheels [m], > 0 (must match the driver shim). Default 0.23 (Kobuki).
    pub track_width: f64,
    /// Second order: largest wheel acceleration [rad/s^2], > 0. Default 28.57 (1 m/s^2 at the
    /// rim of a 0.035 m wheel).
    pub max_wheel_accel: f64,
    /// Second order: motor time constant [s], >= 0. Default 0.05.
    pub motor_time_constant: f64,
    /// The base brings its wheels to zero when the command in use is older than this [s], > 0
    /// (like a motor controller's watchdog; simulated time). Default 0.5.
    pub command_timeout_s: f64,
    /// Integration substeps per simulation step (exact arcs over each), 1..=1000. Default 10.
    pub substeps: u32,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            model: RobotModel::DiffDrive,
            dynamics: Dynamics::SecondOrder,
            wheel_radius: 0.035,
            track_width: 0.23,
            max_wheel_accel: 28.57,
            motor_time_constant: 0.05,
            command_timeout_s: 0.5,
            substeps: 10,
        }
    }
}

/// `[odometry]`: what the planner is told about the motion (ground truth stays private).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryConfig {
    /// Publication rate [Hz], > 0 and at most the step rate. Default 50.
    pub rate_hz: f64,
    /// Standard deviation of white noise on the measured forward and sideways speed [m/s], >= 0;
    /// drawn once per step (seeded). Default 0.
    pub linear_noise_std: f64,
    /// Standard deviation of white noise on the measured yaw rate [rad/s], >= 0; drawn once per
    /// step (seeded). Default 0.
    pub angular_noise_std: f64,
    /// Systematic scale error of the measured speeds [1], within (-0.5, 0.5): 0.01 reads 1 %
    /// too fast (drift). Default 0.
    pub linear_scale_error: f64,
    /// Constant bias of the measured yaw rate [rad/s], |bias| <= 1 (heading drift). Default 0.
    pub angular_bias: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            linear_noise_std: 0.0,
            angular_noise_std: 0.0,
            linear_scale_error: 0.0,
            angular_bias: 0.0,
        }
    }
}

impl OdometryConfig {
    /// True when odometry equals ground truth.
    pub fn is_exact(&self) -> bool {
        self.linear_noise_std == 0.0
            && self.angular_noise_std == 0.0
            && self.linear_scale_error == 0.0
            && self.angular_bias == 0.0
    }
}

/// Shape of the bumper footprint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FootprintShape {
    /// A disc of `radius` centred on the base origin.
    Circle,
    /// A `length` x `width` rectangle centred on the base origin, aligned with the base.
    Rectangle,
}

/// `[footprint]`: the bumper.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootprintConfig {
    /// "circle" or "rectangle". Default "circle".
    pub shape: FootprintShape,
    /// Circle radius [m], > 0. Default 0.2 (the benchmark's bumper).
    pub radius: f64,
    /// Rectangle extent along the base's x axis [m], > 0. Default 0.4.
    pub length: f64,
    /// Rectangle extent along the base's y axis [m], > 0. Default 0.4.
    pub width: f64,
}

impl Default for FootprintConfig {
    fn default() -> Self {
        Self { shape: FootprintShape::Circle, radius: 0.2, length: 0.4, width: 0.4 }
    }
}

/// `[run]`: outcome rules of `sim-feeder run`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Success when the ground-truth position is within this distance of the goal [m], > 0;
    /// also sent to the planner as the goal tolerance. Default 0.5.
    pub goal_tolerance: f64,
    /// Timeout in simulated time [s], > 0. Default 600.
    pub timeout_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self { goal_tolerance: 0.5, timeout_s: 600.0 }
    }
}

impl SimConfig {
    /// Simulated time per step [ns].
    pub fn step_ns(&self) -> u64 {
        self.clock.step_ms * 1_000_000
    }

    /// Checks every range and the consistency between fields; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |m: String| Err(SimError::Config(m));
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        let finite_nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if let Err(m) = self.realtime.validate() {
            return bad(m);
        }
        let c = &self.clock;
        if !(1..=100).contains(&c.step_ms) {
            return bad(format!("clock.step_ms = {}: must be 1..=100", c.step_ms));
        }
        if !finite_pos(c.ack_timeout_s) {
            return bad(format!("clock.ack_timeout_s = {}: must be a positive number of seconds", c.ack_timeout_s));
        }
        if !finite_pos(c.start_timeout_s) {
            return bad(format!("clock.start_timeout_s = {}: must be a positive number of seconds", c.start_timeout_s));
        }
        let step_rate = 1000.0 / c.step_ms as f64;
        let l = &self.lidar;
        if !(l.fov_deg.is_finite() && (60.0..=360.0).contains(&l.fov_deg)) {
            return bad(format!("lidar.fov_deg = {}: must be within 60..=360 degrees", l.fov_deg));
        }
        if let Some(b) = l.beams
            && !(2..=MAX_BEAMS as u32).contains(&b)
        {
            return bad(format!("lidar.beams = {b}: must be 2..={MAX_BEAMS}"));
        }
        if !finite_nonneg(l.range_min) {
            return bad(format!("lidar.range_min = {}: must be a finite number of metres >= 0", l.range_min));
        }
        if !(l.range_max.is_finite() && l.range_max > l.range_min && l.range_max <= 100.0) {
            return bad(format!(
                "lidar.range_max = {}: must be above lidar.range_min ({}) and at most 100 m",
                l.range_max, l.range_min
            ));
        }
        if !(finite_pos(l.rate_hz) && l.rate_hz <= step_rate) {
            return bad(format!(
                "lidar.rate_hz = {}: must be positive and at most the step rate {step_rate} Hz (clock.step_ms = {})",
                l.rate_hz, c.step_ms
            ));
        }
        if !finite_nonneg(l.noise_std) {
            return bad(format!("lidar.noise_std = {}: must be a finite number of metres >= 0", l.noise_std));
        }
        if !(finite_nonneg(l.dropout) && l.dropout < 1.0) {
            return bad(format!("lidar.dropout = {}: must be a probability within [0, 1)", l.dropout));
        }
        for (name, v) in [("mount_x", l.mount_x), ("mount_y", l.mount_y), ("mount_yaw", l.mount_yaw)] {
            if !(v.is_finite() && v.abs() <= 10.0) {
                return bad(format!("lidar.{name} = {v}: must be finite with magnitude at most 10"));
            }
        }
        let b = &self.base;
        if !(finite_pos(b.wheel_radius) && b.wheel_radius <= 1.0) {
            return bad(format!("base.wheel_radius = {}: must be within (0, 1] m", b.wheel_radius));
        }
        if !(finite_pos(b.track_width) && b.track_width <= 5.0) {
            return bad(format!("base.track_width = {}: must be within (0, 5] m", b.track_width));
        }
        if !finite_pos(b.max_wheel_accel) {
            return bad(format!("base.max_wheel_accel = {}: must be a positive number of rad/s^2", b.max_wheel_accel));
        }
        if !(finite_nonneg(b.motor_time_constant) && b.motor_time_constant <= 10.0) {
            return bad(format!("base.motor_time_constant = {}: must be within [0, 10] s", b.motor_time_constant));
        }
        if !finite_pos(b.command_timeout_s) {
            return bad(format!(
                "base.command_timeout_s = {}: must be a positive number of seconds",
                b.command_timeout_s
            ));
        }
        if !(1..=1000).contains(&b.substeps) {
            return bad(format!("base.substeps = {}: must be 1..=1000", b.substeps));
        }
        let o = &self.odometry;
        if !(finite_pos(o.rate_hz) && o.rate_hz <= step_rate) {
            return bad(format!(
                "odometry.rate_hz = {}: must be positive and at most the step rate {step_rate} Hz (clock.step_ms = {})",
                o.rate_hz, c.step_ms
            ));
        }
        if !finite_nonneg(o.linear_noise_std) {
            return bad(format!("odometry.linear_noise_std = {}: must be finite and >= 0", o.linear_noise_std));
        }
        if !finite_nonneg(o.angular_noise_std) {
            return bad(format!("odometry.angular_noise_std = {}: must be finite and >= 0", o.angular_noise_std));
        }
        if !(o.linear_scale_error.is_finite() && o.linear_scale_error.abs() < 0.5) {
            return bad(format!("odometry.linear_scale_error = {}: must be within (-0.5, 0.5)", o.linear_scale_error));
        }
        if !(o.angular_bias.is_finite() && o.angular_bias.abs() <= 1.0) {
            return bad(format!("odometry.angular_bias = {}: must be within [-1, 1] rad/s", o.angular_bias));
        }
        let f = &self.footprint;
        match f.shape {
            FootprintShape::Circle => {
                if !(finite_pos(f.radius) && f.radius <= 5.0) {
                    return bad(format!("footprint.radius = {}: must be within (0, 5] m", f.radius));
                }
            }
            FootprintShape::Rectangle => {
                for (name, v) in [("length", f.length), ("width", f.width)] {
                    if !(finite_pos(v) && v <= 10.0) {
                        return bad(format!("footprint.{name} = {v}: must be within (0, 10] m"));
                    }
                }
            }
        }
        let r = &self.run;
        if !finite_pos(r.goal_tolerance) {
            return bad(format!("run.goal_tolerance = {}: must be a positive number of metres", r.goal_tolerance));
        }
        if !(finite_pos(r.timeout_s) && r.timeout_s <= 1.0e7) {
            return bad(format!("run.timeout_s = {}: must be within (0, 1e7] s", r.timeout_s));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_benchmark_and_the_driver_shim() {
        let c = SimConfig::default();
        c.validate().unwrap();
        assert_eq!(c.lidar.beam_count(), 3840);
        let narrow = LidarConfig { fov_deg: 60.0, ..Default::default() };
        assert_eq!(narrow.beam_count(), 640);
        assert_eq!((c.base.wheel_radius, c.base.track_width), (0.035, 0.23));
        assert_eq!(c.step_ns(), 10_000_000);
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let c = SimConfig::default();
        let text = toml::to_string(&c).unwrap();
        let back: SimConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn the_printed_defaults_are_the_defaults_and_name_every_key() {
        let parsed: SimConfig = toml::from_str(DEFAULT_CONFIG_TOML).unwrap();
        assert_eq!(parsed, SimConfig::default());
        let all = SimConfig {
            ipc: IpcConfig { root_path: Some("/x".into()), ..Default::default() },
            realtime: RealtimeConfig { cpu: Some(1), ..Default::default() },
            lidar: LidarConfig { beams: Some(10), ..Default::default() },
            ..Default::default()
        };
        let table = toml::Table::try_from(&all).unwrap();
        for (section, v) in &table {
            assert!(DEFAULT_CONFIG_TOML.contains(&format!("[{section}]")), "{section}");
            for key in v.as_table().unwrap().keys() {
                let documented = DEFAULT_CONFIG_TOML.lines().any(|l| {
                    let l = l.trim_start_matches("# ");
                    l.starts_with(&format!("{key} ="))
                });
                assert!(documented, "{section}.{key} is missing from DEFAULT_CONFIG_TOML");
            }
        }
    }

    #[test]
    fn out_of_range_values_name_the_field() {
        type Case = (fn(&mut SimConfig), &'static str);
        let cases: [Case; 11] = [
            (|c| c.lidar.fov_deg = 30.0, "lidar.fov_deg"),
            (|c| c.lidar.beams = Some(5000), "lidar.beams"),
            (|c| c.lidar.range_max = 0.01, "lidar.range_max"),
            (|c| c.lidar.rate_hz = 500.0, "lidar.rate_hz"),
            (|c| c.lidar.dropout = 1.0, "lidar.dropout"),
            (|c| c.base.wheel_radius = f64::NAN, "base.wheel_radius"),
            (|c| c.base.substeps = 0, "base.substeps"),
            (|c| c.clock.step_ms = 0, "clock.step_ms"),
            (|c| c.odometry.linear_scale_error = 2.0, "odometry.linear_scale_error"),
            (|c| c.footprint.radius = -1.0, "footprint.radius"),
            (|c| c.run.timeout_s = f64::INFINITY, "run.timeout_s"),
        ];
        for (mutate, field) in cases {
            let mut c = SimConfig::default();
            mutate(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e} should name {field}");
        }
    }

    #[test]
    fn the_realistic_noise_preset_is_valid_and_sets_what_it_documents() {
        let o: Vec<String> = NoisePreset::Realistic.overrides().iter().map(|s| (*s).to_owned()).collect();
        let c: SimConfig = interfaces::config::layered(&SimConfig::default(), None, &o).unwrap();
        c.validate().unwrap();
        assert_eq!((c.odometry.linear_scale_error, c.lidar.noise_std, c.lidar.dropout), (0.015, 0.01, 0.005));
        assert!(!c.odometry.is_exact());
        assert!(NoisePreset::None.overrides().is_empty());
    }

    #[test]
    fn unknown_keys_are_rejected_by_layered_loading() {
        let e = interfaces::config::layered(&SimConfig::default(), None, &["lidar.beems=10".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("beems"), "{e}");
        let c: SimConfig =
            interfaces::config::layered(&SimConfig::default(), None, &["base.model=\"holonomic\"".into()]).unwrap();
        assert_eq!(c.base.model, RobotModel::Holonomic);
    }
}
