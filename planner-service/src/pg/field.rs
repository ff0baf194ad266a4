//! The potential field with circulation of one gap, and its forward integration into a
//! trajectory (paper section II-B).
//!
//! x_dot = c1 + c2 + a, with
//! - c1 = R(+pi/2) unit(p1 - x) exp(-|theta_x - theta_1| / sigma): circulation about the
//!   clockwise endpoint, pointing into the gap on its gap line;
//! - c2 = R(-pi/2) unit(p2 - x) exp(-|theta_2 - theta_x| / sigma): the same about the
//!   counter-clockwise endpoint;
//! - a: the unit vector towards the gap's goal, its bearing clamped into [theta_1, theta_2].
//!
//! Angles are bearings seen from the gap's polar origin. On a gap line the circulation is
//! perpendicular and inward and the attractor is inward or parallel, and no fixed point exists
//! inside the (convex) gap region, so the flow leaves through the gap curve (the paper's
//! guarantee; see the property test below).

use super::config::TrajectoryConfig;
use super::manipulation::PlanGap;
use crate::fixed::FixedVec;
use crate::geometry::{Pose, V2, angle_between, bearing, dir, perp_ccw, perp_cw, unit};

/// The vector field of one gap.
#[derive(Debug, Clone, Copy)]
pub struct GapField {
    origin: V2,
    p1: V2,
    p2: V2,
    /// Directions of the gap lines (bearings theta_1, theta_2 from the polar origin).
    u1: V2,
    u2: V2,
    /// The bisector, for a start exactly at the polar origin.
    mid: V2,
    goal: V2,
    direct: bool,
    inv_sigma: f64,
}

impl GapField {
    /// The field of `gap` with circulation band `sigma` \[rad\].
    pub fn new(gap: &PlanGap, sigma: f64) -> Self {
        Self {
            origin: gap.origin,
            p1: gap.p1,
            p2: gap.p2,
            u1: dir(gap.th1),
            u2: dir(gap.th2),
            mid: dir(0.5 * (gap.th1 + gap.th2)),
            goal: gap.goal,
            direct: gap.direct,
            inv_sigma: 1.0 / sigma,
        }
    }

    /// Direction `d` with its bearing clamped into the gap's cone [theta_1, theta_2] (which is
    /// at most pi wide): itself inside, else the nearer gap line's direction.
    #[inline]
    fn clamp_into_gap(&self, d: V2) -> V2 {
        let n = d.norm();
        if n < 1e-12 {
            return self.mid;
        }
        let d = d / n;
        let cross = |a: V2, b: V2| a.x * b.y - a.y * b.x;
        if cross(self.u1, d) >= 0.0 && cross(d, self.u2) >= 0.0 {
            d
        } else if d.dot(&self.u1) >= d.dot(&self.u2) {
            self.u1
        } else {
            self.u2
        }
    }

    /// The field at `x`.
    #[inline]
    pub fn velocity(&self, x: V2) -> V2 {
        let to_goal = self.goal - x;
        if self.direct {
            return unit(to_goal);
        }
        let attract = self.clamp_into_gap(to_goal);
        let rel = x - self.origin;
        // At the polar origin itself the bearing is undefined: use the attractor's.
        let from = if rel.norm_squared() < 1e-18 { attract } else { rel };
        let w1 = (-angle_between(from, self.u1) * self.inv_sigma).exp();
        let w2 = (-angle_between(from, self.u2) * self.inv_sigma).exp();
        let c1 = perp_ccw(unit(self.p1 - x)) * w1;
        let c2 = perp_cw(unit(self.p2 - x)) * w2;
        c1 + c2 + attract
    }

    /// Squared range from the polar origin beyond which `x` is past the gap: beyond both endpoint
    /// ranges by `margin`, and beyond the goal.
    fn passed_range2(&self, margin: f64) -> f64 {
        let curve = (self.p1 - self.origin).norm().max((self.p2 - self.origin).norm()) + margin;
        let r = curve.max((self.goal - self.origin).norm());
        r * r
    }
}

/// Why integration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntegrationEnd {
    /// Within `goal_reached` of the gap's goal.
    ReachedGoal,
    /// Through the gap.
    PassedGap,
    /// The horizon ran out.
    Horizon,
    /// The pose buffer is full.
    Capacity,
}

/// Integrates the field from `start` with forward Euler steps of `cfg.dt` for at most
/// `cfg.horizon`, keeping a pose whenever it is `cfg.pose_spacing` from the last kept one. The
/// first pose is `start`. The poses' headings are left 0: [`set_headings`] gives them where they
/// are needed (a trajectory switched to, a footprint that turns with the robot), an arctangent a
/// pose. Allocation-free: `out` keeps its capacity.
pub fn integrate(field: &GapField, start: V2, cfg: &TrajectoryConfig, out: &mut FixedVec<Pose>) -> IntegrationEnd {
    out.clear();
    let _ = out.push(Pose::new(start.x, start.y, 0.0));
    let mut x = start;
    let mut last = start;
    let spacing2 = cfg.pose_spacing * cfg.pose_spacing;
    let steps = (cfg.horizon / cfg.dt).ceil() as usize;
    let mut end = IntegrationEnd::Horizon;
    let passed2 = field.passed_range2(cfg.pass_margin);
    let reached2 = cfg.goal_reached * cfg.goal_reached;
    for _ in 0..steps {
        if (field.goal - x).norm_squared() < reached2 {
            end = IntegrationEnd::ReachedGoal;
            break;
        }
        if (x - field.origin).norm_squared() > passed2 {
            end = IntegrationEnd::PassedGap;
            break;
        }
        x += field.velocity(x) * cfg.dt;
        if !(x.x.is_finite() && x.y.is_finite()) {
            break;
        }
        if (x - last).norm_squared() >= spacing2 {
            if out.push(Pose::new(x.x, x.y, 0.0)).is_err() {
                end = IntegrationEnd::Capacity;
                break;
            }
            last = x;
        }
    }
    // Keep the exact end point so short trajectories still reach their end.
    if (x - last).norm_squared() > 1e-8 && x.x.is_finite() && x.y.is_finite() {
        let _ = out.push(Pose::new(x.x, x.y, 0.0));
    }
    end
}

/// Gives every pose the heading towards the next one (the last keeps its predecessor's).
pub fn set_headings(poses: &mut [Pose]) {
    let n = poses.len();
    for i in 0..n.saturating_sub(1) {
        let d = poses[i + 1].pos() - poses[i].pos();
        poses[i].yaw = if d.norm_squared() > 1e-18 {
            bearing(d)
        } else if i > 0 {
            poses[i - 1].yaw
        } else {
            0.0
        };
    }
    if n >= 2 {
        poses[n - 1].yaw = poses[n - 2].yaw;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap;
    use crate::pg::gap::Gap;
    use core::f64::consts::PI;
    use proptest::prelude::*;

    fn convex_gap(th1: f64, ext: f64, r1: f64, r2: f64, goal_beyond: f64, goal_frac: f64) -> PlanGap {
        let p1 = dir(th1) * r1;
        let p2 = dir(th1 + ext) * r2;
        // The goal just beyond the gap curve, at a point along it.
        let c = p1 + (p2 - p1) * goal_frac;
        let outward = perp_cw(unit(p2 - p1));
        PlanGap {
            source: Gap { l: 0, r: 1, l_range: r1, r_range: r2, radial: false },
            p1,
            p2,
            origin: V2::zeros(),
            th1,
            th2: th1 + ext,
            goal: c + outward * goal_beyond,
            direct: false,
            through: c + outward * goal_beyond,
            closed: false,
            converted: false,
            extended: false,
        }
    }

    fn cross(a: V2, b: V2) -> f64 {
        a.x * b.y - a.y * b.x
    }

    #[test]
    fn on_a_gap_line_the_field_points_inwards() {
        let g = convex_gap(-0.5, 1.0, 2.0, 2.0, 0.2, 0.5);
        let f = GapField::new(&g, 0.3);
        for t in [0.2, 0.8, 1.5] {
            let x = dir(-0.5) * t;
            let v = f.velocity(x);
            // Inward of the line at bearing -0.5 means counter-clockwise of it.
            assert!(cross(dir(-0.5), v) >= -1e-9, "t {t}: {v:?}");
            let x = dir(0.5) * t;
            assert!(cross(dir(0.5), f.velocity(x)) <= 1e-9);
        }
    }

    #[test]
    fn the_trajectory_ends_through_the_gap_with_spaced_poses() {
        let g = convex_gap(-0.4, 0.8, 2.0, 2.2, 0.2, 0.5);
        let f = GapField::new(&g, 0.3);
        let mut out = FixedVec::with_capacity(400);
        let cfg = TrajectoryConfig { max_poses: 400, ..TrajectoryConfig::default() };
        let end = integrate(&f, V2::zeros(), &cfg, &mut out);
        set_headings(out.as_mut_slice());
        assert!(matches!(end, IntegrationEnd::ReachedGoal | IntegrationEnd::PassedGap), "{end:?}");
        for w in out.windows(2).take(out.len().saturating_sub(2)) {
            let d = (w[1].pos() - w[0].pos()).norm();
            assert!((0.05 - 1e-9..0.1).contains(&d), "spacing {d}");
            assert!(wrap(w[0].yaw - bearing(w[1].pos() - w[0].pos())).abs() < 1e-9);
        }
        assert!(out.last().unwrap().pos().norm() > 2.0);
    }

    /// Where the segment a-b crosses the segment c-d, if it does.
    fn segments_cross(a: V2, b: V2, c: V2, d: V2) -> bool {
        let d1 = cross(b - a, c - a);
        let d2 = cross(b - a, d - a);
        let d3 = cross(d - c, a - c);
        let d4 = cross(d - c, b - c);
        d1 * d2 < 0.0 && d3 * d4 < 0.0
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

        /// The paper's guarantee, idealised holonomic setting: for a convex gap (angle <= pi/2)
        /// and any start inside the gap region, the flow never crosses a gap line and leaves
        /// through the gap curve.
        #[test]
        fn the_flow_leaves_a_convex_gap_through_its_curve(
            th1 in -PI..PI,
            ext in 0.15f64..(PI / 2.0),
            r1 in 0.6f64..3.0,
            r2 in 0.6f64..3.0,
            goal_beyond in 0.05f64..1.0,
            goal_frac in 0.05f64..0.95,
            u in 0.02f64..0.98,
            v in 0.02f64..0.98,
        ) {
            let g = convex_gap(th1, ext, r1, r2, goal_beyond, goal_frac);
            let f = GapField::new(&g, 0.3);
            // A start inside the triangle (origin, p1, p2), by barycentric sampling.
            let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
            let start = g.p1 * u + g.p2 * v;
            prop_assume!(cross(g.p2 - g.p1, start - g.p1) > 1e-3);
            // Stop close to the goal only: the guarantee is about the flow, not the stopping rule.
            let cfg = TrajectoryConfig { pass_margin: 0.3, goal_reached: 0.01, max_poses: 4096, pose_spacing: 0.01, ..TrajectoryConfig::default() };
            let mut out = FixedVec::with_capacity(4096);
            integrate(&f, start, &cfg, &mut out);
            let mut exited = false;
            for w in out.windows(2) {
                let (a, b) = (w[0].pos(), w[1].pos());
                // Crossing the gap curve is the only way out.
                if segments_cross(a, b, g.p1, g.p2) {
                    exited = true;
                    break;
                }
                prop_assert!(!segments_cross(a, b, V2::zeros(), g.p1), "crossed the gap line of p1 at {a:?}");
                prop_assert!(!segments_cross(a, b, V2::zeros(), g.p2), "crossed the gap line of p2 at {a:?}");
            }
            // Either it crossed the curve, or it reached the goal without leaving the region
            // (impossible: the goal is beyond the curve), so it must have crossed.
            prop_assert!(exited, "never crossed the gap curve; end {:?}", out.last());
        }
    }
}
