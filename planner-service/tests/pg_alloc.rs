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
    PlanInput { scan: Some(&c.scan), pose: c.pose, local_goal: c.local_goal, velocity: Default::default() }
}

#[test]
fn a_planning_cycle_after_warm_up_performs_zero_heap_allocations() {
    for fov in [360.0, 60.0] {
        let cases = situations(BENCH_WORLDS, fov, 12);
        assert!(cases.len() >= 40, "enough free poses in the worlds: {}", cases.len());
        for cfg in [PgConfig::default(), PgConfig::holonomic()] {
            let mut planner = Planner::new(cfg);
            let mut dwa = DwaPlanner::new(PgConfig::default(), DwaConfig::default(), 0.05);
            let first = &cases[0];
            planner.plan(&input(first));
            dwa.plan(&input(first));
            let window = AllocWindow::start();
            let mut gaps = 0;
            for c in &cases {
                gaps += planner.plan(&input(c)).gaps;
                dwa.plan(&input(c));
            }
            assert_eq!(window.heap_allocs(), 0, "heap allocations in {} cycles at {fov} deg", 2 * cases.len());
            assert!(gaps > cases.len() as u32, "the scans are realistic: gaps were found");
        }
    }
}
