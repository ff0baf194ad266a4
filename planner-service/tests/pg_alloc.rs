//! The planner core performs no heap allocation in a planning cycle after the first, on
//! realistic scans ray-cast from the benchmark worlds, measured with the counting allocator.

mod common;

use common::world_scans::{BENCH_WORLDS, Situation, situations};
use interfaces::rt::{AllocWindow, RtAllocator};
use planner_service::dwa::{DwaConfig, DwaPlanner};
use planner_service::pg::{PgConfig, PlanInput, Planner};

#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

fn input(c: &Situation) -> PlanInput<'_> {
    PlanInput { scan: Some(&c.scan), pose: c.pose, local_goal: c.local_goal, velocity: Default::default(), path: &[] }
}

/// A global path for the DWA's path critic: from 1 m behind the robot through it to 1 m past
/// the local goal, every 5 cm.
fn straight_path(c: &Situation) -> Vec<(f64, f64)> {
    let (from, to) = (c.pose.pos(), c.local_goal);
    let d = to - from;
    let n = d.norm().max(1e-6);
    let u = d / n;
    let steps = ((n + 2.0) / 0.05) as usize;
    (0..=steps).map(|k| from - u + u * (k as f64 * 0.05)).map(|p| (p.x, p.y)).collect()
}

#[test]
fn a_planning_cycle_after_warm_up_performs_zero_heap_allocations() {
    for fov in [360.0, 60.0] {
        let cases = situations(BENCH_WORLDS, fov, 12);
        assert!(cases.len() >= 40, "enough free poses in the worlds: {}", cases.len());
        for cfg in [PgConfig::default(), PgConfig::holonomic()] {
            let mut planner = Planner::new(cfg);
            let mut dwa = DwaPlanner::new(PgConfig::default(), DwaConfig::default(), 0.05);
            let paths: Vec<_> = cases.iter().map(straight_path).collect();
            let first = &cases[0];
            planner.plan(&input(first));
            dwa.plan(&PlanInput { path: &paths[0], ..input(first) });
            let window = AllocWindow::start();
            let mut gaps = 0;
            for (c, path) in cases.iter().zip(&paths) {
                gaps += planner.plan(&input(c)).gaps;
                dwa.plan(&PlanInput { path, ..input(c) });
            }
            assert_eq!(window.heap_allocs(), 0, "heap allocations in {} cycles at {fov} deg", 2 * cases.len());
            assert!(gaps > cases.len() as u32, "the scans are realistic: gaps were found");
        }
    }
}
