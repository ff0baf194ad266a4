/*
 * fake_lidar.c: a vendor driver in plain C on libpgap. A fake device (a ring of walls 2.5 m
 * around the robot with an opening ahead) publishes scans at 20 Hz, a fake base integrates the
 * planner's velocity commands into odometry, and a goal 4 m ahead is sent until the planner
 * takes it. The program exits 0 once the planner has commanded forward motion for a while.
 *
 * The device runs on a thread of the driver's own (pthread_create), with its own node and ports:
 * a libpgap handle belongs to the thread that created it, and the main thread's handle is
 * refused there with PGAP_ERR_WRONG_THREAD.
 *
 *   cc -std=c11 -I vendor-kit/libpgap/include -I interfaces/include vendor-kit/examples/c/fake_lidar.c \
 *      target/release/libpgap.a -pthread -ldl -lm -lrt -o fake_lidar
 *   PGAP_DOMAIN=pgap ./fake_lidar [seconds]
 *
 * Each scan carries PGAP_EXAMPLE_NAN_BEAMS beams set to NaN besides the opening's +inf, so that
 * PlannerStatus.invalid_beams shows that the planner consumed this program's scans.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "pgap.h"

#define BEAMS 720u
#define NAN_BEAMS 3u
#define RATE_HZ 20.0
#define GOAL_ID 1801u

/* Logs a failed call with its code and message; returns nonzero on failure. */
static int failed(int rc, const char *what) {
    if (rc == PGAP_OK) return 0;
    fprintf(stderr, "fake_lidar: %s: %s: %s\n", what, pgap_error_name(rc), pgap_last_error_message());
    return 1;
}

static void fill_scan(pgap_LaserScan *s, uint64_t stamp_ns, uint64_t seq, uint32_t *invalid) {
    const float pi = 3.14159265f;
    s->stamp_ns = stamp_ns;
    s->seq = seq;
    s->mount_x = 0.10f; /* the sensor sits 10 cm ahead of the base's centre */
    s->mount_y = 0.0f;
    s->mount_yaw = 0.0f;
    s->angle_min = -pi;
    s->angle_increment = 2.0f * pi / (float)BEAMS;
    s->range_min = 0.05f;
    s->range_max = 5.0f;
    s->beam_count = BEAMS;
    *invalid = 0;
    for (uint32_t i = 0; i < BEAMS; ++i) {
        float a = s->angle_min + (float)i * s->angle_increment;
        if (fabsf(a) < 0.5f) {
            s->ranges[i] = INFINITY; /* the opening: no return */
            ++*invalid;
        } else if (i < NAN_BEAMS) {
            s->ranges[i] = NAN; /* a dropout, as real sensors have */
            ++*invalid;
        } else {
            s->ranges[i] = 2.5f;
        }
    }
}

static void sleep_s(double s) {
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

struct device_args {
    double run_s;
    pgap_scan_publisher *foreign; /* created by the main thread */
    int exit_code;
};

static void *device_thread(void *arg) {
    struct device_args *args = arg;
    double run_s = args->run_s;
    pgap_node *node = NULL;
    pgap_scan_publisher *scans = NULL;
    pgap_odom_publisher *odom = NULL;
    pgap_goal_publisher *goals = NULL;
    pgap_cmd_vel_subscriber *cmds = NULL;
    pgap_status_subscriber *status = NULL;
    pgap_drive_state_subscriber *drive = NULL;
    int exit_code = 1;

    /* Another thread's handle is refused, not used. */
    pgap_LaserScan *foreign_sample = NULL;
    int rc = pgap_scan_loan(args->foreign, &foreign_sample);
    printf("main thread's publisher on the device thread: %s\n", pgap_error_name(rc));
    if (rc != PGAP_ERR_WRONG_THREAD) return NULL;

    /* NULL domain and root: PGAP_DOMAIN / PGAP_IPC_ROOT, else the defaults. */
    if (failed(pgap_node_open(NULL, NULL, "c-fake-lidar", &node), "node_open")) return NULL;
    if (failed(pgap_scan_publisher_create(node, &scans), "scan publisher") ||
        failed(pgap_odom_publisher_create(node, &odom), "odom publisher") ||
        failed(pgap_goal_publisher_create(node, &goals), "goal publisher") ||
        failed(pgap_cmd_vel_subscriber_create(node, &cmds), "cmd_vel subscriber") ||
        failed(pgap_status_subscriber_create(node, &status), "status subscriber") ||
        failed(pgap_drive_state_subscriber_create(node, &drive), "drive_state subscriber"))
        goto done;

    /* The library rejects what the planner would reject: a scan without beams stays on loan. */
    {
        pgap_LaserScan *bad = NULL;
        if (failed(pgap_scan_loan(scans, &bad), "scan_loan")) goto done;
        rc = pgap_scan_publish(scans, bad, NULL);
        printf("empty scan rejected: %s (%s)\n", pgap_error_name(rc), pgap_last_error_message());
        if (rc != PGAP_ERR_INVALID_MESSAGE || failed(pgap_scan_discard(scans, bad), "scan_discard")) goto done;
    }

    double x = 0.0, y = 0.0, yaw = 0.0; /* fake base pose, odom frame */
    pgap_VelocityCommand cmd = {0};
    pgap_PlannerStatus st = {0};
    pgap_DriveState ds = {0};
    uint64_t seq = 0, moving_cmds = 0, scans_sent = 0;
    uint32_t invalid = 0;
    const double dt = 1.0 / RATE_HZ;
    int have_status = 0;
    for (double t = 0.0; t < run_s; t += dt) {
        uint64_t now = pgap_now_ns();
        ++seq;

        /* Scan: written in place in shared memory, no copy. */
        pgap_LaserScan *s = NULL;
        if (failed(pgap_scan_loan(scans, &s), "scan_loan")) goto done;
        fill_scan(s, now, seq, &invalid);
        if (failed(pgap_scan_publish(scans, s, NULL), "scan_publish")) goto done;
        ++scans_sent;

        /* Odometry: the fake base follows the last command. */
        pgap_Odometry o = {0};
        o.stamp_ns = now;
        o.seq = seq;
        o.pose.x = x;
        o.pose.y = y;
        o.pose.yaw = yaw;
        o.twist.v_x = cmd.v_x;
        o.twist.omega = cmd.omega;
        if (failed(pgap_odom_publish_copy(odom, &o, NULL), "odom_publish_copy")) goto done;

        uint32_t n = 0;
        if (failed(pgap_status_latest(status, &st, &n), "status_latest")) goto done;
        have_status |= n > 0;
        if (have_status && st.goal_id != GOAL_ID) {
            pgap_NavGoal g = {0};
            g.stamp_ns = now;
            g.goal_id = GOAL_ID; /* re-sending the same id is harmless */
            g.x = 4.0;
            g.command = PGAP_GOAL_NAVIGATE;
            g.tolerance = 0.3;
            if (failed(pgap_goal_send(goals, &g, NULL), "goal_send")) goto done;
        }
        if (failed(pgap_cmd_vel_latest(cmds, &cmd, &n), "cmd_vel_latest")) goto done;
        if (n > 0 && cmd.v_x > 0.0) ++moving_cmds;
        if (failed(pgap_drive_state_latest(drive, &ds, &n), "drive_state_latest")) goto done;

        x += cmd.v_x * cos(yaw) * dt;
        y += cmd.v_x * sin(yaw) * dt;
        yaw += cmd.omega * dt;
        if (moving_cmds >= 20 && st.state == PGAP_STATE_NAVIGATING) {
            exit_code = 0;
            break;
        }
        sleep_s(dt);
    }
    printf("fake_lidar: scans=%llu invalid_beams_per_scan=%u moving_cmds=%llu state=%u goal_id=%llu "
           "planner_invalid_beams=%u rejected_scans=%llu x=%.3f\n",
           (unsigned long long)scans_sent, invalid, (unsigned long long)moving_cmds, st.state,
           (unsigned long long)st.goal_id, st.invalid_beams, (unsigned long long)st.rejected_scans, x);

done:
    /* Ports first: a node with open ports refuses to close. */
    pgap_drive_state_subscriber_destroy(drive);
    pgap_status_subscriber_destroy(status);
    pgap_cmd_vel_subscriber_destroy(cmds);
    pgap_goal_publisher_destroy(goals);
    pgap_odom_publisher_destroy(odom);
    pgap_scan_publisher_destroy(scans);
    if (failed(pgap_node_close(node), "node_close")) exit_code = 1;
    args->exit_code = exit_code;
    return NULL;
}

int main(int argc, char **argv) {
    struct device_args args = {argc > 1 ? atof(argv[1]) : 60.0, NULL, 1};
    pgap_node *node = NULL;
    if (failed(pgap_node_open(NULL, NULL, "c-fake-lidar-main", &node), "node_open") ||
        failed(pgap_scan_publisher_create(node, &args.foreign), "scan publisher"))
        return 1;
    pthread_t device;
    if (pthread_create(&device, NULL, device_thread, &args) != 0) return 1;
    pthread_join(device, NULL);
    pgap_scan_publisher_destroy(args.foreign);
    if (failed(pgap_node_close(node), "node_close")) return 1;
    return args.exit_code;
}
