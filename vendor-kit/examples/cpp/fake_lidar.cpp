// fake_lidar.cpp: the C example's fake device and base in C++17, with the handles owned by RAII
// wrappers and failures turned into exceptions. libpgap has a C ABI, so there is no binding to
// build and no C++ type name to get wrong: the library opens every topic with the project's own
// type names and QoS.
//
//   c++ -std=c++17 -I vendor-kit/libpgap/include -I interfaces/include
//       vendor-kit/examples/cpp/fake_lidar.cpp -L target/release -lpgap -Wl,-rpath,target/release
//       -o fake_lidar_cpp                                         (one command line)
//   PGAP_DOMAIN=pgap ./fake_lidar_cpp [seconds]
//
// Its scans carry kNanBeams NaN beams (and the opening's +inf), which PlannerStatus.invalid_beams
// reports back.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "pgap.h"

namespace {

constexpr uint32_t kBeams = 360;
constexpr uint32_t kNanBeams = 5;
constexpr uint64_t kGoalId = 1802;
constexpr double kRateHz = 20.0;

// Throws with libpgap's own message when a call fails.
void check(int rc, const char *what) {
    if (rc != PGAP_OK) {
        throw std::runtime_error(std::string(what) + ": " + pgap_error_name(rc) + ": " + pgap_last_error_message());
    }
}

// unique_ptr deleters for the opaque handles.
struct Closer {
    void operator()(pgap_node *p) const { pgap_node_close(p); }
    void operator()(pgap_scan_publisher *p) const { pgap_scan_publisher_destroy(p); }
    void operator()(pgap_odom_publisher *p) const { pgap_odom_publisher_destroy(p); }
    void operator()(pgap_goal_publisher *p) const { pgap_goal_publisher_destroy(p); }
    void operator()(pgap_cmd_vel_subscriber *p) const { pgap_cmd_vel_subscriber_destroy(p); }
    void operator()(pgap_status_subscriber *p) const { pgap_status_subscriber_destroy(p); }
};
template <class T> using Owned = std::unique_ptr<T, Closer>;

template <class T, class F> Owned<T> make(F create, pgap_node *node, const char *what) {
    T *raw = nullptr;
    check(create(node, &raw), what);
    return Owned<T>(raw);
}

// A loaned scan: published explicitly, returned unsent if an exception leaves the scope.
class ScanLoan {
  public:
    explicit ScanLoan(pgap_scan_publisher *pub) : pub_(pub) { check(pgap_scan_loan(pub_, &scan_), "scan_loan"); }
    ~ScanLoan() {
        if (scan_ != nullptr) pgap_scan_discard(pub_, scan_);
    }
    ScanLoan(const ScanLoan &) = delete;
    ScanLoan &operator=(const ScanLoan &) = delete;
    pgap_LaserScan &operator*() { return *scan_; }
    void publish() {
        check(pgap_scan_publish(pub_, scan_, nullptr), "scan_publish");
        scan_ = nullptr;
    }

  private:
    pgap_scan_publisher *pub_;
    pgap_LaserScan *scan_ = nullptr;
};

uint32_t fill(pgap_LaserScan &s, uint64_t stamp_ns, uint64_t seq) {
    const float pi = 3.14159265f;
    s.stamp_ns = stamp_ns;
    s.seq = seq;
    s.mount_x = 0.05f;
    s.angle_min = -pi;
    s.angle_increment = 2.0f * pi / static_cast<float>(kBeams);
    s.range_min = 0.05f;
    s.range_max = 5.0f;
    s.beam_count = kBeams;
    uint32_t invalid = 0;
    for (uint32_t i = 0; i < kBeams; ++i) {
        const float a = s.angle_min + static_cast<float>(i) * s.angle_increment;
        if (std::fabs(a) < 0.5f) {
            s.ranges[i] = INFINITY;
            ++invalid;
        } else if (i < kNanBeams) {
            s.ranges[i] = NAN;
            ++invalid;
        } else {
            s.ranges[i] = 2.5f;
        }
    }
    return invalid;
}

int run(double run_s) {
    pgap_node *raw_node = nullptr;
    check(pgap_node_open(nullptr, nullptr, "cpp-fake-lidar", &raw_node), "node_open");
    Owned<pgap_node> node(raw_node);  // declared first: destroyed after its ports
    auto scans = make<pgap_scan_publisher>(pgap_scan_publisher_create, node.get(), "scan publisher");
    auto odom = make<pgap_odom_publisher>(pgap_odom_publisher_create, node.get(), "odom publisher");
    auto goals = make<pgap_goal_publisher>(pgap_goal_publisher_create, node.get(), "goal publisher");
    auto cmds = make<pgap_cmd_vel_subscriber>(pgap_cmd_vel_subscriber_create, node.get(), "cmd_vel subscriber");
    auto status = make<pgap_status_subscriber>(pgap_status_subscriber_create, node.get(), "status subscriber");

    double x = 0, y = 0, yaw = 0;
    pgap_VelocityCommand cmd{};
    pgap_PlannerStatus st{};
    bool have_status = false;
    uint64_t seq = 0, moving = 0;
    uint32_t invalid = 0;
    const double dt = 1.0 / kRateHz;
    const auto start = std::chrono::steady_clock::now();
    int code = 1;
    while (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() < run_s) {
        const uint64_t now = pgap_now_ns();
        ++seq;
        {
            ScanLoan scan(scans.get());
            invalid = fill(*scan, now, seq);
            scan.publish();
        }
        pgap_Odometry o{};
        o.stamp_ns = now;
        o.seq = seq;
        o.pose = pgap_Pose2D{x, y, yaw};
        o.twist = pgap_Twist2D{cmd.v_x, 0.0, cmd.omega};
        check(pgap_odom_publish_copy(odom.get(), &o, nullptr), "odom_publish_copy");

        uint32_t n = 0;
        check(pgap_status_latest(status.get(), &st, &n), "status_latest");
        have_status = have_status || n > 0;
        if (have_status && st.goal_id != kGoalId) {
            pgap_NavGoal g{};
            g.stamp_ns = now;
            g.goal_id = kGoalId;
            g.x = 4.0;
            g.tolerance = 0.3;
            g.command = PGAP_GOAL_NAVIGATE;
            check(pgap_goal_send(goals.get(), &g, nullptr), "goal_send");
        }
        check(pgap_cmd_vel_latest(cmds.get(), &cmd, &n), "cmd_vel_latest");
        if (n > 0 && cmd.v_x > 0.0) ++moving;
        x += cmd.v_x * std::cos(yaw) * dt;
        y += cmd.v_x * std::sin(yaw) * dt;
        yaw += cmd.omega * dt;
        if (moving >= 20 && st.state == PGAP_STATE_NAVIGATING) {
            code = 0;
            break;
        }
        std::this_thread::sleep_for(std::chrono::duration<double>(dt));
    }
    std::printf("fake_lidar_cpp: scans=%llu invalid_beams_per_scan=%u moving_cmds=%llu state=%u goal_id=%llu "
                "planner_invalid_beams=%u x=%.3f\n",
                static_cast<unsigned long long>(seq), invalid, static_cast<unsigned long long>(moving), st.state,
                static_cast<unsigned long long>(st.goal_id), st.invalid_beams, x);
    return code;
}

}  // namespace

int main(int argc, char **argv) {
    try {
        return run(argc > 1 ? std::atof(argv[1]) : 60.0);
    } catch (const std::exception &e) {
        std::fprintf(stderr, "fake_lidar_cpp: %s\n", e.what());
        return 1;
    }
}
