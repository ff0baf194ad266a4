//! Motor back ends of the daemon (binary only: this is I/O, the library stays pure).
//!
//! Every back end is driven from the control cycle and must return at once: no blocking call,
//! no allocation, no logging. Failures are returned as a small `Copy` error; the daemon counts
//! them, flags them in `DriveState`, and the reporter thread logs them outside the cycle.

pub mod odrive_serial;
pub mod sim;

use std::time::Duration;

use driver_shim::WheelSpeeds;
use driver_shim::odometry::WheelReading;
use nix::errno::Errno;
use thiserror::Error;

/// Why a back end could not take a command. `Copy` and allocation-free, so the control cycle can
/// return and store it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum BackendError {
    /// The port is closed after an earlier failure and the next attempt to reopen it is not due.
    #[error("the serial port is closed, waiting to reopen it")]
    NotOpen,
    /// Opening or configuring the port failed.
    #[error("cannot open or configure the serial port: {0}")]
    Open(Errno),
    /// The port did not accept the frame (its output buffer is full); the frame was dropped and
    /// the next cycle sends a fresher one.
    #[error("the serial port is not draining (output buffer full); setpoints dropped")]
    Busy,
    /// The port took part of the frame; the cut line is completed first in the next cycle.
    #[error("the serial port took only part of a frame")]
    ShortWrite,
    /// Writing failed; the port was closed and will be reopened.
    #[error("writing to the serial port failed: {0}")]
    Io(Errno),
    /// The wheel command could not be published.
    #[error("cannot publish on pgap/wheel_cmd")]
    Publish,
    /// The wheel feedback could not be received.
    #[error("cannot receive the wheel feedback")]
    Receive,
}

/// One feedback sample of the motor controller: both wheels' measured position and velocity
/// and its error state.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Feedback {
    /// The wheels' encoders, stamped with the measurement time.
    pub reading: WheelReading,
    /// The controller's error code (0: none), as the controller reports it.
    pub error: u32,
}

impl BackendError {
    /// Packs the error into a `u64` for an atomic (0 is "none").
    pub fn to_code(this: Option<Self>) -> u64 {
        let (kind, errno) = match this {
            None => (0, 0),
            Some(BackendError::NotOpen) => (1, 0),
            Some(BackendError::Open(e)) => (2, e as i32),
            Some(BackendError::Busy) => (3, 0),
            Some(BackendError::ShortWrite) => (4, 0),
            Some(BackendError::Io(e)) => (5, e as i32),
            Some(BackendError::Publish) => (6, 0),
            Some(BackendError::Receive) => (7, 0),
        };
        (kind << 32) | u64::from(errno as u32)
    }

    /// Inverse of [`BackendError::to_code`].
    pub fn from_code(code: u64) -> Option<Self> {
        let errno = Errno::from_raw((code & 0xffff_ffff) as u32 as i32);
        match code >> 32 {
            1 => Some(BackendError::NotOpen),
            2 => Some(BackendError::Open(errno)),
            3 => Some(BackendError::Busy),
            4 => Some(BackendError::ShortWrite),
            5 => Some(BackendError::Io(errno)),
            6 => Some(BackendError::Publish),
            7 => Some(BackendError::Receive),
            _ => None,
        }
    }
}

/// Counts of the feedback exchange, since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FeedbackCounts {
    /// Query sets answered completely.
    pub answered: u64,
    /// Query sets not fully answered by the next cycle (counted once per set).
    pub late: u64,
    /// Query sets not fully answered within `feedback_timeout`.
    pub missing: u64,
    /// Answer lines that did not parse.
    pub malformed: u64,
}

/// A motor back end.
pub trait Backend {
    /// Short name for logs ("sim", "odrive").
    fn name(&self) -> &'static str;

    /// Sends this cycle's wheel speeds [rad/s] at cycle time `now_ns`. Never blocks; a failure is
    /// returned and the next call tries again.
    fn send(&mut self, now_ns: u64, wheels: WheelSpeeds) -> Result<(), BackendError>;

    /// The newest wheel feedback that arrived since the last call, without waiting (`None`:
    /// nothing new). Called once per cycle, before [`send`](Self::send).
    fn poll_feedback(&mut self, now_ns: u64) -> Result<Option<Feedback>, BackendError>;

    /// Commands zero, waiting up to `timeout` for it to go out. Only for the orderly shutdown,
    /// outside the control cycle.
    fn stop(&mut self, now_ns: u64, timeout: Duration) -> Result<(), BackendError>;

    /// Counts of a request-and-answer feedback exchange (serial controllers), if it has one.
    fn feedback_counts(&self) -> Option<FeedbackCounts> {
        None
    }

    /// Publishers registered on the back end's output topic (`pgap/wheel_cmd`), if it has one;
    /// no allocation.
    fn registered_publishers(&self) -> Option<usize> {
        None
    }

    /// Live publishers of the output topic, if it has one (lists nodes: outside the cycle).
    fn live_publishers(&self) -> Option<Result<usize, interfaces::IpcError>> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_codes_round_trip() {
        for e in [
            None,
            Some(BackendError::NotOpen),
            Some(BackendError::Open(Errno::ENOENT)),
            Some(BackendError::Busy),
            Some(BackendError::ShortWrite),
            Some(BackendError::Io(Errno::EIO)),
            Some(BackendError::Publish),
            Some(BackendError::Receive),
        ] {
            assert_eq!(BackendError::from_code(BackendError::to_code(e)), e);
        }
    }
}
