//! The planner core on hand-built scans with a known answer, and in closed loop with an ideal
//! robot among analytic obstacles.

use core::f64::consts::{FRAC_PI_2, PI};

use interfaces::msg::LaserScan;
use planner_service::geometry::{Pose, V2, bearing, dir, wrap};
use planner_service::pg::config::{Kinematics, PgConfig};
use planner_service::pg::{Decision, PlanInput, Planner};
use proptest::prelude::*;

/// Obstacles of an analytic world: discs and wall segments.
#[derive(Clone, Default)]
struct World {
    discs: Vec<(V2, f64)>,
    walls: Vec<(V2, V2)>,
}

impl World {
    /// Distance along the ray from `o` in direction `d` to the first obstacle.
    fn cast(&self, o: V2, d: V2) -> f64 {
        let mut best = f64::INFINITY;
        for &(c, r) in &self.discs {
            let oc = o - c;
            let b = oc.dot(&d);
            let disc = b * b - (oc.norm_squared() - r * r);
            if disc >= 0.0 {
                let t = -b - disc.sqrt();
                if t > 0.0 {
                    best = best.min(t);
                }
            }
        }
        for &(a, b) in &self.walls {
            let e = b - a;
            let den = d.x * e.y - d.y * e.x;
            if den.abs() < 1e-12 {
                continue;
            }
            let w = a - o;
            let t = (w.x * e.y - w.y * e.x) / den;
            let s = (w.x * d.y - w.y * d.x) / den;
            if t > 0.0 && (0.0..=1.0).contains(&s) {
                best = best.min(t);
            }
        }
        best
    }

    /// Clearance of a point: distance to the nearest obstacle surface.
    fn clearance(&self, p: V2) -> f64 {
        let mut best = f64::INFINITY;
        for &(c, r) in &self.discs {
            best = best.min((p - c).norm() - r);
        }
        for &(a, b) in &self.walls {
            let e = b - a;
            let t = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
            best = best.min((p - (a + e * t)).norm());
        }
        best
    }

    /// A scan from `pose` with `beams` beams over `fov` radians centred ahead, 5 m range.
    fn scan(&self, pose: &Pose, beams: usize, fov: f64) -> LaserScan {
        let full = fov >= 2.0 * PI - 1e-9;
        let inc = if full { fov / beams as f64 } else { fov / (beams - 1) as f64 };
        let mut s = LaserScan {
            stamp_ns: 1,
            angle_min: (-fov / 2.0) as f32,
            angle_increment: inc as f32,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: beams as u32,
            ..LaserScan::EMPTY
        };
        for i in 0..beams {
            let a = pose.yaw + s.angle_min as f64 + i as f64 * s.angle_increment as f64;
            let t = self.cast(pose.pos(), dir(a));
            s.ranges[i] = if t <= 5.0 { t as f32 } else { f32::INFINITY };
        }
        s
    }
}

fn one_cycle(world: &World, cfg: PgConfig, goal: V2) -> Planner {
    let mut p = Planner::new(cfg);
    let scan = world.scan(&Pose::default(), 3840, 2.0 * PI);
    p.plan(&PlanInput {
        scan: Some(&scan),
        pose: Pose::default(),
        local_goal: goal,
        velocity: Default::default(),
        path: &[],
    });
    p
}

#[test]
fn a_wall_with_one_opening_is_passed_through_the_opening() {
    // A wall at x = 1.5 with a 0.9 m opening centred at y = 0.6; the goal is beyond it.
    let w = World {
        walls: vec![(V2::new(1.5, -4.0), V2::new(1.5, 0.15)), (V2::new(1.5, 1.05), V2::new(1.5, 4.0))],
        ..Default::default()
    };
    let p = one_cycle(&w, PgConfig::default(), V2::new(3.0, 0.0));
    let out = *p.output();
    assert!(matches!(out.decision, Decision::Switched { .. }), "{out:?}");
    let t = p.executing();
    // The chosen trajectory crosses x = 1.5 through the opening, and clear of its edges.
    let crossing = t.windows(2).find(|w| w[0].x < 1.5 && w[1].x >= 1.5).expect("crosses the wall line");
    assert!(crossing[1].y > 0.15 + 0.2 && crossing[1].y < 1.05 - 0.2, "through the opening: {:?}", crossing[1]);
    assert!(out.command.v_x > 0.0);
}

#[test]
fn a_corridor_leads_along_it() {
    let w = World {
        walls: vec![(V2::new(-5.0, 0.6), V2::new(5.0, 0.6)), (V2::new(-5.0, -0.6), V2::new(5.0, -0.6))],
        ..Default::default()
    };
    let p = one_cycle(&w, PgConfig::default(), V2::new(4.0, 0.0));
    let t = p.executing();
    assert!(t.len() > 10);
    assert!(t.iter().all(|q| q.y.abs() < 0.6 - 0.2), "stays in the corridor: {t:?}");
    assert!(t.last().unwrap().x > 2.5);
    assert!(p.output().command.v_x > 0.0 && p.output().command.omega.abs() < 0.2);
}

#[test]
fn an_empty_scan_drives_straight_to_the_goal() {
    let p = one_cycle(&World::default(), PgConfig::default(), V2::new(0.0, 2.0));
    assert_eq!(p.output().gaps, 1, "the open-space gap");
    let t = p.executing();
    assert!((t.last().unwrap().pos() - V2::new(0.0, 2.0)).norm() < 0.2, "{:?}", t.last());
    // Nonholonomic: turns left towards the goal first.
    assert!(p.output().command.omega > 0.0);
}

#[test]
fn a_fully_blocked_scan_has_no_feasible_gap_and_stops() {
    let w = World { discs: vec![], walls: ring(0.7, 64) };
    let p = one_cycle(&w, PgConfig::default(), V2::new(3.0, 0.0));
    let out = p.output();
    assert_eq!(out.decision, Decision::NoFeasibleGap, "{out:?}");
    // No translation; at most a turn in place to look around.
    assert_eq!((out.command.v_x, out.command.v_y), (0.0, 0.0));
    let mut cfg = PgConfig::default();
    cfg.control.look_omega = 0.0;
    let p = one_cycle(&w, cfg, V2::new(3.0, 0.0));
    let c = p.output().command;
    assert_eq!((c.v_x, c.v_y, c.omega), (0.0, 0.0, 0.0), "without looking around it stops");
}

#[test]
fn a_scan_of_invalid_beams_is_not_free_space() {
    // Issue 11 item 2: every beam -1.0, NaN or below range_min (no information), or -inf (an
    // obstacle at the sensor), on a fresh planner with still odometry and a goal 3 m ahead: the
    // robot must not drive.
    for bad in [-1.0f32, f32::NAN, 0.01, f32::NEG_INFINITY] {
        for cfg in [PgConfig::default(), PgConfig::holonomic()] {
            let mut p = Planner::new(cfg);
            let mut s = World::default().scan(&Pose::default(), 360, 2.0 * PI);
            s.ranges[..360].fill(bad);
            for _ in 0..10 {
                let input = PlanInput {
                    scan: Some(&s),
                    pose: Pose::default(),
                    local_goal: V2::new(3.0, 0.0),
                    velocity: Default::default(),
                    path: &[],
                };
                let out = *p.plan(&input);
                assert_eq!((out.command.v_x, out.command.v_y), (0.0, 0.0), "range {bad}: {out:?}");
                assert_eq!(out.scan.invalid_beams, 360);
            }
        }
    }
}

fn ring(r: f64, sides: usize) -> Vec<(V2, V2)> {
    (0..sides)
        .map(|i| (dir(i as f64 * 2.0 * PI / sides as f64) * r, dir((i + 1) as f64 * 2.0 * PI / sides as f64) * r))
        .collect()
}

#[test]
fn a_gap_straddling_pi_behind_the_robot_is_taken_for_a_goal_behind() {
    // Enclosed except for an opening straight behind the robot.
    let walls: Vec<_> = ring(1.2, 72)
        .into_iter()
        .filter(|(a, b)| {
            let m = (a + b) * 0.5;
            bearing(m).abs() < PI - 0.45
        })
        .collect();
    let w = World { walls, ..Default::default() };
    let p = one_cycle(&w, PgConfig::default(), V2::new(-3.0, 0.1));
    let out = *p.output();
    assert!(matches!(out.decision, Decision::Switched { .. }), "{out:?}");
    // The trajectory ends at the gap's goal just beyond the opening's chord (at x = -1.08).
    let end = p.executing().last().unwrap().pos();
    assert!(end.x < -1.1 && end.y.abs() < 0.3, "leaves through the back: {end:?}");
    assert!(out.command.omega.abs() > 0.1, "turns around");
}

#[test]
fn a_radial_gap_beside_a_wall_is_converted_and_used() {
    // A wall on the right along y = -0.4 ends at x = 2; the goal is to the right behind it. A far
    // wall at x = 2.6 makes the wall's end a range jump (a radial gap) rather than a free run.
    let w = World {
        walls: vec![
            (V2::new(-2.0, -0.4), V2::new(2.0, -0.4)),
            (V2::new(2.6, -4.0), V2::new(2.6, 4.0)),
            (V2::new(-2.0, 1.5), V2::new(2.6, 1.5)),
        ],
        ..Default::default()
    };
    let p = one_cycle(&w, PgConfig::default(), V2::new(2.3, -2.0));
    let out = *p.output();
    assert!(out.feasible > 0, "{out:?}");
    assert!(p.gaps().iter().any(|g| g.converted || g.source.radial), "gaps: {:?}", p.gaps());
    let t = p.executing();
    assert!(t.iter().all(|q| w.clearance(q.pos()) > 0.2), "clear of the walls");
}

/// Runs an ideal robot (perfect odometry, first order) in closed loop; returns whether it reached
/// the goal and the smallest clearance seen.
fn drive(world: &World, cfg: PgConfig, start: Pose, goal: V2, fov: f64, beams: usize, seconds: f64) -> (bool, f64) {
    let mut p = Planner::new(cfg.clone());
    let mut pose = start;
    let dt = 0.05;
    let mut min_clear = f64::INFINITY;
    for _ in 0..(seconds / dt) as usize {
        let scan = world.scan(&pose, beams, fov);
        let c = p
            .plan(&PlanInput { scan: Some(&scan), pose, local_goal: goal, velocity: Default::default(), path: &[] })
            .command;
        let (vx, vy) = match cfg.robot.kinematics {
            Kinematics::Holonomic => (c.v_x, c.v_y),
            Kinematics::Nonholonomic => (c.v_x, 0.0),
        };
        let v = planner_service::geometry::rotate(V2::new(vx, vy), pose.yaw);
        pose = Pose::new(pose.x + v.x * dt, pose.y + v.y * dt, wrap(pose.yaw + c.omega * dt));
        min_clear = min_clear.min(world.clearance(pose.pos()));
        if (pose.pos() - goal).norm() < 0.3 {
            return (true, min_clear);
        }
    }
    (false, min_clear)
}

fn posts() -> World {
    let mut discs = Vec::new();
    for (i, x) in [1.5, 2.5, 3.5, 4.5].iter().enumerate() {
        for j in -2..=2 {
            let y = j as f64 * 1.1 + if i % 2 == 0 { 0.0 } else { 0.55 };
            discs.push((V2::new(*x, y), 0.15));
        }
    }
    World { discs, walls: vec![] }
}

#[test]
fn a_holonomic_robot_crosses_a_field_of_posts_without_touching_one() {
    let (reached, clear) =
        drive(&posts(), PgConfig::holonomic(), Pose::new(0.0, 0.2, 0.0), V2::new(6.0, 0.3), 2.0 * PI, 3840, 120.0);
    assert!(reached, "goal not reached (min clearance {clear})");
    assert!(clear > 0.2, "the 0.2 m robot touched a post: clearance {clear}");
}

#[test]
fn a_nonholonomic_robot_with_a_narrow_field_of_view_crosses_the_posts() {
    let (reached, clear) = drive(
        &posts(),
        PgConfig::default(),
        Pose::new(0.0, 0.2, 0.0),
        V2::new(6.0, 0.3),
        60f64.to_radians(),
        640,
        180.0,
    );
    assert!(reached, "goal not reached (min clearance {clear})");
    assert!(clear > 0.2, "collision: clearance {clear}");
}

#[test]
fn a_nonholonomic_robot_turns_around_for_a_goal_behind() {
    let w = World { walls: vec![(V2::new(2.0, -3.0), V2::new(2.0, 3.0))], ..Default::default() };
    let (reached, clear) =
        drive(&w, PgConfig::default(), Pose::new(0.0, 0.0, 0.0), V2::new(-3.0, 0.5), 2.0 * PI, 3840, 60.0);
    assert!(reached && clear > 0.2, "reached {reached}, clearance {clear}");
    let _ = FRAC_PI_2;
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any scan of any size, including NaN, infinite and negative ranges, gives a finite command
    /// and never panics; bad beams are counted.
    #[test]
    fn any_scan_gives_finite_outputs(
        beams in 1usize..3841,
        fov in 0.3f64..(2.0 * PI),
        seed in proptest::collection::vec(prop_oneof![
            4 => 0.05f32..6.0, 1 => Just(f32::NAN), 1 => Just(f32::INFINITY), 1 => Just(-1.0f32), 1 => Just(f32::NEG_INFINITY)
        ], 64),
        gx in -5.0f64..5.0, gy in -5.0f64..5.0,
        holonomic in proptest::bool::ANY,
    ) {
        let cfg = if holonomic { PgConfig::holonomic() } else { PgConfig::default() };
        let mut p = Planner::new(cfg);
        let mut s = LaserScan {
            stamp_ns: 1,
            angle_min: (-fov / 2.0) as f32,
            angle_increment: (fov / beams as f64) as f32,
            range_min: 0.05,
            range_max: 5.0,
            beam_count: beams as u32,
            ..LaserScan::EMPTY
        };
        for i in 0..beams {
            s.ranges[i] = seed[i % seed.len()];
        }
        let bad = s.ranges[..beams].iter().filter(|r| !(r.is_finite() && **r >= 0.05 && **r <= 5.0)).count();
        for k in 0..3 {
            let pose = Pose::new(0.05 * k as f64, 0.0, 0.02 * k as f64);
            let out = *p.plan(&PlanInput { scan: Some(&s), pose, local_goal: V2::new(gx, gy), velocity: Default::default(), path: &[] });
            prop_assert!(out.command.v_x.is_finite() && out.command.v_y.is_finite() && out.command.omega.is_finite());
            prop_assert_eq!(out.scan.invalid_beams as usize, bad);
            prop_assert!(p.executing().iter().all(|q| q.is_finite()));
        }
    }
}

#[test]
fn the_output_tells_the_direct_goal_candidate_from_a_gap() {
    // A goal 1 m ahead, in front of a long wall: it lies in no gap (the openings are at the
    // wall's ends), so the direct-goal candidate is what leads to it.
    let w = World { walls: vec![(V2::new(1.5, -4.0), V2::new(1.5, 4.0))], ..Default::default() };
    let goal = V2::new(1.0, 0.0);
    let p = one_cycle(&w, PgConfig::default(), goal);
    let out = *p.output();
    let Decision::Switched { gap } = out.decision else { panic!("{out:?}") };
    // The candidate is the one whose "gap" is the goal itself.
    let g = p.gaps()[gap];
    assert!(out.direct_goal && g.p1 == goal && g.p2 == goal, "{out:?} {g:?}");
    // Without it only gaps remain.
    let mut cfg = PgConfig::default();
    cfg.gaps.direct_goal = false;
    let p = one_cycle(&w, cfg, goal);
    assert!(!p.output().direct_goal, "{:?}", p.output());
    // Through a gap: not the direct-goal candidate.
    let opening = World {
        walls: vec![(V2::new(1.5, -4.0), V2::new(1.5, 0.15)), (V2::new(1.5, 1.05), V2::new(1.5, 4.0))],
        ..Default::default()
    };
    let p = one_cycle(&opening, PgConfig::default(), V2::new(3.0, 0.0));
    assert!(matches!(p.output().decision, Decision::Switched { .. }) && !p.output().direct_goal);
}
