//! The paper's guaranteed passage (section II-B, "Guaranteed Passage"), checked on what the
//! planner runs: random scans go through the egocircle and the real gap pipeline (detection,
//! swept gap prioritisation, closing, radial conversion, radial extension, gap goal:
//! `planner::build_gaps`), and the field of every resulting gap is integrated from the robot.
//!
//! The property: the trajectory leaves the gap region (the polar triangle of the gap's origin
//! and its two endpoints) through the gap curve, without crossing either gap line first.
//!
//! Cases outside the paper's proof, and how this test treats them:
//! - `Excluded::NotConvex`, excluded: a gap whose angle seen from its polar origin is pi or
//!   more; the proof needs a convex polar triangle. Closing caps the angle at tau_GA < pi, so
//!   this occurs only where a gap could not be closed (counted: none in the sample).
//! - A gap that radial extension skips (the lines through the free disc do not meet the gap
//!   curve), and every gap of the holonomic preset (no radial extension): the robot is the
//!   polar vertex itself, on both gap lines at once, while the proof starts strictly inside
//!   the region. Near the vertex of a narrow gap the circulation of one endpoint does carry the
//!   flow across the other gap line. Included, with the region widened by the free disc
//!   around the robot (radius: the egocircle's smallest range), which is known collision-free
//!   and is what radial extension builds on: the flow may cross a gap line only inside it.
//! - A direct gap (the local goal visible inside the gap: the flow is the straight line to it)
//!   passes when it reaches its goal, which may lie short of the curve.

use core::f64::consts::{PI, TAU};

use interfaces::msg::LaserScan;
use planner_service::fixed::FixedVec;
use planner_service::geometry::{Pose, V2};
use planner_service::perception::Egocircle;
use planner_service::pg::config::PgConfig;
use planner_service::pg::field::{GapField, integrate};
use planner_service::pg::gap::Gap;
use planner_service::pg::manipulation::PlanGap;
use planner_service::pg::planner::build_gaps;
use proptest::prelude::*;

/// One piece of a random scan: `width` radians of free space, an arc at constant range, or a
/// straight wall at perpendicular distance `d` whose normal points along `normal`.
#[derive(Debug, Clone, Copy)]
enum Piece {
    Free,
    Arc(f64),
    Wall { d: f64, normal: f64 },
}

fn piece() -> impl Strategy<Value = (f64, Piece)> {
    let kind = prop_oneof![
        1 => Just(Piece::Free),
        2 => (0.3f64..4.0).prop_map(Piece::Arc),
        2 => (0.3f64..2.5, -1.2f64..1.2).prop_map(|(d, n)| Piece::Wall { d, normal: n }),
    ];
    (0.05f64..1.5, kind)
}

/// A 360-degree scan of 3840 beams from `pieces` laid out counter-clockwise from `start`.
fn scan_of(start: f64, pieces: &[(f64, Piece)]) -> LaserScan {
    let beams = 3840;
    let mut s = LaserScan {
        stamp_ns: 1,
        angle_min: -core::f32::consts::PI,
        angle_increment: core::f32::consts::TAU / beams as f32,
        range_min: 0.05,
        range_max: 5.0,
        beam_count: beams as u32,
        ..LaserScan::EMPTY
    };
    let total: f64 = pieces.iter().map(|p| p.0).sum();
    for i in 0..beams {
        let a = s.angle_min as f64 + i as f64 * s.angle_increment as f64;
        // Position of the beam along the pieces, scaled so the pieces fill the whole turn.
        let mut u = (a - start).rem_euclid(TAU) / TAU * total;
        let mut at = pieces.len() - 1;
        let mut from = 0.0;
        for (k, p) in pieces.iter().enumerate() {
            if u < p.0 {
                at = k;
                break;
            }
            u -= p.0;
            from += p.0;
        }
        let centre = start + (from + 0.5 * pieces[at].0) / total * TAU;
        let r = match pieces[at].1 {
            Piece::Free => f64::INFINITY,
            Piece::Arc(r) => r,
            Piece::Wall { d, normal } => {
                let c = (a - (centre + normal)).cos();
                if c > 0.05 { d / c } else { f64::INFINITY }
            }
        };
        s.ranges[i] = if r <= 5.0 { r as f32 } else { f32::INFINITY };
    }
    s
}

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Whether the segments a-b and c-d cross.
fn segments_cross(a: V2, b: V2, c: V2, d: V2) -> bool {
    let d1 = cross(b - a, c - a);
    let d2 = cross(b - a, d - a);
    let d3 = cross(d - c, a - c);
    let d4 = cross(d - c, b - c);
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Excluded {
    NotConvex,
}

/// What kind of gap was checked.
#[derive(Debug, Clone, Copy, Default)]
struct Kinds {
    extended: usize,
    vertex: usize,
    direct: usize,
    converted: usize,
    closed: usize,
}

/// Why `g` is outside the proof, if it is.
fn excluded(g: &PlanGap) -> Option<Excluded> {
    (g.th2 - g.th1 >= PI - 1e-9).then_some(Excluded::NotConvex)
}

fn inside_triangle(x: V2, o: V2, a: V2, b: V2, tol: f64) -> bool {
    // Edge distances (positive inside) for the counter-clockwise triangle o, a, b.
    let side = |p: V2, q: V2| cross(q - p, x - p) / (q - p).norm().max(1e-12);
    side(o, a) > -tol && side(a, b) > -tol && side(b, o) > -tol
}

/// Checks the passage property for one gap; `Err` describes the violation. `free` is the
/// radius of the free disc around the robot (the egocircle's smallest range).
fn passes(g: &PlanGap, cfg: &PgConfig, free: f64) -> Result<(), String> {
    let field = GapField::new(g, cfg.trajectory.sigma);
    // Integrate finely and far, stopping near the goal only: the guarantee is about the flow,
    // not the planner's stopping rule.
    let tcfg = planner_service::pg::config::TrajectoryConfig {
        pass_margin: 0.5,
        goal_reached: 0.01,
        pose_spacing: 0.01,
        max_poses: 4096,
        horizon: 30.0,
        ..cfg.trajectory.clone()
    };
    let mut out = FixedVec::with_capacity(4096);
    integrate(&field, V2::zeros(), &tcfg, &mut out);
    for w in out.windows(2) {
        let (a, b) = (w[0].pos(), w[1].pos());
        if segments_cross(a, b, g.p1, g.p2) {
            return Ok(());
        }
        // Until it crosses the curve the flow stays in the region known free: the gap's polar
        // triangle, or the free disc around the robot (where the polar vertex of a gap without
        // radial extension lies).
        let in_disc = b.norm() < free;
        if !(in_disc || inside_triangle(b, g.origin, g.p1, g.p2, 1e-3)) {
            return Err(format!("left the gap region at {b:?} (free disc {free:.3})"));
        }
    }
    // A direct gap's goal may lie short of the curve (it is visible from the robot): reaching
    // it is passage.
    if g.direct && out.last().is_some_and(|p| (p.pos() - g.goal).norm() < 0.05) {
        return Ok(());
    }
    Err(format!("never crossed the gap curve; ended at {:?} after {} poses", out.last(), out.len()))
}

fn run_case(cfg: &PgConfig, start: f64, pieces: &[(f64, Piece)], goal: V2) -> Result<(Kinds, Vec<Excluded>), String> {
    let mut ego = Egocircle::new(cfg.egocircle.bins, cfg.egocircle.max_depth);
    ego.update(&Pose::default(), Some(&scan_of(start, pieces)), cfg.robot.footprint.circumscribed_radius());
    let n = ego.bins();
    let mut raw: FixedVec<Gap> = FixedVec::with_capacity(n);
    let mut simplified: FixedVec<Gap> = FixedVec::with_capacity(n);
    let mut gaps: FixedVec<PlanGap> = FixedVec::with_capacity(cfg.gaps.max_gaps);
    build_gaps(&ego, goal, cfg, &mut raw, &mut simplified, &mut gaps);
    let mut kinds = Kinds::default();
    let mut skipped = Vec::new();
    for (k, g) in gaps.iter().enumerate() {
        if let Some(why) = excluded(g) {
            skipped.push(why);
            continue;
        }
        passes(g, cfg, ego.min_range()).map_err(|e| format!("gap {k} {g:?}: {e}"))?;
        if g.direct {
            kinds.direct += 1;
        } else if g.extended {
            kinds.extended += 1;
        } else {
            kinds.vertex += 1;
        }
        kinds.converted += g.converted as usize;
        kinds.closed += g.closed as usize;
    }
    Ok((kinds, skipped))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Holonomic preset (the paper's idealised setting: no radial extension).
    #[test]
    fn every_gap_of_a_random_scan_is_passed_holonomic(
        start in -PI..PI,
        pieces in proptest::collection::vec(piece(), 2..12),
        gr in 0.5f64..6.0, ga in -PI..PI,
    ) {
        let cfg = PgConfig::holonomic();
        let goal = V2::new(gr * ga.cos(), gr * ga.sin());
        run_case(&cfg, start, &pieces, goal).map_err(TestCaseError::fail)?;
    }

    /// Nonholonomic preset: closing to 3 pi / 4, radial conversion and radial extension.
    #[test]
    fn every_gap_of_a_random_scan_is_passed_nonholonomic(
        start in -PI..PI,
        pieces in proptest::collection::vec(piece(), 2..12),
        gr in 0.5f64..6.0, ga in -PI..PI,
    ) {
        let cfg = PgConfig::default();
        let goal = V2::new(gr * ga.cos(), gr * ga.sin());
        run_case(&cfg, start, &pieces, goal).map_err(TestCaseError::fail)?;
    }
}

/// Over a fixed sample of random scans every kind of gap the pipeline makes is checked
/// (extended, at the vertex, direct, converted, closed) and nothing is excluded.
#[test]
fn the_sample_covers_every_kind_of_gap_and_excludes_none() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let rng = TestRng::deterministic_rng(RngAlgorithm::ChaCha);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    let strategy = (-PI..PI, proptest::collection::vec(piece(), 2..12), 0.5f64..6.0, -PI..PI);
    for cfg in [PgConfig::holonomic(), PgConfig::default()] {
        let (mut kinds, mut skipped) = (Kinds::default(), Vec::new());
        for _ in 0..200 {
            let (start, pieces, gr, ga) = strategy.new_tree(&mut runner).unwrap().current();
            let (k, s) = run_case(&cfg, start, &pieces, V2::new(gr * ga.cos(), gr * ga.sin())).unwrap();
            kinds.extended += k.extended;
            kinds.vertex += k.vertex;
            kinds.direct += k.direct;
            kinds.converted += k.converted;
            kinds.closed += k.closed;
            skipped.extend(s);
        }
        eprintln!("{kinds:?} excluded {skipped:?}");
        assert!(skipped.is_empty(), "excluded: {skipped:?}");
        assert!(kinds.direct > 0 && kinds.converted > 0 && kinds.closed > 0, "{kinds:?}");
        if cfg.gaps.radial_extension {
            assert!(kinds.extended > 100, "{kinds:?}");
        } else {
            assert!(kinds.vertex > 100, "{kinds:?}");
        }
    }
}
