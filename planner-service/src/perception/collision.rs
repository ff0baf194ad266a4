//! The perception-space collision check: the nearest obstacle point to a position, and whether
//! the footprint at a pose lies inside the space the egocircle knows to be free. Scoring, the
//! arc guard and the DWA baseline all judge poses with it.

use interfaces::geometry::{fast_atan2, hypot};

use super::egocircle::{CLOSE_RANGE, Egocircle, LIMIT_BLOCK, NEAR_RANGE};
use crate::geometry::{Pose, V2};
use crate::pg::config::Footprint;

impl Egocircle {
    /// Calls `f` with every bin whose point may lie within `radius` of `q` or whose ray may cross
    /// the disc of `radius` around `q` beyond its known free space (`rho` = |q|): the bins within
    /// the disc's angular span, and among those only the ones not farther than its far side.
    #[inline(always)]
    fn for_bins_near<T: BinTest>(&self, q: V2, rho: f64, radius: f64, t: &mut T) {
        // A bin whose known-free range (at most its obstacle's range) lies beyond the disc can
        // neither hold a point in the disc nor be crossed by it beyond what is known; a block of
        // bins whose least such range does is passed over whole.
        #[inline(always)]
        fn visit<T: BinTest>(e: &Egocircle, (rho, radius): (f64, f64), t: &mut T, lo: usize, hi: usize) {
            let mut k = lo;
            while k < hi {
                let block = k / LIMIT_BLOCK;
                let end = ((block + 1) * LIMIT_BLOCK).min(hi);
                if e.limit_min[block] - rho <= radius {
                    for j in k..end {
                        if e.limit[j] - rho <= radius {
                            t.test(j);
                        }
                    }
                }
                k = end;
            }
        }
        let all = [(0, self.n), (0, 0)];
        let runs = if rho <= radius + 1e-9 {
            // The disc contains the robot: every bearing, but only points up to rho + radius.
            if rho + radius <= NEAR_RANGE {
                let list = if rho + radius <= CLOSE_RANGE { &self.close } else { &self.near };
                for &k in list {
                    let k = k as usize;
                    if self.limit[k] - rho <= radius {
                        t.test(k);
                    }
                }
                return;
            }
            all
        } else {
            let x = radius / rho;
            // asin(x) by its series where that is enough (the extra bin below covers the error).
            let half = if x < 0.7 { x * (1.0 + x * x * (1.0 / 6.0 + 0.1 * x * x)) } else { x.asin() };
            // Rounded up, plus one bin: stored points lie up to half a bin off their bin's centre.
            let w = (half / self.bin_width) as isize + 2;
            let n = self.n as isize;
            if 2 * w + 1 >= n {
                all
            } else {
                // The bins c - w ..= c + w, in that order, wrapped: at most two runs.
                let c = self.index_of(fast_atan2(q.y, q.x)) as isize;
                let (lo, hi) = (c - w, c + w + 1);
                if lo < 0 {
                    [((lo + n) as usize, self.n), (0, hi as usize)]
                } else if hi > n {
                    [(lo as usize, self.n), (0, (hi - n) as usize)]
                } else {
                    [(lo as usize, hi as usize), (0, 0)]
                }
            }
        };
        for (lo, hi) in runs {
            visit(self, (rho, radius), t, lo, hi);
        }
    }

    /// Distance from `q` (robot frame) to the nearest obstacle point, and that point, looking no
    /// farther than `cap` \[m\]: `(cap, None)` when nothing is closer.
    pub fn nearest(&self, q: V2, cap: f64) -> (f64, Option<V2>) {
        let mut best2 = cap * cap;
        let mut best = None;
        let mut visit = |k: usize| {
            if self.px[k].is_nan() {
                return;
            }
            let (dx, dy) = (self.px[k] - q.x, self.py[k] - q.y);
            let d2 = dx * dx + dy * dy;
            if d2 < best2 {
                best2 = d2;
                best = Some(k);
            }
        };
        let rho = q.norm();
        if rho <= cap && rho + cap <= NEAR_RANGE {
            // The disc holds the robot, so every bearing: only the bins with a point near enough.
            for &k in &self.near_points {
                if self.range[k as usize] - rho <= cap {
                    visit(k as usize);
                }
            }
        } else {
            self.for_bins_near(q, rho, cap, &mut visit);
        }
        match best {
            Some(k) => (best2.sqrt(), Some(V2::new(self.px[k], self.py[k]))),
            None => (cap, None),
        }
    }

    /// Perception-space collision check of the footprint at `pose` (robot frame), grown by
    /// `margin`: the pose collides if an obstacle point lies inside the footprint, or if along
    /// any bearing the footprint's far side lies beyond the measured range (the robot would be
    /// behind, i.e. inside or past, the obstacle surface the egocircle sees). Empty bins impose
    /// nothing: no obstacle is known there.
    pub fn footprint_collides(&self, pose: &Pose, footprint: &Footprint, margin: f64) -> bool {
        self.check_pose(pose, footprint, margin, 0.0).1
    }

    /// Whether the footprint at `pose`, grown by `margin`, collides, and if it does, the
    /// distance from its position to the nearest obstacle point within `cap` (`cap` if none):
    /// `None` when clear. The answer of [`Egocircle::check_pose`] with `cap`, at the price of
    /// the footprint's own check when clear, the usual case (the disc of `cap` may hold far more
    /// bins than the footprint reaches).
    pub fn contact(&self, pose: &Pose, footprint: &Footprint, margin: f64, cap: f64) -> Option<f64> {
        if self.footprint_collides(pose, footprint, margin) {
            Some(self.check_pose(pose, footprint, margin, cap).0)
        } else {
            None
        }
    }

    /// One pass for a trajectory pose: the distance from its position to the nearest obstacle
    /// point (capped at `cap`), and the perception-space collision check of the footprint.
    pub fn check_pose(&self, pose: &Pose, footprint: &Footprint, margin: f64, cap: f64) -> (f64, bool) {
        self.check_pose_against(pose, footprint, margin, cap, &self.limit)
    }

    /// The check of a pose `along` metres of path into a candidate trajectory: within
    /// `known_horizon` \[m\] the footprint must lie in the known free space
    /// ([`Egocircle::check_pose`]); beyond it, as in the paper, space never observed counts as
    /// free and only the obstacles bound the footprint.
    pub fn check_pose_along(
        &self,
        pose: &Pose,
        footprint: &Footprint,
        margin: f64,
        cap: f64,
        along: f64,
        known_horizon: f64,
    ) -> (f64, bool) {
        let free = if along <= known_horizon { &self.limit } else { &self.reach };
        self.check_pose_against(pose, footprint, margin, cap, free)
    }

    /// The check against `free`, how far the footprint may reach along each bin's ray (never
    /// less than the bin's known-free limit, by which the bins visited are pruned).
    fn check_pose_against(
        &self,
        pose: &Pose,
        footprint: &Footprint,
        margin: f64,
        cap: f64,
        free: &[f64],
    ) -> (f64, bool) {
        let q = pose.pos();
        let rho = q.norm();
        let mut best2 = cap * cap;
        let mut hit = false;
        match *footprint {
            Footprint::Circle { radius } => {
                let r = radius + margin;
                let mut disc = DiscTest { ego: self, q, r2: r * r, free, best2, hit };
                self.for_bins_near(q, rho, cap.max(r), &mut disc);
                (best2, hit) = (disc.best2, disc.hit);
            }
            Footprint::Rectangle { front, rear, half_width } => {
                let (f, b, h) = (front + margin, rear + margin, half_width + margin);
                let reach = hypot(f.max(b), h);
                let (sy, cy) = pose.yaw.sin_cos();
                // The robot's origin in the footprint's frame.
                let o = V2::new(-(cy * q.x + sy * q.y), sy * q.x - cy * q.y);
                self.for_bins_near(q, rho, cap.max(reach), &mut |k: usize| {
                    if !self.px[k].is_nan() {
                        let (dx, dy) = (self.px[k] - q.x, self.py[k] - q.y);
                        best2 = best2.min(dx * dx + dy * dy);
                        // Obstacle point in the footprint's frame.
                        let (lx, ly) = (cy * dx + sy * dy, -sy * dx + cy * dy);
                        if lx < f && lx > -b && ly.abs() < h {
                            hit = true;
                        }
                    }
                    if hit {
                        return;
                    }
                    // Far intersection of the bin's bearing ray (from the robot) with the box.
                    let (c, s) = (self.cos[k], self.sin[k]);
                    let d = V2::new(cy * c + sy * s, -sy * c + cy * s);
                    if let Some(t_far) = ray_box_far(o, d, f, b, h)
                        && t_far > free[k]
                    {
                        hit = true;
                    }
                });
            }
        }
        (best2.sqrt().min(cap), hit)
    }
}

/// What a query does with each bin [`Egocircle::for_bins_near`] visits. A trait rather than a
/// closure so that the hot test (the disc's) is inlined into each of the visit's loops: called
/// from them out of line, it kept its running minimum and hit flag in memory.
trait BinTest {
    fn test(&mut self, k: usize);
}

impl<F: FnMut(usize)> BinTest for F {
    #[inline]
    fn test(&mut self, k: usize) {
        self(k)
    }
}

/// The disc footprint's check of one bin ([`Egocircle::check_pose_against`]).
struct DiscTest<'a> {
    ego: &'a Egocircle,
    q: V2,
    r2: f64,
    free: &'a [f64],
    best2: f64,
    hit: bool,
}

impl BinTest for DiscTest<'_> {
    #[inline(always)]
    fn test(&mut self, k: usize) {
        let (e, q, r2) = (self.ego, self.q, self.r2);
        if !e.px[k].is_nan() {
            let (dx, dy) = (e.px[k] - q.x, e.py[k] - q.y);
            let d2 = dx * dx + dy * dy;
            self.best2 = self.best2.min(d2);
            if d2 < r2 {
                self.hit = true;
            }
        }
        if self.hit {
            return;
        }
        // Far intersection of the bin's bearing ray with the disc, against the bin's known
        // free space.
        let (c, s) = (e.cos[k], e.sin[k]);
        let along = c * q.x + s * q.y;
        let across = c * q.y - s * q.x;
        let disc = r2 - across * across;
        if disc >= 0.0 {
            let t_far = along + disc.sqrt();
            if t_far > 0.0 && t_far > self.free[k] {
                self.hit = true;
            }
        }
    }
}

/// Far parameter t > 0 where the ray `o + t d` leaves the box [-b, f] x [-h, h], if it meets it.
fn ray_box_far(o: V2, d: V2, f: f64, b: f64, h: f64) -> Option<f64> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for (oc, dc, lo, hi) in [(o.x, d.x, -b, f), (o.y, d.y, -h, h)] {
        if dc.abs() < 1e-12 {
            if oc < lo || oc > hi {
                return None;
            }
        } else {
            let (a, c) = ((lo - oc) / dc, (hi - oc) / dc);
            t0 = t0.max(a.min(c));
            t1 = t1.min(a.max(c));
        }
    }
    (t0 <= t1 && t1 > 0.0).then_some(t1)
}

#[cfg(test)]
mod tests {
    use core::f64::consts::PI;

    use super::*;
    use crate::perception::test_scans::full_scan;
    use proptest::prelude::*;

    #[test]
    fn nearest_point_and_disc_collision() {
        let mut e = Egocircle::new(512, 3.0);
        e.update(
            &Pose::default(),
            Some(&full_scan(3840, 5.0, |a| if a.abs() < 0.2 { 1.0 } else { f32::INFINITY })),
            0.0,
        );
        let (d, p) = e.nearest(V2::new(0.5, 0.0), 1.0);
        assert!((d - 0.5).abs() < 1e-3 && p.is_some());
        let (d, p) = e.nearest(V2::new(-1.0, 0.0), 0.5);
        assert_eq!((d, p), (0.5, None));
        let disc = Footprint::Circle { radius: 0.2 };
        assert!(!e.footprint_collides(&Pose::new(0.7, 0.0, 0.0), &disc, 0.0));
        assert!(e.footprint_collides(&Pose::new(0.85, 0.0, 0.0), &disc, 0.0));
        // Behind the wall, with no point inside the disc, the far-side test still rejects it.
        assert!(e.footprint_collides(&Pose::new(1.5, 0.0, 0.0), &disc, 0.0));
    }

    #[test]
    fn rectangle_footprint_collisions_follow_its_heading() {
        let mut e = Egocircle::new(512, 3.0);
        // A wall 0.5 m to the left, along the robot.
        e.update(
            &Pose::default(),
            Some(&full_scan(3840, 5.0, |a| {
                let s = a.sin();
                if s > 0.05 { (0.5 / s) as f32 } else { f32::INFINITY }
            })),
            0.0,
        );
        let rect = Footprint::Rectangle { front: 0.6, rear: 0.1, half_width: 0.2 };
        assert!(!e.footprint_collides(&Pose::new(0.0, 0.0, 0.0), &rect, 0.0));
        assert!(e.footprint_collides(&Pose::new(0.0, 0.0, PI / 2.0), &rect, 0.0), "turned towards the wall");
    }

    proptest! {
        /// The disc check agrees with geometry: a pose collides iff some obstacle point is
        /// within the radius, or the disc reaches past a measured range along its bearing.
        #[test]
        fn a_disc_clear_of_every_point_and_in_front_of_the_surface_is_free(
            wall in 0.6f64..2.5, x in -2.0f64..2.0, y in -2.0f64..2.0,
        ) {
            let mut e = Egocircle::new(512, 3.0);
            e.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| wall as f32)), 0.0);
            let disc = Footprint::Circle { radius: 0.2 };
            let far = V2::new(x, y).norm() + 0.2;
            let collides = e.footprint_collides(&Pose::new(x, y, 0.0), &disc, 0.0);
            // Inside the ring with margin for the bins' polygonal approximation: free.
            if far < wall - 0.01 { prop_assert!(!collides); }
            if far > wall + 0.01 { prop_assert!(collides); }
        }

        /// The footprint check, pruned by bearing and known-free range (and close to the robot
        /// by the lists of near and close bins), gives what its definition gives evaluated on
        /// every bin, and [`Egocircle::contact`] the same answer; a carried free region (the
        /// robot moved since the scan, with a narrow field of view) makes the limits irregular.
        #[test]
        fn the_disc_check_agrees_with_its_definition_on_every_bin(
            ranges in proptest::collection::vec(0.25f64..3.0, 24),
            fov in 0.5f64..6.3, x in -1.2f64..1.2, y in -1.2f64..1.2, cap in 0.0f64..1.2,
            step in 0.0f64..0.15, turn in -0.5f64..0.5,
        ) {
            let mut e = Egocircle::new(512, 3.0);
            e.set_self_radius(0.2, 0.05);
            let scan = full_scan(3840, 5.0, |a| {
                let k = ((a + PI) / (2.0 * PI) * 24.0) as usize % 24;
                if a.abs() <= 0.5 * fov { ranges[k] as f32 } else { f32::NAN }
            });
            e.update(&Pose::default(), Some(&scan), 0.0);
            e.update(&Pose::new(step, 0.0, turn), None, 0.0);
            let (q, r) = (V2::new(x, y), 0.2);
            let (mut best2, mut hit) = (cap * cap, false);
            for k in 0..e.bins() {
                if !e.px[k].is_nan() {
                    let d2 = (e.px[k] - q.x) * (e.px[k] - q.x) + (e.py[k] - q.y) * (e.py[k] - q.y);
                    best2 = best2.min(d2);
                    hit |= d2 < r * r;
                }
                let (along, across) = (e.cos[k] * q.x + e.sin[k] * q.y, e.cos[k] * q.y - e.sin[k] * q.x);
                let disc = r * r - across * across;
                if disc >= 0.0 {
                    let t_far = along + disc.sqrt();
                    hit |= t_far > 0.0 && t_far > e.limit[k];
                }
            }
            let pose = Pose::new(x, y, 0.0);
            let fp = Footprint::Circle { radius: r };
            prop_assert_eq!(e.check_pose(&pose, &fp, 0.0, cap), (best2.sqrt().min(cap), hit));
            prop_assert_eq!(e.contact(&pose, &fp, 0.0, cap), hit.then(|| best2.sqrt().min(cap)));
        }

        /// The nearest-point query, pruned by bearing and range (and near the robot by the list
        /// of near points), finds what a search through every stored point finds.
        #[test]
        fn the_nearest_point_is_the_nearest_of_all_stored_points(
            ranges in proptest::collection::vec(0.3f64..4.0, 24),
            fov in 0.5f64..6.3, x in -2.0f64..2.0, y in -2.0f64..2.0, cap in 0.05f64..2.0,
        ) {
            let mut e = Egocircle::new(512, 3.0);
            // Posts at 24 bearings, seen only within the field of view.
            let scan = full_scan(3840, 5.0, |a| {
                let k = ((a + PI) / (2.0 * PI) * 24.0) as usize % 24;
                if a.abs() <= 0.5 * fov && (a + PI) * 24.0 / (2.0 * PI) % 1.0 < 0.3 { ranges[k] as f32 } else { f32::INFINITY }
            });
            e.update(&Pose::default(), Some(&scan), 0.0);
            let q = V2::new(x, y);
            let brute = (0..e.bins())
                .filter(|&k| !e.px[k].is_nan())
                .map(|k| hypot(e.px[k] - q.x, e.py[k] - q.y))
                .fold(cap, f64::min);
            let (d, _) = e.nearest(q, cap);
            prop_assert!((d - brute).abs() < 1e-9, "{d} against {brute}");
        }
    }
}
