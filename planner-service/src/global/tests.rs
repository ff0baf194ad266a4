use std::path::Path;

use interfaces::map::{FREE, OCCUPIED, OccupancyMap, UNKNOWN};
use proptest::prelude::*;

use super::*;

const RES: f64 = 0.1;

fn cfg() -> GlobalConfig {
    GlobalConfig::default()
}

/// A `w` x `h` m map at 0.1 m with its lower-left corner at the origin, every cell `fill`.
fn map(w: f64, h: f64, fill: u8) -> OccupancyMap {
    OccupancyMap::new((w / RES).round() as usize, (h / RES).round() as usize, RES, 0.0, 0.0, fill)
}

/// Fills the cells of the world rectangle [x0, x1) x [y0, y1) with `value`.
fn fill(m: &mut OccupancyMap, (x0, y0): (f64, f64), (x1, y1): (f64, f64), value: u8) {
    let (cx0, cy0) = m.cell_of(x0 + 1e-6, y0 + 1e-6);
    let (cx1, cy1) = m.cell_of(x1 - 1e-6, y1 - 1e-6);
    for y in cy0..=cy1 {
        for x in cx0..=cx1 {
            m.set(x, y, value);
        }
    }
}

/// A 10 x 10 m room split at y = 5 by a 0.2 m wall with a door 1 m wide at x = [6, 7).
fn two_rooms() -> OccupancyMap {
    let mut m = map(10.0, 10.0, FREE);
    fill(&mut m, (0.0, 5.0), (6.0, 5.2), OCCUPIED);
    fill(&mut m, (7.0, 5.0), (10.0, 5.2), OCCUPIED);
    m
}

fn worlds(name: &str) -> OccupancyMap {
    OccupancyMap::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds").join(name)).unwrap()
}

/// Distance from `p` to the nearest occupied cell's square of `m`.
fn wall_distance(m: &OccupancyMap, p: (f64, f64)) -> f64 {
    let res = m.resolution();
    let mut best = f64::INFINITY;
    for iy in 0..m.height() as i64 {
        for ix in 0..m.width() as i64 {
            if m.is_occupied(ix, iy) {
                let (cx, cy) = m.cell_center(ix, iy);
                let ex = ((p.0 - cx).abs() - res / 2.0).max(0.0);
                let ey = ((p.1 - cy).abs() - res / 2.0).max(0.0);
                best = best.min(ex.hypot(ey));
            }
        }
    }
    best
}

fn length(path: &[(f64, f64)]) -> f64 {
    path.windows(2).map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1)).sum()
}

/// Interior points stay outside the robot radius of every wall; the segments between them (grid
/// steps may pass the corner of two non-lethal cells) within half a diagonal cell of it; the
/// points are dense.
fn assert_clear_of_walls(m: &OccupancyMap, path: &[(f64, f64)], radius: f64) {
    let interior = &path[1..path.len() - 1];
    for &p in interior {
        let d = wall_distance(m, p);
        assert!(d > radius, "path point {p:?} is {d} m from a wall");
    }
    for w in interior.windows(2) {
        let step = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
        assert!(step <= RES * std::f64::consts::SQRT_2 + 1e-9, "points {w:?} too far apart");
        let mid = ((w[0].0 + w[1].0) / 2.0, (w[0].1 + w[1].1) / 2.0);
        let d = wall_distance(m, mid);
        assert!(d > radius - RES * std::f64::consts::FRAC_1_SQRT_2, "segment {w:?} is {d} m from a wall");
    }
}

#[test]
fn path_goes_through_the_door_and_keeps_the_robot_radius_from_walls() {
    let m = two_rooms();
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let path = p.plan((2.0, 2.0), (2.0, 8.0)).unwrap().to_vec();
    assert_eq!(path[0], (2.0, 2.0));
    assert_eq!(*path.last().unwrap(), (2.0, 8.0));
    let crossing = path.iter().find(|q| (5.0..5.2).contains(&q.1)).unwrap();
    assert!((6.2..6.8).contains(&crossing.0), "crosses the wall line at {crossing:?}, not in the door");
    // The door is 1 m wide: its middle is 0.5 m from both jambs, outside all inflation.
    assert!((crossing.0 - 6.5).abs() < 0.15, "keeps to the door's middle: {crossing:?}");
    assert_clear_of_walls(&m, &path, cfg().robot_radius);
    let direct = 2.0 * (4.5f64.powi(2) + 3.0f64.powi(2)).sqrt();
    assert!(length(&path) < direct * 1.05, "string pulling straightens the path: {} m", length(&path));
}

#[test]
fn narrow_doors_are_passable_down_to_the_robot_diameter() {
    // Door widths: 0.5 m leaves 0.05 m each side of the 0.2 m robot; 0.4 m leaves nothing.
    for (door, passable) in [(0.5, true), (0.4, false)] {
        let mut m = map(10.0, 10.0, FREE);
        fill(&mut m, (0.0, 5.0), (5.0, 5.2), OCCUPIED);
        fill(&mut m, (5.0 + door, 5.0), (10.0, 5.2), OCCUPIED);
        let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
        let r = p.plan((2.0, 2.0), (2.0, 8.0));
        assert_eq!(r.is_ok(), passable, "door {door} m: {r:?}");
    }
}

#[test]
fn a_closed_wall_gives_no_path() {
    let mut m = map(10.0, 10.0, FREE);
    fill(&mut m, (0.0, 5.0), (10.0, 5.1), OCCUPIED);
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    assert_eq!(p.plan((2.0, 2.0), (2.0, 8.0)), Err(PlanError::NoPath));
    assert!(p.path().is_empty());
    // A wall one cell thick drawn diagonally has no gap between its corners either.
    let mut m = map(10.0, 10.0, FREE);
    for i in 0..100 {
        m.set(i, i, OCCUPIED);
    }
    let mut p =
        GlobalPlanner::new(&GlobalConfig { robot_radius: 0.0, inflation_radius: 0.0, ..cfg() }, Some(&m), (0.0, 0.0))
            .unwrap();
    assert_eq!(p.plan((8.0, 2.0), (2.0, 8.0)), Err(PlanError::NoPath));
}

#[test]
fn unknown_cells_are_traversable() {
    // All unknown except a wall, like the benchmark's known maps.
    let mut m = map(10.0, 10.0, UNKNOWN);
    fill(&mut m, (4.0, 0.0), (4.2, 6.0), OCCUPIED);
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let path = p.plan((2.0, 2.0), (8.0, 2.0)).unwrap().to_vec();
    assert!(path.iter().any(|q| q.1 > 6.2), "goes around the wall through unknown space");
    assert_clear_of_walls(&m, &path, cfg().robot_radius);
    // With a cost on unknown cells the path detours through a known free lane along the top edge.
    let mut m = map(10.0, 10.0, UNKNOWN);
    fill(&mut m, (0.0, 9.0), (10.0, 10.0), FREE);
    let unknown_cost = GlobalConfig { unknown_cost: 20.0, ..cfg() };
    let mut p = GlobalPlanner::new(&unknown_cost, Some(&m), (0.0, 0.0)).unwrap();
    let path = p.plan((0.5, 8.0), (9.5, 8.0)).unwrap();
    assert!(path.iter().filter(|q| (3.0..7.0).contains(&q.0)).all(|q| q.1 >= 9.0));
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let path = p.plan((0.5, 8.0), (9.5, 8.0)).unwrap();
    assert!(path.iter().all(|q| (q.1 - 8.0).abs() < 0.1), "straight without the cost");
}

#[test]
fn without_a_map_the_grid_is_an_empty_window_around_the_start() {
    let mut p = GlobalPlanner::new(&cfg(), None, (3.0, -2.0)).unwrap();
    assert_eq!(p.size(), (400, 400));
    let (ox, oy) = p.origin();
    assert!((ox + 17.0).abs() < 1e-9 && (oy + 22.0).abs() < 1e-9, "origin ({ox}, {oy})");
    let path = p.plan((3.0, -2.0), (15.0, 10.0)).unwrap();
    assert!((length(path) - 12.0 * 2f64.sqrt()).abs() < 1e-6, "straight: {}", length(path));
    assert_eq!(p.plan((3.0, -2.0), (30.0, 0.0)), Err(PlanError::GoalOutsideGrid { x: 30.0, y: 0.0 }));
}

#[test]
fn a_scan_obstacle_blocks_the_door_and_ray_clearing_reopens_it() {
    let m = two_rooms();
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    p.plan((6.5, 2.0), (6.5, 8.0)).unwrap();
    // Returns across the door from a sensor below it.
    let sensor = (6.5, 3.0);
    let door: Vec<((f64, f64), bool)> = (0..10).map(|i| ((6.05 + i as f64 * 0.1, 5.15), true)).collect();
    let u = p.update_obstacles(sensor, door.iter().copied());
    assert_eq!((u.marked, u.ignored), (10, 0));
    assert_eq!(p.plan((6.5, 2.0), (6.5, 8.0)), Err(PlanError::NoPath));
    // The obstacle has gone: from closer to the door, rays now pass where its returns were to
    // returns on the far wall of the room above. A ray clears a mark only where it passes by the
    // return that made it (unit test in grid.rs).
    let from = (6.5, 4.0);
    let beyond = |&((x, y), _): &((f64, f64), bool)| {
        let k = (9.95 - from.1) / (y - from.1);
        ((from.0 + (x - from.0) * k, 9.95), true)
    };
    let through: Vec<((f64, f64), bool)> = door.iter().map(beyond).collect();
    let u = p.update_obstacles(from, through.iter().copied());
    assert_eq!(u.cleared, 10);
    let path = p.plan((6.5, 2.0), (6.5, 8.0)).unwrap();
    assert!(length(path) < 6.05, "straight through the door: {} m", length(path));
}

#[test]
fn ray_clearing_never_removes_known_walls_and_can_be_disabled() {
    let m = two_rooms();
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    // Rays through the wall (as if it were glass) and returns beyond it.
    let rays: Vec<((f64, f64), bool)> = (0..40).map(|i| ((2.0 + i as f64 * 0.1, 9.0), i % 2 == 0)).collect();
    let u = p.update_obstacles((3.0, 2.0), rays.iter().copied());
    assert_eq!(u.cleared, 0);
    p.plan((2.0, 2.0), (2.0, 8.0)).unwrap();
    assert_eq!(p.is_lethal((3.0, 5.1)), Some(true), "the known wall stands");

    let no_clearing = GlobalConfig { obstacle_clear_by_raytrace: false, ..cfg() };
    let mut p = GlobalPlanner::new(&no_clearing, Some(&m), (0.0, 0.0)).unwrap();
    p.update_obstacles((6.5, 3.0), [((6.5, 5.1), true)]);
    let u = p.update_obstacles((6.5, 3.0), [((6.5, 9.9), true)]);
    assert_eq!(u.cleared, 0);
    let _ = p.plan((2.0, 2.0), (2.0, 8.0));
    assert_eq!(p.is_lethal((6.5, 5.1)), Some(true));
    p.clear_scan_obstacles();
    p.plan((2.0, 2.0), (2.0, 8.0)).unwrap();
    assert_eq!(p.is_lethal((6.5, 5.1)), Some(false));
}

#[test]
fn points_out_of_the_grid_and_non_finite_points_are_ignored() {
    let mut p = GlobalPlanner::new(&cfg(), None, (0.0, 0.0)).unwrap();
    let pts = [((f64::NAN, 1.0), true), ((1e9, 0.0), true), ((f64::INFINITY, 0.0), false), ((1.0, 1.0), true)];
    let u = p.update_obstacles((0.0, 0.0), pts);
    assert_eq!((u.marked, u.ignored), (1, 2));
    let u = p.update_obstacles((f64::NAN, 0.0), pts);
    assert_eq!((u.marked, u.cleared), (0, 0), "no rays from an unknown origin; marks are kept");
}

#[test]
fn a_goal_in_an_obstacle_is_moved_to_the_nearest_free_cell_or_refused() {
    let mut m = map(10.0, 10.0, FREE);
    fill(&mut m, (4.0, 4.0), (6.0, 6.0), OCCUPIED);
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    // 0.1 m from the block: lethal; the nearest non-lethal cell is 0.25 m from it.
    let path = p.plan((2.0, 5.05), (3.95, 5.05)).unwrap();
    let end = *path.last().unwrap();
    assert!((end.0 - 3.75).abs() < 1e-9 && (end.1 - 5.05).abs() < 1e-9, "snapped to {end:?}");
    // Inside the block, 1 m from its edges: refused.
    assert_eq!(p.plan((2.0, 5.0), (5.05, 5.05)), Err(PlanError::GoalInObstacle { x: 5.05, y: 5.05 }));
    let no_snap = GlobalConfig { goal_snap_radius: 0.0, ..cfg() };
    let mut p = GlobalPlanner::new(&no_snap, Some(&m), (0.0, 0.0)).unwrap();
    assert!(matches!(p.plan((2.0, 5.05), (3.95, 5.05)), Err(PlanError::GoalInObstacle { .. })));
}

#[test]
fn a_start_in_lethal_space_or_in_a_scan_obstacle_still_plans() {
    let m = two_rooms();
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    // 0.05 m below the wall.
    let path = p.plan((3.0, 4.95), (2.0, 8.0)).unwrap().to_vec();
    assert_eq!(path[0], (3.0, 4.95));
    let first_clear = path.iter().position(|&q| p.is_lethal(q) == Some(false)).unwrap();
    assert!(first_clear <= 3, "leaves lethal space at once");
    assert!(path[first_clear..].iter().all(|&q| p.is_lethal(q) == Some(false)), "never goes back in");
    // A scan return on the robot's own cell.
    p.update_obstacles((2.0, 2.0), [((2.0, 2.0), true)]);
    assert!(p.plan((2.0, 2.0), (2.0, 8.0)).is_ok());
}

#[test]
fn bad_coordinates_are_errors() {
    let mut p = GlobalPlanner::new(&cfg(), Some(&two_rooms()), (0.0, 0.0)).unwrap();
    assert!(matches!(p.plan((f64::NAN, 1.0), (2.0, 8.0)), Err(PlanError::StartOutsideGrid { .. })));
    assert!(matches!(p.plan((2.0, 2.0), (2.0, f64::INFINITY)), Err(PlanError::GoalOutsideGrid { .. })));
    assert!(matches!(p.plan((-0.01, 2.0), (2.0, 8.0)), Err(PlanError::StartOutsideGrid { .. })));
    assert!(matches!(p.plan((2.0, 2.0), (10.0, 8.0)), Err(PlanError::GoalOutsideGrid { .. })));
    let same_cell = p.plan((2.01, 2.01), (2.02, 2.03)).unwrap();
    assert_eq!(same_cell, &[(2.01, 2.01), (2.02, 2.03)]);
}

#[test]
fn construction_errors_name_the_problem() {
    let e = GlobalPlanner::new(&cfg(), None, (f64::NAN, 0.0)).unwrap_err();
    assert!(matches!(e, GlobalError::InvalidCenter { .. }), "{e}");
    let huge = GlobalConfig { window_size: 1000.0, ..cfg() };
    let e = GlobalPlanner::new(&huge, None, (0.0, 0.0)).unwrap_err().to_string();
    assert!(e.contains("global.max_cells") && e.contains("10000 x 10000"), "{e}");
    let bad = GlobalConfig { resolution: -1.0, ..cfg() };
    let e = GlobalPlanner::new(&bad, None, (0.0, 0.0)).unwrap_err().to_string();
    assert!(e.contains("global.resolution"), "{e}");
    let broken = OccupancyMap::new(10, 10, f64::NAN, 0.0, 0.0, FREE);
    let e = GlobalPlanner::new(&cfg(), Some(&broken), (0.0, 0.0)).unwrap_err();
    assert!(matches!(e, GlobalError::InvalidMap(_)), "{e}");
    let empty = OccupancyMap::new(0, 10, 0.1, 0.0, 0.0, FREE);
    assert!(matches!(GlobalPlanner::new(&cfg(), Some(&empty), (0.0, 0.0)), Err(GlobalError::InvalidMap(_))));
}

#[test]
fn plans_are_deterministic() {
    let m = worlds("office_known.yaml");
    let mut a = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let mut b = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let scan: Vec<((f64, f64), bool)> = (0..20).map(|i| ((0.0 + i as f64 * 0.1, 18.0), true)).collect();
    for p in [&mut a, &mut b] {
        p.update_obstacles((1.0, 15.0), scan.iter().copied());
    }
    let first = a.plan((-2.34, 13.34), (17.44, 25.05)).unwrap().to_vec();
    assert_eq!(b.plan((-2.34, 13.34), (17.44, 25.05)).unwrap(), &first[..]);
    // Planning something else in between leaves no trace.
    a.plan((-33.83, -28.41), (-7.72, -12.5)).unwrap();
    assert_eq!(a.plan((-2.34, 13.34), (17.44, 25.05)).unwrap(), &first[..]);
}

#[test]
fn the_office_rooms_are_connected_on_the_known_map() {
    let m = worlds("office_known.yaml");
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    // Scenario starts and goals of the benchmark; the resampling at 0.1 m is one to one here.
    for (start, goal) in [((-2.34, 13.34), (17.44, 25.05)), ((-33.83, -28.41), (-7.72, -12.5))] {
        let path = p.plan(start, goal).unwrap().to_vec();
        let direct = (goal.0 - start.0).hypot(goal.1 - start.1);
        let len = length(&path);
        assert!(len >= direct - 1e-9 && len < 3.0 * direct, "{start:?} -> {goal:?}: {len} m for {direct} m");
        for &q in &path[1..path.len() - 1] {
            assert_eq!(p.is_lethal(q), Some(false), "{q:?}");
        }
    }
}

#[test]
fn the_empty_dense_room_gives_a_straight_path() {
    let m = worlds("dense_known.yaml");
    let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
    let (start, goal) = ((-9.0, 6.1996), (8.0, 4.6432));
    let path = p.plan(start, goal).unwrap();
    let direct = (goal.0 - start.0).hypot(goal.1 - start.1);
    assert!(length(path) < direct + 0.05, "{} m for {direct} m", length(path));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn paths_among_random_boxes_keep_clear_of_walls(
        boxes in proptest::collection::vec((0.0f64..6.0, 0.0f64..6.0, 0.1f64..1.5, 0.1f64..1.5), 0..8),
        start in (0.3f64..5.7, 0.3f64..5.7),
        goal in (0.3f64..5.7, 0.3f64..5.7),
    ) {
        let mut m = map(6.0, 6.0, FREE);
        for &(x, y, w, h) in &boxes {
            fill(&mut m, (x, y), ((x + w).min(6.0), (y + h).min(6.0)), OCCUPIED);
        }
        let mut p = GlobalPlanner::new(&cfg(), Some(&m), (0.0, 0.0)).unwrap();
        prop_assume!(p.is_lethal(start) == Some(false) && p.is_lethal(goal) == Some(false));
        match p.plan(start, goal) {
            Ok(path) => {
                let path = path.to_vec();
                prop_assert_eq!(path[0], start);
                prop_assert_eq!(*path.last().unwrap(), goal);
                assert_clear_of_walls(&m, &path, cfg().robot_radius);
                // Same inputs, same path.
                prop_assert_eq!(p.plan(start, goal).unwrap(), &path[..]);
            }
            Err(e) => prop_assert_eq!(e, PlanError::NoPath),
        }
    }

    #[test]
    fn arbitrary_coordinates_never_panic(
        start in (any::<f64>(), any::<f64>()),
        goal in (any::<f64>(), any::<f64>()),
        origin in (any::<f64>(), any::<f64>()),
        hit in (any::<f64>(), any::<f64>()),
    ) {
        let small = GlobalConfig { window_size: 4.0, ..cfg() };
        let mut p = GlobalPlanner::new(&small, None, (0.0, 0.0)).unwrap();
        p.update_obstacles(origin, [(hit, true), (hit, false)]);
        let _ = p.plan(start, goal);
        let _ = p.plan((0.1, 0.1), goal);
        let _ = local_goal(p.path(), start, 3.0, |_| true);
    }
}

#[test]
fn a_map_resolution_outside_the_physical_range_is_refused_at_once() {
    // 20 x 20 cells of 1e-12 m: resampling used to walk about 1e21 map cells per grid cell.
    for res in [1e-12, 1e-4, 1e3] {
        let tiny = OccupancyMap::new(20, 20, res, 0.0, 0.0, FREE);
        let e = GlobalPlanner::new(&cfg(), Some(&tiny), (0.0, 0.0)).unwrap_err();
        assert!(matches!(e, GlobalError::InvalidMap(_)), "{e}");
        assert!(e.to_string().contains("resolution"), "{e}");
    }
}

#[test]
fn a_map_much_finer_than_the_grid_is_resampled_within_its_own_cells() {
    // 2 x 2 cells of 1 mm, occupied at (1, 1), under a 0.05 m grid: one grid cell, occupied;
    // the resampling stays within the map's 4 cells.
    let mut fine = OccupancyMap::new(2, 2, 1e-3, 0.0, 0.0, FREE);
    fine.set(1, 1, OCCUPIED);
    let g = GlobalPlanner::new(&cfg(), Some(&fine), (0.0, 0.0)).unwrap();
    assert_eq!(g.size(), (1, 1));
    assert_eq!(g.grid.flags(0) & grid::STATIC, grid::STATIC);
}
