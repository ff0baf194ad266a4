//! The motor fault monitor: pure and I/O-free, fed once per cycle with what the wheels were told
//! and what the motor controller reported, it trips on
//! - a controller error (any non-zero error code in the feedback),
//! - a tracking error: a wheel's measured speed differs from its command by more than
//!   `tracking_error_rad_s` for at least `tracking_time_s` (a stalled, blocked or disconnected wheel),
//! - lost feedback: no usable feedback for `feedback_timeout_s` once the first has arrived
//!   (a controller that never answered is not monitored: a back end without feedback, such as the
//!   simulator's ideal bases, must still drive).
//!
//! A trip latches: the first cause is kept until the process restarts (a motor fault needs a
//! person to look at the base; no message can clear it). Time is the cycle's monotonic time
//! (simulated time in lockstep), never a message stamp, so a step of the wall clock neither trips
//! nor hides a fault.

use crate::kinematics::WheelSpeeds;
use interfaces::msg::DriveFault;

/// The monitor's settings, derived from the validated `[faults]` section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultConfig {
    /// Largest allowed difference between a wheel's command and its measured speed [rad/s].
    pub tracking_error: f64,
    /// How long the difference may exceed `tracking_error` before it is a fault \[ns\].
    pub tracking_time_ns: u64,
    /// How long without usable feedback is a fault \[ns\] (`None`: never).
    pub feedback_lost_ns: Option<u64>,
}

/// One cycle's feedback as the monitor sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedbackSample {
    /// Measured wheel speeds [rad/s].
    pub measured: WheelSpeeds,
    /// The controller's error code (0: none).
    pub error: u32,
}

/// A latched fault: its cause, when it tripped and what was seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Why.
    pub cause: DriveFault,
    /// Cycle time of the trip \[ns\].
    pub at_ns: u64,
    /// The controller's error code (controller error), else 0.
    pub error_code: u32,
    /// The worse wheel's tracking error at the trip [rad/s] (tracking error), else 0.
    pub tracking_error: f64,
}

/// The monitor.
#[derive(Debug, Clone)]
pub struct FaultMonitor {
    cfg: FaultConfig,
    latched: Option<Fault>,
    /// Since when the tracking error exceeds the bound \[ns\].
    over_since: Option<u64>,
    /// Cycle time of the last usable feedback \[ns\].
    last_feedback_ns: Option<u64>,
    /// Feedback samples that were not finite (counted, treated as no feedback).
    not_finite: u64,
}

impl FaultMonitor {
    /// A monitor with nothing seen yet.
    pub fn new(cfg: FaultConfig) -> Self {
        Self { cfg, latched: None, over_since: None, last_feedback_ns: None, not_finite: 0 }
    }

    /// The latched fault, if any.
    pub fn latched(&self) -> Option<Fault> {
        self.latched
    }

    /// Feedback samples rejected as NaN or infinite since start.
    pub fn not_finite(&self) -> u64 {
        self.not_finite
    }

    /// One cycle at monotonic time `now_ns`: `commanded` is what the wheels were last told (the
    /// command the measurement answers), `feedback` the sample that arrived this cycle, if any.
    /// Returns the fault when it trips in this call (once); see [`latched`](Self::latched).
    pub fn update(&mut self, now_ns: u64, commanded: WheelSpeeds, feedback: Option<FeedbackSample>) -> Option<Fault> {
        if self.latched.is_some() {
            return None;
        }
        let fault = match feedback {
            Some(f) if f.error != 0 => Some(Fault {
                cause: DriveFault::ControllerError,
                at_ns: now_ns,
                error_code: f.error,
                tracking_error: 0.0,
            }),
            Some(f) if f.measured.left.is_finite() && f.measured.right.is_finite() => {
                self.last_feedback_ns = Some(now_ns);
                self.track(now_ns, commanded, f.measured)
            }
            Some(_) => {
                self.not_finite += 1;
                self.check_lost(now_ns)
            }
            None => self.check_lost(now_ns),
        };
        self.latched = fault;
        fault
    }

    fn track(&mut self, now_ns: u64, commanded: WheelSpeeds, measured: WheelSpeeds) -> Option<Fault> {
        let error = (commanded.left - measured.left).abs().max((commanded.right - measured.right).abs());
        // A non-finite command never reaches the wheels (the core saturates finite values); be
        // safe anyway: NaN compares false and counts as within bounds.
        if error <= self.cfg.tracking_error || error.is_nan() {
            self.over_since = None;
            return None;
        }
        let since = *self.over_since.get_or_insert(now_ns);
        (now_ns.saturating_sub(since) >= self.cfg.tracking_time_ns).then_some(Fault {
            cause: DriveFault::TrackingError,
            at_ns: now_ns,
            error_code: 0,
            tracking_error: error,
        })
    }

    fn check_lost(&mut self, now_ns: u64) -> Option<Fault> {
        let last = self.last_feedback_ns?;
        let timeout = self.cfg.feedback_lost_ns?;
        // A clock that went back (a restarted simulation) restarts the wait rather than
        // counting a negative age.
        if now_ns < last {
            self.last_feedback_ns = Some(now_ns);
            return None;
        }
        (now_ns - last >= timeout).then_some(Fault {
            cause: DriveFault::FeedbackLost,
            at_ns: now_ns,
            error_code: 0,
            tracking_error: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn monitor() -> FaultMonitor {
        FaultMonitor::new(FaultConfig {
            tracking_error: 2.0,
            tracking_time_ns: 300 * MS,
            feedback_lost_ns: Some(200 * MS),
        })
    }

    fn w(left: f64, right: f64) -> WheelSpeeds {
        WheelSpeeds { left, right }
    }

    fn sample(left: f64, right: f64) -> Option<FeedbackSample> {
        Some(FeedbackSample { measured: w(left, right), error: 0 })
    }

    #[test]
    fn following_wheels_never_trip() {
        let mut m = monitor();
        for k in 0..1000 {
            assert_eq!(m.update(k * 10 * MS, w(10.0, 10.0), sample(9.0, 11.5)), None);
        }
        assert_eq!(m.latched(), None);
    }

    #[test]
    fn a_controller_error_trips_at_once_and_latches_with_its_code() {
        let mut m = monitor();
        assert_eq!(m.update(0, w(0.0, 0.0), sample(0.0, 0.0)), None);
        let f = m.update(10 * MS, w(0.0, 0.0), Some(FeedbackSample { measured: w(0.0, 0.0), error: 0x40 })).unwrap();
        assert_eq!((f.cause, f.error_code, f.at_ns), (DriveFault::ControllerError, 0x40, 10 * MS));
        // Latched: later good feedback changes nothing and nothing trips again.
        for k in 2..100 {
            assert_eq!(m.update(k * 10 * MS, w(0.0, 0.0), sample(0.0, 0.0)), None);
        }
        assert_eq!(m.latched(), Some(f));
    }

    #[test]
    fn a_tracking_error_trips_only_after_the_configured_time() {
        let mut m = monitor();
        // Over the bound for 290 ms, then back: no fault, and the timer restarts.
        for k in 0..30 {
            assert_eq!(m.update(k * 10 * MS, w(10.0, 10.0), sample(0.0, 10.0)), None);
        }
        assert_eq!(m.update(300 * MS, w(10.0, 10.0), sample(10.0, 10.0)), None);
        let mut tripped = None;
        for k in 31..100 {
            if let Some(f) = m.update(k * 10 * MS, w(10.0, 10.0), sample(10.0, 7.5)) {
                tripped = Some((k, f));
                break;
            }
        }
        let (k, f) = tripped.expect("tripped");
        assert_eq!(k, 61, "300 ms after the first sample over the bound at 310 ms");
        assert_eq!(f.cause, DriveFault::TrackingError);
        assert!((f.tracking_error - 2.5).abs() < 1e-12);
    }

    #[test]
    fn lost_feedback_trips_after_the_timeout_once_feedback_was_seen() {
        let mut m = monitor();
        // Never any feedback: not monitored.
        for k in 0..100 {
            assert_eq!(m.update(k * 10 * MS, w(5.0, 5.0), None), None);
        }
        assert_eq!(m.update(1000 * MS, w(0.0, 0.0), sample(0.0, 0.0)), None);
        assert_eq!(m.update(1190 * MS, w(0.0, 0.0), None), None);
        let f = m.update(1200 * MS, w(0.0, 0.0), None).unwrap();
        assert_eq!((f.cause, f.at_ns), (DriveFault::FeedbackLost, 1200 * MS));
    }

    #[test]
    fn non_finite_feedback_is_counted_and_is_no_feedback() {
        let mut m = monitor();
        assert_eq!(m.update(0, w(0.0, 0.0), sample(0.0, 0.0)), None);
        for k in 1..20 {
            assert_eq!(m.update(k * 10 * MS, w(0.0, 0.0), sample(f64::NAN, f64::INFINITY)), None);
        }
        assert_eq!(m.not_finite(), 19);
        assert_eq!(
            m.update(200 * MS, w(0.0, 0.0), sample(f64::NAN, 0.0)).map(|f| f.cause),
            Some(DriveFault::FeedbackLost)
        );
    }

    #[test]
    fn a_clock_going_back_does_not_trip_lost_feedback() {
        let mut m = monitor();
        assert_eq!(m.update(10_000 * MS, w(0.0, 0.0), sample(0.0, 0.0)), None);
        assert_eq!(m.update(5 * MS, w(0.0, 0.0), None), None);
        assert_eq!(m.update(150 * MS, w(0.0, 0.0), None), None);
        assert!(m.update(205 * MS, w(0.0, 0.0), None).is_some());
    }
}
