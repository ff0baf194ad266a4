//! The driver shim's configuration: one TOML file, every parameter with unit and default.
//!
//! [`DEFAULT_CONFIG_TOML`] is the commented default file printed by `--print-default-config`; a
//! unit test keeps it equal to [`ShimConfig::default`].

use std::path::PathBuf;

use interfaces::IpcConfig;
use interfaces::config::ClockMode;
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::kinematics::DiffDrive;
use crate::limiter::AxisLimits;

/// A configuration value is out of range; the message names the field.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value}: {requirement}")]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `kinematics.wheel_radius`.
    pub field: &'static str,
    /// The offending value, as written.
    pub value: String,
    /// What the value must be.
    pub requirement: &'static str,
}

/// The whole configuration of the driver shim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShimConfig {
    /// Control rate [Hz]: wheel commands and drive state are produced this often. 1..=1000,
    /// default 100.
    pub rate_hz: f64,
    /// Which clock the control cycle runs on.
    pub clock: ClockConfig,
    /// Geometry of the base.
    pub kinematics: KinematicsConfig,
    /// Velocity, acceleration, jerk and wheel-speed limits.
    pub limits: LimitsConfig,
    /// Command freshness and timestamp checks.
    pub watchdog: WatchdogConfig,
    /// Emergency-stop behaviour.
    pub estop: EstopConfig,
    /// Where the wheel commands go.
    pub backend: BackendConfig,
    /// Domain and iceoryx2 root directory.
    pub ipc: IpcConfig,
    /// Optional real-time set-up of the control thread.
    pub realtime: RealtimeConfig,
}

impl Default for ShimConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            clock: ClockConfig::default(),
            kinematics: KinematicsConfig::default(),
            limits: LimitsConfig::default(),
            watchdog: WatchdogConfig::default(),
            estop: EstopConfig::default(),
            backend: BackendConfig::default(),
            ipc: IpcConfig::default(),
            realtime: RealtimeConfig::default(),
        }
    }
}

/// `[clock]`: which clock the control cycle runs on.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// "wall" (deployment) or "lockstep" (the simulator's clock, pgap/sim/clock, as lockstep
    /// participant driver-shim). Default "wall".
    pub mode: ClockMode,
}

impl ClockConfig {
    /// The mode's name.
    pub fn mode_name(&self) -> &'static str {
        self.mode.name()
    }
}

/// `[kinematics]`: geometry of the differential-drive base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicsConfig {
    /// Wheel radius [m], > 0. Default 0.035 (the simulator's base).
    pub wheel_radius: f64,
    /// Distance between the left and right wheel contact points [m], > 0. Default 0.23.
    pub track_width: f64,
}

impl Default for KinematicsConfig {
    fn default() -> Self {
        Self { wheel_radius: 0.035, track_width: 0.23 }
    }
}

/// `[limits]`: what the shim lets through to the wheels. Linear limits apply to forward and
/// reverse driving alike, angular ones to both turning directions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest forward or reverse speed [m/s], > 0. Default 0.5.
    pub max_linear_velocity: f64,
    /// Largest yaw rate [rad/s], > 0. Default 2.0.
    pub max_angular_velocity: f64,
    /// Largest linear acceleration while speeding up [m/s^2], > 0. Default 1.0.
    pub max_linear_acceleration: f64,
    /// Largest linear deceleration while slowing down, also used by the watchdog stop
    /// [m/s^2], > 0. Default 1.5.
    pub max_linear_deceleration: f64,
    /// Largest linear jerk [m/s^3], > 0; unset (the default) means no jerk limit.
    pub max_linear_jerk: Option<f64>,
    /// Largest angular acceleration while the yaw rate grows [rad/s^2], > 0. Default 3.0.
    pub max_angular_acceleration: f64,
    /// Largest angular deceleration while the yaw rate shrinks [rad/s^2], > 0. Default 3.0.
    pub max_angular_deceleration: f64,
    /// Largest angular jerk [rad/s^3], > 0; unset (the default) means no jerk limit.
    pub max_angular_jerk: Option<f64>,
    /// Largest wheel angular velocity [rad/s], > 0. A faster command is scaled down as a whole
    /// (both wheels by one factor), which keeps its curvature. Default 20.0.
    pub max_wheel_speed: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            max_linear_velocity: 0.5,
            max_angular_velocity: 2.0,
            max_linear_acceleration: 1.0,
            max_linear_deceleration: 1.5,
            max_linear_jerk: None,
            max_angular_acceleration: 3.0,
            max_angular_deceleration: 3.0,
            max_angular_jerk: None,
            max_wheel_speed: 20.0,
        }
    }
}

/// `[watchdog]`: when a command is too old to move the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogConfig {
    /// A command older than this is rejected, and when the command in use becomes older the
    /// base brakes to a stop at its deceleration limits [s], at least two control periods and
    /// at most 60. Default 0.5.
    pub cmd_timeout: f64,
    /// A command stamped further ahead of the shim's clock than this is rejected (clock skew
    /// allowance between processes) [s], >= 0. Default 0.1.
    pub max_future_stamp: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self { cmd_timeout: 0.5, max_future_stamp: 0.1 }
    }
}

/// `[estop]`: the emergency-stop latch.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstopConfig {
    /// Start with the e-stop latched, so that the base moves only after a release message on
    /// pgap/estop. Use it where an e-stop source is always present: a restarted shim then cannot
    /// drive before it has heard from that source (iceoryx2 hands the latched message to a new
    /// subscriber only when the source publishes again). Default false.
    pub start_latched: bool,
}

/// Which motor back end receives the wheel commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Publish `WheelCommand` on `pgap/wheel_cmd` for the simulator.
    Sim,
    /// An ODrive motor controller on a serial port (ASCII protocol).
    Odrive,
}

impl BackendKind {
    /// Name as written in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Odrive => "odrive",
        }
    }
}

/// `[backend]`: the motor back end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackendConfig {
    /// "sim" (publish on pgap/wheel_cmd) or "odrive" (serial port). Default "sim".
    pub kind: BackendKind,
    /// Settings of the "odrive" back end (ignored by "sim").
    pub odrive: OdriveConfig,
}

impl Default for BackendConfig {
    fn default() -> Self {
        Self { kind: BackendKind::Sim, odrive: OdriveConfig::default() }
    }
}

/// `[backend.odrive]`: an ODrive on a serial port (USB CDC or UART), ASCII protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdriveConfig {
    /// Serial device. Default "/dev/ttyACM0" (the ODrive's USB port); prefer a stable
    /// /dev/serial/by-id/ path in deployment.
    pub device: PathBuf,
    /// Baud rate [bit/s]; ignored by USB CDC ports, must match `config.uart_baudrate` on a UART.
    /// One of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
    /// 1000000, 2000000. Default 115200.
    pub baud: u32,
    /// ODrive axis (motor number, 0 or 1) driving the left wheel. Default 0.
    pub left_axis: u8,
    /// ODrive axis driving the right wheel; must differ from `left_axis`. Default 1.
    pub right_axis: u8,
    /// +1 if a positive motor velocity drives the left wheel forward, -1 if the motor is
    /// mounted mirrored. Default 1.
    pub left_direction: i8,
    /// +1 if a positive motor velocity drives the right wheel forward, -1 if mirrored. On most
    /// bases one side is mirrored: check on the bench with the wheels off the ground. Default 1.
    pub right_direction: i8,
    /// Motor turns per wheel turn (gearbox ratio), > 0. Default 1.0 (direct drive).
    pub gear_ratio: f64,
    /// After the port fails (unplugged, I/O error), how long to wait between attempts to open it
    /// again [s], > 0. Default 1.0.
    pub reopen_interval: f64,
}

impl Default for OdriveConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/ttyACM0"),
            baud: 115_200,
            left_axis: 0,
            right_axis: 1,
            left_direction: 1,
            right_direction: 1,
            gear_ratio: 1.0,
            reopen_interval: 1.0,
        }
    }
}

/// Baud rates the ODrive back end accepts.
pub const SUPPORTED_BAUD_RATES: [u32; 12] =
    [9600, 19200, 38400, 57600, 115_200, 230_400, 460_800, 500_000, 576_000, 921_600, 1_000_000, 2_000_000];

fn positive(field: &'static str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError { field, value: value.to_string(), requirement: "must be a finite number > 0" })
    }
}

fn positive_opt(field: &'static str, value: Option<f64>) -> Result<(), ConfigError> {
    value.map_or(Ok(()), |v| positive(field, v))
}

impl ShimConfig {
    /// Loads the defaults, then `file`, then `overrides` (`KEY=VALUE`), and validates; the error
    /// lists every problem with its file position or override.
    pub fn load(file: Option<&std::path::Path>, overrides: &[String]) -> Result<Self, interfaces::config::ConfigError> {
        interfaces::config::load(&Self::default(), file, overrides, |c| c.validate().map_err(|e| e.to_string()))
    }

    /// Checks every range and cross-field rule; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.rate_hz.is_finite() && (1.0..=1000.0).contains(&self.rate_hz)) {
            return Err(ConfigError {
                field: "rate_hz",
                value: self.rate_hz.to_string(),
                requirement: "must be within 1..=1000 Hz",
            });
        }
        let k = &self.kinematics;
        positive("kinematics.wheel_radius", k.wheel_radius)?;
        positive("kinematics.track_width", k.track_width)?;
        let l = &self.limits;
        positive("limits.max_linear_velocity", l.max_linear_velocity)?;
        positive("limits.max_angular_velocity", l.max_angular_velocity)?;
        positive("limits.max_linear_acceleration", l.max_linear_acceleration)?;
        positive("limits.max_linear_deceleration", l.max_linear_deceleration)?;
        positive_opt("limits.max_linear_jerk", l.max_linear_jerk)?;
        positive("limits.max_angular_acceleration", l.max_angular_acceleration)?;
        positive("limits.max_angular_deceleration", l.max_angular_deceleration)?;
        positive_opt("limits.max_angular_jerk", l.max_angular_jerk)?;
        positive("limits.max_wheel_speed", l.max_wheel_speed)?;
        let w = &self.watchdog;
        positive("watchdog.cmd_timeout", w.cmd_timeout)?;
        if w.cmd_timeout * self.rate_hz < 2.0 {
            return Err(ConfigError {
                field: "watchdog.cmd_timeout",
                value: w.cmd_timeout.to_string(),
                requirement: "must cover at least two control periods (2 / rate_hz)",
            });
        }
        if w.cmd_timeout > 60.0 {
            return Err(ConfigError {
                field: "watchdog.cmd_timeout",
                value: w.cmd_timeout.to_string(),
                requirement: "must be at most 60 s (a stale command must not move the robot)",
            });
        }
        if !(w.max_future_stamp.is_finite() && (0.0..=10.0).contains(&w.max_future_stamp)) {
            return Err(ConfigError {
                field: "watchdog.max_future_stamp",
                value: w.max_future_stamp.to_string(),
                requirement: "must be within 0..=10 s",
            });
        }
        // Also when the sim back end is selected: a mistake in the file must not wait until
        // someone switches back ends on the robot.
        self.backend.odrive.validate()?;
        self.realtime.validate().map_err(|message| ConfigError {
            field: "realtime",
            value: message,
            requirement: "see the message",
        })?;
        Ok(())
    }

    /// Control period [ns].
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The base geometry.
    pub fn drive(&self) -> DiffDrive {
        DiffDrive { wheel_radius: self.kinematics.wheel_radius, track_width: self.kinematics.track_width }
    }

    /// Limits of the linear velocity.
    pub fn linear_limits(&self) -> AxisLimits {
        let l = &self.limits;
        AxisLimits {
            max_velocity: l.max_linear_velocity,
            max_acceleration: l.max_linear_acceleration,
            max_deceleration: l.max_linear_deceleration,
            max_jerk: l.max_linear_jerk.unwrap_or(f64::INFINITY),
        }
    }

    /// Limits of the angular velocity.
    pub fn angular_limits(&self) -> AxisLimits {
        let l = &self.limits;
        AxisLimits {
            max_velocity: l.max_angular_velocity,
            max_acceleration: l.max_angular_acceleration,
            max_deceleration: l.max_angular_deceleration,
            max_jerk: l.max_angular_jerk.unwrap_or(f64::INFINITY),
        }
    }
}

impl OdriveConfig {
    /// Checks the ODrive settings; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let err = |field, value: String, requirement| Err(ConfigError { field, value, requirement });
        if self.device.as_os_str().is_empty() {
            return err("backend.odrive.device", String::new(), "must name a serial device");
        }
        if !SUPPORTED_BAUD_RATES.contains(&self.baud) {
            return err(
                "backend.odrive.baud",
                self.baud.to_string(),
                "must be one of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, \
                 921600, 1000000, 2000000",
            );
        }
        for (field, axis) in
            [("backend.odrive.left_axis", self.left_axis), ("backend.odrive.right_axis", self.right_axis)]
        {
            if axis > 1 {
                return err(field, axis.to_string(), "must be 0 or 1");
            }
        }
        if self.left_axis == self.right_axis {
            return err("backend.odrive.right_axis", self.right_axis.to_string(), "must differ from left_axis");
        }
        for (field, d) in [
            ("backend.odrive.left_direction", self.left_direction),
            ("backend.odrive.right_direction", self.right_direction),
        ] {
            if d != 1 && d != -1 {
                return err(field, d.to_string(), "must be 1 or -1");
            }
        }
        positive("backend.odrive.gear_ratio", self.gear_ratio)?;
        positive("backend.odrive.reopen_interval", self.reopen_interval)?;
        Ok(())
    }
}

/// The default configuration file, every parameter with its unit and default.
pub const DEFAULT_CONFIG_TOML: &str = r#"# driver-shim configuration. Every key is optional; a missing key keeps the default shown.
# Load with `driver-shim --config FILE`, override single keys with `--set KEY=VALUE`
# (e.g. --set limits.max_linear_velocity=0.3).

# Control rate [Hz], 1..=1000: wheel commands and pgap/drive_state are produced this often.
rate_hz = 100.0

[clock]
# "wall" (deployment) or "lockstep" (the simulator's clock; --set clock.mode=lockstep).
mode = "wall"

[kinematics]
# Wheel radius [m], > 0.
wheel_radius = 0.035
# Distance between the left and right wheel contact points [m], > 0.
track_width = 0.23

[limits]
# Largest forward or reverse speed [m/s], > 0.
max_linear_velocity = 0.5
# Largest yaw rate [rad/s], > 0.
max_angular_velocity = 2.0
# Linear acceleration while speeding up [m/s^2], > 0.
max_linear_acceleration = 1.0
# Linear deceleration while slowing down, also for the watchdog stop [m/s^2], > 0.
max_linear_deceleration = 1.5
# Linear jerk [m/s^3], > 0. Unset: no jerk limit.
# max_linear_jerk = 5.0
# Angular acceleration while the yaw rate grows [rad/s^2], > 0.
max_angular_acceleration = 3.0
# Angular deceleration while the yaw rate shrinks [rad/s^2], > 0.
max_angular_deceleration = 3.0
# Angular jerk [rad/s^3], > 0. Unset: no jerk limit.
# max_angular_jerk = 20.0
# Largest wheel angular velocity [rad/s], > 0. Faster commands are scaled down as a whole,
# keeping their curvature.
max_wheel_speed = 20.0

[watchdog]
# Commands older than this are rejected; when the command in use gets older, the base brakes
# to a stop at its deceleration limits [s], 2 / rate_hz <= cmd_timeout <= 60.
cmd_timeout = 0.5
# Commands stamped further ahead of the shim's clock are rejected [s], 0..=10.
max_future_stamp = 0.1

[estop]
# Start latched: the base moves only after a release (engage = 0) on pgap/estop.
start_latched = false

[backend]
# "sim": publish WheelCommand on pgap/wheel_cmd for the simulator.
# "odrive": an ODrive motor controller on a serial port (see driver-shim/README.md).
kind = "sim"

[backend.odrive]
# Serial device; prefer a stable /dev/serial/by-id/ path.
device = "/dev/ttyACM0"
# Baud rate [bit/s] (ignored by USB ports; must match the ODrive's UART setting).
baud = 115200
# ODrive axis (0 or 1) of each wheel; they must differ.
left_axis = 0
right_axis = 1
# +1 if a positive motor velocity drives that wheel forward, -1 if the motor is mirrored.
left_direction = 1
right_direction = 1
# Motor turns per wheel turn (gearbox), > 0.
gear_ratio = 1.0
# Wait between attempts to reopen a failed port [s], > 0.
reopen_interval = 1.0

[ipc]
# Domain: processes talk only within one (PGAP_DOMAIN or --domain override it).
domain = "pgap"
# iceoryx2 root directory; unset: $XDG_RUNTIME_DIR/pgap/<domain> or /run/pgap/<domain>.
# root_path = "/run/pgap/pgap"

[realtime]
# Lock all memory (mlockall) so the control cycle never page-faults.
lock_memory = false
# SCHED_FIFO priority of the control thread, 1..=99; 0 keeps the normal scheduler.
fifo_priority = 0
# CPU to pin the control thread to; unset: no pinning.
# cpu = 1
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_printed_default_file_is_the_default_configuration() {
        let parsed: ShimConfig = interfaces::config::parse_toml(DEFAULT_CONFIG_TOML, Path::new("default")).unwrap();
        assert_eq!(parsed, ShimConfig::default());
        parsed.validate().unwrap();
    }

    #[test]
    fn the_printed_default_file_mentions_every_key() {
        // Serialise a configuration with every optional key set, then look each key up.
        let mut c = ShimConfig::default();
        c.limits.max_linear_jerk = Some(1.0);
        c.limits.max_angular_jerk = Some(1.0);
        c.ipc.root_path = Some("/x".into());
        c.realtime.cpu = Some(0);
        let table = toml::Table::try_from(&c).unwrap();
        fn keys(t: &toml::Table, out: &mut Vec<String>) {
            for (k, v) in t {
                out.push(k.clone());
                if let toml::Value::Table(t) = v {
                    keys(t, out);
                }
            }
        }
        let mut all = Vec::new();
        keys(&table, &mut all);
        for k in all {
            assert!(DEFAULT_CONFIG_TOML.contains(&k), "{k} is not documented in DEFAULT_CONFIG_TOML");
        }
    }

    #[test]
    fn the_keys_other_processes_rely_on_keep_their_names() {
        let c: ShimConfig = interfaces::config::layered(
            &ShimConfig::default(),
            None,
            &[
                "rate_hz=50".into(),
                "kinematics.wheel_radius=0.05".into(),
                "kinematics.track_width=0.3".into(),
                "backend.kind=\"odrive\"".into(),
                "watchdog.cmd_timeout=0.25".into(),
                "ipc.domain=\"robot1\"".into(),
                "realtime.fifo_priority=10".into(),
            ],
        )
        .unwrap();
        assert_eq!(c.rate_hz, 50.0);
        assert_eq!(c.kinematics.wheel_radius, 0.05);
        assert_eq!(c.kinematics.track_width, 0.3);
        assert_eq!(c.backend.kind, BackendKind::Odrive);
        assert_eq!(c.watchdog.cmd_timeout, 0.25);
        assert_eq!(c.ipc.domain, "robot1");
        assert_eq!(c.realtime.fifo_priority, 10);
        assert_eq!(c.period_ns(), 20_000_000);
    }

    #[test]
    fn unknown_keys_are_errors_naming_the_key() {
        let e = interfaces::config::layered(&ShimConfig::default(), None, &["limits.max_speed=1".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_speed"), "{e}");
    }

    #[test]
    fn out_of_range_values_are_errors_naming_the_field() {
        type Case = (fn(&mut ShimConfig), &'static str);
        let cases: [Case; 14] = [
            (|c| c.rate_hz = 0.0, "rate_hz"),
            (|c| c.kinematics.wheel_radius = 0.0, "kinematics.wheel_radius"),
            (|c| c.kinematics.track_width = f64::NAN, "kinematics.track_width"),
            (|c| c.limits.max_linear_velocity = -1.0, "limits.max_linear_velocity"),
            (|c| c.limits.max_linear_deceleration = f64::INFINITY, "limits.max_linear_deceleration"),
            (|c| c.limits.max_angular_jerk = Some(0.0), "limits.max_angular_jerk"),
            (|c| c.limits.max_wheel_speed = 0.0, "limits.max_wheel_speed"),
            (|c| c.watchdog.cmd_timeout = 0.0, "watchdog.cmd_timeout"),
            (|c| c.watchdog.cmd_timeout = 0.015, "watchdog.cmd_timeout"),
            (|c| c.watchdog.max_future_stamp = -0.1, "watchdog.max_future_stamp"),
            (
                |c| {
                    c.backend.kind = BackendKind::Odrive;
                    c.backend.odrive.baud = 1234;
                },
                "backend.odrive.baud",
            ),
            (
                |c| {
                    c.backend.kind = BackendKind::Odrive;
                    c.backend.odrive.right_axis = 0;
                },
                "backend.odrive.right_axis",
            ),
            (
                |c| {
                    c.backend.kind = BackendKind::Odrive;
                    c.backend.odrive.left_direction = 0;
                },
                "backend.odrive.left_direction",
            ),
            (|c| c.realtime.fifo_priority = 200, "realtime"),
        ];
        for (mutate, field) in cases {
            let mut c = ShimConfig::default();
            mutate(&mut c);
            let e = c.validate().expect_err(field);
            assert_eq!(e.field, field);
            assert!(e.to_string().starts_with(field), "{e}");
        }
    }
}
