//! Planar geometry shared by the planner stages.

use core::f64::consts::{PI, TAU};

pub use nalgebra::Vector2;

/// A point or vector in the robot (or odom) frame [m].
pub type V2 = Vector2<f64>;

/// Wraps an angle to [-pi, pi).
#[inline]
pub fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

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

/// atan2 to within 1e-5 rad, several times faster than the libm one: for binning and for the
/// circulation's weights, where that error is far below a bin or a meaningful weight change.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax { (ax, ay, true) } else { (ay, ax, false) };
    if den == 0.0 {
        return 0.0;
    }
    let z = num / den;
    let z2 = z * z;
    // Minimax polynomial for atan on [0, 1].
    let mut a = z
        * (0.999_977_26
            + z2 * (-0.332_623_47
                + z2 * (0.193_543_46 + z2 * (-0.116_432_87 + z2 * (0.052_653_32 - 0.011_721_20 * z2)))));
    if swap {
        a = core::f64::consts::FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// Unsigned angle between two non-zero vectors [rad], in [0, pi].
#[inline]
pub fn angle_between(a: V2, b: V2) -> f64 {
    fast_atan2((a.x * b.y - a.y * b.x).abs(), a.dot(&b))
}

/// A planar pose (position and heading).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position [m].
    pub x: f64,
    /// Position [m].
    pub y: f64,
    /// Heading [rad].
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

/// A vector whose capacity is fixed at construction: `push` beyond it is refused instead of
/// reallocating, so a buffer sized at start-up never touches the heap again.
#[derive(Debug, Clone)]
pub struct FixedVec<T> {
    items: Vec<T>,
}

impl<T> FixedVec<T> {
    /// An empty vector holding at most `capacity` items (allocates once, here).
    pub fn with_capacity(capacity: usize) -> Self {
        Self { items: Vec::with_capacity(capacity) }
    }

    /// Appends `item`; gives it back if the vector is full.
    #[inline]
    pub fn push(&mut self, item: T) -> Result<(), T> {
        if self.items.len() < self.items.capacity() {
            self.items.push(item);
            Ok(())
        } else {
            Err(item)
        }
    }

    /// Removes every item (keeps the capacity).
    #[inline]
    pub fn clear(&mut self) {
        self.items.clear();
    }

    /// Number of items.
    #[inline]
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True if empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// True if full.
    #[inline]
    pub fn is_full(&self) -> bool {
        self.items.len() == self.items.capacity()
    }

    /// The fixed capacity.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.items.capacity()
    }

    /// Removes and returns the last item.
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        self.items.pop()
    }

    /// Shortens to `len` items.
    #[inline]
    pub fn truncate(&mut self, len: usize) {
        self.items.truncate(len);
    }

    /// The items.
    #[inline]
    pub fn as_slice(&self) -> &[T] {
        &self.items
    }

    /// The items, mutably.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.items
    }

    /// Last item.
    #[inline]
    pub fn last_mut(&mut self) -> Option<&mut T> {
        self.items.last_mut()
    }

    /// Keeps the items for which `f` is true, in order.
    pub fn retain(&mut self, f: impl FnMut(&T) -> bool) {
        self.items.retain(f);
    }
}

impl<T: Clone> FixedVec<T> {
    /// Replaces the contents with a copy of `other` (truncated to the capacity).
    pub fn copy_from(&mut self, other: &[T]) {
        self.items.clear();
        let n = other.len().min(self.items.capacity());
        self.items.extend_from_slice(&other[..n]);
    }
}

impl<T> core::ops::Deref for FixedVec<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        &self.items
    }
}

impl<T> core::ops::DerefMut for FixedVec<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.items
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn fixed_vec_refuses_to_grow() {
        let mut v = FixedVec::with_capacity(2);
        assert!(v.push(1).is_ok());
        assert!(v.push(2).is_ok());
        assert_eq!(v.push(3), Err(3));
        assert_eq!(v.as_slice(), &[1, 2]);
        v.clear();
        assert!(v.is_empty());
        assert_eq!(v.capacity(), 2);
    }

    proptest! {
        #[test]
        fn fast_atan2_is_within_1e5_rad(y in -100.0f64..100.0, x in -100.0f64..100.0) {
            prop_assume!(x != 0.0 || y != 0.0);
            prop_assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 1e-5);
        }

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
