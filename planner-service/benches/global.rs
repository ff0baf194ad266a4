//! Global planning time on the benchmark's known maps.
//!
//! `cargo bench -p planner-service --bench global`

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use interfaces::map::OccupancyMap;
use planner_service::global::{GlobalConfig, GlobalPlanner};

fn known(name: &str) -> OccupancyMap {
    OccupancyMap::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds").join(name)).unwrap()
}

/// A 720-beam scan from `origin` of radius `r`, with returns on the 120 degrees facing away from
/// the goal (so they never enclose the robot) and free rays elsewhere.
fn scan(origin: (f64, f64), r: f64) -> impl Iterator<Item = ((f64, f64), bool)> + Clone {
    (0..720).map(move |i| {
        let deg = i as f64 / 2.0;
        let a = deg.to_radians();
        ((origin.0 + r * a.cos(), origin.1 + r * a.sin()), (150.0..270.0).contains(&deg))
    })
}

fn bench(c: &mut Criterion) {
    let cfg = GlobalConfig::default();
    let office = known("office_known.yaml");
    let dense = known("dense_known.yaml");
    // Starts and goals of scenarios office 0 and 7 and dense 0 (worlds/scenarios.csv).
    let cases = [
        ("office_seed0", &office, (-2.34, 13.34), (17.44, 25.05)),
        ("office_seed7", &office, (-33.83, -28.41), (-7.72, -12.5)),
        ("dense_empty_room", &dense, (-9.0, 6.1996), (8.0, 4.6432)),
    ];
    let mut group = c.benchmark_group("global_plan");
    for (name, map, start, goal) in cases {
        let mut planner = GlobalPlanner::new(&cfg, Some(map), (0.0, 0.0)).unwrap();
        let path = planner.plan(start, goal).unwrap();
        let points = path.len();
        println!("{name}: {points} points, {} cells expanded", planner.expanded_cells());
        group.bench_function(name, |b| b.iter(|| planner.plan(black_box(start), black_box(goal)).map(|p| p.len())));
    }
    // A scan that changes obstacles every time (two radii in turn: rays clear the other arc),
    // then a plan that re-inflates the changed region.
    let mut planner = GlobalPlanner::new(&cfg, Some(&office), (0.0, 0.0)).unwrap();
    let (start, goal) = (cases[0].2, cases[0].3);
    planner.update_obstacles(start, scan(start, 4.5));
    assert!(planner.plan(start, goal).is_ok(), "the scan leaves the route open");
    let mut flip = false;
    group.bench_function("office_scan_update_and_replan", |b| {
        b.iter(|| {
            flip = !flip;
            planner.update_obstacles(start, scan(start, if flip { 4.0 } else { 4.5 }));
            planner.plan(black_box(start), black_box(goal)).map(|p| p.len())
        })
    });
    group.finish();

    c.bench_function("global_new_office", |b| b.iter(|| GlobalPlanner::new(&cfg, Some(&office), (0.0, 0.0)).is_ok()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
