//! The `sim` back end: wheel speeds as `WheelCommand` on `pgap/wheel_cmd`, for the simulator's
//! differential-drive base model, and its wheel encoders (`WheelState` on `pgap/wheel_state`) as
//! the feedback.

use std::time::Duration;

use driver_shim::WheelSpeeds;
use driver_shim::odometry::WheelReading;
use interfaces::msg::{WheelCommand, WheelState};
use interfaces::{Publisher, Subscriber};

use super::{Backend, BackendError, Feedback};

/// Publishes wheel commands for the simulator and reads its wheel encoders.
pub struct SimBackend {
    publisher: Publisher<WheelCommand>,
    feedback: Subscriber<WheelState>,
    seq: u64,
}

impl SimBackend {
    /// A back end publishing on `publisher` (a publisher of `topics::WHEEL_CMD`) and reading
    /// `feedback` (a subscriber of `topics::WHEEL_STATE`).
    pub fn new(publisher: Publisher<WheelCommand>, feedback: Subscriber<WheelState>) -> Self {
        Self { publisher, feedback, seq: 0 }
    }
}

/// The feedback in a wheel state message.
pub fn feedback_of(m: &WheelState) -> Feedback {
    Feedback {
        reading: WheelReading {
            stamp_ns: m.stamp_ns,
            left_position: m.left_position_rad,
            right_position: m.right_position_rad,
            velocity: WheelSpeeds { left: m.left_velocity_rad_s, right: m.right_velocity_rad_s },
        },
        error: m.error,
    }
}

impl Backend for SimBackend {
    fn name(&self) -> &'static str {
        "sim"
    }

    fn send(&mut self, now_ns: u64, wheels: WheelSpeeds) -> Result<(), BackendError> {
        self.seq += 1;
        let msg = WheelCommand { stamp_ns: now_ns, seq: self.seq, left_rad_s: wheels.left, right_rad_s: wheels.right };
        self.publisher.publish(&msg).map(|_| ()).map_err(|_| BackendError::Publish)
    }

    fn poll_feedback(&mut self, _now_ns: u64) -> Result<Option<Feedback>, BackendError> {
        // The last to arrive: if it is older than what the odometry integrated, the odometry
        // counts and rejects it.
        let mut newest: Option<WheelState> = None;
        self.feedback.drain(|m| newest = Some(*m)).map_err(|_| BackendError::Receive)?;
        Ok(newest.as_ref().map(feedback_of))
    }

    fn stop(&mut self, now_ns: u64, _timeout: Duration) -> Result<(), BackendError> {
        self.send(now_ns, WheelSpeeds::ZERO)
    }

    fn registered_publishers(&self) -> Option<usize> {
        Some(self.publisher.registered_publishers())
    }

    fn live_publishers(&self) -> Option<Result<usize, interfaces::IpcError>> {
        Some(self.publisher.live_publishers())
    }
}
