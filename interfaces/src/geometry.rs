//! Planar geometry shared by the planner and the simulator, defined once.

use core::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};

use crate::msg::Pose2D;

// The two angle wraps. Both are kept, each named by its range, because the benchmark's outcomes
// depend on their last bits: the planner's form rounds every angle it wraps (`a + pi - pi` is not
// `a` bit for bit), the simulator's returns an angle already in range unchanged. Replacing either
// by the other changed the outcomes of development runs, so the planner (poses, gaps, control,
// DWA) keeps [-pi, pi) and the simulator (ground truth, path sampling) keeps (-pi, pi].

/// An angle wrapped into [-pi, pi): the planner's wrap.
#[inline]
pub fn wrap_right_open(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// An angle wrapped into (-pi, pi], unchanged when already there: the simulator's wrap.
pub fn wrap_left_open(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// atan2 to within 1e-5 rad, several times faster than the libm one (a minimax polynomial on
/// one octant): for binning bearings, selecting beams with a margin and weighting the
/// circulation, where that error is far below a bin, a margin or a meaningful weight change.
/// `fast_atan2(0, 0)` is 0.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    // Selects rather than branches, so that loops calling it vectorise.
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let z = num / if den == 0.0 { 1.0 } else { den };
    let z2 = z * z;
    let a = z
        * (0.999_977_26
            + z2 * (-0.332_623_47
                + z2 * (0.193_543_46 + z2 * (-0.116_432_87 + z2 * (0.052_653_32 - 0.011_721_20 * z2)))));
    let a = if swap { FRAC_PI_2 - a } else { a };
    let a = if x < 0.0 { PI - a } else { a };
    let a = if y < 0.0 { -a } else { a };
    if den == 0.0 { 0.0 } else { a }
}

/// sqrt(x^2 + y^2) to within one unit in the last place, without over- or underflow: Borges's
/// corrected algorithm ("An improved algorithm for hypot(a, b)", 2019, its variant without a
/// fused multiply-add), computed inline for every pair whose squares neither over- nor
/// underflow and left to `f64::hypot` for the rest. The planner's perception takes several per
/// bin and per cycle; the call into the C library cost more than the arithmetic. The operations
/// are glibc's own (2.35 and later, x86-64), so its results are the same there bit for bit
/// (test), and on any other C library the planner's results do not depend on its hypot.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    // 2^511, 2^-459, 2^-54: within them the squares and their sum are exact enough and finite.
    const LARGE: f64 = f64::from_bits(0x5FE0_0000_0000_0000);
    const TINY: f64 = f64::from_bits(0x2340_0000_0000_0000);
    const EPS: f64 = f64::from_bits(0x3C90_0000_0000_0000);
    let (x, y) = (x.abs(), y.abs());
    let (ax, ay) = if x < y { (y, x) } else { (x, y) };
    // Every comparison is false for a NaN, and an infinity exceeds LARGE.
    if !(ax <= LARGE && ay >= TINY && ay > ax * EPS) {
        return x.hypot(y);
    }
    let h = (ax * ax + ay * ay).sqrt();
    // The square root of the rounded sum, corrected by the rounding errors of the squares.
    let (t1, t2) = if h <= 2.0 * ay {
        let delta = h - ay;
        (ax * (2.0 * delta - ax), (delta - 2.0 * (ax - ay)) * delta)
    } else {
        let delta = h - ax;
        (2.0 * delta * (ax - 2.0 * ay), (4.0 * delta - ay) * ay + delta * delta)
    };
    h - (t1 + t2) / (2.0 * h)
}

/// Shape of the robot about its base origin (x forward, y left): what the planner keeps clear in
/// perception space and what the simulator's bumper touches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "shape", deny_unknown_fields)]
pub enum Footprint {
    /// A disc centred on the base origin.
    Circle {
        /// Radius \[m\].
        radius: f64,
    },
    /// A rectangle around the base origin, aligned with the base.
    Rectangle {
        /// Extent ahead of the origin \[m\].
        front: f64,
        /// Extent behind the origin \[m\].
        rear: f64,
        /// Half width \[m\].
        half_width: f64,
    },
}

impl Footprint {
    /// Radius of the smallest disc around the origin that contains the footprint \[m\].
    pub fn circumscribed_radius(&self) -> f64 {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rectangle { front, rear, half_width } => front.max(rear).hypot(half_width),
        }
    }

    /// Radius of the largest disc around the origin inside the footprint \[m\].
    pub fn inscribed_radius(&self) -> f64 {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rectangle { front, rear, half_width } => front.min(rear).min(half_width),
        }
    }

    /// Distance \[m\] between the footprint at `pose` and the axis-aligned box
    /// `[x0, x1] x [y0, y1]`; exactly 0 when they touch or overlap.
    pub fn distance_to_box(&self, pose: &Pose2D, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
        match *self {
            Footprint::Circle { radius } => {
                let d = point_box_distance(pose.x, pose.y, x0, y0, x1, y1);
                if d <= radius { 0.0 } else { d - radius }
            }
            Footprint::Rectangle { front, rear, half_width } => {
                // The rectangle's centre lies (front - rear) / 2 ahead of the origin; for a
                // centred one the offset is exactly 0 and the centre is the pose itself.
                let ahead = 0.5 * (front - rear);
                let (s, c) = pose.yaw.sin_cos();
                let centre = Pose2D { x: pose.x + c * ahead, y: pose.y + s * ahead, yaw: pose.yaw };
                rect_box_distance(&centre, 0.5 * (front + rear), half_width, x0, y0, x1, y1)
            }
        }
    }
}

/// Distance from a point to an axis-aligned box (0 inside or on it).
#[inline]
pub fn point_box_distance(px: f64, py: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let dx = (x0 - px).max(px - x1).max(0.0);
    let dy = (y0 - py).max(py - y1).max(0.0);
    dx.hypot(dy)
}

/// Distance between an oriented rectangle (half extents `a`, `b` about `centre`) and an
/// axis-aligned box; 0 when they touch or overlap.
fn rect_box_distance(centre: &Pose2D, a: f64, b: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let (s, c) = centre.yaw.sin_cos();
    let (bx, by) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * (x1 - x0), 0.5 * (y1 - y0));
    let (dx, dy) = (bx - centre.x, by - centre.y);
    // Separating axis test over the four edge normals; closed intervals, so touching overlaps.
    let sep_x = dx.abs() > hx + a * c.abs() + b * s.abs();
    let sep_y = dy.abs() > hy + a * s.abs() + b * c.abs();
    let sep_u = (dx * c + dy * s).abs() > a + hx * c.abs() + hy * s.abs();
    let sep_v = (-dx * s + dy * c).abs() > b + hx * s.abs() + hy * c.abs();
    if !(sep_x || sep_y || sep_u || sep_v) {
        return 0.0;
    }
    // Disjoint convex polygons: the distance is reached at a vertex of one of them.
    let mut best = f64::INFINITY;
    for (ca, cb) in [(a, b), (-a, b), (-a, -b), (a, -b)] {
        let (px, py) = (centre.x + c * ca - s * cb, centre.y + s * ca + c * cb);
        best = best.min(point_box_distance(px, py, x0, y0, x1, y1));
    }
    for (px, py) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
        let (qx, qy) = (px - centre.x, py - centre.y);
        let (lx, ly) = (c * qx + s * qy, -s * qx + c * qy);
        let ex = (lx.abs() - a).max(0.0);
        let ey = (ly.abs() - b).max(0.0);
        best = best.min(ex.hypot(ey));
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_wrap_keeps_its_range_and_only_the_simulators_keeps_angles_in_range_as_they_are() {
        assert_eq!(wrap_right_open(PI), -PI);
        assert_eq!(wrap_left_open(PI), PI);
        assert_eq!(wrap_left_open(-PI), PI);
        assert!((wrap_right_open(3.0 * PI + 0.1) - (-PI + 0.1)).abs() < 1e-12);
        assert!((wrap_left_open(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
        // Why there are two: the planner's wrap moves an angle already in range by a rounding
        // step, the simulator's does not.
        assert_eq!(wrap_left_open(0.1), 0.1);
        assert_ne!(wrap_right_open(0.1), 0.1);
        assert!((wrap_right_open(0.1) - 0.1).abs() < 1e-15);
    }
    use proptest::prelude::*;

    #[test]
    fn fast_atan2_is_within_its_bound_on_a_grid_and_zero_at_the_origin() {
        for i in -50..=50 {
            for j in -50..=50 {
                let (y, x) = (i as f64 * 0.37, j as f64 * 0.41);
                if x == 0.0 && y == 0.0 {
                    continue;
                }
                assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 1e-5, "({y}, {x})");
            }
        }
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    /// The C library's hypot bit for bit where it is glibc's on x86-64 (the same operations),
    /// elsewhere within two units in the last place of it.
    fn reference_hypot_matches(x: f64, y: f64) -> bool {
        let h = hypot(x, y);
        if cfg!(all(target_os = "linux", target_env = "gnu", target_arch = "x86_64")) {
            return h.to_bits() == x.hypot(y).to_bits() || (h.is_nan() && x.hypot(y).is_nan());
        }
        let r = x.hypot(y);
        h == r || (h - r).abs() <= 2.0 * f64::EPSILON * r
    }

    #[test]
    fn hypot_handles_the_edges_as_the_c_library() {
        let edges = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            1e-300,
            1e-150,
            1e-140,
            0.5,
            1.0,
            3.0,
            1e150,
            1e154,
            1e300,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &x in &edges {
            for &y in &edges {
                for (x, y) in [(x, y), (-x, y), (x, -y)] {
                    assert!(reference_hypot_matches(x, y), "hypot({x:e}, {y:e}) = {:e}", hypot(x, y));
                }
            }
        }
        assert_eq!(hypot(3.0, 4.0), 5.0);
        assert_eq!(hypot(f64::NAN, f64::INFINITY), f64::INFINITY);
        assert!(hypot(f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn hypot_matches_the_c_library_on_a_million_pairs() {
        // Metric magnitudes of every scale the planner sees, and ratios near the branch.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..1_000_000 {
            let (a, b) = (next(), next());
            let x = (a >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi((a % 13) as i32 - 6);
            let y = (b >> 11) as f64 / (1u64 << 53) as f64 * 10f64.powi((b % 13) as i32 - 6);
            let y = if b & 1 == 0 { y } else { x * (0.5 + (b >> 40) as f64 / (1u64 << 24) as f64) };
            assert!(reference_hypot_matches(x, -y), "hypot({x:e}, {y:e})");
        }
    }

    proptest! {
        #[test]
        fn fast_atan2_is_within_1e5_rad(y in -100.0f64..100.0, x in -100.0f64..100.0) {
            prop_assume!(x != 0.0 || y != 0.0);
            prop_assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 1e-5);
        }
    }

    #[test]
    fn footprint_radii_and_a_rectangle_ahead_of_its_origin() {
        let rect = Footprint::Rectangle { front: 0.6, rear: 0.2, half_width: 0.3 };
        assert_eq!(rect.circumscribed_radius(), 0.6f64.hypot(0.3));
        assert_eq!(rect.inscribed_radius(), 0.2);
        let at_origin = Pose2D::default();
        // A box 0.1 m ahead of the front edge, and one 0.1 m behind the rear edge.
        assert!((rect.distance_to_box(&at_origin, 0.7, -0.1, 0.8, 0.1) - 0.1).abs() < 1e-12);
        assert!((rect.distance_to_box(&at_origin, -0.4, -0.1, -0.3, 0.1) - 0.1).abs() < 1e-12);
        // Turned by 90 degrees the front points along +y.
        let turned = Pose2D { x: 0.0, y: 0.0, yaw: FRAC_PI_2 };
        assert!((rect.distance_to_box(&turned, -0.1, 0.7, 0.1, 0.8) - 0.1).abs() < 1e-12);
        assert_eq!(rect.distance_to_box(&turned, -0.1, 0.5, 0.1, 0.8), 0.0);
        let disc = Footprint::Circle { radius: 0.25 };
        assert_eq!(disc.distance_to_box(&at_origin, 0.25, -1.0, 1.0, 1.0), 0.0);
        assert!((disc.distance_to_box(&at_origin, 0.5, -1.0, 1.0, 1.0) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn footprints_read_from_configuration_by_shape() {
        #[derive(Deserialize)]
        struct Robot {
            footprint: Footprint,
        }
        let r: Robot =
            toml::from_str("footprint = { shape = \"rectangle\", front = 0.5, rear = 0.1, half_width = 0.2 }").unwrap();
        assert_eq!(r.footprint, Footprint::Rectangle { front: 0.5, rear: 0.1, half_width: 0.2 });
        assert!(toml::from_str::<Robot>("footprint = { shape = \"circle\", radius = 0.2, width = 1.0 }").is_err());
    }
}
