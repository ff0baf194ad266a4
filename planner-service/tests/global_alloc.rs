//! The global planner allocates everything at construction: scans and plans, including failing
//! ones, make no heap allocation at all.

use std::path::Path;

use interfaces::map::OccupancyMap;
use interfaces::rt::{AllocWindow, RtAllocator};
use planner_service::global::{GlobalConfig, GlobalPlanner, PlanError, local_goal};

#[global_allocator]
static A: RtAllocator = RtAllocator;

/// A 360-beam scan from `origin` of radius `r`: returns on the quarter from 180 to 270 degrees,
/// free rays elsewhere.
fn scan(origin: (f64, f64), r: f64) -> impl Iterator<Item = ((f64, f64), bool)> + Clone {
    (0..360).map(move |i| {
        let a = (i as f64).to_radians();
        ((origin.0 + r * a.cos(), origin.1 + r * a.sin()), (180..270).contains(&i))
    })
}

#[test]
fn scans_and_plans_never_allocate_after_construction() {
    let map_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds/office_known.yaml");
    let map = OccupancyMap::load(&map_path).unwrap();
    let mut planner = GlobalPlanner::new(&GlobalConfig::default(), Some(&map), (0.0, 0.0)).unwrap();
    let mut window = GlobalPlanner::new(&GlobalConfig::default(), None, (0.0, 0.0)).unwrap();
    let routes = [((-2.34, 13.34), (17.44, 25.05)), ((-33.83, -28.41), (-7.72, -12.5))];

    let w = AllocWindow::start();
    let mut ok = 0;
    for round in 0..3 {
        for &(start, goal) in &routes {
            // A scan around the start (new marks, then clearing by the next round's rays) and a
            // plan, which re-inflates the changed region first.
            planner.update_obstacles(start, scan(start, 1.5 + round as f64 * 0.5));
            if let Ok(path) = planner.plan(start, goal) {
                ok += 1;
                let _ = local_goal(path, start, 5.0, |p| p.0.is_finite());
            }
        }
    }
    // Failures allocate nothing either (no error formatting happens here).
    let nan_start = planner.plan((f64::NAN, 0.0), (0.0, 0.0)).err();
    let far_goal = planner.plan((-2.34, 13.34), (1e6, 0.0)).err();
    window.update_obstacles((0.0, 0.0), scan((0.0, 0.0), 3.0));
    window.update_obstacles((0.0, 0.0), scan((0.0, 0.0), 2.0));
    // A closed ring of returns around the goal leaves no way in.
    window.update_obstacles(
        (5.0, 5.0),
        (0..720).map(|i| {
            let a = (i as f64 / 2.0).to_radians();
            ((5.0 + 0.8 * a.cos(), 5.0 + 0.8 * a.sin()), true)
        }),
    );
    let enclosed = window.plan((-5.0, -5.0), (5.0, 5.0)).err();
    let open = window.plan((-5.0, -5.0), (-5.0, 5.0)).is_ok();
    window.clear_scan_obstacles();
    let heap = w.heap_allocs();

    assert_eq!(heap, 0, "heap allocations after construction");
    assert_eq!(ok, 6, "every route planned");
    assert!(matches!(nan_start, Some(PlanError::StartOutsideGrid { .. })));
    assert!(matches!(far_goal, Some(PlanError::GoalOutsideGrid { .. })));
    assert_eq!(enclosed, Some(PlanError::NoPath));
    assert!(open);
}
