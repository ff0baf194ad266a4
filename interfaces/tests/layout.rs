//! The shared-memory contract: sizes, alignments and field offsets of every message are pinned
//! here, checked against the C header `include/pgap_messages.h` by compiling it, and every
//! message survives a postcard round trip.

use core::mem::{align_of, offset_of, size_of};
use std::fmt::Write as _;
use std::path::Path;

use interfaces::msg::*;

/// (C type, Rust size, Rust align, [(field, offset)]) for one message.
struct Layout {
    c_name: &'static str,
    size: usize,
    align: usize,
    fields: Vec<(&'static str, usize, usize)>,
}

fn field_size<T, F>(_: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

macro_rules! layout {
    ($t:ty, $c:literal, [$($f:ident),* $(,)?]) => {
        Layout {
            c_name: $c,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$((stringify!($f), offset_of!($t, $f), field_size(|m: &$t| &m.$f))),*],
        }
    };
}

fn layouts() -> Vec<Layout> {
    vec![
        layout!(Pose2D, "pgap_Pose2D", [x, y, yaw]),
        layout!(Twist2D, "pgap_Twist2D", [v_x, v_y, omega]),
        layout!(
            LaserScan,
            "pgap_LaserScan",
            [
                stamp_ns,
                seq,
                mount_x,
                mount_y,
                mount_yaw,
                angle_min,
                angle_increment,
                range_min,
                range_max,
                beam_count,
                ranges
            ]
        ),
        layout!(Odometry, "pgap_Odometry", [stamp_ns, seq, pose, twist]),
        layout!(VelocityCommand, "pgap_VelocityCommand", [stamp_ns, seq, v_x, v_y, omega]),
        layout!(WheelCommand, "pgap_WheelCommand", [stamp_ns, seq, left_rad_s, right_rad_s]),
        layout!(
            WheelState,
            "pgap_WheelState",
            [
                stamp_ns,
                seq,
                left_position_rad,
                left_velocity_rad_s,
                right_position_rad,
                right_velocity_rad_s,
                error,
                _reserved
            ]
        ),
        layout!(NavGoal, "pgap_NavGoal", [stamp_ns, goal_id, x, y, yaw, tolerance, command, frame]),
        layout!(
            PlannerStatus,
            "pgap_PlannerStatus",
            [
                stamp_ns,
                cycle,
                goal_id,
                state,
                reason,
                compute_ns,
                worst_compute_ns,
                deadline_overruns,
                cycle_heap_allocs,
                gaps,
                heap_allocs_after_warmup,
                trajectories_evaluated,
                trajectories_feasible,
                rejected_scans,
                rejected_odometry,
                rejected_goals,
                invalid_beams,
                replans,
                distance_to_goal,
                candidate,
                candidate_flags,
                cycle_pool_allocs,
                cycle_loans,
                scan_age_ns,
                odom_age_ns
            ]
        ),
        layout!(SimClock, "pgap_SimClock", [stamp_ns, tick, step_ns]),
        layout!(SimAck, "pgap_SimAck", [stamp_ns, tick, next_due_ns, participant, _reserved]),
        layout!(Localization, "pgap_Localization", [stamp_ns, seq, map_from_odom, quality, flags]),
        layout!(TrajectoryPose, "pgap_TrajectoryPose", [x, y, yaw]),
        layout!(Trajectory, "pgap_Trajectory", [stamp_ns, goal_id, score, pose_count, poses]),
        layout!(
            DriveState,
            "pgap_DriveState",
            [
                stamp_ns,
                cycle,
                left_rad_s,
                right_rad_s,
                v_x,
                omega,
                flags,
                fault,
                rejected_commands,
                backend_failures,
                command_age_ns
            ]
        ),
        layout!(EmergencyStop, "pgap_EmergencyStop", [stamp_ns, engage, source]),
        layout!(
            GapEntry,
            "pgap_GapEntry",
            [right_x, right_y, left_x, left_y, goal_x, goal_y, origin_x, origin_y, score, flags]
        ),
        layout!(Gaps, "pgap_Gaps", [stamp_ns, goal_id, cycle, pose, chosen, candidate, raw_gaps, gap_count, gaps]),
        layout!(PathPoint, "pgap_PathPoint", [x, y]),
        layout!(GlobalPath, "pgap_GlobalPath", [stamp_ns, goal_id, length_m, point_count, points]),
    ]
}

#[test]
fn message_sizes_and_alignments_are_the_documented_contract() {
    let expected: &[(&str, usize, usize)] = &[
        ("pgap_Pose2D", 24, 8),
        ("pgap_Twist2D", 24, 8),
        ("pgap_LaserScan", 15_408, 8),
        ("pgap_Odometry", 64, 8),
        ("pgap_VelocityCommand", 40, 8),
        ("pgap_WheelCommand", 32, 8),
        ("pgap_WheelState", 56, 8),
        ("pgap_NavGoal", 56, 8),
        ("pgap_PlannerStatus", 152, 8),
        ("pgap_SimClock", 24, 8),
        ("pgap_SimAck", 32, 8),
        ("pgap_Localization", 48, 8),
        ("pgap_TrajectoryPose", 12, 4),
        ("pgap_Trajectory", 1_560, 8),
        ("pgap_DriveState", 80, 8),
        ("pgap_EmergencyStop", 16, 8),
        ("pgap_GapEntry", 40, 4),
        ("pgap_Gaps", 2_624, 8),
        ("pgap_PathPoint", 8, 4),
        ("pgap_GlobalPath", 8_216, 8),
    ];
    let layouts = layouts();
    assert_eq!(layouts.len(), expected.len());
    for (l, (name, size, align)) in layouts.iter().zip(expected) {
        assert_eq!(l.c_name, *name);
        assert_eq!((l.size, l.align), (*size, *align), "{name}: size, align");
    }
    assert_eq!(offset_of!(LaserScan, ranges), 48);
    // v3 appended its fields: every v2 offset is unchanged.
    assert_eq!(offset_of!(PlannerStatus, candidate_flags), 124);
    assert_eq!(offset_of!(PlannerStatus, cycle_pool_allocs), 128);
    assert_eq!(offset_of!(PlannerStatus, scan_age_ns), 136);
    assert_eq!(MAX_BEAMS, 3840);
    // NavGoal.frame took the place of v1's `_reserved`: the layout is unchanged.
    assert_eq!(offset_of!(NavGoal, frame), 52);
}

#[test]
fn no_message_has_implicit_padding() {
    for l in layouts() {
        // Fields are listed in declaration order: each must start where the previous one ends,
        // and the last must end at the end of the struct.
        let mut end = 0;
        for (name, offset, size) in &l.fields {
            assert_eq!(*offset, end, "{}.{name} is preceded by padding", l.c_name);
            end = offset + size;
        }
        assert_eq!(end, l.size, "{} has trailing padding", l.c_name);
    }
}

#[test]
fn c_header_matches_the_rust_layout() {
    let header = Path::new(env!("CARGO_MANIFEST_DIR")).join("include/pgap_messages.h");
    let mut c = format!("#include \"{}\"\n#include <stddef.h>\n", header.display());
    for l in layouts() {
        let _ = writeln!(c, "_Static_assert(sizeof({0}) == {1}, \"size of {0}\");", l.c_name, l.size);
        let _ = writeln!(c, "_Static_assert(_Alignof({0}) == {1}, \"align of {0}\");", l.c_name, l.align);
        for (f, off, _) in &l.fields {
            let _ = writeln!(c, "_Static_assert(offsetof({0}, {1}) == {2}, \"offset of {0}.{1}\");", l.c_name, f, off);
        }
    }
    // String constants are compared at run time by the compiled check program.
    c.push_str("#include <string.h>\nint main(void) {\n    int bad = 0;\n");
    // Every topic of the table: its service name and its message's type name, so that a new
    // topic cannot be missing from the header.
    for t in interfaces::topics::TopicId::ALL {
        let _ = writeln!(c, "    bad |= strcmp({}, \"{}\") != 0;", c_topic_macro(t.name()), t.name());
        let _ = writeln!(c, "    bad |= strcmp({}, \"{}\") != 0;", c_type_name_macro(t.type_name()), t.type_name());
    }
    for (name, value) in [
        ("PGAP_MAX_BEAMS", MAX_BEAMS as u32),
        ("PGAP_MAX_TRAJECTORY_POSES", MAX_TRAJECTORY_POSES as u32),
        ("PGAP_MAX_GAPS", MAX_GAPS as u32),
        ("PGAP_MAX_GLOBAL_PATH_POINTS", MAX_GLOBAL_PATH_POINTS as u32),
        ("PGAP_GAP_RADIAL", gap_flags::RADIAL),
        ("PGAP_GAP_CONVERTED", gap_flags::CONVERTED),
        ("PGAP_GAP_CLOSED", gap_flags::CLOSED),
        ("PGAP_GAP_EXTENDED", gap_flags::EXTENDED),
        ("PGAP_GAP_DIRECT", gap_flags::DIRECT),
        ("PGAP_GAP_FEASIBLE", gap_flags::FEASIBLE),
        ("PGAP_GAP_CHOSEN", gap_flags::CHOSEN),
        ("PGAP_GAP_DIRECT_GOAL_CANDIDATE", gap_flags::DIRECT_GOAL_CANDIDATE),
        ("PGAP_NO_GAP_CHOSEN", NO_GAP_CHOSEN),
        ("PGAP_GOAL_CANCEL", GoalCommand::Cancel.code()),
        ("PGAP_STATE_ABORTED", PlannerState::Aborted.code()),
        ("PGAP_STATE_FAULT", PlannerState::Fault.code()),
        ("PGAP_REASON_ODOMETRY_STALE", StatusReason::OdometryStale.code()),
        ("PGAP_REASON_DRIVE_FAULT", StatusReason::DriveFault.code()),
        ("PGAP_REASON_NO_LOCALIZATION", StatusReason::NoLocalization.code()),
        ("PGAP_FRAME_ODOM", GoalFrame::Odom.code()),
        ("PGAP_FRAME_MAP", GoalFrame::Map.code()),
        ("PGAP_LOCALIZATION_REINITIALISED", localization_flags::REINITIALISED),
        ("PGAP_DRIVE_FAULT_NONE", DriveFault::None.code()),
        ("PGAP_DRIVE_FAULT_CONTROLLER_ERROR", DriveFault::ControllerError.code()),
        ("PGAP_DRIVE_FAULT_TRACKING_ERROR", DriveFault::TrackingError.code()),
        ("PGAP_DRIVE_FAULT_FEEDBACK_LOST", DriveFault::FeedbackLost.code()),
        ("PGAP_DRIVE_FAULT", drive_flags::FAULT),
        ("PGAP_CANDIDATE_NOT_PLANNED", Candidate::NotPlanned.code()),
        ("PGAP_CANDIDATE_GAP", Candidate::Gap.code()),
        ("PGAP_CANDIDATE_DIRECT_GOAL", Candidate::DirectGoal.code()),
        ("PGAP_CANDIDATE_KEPT", Candidate::Kept.code()),
        ("PGAP_CANDIDATE_NONE", Candidate::NoneFeasible.code()),
        ("PGAP_CANDIDATE_SAMPLED", Candidate::Sampled.code()),
        ("PGAP_CANDIDATE_RELAXED", candidate_flags::RELAXED),
        ("PGAP_CANDIDATE_LOOK_AROUND", candidate_flags::LOOK_AROUND),
        ("PGAP_CANDIDATE_DIRECT_GOAL_TRAJECTORY", candidate_flags::DIRECT_GOAL_TRAJECTORY),
        ("PGAP_DRIVE_BACKEND_FAULT", drive_flags::BACKEND_FAULT),
        ("PGAP_DRIVE_COMMAND_CONFLICT", drive_flags::COMMAND_CONFLICT),
    ] {
        let _ = writeln!(c, "    bad |= {name} != {value}u;");
    }
    c.push_str("    return bad;\n}\n");
    let dir = std::env::temp_dir().join(format!("pgap-layout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("check.c");
    let exe = dir.join("check");
    std::fs::write(&src, &c).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let out = std::process::Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .unwrap_or_else(|e| panic!("the C compiler '{cc}' is needed for this test: {e}"));
    assert!(out.status.success(), "C header disagrees with Rust:\n{}", String::from_utf8_lossy(&out.stderr));
    let status = std::process::Command::new(&exe).status().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(status.success(), "a name or constant of the C header differs from Rust");
}

/// The header's macro of a topic name: `pgap/sim/clock` is `PGAP_TOPIC_SIM_CLOCK`.
fn c_topic_macro(name: &str) -> String {
    format!("PGAP_TOPIC_{}", name.trim_start_matches("pgap/").replace('/', "_").to_uppercase())
}

/// The header's macro of a type name: `pgap::LaserScan.v1` is `PGAP_LASER_SCAN_TYPE_NAME`.
fn c_type_name_macro(type_name: &str) -> String {
    let base = type_name.trim_start_matches("pgap::").split('.').next().unwrap_or_default();
    let mut snake = String::new();
    for (i, ch) in base.chars().enumerate() {
        if ch.is_uppercase() && i > 0 {
            snake.push('_');
        }
        snake.push(ch.to_ascii_uppercase());
    }
    format!("PGAP_{snake}_TYPE_NAME")
}

fn round_trip<T: Message + PartialEq>(msg: T) {
    let bytes = postcard::to_allocvec(&msg).unwrap();
    let back: T = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(back, msg, "{}", T::TYPE_NAME);
}

#[test]
fn every_message_survives_a_postcard_round_trip() {
    let mut scan = LaserScan {
        stamp_ns: 1_700_000_000_123_456_789,
        seq: 42,
        mount_x: 0.1,
        mount_y: -0.02,
        mount_yaw: 0.05,
        angle_min: -core::f32::consts::PI,
        angle_increment: core::f32::consts::TAU / MAX_BEAMS as f32,
        range_min: 0.05,
        range_max: 5.0,
        beam_count: MAX_BEAMS as u32,
        ..LaserScan::EMPTY
    };
    for (i, r) in scan.ranges.iter_mut().enumerate() {
        *r = 0.1 + (i % 50) as f32 * 0.1;
    }
    round_trip(scan);
    let odom = Odometry {
        stamp_ns: 5,
        seq: 6,
        pose: Pose2D { x: 1.5, y: -2.0, yaw: 3.0 },
        twist: Twist2D { v_x: 0.4, v_y: 0.0, omega: -0.3 },
    };
    round_trip(odom);
    round_trip(VelocityCommand { stamp_ns: 1, seq: 2, v_x: 0.5, v_y: 0.1, omega: -1.0 });
    round_trip(WheelCommand { stamp_ns: 3, seq: 4, left_rad_s: 5.5, right_rad_s: -5.5 });
    round_trip(WheelState {
        stamp_ns: 3,
        seq: 4,
        left_position_rad: 12.5,
        left_velocity_rad_s: 5.5,
        right_position_rad: -3.25,
        right_velocity_rad_s: -5.5,
        error: 2,
        _reserved: 0,
    });
    round_trip(NavGoal { stamp_ns: 9, goal_id: 7, x: 8.0, y: 4.6, yaw: 0.0, tolerance: 0.5, command: 0, frame: 0 });
    round_trip(NavGoal { command: GoalCommand::Cancel.code(), ..Default::default() });
    round_trip(NavGoal { goal_id: 8, x: 1.0, frame: GoalFrame::Map.code(), ..Default::default() });
    round_trip(Localization {
        stamp_ns: 21,
        seq: 3,
        map_from_odom: Pose2D { x: 0.25, y: -0.5, yaw: 0.02 },
        quality: 0.9,
        flags: localization_flags::REINITIALISED,
    });
    round_trip(PlannerStatus {
        stamp_ns: 10,
        cycle: 11,
        goal_id: 7,
        state: PlannerState::Navigating.code(),
        reason: StatusReason::None.code(),
        compute_ns: 250_000,
        worst_compute_ns: 400_000,
        deadline_overruns: 1,
        gaps: 4,
        trajectories_evaluated: 4,
        trajectories_feasible: 3,
        distance_to_goal: 12.5,
        candidate: Candidate::DirectGoal.code(),
        candidate_flags: candidate_flags::RELAXED,
        cycle_pool_allocs: 3,
        cycle_loans: 3,
        scan_age_ns: 1_200_000,
        odom_age_ns: u64::MAX,
        ..Default::default()
    });
    round_trip(SimClock { stamp_ns: 10_000_000, tick: 1, step_ns: 10_000_000 });
    round_trip(SimAck { stamp_ns: 20_000_000, tick: 2, next_due_ns: 50_000_000, participant: 1, _reserved: 0 });
    let mut traj = Trajectory { stamp_ns: 12, goal_id: 7, score: -3.5, pose_count: 3, ..Trajectory::EMPTY };
    traj.poses[2] = TrajectoryPose { x: 1.0, y: 2.0, yaw: 0.5 };
    round_trip(traj);
    round_trip(DriveState {
        stamp_ns: 13,
        cycle: 14,
        left_rad_s: 1.0,
        right_rad_s: 2.0,
        v_x: 0.1,
        omega: 0.2,
        flags: drive_flags::LIMITING | drive_flags::ESTOP_LATCHED | drive_flags::FAULT,
        fault: DriveFault::TrackingError.code(),
        rejected_commands: 3,
        command_age_ns: u64::MAX,
        ..Default::default()
    });
    round_trip(EmergencyStop { stamp_ns: 15, engage: 1, source: 2 });
    let mut gaps = Gaps {
        stamp_ns: 16,
        goal_id: 7,
        cycle: 17,
        pose: Pose2D { x: 1.0, y: -2.0, yaw: 0.5 },
        chosen: 1,
        candidate: Candidate::Gap.code(),
        raw_gaps: 5,
        gap_count: 2,
        ..Gaps::EMPTY
    };
    gaps.gaps[1] = GapEntry {
        right_x: 1.0,
        right_y: -0.5,
        left_x: 1.2,
        left_y: 0.6,
        goal_x: 1.5,
        goal_y: 0.1,
        score: -2.5,
        flags: gap_flags::RADIAL | gap_flags::FEASIBLE | gap_flags::CHOSEN,
        ..GapEntry::default()
    };
    round_trip(gaps);
    let mut path = GlobalPath { stamp_ns: 18, goal_id: 7, ..GlobalPath::EMPTY };
    path.set_path(&[(0.0, 0.0), (1.0, 0.0), (1.0, 2.0)]);
    round_trip(path);
}

#[test]
fn an_old_json_goal_with_reserved_reads_as_an_odom_frame_goal() {
    let old = r#"{"stamp_ns":0,"goal_id":1,"x":1.0,"y":0.0,"yaw":0.0,"tolerance":0.5,"command":0,"_reserved":0}"#;
    let g: NavGoal = serde_json::from_str(old).unwrap();
    assert_eq!((g.goal_id, g.frame), (1, GoalFrame::Odom.code()));
    let without: NavGoal =
        serde_json::from_str(r#"{"stamp_ns":0,"goal_id":2,"x":1.0,"y":0.0,"yaw":0.0,"tolerance":0.5,"command":0}"#)
            .unwrap();
    assert_eq!(without.frame, 0);
}

#[test]
fn a_scan_is_serialised_compactly_and_oversized_counts_stay_bounded() {
    let mut scan = LaserScan { beam_count: 640, ..LaserScan::EMPTY };
    scan.ranges[..640].fill(1.0);
    let bytes = postcard::to_allocvec(&scan).unwrap();
    assert!(bytes.len() < 640 * 4 + 64, "only the valid beams are written: {}", bytes.len());
    // A malformed count survives recording as it was, without writing past the capacity.
    let bad = LaserScan { beam_count: u32::MAX, ..LaserScan::EMPTY };
    let back: LaserScan = postcard::from_bytes(&postcard::to_allocvec(&bad).unwrap()).unwrap();
    assert_eq!(back.beam_count, u32::MAX);
}
