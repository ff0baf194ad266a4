//! The egocircle: the robot-centred polar model of nearby obstacles (perception space).
//!
//! N bins around the base origin; bin i is centred at angle -pi + i 2pi/N (counter-clockwise).
//! Each bin keeps the nearest point seen in its direction (exact coordinates, so that carrying it
//! along with the odometry loses nothing), or nothing: an empty bin reads `max_depth`.
//!
//! With a limited field of view, points seen earlier are moved by the odometry delta every update
//! and kept while within `max_depth`; bins inside the current field of view take the new
//! readings, including "no return" (free) and "too close" (an obstacle at the sensor); a beam
//! that says nothing (NaN, negative, below range_min) leaves its bin as it was.
//!
//! Besides the obstacles the egocircle tracks how far each bearing is *known* to be free: up to
//! the nearest return, or up to the sensor's range where it saw nothing, carried along with the
//! odometry like the obstacles. A bearing never observed (behind a narrow field of view) is not
//! free, only unknown, and the perception-space collision check keeps the footprint out of it.

use core::f64::consts::{PI, TAU};

use interfaces::msg::{LaserScan, MAX_BEAMS};
use interfaces::validate;

use super::config::Footprint;
use super::geom::{Pose, V2, bearing, fast_atan2};

/// What one update did with the scan.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Beams that returned a usable range.
    pub valid_beams: u32,
    /// Beams read as "no return": NaN, +-inf, negative, below range_min or above range_max.
    pub invalid_beams: u32,
}

/// The egocircle and its scratch buffers (all allocated at construction).
#[derive(Debug, Clone)]
pub struct Egocircle {
    n: usize,
    max_depth: f64,
    bin_width: f64,
    /// Direction of each bin's centre.
    cos: Vec<f64>,
    sin: Vec<f64>,
    /// Nearest point per bin, robot frame; NaN when empty.
    px: Vec<f64>,
    py: Vec<f64>,
    /// Range per bin (max_depth when empty).
    range: Vec<f64>,
    /// Range per bin reduced by the footprint (local-goal visibility only).
    inflated: Vec<f64>,
    min_range: f64,
    // Scratch for one update: the next points with their ranges, the scan's points per bin.
    next_px: Vec<f64>,
    next_py: Vec<f64>,
    next_r: Vec<f64>,
    scan_px: Vec<f64>,
    scan_py: Vec<f64>,
    scan_r: Vec<f64>,
    observed: Vec<bool>,
    beams: BeamTable,
    /// Boundary of the space known to be free along each bin (robot frame): the nearest return,
    /// or where the sensor's range ended; NaN where the bin was never observed.
    fx: Vec<f64>,
    fy: Vec<f64>,
    next_fx: Vec<f64>,
    next_fy: Vec<f64>,
    next_fr: Vec<f64>,
    scan_fx: Vec<f64>,
    scan_fy: Vec<f64>,
    scan_fr: Vec<f64>,
    /// Range up to which each bin is known free (an obstacle, the end of the free space, or
    /// the robot's own radius for a bin never observed) [m].
    limit: Vec<f64>,
    /// Radius of the robot's own body: space it occupies is free even if never observed [m].
    self_radius: f64,
    /// Bins whose `limit` is within [`NEAR_RANGE`], for queries close to the robot.
    near: Vec<u32>,
}

/// Queries whose disc lies within this range of the robot visit only the bins listed as near.
const NEAR_RANGE: f64 = 1.5;

/// Free space is remembered up to this multiple of the egocircle depth.
const FREE_DEPTH_FACTOR: f64 = 2.0;

/// Directions and bins of a scan's beams, rebuilt only when the scan geometry changes (never
/// for a given lidar), so that ingesting a scan needs no trigonometry.
#[derive(Debug, Clone)]
struct BeamTable {
    key: (u32, u32, u32, u32),
    cos: Vec<f64>,
    sin: Vec<f64>,
    bin: Vec<u32>,
}

impl Egocircle {
    /// An empty egocircle of `bins` bins and depth `max_depth` [m].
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
            inflated: vec![max_depth; bins],
            min_range: max_depth,
            next_px: nan.clone(),
            next_py: nan.clone(),
            next_r: vec![f64::INFINITY; bins],
            scan_px: nan.clone(),
            scan_py: nan,
            scan_r: vec![f64::INFINITY; bins],
            observed: vec![false; bins],
            beams: BeamTable {
                key: (u32::MAX, 0, 0, 0),
                cos: Vec::with_capacity(MAX_BEAMS),
                sin: Vec::with_capacity(MAX_BEAMS),
                bin: Vec::with_capacity(MAX_BEAMS),
            },
            fx: vec![f64::NAN; bins],
            fy: vec![f64::NAN; bins],
            next_fx: vec![f64::NAN; bins],
            next_fy: vec![f64::NAN; bins],
            next_fr: vec![f64::INFINITY; bins],
            scan_fx: vec![f64::NAN; bins],
            scan_fy: vec![f64::NAN; bins],
            scan_fr: vec![f64::INFINITY; bins],
            limit: vec![0.0; bins],
            self_radius: 0.0,
            near: Vec::with_capacity(bins),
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

    /// Depth of an empty bin [m].
    #[inline]
    pub fn max_depth(&self) -> f64 {
        self.max_depth
    }

    /// Angle between bins [rad].
    #[inline]
    pub fn bin_width(&self) -> f64 {
        self.bin_width
    }

    /// Centre angle of bin `i` (any integer; wrapped).
    #[inline]
    pub fn angle(&self, i: isize) -> f64 {
        -PI + self.wrap_index(i) as f64 * self.bin_width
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
        let v = (angle + PI) / self.bin_width + 0.5;
        // Truncation is floor for the usual non-negative case, and much cheaper than round().
        let k = if v >= 0.0 { v as isize } else { v.floor() as isize };
        self.wrap_index(k)
    }

    /// `i` modulo N.
    #[inline]
    pub fn wrap_index(&self, i: isize) -> usize {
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

    /// Range of bin `i` (wrapped) [m]; `max_depth` when empty.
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

    /// Sets how far around the robot space counts as free even where never observed [m]: the
    /// robot's own body plus whatever margin the caller trusts.
    pub fn set_self_radius(&mut self, radius: f64) {
        self.self_radius = radius.max(0.0);
        self.refresh_ranges(0.0);
    }

    /// Range up to which bin `i` is known free [m].
    #[inline]
    pub fn known_free(&self, i: isize) -> f64 {
        self.limit[self.wrap_index(i)]
    }

    /// True if bin `i` was never observed (or not since the robot moved away from what it saw).
    #[inline]
    pub fn is_unknown(&self, i: isize) -> bool {
        self.fx[self.wrap_index(i)].is_nan()
    }

    /// Smallest range of the whole egocircle (the radius of the free disc around the robot) [m].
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

    /// Removes every point and all knowledge of free space (as after start-up).
    pub fn clear(&mut self) {
        self.px.fill(f64::NAN);
        self.py.fill(f64::NAN);
        self.fx.fill(f64::NAN);
        self.fy.fill(f64::NAN);
        self.refresh_ranges(0.0);
    }

    /// Moves the kept points by `delta` (the robot's new pose in its previous frame), then writes
    /// the bins covered by `scan` with its readings. `inflation` [m] is the footprint radius of
    /// the inflated copy.
    pub fn update(&mut self, delta: &Pose, scan: Option<&LaserScan>, inflation: f64) -> ScanStats {
        // Carry the kept points, and the boundaries of the known free space, into the new robot
        // frame.
        let moved = delta.x != 0.0 || delta.y != 0.0 || delta.yaw != 0.0;
        let inv = delta.inverse();
        let (s, c) = inv.yaw.sin_cos();
        let mv = |x: f64, y: f64| {
            if moved { (inv.x + c * x - s * y, inv.y + s * x + c * y) } else { (x, y) }
        };
        self.next_px.fill(f64::NAN);
        self.next_py.fill(f64::NAN);
        self.next_r.fill(f64::INFINITY);
        self.next_fx.fill(f64::NAN);
        self.next_fy.fill(f64::NAN);
        self.next_fr.fill(f64::INFINITY);
        let free_depth = FREE_DEPTH_FACTOR * self.max_depth;
        for k in 0..self.n {
            if !self.px[k].is_nan() {
                let (qx, qy) = mv(self.px[k], self.py[k]);
                let r = (qx * qx + qy * qy).sqrt();
                if r < self.max_depth {
                    let j = self.index_of(fast_atan2(qy, qx));
                    if r < self.next_r[j] {
                        self.next_px[j] = qx;
                        self.next_py[j] = qy;
                        self.next_r[j] = r;
                    }
                }
            }
            if !self.fx[k].is_nan() {
                let (qx, qy) = mv(self.fx[k], self.fy[k]);
                let r = (qx * qx + qy * qy).sqrt();
                if r < free_depth {
                    // The nearest boundary landing in a bin is the conservative one.
                    let j = self.index_of(fast_atan2(qy, qx));
                    if r < self.next_fr[j] {
                        self.next_fx[j] = qx;
                        self.next_fy[j] = qy;
                        self.next_fr[j] = r;
                    }
                }
            }
        }
        let mut stats = ScanStats::default();
        if let Some(scan) = scan {
            stats = self.ingest_scan(scan);
            for k in 0..self.n {
                if self.observed[k] {
                    self.next_px[k] = self.scan_px[k];
                    self.next_py[k] = self.scan_py[k];
                    self.next_fx[k] = self.scan_fx[k];
                    self.next_fy[k] = self.scan_fy[k];
                }
            }
        }
        core::mem::swap(&mut self.px, &mut self.next_px);
        core::mem::swap(&mut self.py, &mut self.next_py);
        core::mem::swap(&mut self.fx, &mut self.next_fx);
        core::mem::swap(&mut self.fy, &mut self.next_fy);
        self.refresh_ranges(inflation);
        stats
    }

    /// Rebuilds the beam table if the scan's geometry differs from the cached one.
    fn prepare_beams(&mut self, scan: &LaserScan) {
        let key = (scan.angle_min.to_bits(), scan.angle_increment.to_bits(), scan.beam_count, scan.mount_yaw.to_bits());
        if self.beams.key == key {
            return;
        }
        self.beams.key = key;
        self.beams.cos.clear();
        self.beams.sin.clear();
        self.beams.bin.clear();
        for i in 0..(scan.beam_count as usize).min(MAX_BEAMS) {
            let a = scan.mount_yaw as f64 + scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
            let (s, c) = a.sin_cos();
            self.beams.cos.push(c);
            self.beams.sin.push(s);
            self.beams.bin.push(self.index_of(a) as u32);
        }
    }

    fn mark_scan_point(&mut self, k: usize, x: f64, y: f64, range: f64) {
        if range < self.scan_r[k] {
            self.scan_px[k] = x;
            self.scan_py[k] = y;
            self.scan_r[k] = range;
        }
    }

    fn mark_free_boundary(&mut self, k: usize, x: f64, y: f64, range: f64) {
        if range < self.scan_fr[k] {
            self.scan_fx[k] = x;
            self.scan_fy[k] = y;
            self.scan_fr[k] = range;
        }
    }

    /// Bins the scan into `scan_px/py` and marks the bins it covers in `observed`.
    fn ingest_scan(&mut self, scan: &LaserScan) -> ScanStats {
        self.scan_px.fill(f64::NAN);
        self.scan_py.fill(f64::NAN);
        self.scan_r.fill(f64::INFINITY);
        self.scan_fx.fill(f64::NAN);
        self.scan_fy.fill(f64::NAN);
        self.scan_fr.fill(f64::INFINITY);
        self.observed.fill(false);
        let mut stats = ScanStats::default();
        if validate::check_scan(scan).is_err() {
            return stats;
        }
        self.prepare_beams(scan);
        let (mx, my) = (scan.mount_x as f64, scan.mount_y as f64);
        // A sensor at the base origin sees each beam in a fixed bin at its range.
        let centred = mx == 0.0 && my == 0.0;
        // Beyond this, a ray from the sensor is outside the egocircle whatever the mount offset.
        let reach = self.max_depth + mx.hypot(my);
        // How far a beam without a return shows free space: the sensor's range, within memory.
        let free_reach = (scan.range_max as f64).min(FREE_DEPTH_FACTOR * self.max_depth);
        let mut prev: Option<(usize, f64)> = None;
        for (i, &r) in scan.valid_ranges().iter().enumerate() {
            let (dc, ds) = (self.beams.cos[i], self.beams.sin[i]);
            let valid = validate::beam_is_valid(scan, r);
            if valid {
                stats.valid_beams += 1;
            } else {
                stats.invalid_beams += 1;
            }
            // Only "nothing within range" (+inf or beyond range_max, REP-117) shows free space,
            // and only "too close" (-inf) shows an obstacle, at the sensor's minimum range. NaN,
            // negative and other too-close readings say nothing: the bin keeps what it held
            // (an unobserved beam), and no interpolation runs across it.
            let clear = !valid && (r == f32::INFINITY || (r.is_finite() && r > scan.range_max));
            let too_close = r == f32::NEG_INFINITY;
            if !(valid || clear || too_close) {
                prev = None;
                continue;
            }
            let t = if valid {
                r as f64
            } else if too_close {
                (scan.range_min as f64).max(0.0)
            } else {
                reach
            };
            let point = valid || too_close;
            let (k, range, ex, ey) = if centred {
                (self.beams.bin[i] as usize, t, dc * t, ds * t)
            } else {
                let (ex, ey) = (mx + dc * t, my + ds * t);
                (self.index_of(fast_atan2(ey, ex)), (ex * ex + ey * ey).sqrt(), ex, ey)
            };
            if point && range < self.max_depth {
                self.mark_scan_point(k, ex, ey, range);
            }
            if point {
                self.mark_free_boundary(k, ex, ey, range);
            } else {
                let (fx, fy) = (mx + dc * free_reach, my + ds * free_reach);
                self.mark_free_boundary(k, fx, fy, (fx * fx + fy * fy).sqrt());
            }
            self.observed[k] = true;
            // Bins between two consecutive beams (a lidar coarser than the egocircle) are
            // covered too; they take the nearer of the two readings along their own bearing,
            // which never invents free space.
            let this_range = if point { range } else { f64::INFINITY };
            if let Some((pk, pr)) = prev {
                let gap = if k >= pk { k - pk } else { k + self.n - pk };
                if gap > 1 && gap < self.n / 4 {
                    let near = pr.min(this_range);
                    for s in 1..gap {
                        let j = self.wrap_index(pk as isize + s as isize);
                        self.observed[j] = true;
                        if near < self.max_depth {
                            let (x, y) = (self.cos[j] * near, self.sin[j] * near);
                            self.mark_scan_point(j, x, y, near);
                        }
                        // Free space between two beams: as far as the nearer free boundary.
                        let free = self.scan_fr[pk].min(self.scan_fr[k]);
                        if free.is_finite() {
                            let (x, y) = (self.cos[j] * free, self.sin[j] * free);
                            self.mark_free_boundary(j, x, y, free);
                        }
                    }
                }
            }
            prev = Some((k, this_range));
        }
        stats
    }

    fn refresh_ranges(&mut self, inflation: f64) {
        let mut min_range = self.max_depth;
        self.near.clear();
        for k in 0..self.n {
            let (x, y) = (self.px[k], self.py[k]);
            let r = if x.is_nan() { self.max_depth } else { (x * x + y * y).sqrt() };
            self.range[k] = r;
            min_range = min_range.min(r);
            let free = if self.fx[k].is_nan() {
                self.self_radius
            } else {
                (self.fx[k] * self.fx[k] + self.fy[k] * self.fy[k]).sqrt().max(self.self_radius)
            };
            let limit = if x.is_nan() { free } else { r.min(free) };
            self.limit[k] = limit;
            if limit <= NEAR_RANGE {
                self.near.push(k as u32);
            }
        }
        self.min_range = min_range;
        // The inflated copy shrinks around obstacles and around the edge of the known space.
        for k in 0..self.n {
            self.inflated[k] = self.range[k].min(self.limit[k]);
        }
        if inflation <= 0.0 {
            return;
        }
        for k in 0..self.n {
            let r = self.limit[k];
            if self.px[k].is_nan() && r >= self.max_depth {
                continue;
            }
            let reduced = (r - inflation).max(0.0);
            let half = if r <= inflation { PI } else { (inflation / r).asin() };
            let w = (half / self.bin_width).ceil() as isize;
            let w = w.min(self.n as isize / 2);
            for s in -w..=w {
                let j = self.wrap_index(k as isize + s);
                if self.inflated[j] > reduced {
                    self.inflated[j] = reduced;
                }
            }
        }
    }

    /// Calls `f` with every bin whose point may lie within `radius` of `q` or whose ray may cross
    /// the disc of `radius` around `q` beyond its known free space (`rho` = |q|): the bins within
    /// the disc's angular span, and among those only the ones not farther than its far side.
    #[inline]
    fn for_bins_near(&self, q: V2, rho: f64, radius: f64, mut f: impl FnMut(usize)) {
        // A bin whose known-free range (at most its obstacle's range) lies beyond the disc can
        // neither hold a point in the disc nor be crossed by it beyond what is known.
        let mut visit = |k: usize| {
            if self.limit[k] - rho <= radius {
                f(k);
            }
        };
        if rho <= radius + 1e-9 {
            // The disc contains the robot: every bearing, but only points up to rho + radius.
            if rho + radius <= NEAR_RANGE {
                for &k in &self.near {
                    visit(k as usize);
                }
            } else {
                for k in 0..self.n {
                    visit(k);
                }
            }
            return;
        }
        let x = radius / rho;
        // asin(x) by its series where that is enough (the extra bin below covers the error).
        let half = if x < 0.7 { x * (1.0 + x * x * (1.0 / 6.0 + 0.1 * x * x)) } else { x.asin() };
        // Rounded up, plus one bin: stored points lie up to half a bin off their bin's centre.
        let w = (half / self.bin_width) as isize + 2;
        if 2 * w + 1 >= self.n as isize {
            for k in 0..self.n {
                visit(k);
            }
            return;
        }
        let c = self.index_of(fast_atan2(q.y, q.x)) as isize;
        for s in -w..=w {
            visit(self.wrap_index(c + s));
        }
    }

    /// Distance from `q` (robot frame) to the nearest obstacle point, and that point, looking no
    /// farther than `cap` [m]: `(cap, None)` when nothing is closer.
    pub fn nearest(&self, q: V2, cap: f64) -> (f64, Option<V2>) {
        let mut best2 = cap * cap;
        let mut best = None;
        self.for_bins_near(q, q.norm(), cap, |k| {
            if self.px[k].is_nan() {
                return;
            }
            let (dx, dy) = (self.px[k] - q.x, self.py[k] - q.y);
            let d2 = dx * dx + dy * dy;
            if d2 < best2 {
                best2 = d2;
                best = Some(k);
            }
        });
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

    /// One pass for a trajectory pose: the distance from its position to the nearest obstacle
    /// point (capped at `cap`), and the perception-space collision check of the footprint.
    pub fn check_pose(&self, pose: &Pose, footprint: &Footprint, margin: f64, cap: f64) -> (f64, bool) {
        let q = pose.pos();
        let rho = q.norm();
        let mut best2 = cap * cap;
        let mut hit = false;
        match *footprint {
            Footprint::Circle { radius } => {
                let r = radius + margin;
                let r2 = r * r;
                self.for_bins_near(q, rho, cap.max(r), |k| {
                    if !self.px[k].is_nan() {
                        let (dx, dy) = (self.px[k] - q.x, self.py[k] - q.y);
                        let d2 = dx * dx + dy * dy;
                        best2 = best2.min(d2);
                        if d2 < r2 {
                            hit = true;
                        }
                    }
                    if hit {
                        return;
                    }
                    // Far intersection of the bin's bearing ray with the disc, against the
                    // bin's known free space.
                    let (c, s) = (self.cos[k], self.sin[k]);
                    let along = c * q.x + s * q.y;
                    let across = c * q.y - s * q.x;
                    let disc = r2 - across * across;
                    if disc >= 0.0 {
                        let t_far = along + disc.sqrt();
                        if t_far > 0.0 && t_far > self.limit[k] {
                            hit = true;
                        }
                    }
                });
            }
            Footprint::Rectangle { front, rear, half_width } => {
                let (f, b, h) = (front + margin, rear + margin, half_width + margin);
                let reach = f.max(b).hypot(h);
                let (sy, cy) = pose.yaw.sin_cos();
                // The robot's origin in the footprint's frame.
                let o = V2::new(-(cy * q.x + sy * q.y), sy * q.x - cy * q.y);
                self.for_bins_near(q, rho, cap.max(reach), |k| {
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
                    if let Some(t_far) = ray_box_far(o, d, f, b, h) {
                        if t_far > self.limit[k] {
                            hit = true;
                        }
                    }
                });
            }
        }
        (best2.sqrt().min(cap), hit)
    }

    /// Test helper and tools: sets bin `i` to the point at `range` on its centre bearing
    /// (`range >= max_depth` empties it), then refreshes the derived ranges.
    pub fn set_bin(&mut self, i: isize, range: f64, inflation: f64) {
        let k = self.wrap_index(i);
        if range < self.max_depth {
            self.px[k] = self.cos[k] * range;
            self.py[k] = self.sin[k] * range;
            // The free space of the bin ends at its obstacle.
            self.fx[k] = self.px[k];
            self.fy[k] = self.py[k];
        } else {
            self.px[k] = f64::NAN;
            self.py[k] = f64::NAN;
        }
        self.refresh_ranges(inflation);
    }

    /// Test helper and tools: marks every bin known free up to `range` (obstacles stay).
    pub fn set_known_free(&mut self, range: f64, inflation: f64) {
        for k in 0..self.n {
            self.fx[k] = self.cos[k] * range;
            self.fy[k] = self.sin[k] * range;
            if !self.px[k].is_nan() {
                self.fx[k] = self.px[k];
                self.fy[k] = self.py[k];
            }
        }
        self.refresh_ranges(inflation);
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
    use super::*;
    use proptest::prelude::*;

    /// A 360-degree scan with `beams` beams from the base origin, ranges from `f(angle)`.
    pub(crate) fn full_scan(beams: usize, range_max: f32, f: impl Fn(f64) -> f32) -> LaserScan {
        let mut s = LaserScan {
            stamp_ns: 1,
            angle_min: -core::f32::consts::PI,
            angle_increment: core::f32::consts::TAU / beams as f32,
            range_min: 0.05,
            range_max,
            beam_count: beams as u32,
            ..LaserScan::EMPTY
        };
        for i in 0..beams {
            let a = s.angle_min as f64 + i as f64 * s.angle_increment as f64;
            s.ranges[i] = f(a);
        }
        s
    }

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

    #[test]
    fn a_full_scan_fills_bins_with_the_nearest_return() {
        let mut e = Egocircle::new(512, 3.0);
        let scan = full_scan(3840, 5.0, |_| 2.0);
        let stats = e.update(&Pose::default(), Some(&scan), 0.2);
        assert_eq!(stats.valid_beams, 3840);
        for i in 0..512 {
            assert!((e.range(i) - 2.0).abs() < 1e-4, "bin {i}: {}", e.range(i));
        }
        assert!((e.min_range() - 2.0).abs() < 1e-4);
        assert!((e.inflated_range(0) - 1.8).abs() < 1e-4);
    }

    #[test]
    fn bad_ranges_are_no_return_and_counted() {
        let mut e = Egocircle::new(64, 3.0);
        let mut scan = full_scan(64, 5.0, |_| 1.0);
        scan.ranges[3] = f32::NAN;
        scan.ranges[4] = f32::INFINITY;
        scan.ranges[5] = -2.0;
        scan.ranges[6] = f32::NEG_INFINITY;
        let stats = e.update(&Pose::default(), Some(&scan), 0.0);
        assert_eq!(stats.invalid_beams, 4);
        assert_eq!(stats.valid_beams, 60);
        assert!(e.ranges().iter().all(|r| r.is_finite()));
        assert_eq!(e.range(4), 3.0, "a no-return bin reads free");
    }

    #[test]
    fn a_scan_of_invalid_beams_says_nothing_and_too_close_is_an_obstacle() {
        // A post 1 m ahead, seen once.
        let mut e = Egocircle::new(512, 3.0);
        let post = |a: f64| if a.abs() < 0.05 { 1.0 } else { f32::INFINITY };
        e.update(&Pose::default(), Some(&full_scan(3840, 5.0, post)), 0.0);
        let ahead = e.index_of(0.0) as isize;
        assert!((e.range(ahead) - 1.0).abs() < 1e-3);
        // Scans in which every beam is invalid (negative, NaN, below range_min) neither erase it
        // nor add knowledge of free space.
        for bad in [-1.0f32, f32::NAN, 0.01] {
            let st = e.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| bad)), 0.0);
            assert_eq!(st.invalid_beams, 3840);
            assert!((e.range(ahead) - 1.0).abs() < 1e-3, "the post is kept after {bad}");
        }
        let mut fresh = Egocircle::new(512, 3.0);
        for bad in [-1.0f32, f32::NAN, 0.01] {
            fresh.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| bad)), 0.0);
            for k in 0..512 {
                assert!(fresh.is_unknown(k), "bin {k} unknown after a scan of {bad}");
                assert!(fresh.is_empty_bin(k));
            }
        }
        // "Too close" (-inf, REP-117) is an obstacle at the sensor's minimum range.
        fresh.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| f32::NEG_INFINITY)), 0.0);
        for k in 0..512 {
            assert!((fresh.range(k) - 0.05).abs() < 1e-6, "bin {k}: {}", fresh.range(k));
        }
    }

    #[test]
    fn a_malformed_scan_header_changes_nothing_but_motion() {
        let mut e = Egocircle::new(64, 3.0);
        e.update(&Pose::default(), Some(&full_scan(64, 5.0, |_| 1.0)), 0.0);
        let mut bad = full_scan(64, 5.0, |_| 0.5);
        bad.angle_increment = -0.1;
        e.update(&Pose::default(), Some(&bad), 0.0);
        assert!((e.range(10) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn points_outside_the_field_of_view_are_carried_by_odometry() {
        let mut e = Egocircle::new(512, 3.0);
        // A post 1 m ahead, seen by a 360-degree scan.
        let post = |a: f64| if a.abs() < 0.05 { 1.0 } else { f32::INFINITY };
        e.update(&Pose::default(), Some(&full_scan(3840, 5.0, post)), 0.0);
        assert!((e.range(e.index_of(0.0) as isize) - 1.0).abs() < 1e-3);
        // The robot turns 90 degrees left and sees nothing with a 60-degree lidar ahead.
        let mut narrow = full_scan(640, 5.0, |_| f32::INFINITY);
        narrow.angle_min = -(30f32.to_radians());
        narrow.angle_increment = 60f32.to_radians() / 639.0;
        e.update(&Pose::new(0.0, 0.0, PI / 2.0), Some(&narrow), 0.0);
        // The post is now on the robot's right, outside the field of view, still 1 m away.
        let k = e.index_of(-PI / 2.0) as isize;
        let near = (-3..=3).map(|s| e.range(k + s)).fold(f64::INFINITY, f64::min);
        assert!((near - 1.0).abs() < 1e-3, "post carried to the right: {near}");
        // Ahead is in the field of view and free.
        assert_eq!(e.range(e.index_of(0.0) as isize), 3.0);
        // Driving 2.5 m away puts the post beyond max depth: it is dropped.
        e.update(&Pose::new(0.0, 2.5, 0.0), None, 0.0);
        assert_eq!(e.min_range(), 3.0);
    }

    #[test]
    fn the_sensor_mount_offset_is_applied() {
        let mut e = Egocircle::new(360, 3.0);
        let mut scan = full_scan(360, 5.0, |a| if a.abs() < 0.01 { 1.0 } else { f32::INFINITY });
        scan.mount_x = 0.5;
        e.update(&Pose::default(), Some(&scan), 0.0);
        assert!((e.range(e.index_of(0.0) as isize) - 1.5).abs() < 1e-4);
    }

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
        /// Any finite or non-finite scan of any size gives finite egocircle values.
        #[test]
        fn any_scan_gives_finite_bins(
            beams in 1usize..600,
            fov in 0.2f32..core::f32::consts::TAU,
            ranges in proptest::collection::vec(prop_oneof![
                Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), -5.0f32..20.0
            ], 600),
            bins in 16usize..700,
        ) {
            let mut e = Egocircle::new(bins, 3.0);
            let mut s = LaserScan {
                angle_min: -fov / 2.0,
                angle_increment: fov / beams as f32,
                range_min: 0.05,
                range_max: 10.0,
                beam_count: beams as u32,
                ..LaserScan::EMPTY
            };
            s.ranges[..beams].copy_from_slice(&ranges[..beams]);
            let st = e.update(&Pose::new(0.1, 0.0, 0.05), Some(&s), 0.2);
            prop_assert_eq!(st.valid_beams + st.invalid_beams, beams as u32);
            for k in 0..bins as isize {
                prop_assert!(e.range(k).is_finite() && e.range(k) > 0.0 && e.range(k) <= 3.0);
                prop_assert!(e.inflated_range(k).is_finite());
            }
        }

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
    }
}
