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
//!
//! With the feedback queries ([`OdriveMapping::encode_with_queries`]) the frame goes on with
//!
//! ```text
//! f L\n                 feedback of the left motor: answered "<pos turns> <vel turns/s>\n"
//! f R\n
//! r axisL.error\n       error of the left axis: answered "<integer>\n"
//! r axisR.error\n
//! ```
//!
//! and [`FeedbackParser`] matches the answers, in order, to the queries that went out.

use core::f64::consts::TAU;

use crate::config::OdriveConfig;
use crate::kinematics::WheelSpeeds;

/// Bytes of the longest frame (two 17-byte setpoints, two 4-byte feeds, two 4-byte feedback
/// queries and two 14-byte error reads) rounded up.
pub const FRAME_CAPACITY: usize = 128;

/// Feedback queries in a frame: two feedback reads, two error reads.
pub const QUERIES: usize = 4;

/// Largest setpoint magnitude written [turns/s]; larger values (far beyond any motor) are
/// clamped so that the text always fits the frame.
pub const MAX_TURNS_PER_S: f64 = 9999.9999;

/// One encoded frame.
#[derive(Clone, Copy)]
pub struct Frame {
    bytes: [u8; FRAME_CAPACITY],
    len: usize,
    /// Offsets of the query lines' first bytes (`queries` of them valid).
    query_starts: [usize; QUERIES],
    queries: usize,
}

impl core::fmt::Debug for Frame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_tuple("Frame").field(&String::from_utf8_lossy(self.as_bytes())).finish()
    }
}

impl Default for Frame {
    fn default() -> Self {
        Self { bytes: [0; FRAME_CAPACITY], len: 0, query_starts: [0; QUERIES], queries: 0 }
    }
}

impl Frame {
    /// The encoded bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// How many of the frame's query lines went out (whole, or cut and completed later) when the
    /// port took its first `written` bytes.
    pub fn queries_sent(&self, written: usize) -> usize {
        self.query_starts[..self.queries].iter().filter(|s| **s < written).count()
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

    /// Wheel angle \[rad\] and velocity [rad/s] of the left (`right` false) or right motor's
    /// reading in turns and turns/s.
    pub fn wheel_of(&self, right: bool, pos_turns: f64, vel_turns_s: f64) -> (f64, f64) {
        let scale = if right { self.right_scale } else { self.left_scale };
        (pos_turns / scale, vel_turns_s / scale)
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
        frame.queries = 0;
    }

    /// [`encode`](Self::encode), then the feedback queries of both motors and the error reads
    /// of both axes (their answers come in this order: [`Answer::ALL`]).
    pub fn encode_with_queries(&self, wheels: WheelSpeeds, frame: &mut Frame) {
        self.encode(wheels, frame);
        let mut k = 0;
        for axis in [self.left_axis, self.right_axis] {
            frame.query_starts[k] = frame.len;
            k += 1;
            frame.push_str(b"f ");
            frame.push_uint(u64::from(axis), 1);
            frame.push(b'\n');
        }
        for axis in [self.left_axis, self.right_axis] {
            frame.query_starts[k] = frame.len;
            k += 1;
            frame.push_str(b"r axis");
            frame.push_uint(u64::from(axis), 1);
            frame.push_str(b".error\n");
        }
        frame.queries = k;
    }
}

/// What a query line asks for, in frame order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// Position and velocity of the left motor.
    LeftFeedback,
    /// Position and velocity of the right motor.
    RightFeedback,
    /// Error code of the left axis.
    LeftError,
    /// Error code of the right axis.
    RightError,
}

impl Answer {
    /// The answers of a frame's queries, in order.
    pub const ALL: [Answer; QUERIES] =
        [Answer::LeftFeedback, Answer::RightFeedback, Answer::LeftError, Answer::RightError];
}

/// The answers of one set of queries, in the controller's units.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Answers {
    /// (position \[turns\], velocity [turns/s]) of the left motor.
    pub left: Option<(f64, f64)>,
    /// Of the right motor.
    pub right: Option<(f64, f64)>,
    /// Error code of the left axis.
    pub left_error: Option<u32>,
    /// Of the right axis.
    pub right_error: Option<u32>,
}

/// Bytes of an answer line kept (longer lines are garbage).
const LINE_CAPACITY: usize = 64;

/// Matches the controller's answer lines, in order, to the queries that went out. Fixed-size,
/// allocation-free.
#[derive(Debug, Clone)]
pub struct FeedbackParser {
    expected: usize,
    got: usize,
    answers: Answers,
    line: [u8; LINE_CAPACITY],
    line_len: usize,
    overlong: bool,
    /// Answer lines that did not parse as what their query asks (counted, their slot consumed).
    pub malformed: u64,
    /// Bytes that arrived while no answer was expected.
    pub unexpected: u64,
}

impl Default for FeedbackParser {
    fn default() -> Self {
        Self {
            expected: 0,
            got: 0,
            answers: Answers::default(),
            line: [0; LINE_CAPACITY],
            line_len: 0,
            overlong: false,
            malformed: 0,
            unexpected: 0,
        }
    }
}

impl FeedbackParser {
    /// Starts a new set: the first `count` queries of [`Answer::ALL`] went out.
    pub fn expect(&mut self, count: usize) {
        self.expected = count.min(QUERIES);
        self.got = 0;
        self.answers = Answers::default();
    }

    /// Answers still outstanding.
    pub fn outstanding(&self) -> usize {
        self.expected - self.got
    }

    /// Forgets the set and any partial line (after a timeout the input is flushed too).
    pub fn reset(&mut self) {
        self.expected = 0;
        self.got = 0;
        self.line_len = 0;
        self.overlong = false;
    }

    /// Takes received bytes; returns the answers once every expected one arrived.
    pub fn push(&mut self, bytes: &[u8]) -> Option<Answers> {
        let mut done = None;
        for &b in bytes {
            if b == b'\r' {
                continue;
            }
            if b != b'\n' {
                if self.line_len < LINE_CAPACITY {
                    self.line[self.line_len] = b;
                    self.line_len += 1;
                } else {
                    self.overlong = true;
                }
                continue;
            }
            let (len, overlong) = (self.line_len, self.overlong);
            self.line_len = 0;
            self.overlong = false;
            if self.got >= self.expected {
                self.unexpected += len as u64 + 1;
                continue;
            }
            let kind = Answer::ALL[self.got];
            self.got += 1;
            let text = if overlong { None } else { core::str::from_utf8(&self.line[..len]).ok() };
            let ok = match (kind, text) {
                (Answer::LeftFeedback | Answer::RightFeedback, Some(t)) => parse_pair(t).is_some_and(|p| {
                    if kind == Answer::LeftFeedback {
                        self.answers.left = Some(p);
                    } else {
                        self.answers.right = Some(p);
                    }
                    true
                }),
                (Answer::LeftError | Answer::RightError, Some(t)) => t.trim().parse::<u32>().ok().is_some_and(|e| {
                    if kind == Answer::LeftError {
                        self.answers.left_error = Some(e);
                    } else {
                        self.answers.right_error = Some(e);
                    }
                    true
                }),
                (_, None) => false,
            };
            if !ok {
                self.malformed += 1;
            }
            if self.got == self.expected {
                done = Some(self.answers);
            }
        }
        done
    }
}

/// Two finite numbers separated by white space.
fn parse_pair(t: &str) -> Option<(f64, f64)> {
    let mut it = t.split_ascii_whitespace();
    let a: f64 = it.next()?.parse().ok()?;
    let b: f64 = it.next()?.parse().ok()?;
    (it.next().is_none() && a.is_finite() && b.is_finite()).then_some((a, b))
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
    fn queries_follow_the_setpoints_and_their_answers_are_matched_in_order() {
        let c = OdriveConfig { right_direction: -1, gear_ratio: 2.0, ..Default::default() };
        let m = OdriveMapping::new(&c);
        let mut f = Frame::default();
        m.encode_with_queries(WheelSpeeds::ZERO, &mut f);
        let text = String::from_utf8(f.as_bytes().to_vec()).unwrap();
        assert_eq!(text, "v 0 0.0000 0\nv 1 0.0000 0\nu 0\nu 1\nf 0\nf 1\nr axis0.error\nr axis1.error\n");
        assert!(text.len() <= FRAME_CAPACITY);
        let first_query = text.find("f 0").unwrap();
        assert_eq!(f.queries_sent(text.len()), 4);
        assert_eq!(f.queries_sent(first_query), 0);
        assert_eq!(f.queries_sent(first_query + 1), 1, "a cut line is completed later");
        let mut p = FeedbackParser::default();
        p.expect(4);
        assert_eq!(p.push(b"1.5 -0.25\r\n-2.0 "), None);
        assert_eq!(p.outstanding(), 3);
        let a = p.push(b"0.5\n0\n16\n").unwrap();
        assert_eq!(a.left, Some((1.5, -0.25)));
        assert_eq!(a.right, Some((-2.0, 0.5)));
        assert_eq!((a.left_error, a.right_error), (Some(0), Some(16)));
        // Turns to wheel radians: one motor turn is half a wheel turn, the right one mirrored.
        let (pos, vel) = m.wheel_of(true, a.right.unwrap().0, a.right.unwrap().1);
        assert!((pos - core::f64::consts::PI * 2.0).abs() < 1e-12 && (vel + core::f64::consts::PI * 0.5).abs() < 1e-12);
        // Garbage takes its query's slot and is counted; lines nobody asked for are counted too.
        p.expect(2);
        let a = p.push(b"unknown command\nnan 1\nextra\n").unwrap();
        assert_eq!((a.left, a.right, p.malformed, p.unexpected), (None, None, 2, 6));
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
