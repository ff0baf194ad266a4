//! The `sim` back end: wheel speeds as `WheelCommand` on `pgap/wheel_cmd`, for the simulator's
//! differential-drive base model.

use std::time::Duration;

use driver_shim::WheelSpeeds;
use interfaces::Publisher;
use interfaces::msg::WheelCommand;

use super::{Backend, BackendError};

/// Publishes wheel commands for the simulator.
pub struct SimBackend {
    publisher: Publisher<WheelCommand>,
    seq: u64,
}

impl SimBackend {
    /// A back end publishing on `publisher` (a publisher of `topics::WHEEL_CMD`).
    pub fn new(publisher: Publisher<WheelCommand>) -> Self {
        Self { publisher, seq: 0 }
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
