//! The egocircle: the robot-centred polar model of nearby obstacles (perception space).
//!
//! N bins around the base origin; bin i is centred at angle -pi + i 2pi/N (counter-clockwise).
//! Each bin keeps the nearest point seen in its direction (exact coordinates, so that carrying it
//! along with the odometry loses nothing), or nothing: an empty bin reads `max_depth`.
//!
//! With a limited field of view, points seen earlier are moved by the odometry delta every update
//! and kept while within `max_depth`; bins inside the current field of view take the new
//! readings, including "no return" (free) and "too close" (an obstacle at the sensor); a beam
//! that says nothing (NaN, negative, below range_min) leaves its bin as it was. A bin at the
//! edge of the field of view keeps what was carried into the part of it no beam covered: that
//! is where everything leaving the view passes.
//!
//! Besides the obstacles the egocircle tracks how far each bearing is *known* to be free: up to
//! the nearest return, or up to the sensor's range where it saw nothing. That is a star-shaped
//! region around the robot; when the robot moves, the region is carried as a polygon and each
//! new bearing keeps only what lies inside it (a ray from the new position may cross space no
//! ray from the old one saw, e.g. the far side of a post the robot drives past). A bearing never
//! observed (behind a narrow field of view) is not free, only unknown, and the perception-space
//! collision check keeps the footprint out of it.
//!
//! This file holds the storage and its queries; a scan comes in through `ingest.rs`
//! ([`Egocircle::update`]), and the footprint check is in `collision.rs`.

use core::f64::consts::{PI, TAU};

use interfaces::geometry::{hypot, wrap_left_open};
use interfaces::msg::MAX_BEAMS;

use crate::fixed::FixedVec;
use crate::geometry::{V2, bearing};

/// The egocircle and its scratch buffers (all allocated at construction).
#[derive(Debug, Clone)]
pub struct Egocircle {
    pub(super) n: usize,
    pub(super) max_depth: f64,
    pub(super) bin_width: f64,
    /// Direction of each bin's centre.
    pub(super) cos: Vec<f64>,
    pub(super) sin: Vec<f64>,
    /// Nearest point per bin, robot frame; NaN when empty.
    pub(super) px: Vec<f64>,
    pub(super) py: Vec<f64>,
    /// Range per bin (max_depth when empty).
    pub(super) range: Vec<f64>,
    /// Range per bin up to its obstacle, unbounded where the bin holds none: how far the
    /// footprint may reach along it where space never observed counts as free.
    pub(super) reach: Vec<f64>,
    /// Range per bin reduced by the footprint (local-goal visibility only).
    pub(super) inflated: Vec<f64>,
    pub(super) min_range: f64,
    // Scratch for one update: the next points with their ranges, the scan's points per bin.
    pub(super) next_px: Vec<f64>,
    pub(super) next_py: Vec<f64>,
    pub(super) next_r: Vec<f64>,
    pub(super) scan_px: Vec<f64>,
    pub(super) scan_py: Vec<f64>,
    pub(super) scan_r: Vec<f64>,
    pub(super) observed: Vec<bool>,
    /// The bearings the scan's beams covered in each bin, relative to the bin's centre (lowest,
    /// highest) \[rad\]: a bin at the edge of the field of view is covered only in part.
    pub(super) scan_alo: Vec<f64>,
    pub(super) scan_ahi: Vec<f64>,
    pub(super) beams: BeamTable,
    /// How far along each bin's centre ray space is known to be free [m]: up to the nearest
    /// return, or where the sensor's range ended; NaN where the bin was never observed. The
    /// known free space is the star-shaped region these ranges bound.
    pub(super) fr: Vec<f64>,
    /// Exact bearing of each bin's free-space boundary point (a beam's own bearing, within the
    /// bin), so that carrying it along with the odometry loses nothing.
    pub(super) fa: Vec<f64>,
    pub(super) next_fr: Vec<f64>,
    pub(super) next_fa: Vec<f64>,
    pub(super) scan_fr: Vec<f64>,
    pub(super) scan_fa: Vec<f64>,
    /// The scan's free-space boundary point per bin whose bearing is still to be computed
    /// (`scan_fpend`): the bearing is computed once per bin, for the point that ends nearest.
    pub(super) scan_fx: Vec<f64>,
    pub(super) scan_fy: Vec<f64>,
    pub(super) scan_fpend: Vec<bool>,
    /// Scratch for carrying the free region: its boundary vertices in the new frame with their
    /// ranges, bearings and bins, and per new bin the distance at which its ray leaves the old
    /// region.
    pub(super) vx: Vec<f64>,
    pub(super) vy: Vec<f64>,
    pub(super) vr: Vec<f64>,
    pub(super) va: Vec<f64>,
    pub(super) vbin: Vec<u32>,
    pub(super) exit: Vec<f64>,
    /// Range up to which each bin is known free (an obstacle, the end of the free space, or
    /// the robot's own radius for a bin never observed) [m].
    pub(super) limit: Vec<f64>,
    /// The least `limit` of each block of [`LIMIT_BLOCK`] bins (the last block may be shorter):
    /// the collision check passes over a block none of whose bins its disc reaches.
    pub(super) limit_min: Vec<f64>,
    /// Radius of the robot's body: the space it occupies was free, and stays known free when
    /// the free region is carried along [m].
    pub(super) body_radius: f64,
    /// The body radius plus the margin of unobserved space trusted around the robot [m]; only
    /// ever around the current pose, never carried.
    pub(super) self_radius: f64,
    /// Bins whose `limit` is within [`NEAR_RANGE`], for queries close to the robot.
    pub(super) near: FixedVec<u32>,
    /// Bins whose `limit` is within [`CLOSE_RANGE`]: the same for the footprint checks of a
    /// trajectory's first poses, most of which `near` holds in vain among clutter.
    pub(super) close: FixedVec<u32>,
    /// Bins holding a point within [`NEAR_RANGE`]: the nearest-point query from a position
    /// close to the robot needs these alone (with a narrow field of view most near bins are
    /// unobserved and hold none).
    pub(super) near_points: FixedVec<u32>,
    /// The last valid scan's field of view in the robot frame: its centre bearing and half
    /// width \[rad\] (pi: all round, and before any scan).
    pub(super) view_centre: f64,
    pub(super) view_half: f64,
}

/// Queries whose disc lies within this range of the robot visit only the bins listed as near.
pub(super) const NEAR_RANGE: f64 = 1.5;

/// Queries whose disc lies within this range of the robot visit only the bins listed as close:
/// a footprint check at a trajectory's start (its pose within the disc of the scoring's
/// r_max, 0.3 m by default) reaches twice that.
pub(super) const CLOSE_RANGE: f64 = 0.75;

/// Bins per block of [`Egocircle::limit_min`].
pub(super) const LIMIT_BLOCK: usize = 8;

/// Free space is remembered up to this multiple of the egocircle depth.
pub(super) const FREE_DEPTH_FACTOR: f64 = 2.0;

/// The egocircle's bins as angles: `n` bins `width` apart, bin 0 centred on -pi. A copy apart
/// from the egocircle, so that a loop writing the egocircle's arrays can still map angles.
#[derive(Debug, Clone, Copy)]
pub(super) struct BinGrid {
    pub(super) n: usize,
    pub(super) width: f64,
}

impl BinGrid {
    /// Centre angle of bin `i` (any integer; wrapped).
    #[inline]
    pub(super) fn angle(self, i: isize) -> f64 {
        -PI + self.wrap_index(i) as f64 * self.width
    }

    /// Bin index of `angle` for any N; an angle of exactly +pi maps to bin 0, never to N.
    #[inline]
    pub(super) fn index_of(self, angle: f64) -> usize {
        let v = (angle + PI) / self.width + 0.5;
        // Truncation is floor for the usual non-negative case, and much cheaper than round().
        let k = if v >= 0.0 { v as isize } else { v.floor() as isize };
        self.wrap_index(k)
    }

    /// `i` modulo N.
    #[inline]
    pub(super) fn wrap_index(self, i: isize) -> usize {
        let n = self.n as isize;
        // Almost every index is at most one turn off: avoid the division.
        if (0..n).contains(&i) {
            i as usize
        } else if (-n..0).contains(&i) {
            (i + n) as usize
        } else if (n..2 * n).contains(&i) {
            (i - n) as usize
        } else {
            i.rem_euclid(n) as usize
        }
    }

    /// Bearing `angle` relative to the centre of bin `k`, within (-pi, pi] \[rad\].
    #[inline]
    pub(super) fn offset_in_bin(self, k: usize, angle: f64) -> f64 {
        wrap_left_open(angle - self.angle(k as isize))
    }
}

/// Directions and bins of a scan's beams, rebuilt only when the scan geometry changes (never
/// for a given lidar), so that ingesting a scan needs no trigonometry.
#[derive(Debug, Clone)]
pub(super) struct BeamTable {
    pub(super) key: (u32, u32, u32, u32),
    pub(super) cos: FixedVec<f64>,
    pub(super) sin: FixedVec<f64>,
    /// Bearing of each beam relative to the centre of its bin [rad].
    pub(super) offset: FixedVec<f64>,
    pub(super) bin: FixedVec<u32>,
    /// Somewhere two consecutive beams fall in bins with bins between them (a lidar coarser
    /// than the egocircle): only then does binning at the base origin cover bins between beams.
    pub(super) skips_bins: bool,
    /// The beams as runs of consecutive beams in one bin: each run's bin and the index one past
    /// its last beam. Binning at the base origin runs over these, keeping a bin's nearest
    /// point and free boundary in registers while its beams pass.
    pub(super) runs: FixedVec<(u32, u32)>,
    /// Where each beam without a return ends the free space it shows, from the base origin,
    /// and that point's range, for the sensor range and mount of `clear_key` (bits of the reach,
    /// the mount's x and y); rebuilt with the directions.
    pub(super) clear_key: Option<(u64, u64, u64)>,
    pub(super) clear_x: FixedVec<f64>,
    pub(super) clear_y: FixedVec<f64>,
    pub(super) clear_r: FixedVec<f64>,
}

impl Egocircle {
    /// An empty egocircle of `bins` bins and depth `max_depth` \[m\].
    pub fn new(bins: usize, max_depth: f64) -> Self {
        let nan = vec![f64::NAN; bins];
        let bin_width = TAU / bins as f64;
        let angle = |i: usize| -PI + i as f64 * bin_width;
        Self {
            n: bins,
            max_depth,
            bin_width,
            cos: (0..bins).map(|i| angle(i).cos()).collect(),
            sin: (0..bins).map(|i| angle(i).sin()).collect(),
            px: nan.clone(),
            py: nan.clone(),
            range: vec![max_depth; bins],
            reach: vec![f64::INFINITY; bins],
            inflated: vec![max_depth; bins],
            min_range: max_depth,
            next_px: nan.clone(),
            next_py: nan.clone(),
            next_r: vec![f64::INFINITY; bins],
            scan_px: nan.clone(),
            scan_py: nan,
            scan_r: vec![f64::INFINITY; bins],
            observed: vec![false; bins],
            scan_alo: vec![0.0; bins],
            scan_ahi: vec![0.0; bins],
            beams: BeamTable {
                key: (u32::MAX, 0, 0, 0),
                cos: FixedVec::with_capacity(MAX_BEAMS),
                sin: FixedVec::with_capacity(MAX_BEAMS),
                offset: FixedVec::with_capacity(MAX_BEAMS),
                bin: FixedVec::with_capacity(MAX_BEAMS),
                skips_bins: true,
                runs: FixedVec::with_capacity(MAX_BEAMS),
                clear_key: None,
                clear_x: FixedVec::with_capacity(MAX_BEAMS),
                clear_y: FixedVec::with_capacity(MAX_BEAMS),
                clear_r: FixedVec::with_capacity(MAX_BEAMS),
            },
            fr: vec![f64::NAN; bins],
            fa: (0..bins).map(angle).collect(),
            next_fr: vec![f64::INFINITY; bins],
            next_fa: (0..bins).map(angle).collect(),
            scan_fr: vec![f64::INFINITY; bins],
            scan_fa: (0..bins).map(angle).collect(),
            scan_fx: vec![0.0; bins],
            scan_fy: vec![0.0; bins],
            scan_fpend: vec![false; bins],
            vx: vec![0.0; bins],
            vy: vec![0.0; bins],
            vr: vec![0.0; bins],
            va: vec![0.0; bins],
            vbin: vec![0; bins],
            exit: vec![f64::INFINITY; bins],
            limit: vec![0.0; bins],
            limit_min: vec![0.0; bins.div_ceil(LIMIT_BLOCK)],
            body_radius: 0.0,
            self_radius: 0.0,
            near: FixedVec::with_capacity(bins),
            close: FixedVec::with_capacity(bins),
            near_points: FixedVec::with_capacity(bins),
            view_centre: 0.0,
            view_half: PI,
        }
    }

    /// An egocircle that has seen free space to twice its depth in every direction and no
    /// obstacle (tools and tests that place obstacles with [`Egocircle::set_bin`]).
    pub fn known_open(bins: usize, max_depth: f64) -> Self {
        let mut e = Self::new(bins, max_depth);
        // Just inside the memory's reach, so that the free space survives updates.
        e.set_known_free(0.99 * FREE_DEPTH_FACTOR * max_depth, 0.0);
        e
    }

    /// Number of bins N.
    #[inline]
    pub fn bins(&self) -> usize {
        self.n
    }

    /// Depth of an empty bin \[m\].
    #[inline]
    pub fn max_depth(&self) -> f64 {
        self.max_depth
    }

    /// Angle between bins \[rad\].
    #[inline]
    pub fn bin_width(&self) -> f64 {
        self.bin_width
    }

    /// The bins as angles.
    #[inline]
    pub(super) fn grid(&self) -> BinGrid {
        BinGrid { n: self.n, width: self.bin_width }
    }

    /// Centre angle of bin `i` (any integer; wrapped).
    #[inline]
    pub fn angle(&self, i: isize) -> f64 {
        self.grid().angle(i)
    }

    /// Unit vector of bin `i`'s centre (any integer; wrapped).
    #[inline]
    pub fn direction(&self, i: isize) -> V2 {
        let k = self.wrap_index(i);
        V2::new(self.cos[k], self.sin[k])
    }

    /// Bin index of `angle` for any N; an angle of exactly +pi maps to bin 0, never to N.
    #[inline]
    pub fn index_of(&self, angle: f64) -> usize {
        self.grid().index_of(angle)
    }

    /// `i` modulo N.
    #[inline]
    pub fn wrap_index(&self, i: isize) -> usize {
        self.grid().wrap_index(i)
    }

    /// Range of bin `i` (wrapped) \[m\]; `max_depth` when empty.
    #[inline]
    pub fn range(&self, i: isize) -> f64 {
        self.range[self.wrap_index(i)]
    }

    /// All ranges, bin order.
    #[inline]
    pub fn ranges(&self) -> &[f64] {
        &self.range
    }

    /// True if bin `i` holds no obstacle.
    #[inline]
    pub fn is_empty_bin(&self, i: isize) -> bool {
        self.px[self.wrap_index(i)].is_nan()
    }

    /// The obstacle point of bin `i`, if any.
    #[inline]
    pub fn point(&self, i: isize) -> Option<V2> {
        let k = self.wrap_index(i);
        (!self.px[k].is_nan()).then(|| V2::new(self.px[k], self.py[k]))
    }

    /// Sets the radius of the robot's body \[m\] (known free wherever the robot has been) and
    /// the margin beyond it \[m\] that counts as free around the current pose even where never
    /// observed.
    pub fn set_self_radius(&mut self, body_radius: f64, unobserved_margin: f64) {
        self.body_radius = body_radius.max(0.0);
        self.self_radius = self.body_radius + unobserved_margin.max(0.0);
        self.refresh_ranges(0.0);
    }

    /// Range up to which bin `i` is known free \[m\].
    #[inline]
    pub fn known_free(&self, i: isize) -> f64 {
        self.limit[self.wrap_index(i)]
    }

    /// True if nothing beyond the robot's body is known free along bin `i` (never observed, or
    /// not visible from where the robot is now).
    #[inline]
    pub fn is_unknown(&self, i: isize) -> bool {
        let free = self.fr[self.wrap_index(i)];
        free.is_nan() || free <= self.body_radius
    }

    /// The last valid scan's field of view in the robot frame: (centre bearing, half width)
    /// \[rad\]; half width pi all round and before any scan.
    pub fn view(&self) -> (f64, f64) {
        (self.view_centre, self.view_half)
    }

    /// Sets the field of view [`Egocircle::view`] reports (tools and tests; a scan sets it).
    pub fn set_view(&mut self, centre: f64, half: f64) {
        self.view_centre = centre;
        self.view_half = half.clamp(0.0, PI);
    }

    /// Smallest range of the whole egocircle (the radius of the free disc around the robot) \[m\].
    #[inline]
    pub fn min_range(&self) -> f64 {
        self.min_range
    }

    /// Range of bin `i` reduced by the footprint's radius over the bins an obstacle subtends.
    #[inline]
    pub fn inflated_range(&self, i: isize) -> f64 {
        self.inflated[self.wrap_index(i)]
    }

    /// True if `p` (robot frame) lies in the known free space of the inflated egocircle, i.e. a
    /// disc of the inflation radius could reach it in a straight line from the robot.
    pub fn is_visible(&self, p: V2) -> bool {
        let r = p.norm();
        r < self.inflated_range(self.index_of(bearing(p)) as isize)
    }

    /// Bearing `angle` relative to the centre of bin `k`, within (-pi, pi] \[rad\].
    #[inline]
    pub(super) fn offset_in_bin(&self, k: usize, angle: f64) -> f64 {
        self.grid().offset_in_bin(k, angle)
    }

    /// Removes every point and all knowledge of free space (as after start-up).
    pub fn clear(&mut self) {
        self.px.fill(f64::NAN);
        self.py.fill(f64::NAN);
        self.fr.fill(f64::NAN);
        self.refresh_ranges(0.0);
    }

    /// Recomputes the derived per-bin values (ranges, known-free limits, the near lists and the
    /// inflated copy) from the points and free boundaries.
    pub(super) fn refresh_ranges(&mut self, inflation: f64) {
        let (n, max_depth, self_radius) = (self.n, self.max_depth, self.self_radius);
        let mut min_range = max_depth;
        self.near.clear();
        self.close.clear();
        self.near_points.clear();
        // Slices of the one length, so that the loop keeps their addresses in registers.
        let (px, py, fr) = (&self.px[..n], &self.py[..n], &self.fr[..n]);
        let (range, reach, limits) = (&mut self.range[..n], &mut self.reach[..n], &mut self.limit[..n]);
        for k in 0..n {
            let (x, y) = (px[k], py[k]);
            let r = if x.is_nan() { max_depth } else { (x * x + y * y).sqrt() };
            range[k] = r;
            reach[k] = if x.is_nan() { f64::INFINITY } else { r };
            min_range = min_range.min(r);
            let free = if fr[k].is_nan() { self_radius } else { fr[k].max(self_radius) };
            let limit = if x.is_nan() { free } else { r.min(free) };
            limits[k] = limit;
            if limit <= NEAR_RANGE {
                let _ = self.near.push(k as u32);
            }
            if limit <= CLOSE_RANGE {
                let _ = self.close.push(k as u32);
            }
            if !x.is_nan() && r <= NEAR_RANGE {
                let _ = self.near_points.push(k as u32);
            }
        }
        self.min_range = min_range;
        for (m, block) in self.limit_min.iter_mut().zip(self.limit.chunks(LIMIT_BLOCK)) {
            *m = block.iter().copied().fold(f64::INFINITY, f64::min);
        }
        // The inflated copy (local-goal and gap visibility) shrinks around obstacles only, as in
        // the paper: whether a trajectory may enter space never observed is the collision
        // check's to say (within the known horizon), not visibility's.
        self.inflated.copy_from_slice(&self.range);
        if inflation <= 0.0 {
            return;
        }
        for k in 0..self.n {
            let r = self.range[k];
            if self.px[k].is_nan() && r >= self.max_depth {
                continue;
            }
            let reduced = (r - inflation).max(0.0);
            let half = if r <= inflation { PI } else { (inflation / r).asin() };
            let w = (half / self.bin_width).ceil() as isize;
            let w = w.min(self.n as isize / 2);
            // The bins k - w ..= k + w, wrapped, as at most two contiguous runs (a loop the
            // compiler turns into vector minima; this spread is most of the refresh).
            let (lo, hi) = (k as isize - w, k as isize + w);
            let n = self.n as isize;
            let lower = |v: &mut [f64]| {
                for x in v {
                    if *x > reduced {
                        *x = reduced;
                    }
                }
            };
            if lo < 0 {
                lower(&mut self.inflated[(lo + n) as usize..]);
                lower(&mut self.inflated[..=hi.min(n - 1) as usize]);
            } else if hi >= n {
                lower(&mut self.inflated[lo as usize..]);
                lower(&mut self.inflated[..=(hi - n).min(n - 1) as usize]);
            } else {
                lower(&mut self.inflated[lo as usize..=hi as usize]);
            }
        }
    }

    /// Test helper and tools: sets bin `i` to the point at `range` on its centre bearing
    /// (`range >= max_depth` empties it), then refreshes the derived ranges.
    pub fn set_bin(&mut self, i: isize, range: f64, inflation: f64) {
        let k = self.wrap_index(i);
        if range < self.max_depth {
            self.px[k] = self.cos[k] * range;
            self.py[k] = self.sin[k] * range;
            // The free space of the bin ends at its obstacle.
            self.fr[k] = range;
            self.fa[k] = self.angle(k as isize);
        } else {
            self.px[k] = f64::NAN;
            self.py[k] = f64::NAN;
        }
        self.refresh_ranges(inflation);
    }

    /// Test helper and tools: forgets what bin `i` held (never observed).
    pub fn forget_bin(&mut self, i: isize) {
        let k = self.wrap_index(i);
        self.px[k] = f64::NAN;
        self.py[k] = f64::NAN;
        self.fr[k] = f64::NAN;
        self.refresh_ranges(0.0);
    }

    /// Test helper and tools: marks every bin known free up to `range` (obstacles stay).
    pub fn set_known_free(&mut self, range: f64, inflation: f64) {
        for k in 0..self.n {
            (self.fr[k], self.fa[k]) = if self.px[k].is_nan() {
                (range, self.angle(k as isize))
            } else {
                (hypot(self.px[k], self.py[k]), self.py[k].atan2(self.px[k]))
            };
        }
        self.refresh_ranges(inflation);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bin_indexing_wraps_for_any_n_and_pi_is_bin_zero() {
        for n in [16usize, 17, 360, 512, 1000] {
            let e = Egocircle::new(n, 3.0);
            assert_eq!(e.index_of(PI), 0, "n = {n}");
            assert_eq!(e.index_of(-PI), 0);
            assert!(e.index_of(PI - 1e-12) < n);
            for i in 0..n {
                assert_eq!(e.index_of(e.angle(i as isize)), i);
            }
            assert_eq!(e.wrap_index(-1), n - 1);
            assert_eq!(e.wrap_index(n as isize), 0);
        }
    }

    proptest::proptest! {
        /// The inflation spread (two contiguous runs per bin) equals the bin-by-bin wrapped
        /// spread it replaced, bit for bit.
        #[test]
        fn the_inflated_copy_is_the_wrapped_minimum_over_each_bins_angular_half_width(
            n in 8usize..600,
            ranges in proptest::collection::vec(proptest::option::weighted(0.7, 0.05f64..4.0), 600),
            inflation in 0.0f64..1.5,
        ) {
            let mut e = Egocircle::new(n, 3.0);
            for (k, r) in ranges.iter().take(n).enumerate() {
                e.set_bin(k as isize, r.unwrap_or(f64::INFINITY), 0.0);
            }
            e.refresh_ranges(inflation);
            let mut expected: Vec<f64> = e.range.clone();
            if inflation > 0.0 {
                for k in 0..n {
                    let r = e.range[k];
                    if e.px[k].is_nan() && r >= e.max_depth {
                        continue;
                    }
                    let reduced = (r - inflation).max(0.0);
                    let half = if r <= inflation { PI } else { (inflation / r).asin() };
                    let w = ((half / e.bin_width).ceil() as isize).min(n as isize / 2);
                    for s in -w..=w {
                        let j = e.wrap_index(k as isize + s);
                        if expected[j] > reduced {
                            expected[j] = reduced;
                        }
                    }
                }
            }
            for (k, (got, want)) in e.inflated.iter().zip(&expected).enumerate() {
                proptest::prop_assert_eq!(got.to_bits(), want.to_bits(), "bin {}", k);
            }
        }
    }
}
