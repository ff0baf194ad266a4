//! The ODrive ASCII protocol, as far as the shim speaks it: encoding only, no I/O.
//!
//! Per control cycle the shim sends one frame of four lines (for left axis `L`, right axis `R`):
//!
//! ```text
//! v L <turns/s> 0\n     velocity setpoint of the left motor, torque feed-forward 0
//! v R <turns/s> 0\n     velocity setpoint of the right motor
//! u L\n                 watchdog feed of the left axis
//! u R\n                 watchdog feed of the right axis
//! ```
//!
//! Velocities are motor turns per second with four decimals (fixed point, no exponent, `-` only
//! for non-zero negative values), `wheel_rad_s / 2pi * gear_ratio * direction`.

use core::f64::consts::TAU;

use crate::config::OdriveConfig;
use crate::kinematics::WheelSpeeds;

/// Bytes of the longest frame (two 17-byte setpoints and two 4-byte feeds) rounded up.
pub const FRAME_CAPACITY: usize = 64;

/// Largest setpoint magnitude written [turns/s]; larger values (far beyond any motor) are
/// clamped so that the text always fits the frame.
pub const MAX_TURNS_PER_S: f64 = 9999.9999;

/// One encoded frame.
#[derive(Clone, Copy)]
pub struct Frame {
    bytes: [u8; FRAME_CAPACITY],
    len: usize,
}

impl core::fmt::Debug for Frame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_tuple("Frame").field(&String::from_utf8_lossy(self.as_bytes())).finish()
    }
}

impl Default for Frame {
    fn default() -> Self {
        Self { bytes: [0; FRAME_CAPACITY], len: 0 }
    }
}

impl Frame {
    /// The encoded bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    fn push(&mut self, b: u8) {
        // The capacity covers the longest frame; a full frame drops bytes rather than panic.
        if let Some(slot) = self.bytes.get_mut(self.len) {
            *slot = b;
            self.len += 1;
        }
    }

    fn push_str(&mut self, s: &[u8]) {
        s.iter().for_each(|b| self.push(*b));
    }

    fn push_uint(&mut self, mut n: u64, min_digits: usize) {
        let mut digits = [0u8; 20];
        let mut count = 0;
        while (n > 0 || count < min_digits) && count < digits.len() {
            digits[count] = b'0' + (n % 10) as u8;
            n /= 10;
            count += 1;
        }
        (0..count).rev().for_each(|i| self.push(digits[i]));
    }

    /// Writes `x` with four decimals.
    fn push_fixed4(&mut self, x: f64) {
        let x = if x.is_nan() { 0.0 } else { x.clamp(-MAX_TURNS_PER_S, MAX_TURNS_PER_S) };
        let scaled = (x.abs() * 1e4).round() as u64;
        if x < 0.0 && scaled != 0 {
            self.push(b'-');
        }
        self.push_uint(scaled / 10_000, 1);
        self.push(b'.');
        self.push_uint(scaled % 10_000, 4);
    }
}

/// Mapping of the two wheels onto ODrive axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdriveMapping {
    /// Axis of the left wheel (0 or 1).
    pub left_axis: u8,
    /// Axis of the right wheel (0 or 1).
    pub right_axis: u8,
    /// Motor turns per wheel radian, with the left motor's direction sign.
    left_scale: f64,
    /// Motor turns per wheel radian, with the right motor's direction sign.
    right_scale: f64,
}

impl OdriveMapping {
    /// The mapping of a validated configuration.
    pub fn new(c: &OdriveConfig) -> Self {
        let per_rad = c.gear_ratio / TAU;
        Self {
            left_axis: c.left_axis,
            right_axis: c.right_axis,
            left_scale: per_rad * f64::from(c.left_direction.signum()),
            right_scale: per_rad * f64::from(c.right_direction.signum()),
        }
    }

    /// Motor setpoints [turns/s] (left, right) for wheel speeds [rad/s].
    pub fn motor_turns(&self, wheels: WheelSpeeds) -> (f64, f64) {
        (wheels.left * self.left_scale, wheels.right * self.right_scale)
    }

    /// Encodes the setpoints and watchdog feeds for `wheels` into `frame` (replacing it).
    pub fn encode(&self, wheels: WheelSpeeds, frame: &mut Frame) {
        let (left, right) = self.motor_turns(wheels);
        frame.len = 0;
        for (axis, turns) in [(self.left_axis, left), (self.right_axis, right)] {
            frame.push_str(b"v ");
            frame.push_uint(u64::from(axis), 1);
            frame.push(b' ');
            frame.push_fixed4(turns);
            frame.push_str(b" 0\n");
        }
        for axis in [self.left_axis, self.right_axis] {
            frame.push_str(b"u ");
            frame.push_uint(u64::from(axis), 1);
            frame.push(b'\n');
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encode(c: &OdriveConfig, left: f64, right: f64) -> String {
        let mut f = Frame::default();
        OdriveMapping::new(c).encode(WheelSpeeds { left, right }, &mut f);
        String::from_utf8(f.as_bytes().to_vec()).unwrap()
    }

    #[test]
    fn a_frame_sets_both_velocities_then_feeds_both_watchdogs() {
        let c = OdriveConfig::default();
        assert_eq!(encode(&c, TAU, -TAU / 2.0), "v 0 1.0000 0\nv 1 -0.5000 0\nu 0\nu 1\n");
    }

    #[test]
    fn the_readme_example_is_what_is_sent() {
        // 0.35 m/s straight ahead on the default base: 10 rad/s per wheel.
        let c = OdriveConfig { right_direction: -1, ..Default::default() };
        assert_eq!(encode(&c, 10.0, 10.0), "v 0 1.5915 0\nv 1 -1.5915 0\nu 0\nu 1\n");
    }

    #[test]
    fn axes_direction_and_gear_ratio_are_applied() {
        let c =
            OdriveConfig { left_axis: 1, right_axis: 0, right_direction: -1, gear_ratio: 10.0, ..Default::default() };
        assert_eq!(encode(&c, TAU * 0.25, TAU * 0.25), "v 1 2.5000 0\nv 0 -2.5000 0\nu 1\nu 0\n");
    }

    #[test]
    fn numbers_are_fixed_point_with_four_decimals_and_no_negative_zero() {
        let c = OdriveConfig::default();
        assert_eq!(encode(&c, 0.0, -0.0), "v 0 0.0000 0\nv 1 0.0000 0\nu 0\nu 1\n");
        assert_eq!(encode(&c, -1e-9, TAU * 0.00005), "v 0 0.0000 0\nv 1 0.0001 0\nu 0\nu 1\n");
        assert_eq!(encode(&c, TAU * 12.34567, 0.0).lines().next(), Some("v 0 12.3457 0"));
    }

    #[test]
    fn absurd_values_are_clamped_and_still_fit_the_frame() {
        let c = OdriveConfig::default();
        let s = encode(&c, f64::INFINITY, f64::NEG_INFINITY);
        assert_eq!(s, "v 0 9999.9999 0\nv 1 -9999.9999 0\nu 0\nu 1\n");
        assert!(s.len() <= FRAME_CAPACITY);
        assert_eq!(encode(&c, f64::NAN, 0.0).lines().next(), Some("v 0 0.0000 0"));
    }
}
