//! Speed of the Potential Gap planner core on scans ray-cast from the benchmark worlds.
//!
//! `cargo bench -p planner-service --bench cycle` prints, before criterion's statistics, the
//! median, 99th percentile and maximum of a full cycle and of one trajectory (synthesis,
//! perception-space collision check and scoring), each timed individually, and of the daemon's
//! whole cycle without its IPC: the inputs taken in, the navigator (global path exchange, local
//! goal, Potential Gap), and the command, trajectory, status and gaps messages filled, closed
//! loop on the benchmark worlds.

#[path = "../tests/common/world_scans.rs"]
mod world_scans;

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group};
use interfaces::msg::{Gaps, LaserScan, NavGoal, Odometry, Pose2D, Trajectory, Twist2D};
use planner_service::config::ServiceConfig;
use planner_service::cycle::{self, CycleFigures, GlobalLink, InlineGlobal, PlannerCycle};
use planner_service::fixed::FixedVec;
use planner_service::geometry::V2;
use planner_service::global::GlobalPlanner;
use planner_service::nav::GlobalRequest;
use planner_service::pg::field::{GapField, integrate};
use planner_service::pg::score::score;
use planner_service::pg::{PgConfig, PlanInput, Planner};
use sim_feeder::config::LidarConfig;
use sim_feeder::lidar::Lidar;
use sim_feeder::world::World;
use world_scans::{BENCH_WORLDS, OneEach, Situation, situations};

fn input(c: &Situation) -> PlanInput<'_> {
    PlanInput { scan: Some(&c.scan), pose: c.pose, local_goal: c.local_goal, velocity: Default::default(), path: &[] }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Times every cycle and every trajectory individually over all situations, several rounds.
fn percentiles(label: &str, cases: &[Situation]) {
    let cfg = PgConfig::default();
    let mut planner = Planner::new(cfg.clone());
    let mut cycles = Vec::new();
    let mut trajectories = Vec::new();
    let mut out = FixedVec::with_capacity(cfg.trajectory.max_poses);
    let mut gaps = 0usize;
    for _round in 0..10 {
        for c in cases {
            let t = Instant::now();
            black_box(planner.plan(&input(c)));
            cycles.push(t.elapsed().as_secs_f64() * 1e6);
            let goal = c.pose.inverse().apply(c.local_goal);
            for g in planner.gaps() {
                gaps += 1;
                let t = Instant::now();
                let f = GapField::new(g, cfg.trajectory.sigma);
                integrate(&f, V2::zeros(), &cfg.trajectory, &mut out);
                black_box(score(&out, planner.egocircle(), goal, &cfg));
                trajectories.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    cycles.sort_by(f64::total_cmp);
    trajectories.sort_by(f64::total_cmp);
    eprintln!(
        "{label}: full cycle p50 {:.1} us, p99 {:.1} us, max {:.1} us ({} cycles); one trajectory p50 {:.2} us, p99 {:.2} us ({} trajectories, {:.1} per cycle)",
        percentile(&cycles, 0.5),
        percentile(&cycles, 0.99),
        cycles[cycles.len() - 1],
        cycles.len(),
        percentile(&trajectories, 0.5),
        percentile(&trajectories, 0.99),
        trajectories.len(),
        gaps as f64 / cycles.len() as f64
    );
}

/// The global planner after the cycle, as on its own thread in the daemon: a request is copied
/// (as into the daemon's triple buffer) and answered only once the cycle's timing has stopped.
struct DeferredGlobal {
    inline: InlineGlobal,
    request: GlobalRequest,
    due: bool,
}

impl DeferredGlobal {
    fn run_due(&mut self) {
        if std::mem::take(&mut self.due) {
            self.inline.request(&self.request);
        }
    }
}

impl GlobalLink for DeferredGlobal {
    fn answer(&mut self) -> Option<&planner_service::nav::GlobalResult> {
        self.inline.answer()
    }

    fn request(&mut self, req: &GlobalRequest) {
        self.request.assign_from(req);
        self.due = true;
    }
}

/// The daemon's whole cycle without IPC, timed cycle by cycle while a unicycle base follows the
/// commands from start to goal in every benchmark world (ray casting and motion not timed; the
/// global planner answers after the timed part, as on its own thread in the daemon).
fn whole_cycle_percentiles(label: &str, fov_deg: f64) {
    let cfg = ServiceConfig::default();
    let lidar_cfg = LidarConfig { fov_deg, ..LidarConfig::default() };
    let mut lidar = Lidar::new(&lidar_cfg, 7).expect("lidar");
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    let dt = 1.0 / cfg.rate_hz;
    let mut times = Vec::new();
    let (mut trajectory, mut gaps) = (Box::new(Trajectory::EMPTY), Box::new(Gaps::EMPTY));
    let mut scan = Box::new(LaserScan::EMPTY);
    let mut gap_sum = 0u64;
    for (file, start, goal) in BENCH_WORLDS {
        let world = World::load(&world_scans::worlds_dir().join(file)).expect("world loads");
        let mut planner = PlannerCycle::new(&cfg);
        let mut global = DeferredGlobal {
            inline: InlineGlobal::new(GlobalPlanner::new(&cfg.global, None, (0.0, 0.0)).expect("global")),
            request: GlobalRequest::new(cfg.planner.egocircle.bins),
            due: false,
        };
        let mut pose = Pose2D { x: start.0, y: start.1, yaw: (goal.1 - start.1).atan2(goal.0 - start.0) };
        let mut twist = Twist2D::default();
        let goal_msg = NavGoal { stamp_ns: 0, goal_id: 1, x: goal.0, y: goal.1, ..Default::default() };
        for k in 1..=1200u64 {
            let now = 1_000_000_000 + k * period_ns;
            lidar.fill(&world, &pose, now, k, &mut scan);
            let odom = Odometry { stamp_ns: now, seq: k, pose, twist };
            let g = NavGoal { stamp_ns: now, ..goal_msg };
            let mut inputs = OneEach { goal: (k == 1).then_some(&g), scan: &scan, odom: &odom };
            let t = Instant::now();
            let out = planner.step(now, &mut inputs, &mut global, None);
            let cmd = cycle::command_message(now, k, &out);
            cycle::fill_trajectory(&mut trajectory, now, &out, planner.nav());
            let figures =
                CycleFigures { cycle: k, input_ages_ns: cycle::input_ages(planner.nav(), now), ..Default::default() };
            let status = cycle::status_message(now, &out, planner.nav(), &figures);
            cycle::fill_gaps(&mut gaps, now, k, &out, planner.nav());
            times.push(t.elapsed().as_secs_f64() * 1e6);
            global.run_due();
            black_box((&status, &*trajectory, &*gaps));
            gap_sum += u64::from(gaps.gap_count);
            if !out.planned && k > 20 {
                break; // goal reached or given up
            }
            let (s, c) = pose.yaw.sin_cos();
            pose =
                Pose2D { x: pose.x + cmd.v_x * c * dt, y: pose.y + cmd.v_x * s * dt, yaw: pose.yaw + cmd.omega * dt };
            twist = Twist2D { v_x: cmd.v_x, v_y: 0.0, omega: cmd.omega };
        }
    }
    let n = times.len();
    times.sort_by(f64::total_cmp);
    eprintln!(
        "{label}: whole daemon cycle (inputs, navigator, command, trajectory, status and gaps filled) p50 {:.1} us, p99 {:.1} us, max {:.1} us ({n} cycles, {:.1} gaps per cycle)",
        percentile(&times, 0.5),
        percentile(&times, 0.99),
        times[n - 1],
        gap_sum as f64 / n as f64
    );
}

fn bench(c: &mut Criterion) {
    for (label, fov) in [("360deg_3840beams", 360.0), ("60deg_640beams", 60.0)] {
        let cases = situations(BENCH_WORLDS, fov, 20);
        percentiles(label, &cases);
        whole_cycle_percentiles(label, fov);
        let mut planner = Planner::new(PgConfig::default());
        let mut i = 0;
        c.bench_function(&format!("cycle/{label}"), |b| {
            b.iter(|| {
                i = (i + 1) % cases.len();
                black_box(planner.plan(&input(&cases[i])).command)
            })
        });
        let cfg = PgConfig::default();
        let mut out = FixedVec::with_capacity(cfg.trajectory.max_poses);
        let mut planner = Planner::new(cfg.clone());
        c.bench_function(&format!("trajectory/{label}"), |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                let mut done = 0;
                let mut k = 0;
                while done < iters {
                    k = (k + 1) % cases.len();
                    planner.plan(&input(&cases[k]));
                    let goal = cases[k].pose.inverse().apply(cases[k].local_goal);
                    for g in planner.gaps() {
                        if done == iters {
                            break;
                        }
                        let t = Instant::now();
                        let f = GapField::new(g, cfg.trajectory.sigma);
                        integrate(&f, V2::zeros(), &cfg.trajectory, &mut out);
                        black_box(score(&out, planner.egocircle(), goal, &cfg));
                        total += t.elapsed();
                        done += 1;
                    }
                }
                total
            })
        });
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
