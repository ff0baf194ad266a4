//! The bumper footprint and its exact distance to a grid cell.

use interfaces::msg::Pose2D;

/// The bumper footprint of the robot, centred on the base origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprint {
    /// A disc.
    Circle {
        /// [m]
        radius: f64,
    },
    /// A rectangle aligned with the base.
    Rectangle {
        /// Extent along the base's x axis [m].
        length: f64,
        /// Extent along the base's y axis [m].
        width: f64,
    },
}

impl Footprint {
    /// Radius of the smallest disc about the base origin that contains the footprint [m].
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rectangle { length, width } => (0.5 * length).hypot(0.5 * width),
        }
    }

    /// Distance [m] between the footprint at `pose` and the axis-aligned square
    /// `[x0, x1] x [y0, y1]`; exactly 0 when they touch or overlap.
    pub fn distance_to_box(&self, pose: &Pose2D, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
        match *self {
            Footprint::Circle { radius } => {
                let d = point_box_distance(pose.x, pose.y, x0, y0, x1, y1);
                if d <= radius { 0.0 } else { d - radius }
            }
            Footprint::Rectangle { length, width } => {
                rect_box_distance(pose, 0.5 * length, 0.5 * width, x0, y0, x1, y1)
            }
        }
    }
}

/// Distance from a point to an axis-aligned box (0 inside or on it).
#[inline]
pub(super) fn point_box_distance(px: f64, py: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let dx = (x0 - px).max(px - x1).max(0.0);
    let dy = (y0 - py).max(py - y1).max(0.0);
    dx.hypot(dy)
}

/// Distance between an oriented rectangle (half extents `a`, `b` about `pose`) and an
/// axis-aligned box; 0 when they touch or overlap.
fn rect_box_distance(pose: &Pose2D, a: f64, b: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
    let (s, c) = pose.yaw.sin_cos();
    let (bx, by) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hx, hy) = (0.5 * (x1 - x0), 0.5 * (y1 - y0));
    let (dx, dy) = (bx - pose.x, by - pose.y);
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
        let (px, py) = (pose.x + c * ca - s * cb, pose.y + s * ca + c * cb);
        best = best.min(point_box_distance(px, py, x0, y0, x1, y1));
    }
    for (px, py) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)] {
        let (qx, qy) = (px - pose.x, py - pose.y);
        let (lx, ly) = (c * qx + s * qy, -s * qx + c * qy);
        let ex = (lx.abs() - a).max(0.0);
        let ey = (ly.abs() - b).max(0.0);
        best = best.min(ex.hypot(ey));
    }
    best
}
