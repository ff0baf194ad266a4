/*
 * pgap_messages.h: shared-memory message layouts of the Potential Gap stack, for drivers written
 * in C or C++ against iceoryx2's C/C++ bindings (iceoryx2 version 0.10.0 exactly).
 *
 * Every struct matches the Rust `#[repr(C)]` type of the same name in interfaces/src/msg.rs; the
 * test interfaces/tests/layout.rs compiles this header against the Rust sizes and offsets. Use
 * the PGAP_*_TYPE_NAME strings as the iceoryx2 payload type name, or services will not match.
 *
 * Units: SI (metres, radians, metres per second). Frames: REP-103 (x forward, y left, yaw
 * counter-clockwise). Times: nanoseconds on CLOCK_REALTIME (simulated time in lockstep runs).
 * Fields named _reserved must be zero.
 */
#ifndef PGAP_MESSAGES_H
#define PGAP_MESSAGES_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PGAP_MAX_BEAMS 3840u
#define PGAP_MAX_TRAJECTORY_POSES 128u
#define PGAP_MAX_GAPS 64u
#define PGAP_MAX_GLOBAL_PATH_POINTS 1024u

/* Topic (iceoryx2 service) names. */
#define PGAP_TOPIC_SCAN "pgap/scan"
#define PGAP_TOPIC_ODOM "pgap/odom"
#define PGAP_TOPIC_CMD_VEL "pgap/cmd_vel"
#define PGAP_TOPIC_WHEEL_CMD "pgap/wheel_cmd"
#define PGAP_TOPIC_WHEEL_STATE "pgap/wheel_state"
#define PGAP_TOPIC_GOAL "pgap/goal"
#define PGAP_TOPIC_PLANNER_STATUS "pgap/planner_status"
#define PGAP_TOPIC_TRAJECTORY "pgap/trajectory"
#define PGAP_TOPIC_DRIVE_STATE "pgap/drive_state"
#define PGAP_TOPIC_ESTOP "pgap/estop"
#define PGAP_TOPIC_SIM_CLOCK "pgap/sim/clock"
#define PGAP_TOPIC_SIM_CLOCK_LATE "pgap/sim/clock_late"
#define PGAP_TOPIC_SIM_ACK "pgap/sim/ack"
#define PGAP_TOPIC_GAPS "pgap/gaps"
#define PGAP_TOPIC_GLOBAL_PATH "pgap/global_path"
#define PGAP_TOPIC_LOCALIZATION "pgap/localization"

/* Versioned iceoryx2 payload type names. */
#define PGAP_LASER_SCAN_TYPE_NAME "pgap::LaserScan.v1"
#define PGAP_ODOMETRY_TYPE_NAME "pgap::Odometry.v1"
#define PGAP_VELOCITY_COMMAND_TYPE_NAME "pgap::VelocityCommand.v1"
#define PGAP_WHEEL_COMMAND_TYPE_NAME "pgap::WheelCommand.v1"
#define PGAP_WHEEL_STATE_TYPE_NAME "pgap::WheelState.v1"
#define PGAP_NAV_GOAL_TYPE_NAME "pgap::NavGoal.v1"
#define PGAP_PLANNER_STATUS_TYPE_NAME "pgap::PlannerStatus.v4"
#define PGAP_SIM_CLOCK_TYPE_NAME "pgap::SimClock.v1"
#define PGAP_SIM_ACK_TYPE_NAME "pgap::SimAck.v1"
#define PGAP_TRAJECTORY_TYPE_NAME "pgap::Trajectory.v1"
#define PGAP_DRIVE_STATE_TYPE_NAME "pgap::DriveState.v2"
#define PGAP_EMERGENCY_STOP_TYPE_NAME "pgap::EmergencyStop.v1"
#define PGAP_GAPS_TYPE_NAME "pgap::Gaps.v1"
#define PGAP_GLOBAL_PATH_TYPE_NAME "pgap::GlobalPath.v1"
#define PGAP_LOCALIZATION_TYPE_NAME "pgap::Localization.v1"

typedef struct pgap_Pose2D {
    double x;   /* [m] */
    double y;   /* [m] */
    double yaw; /* [rad] */
} pgap_Pose2D;

typedef struct pgap_Twist2D {
    double v_x;   /* [m/s] forward */
    double v_y;   /* [m/s] left */
    double omega; /* [rad/s] counter-clockwise */
} pgap_Twist2D;

/* pgap/scan. Beam i (i < beam_count) points at angle_min + i * angle_increment in the sensor
 * frame. Publish NaN or +inf for beams without a return; both are read as "no return". */
typedef struct pgap_LaserScan {
    uint64_t stamp_ns;       /* acquisition time [ns] */
    uint64_t seq;            /* +1 per scan */
    float mount_x;           /* sensor position on the base [m] */
    float mount_y;           /* [m] */
    float mount_yaw;         /* sensor heading on the base [rad] */
    float angle_min;         /* angle of beam 0 [rad] */
    float angle_increment;   /* > 0 [rad] */
    float range_min;         /* [m], >= 0 */
    float range_max;         /* [m], > range_min */
    uint32_t beam_count;     /* 1..PGAP_MAX_BEAMS */
    float ranges[PGAP_MAX_BEAMS]; /* [m] */
} pgap_LaserScan;

/* pgap/odom */
typedef struct pgap_Odometry {
    uint64_t stamp_ns;
    uint64_t seq;
    pgap_Pose2D pose;   /* base in the odom frame */
    pgap_Twist2D twist; /* base frame */
} pgap_Odometry;

/* pgap/cmd_vel */
typedef struct pgap_VelocityCommand {
    uint64_t stamp_ns;
    uint64_t seq;
    double v_x;   /* [m/s] */
    double v_y;   /* [m/s] */
    double omega; /* [rad/s] */
} pgap_VelocityCommand;

/* pgap/wheel_cmd */
typedef struct pgap_WheelCommand {
    uint64_t stamp_ns;
    uint64_t seq;
    double left_rad_s;  /* [rad/s], positive drives forward */
    double right_rad_s; /* [rad/s], positive drives forward */
} pgap_WheelCommand;

/* pgap/wheel_state: measured wheel feedback (encoders) */
typedef struct pgap_WheelState {
    uint64_t stamp_ns;            /* time of the measurement [ns] */
    uint64_t seq;                 /* +1 per message */
    double left_position_rad;     /* [rad] since start, positive forward, not wrapped */
    double left_velocity_rad_s;   /* [rad/s], positive drives forward */
    double right_position_rad;    /* [rad] */
    double right_velocity_rad_s;  /* [rad/s] */
    uint32_t error;               /* motor controller error code, 0: none */
    uint32_t _reserved;
} pgap_WheelState;

#define PGAP_GOAL_NAVIGATE 0u
#define PGAP_GOAL_CANCEL 1u

/* NavGoal.frame (REP-105) */
#define PGAP_FRAME_ODOM 0u /* as before frames existed: the field was _reserved (zero) */
#define PGAP_FRAME_MAP 1u  /* needs a localiser on pgap/localization */

/* pgap/goal */
typedef struct pgap_NavGoal {
    uint64_t stamp_ns;
    uint64_t goal_id;   /* non-zero for PGAP_GOAL_NAVIGATE; 0 cancels any goal */
    double x;           /* [m], in the frame `frame` names */
    double y;           /* [m], in the frame `frame` names */
    double yaw;         /* [rad], ignored by the planner */
    double tolerance;   /* [m], 0: planner default */
    uint32_t command;   /* PGAP_GOAL_* */
    uint32_t frame;     /* PGAP_FRAME_*; 0 (odom) for senders written before frames */
} pgap_NavGoal;

/* PlannerStatus.state */
#define PGAP_STATE_IDLE 0u
#define PGAP_STATE_NAVIGATING 1u
#define PGAP_STATE_GOAL_REACHED 2u
#define PGAP_STATE_BLOCKED 3u
#define PGAP_STATE_ABORTED 4u
#define PGAP_STATE_SENSOR_STALE 5u
#define PGAP_STATE_FAULT 6u

/* PlannerStatus.reason */
#define PGAP_REASON_NONE 0u
#define PGAP_REASON_NO_GLOBAL_PATH 1u
#define PGAP_REASON_NO_PROGRESS 2u
#define PGAP_REASON_NO_FEASIBLE_GAP 3u
#define PGAP_REASON_INVALID_GOAL 4u
#define PGAP_REASON_CANCELLED 5u
#define PGAP_REASON_PREEMPTED 6u
#define PGAP_REASON_SCAN_STALE 7u
#define PGAP_REASON_ODOMETRY_STALE 8u
#define PGAP_REASON_DRIVE_FAULT 9u /* the base latched a motor fault (pgap_DriveState.fault) */
#define PGAP_REASON_NO_LOCALIZATION 10u /* a map-frame goal without any pgap/localization */

/* PlannerStatus.candidate: what the local planner executed this cycle */
#define PGAP_CANDIDATE_NOT_PLANNED 0u   /* no local planning (no goal, reached, stale, aborted) */
#define PGAP_CANDIDATE_GAP 1u           /* a new trajectory through a gap */
#define PGAP_CANDIDATE_DIRECT_GOAL 2u   /* the straight way to a visible local goal */
#define PGAP_CANDIDATE_KEPT 3u          /* the executing trajectory, kept */
#define PGAP_CANDIDATE_NONE 4u          /* nothing feasible: stop or look-around turn */
#define PGAP_CANDIDATE_SAMPLED 5u       /* a velocity sample of the DWA baseline */

/* PlannerStatus.candidate_flags */
#define PGAP_CANDIDATE_RELAXED (1u << 0)     /* scored at the relaxed clearance */
#define PGAP_CANDIDATE_LOOK_AROUND (1u << 1) /* turning in place to look */
#define PGAP_CANDIDATE_DIRECT_GOAL_TRAJECTORY (1u << 2) /* executing (new or kept) a direct-goal trajectory */

/* pgap/planner_status (version 2: candidate, candidate_flags appended; version 3:
   cycle_pool_allocs, cycle_loans appended; version 4: scan_age_ns, odom_age_ns appended) */
typedef struct pgap_PlannerStatus {
    uint64_t stamp_ns;
    uint64_t cycle;
    uint64_t goal_id;
    uint32_t state;                 /* PGAP_STATE_* */
    uint32_t reason;                /* PGAP_REASON_* */
    uint64_t compute_ns;
    uint64_t worst_compute_ns;
    uint64_t deadline_overruns;
    uint32_t cycle_heap_allocs;
    uint32_t gaps;
    uint64_t heap_allocs_after_warmup;
    uint32_t trajectories_evaluated;
    uint32_t trajectories_feasible;
    uint64_t rejected_scans;
    uint64_t rejected_odometry;
    uint64_t rejected_goals;
    uint32_t invalid_beams;
    uint32_t replans;
    double distance_to_goal;        /* [m] */
    uint32_t candidate;             /* PGAP_CANDIDATE_* */
    uint32_t candidate_flags;       /* PGAP_CANDIDATE_RELAXED | _LOOK_AROUND | _DIRECT_GOAL_TRAJECTORY */
    uint32_t cycle_pool_allocs;     /* reserved-pool allocations this cycle: == cycle_loans after warm-up */
    uint32_t cycle_loans;           /* shared-memory samples loaned this cycle */
    uint64_t scan_age_ns;           /* age of the scan planned with, at the command's publish (UINT64_MAX: none) */
    uint64_t odom_age_ns;           /* age of the odometry planned with, at the command's publish */
} pgap_PlannerStatus;

/* pgap/sim/clock */
typedef struct pgap_SimClock {
    uint64_t stamp_ns;
    uint64_t tick;
    uint64_t step_ns;
} pgap_SimClock;

/* pgap/sim/ack: a lockstep participant's acknowledgement (simulation tools only) */
typedef struct pgap_SimAck {
    uint64_t stamp_ns;    /* simulated time of the tick acknowledged [ns] */
    uint64_t tick;        /* the tick acknowledged */
    uint64_t next_due_ns; /* simulated time of the participant's next due cycle [ns]; 0: every tick */
    uint32_t participant; /* 1 planner, 2 driver shim, 3 tool */
    uint32_t _reserved;
} pgap_SimAck;

#define PGAP_LOCALIZATION_REINITIALISED (1u << 0) /* the localiser re-initialised: the transform may jump */

/* pgap/localization: map -> odom (REP-105), from an external localiser */
typedef struct pgap_Localization {
    uint64_t stamp_ns;          /* time of the estimate [ns] */
    uint64_t seq;               /* +1 per message */
    pgap_Pose2D map_from_odom;  /* the odom frame's origin and heading in the map frame */
    float quality;              /* 0..1, informational (1: certain) */
    uint32_t flags;             /* PGAP_LOCALIZATION_* */
} pgap_Localization;

typedef struct pgap_TrajectoryPose {
    float x;   /* [m] */
    float y;   /* [m] */
    float yaw; /* [rad] */
} pgap_TrajectoryPose;

/* pgap/trajectory */
typedef struct pgap_Trajectory {
    uint64_t stamp_ns;
    uint64_t goal_id;
    float score;
    uint32_t pose_count;
    pgap_TrajectoryPose poses[PGAP_MAX_TRAJECTORY_POSES]; /* odom frame */
} pgap_Trajectory;

/* GapEntry.flags */
#define PGAP_GAP_RADIAL (1u << 0)    /* radial gap (else swept) */
#define PGAP_GAP_CONVERTED (1u << 1) /* converted from a radial gap */
#define PGAP_GAP_CLOSED (1u << 2)    /* closed around the goal bearing */
#define PGAP_GAP_EXTENDED (1u << 3)  /* radial extension moved the polar origin */
#define PGAP_GAP_DIRECT (1u << 4)    /* local goal visible inside the gap */
#define PGAP_GAP_FEASIBLE (1u << 5)  /* its trajectory is collision-free */
#define PGAP_GAP_CHOSEN (1u << 6)    /* switched to in this cycle */
#define PGAP_GAP_DIRECT_GOAL_CANDIDATE (1u << 7) /* not a gap: the straight way to a visible local goal */
#define PGAP_NO_GAP_CHOSEN 0xFFFFFFFFu

/* One gap, robot frame (base_link) of Gaps.pose */
typedef struct pgap_GapEntry {
    float right_x;  /* [m] clockwise side */
    float right_y;  /* [m] */
    float left_x;   /* [m] counter-clockwise side */
    float left_y;   /* [m] */
    float goal_x;   /* [m] the gap's local goal */
    float goal_y;   /* [m] */
    float origin_x; /* [m] polar origin (robot, or moved by radial extension) */
    float origin_y; /* [m] */
    float score;    /* J(T) of its trajectory */
    uint32_t flags; /* PGAP_GAP_* */
} pgap_GapEntry;

/* pgap/gaps */
typedef struct pgap_Gaps {
    uint64_t stamp_ns;
    uint64_t goal_id;
    uint64_t cycle;
    pgap_Pose2D pose;   /* odom frame pose the gaps are relative to */
    uint32_t chosen;    /* index switched to this cycle, or PGAP_NO_GAP_CHOSEN */
    uint32_t candidate; /* PGAP_CANDIDATE_* */
    uint32_t raw_gaps;
    uint32_t gap_count;
    pgap_GapEntry gaps[PGAP_MAX_GAPS];
} pgap_Gaps;

/* A point of the global path, odom frame */
typedef struct pgap_PathPoint {
    float x; /* [m] */
    float y; /* [m] */
} pgap_PathPoint;

/* pgap/global_path (latched; published when the path changes, point_count 0: no path) */
typedef struct pgap_GlobalPath {
    uint64_t stamp_ns;
    uint64_t goal_id;
    float length_m;       /* [m] of the whole path */
    uint32_t point_count; /* decimated evenly to at most PGAP_MAX_GLOBAL_PATH_POINTS */
    pgap_PathPoint points[PGAP_MAX_GLOBAL_PATH_POINTS];
} pgap_GlobalPath;

/* DriveState.flags */
#define PGAP_DRIVE_LIMITING (1u << 0)
#define PGAP_DRIVE_WATCHDOG_TRIPPED (1u << 1)
#define PGAP_DRIVE_ESTOP_LATCHED (1u << 2)
#define PGAP_DRIVE_BACKEND_FAULT (1u << 3)
#define PGAP_DRIVE_COMMAND_CONFLICT (1u << 4)
#define PGAP_DRIVE_FAULT (1u << 5) /* a motor fault is latched until the shim restarts */

/* DriveState.fault */
#define PGAP_DRIVE_FAULT_NONE 0u
#define PGAP_DRIVE_FAULT_CONTROLLER_ERROR 1u /* the motor controller reported an axis error */
#define PGAP_DRIVE_FAULT_TRACKING_ERROR 2u   /* a wheel did not follow its command */
#define PGAP_DRIVE_FAULT_FEEDBACK_LOST 3u    /* no wheel feedback within the timeout */

/* pgap/drive_state */
typedef struct pgap_DriveState {
    uint64_t stamp_ns;
    uint64_t cycle;
    double left_rad_s;
    double right_rad_s;
    double v_x;
    double omega;
    uint32_t flags;          /* PGAP_DRIVE_* */
    uint32_t fault;          /* PGAP_DRIVE_FAULT_*; was _reserved in v1 */
    uint64_t rejected_commands;
    uint64_t backend_failures;
    uint64_t command_age_ns; /* UINT64_MAX: no command yet */
} pgap_DriveState;

/* pgap/estop */
typedef struct pgap_EmergencyStop {
    uint64_t stamp_ns;
    uint32_t engage; /* 0 releases; anything else engages */
    uint32_t source;
} pgap_EmergencyStop;


/* Layout contract: the size, alignment and every field offset of each struct above, as the Rust
 * types have them (interfaces/tests/layout.rs checks the same numbers against Rust). A compiler or
 * packing option that changes any of them fails the build here instead of corrupting shared memory. */
#include <stddef.h>
#ifdef __cplusplus
#define PGAP_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#define PGAP_ALIGNOF(t) alignof(t)
#else
#define PGAP_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#define PGAP_ALIGNOF(t) _Alignof(t)
#endif

PGAP_STATIC_ASSERT(sizeof(pgap_Pose2D) == 24, "size of pgap_Pose2D");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Pose2D) == 8, "alignment of pgap_Pose2D");
PGAP_STATIC_ASSERT(offsetof(pgap_Pose2D, x) == 0, "offset of pgap_Pose2D.x");
PGAP_STATIC_ASSERT(offsetof(pgap_Pose2D, y) == 8, "offset of pgap_Pose2D.y");
PGAP_STATIC_ASSERT(offsetof(pgap_Pose2D, yaw) == 16, "offset of pgap_Pose2D.yaw");

PGAP_STATIC_ASSERT(sizeof(pgap_Twist2D) == 24, "size of pgap_Twist2D");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Twist2D) == 8, "alignment of pgap_Twist2D");
PGAP_STATIC_ASSERT(offsetof(pgap_Twist2D, v_x) == 0, "offset of pgap_Twist2D.v_x");
PGAP_STATIC_ASSERT(offsetof(pgap_Twist2D, v_y) == 8, "offset of pgap_Twist2D.v_y");
PGAP_STATIC_ASSERT(offsetof(pgap_Twist2D, omega) == 16, "offset of pgap_Twist2D.omega");

PGAP_STATIC_ASSERT(sizeof(pgap_LaserScan) == 15408, "size of pgap_LaserScan");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_LaserScan) == 8, "alignment of pgap_LaserScan");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, stamp_ns) == 0, "offset of pgap_LaserScan.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, seq) == 8, "offset of pgap_LaserScan.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, mount_x) == 16, "offset of pgap_LaserScan.mount_x");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, mount_y) == 20, "offset of pgap_LaserScan.mount_y");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, mount_yaw) == 24, "offset of pgap_LaserScan.mount_yaw");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, angle_min) == 28, "offset of pgap_LaserScan.angle_min");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, angle_increment) == 32, "offset of pgap_LaserScan.angle_increment");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, range_min) == 36, "offset of pgap_LaserScan.range_min");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, range_max) == 40, "offset of pgap_LaserScan.range_max");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, beam_count) == 44, "offset of pgap_LaserScan.beam_count");
PGAP_STATIC_ASSERT(offsetof(pgap_LaserScan, ranges) == 48, "offset of pgap_LaserScan.ranges");

PGAP_STATIC_ASSERT(sizeof(pgap_Odometry) == 64, "size of pgap_Odometry");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Odometry) == 8, "alignment of pgap_Odometry");
PGAP_STATIC_ASSERT(offsetof(pgap_Odometry, stamp_ns) == 0, "offset of pgap_Odometry.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_Odometry, seq) == 8, "offset of pgap_Odometry.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_Odometry, pose) == 16, "offset of pgap_Odometry.pose");
PGAP_STATIC_ASSERT(offsetof(pgap_Odometry, twist) == 40, "offset of pgap_Odometry.twist");

PGAP_STATIC_ASSERT(sizeof(pgap_VelocityCommand) == 40, "size of pgap_VelocityCommand");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_VelocityCommand) == 8, "alignment of pgap_VelocityCommand");
PGAP_STATIC_ASSERT(offsetof(pgap_VelocityCommand, stamp_ns) == 0, "offset of pgap_VelocityCommand.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_VelocityCommand, seq) == 8, "offset of pgap_VelocityCommand.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_VelocityCommand, v_x) == 16, "offset of pgap_VelocityCommand.v_x");
PGAP_STATIC_ASSERT(offsetof(pgap_VelocityCommand, v_y) == 24, "offset of pgap_VelocityCommand.v_y");
PGAP_STATIC_ASSERT(offsetof(pgap_VelocityCommand, omega) == 32, "offset of pgap_VelocityCommand.omega");

PGAP_STATIC_ASSERT(sizeof(pgap_WheelCommand) == 32, "size of pgap_WheelCommand");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_WheelCommand) == 8, "alignment of pgap_WheelCommand");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelCommand, stamp_ns) == 0, "offset of pgap_WheelCommand.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelCommand, seq) == 8, "offset of pgap_WheelCommand.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelCommand, left_rad_s) == 16, "offset of pgap_WheelCommand.left_rad_s");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelCommand, right_rad_s) == 24, "offset of pgap_WheelCommand.right_rad_s");

PGAP_STATIC_ASSERT(sizeof(pgap_WheelState) == 56, "size of pgap_WheelState");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_WheelState) == 8, "alignment of pgap_WheelState");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, stamp_ns) == 0, "offset of pgap_WheelState.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, seq) == 8, "offset of pgap_WheelState.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, left_position_rad) == 16, "offset of pgap_WheelState.left_position_rad");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, left_velocity_rad_s) == 24, "offset of pgap_WheelState.left_velocity_rad_s");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, right_position_rad) == 32, "offset of pgap_WheelState.right_position_rad");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, right_velocity_rad_s) == 40, "offset of pgap_WheelState.right_velocity_rad_s");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, error) == 48, "offset of pgap_WheelState.error");
PGAP_STATIC_ASSERT(offsetof(pgap_WheelState, _reserved) == 52, "offset of pgap_WheelState._reserved");

PGAP_STATIC_ASSERT(sizeof(pgap_NavGoal) == 56, "size of pgap_NavGoal");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_NavGoal) == 8, "alignment of pgap_NavGoal");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, stamp_ns) == 0, "offset of pgap_NavGoal.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, goal_id) == 8, "offset of pgap_NavGoal.goal_id");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, x) == 16, "offset of pgap_NavGoal.x");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, y) == 24, "offset of pgap_NavGoal.y");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, yaw) == 32, "offset of pgap_NavGoal.yaw");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, tolerance) == 40, "offset of pgap_NavGoal.tolerance");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, command) == 48, "offset of pgap_NavGoal.command");
PGAP_STATIC_ASSERT(offsetof(pgap_NavGoal, frame) == 52, "offset of pgap_NavGoal.frame");

PGAP_STATIC_ASSERT(sizeof(pgap_PlannerStatus) == 152, "size of pgap_PlannerStatus");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_PlannerStatus) == 8, "alignment of pgap_PlannerStatus");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, stamp_ns) == 0, "offset of pgap_PlannerStatus.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, cycle) == 8, "offset of pgap_PlannerStatus.cycle");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, goal_id) == 16, "offset of pgap_PlannerStatus.goal_id");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, state) == 24, "offset of pgap_PlannerStatus.state");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, reason) == 28, "offset of pgap_PlannerStatus.reason");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, compute_ns) == 32, "offset of pgap_PlannerStatus.compute_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, worst_compute_ns) == 40, "offset of pgap_PlannerStatus.worst_compute_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, deadline_overruns) == 48, "offset of pgap_PlannerStatus.deadline_overruns");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, cycle_heap_allocs) == 56, "offset of pgap_PlannerStatus.cycle_heap_allocs");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, gaps) == 60, "offset of pgap_PlannerStatus.gaps");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, heap_allocs_after_warmup) == 64, "offset of pgap_PlannerStatus.heap_allocs_after_warmup");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, trajectories_evaluated) == 72, "offset of pgap_PlannerStatus.trajectories_evaluated");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, trajectories_feasible) == 76, "offset of pgap_PlannerStatus.trajectories_feasible");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, rejected_scans) == 80, "offset of pgap_PlannerStatus.rejected_scans");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, rejected_odometry) == 88, "offset of pgap_PlannerStatus.rejected_odometry");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, rejected_goals) == 96, "offset of pgap_PlannerStatus.rejected_goals");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, invalid_beams) == 104, "offset of pgap_PlannerStatus.invalid_beams");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, replans) == 108, "offset of pgap_PlannerStatus.replans");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, distance_to_goal) == 112, "offset of pgap_PlannerStatus.distance_to_goal");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, candidate) == 120, "offset of pgap_PlannerStatus.candidate");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, candidate_flags) == 124, "offset of pgap_PlannerStatus.candidate_flags");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, cycle_pool_allocs) == 128, "offset of pgap_PlannerStatus.cycle_pool_allocs");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, cycle_loans) == 132, "offset of pgap_PlannerStatus.cycle_loans");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, scan_age_ns) == 136, "offset of pgap_PlannerStatus.scan_age_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_PlannerStatus, odom_age_ns) == 144, "offset of pgap_PlannerStatus.odom_age_ns");

PGAP_STATIC_ASSERT(sizeof(pgap_SimClock) == 24, "size of pgap_SimClock");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_SimClock) == 8, "alignment of pgap_SimClock");
PGAP_STATIC_ASSERT(offsetof(pgap_SimClock, stamp_ns) == 0, "offset of pgap_SimClock.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_SimClock, tick) == 8, "offset of pgap_SimClock.tick");
PGAP_STATIC_ASSERT(offsetof(pgap_SimClock, step_ns) == 16, "offset of pgap_SimClock.step_ns");
PGAP_STATIC_ASSERT(sizeof(pgap_SimAck) == 32, "size of pgap_SimAck");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_SimAck) == 8, "alignment of pgap_SimAck");
PGAP_STATIC_ASSERT(offsetof(pgap_SimAck, stamp_ns) == 0, "offset of pgap_SimAck.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_SimAck, tick) == 8, "offset of pgap_SimAck.tick");
PGAP_STATIC_ASSERT(offsetof(pgap_SimAck, next_due_ns) == 16, "offset of pgap_SimAck.next_due_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_SimAck, participant) == 24, "offset of pgap_SimAck.participant");
PGAP_STATIC_ASSERT(offsetof(pgap_SimAck, _reserved) == 28, "offset of pgap_SimAck._reserved");

PGAP_STATIC_ASSERT(sizeof(pgap_Localization) == 48, "size of pgap_Localization");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Localization) == 8, "alignment of pgap_Localization");
PGAP_STATIC_ASSERT(offsetof(pgap_Localization, stamp_ns) == 0, "offset of pgap_Localization.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_Localization, seq) == 8, "offset of pgap_Localization.seq");
PGAP_STATIC_ASSERT(offsetof(pgap_Localization, map_from_odom) == 16, "offset of pgap_Localization.map_from_odom");
PGAP_STATIC_ASSERT(offsetof(pgap_Localization, quality) == 40, "offset of pgap_Localization.quality");
PGAP_STATIC_ASSERT(offsetof(pgap_Localization, flags) == 44, "offset of pgap_Localization.flags");

PGAP_STATIC_ASSERT(sizeof(pgap_TrajectoryPose) == 12, "size of pgap_TrajectoryPose");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_TrajectoryPose) == 4, "alignment of pgap_TrajectoryPose");
PGAP_STATIC_ASSERT(offsetof(pgap_TrajectoryPose, x) == 0, "offset of pgap_TrajectoryPose.x");
PGAP_STATIC_ASSERT(offsetof(pgap_TrajectoryPose, y) == 4, "offset of pgap_TrajectoryPose.y");
PGAP_STATIC_ASSERT(offsetof(pgap_TrajectoryPose, yaw) == 8, "offset of pgap_TrajectoryPose.yaw");

PGAP_STATIC_ASSERT(sizeof(pgap_Trajectory) == 1560, "size of pgap_Trajectory");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Trajectory) == 8, "alignment of pgap_Trajectory");
PGAP_STATIC_ASSERT(offsetof(pgap_Trajectory, stamp_ns) == 0, "offset of pgap_Trajectory.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_Trajectory, goal_id) == 8, "offset of pgap_Trajectory.goal_id");
PGAP_STATIC_ASSERT(offsetof(pgap_Trajectory, score) == 16, "offset of pgap_Trajectory.score");
PGAP_STATIC_ASSERT(offsetof(pgap_Trajectory, pose_count) == 20, "offset of pgap_Trajectory.pose_count");
PGAP_STATIC_ASSERT(offsetof(pgap_Trajectory, poses) == 24, "offset of pgap_Trajectory.poses");

PGAP_STATIC_ASSERT(sizeof(pgap_DriveState) == 80, "size of pgap_DriveState");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_DriveState) == 8, "alignment of pgap_DriveState");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, stamp_ns) == 0, "offset of pgap_DriveState.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, cycle) == 8, "offset of pgap_DriveState.cycle");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, left_rad_s) == 16, "offset of pgap_DriveState.left_rad_s");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, right_rad_s) == 24, "offset of pgap_DriveState.right_rad_s");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, v_x) == 32, "offset of pgap_DriveState.v_x");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, omega) == 40, "offset of pgap_DriveState.omega");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, flags) == 48, "offset of pgap_DriveState.flags");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, fault) == 52, "offset of pgap_DriveState.fault");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, rejected_commands) == 56, "offset of pgap_DriveState.rejected_commands");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, backend_failures) == 64, "offset of pgap_DriveState.backend_failures");
PGAP_STATIC_ASSERT(offsetof(pgap_DriveState, command_age_ns) == 72, "offset of pgap_DriveState.command_age_ns");

PGAP_STATIC_ASSERT(sizeof(pgap_EmergencyStop) == 16, "size of pgap_EmergencyStop");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_EmergencyStop) == 8, "alignment of pgap_EmergencyStop");
PGAP_STATIC_ASSERT(offsetof(pgap_EmergencyStop, stamp_ns) == 0, "offset of pgap_EmergencyStop.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_EmergencyStop, engage) == 8, "offset of pgap_EmergencyStop.engage");
PGAP_STATIC_ASSERT(offsetof(pgap_EmergencyStop, source) == 12, "offset of pgap_EmergencyStop.source");

PGAP_STATIC_ASSERT(sizeof(pgap_GapEntry) == 40, "size of pgap_GapEntry");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_GapEntry) == 4, "alignment of pgap_GapEntry");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, right_x) == 0, "offset of pgap_GapEntry.right_x");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, right_y) == 4, "offset of pgap_GapEntry.right_y");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, left_x) == 8, "offset of pgap_GapEntry.left_x");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, left_y) == 12, "offset of pgap_GapEntry.left_y");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, goal_x) == 16, "offset of pgap_GapEntry.goal_x");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, goal_y) == 20, "offset of pgap_GapEntry.goal_y");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, origin_x) == 24, "offset of pgap_GapEntry.origin_x");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, origin_y) == 28, "offset of pgap_GapEntry.origin_y");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, score) == 32, "offset of pgap_GapEntry.score");
PGAP_STATIC_ASSERT(offsetof(pgap_GapEntry, flags) == 36, "offset of pgap_GapEntry.flags");

PGAP_STATIC_ASSERT(sizeof(pgap_Gaps) == 2624, "size of pgap_Gaps");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_Gaps) == 8, "alignment of pgap_Gaps");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, stamp_ns) == 0, "offset of pgap_Gaps.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, goal_id) == 8, "offset of pgap_Gaps.goal_id");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, cycle) == 16, "offset of pgap_Gaps.cycle");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, pose) == 24, "offset of pgap_Gaps.pose");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, chosen) == 48, "offset of pgap_Gaps.chosen");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, candidate) == 52, "offset of pgap_Gaps.candidate");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, raw_gaps) == 56, "offset of pgap_Gaps.raw_gaps");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, gap_count) == 60, "offset of pgap_Gaps.gap_count");
PGAP_STATIC_ASSERT(offsetof(pgap_Gaps, gaps) == 64, "offset of pgap_Gaps.gaps");

PGAP_STATIC_ASSERT(sizeof(pgap_PathPoint) == 8, "size of pgap_PathPoint");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_PathPoint) == 4, "alignment of pgap_PathPoint");
PGAP_STATIC_ASSERT(offsetof(pgap_PathPoint, x) == 0, "offset of pgap_PathPoint.x");
PGAP_STATIC_ASSERT(offsetof(pgap_PathPoint, y) == 4, "offset of pgap_PathPoint.y");

PGAP_STATIC_ASSERT(sizeof(pgap_GlobalPath) == 8216, "size of pgap_GlobalPath");
PGAP_STATIC_ASSERT(PGAP_ALIGNOF(pgap_GlobalPath) == 8, "alignment of pgap_GlobalPath");
PGAP_STATIC_ASSERT(offsetof(pgap_GlobalPath, stamp_ns) == 0, "offset of pgap_GlobalPath.stamp_ns");
PGAP_STATIC_ASSERT(offsetof(pgap_GlobalPath, goal_id) == 8, "offset of pgap_GlobalPath.goal_id");
PGAP_STATIC_ASSERT(offsetof(pgap_GlobalPath, length_m) == 16, "offset of pgap_GlobalPath.length_m");
PGAP_STATIC_ASSERT(offsetof(pgap_GlobalPath, point_count) == 20, "offset of pgap_GlobalPath.point_count");
PGAP_STATIC_ASSERT(offsetof(pgap_GlobalPath, points) == 24, "offset of pgap_GlobalPath.points");

#ifdef __cplusplus
}
#endif

#endif /* PGAP_MESSAGES_H */
