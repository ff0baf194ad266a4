//! Planar geometry shared by the planner and the simulator, defined once.

use core::f64::consts::{FRAC_PI_2, PI};

/// atan2 to within 1e-5 rad, several times faster than the libm one (a minimax polynomial on
/// one octant): for binning bearings, selecting beams with a margin and weighting the
/// circulation, where that error is far below a bin, a margin or a meaningful weight change.
/// `fast_atan2(0, 0)` is 0.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den, swap) = if ay > ax { (ax, ay, true) } else { (ay, ax, false) };
    if den == 0.0 {
        return 0.0;
    }
    let z = num / den;
    let z2 = z * z;
    let mut a = z
        * (0.999_977_26
            + z2 * (-0.332_623_47
                + z2 * (0.193_543_46 + z2 * (-0.116_432_87 + z2 * (0.052_653_32 - 0.011_721_20 * z2)))));
    if swap {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

#[cfg(test)]
mod tests {
    use super::*;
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

    proptest! {
        #[test]
        fn fast_atan2_is_within_1e5_rad(y in -100.0f64..100.0, x in -100.0f64..100.0) {
            prop_assume!(x != 0.0 || y != 0.0);
            prop_assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 1e-5);
        }
    }
}
