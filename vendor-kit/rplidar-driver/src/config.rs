//! The driver's TOML configuration: every key optional, unknown keys rejected, every value
//! range-checked with the field's name.

use core::f64::consts::PI;
use std::path::PathBuf;

use interfaces::IpcConfig;
use interfaces::config_section;
use interfaces::msg::MAX_BEAMS;
use interfaces::params::{RangeError, Section};
use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::revolution::ScanGeometry;
use crate::stream::ScanMode;

/// How the motor is started and stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MotorControl {
    /// The serial adapter's DTR line (A1, and A2 on its USB adapter): DTR low runs the motor.
    Dtr,
    /// SET_MOTOR_PWM (0xF0) with `motor_pwm` (A2, A3).
    Pwm,
    /// MOTOR_SPEED_CTRL (0xA8) with `motor_rpm` (S-series, newer firmware).
    SpeedCtrl,
    /// The motor runs on its own.
    None,
}

/// Baud rates the driver accepts.
pub const SUPPORTED_BAUD_RATES: [u32; 10] =
    [9600, 19_200, 38_400, 57_600, 115_200, 230_400, 256_000, 460_800, 921_600, 1_000_000];

config_section! {
    /// `[device]`: the serial port and the device's modes.
    #[derive(Debug, Clone, PartialEq)]
    pub struct DeviceConfig {
        /// Serial device; prefer a stable udev name such as /dev/serial/by-id/... (the driver
        /// reopens it by name after the device was unplugged).
        pub path: PathBuf = PathBuf::from("/dev/ttyUSB0"), any;
        /// [baud] 115200 (A1, A2M8), 256000 (A2M12, A3, S1), 1000000 (S2, S3); also 9600, 19200,
        /// 38400, 57600, 230400, 460800, 921600.
        pub baud: u32 = 115_200, any;
        /// "standard" (SCAN) or "express" (EXPRESS_SCAN, legacy capsules).
        pub mode: ScanMode = ScanMode::Standard, any;
        /// "dtr", "pwm", "speed_ctrl" or "none".
        pub motor: MotorControl = MotorControl::Dtr, any;
        /// PWM duty for `motor = "pwm"` (Slamtec's default 660).
        pub motor_pwm: u16 = 660, closed(1, 1023);
        /// [rpm] for `motor = "speed_ctrl"`.
        pub motor_rpm: u16 = 600, closed(60, 1800);
        /// [s] wait after starting the motor before the scan request.
        pub spin_up: f64 = 1.0, closed(0.0, 10.0);
        /// [s] wait after a RESET for the device to reboot.
        pub reset_wait: f64 = 1.0, closed(0.0, 10.0);
        /// [s] longest wait for a response descriptor.
        pub response_timeout: f64 = 1.0, left_open(0.0, 10.0);
        /// [s] no measurement for this long: the stream has stalled, restart the device.
        pub stall_timeout: f64 = 1.0, left_open(0.0, 30.0);
        /// [s] wait between attempts to reopen a lost device.
        pub reconnect_interval: f64 = 1.0, left_open(0.0, 60.0);
    }
}

config_section! {
    /// `[scan]`: how revolutions become `pgap/scan` messages.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ScanConfig {
        /// Beams per scan over the full turn.
        pub beams: u32 = 360, closed(1, MAX_BEAMS);
        /// [m] smallest valid range.
        pub range_min: f32 = 0.15, closed(0.0, 100.0);
        /// [m] largest valid range, above range_min.
        pub range_max: f32 = 12.0, left_open(0.0, 100.0);
        /// Smallest quality (standard scan 0..=63) that counts as a return.
        pub min_quality: u8 = 1, closed(0, 63);
        /// Mounted upside down.
        pub inverted: bool = false, any;
        /// [rad] angle of the device's zero in the sensor frame.
        pub angle_offset: f32 = 0.0, closed(-PI, PI);
        /// Fewest measurements of a usable revolution.
        pub min_samples: u32 = 100, closed(1, 1e6);
    }
}

config_section! {
    /// `[mount]`: the sensor frame on the robot base.
    #[derive(Debug, Clone, PartialEq)]
    pub struct MountConfig {
        /// [m] forward of the base origin.
        pub x: f32 = 0.0, closed(-10.0, 10.0);
        /// [m] left of the base origin.
        pub y: f32 = 0.0, closed(-10.0, 10.0);
        /// [rad] heading of the sensor's x axis, counter-clockwise.
        pub yaw: f32 = 0.0, closed(-PI, PI);
    }
}

config_section! {
    /// `[health]`: reporting.
    #[derive(Debug, Clone, PartialEq)]
    pub struct HealthConfig {
        /// [s] between health reports in the log.
        pub interval: f64 = 10.0, closed(1.0, 3600.0);
    }
}

config_section! {
    /// The whole file.
    #[derive(Debug, Clone, PartialEq)]
    pub struct DriverConfig {
        /// Shared `[ipc]` section (domain, root path).
        pub ipc: IpcConfig = IpcConfig::default(), section;
        /// The device.
        pub device: DeviceConfig = DeviceConfig::default(), section;
        /// The scans.
        pub scan: ScanConfig = ScanConfig::default(), section;
        /// The mount pose.
        pub mount: MountConfig = MountConfig::default(), section;
        /// Health reports.
        pub health: HealthConfig = HealthConfig::default(), section;
    }
}

impl DriverConfig {
    /// Loads the defaults, then `file`, then `overrides` (`KEY=VALUE`), and checks; the error
    /// lists every problem with its file position or override.
    pub fn load(file: Option<&std::path::Path>, overrides: &[String]) -> Result<Self, interfaces::config::ConfigError> {
        interfaces::config::load_checked(&Self::default(), file, overrides, Self::check)
    }

    /// The annotated TOML of this configuration, as `--print-default-config` prints it.
    pub fn annotated(&self) -> String {
        interfaces::params::annotated_toml(self)
    }

    /// Pushes every value out of range and every broken rule between fields.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        let d = &self.device;
        if d.path.as_os_str().is_empty() {
            out.push(RangeError::rule("device.path", "\"\"", "a serial device"));
        }
        if !SUPPORTED_BAUD_RATES.contains(&d.baud) {
            out.push(RangeError::rule(
                "device.baud",
                d.baud,
                "115200, 256000, 1000000 (or 9600, 19200, 38400, 57600, 230400, 460800, 921600)",
            ));
        }
        self.check_ranges("", out);
        let s = &self.scan;
        if s.range_max <= s.range_min {
            out.push(RangeError::rule(
                "scan.range_max",
                s.range_max,
                format!("above scan.range_min = {}", s.range_min),
            ));
        }
    }

    /// Checks every value; the error names the first problem's field ([`check`](Self::check)
    /// lists them all).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut out = Vec::new();
        self.check(&mut out);
        out.into_iter().next().map_or(Ok(()), |e| Err(ConfigError(e.to_string())))
    }

    /// The geometry for the assembler.
    pub fn geometry(&self) -> ScanGeometry {
        let s = &self.scan;
        ScanGeometry {
            beams: s.beams,
            range_min: s.range_min,
            range_max: s.range_max,
            min_quality: s.min_quality,
            inverted: s.inverted,
            angle_offset: s.angle_offset,
            mount: (self.mount.x, self.mount.y, self.mount.yaw),
            min_samples: s.min_samples,
        }
    }

    /// Time one byte takes on the line (8N1: 10 bits) \[ns\].
    pub fn byte_ns(&self) -> u64 {
        10_000_000_000 / u64::from(self.device.baud)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printed_defaults_are_the_defaults_and_valid() {
        let parsed: DriverConfig = toml::from_str(&DriverConfig::default().annotated()).unwrap();
        assert_eq!(parsed, DriverConfig::default());
        parsed.validate().unwrap();
    }

    #[test]
    fn the_deployed_example_parses_and_validates() {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/config/rplidar.toml");
        let c = DriverConfig::load(Some(&file), &[]).unwrap();
        // The example differs from the defaults only in its udev path and mount pose.
        let expected = DriverConfig {
            device: DeviceConfig { path: c.device.path.clone(), ..DeviceConfig::default() },
            mount: c.mount.clone(),
            ..DriverConfig::default()
        };
        assert_eq!(c, expected);
    }

    #[test]
    fn bad_values_and_unknown_fields_are_errors_naming_the_field() {
        let err = |toml_text: &str| -> String {
            match toml::from_str::<DriverConfig>(toml_text) {
                Err(e) => e.to_string(),
                Ok(c) => c.validate().unwrap_err().to_string(),
            }
        };
        assert!(err("[scan]\nbeams = 5000").contains("scan.beams"));
        assert!(err("[scan]\nrange_min = 2.0\nrange_max = 1.0").contains("scan.range_max"));
        assert!(err("[device]\nbaud = 12345").contains("device.baud"));
        assert!(err("[device]\nstall_timeout = 0").contains("device.stall_timeout"));
        assert!(err("[device]\nmode = \"turbo\"").contains("mode"));
        assert!(err("[mount]\nyaw = 7").contains("mount.yaw"));
        assert!(err("[device]\nbogus = 1").contains("bogus"));
        assert!(err("[mount]\nx = nan").contains("mount.x"));
    }
}
