//! Counters the control thread stores each cycle (plain atomic stores: no lock, no allocation,
//! no formatting) and a reporter thread that logs what changed, once per second.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::time::Duration;

use interfaces::msg::{DriveFault, drive_flags};

use crate::backend::BackendError;

macro_rules! telemetry {
    ($($name:ident: $doc:literal,)*) => {
        /// Shared counters, written by the control thread only.
        #[derive(Debug, Default)]
        pub struct Telemetry {
            $(#[doc = $doc] pub $name: AtomicU64,)*
        }

        /// A copy of the counters at one moment.
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct Snapshot {
            $(#[doc = $doc] pub $name: u64,)*
        }

        impl Telemetry {
            /// Reads every counter.
            pub fn snapshot(&self) -> Snapshot {
                Snapshot { $($name: self.$name.load(Relaxed),)* }
            }
        }
    };
}

telemetry! {
    cycles: "Control cycles run.",
    skipped_cycles: "Cycles skipped because one overran its period (wall clock).",
    accepted: "Velocity commands accepted.",
    rejected_not_finite: "Commands rejected as NaN or infinite.",
    rejected_stale: "Commands rejected as older than cmd_timeout.",
    rejected_future: "Commands rejected as stamped too far ahead.",
    rejected_out_of_order: "Commands rejected as not newer than the last accepted one.",
    ignored_while_estopped: "Valid commands dropped while the e-stop was latched.",
    watchdog_trips: "Transitions from a fresh command to none.",
    clock_steps_back: "Times the cycle clock stepped back.",
    estop_engagements: "Transitions to a latched e-stop.",
    flags: "drive_flags of the last cycle.",
    backend_failures: "Failed back-end writes.",
    backend_error: "Back-end error of the last cycle (BackendError::to_code; 0 when it succeeded).",
    backend_last_error: "Most recent back-end error (BackendError::to_code).",
    ipc_errors: "Failed receives, publishes or lockstep acknowledgements.",
    heap_allocs_after_warmup: "Heap allocations of the control thread in cycles after warm-up.",
    worst_cycle_heap_allocs: "Most heap allocations in one cycle after warm-up.",
    pool_allocs: "Reserved-pool allocations of the control thread in cycles (bounded and reused).",
    worst_cycle_ns: "Longest cycle (receive, compute, send, publish) after warm-up [ns].",
    command_conflicts: "Times more than one live process published commands (transitions).",
    command_conflict: "1 while more than one live process publishes commands.",
    cmd_vel_publishers: "Live publishers of pgap/cmd_vel at the last check.",
    wheel_cmd_publishers: "Live publishers of pgap/wheel_cmd at the last check (sim back end).",
    ignored_while_conflicting: "Valid commands dropped during a command conflict.",
    feedback_samples: "Wheel feedback samples received from the back end.",
    feedback_late: "Feedback query sets not answered by the next cycle (serial back end).",
    feedback_missing: "Feedback query sets not answered within backend.odrive.feedback_timeout.",
    feedback_malformed: "Feedback answer lines that did not parse.",
    odometry_rejected_not_finite: "Wheel readings rejected as NaN or infinite.",
    odometry_rejected_out_of_order: "Wheel readings rejected as older than the last one.",
    odometry_rejected_implausible: "Wheel readings rejected as implying an implausible wheel speed.",
    odometry_published: "Odometry messages published on pgap/odom.",
    odometry_clock_steps: "Wheel readings stamped more than 1 s before the last (the clock stepped back), integrated.",
    odom_publishers: "Live publishers of pgap/odom at the last check (with odometry.publish).",
    odom_conflict: "1 while more than one live process publishes pgap/odom.",
    fault: "The latched motor fault (DriveFault code; 0: none).",
    fault_error_code: "The controller's error code at a controller-error fault.",
    fault_tracking_error: "The tracking error at a tracking-error fault (f64 bits) [rad/s].",
    ignored_while_faulted: "Valid commands dropped while a motor fault was latched.",
    feedback_not_finite: "Wheel feedback samples with a NaN or infinite speed (no feedback to the fault monitor).",
}

/// The reporter thread; stops when dropped.
pub struct Reporter {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Reporter {
    /// Starts logging changes of `telemetry` once per second.
    pub fn start(telemetry: Arc<Telemetry>) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let handle = std::thread::Builder::new().name("shim-report".into()).spawn({
            let stop = Arc::clone(&stop);
            move || {
                let mut prev = telemetry.snapshot();
                let mut ticks = 0u32;
                while !stop.load(Relaxed) {
                    // Parked rather than asleep, so that a stopping shim wakes it at once instead
                    // of waiting out the tenth of a second (the exit of every simulated run).
                    std::thread::park_timeout(Duration::from_millis(100));
                    ticks += 1;
                    if ticks.is_multiple_of(10) {
                        let now = telemetry.snapshot();
                        report_changes(&prev, &now);
                        prev = now;
                    }
                }
                report_changes(&prev, &telemetry.snapshot());
            }
        })?;
        Ok(Self { stop, handle: Some(handle) })
    }
}

impl Drop for Reporter {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// Logs what changed between two snapshots (one second apart).
pub fn report_changes(prev: &Snapshot, now: &Snapshot) {
    let d = |a: u64, b: u64| b.saturating_sub(a);
    let rejected =
        |s: &Snapshot| s.rejected_not_finite + s.rejected_stale + s.rejected_future + s.rejected_out_of_order;
    if rejected(now) > rejected(prev) {
        tracing::warn!(
            not_finite = d(prev.rejected_not_finite, now.rejected_not_finite),
            stale = d(prev.rejected_stale, now.rejected_stale),
            future = d(prev.rejected_future, now.rejected_future),
            out_of_order = d(prev.rejected_out_of_order, now.rejected_out_of_order),
            total = rejected(now),
            "rejected velocity commands"
        );
    }
    if now.fault != 0 && prev.fault == 0 {
        let cause = DriveFault::from_code(now.fault as u32).unwrap_or(DriveFault::None);
        tracing::error!(
            fault = cause.name(),
            controller_error = format_args!("{:#x}", now.fault_error_code),
            tracking_error_rad_s = f64::from_bits(now.fault_tracking_error),
            "motor fault: wheels stopped, latched until driver-shim restarts (faults.* in the configuration)"
        );
    }
    let latched = |s: &Snapshot| s.flags & u64::from(drive_flags::ESTOP_LATCHED) != 0;
    if now.estop_engagements > prev.estop_engagements || (latched(now) && !latched(prev)) {
        tracing::warn!(engagements = now.estop_engagements, "e-stop engaged: wheels stopped, latched until released");
    } else if latched(prev) && !latched(now) {
        tracing::info!("e-stop released; waiting for a fresh velocity command");
    }
    if now.command_conflicts > prev.command_conflicts || (now.command_conflict == 1 && prev.command_conflict == 0) {
        tracing::error!(
            cmd_vel_publishers = now.cmd_vel_publishers,
            wheel_cmd_publishers = now.wheel_cmd_publishers,
            conflicts = now.command_conflicts,
            "more than one live process publishes the drive commands (a second planner or driver-shim?): \
             stopping the base and ignoring every command until one publisher is left"
        );
    } else if now.command_conflict == 0 && prev.command_conflict == 1 {
        tracing::warn!(
            ignored = now.ignored_while_conflicting,
            "one publisher of the drive commands again; waiting for a fresh velocity command"
        );
    }
    let odom_rejected = |s: &Snapshot| {
        s.odometry_rejected_not_finite + s.odometry_rejected_out_of_order + s.odometry_rejected_implausible
    };
    if odom_rejected(now) > odom_rejected(prev) {
        tracing::warn!(
            not_finite = d(prev.odometry_rejected_not_finite, now.odometry_rejected_not_finite),
            out_of_order = d(prev.odometry_rejected_out_of_order, now.odometry_rejected_out_of_order),
            implausible = d(prev.odometry_rejected_implausible, now.odometry_rejected_implausible),
            total = odom_rejected(now),
            "rejected wheel readings (not integrated into the odometry)"
        );
    }
    if now.feedback_missing > prev.feedback_missing || now.feedback_malformed > prev.feedback_malformed {
        tracing::warn!(
            missing = d(prev.feedback_missing, now.feedback_missing),
            malformed = d(prev.feedback_malformed, now.feedback_malformed),
            late = d(prev.feedback_late, now.feedback_late),
            total_missing = now.feedback_missing,
            "motor controller feedback missing or malformed"
        );
    }
    if now.odom_conflict == 1 && prev.odom_conflict == 0 {
        tracing::error!(
            topic = interfaces::topics::ODOM.name,
            publishers = now.odom_publishers,
            "more than one live process publishes pgap/odom (the simulator, the base or a second driver-shim?): \
             the planner sees two odometries; only one process may publish it"
        );
    } else if now.odom_conflict == 0 && prev.odom_conflict == 1 {
        tracing::info!(topic = interfaces::topics::ODOM.name, "one publisher of pgap/odom again");
    }
    if now.watchdog_trips > prev.watchdog_trips {
        tracing::warn!(
            trips = now.watchdog_trips,
            "no fresh velocity command within watchdog.cmd_timeout: braking to a stop"
        );
    }
    let tripped = |s: &Snapshot| s.flags & u64::from(drive_flags::WATCHDOG_TRIPPED) != 0;
    if tripped(prev) && !tripped(now) && prev.cycles > 0 {
        tracing::info!("fresh velocity commands: driving");
    }
    if now.backend_failures > prev.backend_failures {
        let error = BackendError::from_code(now.backend_last_error);
        tracing::warn!(
            failures = d(prev.backend_failures, now.backend_failures),
            total = now.backend_failures,
            last_error = %error.map_or_else(|| "none".to_owned(), |e| e.to_string()),
            "motor back end failures"
        );
    } else if prev.backend_error != 0 && now.backend_error == 0 && now.cycles > prev.cycles {
        tracing::info!("motor back end recovered");
    }
    if now.ipc_errors > prev.ipc_errors {
        tracing::warn!(
            errors = d(prev.ipc_errors, now.ipc_errors),
            total = now.ipc_errors,
            "IPC errors in the control cycle"
        );
    }
    if now.odometry_clock_steps > prev.odometry_clock_steps {
        tracing::warn!(
            total = now.odometry_clock_steps,
            "the wheel readings' clock stepped back: integrated on, the odometry's stamps follow it"
        );
    }
    if now.clock_steps_back > prev.clock_steps_back {
        tracing::warn!(total = now.clock_steps_back, "the cycle clock stepped back; command ordering restarted");
    }
    if now.skipped_cycles > prev.skipped_cycles {
        tracing::warn!(skipped = d(prev.skipped_cycles, now.skipped_cycles), "control cycles overran their period");
    }
    if now.heap_allocs_after_warmup > prev.heap_allocs_after_warmup {
        tracing::warn!(
            allocations = d(prev.heap_allocs_after_warmup, now.heap_allocs_after_warmup),
            worst_cycle = now.worst_cycle_heap_allocs,
            "heap allocations in the control cycle after warm-up"
        );
    }
}
