//! Tests of the world: every caster against the plain traversal and brute force, the clearance
//! and bumper against brute force, the distance transform, and loading.

use super::sweep::SWEEP_ANGLE_MARGIN;
use super::traversal::floor_i64;
use super::*;
use interfaces::geometry::{Footprint, fast_atan2};
use interfaces::map::FREE;
use interfaces::msg::Pose2D;
use proptest::prelude::*;

/// A map of `w` x `h` cells of `res` metres with the origin at (0, 0).
fn empty(w: usize, h: usize, res: f64) -> OccupancyMap {
    OccupancyMap::new(w, h, res, 0.0, 0.0, FREE)
}

/// True distance along a ray to the nearest occupied cell (slab test against every cell).
fn brute_force_cast(world: &World, ox: f64, oy: f64, dx: f64, dy: f64, max_range: f64) -> f64 {
    let m = world.map();
    let res = m.resolution();
    let mut best = f64::INFINITY;
    for iy in 0..m.height() as i64 {
        for ix in 0..m.width() as i64 {
            if !world.is_occupied(ix, iy) {
                continue;
            }
            let (x0, y0) = (ix as f64 * res, iy as f64 * res);
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            for (o, d, lo, hi) in [(ox, dx, x0, x0 + res), (oy, dy, y0, y0 + res)] {
                if d == 0.0 {
                    if o < lo || o > hi {
                        t0 = f64::INFINITY;
                    }
                } else {
                    let (a, b) = ((lo - o) / d, (hi - o) / d);
                    t0 = t0.max(a.min(b));
                    t1 = t1.min(a.max(b));
                }
            }
            if t0 <= t1 && t0 < best {
                best = t0;
            }
        }
    }
    if best <= max_range { best } else { f64::INFINITY }
}

fn brute_force_clearance(world: &World, fp: &Footprint, pose: &Pose2D) -> f64 {
    let m = world.map();
    let res = m.resolution();
    let mut best = f64::INFINITY;
    for iy in 0..m.height() as i64 {
        for ix in 0..m.width() as i64 {
            if world.is_occupied(ix, iy) {
                let (x0, y0) = (ix as f64 * res, iy as f64 * res);
                best = best.min(fp.distance_to_box(pose, x0, y0, x0 + res, y0 + res));
            }
        }
    }
    best
}

#[test]
fn a_ray_hits_a_wall_at_the_known_distance() {
    // 10 m x 10 m at 0.05 m, wall cells from x = 7.0 m.
    let mut m = empty(200, 200, 0.05);
    for iy in 0..200 {
        m.set(140, iy, OCCUPIED);
    }
    let w = World::from_map(m);
    let r = w.cast(2.0, 5.0, 1.0, 0.0, 20.0);
    assert!((r - 5.0).abs() < 1e-9, "{r}");
    // At 60 degrees the slant distance is 5 / cos(60 deg) = 10.
    let a = 60f64.to_radians();
    let r = w.cast(2.0, 1.0, a.cos(), a.sin(), 20.0);
    assert!((r - 10.0).abs() < 1e-9, "{r}");
    assert_eq!(w.cast(2.0, 5.0, 1.0, 0.0, 4.9), f64::INFINITY, "beyond range: no return");
    assert_eq!(w.cast(2.0, 5.0, -1.0, 0.0, 20.0), f64::INFINITY, "away from the wall");
}

#[test]
fn rays_at_a_disc_return_the_distance_to_its_cells() {
    // A disc of radius 1 m at (5, 5) rasterised at 0.02 m: every ray from (1, 5) that hits
    // it reads within one cell diagonal of the analytic circle.
    let res = 0.02;
    let mut m = empty(500, 500, res);
    for iy in 0..500 {
        for ix in 0..500 {
            let (cx, cy) = m.cell_center(ix, iy);
            if (cx - 5.0).hypot(cy - 5.0) <= 1.0 {
                m.set(ix, iy, OCCUPIED);
            }
        }
    }
    let w = World::from_map(m);
    for k in -10..=10 {
        let a = k as f64 * 0.02;
        let (dx, dy) = (a.cos(), a.sin());
        // Ray (1,5) + t d against the circle |p - (5,5)| = 1.
        let (fx, fy) = (1.0 - 5.0, 0.0);
        let b = fx * dx + fy * dy;
        let c = fx * fx + fy * fy - 1.0;
        let t = -b - (b * b - c).sqrt();
        let r = w.cast(1.0, 5.0, dx, dy, 10.0);
        assert!((r - t).abs() <= res * std::f64::consts::SQRT_2, "angle {a}: {r} vs {t}");
        assert!((r - brute_force_cast(&w, 1.0, 5.0, dx, dy, 10.0)).abs() < 1e-9);
    }
}

#[test]
fn a_ray_starting_in_an_obstacle_reads_zero_and_rays_outside_the_map_find_it() {
    let mut m = empty(10, 10, 0.1);
    m.set(5, 5, OCCUPIED);
    let w = World::from_map(m);
    assert_eq!(w.cast(0.55, 0.55, 1.0, 0.0, 5.0), 0.0);
    // From outside the map (x < 0), heading in.
    let r = w.cast(-1.0, 0.55, 1.0, 0.0, 5.0);
    assert!((r - 1.5).abs() < 1e-9, "{r}");
    assert_eq!(w.cast(-1.0, 0.55, -1.0, 0.0, 5.0), f64::INFINITY);
    assert_eq!(w.cast(f64::NAN, 0.5, 1.0, 0.0, 5.0), f64::INFINITY);
}

#[test]
fn accelerated_casts_equal_plain_traversal_on_the_bundled_worlds() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
    for name in ["dense_0.yaml", "office_3.yaml", "sector.yaml"] {
        let w = World::load(&root.join(name)).unwrap();
        let (x0, y0, x1, y1) = w.bounds();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20_000 {
            let (ox, oy) = (x0 - 1.0 + rnd() * (x1 - x0 + 2.0), y0 - 1.0 + rnd() * (y1 - y0 + 2.0));
            let a = rnd() * std::f64::consts::TAU;
            let (dx, dy) = (a.cos(), a.sin());
            let fast = w.cast(ox, oy, dx, dy, 8.0);
            let plain = w.cast_plain(ox, oy, dx, dy, 8.0);
            assert_eq!(fast.to_bits(), plain.to_bits(), "{name}: ray ({ox}, {oy}) at {a}");
        }
        // Whole scans as the lidar casts them (bundled fans), against ray-by-ray traversal.
        let mut out = vec![0.0; 3840];
        for _ in 0..40 {
            let (ox, oy) = (x0 + rnd() * (x1 - x0), y0 + rnd() * (y1 - y0));
            let (yaw, fov) = (rnd() * 7.0, if rnd() < 0.5 { std::f64::consts::TAU } else { 1.0 + rnd() * 5.0 });
            let n = if rnd() < 0.5 { 3840 } else { 640 };
            let inc = if fov >= std::f64::consts::TAU { fov / n as f64 } else { fov / (n - 1) as f64 };
            let dirs: Vec<(f64, f64)> =
                (0..n).map(|i| (yaw - 0.5 * fov + i as f64 * inc).sin_cos()).map(|(s, c)| (c, s)).collect();
            w.cast_fan(ox, oy, &dirs, 5.0, &mut out[..n]);
            for (i, &(dx, dy)) in dirs.iter().enumerate() {
                assert_eq!(
                    out[i].to_bits(),
                    w.cast_plain(ox, oy, dx, dy, 5.0).to_bits(),
                    "{name}: fan from ({ox}, {oy}), beam {i}"
                );
            }
        }
        // Axis-aligned rays from cell corners: the traversal's tie rules matter here.
        for k in 0..200 {
            let (ox, oy) = (x0 + (k as f64 * 7.0).rem_euclid(x1 - x0), y0 + (k as f64 * 3.0).rem_euclid(y1 - y0));
            let (ox, oy) =
                ((ox / w.resolution()).round() * w.resolution(), (oy / w.resolution()).round() * w.resolution());
            for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.6, 0.8), (-0.8, -0.6)] {
                assert_eq!(
                    w.cast(ox, oy, dx, dy, 8.0).to_bits(),
                    w.cast_plain(ox, oy, dx, dy, 8.0).to_bits(),
                    "{name}: ({ox}, {oy}) towards ({dx}, {dy})"
                );
            }
        }
    }
}

/// Beam directions as the lidar makes them: a table of angles rotated by the sensor's yaw.
fn scan_dirs(yaw: f64, angle_min: f64, inc: f64, n: usize) -> Vec<(f64, f64)> {
    let (s, c) = yaw.sin_cos();
    (0..n).map(|i| (angle_min + i as f64 * inc).sin_cos()).map(|(bs, bc)| (c * bc - s * bs, s * bc + c * bs)).collect()
}

/// Asserts that the sweep caster equals the plain traversal bit for bit on every beam.
#[allow(clippy::too_many_arguments)]
fn assert_sweep_equals_plain(
    w: &World,
    ox: f64,
    oy: f64,
    a0: f64,
    inc: f64,
    dirs: &[(f64, f64)],
    max: f64,
    what: &str,
) {
    let mut out = vec![0.0; dirs.len()];
    w.cast_scan(ox, oy, a0, inc, dirs, max, &mut ScanScratch::default(), &mut out);
    for (i, &(dx, dy)) in dirs.iter().enumerate() {
        let plain = w.cast_plain(ox, oy, dx, dy, max);
        assert_eq!(out[i].to_bits(), plain.to_bits(), "{what}: from ({ox}, {oy}), beam {i}: {} vs {plain}", out[i]);
    }
}

#[test]
fn sweep_scans_equal_plain_traversal_on_the_bundled_worlds() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
    for name in ["dense_0.yaml", "office_0.yaml", "office_3.yaml", "sector.yaml", "campus_0.yaml"] {
        let w = World::load(&root.join(name)).unwrap();
        let (x0, y0, x1, y1) = w.bounds();
        let mut seed = 987654321u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for k in 0..60 {
            // Mostly inside the map, some outside it (rays may enter it from there).
            let m = if k % 10 == 0 { 1.0 } else { 0.0 };
            let (ox, oy) = (x0 - m + rnd() * (x1 - x0 + 2.0 * m), y0 - m + rnd() * (y1 - y0 + 2.0 * m));
            let yaw = rnd() * 14.0 - 7.0;
            let (n, fov) = match k % 3 {
                0 => (3840, std::f64::consts::TAU),
                1 => (640, 60f64.to_radians()),
                _ => (2 + (rnd() * 2000.0) as usize, 0.1 + rnd() * 6.0),
            };
            let full = k % 3 == 0;
            let inc = if full { fov / n as f64 } else { fov / (n - 1) as f64 };
            let amin = if full { -std::f64::consts::PI } else { -0.5 * fov };
            let max = [5.0, 8.0, 0.5 + rnd() * 10.0][k % 3];
            let dirs = scan_dirs(yaw, amin, inc, n);
            assert_sweep_equals_plain(&w, ox, oy, yaw + amin, inc, &dirs, max, name);
        }
        // Sensors on cell corners and edges, axis-aligned and diagonal beams: the tie rules.
        let res = w.resolution();
        for k in 0..100 {
            let (ox, oy) = (x0 + (k as f64 * 7.3).rem_euclid(x1 - x0), y0 + (k as f64 * 3.1).rem_euclid(y1 - y0));
            let (ox, oy) = (((ox - x0) / res).round() * res + x0, ((oy - y0) / res).round() * res + y0);
            let (ox, oy) = if k % 2 == 0 { (ox, oy) } else { (ox + 0.5 * res, oy) };
            let axes = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
            assert_sweep_equals_plain(&w, ox, oy, 0.0, std::f64::consts::FRAC_PI_2, &axes, 8.0, name);
            let h = std::f64::consts::FRAC_1_SQRT_2;
            let diagonals = [(h, h), (-h, h), (-h, -h), (h, -h)];
            assert_sweep_equals_plain(
                &w,
                ox,
                oy,
                std::f64::consts::FRAC_PI_4,
                std::f64::consts::FRAC_PI_2,
                &diagonals,
                8.0,
                name,
            );
        }
    }
}

#[test]
fn sweep_scans_from_grid_corners_beside_obstacles_equal_the_traversal() {
    // Cells of 0.5 m from the origin: the sensor's grid coordinates are exact, so rays start on
    // the very lines of the faces beside it and zero crossing times meet the tie rules.
    for (cx, cy) in [(-1, -1), (0, -1), (-1, 0), (0, 0), (1, 0), (0, 1), (-2, -1), (-1, 1), (1, 1)] {
        for wall in [false, true] {
            let mut m = empty(40, 40, 0.5);
            m.set(13 + cx, 10 + cy, OCCUPIED);
            if wall {
                // A run of three cells through the one above.
                for k in -1..=1 {
                    m.set(13 + cx + k, 10 + cy, OCCUPIED);
                    m.set(13 + cx, 10 + cy + k, OCCUPIED);
                }
            }
            let w = World::from_map(m);
            let (ox, oy) = (6.5, 5.0);
            let n = 3600;
            let inc = std::f64::consts::TAU / n as f64;
            let dirs = scan_dirs(0.0, -std::f64::consts::PI, inc, n);
            for max in [0.0, 8.0] {
                assert_sweep_equals_plain(&w, ox, oy, -std::f64::consts::PI, inc, &dirs, max, "corner");
                let axes = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
                assert_sweep_equals_plain(&w, ox, oy, 0.0, std::f64::consts::FRAC_PI_2, &axes, max, "corner axes");
            }
        }
    }
}

#[test]
fn sweep_scans_handle_degenerate_input_like_the_traversal() {
    let mut m = empty(40, 40, 0.1);
    for i in 0..40 {
        m.set(i, 0, OCCUPIED);
        m.set(i, 39, OCCUPIED);
        m.set(20, i, OCCUPIED);
    }
    let w = World::from_map(m);
    let dirs = scan_dirs(0.3, -std::f64::consts::PI, std::f64::consts::TAU / 360.0, 360);
    // In an occupied cell every beam reads 0; the range may be 0 or not finite.
    assert_sweep_equals_plain(
        &w,
        2.05,
        1.5,
        0.3 - std::f64::consts::PI,
        std::f64::consts::TAU / 360.0,
        &dirs,
        5.0,
        "inside",
    );
    for max in [0.0, 1e-3, f64::INFINITY, f64::NAN, -1.0] {
        assert_sweep_equals_plain(
            &w,
            1.0,
            1.5,
            0.3 - std::f64::consts::PI,
            std::f64::consts::TAU / 360.0,
            &dirs,
            max,
            "range",
        );
    }
    // Non-finite and zero directions hit nothing; a NaN origin hits nothing.
    let odd = [(f64::NAN, 0.0), (0.0, 0.0), (f64::INFINITY, 0.0), (1.0, 0.0)];
    // Beam 3 is the valid one: its table angle -0.3 + 3 * 0.1 is the angle of (1, 0).
    assert_sweep_equals_plain(&w, 1.0, 1.5, -0.3, 0.1, &odd, 5.0, "odd directions");
    assert_sweep_equals_plain(&w, f64::NAN, 1.5, -0.3, 0.1, &odd, 5.0, "NaN origin");
    // No obstacles at all.
    let none = World::from_map(empty(10, 10, 0.1));
    assert_sweep_equals_plain(&none, 0.5, 0.5, 0.0, 0.1, &odd, 5.0, "empty");
}

#[test]
fn fast_atan2_is_well_within_the_sweep_margin() {
    let mut worst = 0.0f64;
    for k in 0..200_000 {
        let a = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / 200_000.0;
        for r in [1e-3, 1.0, 7.5, 300.0] {
            let (y, x) = (r * a.sin(), r * a.cos());
            let e = (fast_atan2(y, x) - y.atan2(x)).abs();
            // -pi and pi are the same direction.
            worst = worst.max(e.min((e - std::f64::consts::TAU).abs()));
        }
    }
    // Well inside the margin the sweep adds to every cell's angular extent.
    assert!(worst < SWEEP_ANGLE_MARGIN / 10.0, "{worst}");
    assert_eq!(fast_atan2(0.0, 0.0), 0.0);
}

#[test]
fn the_bumper_touches_at_exactly_the_contact_distance() {
    // Dyadic sizes, so every coordinate is exact: wall cells span x in [1.0, 1.25].
    let mut m = empty(8, 8, 0.25);
    for iy in 0..8 {
        m.set(4, iy, OCCUPIED);
    }
    let w = World::from_map(m);
    let circle = Footprint::Circle { radius: 0.25 };
    let at = |x: f64| Pose2D { x, y: 1.0, yaw: 0.3 };
    assert!(w.collides(&circle, &at(0.75)), "touching is a collision");
    assert!(!w.collides(&circle, &at(0.75 - 1e-12)));
    assert_eq!(w.clearance(&circle, &at(0.75), f64::INFINITY), 0.0);
    assert_eq!(w.clearance(&circle, &at(0.5), f64::INFINITY), 0.25);
    let rect = Footprint::Rectangle { front: 0.25, rear: 0.25, half_width: 0.125 };
    let at0 = |x: f64| Pose2D { x, y: 1.0, yaw: 0.0 };
    assert!(w.collides(&rect, &at0(0.75)));
    assert!(!w.collides(&rect, &at0(0.75 - 1e-12)));
    // Turned by 90 degrees the rectangle's half extent towards the wall is 0.125.
    let turned = |x: f64| Pose2D { x, y: 1.0, yaw: std::f64::consts::FRAC_PI_2 };
    assert!(!w.collides(&rect, &turned(0.8)));
    assert!(w.collides(&rect, &turned(0.875 + 1e-12)));
    assert!((w.clearance(&rect, &turned(0.5), f64::INFINITY) - 0.375).abs() < 1e-12);
}

#[test]
fn worlds_load_through_the_shared_map_loader_and_bad_files_name_themselves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
    let w = World::load(&root.join("dense_0.yaml")).unwrap();
    let (x0, y0, x1, y1) = w.bounds();
    assert!((x1 - x0 - 1004.0 * 0.02).abs() < 1e-9 && (y1 - y0 - 1004.0 * 0.02).abs() < 1e-9);
    assert!(w.is_occupied(0, 0) || w.is_occupied(1, 1) || w.is_occupied(2, 2), "the border wall");
    let e = World::load(&root.join("no_such_world.yaml")).unwrap_err().to_string();
    assert!(e.contains("no_such_world.yaml"), "{e}");
}

#[test]
fn fast_floor_matches_floor() {
    for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999_999, -2.000_001, 1e15 + 0.5, -7e12, f64::NAN, 1e300, -1e300] {
        assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
    }
}

#[test]
fn the_distance_transform_matches_brute_force() {
    let mut m = empty(23, 17, 1.0);
    for (ix, iy) in [(3, 4), (20, 1), (11, 15), (12, 15)] {
        m.set(ix, iy, OCCUPIED);
    }
    let w = World::from_map(m);
    for iy in 0..17i64 {
        for ix in 0..23i64 {
            let want = [(3, 4), (20, 1), (11, 15), (12, 15)]
                .iter()
                .map(|&(x, y): &(i64, i64)| ((x - ix) as f64).hypot((y - iy) as f64))
                .fold(f64::INFINITY, f64::min);
            let got = w.edt[(iy * 23 + ix) as usize] as f64;
            assert!((got - want).abs() < 1e-5, "({ix}, {iy}): {got} vs {want}");
        }
    }
    let none = World::from_map(empty(5, 5, 1.0));
    assert!(none.edt.iter().all(|d| d.is_infinite()));
    assert_eq!(none.clearance(&Footprint::Circle { radius: 0.2 }, &Pose2D::default(), f64::INFINITY), f64::INFINITY);
}

fn random_world(cells: &[bool], w: usize, res: f64) -> World {
    let h = cells.len() / w;
    let mut m = empty(w, h, res);
    for (i, &c) in cells.iter().enumerate() {
        if c {
            m.set((i % w) as i64, (i / w) as i64, OCCUPIED);
        }
    }
    World::from_map(m)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn ray_casts_equal_the_true_distance_along_the_ray(
        cells in proptest::collection::vec(proptest::bool::weighted(0.08), 24 * 24),
        ox in -0.5f64..2.9, oy in -0.5f64..2.9, a in 0.0f64..std::f64::consts::TAU, max in 0.1f64..4.0,
    ) {
        let w = random_world(&cells, 24, 0.1);
        let (dx, dy) = (a.cos(), a.sin());
        let fast = w.cast(ox, oy, dx, dy, max);
        let plain = w.cast_plain(ox, oy, dx, dy, max);
        prop_assert_eq!(fast.to_bits(), plain.to_bits());
        let truth = brute_force_cast(&w, ox, oy, dx, dy, max);
        // Never shorter than the true distance, and equal to it up to rounding.
        if truth.is_finite() {
            prop_assert!(fast >= truth - 1e-9 && fast <= truth + 1e-9, "{} vs {}", fast, truth);
        } else {
            prop_assert!(fast.is_infinite() || (fast - max).abs() < 1e-9, "{} vs none", fast);
        }
    }

    #[test]
    fn fans_equal_ray_by_ray_traversal(
        cells in proptest::collection::vec(proptest::bool::weighted(0.03), 64 * 64),
        ox in -1.0f64..7.4, oy in -1.0f64..7.4, yaw in -3.2f64..3.2, fov in 0.1f64..6.3,
        n in 2usize..300, max in 0.5f64..8.0,
    ) {
        let w = random_world(&cells, 64, 0.1);
        let inc = fov / (n - 1) as f64;
        let dirs: Vec<(f64, f64)> = (0..n).map(|i| (yaw + i as f64 * inc).sin_cos()).map(|(s, c)| (c, s)).collect();
        let mut out = vec![0.0; n];
        w.cast_fan(ox, oy, &dirs, max, &mut out);
        for (i, &(dx, dy)) in dirs.iter().enumerate() {
            prop_assert_eq!(out[i].to_bits(), w.cast_plain(ox, oy, dx, dy, max).to_bits(), "beam {}", i);
        }
    }

    #[test]
    fn sweep_scans_equal_ray_by_ray_traversal(
        cells in proptest::collection::vec(proptest::bool::weighted(0.06), 48 * 48),
        ox in -1.0f64..5.8, oy in -1.0f64..5.8, yaw in -7.0f64..7.0, fov in 0.05f64..6.3,
        n in 2usize..400, max in 0.0f64..8.0, full in any::<bool>(), snap in any::<bool>(),
    ) {
        let w = random_world(&cells, 48, 0.1);
        // Origins on the cell grid now and then: crossing-time ties.
        let (ox, oy) = if snap { ((ox * 10.0).round() / 10.0, (oy * 20.0).round() / 20.0) } else { (ox, oy) };
        let (inc, amin) = if full {
            (std::f64::consts::TAU / n as f64, -std::f64::consts::PI)
        } else {
            (fov / (n - 1) as f64, -0.5 * fov)
        };
        let dirs = scan_dirs(yaw, amin, inc, n);
        let mut out = vec![0.0; n];
        w.cast_scan(ox, oy, yaw + amin, inc, &dirs, max, &mut ScanScratch::default(), &mut out);
        for (i, &(dx, dy)) in dirs.iter().enumerate() {
            prop_assert_eq!(out[i].to_bits(), w.cast_plain(ox, oy, dx, dy, max).to_bits(), "beam {}", i);
        }
    }

    #[test]
    fn sweep_scans_behind_walls_and_outside_narrow_fields_of_view_equal_ray_by_ray_traversal(
        rects in proptest::collection::vec((0usize..160, 0usize..160, 1usize..40, 1usize..6, any::<bool>()), 1..24),
        noise in proptest::collection::vec(proptest::bool::weighted(0.004), 160 * 160),
        ox in -1.0f64..9.0, oy in -1.0f64..9.0, yaw in -7.0f64..7.0, fov_deg in 1.0f64..360.0,
        n in 2usize..1200, max in 0.5f64..12.0, full in any::<bool>(), snap in any::<bool>(),
    ) {
        // Walls (many tiles hidden behind nearer ones) and a few scattered cells on a world of
        // 10 x 10 tiles, scanned with fields of view from 1 to 360 degrees.
        let mut cells = noise;
        for &(x, y, len, thick, vertical) in &rects {
            let (w, h) = if vertical { (thick, len) } else { (len, thick) };
            for iy in y..(y + h).min(160) {
                for ix in x..(x + w).min(160) {
                    cells[iy * 160 + ix] = true;
                }
            }
        }
        let w = random_world(&cells, 160, 0.05);
        let (ox, oy) = if snap { ((ox * 20.0).round() / 20.0, (oy * 40.0).round() / 40.0) } else { (ox, oy) };
        let fov = fov_deg.to_radians();
        let (inc, amin) = if full {
            (std::f64::consts::TAU / n as f64, -std::f64::consts::PI)
        } else {
            (fov / (n - 1) as f64, -0.5 * fov)
        };
        let dirs = scan_dirs(yaw, amin, inc, n);
        // One scratch for two scans: what the first leaves behind must not matter.
        let mut scratch = ScanScratch::default();
        let mut out = vec![0.0; n];
        w.cast_scan(ox, oy, yaw + amin + 1.0, inc, &scan_dirs(yaw + 1.0, amin, inc, n), max, &mut scratch, &mut out);
        w.cast_scan(ox, oy, yaw + amin, inc, &dirs, max, &mut scratch, &mut out);
        for (i, &(dx, dy)) in dirs.iter().enumerate() {
            prop_assert_eq!(out[i].to_bits(), w.cast_plain(ox, oy, dx, dy, max).to_bits(), "beam {}", i);
        }
    }

    #[test]
    fn clearance_and_bumper_agree_with_brute_force(
        cells in proptest::collection::vec(proptest::bool::weighted(0.05), 20 * 20),
        x in -0.5f64..2.5, y in -0.5f64..2.5, yaw in -3.2f64..3.2,
        rect in any::<bool>(), r in 0.05f64..0.4, cap in 0.05f64..3.0,
    ) {
        let w = random_world(&cells, 20, 0.1);
        let fp = if rect { Footprint::Rectangle { front: r, rear: r, half_width: 0.5 * r } } else { Footprint::Circle { radius: r } };
        let pose = Pose2D { x, y, yaw };
        let truth = brute_force_clearance(&w, &fp, &pose);
        let exact = w.clearance(&fp, &pose, f64::INFINITY);
        prop_assert!((exact - truth).abs() < 1e-9 || (exact.is_infinite() && truth.is_infinite()), "{} vs {}", exact, truth);
        let capped = w.clearance(&fp, &pose, cap);
        prop_assert!((capped - truth.min(cap)).abs() < 1e-9, "{} vs {}", capped, truth.min(cap));
        prop_assert_eq!(w.collides(&fp, &pose), truth == 0.0);
        prop_assert!(w.obstacle_distance_lower_bound(x, y) - fp.circumscribed_radius() <= truth + 1e-9);
    }
}
