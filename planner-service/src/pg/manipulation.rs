//! Per-gap manipulation, in the reference's order: closing for convexity (tau_GA), radial gap
//! conversion, radial extension, and the gap's local goal.

use core::f64::consts::PI;

use super::config::PgConfig;
use super::gap::{Gap, is_radial};
use crate::geometry::{V2, bearing, dir, perp_cw, rotate, unit, wrap};
use crate::perception::Egocircle;

/// A gap ready for trajectory synthesis, in the robot frame at planning time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanGap {
    /// The simplified gap it came from.
    pub source: Gap,
    /// Clockwise endpoint of the gap curve \[m\].
    pub p1: V2,
    /// Counter-clockwise endpoint of the gap curve \[m\].
    pub p2: V2,
    /// Polar origin of the gap region: the robot, or the shifted origin of radial extension.
    pub origin: V2,
    /// Bearing of `p1` from `origin` \[rad\].
    pub th1: f64,
    /// Bearing of `p2` from `origin`, unwrapped so that `th1 < th2 <= th1 + pi` \[rad\].
    pub th2: f64,
    /// The gap's local goal \[m\].
    pub goal: V2,
    /// The local goal is visible inside the gap: flow straight to it.
    pub direct: bool,
    /// The gap's goal through its curve: the local goal's bearing clamped into the inset gap,
    /// just beyond the curve. Equal to `goal` unless `direct`, and for the direct-goal candidate,
    /// which has no curve; the planner falls back to it when the straight way to a direct goal is
    /// infeasible.
    pub through: V2,
    /// Closed to tau_GA around the goal bearing.
    pub closed: bool,
    /// Converted from a radial gap.
    pub converted: bool,
    /// Polar origin shifted by radial extension.
    pub extended: bool,
}

/// Point where the ray from `o` along `d` meets the line through `a` and `b`, with the segment
/// parameter (0 at `a`, 1 at `b`), if they are not parallel and the point is ahead of `o`.
fn ray_line(o: V2, d: V2, a: V2, b: V2) -> Option<(V2, f64)> {
    let e = b - a;
    let den = d.x * e.y - d.y * e.x;
    if den.abs() < 1e-12 {
        return None;
    }
    let w = a - o;
    let t = (w.x * e.y - w.y * e.x) / den;
    let s = (w.x * d.y - w.y * d.x) / den;
    (t > 0.0).then(|| (o + d * t, s))
}

/// The open-space gap: no obstacle within the egocircle at all, so the gap is the tau_GA-wide
/// window around the goal bearing at the egocircle's depth.
pub fn open_space_gap(ego: &Egocircle, local_goal: V2, cfg: &PgConfig) -> Gap {
    let n = ego.bins();
    let half = (cfg.gaps.close_angle / 2.0).min(PI - 1e-6);
    let g = bearing(local_goal);
    let l = ego.index_of(g - half);
    let r = ego.index_of(g + half);
    Gap { l, r, l_range: ego.max_depth(), r_range: ego.max_depth(), radial: n == 0 }
}

/// A straight way to the local goal when it lies in visible free space: the goal's own "gap".
/// Gaps are openings in the obstacles, so a goal in front of a wall (the last metres of a route)
/// lies in none of them; the paper's rule "when the goal is directly visible, flow straight to
/// it" then needs this candidate. `None` if the goal is not visible or beyond the egocircle.
#[allow(clippy::neg_cmp_op_on_partial_ord, reason = "`!(a < b)` also refuses NaN, on purpose")]
pub fn direct_goal(ego: &Egocircle, local_goal: V2) -> Option<PlanGap> {
    let r = local_goal.norm();
    if !(r < ego.max_depth()) || !ego.is_visible(local_goal) {
        return None;
    }
    let th = bearing(local_goal);
    let k = ego.index_of(th);
    let half = 0.5 * ego.bin_width();
    Some(PlanGap {
        source: Gap { l: k, r: ego.wrap_index(k as isize + 1), l_range: r, r_range: r, radial: false },
        p1: local_goal,
        p2: local_goal,
        origin: V2::zeros(),
        th1: th - half,
        th2: th + half,
        goal: local_goal,
        direct: true,
        through: local_goal,
        closed: false,
        converted: false,
        extended: false,
    })
}

/// The reference implementation's test of a visible local goal (robot frame): within two robot
/// radii, or inside the egocircle's free disc less the inflated radius, or nearer than every
/// range within 45 degrees of its bearing (bins that hold no point read maximum depth). The
/// reference clamps that window at the ends of its scan; here it wraps round the circle.
pub fn goal_visible(ego: &Egocircle, local_goal: V2, cfg: &PgConfig) -> bool {
    let d = local_goal.norm();
    if !d.is_finite() {
        return false;
    }
    let radius = cfg.robot.footprint.circumscribed_radius();
    if d < 2.0 * radius || d < ego.min_range() - cfg.scoring.inflation_ratio * radius {
        return true;
    }
    let k = ego.index_of(bearing(local_goal)) as isize;
    let w = (ego.bins() / 8) as isize;
    (-w..=w).all(|j| d < ego.range(k + j))
}

/// Turns a simplified gap into a [`PlanGap`], or `None` if the manipulations leave too little
/// of it (fewer than 3 bins after radial conversion).
#[allow(clippy::neg_cmp_op_on_partial_ord, reason = "`!(a < b)` also refuses NaN, on purpose")]
pub fn build(ego: &Egocircle, gap: &Gap, local_goal: V2, cfg: &PgConfig) -> Option<PlanGap> {
    let n = ego.bins();
    let g = &cfg.gaps;
    let r_ins = cfg.robot.inscribed_radius;
    let mut th_l = ego.angle(gap.l as isize);
    let mut th_r = th_l + gap.angle(n);
    let (mut rl, mut rr) = (gap.l_range, gap.r_range);
    let mid = 0.5 * (th_l + th_r);
    let goal_bearing = mid + wrap(bearing(local_goal) - mid);

    // 1. Closing for convexity: a gap wider than tau_GA is re-windowed to tau_GA around the goal
    // bearing, biased to keep the goal inside; new endpoint ranges are interpolated.
    let mut closed = false;
    if th_r - th_l > g.close_angle {
        let interp = |a: f64| rl + (rr - rl) * (a - th_l) / (th_r - th_l);
        let a = (goal_bearing - g.close_angle / 2.0).clamp(th_l, th_r - g.close_angle);
        let b = a + g.close_angle;
        let (ra, rb) = (interp(a), interp(b));
        (th_l, th_r, rl, rr) = (a, b, ra, rb);
        closed = true;
    }
    let mut p1 = dir(th_l) * rl;
    let mut p2 = dir(th_r) * rr;

    // 2. Radial gap conversion: rotate the far endpoint about the near one so the gap faces the
    // robot, then cut it back where an obstacle stands in front of the new gap curve.
    let mut converted = false;
    if g.radial_conversion && is_radial(rl, rr, th_r - th_l, g.tau_alpha) {
        let near_is_p1 = rl < rr;
        let (near, far) = if near_is_p1 { (p1, p2) } else { (p2, p1) };
        let eta = (1.5 * g.eps2).atan2(g.eps1);
        let far_rot = near + rotate(far - near, if near_is_p1 { eta } else { -eta });
        let th_near = if near_is_p1 { th_l } else { th_r };
        let span = wrap(bearing(far_rot) - th_near);
        // The rotated endpoint must stay on the gap's side of the near endpoint.
        let span = if near_is_p1 { span } else { -span };
        if span <= 0.0 {
            return None;
        }
        let step = ego.bin_width();
        let sgn = if near_is_p1 { 1.0 } else { -1.0 };
        let bins = (span / step).floor() as usize;
        let mut kept = 0usize;
        let mut end = far_rot;
        for s in 1..=bins {
            let a = th_near + sgn * s as f64 * step;
            let Some((q, _)) = ray_line(V2::zeros(), dir(a), near, far_rot) else {
                break;
            };
            if ego.range(ego.index_of(a) as isize) < q.norm() {
                break;
            }
            kept = s;
            end = q;
        }
        if kept < 3 {
            return None;
        }
        let th_end = th_near + sgn * kept as f64 * step;
        if near_is_p1 {
            p2 = end;
            th_r = th_end;
        } else {
            p1 = end;
            th_l = th_end;
        }
        converted = true;
    }

    // 3. Radial extension: move the polar origin behind the robot by the radius of the free disc
    // around it, along the gap bisector; the new gap lines through the disc's intersections with
    // the old ones halve the gap angle and put the robot inside the region.
    let mut origin = V2::zeros();
    let mut extended = false;
    let s = ego.min_range();
    if g.radial_extension && s > 1e-3 {
        let e_b = dir(0.5 * (th_l + th_r));
        let q_b = -e_b * s;
        let hit1 = ray_line(q_b, unit(dir(th_l) * s - q_b), p1, p2);
        let hit2 = ray_line(q_b, unit(dir(th_r) * s - q_b), p1, p2);
        if let (Some((a, sa)), Some((b, sb))) = (hit1, hit2)
            && (-1e-9..=1.0 + 1e-9).contains(&sa)
            && (-1e-9..=1.0 + 1e-9).contains(&sb)
            && sa < sb
        {
            origin = q_b;
            p1 = a;
            p2 = b;
            extended = true;
        }
    }
    let th1 = bearing(p1 - origin);
    let th2 = th1 + wrap(bearing(p2 - origin) - th1).rem_euclid(2.0 * PI);
    if !(th2 > th1) {
        return None;
    }

    // 4. The gap's local goal, on the robot's side of things: the local goal itself when it is
    // visible inside the gap, else its bearing clamped into the inset gap, just beyond the curve.
    let chord = p2 - p1;
    let len = chord.norm();
    let u = unit(chord);
    let outward = perp_cw(u);
    let (goal, direct, through) = if len < 4.0 * r_ins {
        let mid = (p1 + p2) * 0.5 + outward * g.eps2;
        (mid, false, mid)
    } else {
        let inset = cfg.scoring.inflation_ratio * r_ins;
        let a = p1 + u * inset;
        let b = p2 - u * inset;
        let ta = bearing(a);
        let tb = ta + wrap(bearing(b) - ta).rem_euclid(2.0 * PI);
        // The goal's bearing on the branch centred on the gap, so clamping picks the near side.
        let m = 0.5 * (ta + tb);
        let phi = m + wrap(bearing(local_goal) - m);
        let inside = phi >= ta && phi <= tb && ego.is_visible(local_goal);
        let c = phi.clamp(ta, tb);
        let through = match ray_line(V2::zeros(), dir(c), p1, p2) {
            Some((q, _)) => q + outward * g.eps2,
            None => (p1 + p2) * 0.5 + outward * g.eps2,
        };
        if inside || (g.visible_goal && goal_visible(ego, local_goal, cfg)) {
            (local_goal, true, through)
        } else {
            (through, false, through)
        }
    };

    Some(PlanGap { source: *gap, p1, p2, origin, th1, th2, goal, direct, through, closed, converted, extended })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pg::config::PgConfig;

    /// The gap tests' 512-bin egocircle from a 360-degree scan whose range along bearing a is f(a).
    fn ego_from(f: impl Fn(f64) -> f32) -> Egocircle {
        crate::pg::gap::tests::ego_from(512, f)
    }

    #[test]
    fn wide_gaps_are_closed_around_the_goal_bearing() {
        let e = ego_from(|a| if a.abs() < 1.2 { f32::INFINITY } else { 1.0 });
        let mut cfg = PgConfig::holonomic();
        cfg.gaps.close_angle = PI / 2.0;
        // Closing alone: radial extension would halve the angle afterwards.
        cfg.gaps.radial_extension = false;
        let gap = Gap { l: e.index_of(-1.2), r: e.index_of(1.2), l_range: 1.0, r_range: 1.0, radial: false };
        let goal = dir(0.9) * 2.5;
        let pg = build(&e, &gap, goal, &cfg).unwrap();
        assert!(pg.closed);
        assert!((pg.th2 - pg.th1 - PI / 2.0).abs() < 1e-6, "{pg:?}");
        // Biased to keep the goal inside, but never past the original edge.
        assert!(pg.th1 <= 0.9 && pg.th2 >= 0.9 - 1e-9);
        assert!(pg.th2 <= e.angle(gap.r as isize) + 1e-9);
    }

    #[test]
    fn with_the_reference_rule_a_visible_goal_in_front_of_a_wall_becomes_every_gaps_goal() {
        // A wall 2.5 m ahead spanning +-1 rad, open beyond; the goal 1.2 m ahead lies in no gap.
        let e = ego_from(|a| if a.abs() < 1.0 { (2.5 / a.cos()) as f32 } else { f32::INFINITY });
        let mut cfg = PgConfig::default();
        let gap =
            Gap { l: e.index_of(1.0), r: e.index_of(-1.0), l_range: 2.5 / 1f64.cos(), r_range: 3.0, radial: false };
        let goal = V2::new(1.2, 0.0);
        assert!(goal_visible(&e, goal, &cfg));
        cfg.gaps.visible_goal = false;
        let pg = build(&e, &gap, goal, &cfg).unwrap();
        assert!(!pg.direct, "the goal is outside the gap: clamped into it");
        cfg.gaps.visible_goal = true;
        let pg = build(&e, &gap, goal, &cfg).unwrap();
        assert!(pg.direct);
        assert_eq!(pg.goal, goal);
        // An obstacle nearer than the goal within 45 degrees of its bearing hides it.
        let e = ego_from(|a| {
            if (a - 0.5).abs() < 0.05 {
                0.8
            } else if a.abs() < 1.0 {
                (2.5 / a.cos()) as f32
            } else {
                f32::INFINITY
            }
        });
        assert!(!goal_visible(&e, goal, &cfg));
    }

    #[test]
    fn a_visible_goal_inside_the_gap_is_used_directly() {
        let e = ego_from(|a| if a.abs() < 0.6 { f32::INFINITY } else { 1.0 });
        let cfg = PgConfig::holonomic();
        let gap = Gap { l: e.index_of(-0.6), r: e.index_of(0.6), l_range: 1.0, r_range: 1.0, radial: false };
        let pg = build(&e, &gap, V2::new(2.0, 0.1), &cfg).unwrap();
        assert!(pg.direct);
        assert_eq!(pg.goal, V2::new(2.0, 0.1));
        // A goal off to the side is clamped into the gap, just beyond its curve.
        let pg = build(&e, &gap, V2::new(0.0, 2.0), &cfg).unwrap();
        assert!(!pg.direct);
        assert!(bearing(pg.goal) < 0.6 && bearing(pg.goal) > 0.0);
        assert!(pg.goal.norm() > 0.8, "{:?}", pg.goal);
    }

    #[test]
    fn radial_extension_moves_the_origin_behind_and_halves_the_angle() {
        let e = ego_from(|a| if a.abs() < 0.8 { 2.0 } else { 0.6 });
        let mut cfg = PgConfig::default();
        cfg.gaps.radial_extension = true;
        let gap = Gap { l: e.index_of(-0.8), r: e.index_of(0.8), l_range: 2.0, r_range: 2.0, radial: false };
        let pg = build(&e, &gap, V2::new(3.0, 0.0), &cfg).unwrap();
        assert!(pg.extended);
        assert!(pg.origin.x < 0.0 && pg.origin.y.abs() < 1e-9);
        assert!((pg.origin.norm() - e.min_range()).abs() < 1e-9);
        assert!(pg.th2 - pg.th1 <= 0.5 * 1.6 + 0.02, "{} ", pg.th2 - pg.th1);
    }

    #[test]
    fn a_radial_gap_is_converted_to_face_the_robot() {
        // The wall's end at (1, -0.3) bearing and a far wall 2.5 m away: a radial gap.
        let e = ego_from(|a| {
            if (-PI / 2.0..-0.3).contains(&a) {
                (1.0 / a.cos().max(1e-3)) as f32
            } else if (-0.3..0.8).contains(&a) {
                2.5
            } else {
                f32::INFINITY
            }
        });
        let mut cfg = PgConfig::default();
        cfg.gaps.radial_extension = false;
        let l = e.index_of(-0.3) - 1;
        let gap = Gap { l, r: l + 1, l_range: e.range(l as isize), r_range: e.range(l as isize + 1), radial: true };
        let pg = build(&e, &gap, V2::new(2.0, 0.5), &cfg).expect("converted");
        assert!(pg.converted);
        assert!(pg.th2 - pg.th1 > 3.0 * e.bin_width());
        assert!(!is_radial(pg.p1.norm(), pg.p2.norm(), pg.th2 - pg.th1, cfg.gaps.tau_alpha), "{pg:?}");
    }
}
