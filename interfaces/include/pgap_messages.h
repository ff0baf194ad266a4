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

/* Topic (iceoryx2 service) names. */
#define PGAP_TOPIC_SCAN "pgap/scan"
#define PGAP_TOPIC_ODOM "pgap/odom"
#define PGAP_TOPIC_CMD_VEL "pgap/cmd_vel"
#define PGAP_TOPIC_WHEEL_CMD "pgap/wheel_cmd"
#define PGAP_TOPIC_GOAL "pgap/goal"
#define PGAP_TOPIC_PLANNER_STATUS "pgap/planner_status"
#define PGAP_TOPIC_TRAJECTORY "pgap/trajectory"
#define PGAP_TOPIC_DRIVE_STATE "pgap/drive_state"
#define PGAP_TOPIC_ESTOP "pgap/estop"
#define PGAP_TOPIC_SIM_CLOCK "pgap/sim/clock"

/* Versioned iceoryx2 payload type names. */
#define PGAP_LASER_SCAN_TYPE_NAME "pgap::LaserScan.v1"
#define PGAP_ODOMETRY_TYPE_NAME "pgap::Odometry.v1"
#define PGAP_VELOCITY_COMMAND_TYPE_NAME "pgap::VelocityCommand.v1"
#define PGAP_WHEEL_COMMAND_TYPE_NAME "pgap::WheelCommand.v1"
#define PGAP_NAV_GOAL_TYPE_NAME "pgap::NavGoal.v1"
#define PGAP_PLANNER_STATUS_TYPE_NAME "pgap::PlannerStatus.v2"
#define PGAP_SIM_CLOCK_TYPE_NAME "pgap::SimClock.v1"
#define PGAP_TRAJECTORY_TYPE_NAME "pgap::Trajectory.v1"
#define PGAP_DRIVE_STATE_TYPE_NAME "pgap::DriveState.v1"
#define PGAP_EMERGENCY_STOP_TYPE_NAME "pgap::EmergencyStop.v1"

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

#define PGAP_GOAL_NAVIGATE 0u
#define PGAP_GOAL_CANCEL 1u

/* pgap/goal */
typedef struct pgap_NavGoal {
    uint64_t stamp_ns;
    uint64_t goal_id;   /* non-zero for PGAP_GOAL_NAVIGATE; 0 cancels any goal */
    double x;           /* odom frame [m] */
    double y;           /* odom frame [m] */
    double yaw;         /* [rad], ignored by the planner */
    double tolerance;   /* [m], 0: planner default */
    uint32_t command;   /* PGAP_GOAL_* */
    uint32_t _reserved;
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

/* pgap/planner_status (version 2: candidate, candidate_flags appended) */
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
} pgap_PlannerStatus;

/* pgap/sim/clock */
typedef struct pgap_SimClock {
    uint64_t stamp_ns;
    uint64_t tick;
    uint64_t step_ns;
} pgap_SimClock;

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

/* DriveState.flags */
#define PGAP_DRIVE_LIMITING (1u << 0)
#define PGAP_DRIVE_WATCHDOG_TRIPPED (1u << 1)
#define PGAP_DRIVE_ESTOP_LATCHED (1u << 2)
#define PGAP_DRIVE_BACKEND_FAULT (1u << 3)

/* pgap/drive_state */
typedef struct pgap_DriveState {
    uint64_t stamp_ns;
    uint64_t cycle;
    double left_rad_s;
    double right_rad_s;
    double v_x;
    double omega;
    uint32_t flags;          /* PGAP_DRIVE_* */
    uint32_t _reserved;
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

#ifdef __cplusplus
}
#endif

#endif /* PGAP_MESSAGES_H */
