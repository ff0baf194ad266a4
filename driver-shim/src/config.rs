//! The driver shim's configuration: one TOML file, every parameter with unit and default.
//!
//! Every parameter is declared once ([`interfaces::config_section!`]); `--print-default-config`
//! prints the generated annotated TOML of [`ShimConfig::default`].

use std::path::PathBuf;

use interfaces::IpcConfig;
use interfaces::config::ClockMode;
use interfaces::config_section;
use interfaces::params::{RangeError, Section};
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};

use crate::kinematics::DiffDrive;
use crate::limiter::AxisLimits;

/// The one error of an out-of-range value or broken rule, naming field, value and range.
pub use interfaces::params::RangeError as ConfigError;

/// No upper bound: finite and above the lower one.
const INF: f64 = f64::INFINITY;

config_section! {
    /// The whole configuration of the driver shim.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ShimConfig {
        /// Control rate [Hz]: wheel commands and drive state are produced this often.
        pub rate_hz: f64 = 100.0, closed(1.0, 1000.0);
        /// Which clock the control cycle runs on.
        pub clock: ClockConfig = ClockConfig::default(), section;
        /// Geometry of the base.
        pub kinematics: KinematicsConfig = KinematicsConfig::default(), section;
        /// Velocity, acceleration, jerk and wheel-speed limits.
        pub limits: LimitsConfig = LimitsConfig::default(), section;
        /// Command freshness and timestamp checks.
        pub watchdog: WatchdogConfig = WatchdogConfig::default(), section;
        /// Emergency-stop behaviour.
        pub estop: EstopConfig = EstopConfig::default(), section;
        /// Where the wheel commands go.
        pub backend: BackendConfig = BackendConfig::default(), section;
        /// Wheel odometry from the back end's feedback.
        pub odometry: OdometryConfig = OdometryConfig::default(), section;
        /// Motor faults: when the back end's feedback stops the base.
        pub faults: FaultsConfig = FaultsConfig::default(), section;
        /// Domain and iceoryx2 root directory.
        pub ipc: IpcConfig = IpcConfig::default(), section;
        /// Optional real-time set-up of the control thread.
        pub realtime: RealtimeConfig = RealtimeConfig::default(), section;
    }
}

config_section! {
    /// `[clock]`: which clock the control cycle runs on.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct ClockConfig {
        /// "wall" (deployment) or "lockstep" (the simulator's clock, pgap/sim/clock, as lockstep
        /// participant driver-shim).
        pub mode: ClockMode = ClockMode::Wall, any;
    }
}

impl ClockConfig {
    /// The mode's name.
    pub fn mode_name(&self) -> &'static str {
        self.mode.name()
    }
}

config_section! {
    /// `[kinematics]`: geometry of the differential-drive base.
    #[derive(Debug, Clone, PartialEq)]
    pub struct KinematicsConfig {
        /// Wheel radius [m]. Default: the simulator's base.
        pub wheel_radius: f64 = 0.035, left_open(0.0, INF);
        /// Distance between the left and right wheel contact points [m].
        pub track_width: f64 = 0.23, left_open(0.0, INF);
    }
}

config_section! {
    /// `[limits]`: what the shim lets through to the wheels. Linear limits apply to forward and
    /// reverse driving alike, angular ones to both turning directions.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LimitsConfig {
        /// Largest forward or reverse speed [m/s].
        pub max_linear_velocity: f64 = 0.5, left_open(0.0, INF);
        /// Largest yaw rate [rad/s].
        pub max_angular_velocity: f64 = 2.0, left_open(0.0, INF);
        /// Largest linear acceleration while speeding up [m/s^2].
        pub max_linear_acceleration: f64 = 1.0, left_open(0.0, INF);
        /// Largest linear deceleration while slowing down, also used by the watchdog stop
        /// [m/s^2].
        pub max_linear_deceleration: f64 = 1.5, left_open(0.0, INF);
        /// Largest linear jerk [m/s^3]; unset (the default) means no jerk limit.
        pub max_linear_jerk: Option<f64> = None, left_open(0.0, INF);
        /// Largest angular acceleration while the yaw rate grows [rad/s^2].
        pub max_angular_acceleration: f64 = 3.0, left_open(0.0, INF);
        /// Largest angular deceleration while the yaw rate shrinks [rad/s^2].
        pub max_angular_deceleration: f64 = 3.0, left_open(0.0, INF);
        /// Largest angular jerk [rad/s^3]; unset (the default) means no jerk limit.
        pub max_angular_jerk: Option<f64> = None, left_open(0.0, INF);
        /// Largest wheel angular velocity [rad/s]. A faster command is scaled down as a whole
        /// (both wheels by one factor), which keeps its curvature.
        pub max_wheel_speed: f64 = 20.0, left_open(0.0, INF);
    }
}

config_section! {
    /// `[watchdog]`: when a command is too old to move the robot.
    #[derive(Debug, Clone, PartialEq)]
    pub struct WatchdogConfig {
        /// A command older than this is rejected, and when the command in use becomes older the
        /// base brakes to a stop at its deceleration limits [s]; at least two control periods
        /// (2 / rate_hz), at most 60 (a stale command must not move the robot).
        pub cmd_timeout: f64 = 0.5, left_open(0.0, 60.0);
        /// A command stamped further ahead of the shim's clock than this is rejected (clock
        /// skew allowance between processes) [s].
        pub max_future_stamp: f64 = 0.1, closed(0.0, 10.0);
    }
}

config_section! {
    /// `[estop]`: the emergency-stop latch.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct EstopConfig {
        /// Start with the e-stop latched, so that the base moves only after a release message
        /// on pgap/estop. Use it where an e-stop source is always present: a restarted shim then
        /// cannot drive before it has heard from that source (iceoryx2 hands the latched message
        /// to a new subscriber only when the source publishes again).
        pub start_latched: bool = false, any;
    }
}

config_section! {
    /// `[odometry]`: the back end's wheel feedback integrated into the odometry of the base
    /// (exact arcs), published on pgap/odom every cycle that brings a new reading, stamped with
    /// the reading's time.
    #[derive(Debug, Clone, PartialEq)]
    pub struct OdometryConfig {
        /// Publish pgap/odom. One process publishes the odometry: enable it when the shim is
        /// that process (`sim-feeder run` does for its diff-drive base), leave it off when the
        /// base or another process does. A second live publisher is reported as an error.
        pub publish: bool = false, any;
        /// Initial position of the base in the odom frame, x [m].
        pub initial_x: f64 = 0.0, closed(-1.0e6, 1.0e6);
        /// Initial position of the base in the odom frame, y [m].
        pub initial_y: f64 = 0.0, closed(-1.0e6, 1.0e6);
        /// Initial heading of the base in the odom frame [rad].
        pub initial_yaw: f64 = 0.0, closed(-10.0, 10.0);
        /// A reading that implies a wheel faster than this (an encoder glitch, a controller
        /// reset) is rejected and becomes the new reference [rad/s]; well above
        /// limits.max_wheel_speed.
        pub max_plausible_wheel_speed: f64 = 200.0, left_open(0.0, INF);
    }
}

config_section! {
    /// `[faults]`: the motor fault monitor. A controller error, a wheel that does not follow its
    /// command, or lost feedback stops the base at once (zero wheel speeds, no ramp) and latches
    /// the fault in pgap/drive_state (flag FAULT, code `fault`) until the shim restarts.
    #[derive(Debug, Clone, PartialEq)]
    pub struct FaultsConfig {
        /// A wheel whose measured speed differs from its command by more than this is not
        /// following [rad/s]; allow for the motors' lag behind the ramped command and for
        /// encoder noise.
        pub tracking_error_rad_s: f64 = 5.0, left_open(0.0, INF);
        /// How long a wheel may not follow before it is a fault [s]; longer than the base
        /// takes to brake from full speed when the command drops to zero at once (an e-stop:
        /// the simulated base, 20 rad/s at 28.6 rad/s^2, is within 5 rad/s after 0.53 s).
        pub tracking_time_s: f64 = 1.0, closed(0.0, 10.0);
        /// Without usable wheel feedback for this long (after the first sample arrived) the
        /// feedback is lost [s]; longer than backend.odrive.feedback_timeout, which counts a
        /// single late answer set, and than two control periods.
        pub feedback_timeout_s: f64 = 0.25, left_open(0.0, 10.0);
        /// Lost feedback is a fault. Turn it off only where the feedback source restarts on its
        /// own and that is no motor fault: a simulator a test kills and restarts.
        pub feedback_lost: bool = true, any;
    }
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

config_section! {
    /// `[backend]`: the motor back end.
    #[derive(Debug, Clone, PartialEq)]
    pub struct BackendConfig {
        /// "sim" (publish WheelCommand on pgap/wheel_cmd for the simulator) or "odrive" (an
        /// ODrive motor controller on a serial port, see driver-shim/README.md).
        pub kind: BackendKind = BackendKind::Sim, any;
        /// Settings of the "odrive" back end (ignored by "sim").
        pub odrive: OdriveConfig = OdriveConfig::default(), section;
    }
}

config_section! {
    /// `[backend.odrive]`: an ODrive on a serial port (USB CDC or UART), ASCII protocol.
    #[derive(Debug, Clone, PartialEq)]
    pub struct OdriveConfig {
        /// Serial device: the ODrive's USB port by default; prefer a stable
        /// /dev/serial/by-id/ path in deployment.
        pub device: PathBuf = PathBuf::from("/dev/ttyACM0"), any;
        /// Baud rate [bit/s]; ignored by USB CDC ports, must match `config.uart_baudrate` on a
        /// UART. One of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000,
        /// 921600, 1000000, 2000000.
        pub baud: u32 = 115_200, any;
        /// ODrive axis (motor number, 0 or 1) driving the left wheel.
        pub left_axis: u8 = 0, closed(0, 1);
        /// ODrive axis driving the right wheel; must differ from `left_axis`.
        pub right_axis: u8 = 1, closed(0, 1);
        /// +1 if a positive motor velocity drives the left wheel forward, -1 if the motor is
        /// mounted mirrored.
        pub left_direction: i8 = 1, any;
        /// +1 if a positive motor velocity drives the right wheel forward, -1 if mirrored. On
        /// most bases one side is mirrored: check on the bench with the wheels off the ground.
        pub right_direction: i8 = 1, any;
        /// Motor turns per wheel turn (gearbox ratio); 1 is direct drive.
        pub gear_ratio: f64 = 1.0, left_open(0.0, INF);
        /// After the port fails (unplugged, I/O error), how long to wait between attempts to
        /// open it again [s].
        pub reopen_interval: f64 = 1.0, left_open(0.0, INF);
        /// Every cycle with no query outstanding asks for both motors' position and velocity
        /// and both axes' error ("f" and "r axisN.error"). Answers not all in by the next cycle
        /// are counted late; not all in after this long, they are missing: counted, the input
        /// flushed, and the queries sent again [s].
        pub feedback_timeout: f64 = 0.05, left_open(0.0, 1.0);
    }
}

/// Baud rates the ODrive back end accepts.
pub const SUPPORTED_BAUD_RATES: [u32; 12] =
    [9600, 19200, 38400, 57600, 115_200, 230_400, 460_800, 500_000, 576_000, 921_600, 1_000_000, 2_000_000];

impl ShimConfig {
    /// Loads the defaults, then `file`, then `overrides` (`KEY=VALUE`), and validates; the error
    /// lists every problem with its file position or override.
    pub fn load(file: Option<&std::path::Path>, overrides: &[String]) -> Result<Self, interfaces::config::ConfigError> {
        interfaces::config::load_checked(&Self::default(), file, overrides, Self::check)
    }

    /// The annotated TOML of this configuration, as `--print-default-config` prints it.
    pub fn annotated(&self) -> String {
        interfaces::params::annotated_toml(self)
    }

    /// Pushes every value out of range and every broken cross-field rule.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        // The ODrive section too when the sim back end is selected: a mistake in the file must
        // not wait until someone switches back ends on the robot.
        self.check_ranges("", out);
        let w = &self.watchdog;
        // Only for a timeout in its range: zero is reported once, as out of range.
        if w.cmd_timeout > 0.0 && w.cmd_timeout * self.rate_hz < 2.0 {
            out.push(RangeError::rule(
                "watchdog.cmd_timeout",
                w.cmd_timeout,
                format!("at least two control periods (2 / rate_hz = {})", 2.0 / self.rate_hz),
            ));
        }
        self.backend.odrive.check_rules(out);
        let f = &self.faults;
        let floor = (2.0 / self.rate_hz).max(self.backend.odrive.feedback_timeout);
        if f.feedback_timeout_s > 0.0 && f.feedback_timeout_s <= floor {
            out.push(RangeError::rule(
                "faults.feedback_timeout_s",
                f.feedback_timeout_s,
                format!(
                    "longer than two control periods and than backend.odrive.feedback_timeout (more than {floor} s)"
                ),
            ));
        }
        let o = &self.odometry;
        if o.max_plausible_wheel_speed > 0.0 && o.max_plausible_wheel_speed <= self.limits.max_wheel_speed {
            out.push(RangeError::rule(
                "odometry.max_plausible_wheel_speed",
                o.max_plausible_wheel_speed,
                format!("above limits.max_wheel_speed = {}", self.limits.max_wheel_speed),
            ));
        }
    }

    /// The fault monitor's settings.
    pub fn fault_config(&self) -> crate::faults::FaultConfig {
        let f = &self.faults;
        crate::faults::FaultConfig {
            tracking_error: f.tracking_error_rad_s,
            tracking_time_ns: (f.tracking_time_s * 1e9).round() as u64,
            feedback_lost_ns: f.feedback_lost.then(|| (f.feedback_timeout_s * 1e9).round() as u64),
        }
    }

    /// [`check`](Self::check) as one result: the first problem, or `Ok`.
    pub fn validate(&self) -> Result<(), RangeError> {
        let mut out = Vec::new();
        self.check(&mut out);
        out.into_iter().next().map_or(Ok(()), Err)
    }

    /// Control period \[ns\].
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The odometry's initial pose.
    pub fn initial_pose(&self) -> crate::odometry::OdomPose {
        let o = &self.odometry;
        crate::odometry::OdomPose { x: o.initial_x, y: o.initial_y, yaw: o.initial_yaw }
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
    /// The ODrive rules a range per field cannot express, named `backend.odrive.<field>`.
    pub fn check_rules(&self, out: &mut Vec<RangeError>) {
        if self.device.as_os_str().is_empty() {
            out.push(RangeError::rule("backend.odrive.device", "\"\"", "a serial device"));
        }
        if !SUPPORTED_BAUD_RATES.contains(&self.baud) {
            out.push(RangeError::rule(
                "backend.odrive.baud",
                self.baud,
                "one of 9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, \
                 1000000, 2000000",
            ));
        }
        if self.left_axis == self.right_axis {
            out.push(RangeError::rule(
                "backend.odrive.right_axis",
                self.right_axis,
                format!("different from backend.odrive.left_axis = {}", self.left_axis),
            ));
        }
        for (field, d) in [
            ("backend.odrive.left_direction", self.left_direction),
            ("backend.odrive.right_direction", self.right_direction),
        ] {
            if d != 1 && d != -1 {
                out.push(RangeError::rule(field, d, "1 or -1"));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn the_printed_default_file_is_the_default_configuration() {
        let parsed: ShimConfig =
            interfaces::config::parse_toml(&ShimConfig::default().annotated(), Path::new("default")).unwrap();
        assert_eq!(parsed, ShimConfig::default());
        parsed.validate().unwrap();
    }

    #[test]
    fn the_deployed_example_parses_and_validates() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/config/driver-shim.toml");
        ShimConfig::load(Some(&file), &[]).unwrap();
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
        let cases: [Case; 21] = [
            (|c| c.faults.tracking_error_rad_s = 0.0, "faults.tracking_error_rad_s"),
            (|c| c.faults.tracking_time_s = f64::NAN, "faults.tracking_time_s"),
            (|c| c.faults.feedback_timeout_s = 0.0, "faults.feedback_timeout_s"),
            (|c| c.faults.feedback_timeout_s = 0.04, "faults.feedback_timeout_s"),
            (|c| c.odometry.initial_yaw = f64::NAN, "odometry.initial_yaw"),
            (|c| c.odometry.max_plausible_wheel_speed = 0.0, "odometry.max_plausible_wheel_speed"),
            (|c| c.odometry.max_plausible_wheel_speed = 10.0, "odometry.max_plausible_wheel_speed"),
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
            (|c| c.realtime.fifo_priority = 200, "realtime.fifo_priority"),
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
