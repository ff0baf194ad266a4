/*
 * pgap.h: libpgap, the C ABI of the Potential Gap stack's IPC layer, for vendor drivers in C and
 * C++. Link with libpgap.a (static: add -lpthread -ldl -lm -lrt) or libpgap.so.
 *
 * The message structs (pgap_LaserScan, ...) are those of pgap_messages.h, which this header
 * includes: put both include directories on the compiler's path. Topic names, QoS and type names
 * are built into the library (the project's own ones): there is nothing to configure but the
 * domain.
 *
 * Rules:
 *  - Every function returns PGAP_OK (0) or a negative PGAP_ERR_* code. After a failure,
 *    pgap_last_error_message() says why (per thread, like errno).
 *  - Null, misaligned, closed or wrong-kind handles and out-of-range values are rejected with a
 *    code, never undefined behaviour (a dangling pointer is detected on a best-effort basis only).
 *  - Threads: a handle belongs to the thread that created it (iceoryx2's ports cannot move
 *    between threads); calls from another thread return PGAP_ERR_WRONG_THREAD. Any thread the
 *    driver owns may open its own node and ports.
 *  - Messages are checked as the planner checks them before they are sent
 *    (PGAP_ERR_INVALID_MESSAGE); a rejected loaned sample stays on loan.
 *
 * The function prototypes are checked against the Rust library by libpgap's tests/header.rs.
 */
#ifndef PGAP_H
#define PGAP_H

#include <stdint.h>

#include "pgap_messages.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PGAP_OK 0
#define PGAP_ERR_NULL_ARGUMENT (-1)    /* a required pointer was null */
#define PGAP_ERR_INVALID_ARGUMENT (-2) /* out of range, misaligned, not UTF-8, not a live handle */
#define PGAP_ERR_WRONG_THREAD (-3)     /* the handle was created on another thread */
#define PGAP_ERR_BUSY (-4)             /* a sample is already loaned; a node still has ports */
#define PGAP_ERR_NOT_LOANED (-5)       /* not the sample loaned from this publisher */
#define PGAP_ERR_INVALID_MESSAGE (-6)  /* the consumers would reject the message */
#define PGAP_ERR_IPC (-7)              /* iceoryx2 failed: see pgap_last_error_message() */
#define PGAP_ERR_INTERNAL (-8)         /* a bug in libpgap (caught panic) */

typedef struct pgap_node pgap_node;
typedef struct pgap_scan_publisher pgap_scan_publisher;
typedef struct pgap_odom_publisher pgap_odom_publisher;
typedef struct pgap_goal_publisher pgap_goal_publisher;
typedef struct pgap_cmd_vel_subscriber pgap_cmd_vel_subscriber;
typedef struct pgap_status_subscriber pgap_status_subscriber;
typedef struct pgap_drive_state_subscriber pgap_drive_state_subscriber;

/* Why the last failing call on this thread failed ("" if none). Valid until the next failure. */
const char *pgap_last_error_message(void);
/* "PGAP_ERR_BUSY" for PGAP_ERR_BUSY, ...; a static string. */
const char *pgap_error_name(int code);
/* Nanoseconds on CLOCK_REALTIME, the clock of every stamp_ns in deployment. */
uint64_t pgap_now_ns(void);

/* Joins a domain. domain and root_path may be NULL: PGAP_DOMAIN / PGAP_IPC_ROOT from the
 * environment, else domain "pgap" and root $XDG_RUNTIME_DIR/pgap/<domain> or /run/pgap/<domain>.
 * The root directory is owner-only (0700): run as the same user as the planner. */
int pgap_node_open(const char *domain, const char *root_path, const char *node_name, pgap_node **out);
/* PGAP_ERR_BUSY while publishers or subscribers of the node are open. */
int pgap_node_close(pgap_node *node);

/* pgap/scan: loan a sample in shared memory, fill it, publish it (or discard it). */
int pgap_scan_publisher_create(pgap_node *node, pgap_scan_publisher **out);
int pgap_scan_publisher_destroy(pgap_scan_publisher *publisher);
int pgap_scan_loan(pgap_scan_publisher *publisher, pgap_LaserScan **sample);
/* delivered may be NULL; else it receives the number of subscribers reached. */
int pgap_scan_publish(pgap_scan_publisher *publisher, pgap_LaserScan *sample, uint32_t *delivered);
int pgap_scan_discard(pgap_scan_publisher *publisher, pgap_LaserScan *sample);

/* pgap/odom: loaned like scans, or copied (a small message). */
int pgap_odom_publisher_create(pgap_node *node, pgap_odom_publisher **out);
int pgap_odom_publisher_destroy(pgap_odom_publisher *publisher);
int pgap_odom_loan(pgap_odom_publisher *publisher, pgap_Odometry **sample);
int pgap_odom_publish(pgap_odom_publisher *publisher, pgap_Odometry *sample, uint32_t *delivered);
int pgap_odom_discard(pgap_odom_publisher *publisher, pgap_Odometry *sample);
int pgap_odom_publish_copy(pgap_odom_publisher *publisher, const pgap_Odometry *odom, uint32_t *delivered);

/* pgap/goal: navigate (non-zero goal_id) or cancel. */
int pgap_goal_publisher_create(pgap_node *node, pgap_goal_publisher **out);
int pgap_goal_publisher_destroy(pgap_goal_publisher *publisher);
int pgap_goal_send(pgap_goal_publisher *publisher, const pgap_NavGoal *goal, uint32_t *delivered);

/* Subscribers: *_latest takes every buffered message, copies the newest into out and stores
 * their number in received (0: nothing new, out untouched). Never blocks. */
int pgap_cmd_vel_subscriber_create(pgap_node *node, pgap_cmd_vel_subscriber **out);
int pgap_cmd_vel_subscriber_destroy(pgap_cmd_vel_subscriber *subscriber);
int pgap_cmd_vel_latest(pgap_cmd_vel_subscriber *subscriber, pgap_VelocityCommand *out, uint32_t *received);

int pgap_status_subscriber_create(pgap_node *node, pgap_status_subscriber **out);
int pgap_status_subscriber_destroy(pgap_status_subscriber *subscriber);
int pgap_status_latest(pgap_status_subscriber *subscriber, pgap_PlannerStatus *out, uint32_t *received);

int pgap_drive_state_subscriber_create(pgap_node *node, pgap_drive_state_subscriber **out);
int pgap_drive_state_subscriber_destroy(pgap_drive_state_subscriber *subscriber);
int pgap_drive_state_latest(pgap_drive_state_subscriber *subscriber, pgap_DriveState *out, uint32_t *received);

#ifdef __cplusplus
}
#endif

#endif /* PGAP_H */
