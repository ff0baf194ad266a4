//! Motor faults end to end: a controller error, a wheel that does not follow its command, and
//! lost feedback each stop the base, latch the cause in `pgap/drive_state` and make the planner
//! report it. Once with the simulator (`[wheel_feedback] fault` injects the fault; sim-feeder
//! runs planner-service and driver-shim in lockstep), once with an ODrive emulated on a
//! pseudo-terminal.

use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::log::{LogMessage, LogReader};
use interfaces::msg::{
    DriveFault, DriveState, PlannerState, PlannerStatus, StatusReason, VelocityCommand, drive_flags,
};
use interfaces::{Ipc, topics};
use pgap_tests::TestDomain;
use pgap_tests::odrive::{Misbehaviour, Odrive, Pty};
use pgap_tests::sim::{Scratch, write_world};

use sim_feeder::sim::SIM_START_NS;

fn faulted(d: &DriveState) -> bool {
    d.flags & drive_flags::FAULT != 0
}

/// One lockstep run of the real stack on the open path of the test room, with `fault` injected
/// into the simulated wheel states at 1.5 s.
fn sim_run(fault: &str, expected: DriveFault) {
    let dir = Scratch::new(fault);
    let csv = write_world(&dir.0);
    let td = TestDomain::new("shflt");
    let (out, log) = (dir.0.join("out"), dir.0.join("run.pgaplog"));
    let o = td
        .command("sim-feeder")
        .args(["run", "--family", "room", "--seed", "0", "--robot", "diff-drive", "--timeout", "4"])
        .args(["--set", &format!("wheel_feedback.fault=\"{fault}\""), "--set", "wheel_feedback.fault_at_s=1.5"])
        .arg("--scenarios")
        .arg(&csv)
        .arg("--out")
        .arg(&out)
        .arg("--record")
        .arg(&log)
        .output()
        .unwrap();
    let text = std::fs::read_to_string(out.join("result.json"))
        .unwrap_or_else(|e| panic!("{fault}: no result.json ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    let r: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(r["outcome"], "timeout", "{fault}: {r}");
    assert_eq!(r["planner_state"], "fault", "{fault}: {r}");
    assert_eq!(r["planner_reason"], "drive_fault", "{fault}: {r}");

    let frames: Vec<_> = LogReader::open(&log).unwrap().map(Result::unwrap).collect();
    let drive: Vec<DriveState> = frames
        .iter()
        .filter_map(|f| match f.message {
            LogMessage::DriveState(d) => Some(d),
            _ => None,
        })
        .collect();
    let first = drive.iter().find(|d| faulted(d)).unwrap_or_else(|| panic!("{fault}: no fault in the drive states"));
    assert_eq!(DriveFault::from_code(first.fault), Some(expected), "{fault}: {first:?}");
    let tripped_s = (first.stamp_ns - SIM_START_NS) as f64 * 1e-9;
    // At once, after feedback_timeout_s (0.25 s) or after tracking_time_s (1 s).
    assert!((1.5..2.8).contains(&tripped_s), "{fault}: tripped at {tripped_s} s");
    // Driving before; from the trip on the wheels are commanded zero at once, latched to the end.
    assert!(drive.iter().any(|d| !faulted(d) && d.left_rad_s.abs() > 3.0), "{fault}: the base drove before");
    let after: Vec<&DriveState> = drive.iter().filter(|d| d.stamp_ns >= first.stamp_ns).collect();
    assert!(after.iter().all(|d| faulted(d) && d.fault == first.fault), "{fault}: latched");
    assert!(after.iter().all(|d| d.left_rad_s == 0.0 && d.right_rad_s == 0.0), "{fault}: zero at once");
    let wheels_after = frames.iter().filter_map(|f| match f.message {
        LogMessage::WheelCmd(w) if w.stamp_ns >= first.stamp_ns => Some(w),
        _ => None,
    });
    assert!(
        wheels_after.clone().count() > 100 && wheels_after.clone().all(|w| w.left_rad_s == 0.0 && w.right_rad_s == 0.0)
    );
    // The planner reports it from the cycle of the trip on and commands zero.
    let statuses: Vec<PlannerStatus> = frames
        .iter()
        .filter_map(|f| match f.message {
            LogMessage::PlannerStatus(s) if s.stamp_ns >= first.stamp_ns => Some(s),
            _ => None,
        })
        .collect();
    assert!(!statuses.is_empty());
    assert!(
        statuses.iter().all(|s| s.planner_state() == Some(PlannerState::Fault)
            && StatusReason::from_code(s.reason) == Some(StatusReason::DriveFault)),
        "{fault}: {:?}",
        statuses.first()
    );
    let cmds_after = frames.iter().filter_map(|f| match f.message {
        LogMessage::CmdVel(c) if c.stamp_ns >= first.stamp_ns => Some(c),
        _ => None,
    });
    assert!(cmds_after.clone().count() > 10 && cmds_after.clone().all(|c| c.v_x == 0.0 && c.omega == 0.0));
}

#[test]
fn with_the_simulator_a_controller_error_stops_the_base_and_the_planner_reports_it() {
    sim_run("controller-error", DriveFault::ControllerError);
}

#[test]
fn with_the_simulator_a_stalled_wheel_is_a_tracking_error() {
    sim_run("stall-left", DriveFault::TrackingError);
}

#[test]
fn with_the_simulator_lost_wheel_feedback_stops_the_base() {
    sim_run("lost", DriveFault::FeedbackLost);
}

/// The shim on an emulated ODrive, driven forward by this test until the emulator misbehaves
/// (from 1 s on); then planner-service joins and must report the latched fault.
fn odrive_run(misbehaviour: Misbehaviour, expected: DriveFault) {
    let mut td = TestDomain::new("shfltod");
    let ipc = Ipc::open(td.domain(), "odrive-faults").unwrap();
    let drive = ipc.subscriber(&topics::DRIVE_STATE).unwrap();
    let mut commands = Some(ipc.publisher(&topics::CMD_VEL).unwrap());
    let pty = Pty::open();
    let device = format!("backend.odrive.device=\"{}\"", pty.slave_path);
    td.spawn(td.command("driver-shim").args(["--set", "backend.kind=\"odrive\"", "--set", &device]));
    let mut emu = Odrive::new(misbehaviour, 1.0);
    let mut states: Vec<DriveState> = Vec::new();
    let mut seq = 0;
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end && !states.iter().any(faulted) {
        emu.serve(&pty);
        if let Some(c) = &commands {
            seq += 1;
            c.publish(&VelocityCommand { stamp_ns: wall_now_ns(), seq, v_x: 0.3, v_y: 0.0, omega: 0.0 }).unwrap();
        }
        drive.drain(|d| states.push(*d)).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let tripped = *states.iter().find(|d| faulted(d)).unwrap_or_else(|| panic!("{misbehaviour:?}: no fault"));
    assert!(emu.faulty(), "{misbehaviour:?}: no fault before the misbehaviour: {tripped:?}");
    assert!(states.iter().any(|d| !faulted(d) && d.left_rad_s > 5.0), "{misbehaviour:?}: drove before");
    assert_eq!(DriveFault::from_code(tripped.fault), Some(expected), "{misbehaviour:?}: {tripped:?}");
    assert_eq!((tripped.left_rad_s, tripped.right_rad_s), (0.0, 0.0), "zero at once");
    // Latched while commands keep coming; the ODrive is told zero.
    emu.setpoints_after_fault.clear();
    let settle = Instant::now() + Duration::from_millis(300);
    while Instant::now() < settle {
        emu.serve(&pty);
        seq += 1;
        let cmd = VelocityCommand { stamp_ns: wall_now_ns(), seq, v_x: 0.3, v_y: 0.0, omega: 0.0 };
        commands.as_ref().unwrap().publish(&cmd).unwrap();
        drive.drain(|d| states.push(*d)).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    let last = *states.last().unwrap();
    assert!(faulted(&last) && last.fault == tripped.fault && last.left_rad_s == 0.0, "{last:?}");
    assert!(emu.setpoints_after_fault.len() > 10, "setpoints still sent");
    assert!(emu.setpoints_after_fault.iter().all(|(_, v)| *v == 0.0), "{:?}", emu.setpoints_after_fault);
    // The planner, started now (one command publisher), reports it and commands zero.
    drop(commands.take());
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    let cmd_vel = ipc.subscriber(&topics::CMD_VEL).unwrap();
    td.spawn(td.command("planner-service").args(["--set", "rate_hz=20"]));
    let (mut reported, mut last_cmd) = (None, None);
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end && reported.is_none() {
        emu.serve(&pty);
        status
            .drain(|s| {
                if StatusReason::from_code(s.reason) == Some(StatusReason::DriveFault) {
                    reported = Some(*s);
                }
            })
            .unwrap();
        cmd_vel.drain(|c| last_cmd = Some(*c)).unwrap();
        std::thread::sleep(Duration::from_millis(5));
    }
    let s = reported.unwrap_or_else(|| panic!("{misbehaviour:?}: the planner did not report the drive fault"));
    assert_eq!(s.planner_state(), Some(PlannerState::Fault));
    assert!(last_cmd.is_none_or(|c| c.v_x == 0.0 && c.omega == 0.0), "{last_cmd:?}");
}

#[test]
fn on_an_odrive_an_axis_error_stops_the_base() {
    odrive_run(Misbehaviour::AxisError(0x40), DriveFault::ControllerError);
}

#[test]
fn on_an_odrive_a_motor_that_does_not_turn_is_a_tracking_error() {
    odrive_run(Misbehaviour::StallMotor0, DriveFault::TrackingError);
}

#[test]
fn on_an_odrive_that_stops_answering_the_feedback_is_lost() {
    odrive_run(Misbehaviour::Silent, DriveFault::FeedbackLost);
}
