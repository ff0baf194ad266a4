//! The driver's TOML configuration: every key optional, unknown keys rejected, every value
//! range-checked with the field's name.

use std::path::PathBuf;

use interfaces::IpcConfig;
use interfaces::msg::MAX_BEAMS;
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

/// `[device]`: the serial port and the device's modes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DeviceConfig {
    /// Serial device; prefer a stable udev name such as /dev/serial/by-id/... (the driver reopens
    /// it by name after the device was unplugged).
    pub path: PathBuf,
    /// [baud] 115200 (A1, A2M8), 256000 (A2M12, A3, S1), 1000000 (S2, S3).
    pub baud: u32,
    /// "standard" (SCAN) or "express" (EXPRESS_SCAN, legacy capsules).
    pub mode: ScanMode,
    /// "dtr", "pwm", "speed_ctrl" or "none".
    pub motor: MotorControl,
    /// PWM duty for `motor = "pwm"`, 1..=1023 (Slamtec's default 660).
    pub motor_pwm: u16,
    /// [rpm] for `motor = "speed_ctrl"`, 60..=1800.
    pub motor_rpm: u16,
    /// [s] wait after starting the motor before the scan request, [0, 10].
    pub spin_up: f64,
    /// [s] wait after a RESET for the device to reboot, [0, 10].
    pub reset_wait: f64,
    /// [s] longest wait for a response descriptor, (0, 10].
    pub response_timeout: f64,
    /// [s] no measurement for this long: the stream has stalled, restart the device, (0, 30].
    pub stall_timeout: f64,
    /// [s] wait between attempts to reopen a lost device, (0, 60].
    pub reconnect_interval: f64,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("/dev/ttyUSB0"),
            baud: 115_200,
            mode: ScanMode::Standard,
            motor: MotorControl::Dtr,
            motor_pwm: 660,
            motor_rpm: 600,
            spin_up: 1.0,
            reset_wait: 1.0,
            response_timeout: 1.0,
            stall_timeout: 1.0,
            reconnect_interval: 1.0,
        }
    }
}

/// `[scan]`: how revolutions become `pgap/scan` messages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScanConfig {
    /// Beams per scan over the full turn, 1..=3840.
    pub beams: u32,
    /// [m] smallest valid range, >= 0.
    pub range_min: f32,
    /// [m] largest valid range, > range_min, <= 100.
    pub range_max: f32,
    /// Smallest quality (standard scan 0..=63) that counts as a return.
    pub min_quality: u8,
    /// Mounted upside down.
    pub inverted: bool,
    /// [rad] angle of the device's zero in the sensor frame, [-pi, pi].
    pub angle_offset: f32,
    /// Fewest measurements of a usable revolution, >= 1.
    pub min_samples: u32,
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self {
            beams: 360,
            range_min: 0.15,
            range_max: 12.0,
            min_quality: 1,
            inverted: false,
            angle_offset: 0.0,
            min_samples: 100,
        }
    }
}

/// `[mount]`: the sensor frame on the robot base.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountConfig {
    /// [m] forward of the base origin.
    pub x: f32,
    /// [m] left of the base origin.
    pub y: f32,
    /// [rad] heading of the sensor's x axis, counter-clockwise.
    pub yaw: f32,
}

/// `[health]`: reporting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HealthConfig {
    /// [s] between health reports in the log, [1, 3600].
    pub interval: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self { interval: 10.0 }
    }
}

/// The whole file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverConfig {
    /// Shared `[ipc]` section (domain, root path).
    pub ipc: IpcConfig,
    /// The device.
    pub device: DeviceConfig,
    /// The scans.
    pub scan: ScanConfig,
    /// The mount pose.
    pub mount: MountConfig,
    /// Health reports.
    pub health: HealthConfig,
}

fn range(name: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<(), ConfigError> {
    let ok = v.is_finite() && (if lo_open { v > lo } else { v >= lo }) && v <= hi;
    if ok {
        Ok(())
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(ConfigError(format!("{name} = {v} is out of range: must be within {open}{lo}, {hi}]")))
    }
}

impl DriverConfig {
    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let d = &self.device;
        if d.path.as_os_str().is_empty() {
            return Err(ConfigError("device.path is empty".into()));
        }
        if !matches!(
            d.baud,
            9600 | 19_200 | 38_400 | 57_600 | 115_200 | 230_400 | 256_000 | 460_800 | 921_600 | 1_000_000
        ) {
            return Err(ConfigError(format!(
                "device.baud = {} is not supported: 115200, 256000, 1000000 (or 9600 .. 921600)",
                d.baud
            )));
        }
        range("device.motor_pwm", f64::from(d.motor_pwm), 1.0, 1023.0, false)?;
        range("device.motor_rpm", f64::from(d.motor_rpm), 60.0, 1800.0, false)?;
        range("device.spin_up", d.spin_up, 0.0, 10.0, false)?;
        range("device.reset_wait", d.reset_wait, 0.0, 10.0, false)?;
        range("device.response_timeout", d.response_timeout, 0.0, 10.0, true)?;
        range("device.stall_timeout", d.stall_timeout, 0.0, 30.0, true)?;
        range("device.reconnect_interval", d.reconnect_interval, 0.0, 60.0, true)?;
        let s = &self.scan;
        range("scan.beams", f64::from(s.beams), 1.0, MAX_BEAMS as f64, false)?;
        range("scan.range_min", f64::from(s.range_min), 0.0, 100.0, false)?;
        range("scan.range_max", f64::from(s.range_max), f64::from(s.range_min), 100.0, true)?;
        range("scan.min_quality", f64::from(s.min_quality), 0.0, 63.0, false)?;
        range("scan.angle_offset", f64::from(s.angle_offset), -core::f64::consts::PI, core::f64::consts::PI, false)?;
        range("scan.min_samples", f64::from(s.min_samples), 1.0, 1e6, false)?;
        let m = &self.mount;
        range("mount.x", f64::from(m.x), -10.0, 10.0, false)?;
        range("mount.y", f64::from(m.y), -10.0, 10.0, false)?;
        range("mount.yaw", f64::from(m.yaw), -core::f64::consts::PI, core::f64::consts::PI, false)?;
        range("health.interval", self.health.interval, 1.0, 3600.0, false)?;
        Ok(())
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

    /// Time one byte takes on the line (8N1: 10 bits) [ns].
    pub fn byte_ns(&self) -> u64 {
        10_000_000_000 / u64::from(self.device.baud)
    }
}

/// The default configuration as commented TOML (`--print-default-config`).
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../deploy/config/rplidar.toml");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_defaults_are_the_code_s_and_valid() {
        let parsed: DriverConfig = toml::from_str(DEFAULT_CONFIG_TOML).unwrap();
        let mut expected = DriverConfig::default();
        // The example names a stable udev path and a mount pose.
        expected.device.path = parsed.device.path.clone();
        expected.mount = parsed.mount.clone();
        assert_eq!(parsed, expected);
        parsed.validate().unwrap();
        DriverConfig::default().validate().unwrap();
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
