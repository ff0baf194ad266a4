//! The driver shim's logic: differential-drive kinematics, velocity/acceleration/jerk and
//! wheel-speed limits, the command watchdog and the e-stop latch, and the encoding of the ODrive
//! protocol. Everything here is pure: time is an argument in nanoseconds, nothing reads a clock,
//! touches IPC or does I/O, nothing allocates per cycle, and nothing panics on input. The
//! `driver-shim` binary wraps it with iceoryx2 and a motor back end.
//!
//! - [`kinematics`]: (v, omega) <-> wheel speeds, curvature-keeping saturation.
//! - [`limiter`]: one velocity component's velocity, acceleration, deceleration and jerk limits.
//! - [`control`]: the per-cycle core, (time, messages) -> wheel speeds + `DriveState`.
//! - [`faults`]: the motor fault monitor (controller error, tracking error, lost feedback).
//! - [`odometry`]: wheel readings integrated into odometry (exact arcs).
//! - [`odrive`]: bytes of the ODrive ASCII protocol.
//! - [`config`]: the configuration file, its defaults and validation.

pub mod config;
pub mod control;
pub mod faults;
pub mod kinematics;
pub mod limiter;
pub mod odometry;
pub mod odrive;

pub use config::ShimConfig;
pub use control::{CoreConfig, CycleOutput, DriveCore, Rejection};
pub use kinematics::{BodyVelocity, DiffDrive, WheelSpeeds};
