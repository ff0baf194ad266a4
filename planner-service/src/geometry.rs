//! Planar geometry shared by the local planners, perception, the safety layer and the navigator
//! (vectors, poses); [`interfaces::geometry`] has what the simulator shares too.

use interfaces::geometry::fast_atan2;

pub use nalgebra::Vector2;

/// A point or vector in the robot (or odom) frame \[m\].
pub type V2 = Vector2<f64>;

/// Wraps an angle to [-pi, pi): [`interfaces::geometry::wrap_right_open`], where the reason for
/// the simulator's different range is written.
pub use interfaces::geometry::wrap_right_open as wrap;

/// Rotates `v` by `a` radians counter-clockwise.
#[inline]
pub fn rotate(v: V2, a: f64) -> V2 {
    let (s, c) = a.sin_cos();
    V2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// `v` rotated by +90 degrees.
#[inline]
pub fn perp_ccw(v: V2) -> V2 {
    V2::new(-v.y, v.x)
}

/// `v` rotated by -90 degrees.
#[inline]
pub fn perp_cw(v: V2) -> V2 {
    V2::new(v.y, -v.x)
}

/// Unit vector of `v`, or zero for a (near) zero vector.
#[inline]
pub fn unit(v: V2) -> V2 {
    let n = v.norm();
    if n > 1e-12 { v / n } else { V2::zeros() }
}

/// Unit vector at angle `a`.
#[inline]
pub fn dir(a: f64) -> V2 {
    let (s, c) = a.sin_cos();
    V2::new(c, s)
}

/// Bearing of `v`.
#[inline]
pub fn bearing(v: V2) -> f64 {
    v.y.atan2(v.x)
}

/// Unsigned angle between two non-zero vectors \[rad\], in [0, pi].
#[inline]
pub fn angle_between(a: V2, b: V2) -> f64 {
    fast_atan2((a.x * b.y - a.y * b.x).abs(), a.dot(&b))
}

/// A planar pose (position and heading).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position \[m\].
    pub x: f64,
    /// Position \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub yaw: f64,
}

impl Pose {
    /// A pose.
    pub const fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Position as a vector.
    #[inline]
    pub fn pos(&self) -> V2 {
        V2::new(self.x, self.y)
    }

    /// `self` composed with `other` (other expressed in self's frame).
    #[inline]
    pub fn compose(&self, other: &Pose) -> Pose {
        let p = self.pos() + rotate(other.pos(), self.yaw);
        Pose::new(p.x, p.y, wrap(self.yaw + other.yaw))
    }

    /// The inverse transform.
    #[inline]
    pub fn inverse(&self) -> Pose {
        let p = rotate(-self.pos(), -self.yaw);
        Pose::new(p.x, p.y, wrap(-self.yaw))
    }

    /// `other` expressed in the frame of `self` (self^-1 * other).
    #[inline]
    pub fn relative(&self, other: &Pose) -> Pose {
        self.inverse().compose(other)
    }

    /// Maps a point from this pose's frame into the parent frame.
    #[inline]
    pub fn apply(&self, p: V2) -> V2 {
        self.pos() + rotate(p, self.yaw)
    }

    /// True if every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{PI, TAU};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn wrap_lands_in_half_open_range(a in -1e4f64..1e4) {
            let w = wrap(a);
            prop_assert!((-PI..PI).contains(&w));
            prop_assert!(((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9);
        }

        #[test]
        fn relative_then_compose_is_identity(
            x in -10.0f64..10.0, y in -10.0f64..10.0, a in -3.0f64..3.0,
            u in -10.0f64..10.0, v in -10.0f64..10.0, b in -3.0f64..3.0,
        ) {
            let p = Pose::new(x, y, a);
            let q = Pose::new(u, v, b);
            let r = p.compose(&p.relative(&q));
            prop_assert!((r.x - q.x).abs() < 1e-9 && (r.y - q.y).abs() < 1e-9);
            prop_assert!(wrap(r.yaw - q.yaw).abs() < 1e-9);
        }
    }
}
