//! Everything the daemon's planning thread does besides IPC allocates nothing after warm-up:
//! the daemon's planning cycle (`planner_service::cycle::PlannerCycle`: taking in goals, scans
//! and odometry, the navigator with the Potential Gap planner; building the command, trajectory,
//! status and gaps messages), the flight recorder, the global request/answer exchange through the triple buffers and the event queue,
//! closed-loop on a benchmark world for many cycles, goals, preemption and rejected input
//! included, and the localisation path (a map -> odom transform taken, a map-frame goal
//! converted, the transform going stale).
//!
//! The thread never enables the reserved pool, so every allocation, however small, reaches the
//! heap and is counted: in the daemon the pool would serve a small one unseen (the daemon's own
//! check is that pool allocations equal loans; this test needs no loans at all).

#[allow(dead_code)] // only `worlds_dir` and the worlds are used here
mod common;

use common::world_scans::{BENCH_WORLDS, OneEach, worlds_dir};
use heapless::spsc::Queue;
use interfaces::msg::{
    Gaps, GoalFrame, LaserScan, Localization, NavGoal, Odometry, Pose2D, Trajectory, Twist2D, gap_flags,
};
use interfaces::rt::{AllocWindow, RtAllocator, thread_pool_allocs};
use planner_service::config::ServiceConfig;
use planner_service::cycle::{self, AllocCounts, CycleFigures, CycleInputs, PlannerCycle, ThreadGlobal};
use planner_service::flight::FlightRecorder;
use planner_service::global::GlobalPlanner;
use planner_service::nav::{GlobalRequest, GlobalResult, MAX_PATH_POINTS, NavEvent, run_global};
use sim_feeder::config::LidarConfig;
use sim_feeder::lidar::Lidar;
use sim_feeder::world::World;
use triple_buffer::triple_buffer;

#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

/// The daemon's warm-up.
const WARMUP_CYCLES: u64 = interfaces::rt::warmup::PLANNER;
/// 40 s at the default rate.
const CYCLES: u64 = 800;

#[test]
fn the_navigator_and_the_daemon_glue_allocate_nothing_after_warm_up() {
    // A fresh thread: nothing of the test harness runs on it, and it never uses the pool.
    let report = std::thread::spawn(run).join().unwrap();
    let Report { localization_events, heap_after_warmup, worst_cycle, pool, cycles_planned, moved_m, statuses, gaps } =
        report;
    assert_eq!(localization_events, 2, "the localisation path ran: a first transform, then stale");
    assert!(statuses.iter().any(|s| s.goal_id == 2 && s.state == interfaces::msg::PlannerState::Navigating.code()));
    assert_eq!(pool, 0, "the pool is disabled on this thread");
    assert_eq!(heap_after_warmup, 0, "allocations after warm-up; the first in cycle {worst_cycle:?}");
    // The loop really drove: the planner planned most cycles and the robot went somewhere.
    assert!(cycles_planned > CYCLES / 2, "planned in only {cycles_planned} cycles");
    assert!(moved_m > 3.0, "the robot moved only {moved_m:.2} m");
    assert!(statuses.iter().all(|s| s.cycle_heap_allocs == 0 && s.cycle_pool_allocs == 0 && s.cycle_loans == 0));
    // The gaps message reports what the status counts, and a chosen gap is flagged as such.
    let mut switched = 0;
    for (s, g) in statuses.iter().zip(&gaps) {
        assert_eq!((g.cycle, g.stamp_ns), (s.cycle, s.stamp_ns));
        assert_eq!(g.gap_count, s.gaps, "cycle {}", s.cycle);
        if let Some(c) = g.valid_gaps().get(g.chosen as usize) {
            assert!(c.flags & gap_flags::CHOSEN != 0 && c.flags & gap_flags::FEASIBLE != 0);
            switched += 1;
        }
    }
    assert!(switched > 10, "a gap was chosen in only {switched} cycles");
    // Ages of the inputs at the command: this loop sends both every cycle, stamped now, so they
    // are 0 except where one is rejected (the empty scan of cycle 500, the odometry jump of
    // cycle 600): the input planned with is then the previous cycle's, one period old.
    let late: Vec<_> = statuses[WARMUP_CYCLES as usize..]
        .iter()
        .filter(|s| s.odom_age_ns != 0 || s.scan_age_ns != 0)
        .map(|s| (s.cycle, s.scan_age_ns, s.odom_age_ns))
        .collect();
    assert_eq!(late, [(500, 50_000_000, 0), (600, 0, 50_000_000)]);
}

/// [`OneEach`] and a localisation message.
struct WithLocalization<'a> {
    each: OneEach<'a>,
    loc: Option<&'a Localization>,
}

impl CycleInputs for WithLocalization<'_> {
    fn goals(&mut self, take: &mut dyn FnMut(&NavGoal)) {
        self.each.goals(take);
    }

    fn scans(&mut self, take: &mut dyn FnMut(&LaserScan)) {
        self.each.scans(take);
    }

    fn odometry(&mut self, take: &mut dyn FnMut(&Odometry)) {
        self.each.odometry(take);
    }

    fn localizations(&mut self, take: &mut dyn FnMut(&Localization)) {
        self.loc.into_iter().for_each(take);
    }
}

struct Report {
    /// The first transform taken, and it going stale.
    localization_events: u32,
    heap_after_warmup: u64,
    worst_cycle: Option<(u64, u64)>,
    pool: u64,
    cycles_planned: u64,
    moved_m: f64,
    statuses: Vec<interfaces::msg::PlannerStatus>,
    gaps: Vec<Gaps>,
}

fn run() -> Report {
    let pool_at_start = thread_pool_allocs();
    let cfg = ServiceConfig::default();
    let (file, start, goal) = BENCH_WORLDS[0];
    let world = World::load(&worlds_dir().join(file)).expect("world loads");
    let mut lidar = Lidar::new(&LidarConfig::default(), 3).expect("lidar");
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    let dt = 1.0 / cfg.rate_hz;

    // What the daemon sets up before its first cycle.
    let mut planner = PlannerCycle::new(&cfg);
    let mut global = GlobalPlanner::new(&cfg.global, None, (0.0, 0.0)).unwrap();
    let (req_in, mut req_out) = triple_buffer(&GlobalRequest::new(cfg.planner.egocircle.bins));
    let (mut res_in, res_out) = triple_buffer(&GlobalResult::new(MAX_PATH_POINTS));
    // The global side is served in-line below; waking this thread is harmless.
    let mut link = ThreadGlobal { requests: req_in, results: res_out, worker: std::thread::current() };
    let mut events: Box<Queue<NavEvent, 512>> = Box::new(Queue::new());
    let (mut events_in, mut events_out) = events.split();
    let mut flight = FlightRecorder::new(100);
    let mut trajectory = Box::new(Trajectory::EMPTY);
    let mut statuses = Vec::with_capacity(CYCLES as usize);
    let mut gaps_msg = Box::new(Gaps::EMPTY);
    let mut gaps = Vec::with_capacity(CYCLES as usize);

    // The simulated side (not measured).
    let mut pose = Pose2D { x: start.0, y: start.1, yaw: (goal.1 - start.1).atan2(goal.0 - start.0) };
    let mut twist = Twist2D::default();
    let mut scan_in = Box::new(LaserScan::EMPTY);
    let mut moved_m = 0.0;

    let mut heap_after_warmup = 0;
    let mut worst_cycle = None;
    let mut cycles_planned = 0;
    let mut carry = AllocCounts::default();
    let mut localization_events = 0;
    for k in 1..=CYCLES {
        let now = 1_000_000_000 + k * period_ns;
        lidar.fill(&world, &pose, now, k, &mut scan_in);
        if k == 500 {
            // Rejected input after warm-up: a scan without beams and an odometry jump.
            scan_in.beam_count = 0;
        }
        let jump = if k == 600 { 5.0 } else { 0.0 };
        let odom = Odometry { stamp_ns: now, seq: k, pose: Pose2D { x: pose.x + jump, ..pose }, twist };
        let goal_msg = match k {
            1 => Some(NavGoal { stamp_ns: now, goal_id: 1, x: goal.0, y: goal.1, ..Default::default() }),
            // A new goal, in the map frame, preempts the first one after warm-up.
            300 => Some(NavGoal {
                stamp_ns: now,
                goal_id: 2,
                x: goal.0,
                y: goal.1 - 1.0,
                frame: GoalFrame::Map.code(),
                ..Default::default()
            }),
            _ => None,
        };

        // --- the daemon's cycle, without its subscribers and publishers ---------------------
        let window = AllocWindow::start();
        let rec = Some(flight.begin(now));
        // A localiser from cycle 250 to 700 (the identity: the odom frame is the map here, so the
        // drive is as without one); then its transform goes stale, 2 s later, after warm-up.
        let loc =
            (250..700).contains(&k).then(|| Localization { stamp_ns: now, seq: k, quality: 1.0, ..Default::default() });
        let mut inputs = WithLocalization {
            each: OneEach { goal: goal_msg.as_ref(), scan: &scan_in, odom: &odom },
            loc: loc.as_ref(),
        };
        let out = planner.step(now, &mut inputs, &mut link, rec);
        let cmd = cycle::command_message(now, k, &out);
        cycle::fill_trajectory(&mut trajectory, now, &out, planner.nav());
        let allocs = AllocCounts::since(&window).plus(std::mem::take(&mut carry));
        if k > WARMUP_CYCLES {
            heap_after_warmup += allocs.heap;
            if allocs.heap > 0 && worst_cycle.is_none() {
                worst_cycle = Some((k, allocs.heap));
            }
        }
        let status_window = AllocWindow::start();
        let input_ages_ns = cycle::input_ages(planner.nav(), now);
        let figures = CycleFigures { cycle: k, compute_ns: 1, allocs, input_ages_ns, ..Default::default() };
        let status = cycle::status_message(now, &out, planner.nav(), &figures);
        cycle::fill_gaps(&mut gaps_msg, now, k, &out, planner.nav());
        if let Some(r) = flight.records_mut_last() {
            r.outputs(&cmd, &status);
        }
        planner.nav_mut().drain_events(|e| {
            let _ = events_in.enqueue(e);
        });
        // The global thread's work, here in-line (the daemon's global thread allocates nothing
        // either).
        if req_out.update() {
            let req = req_out.peek_output_buffer();
            if req.seq != 0 {
                run_global(&mut global, req, res_in.input_buffer_mut());
                res_in.publish();
            }
        }
        carry = AllocCounts::since(&status_window);
        // --- end of the measured cycle -----------------------------------------------------

        statuses.push(status);
        gaps.push(*gaps_msg);
        while let Some(e) = events_out.dequeue() {
            localization_events +=
                u32::from(matches!(e, NavEvent::LocalizationStarted { .. } | NavEvent::LocalizationStale { .. }));
        }
        cycles_planned += u64::from(out.planned);
        // Move the simulated base by the command (body-frame velocities).
        let (s, c) = pose.yaw.sin_cos();
        let (dx, dy) = ((cmd.v_x * c - cmd.v_y * s) * dt, (cmd.v_x * s + cmd.v_y * c) * dt);
        pose = Pose2D { x: pose.x + dx, y: pose.y + dy, yaw: pose.yaw + cmd.omega * dt };
        twist = Twist2D { v_x: cmd.v_x, v_y: cmd.v_y, omega: cmd.omega };
        moved_m += dx.hypot(dy);
    }
    Report {
        localization_events,
        heap_after_warmup: heap_after_warmup + carry.heap,
        worst_cycle,
        pool: thread_pool_allocs() - pool_at_start,
        cycles_planned,
        moved_m,
        statuses,
        gaps,
    }
}
