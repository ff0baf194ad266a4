//! Ingesting a scan into the egocircle: carrying what it holds along with the odometry, binning
//! the beams (with the sensor's mount offset), and covering the bins between coarse beams.

use interfaces::geometry::{fast_atan2, hypot};
use interfaces::msg::{LaserScan, MAX_BEAMS};
use interfaces::validate;

use super::egocircle::{BinGrid, Egocircle, FREE_DEPTH_FACTOR};
use crate::geometry::Pose;

/// A scan's point (free boundary) in a bin at the edge of the field of view replaces the one
/// carried into the bin's uncovered part only if it is nearer by more than this \[m\]: a
/// separate object, not the same surface a fraction of a degree on.
const EDGE_NEARER: f64 = 0.05;

/// What one update did with the scan.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Beams that returned a usable range.
    pub valid_beams: u32,
    /// Beams read as "no return": NaN, +-inf, negative, below range_min or above range_max.
    pub invalid_beams: u32,
}

impl Egocircle {
    /// Moves the kept points by `delta` (the robot's new pose in its previous frame), then writes
    /// the bins covered by `scan` with its readings. `inflation` \[m\] is the footprint radius of
    /// the inflated copy.
    pub fn update(&mut self, delta: &Pose, scan: Option<&LaserScan>, inflation: f64) -> ScanStats {
        // The scan is binned first (into its own buffers): a scan that covers every bin
        // replaces everything carried, so carrying (most of an update) is skipped then.
        let stats = scan.map(|scan| self.ingest_scan(scan)).unwrap_or_default();
        let covers_all = scan.is_some() && self.observed.iter().all(|&o| o);
        let moved = delta.x != 0.0 || delta.y != 0.0 || delta.yaw != 0.0;
        if covers_all {
            // Every bin observed, none at the edge of the coverage: nothing carried is kept.
        } else if moved {
            self.carry_points(delta);
            self.carry_free_region(delta);
        } else {
            self.next_px.copy_from_slice(&self.px);
            self.next_py.copy_from_slice(&self.py);
            self.next_fr.copy_from_slice(&self.fr);
            self.next_fa.copy_from_slice(&self.fa);
        }
        if scan.is_some() {
            for k in 0..self.n {
                if self.observed[k] {
                    let edge = self.at_coverage_edge(k);
                    if !(edge && self.keeps_carried_point(k)) {
                        self.next_px[k] = self.scan_px[k];
                        self.next_py[k] = self.scan_py[k];
                    }
                    if !(edge && self.keeps_carried_free(k)) {
                        self.next_fr[k] = self.scan_fr[k];
                        self.next_fa[k] = self.scan_fa[k];
                    }
                }
            }
        }
        core::mem::swap(&mut self.px, &mut self.next_px);
        core::mem::swap(&mut self.py, &mut self.next_py);
        core::mem::swap(&mut self.fr, &mut self.next_fr);
        core::mem::swap(&mut self.fa, &mut self.next_fa);
        self.refresh_ranges(inflation);
        stats
    }

    /// Whether bearing `angle` lies in observed bin `k` beyond the scan's outermost beam in it,
    /// on the side of a bin the scan did not cover: in the sliver of an edge bin of the field
    /// of view that the scan says nothing about.
    ///
    /// Replacing the whole of such a bin with each scan would erase, every cycle, what is about
    /// to leave the field of view (obstacle points and the free region's boundary alike): a robot
    /// whose view drifts by less than that sliver per cycle would remember nothing beside its
    /// field of view at all.
    fn beyond_coverage(&self, k: usize, angle: f64) -> bool {
        let d = self.offset_in_bin(k, angle);
        if d > self.scan_ahi[k] {
            !self.observed[self.wrap_index(k as isize + 1)]
        } else if d < self.scan_alo[k] {
            !self.observed[self.wrap_index(k as isize - 1)]
        } else {
            false
        }
    }

    /// Whether observed bin `k` lies at the edge of what the scan covered: a neighbour was not
    /// observed. Only such a bin can keep anything carried ([`Egocircle::beyond_coverage`]), and
    /// this cheap test spares the bearing of every other bin.
    fn at_coverage_edge(&self, k: usize) -> bool {
        !self.observed[self.wrap_index(k as isize - 1)] || !self.observed[self.wrap_index(k as isize + 1)]
    }

    /// Whether observed bin `k` at the edge of the coverage keeps the point carried into it
    /// rather than the scan's: the carried point lies beyond the scan's coverage
    /// ([`Egocircle::beyond_coverage`]) and the scan saw nothing clearly nearer (`scan_r` and
    /// `scan_fr` are never NaN: infinite where the scan saw nothing).
    fn keeps_carried_point(&self, k: usize) -> bool {
        let (x, y) = (self.next_px[k], self.next_py[k]);
        !x.is_nan() && self.beyond_coverage(k, fast_atan2(y, x)) && self.scan_r[k] >= hypot(x, y) - EDGE_NEARER
    }

    /// Whether observed bin `k` at the edge of the coverage keeps the free boundary carried into
    /// it rather than the scan's: as for a point, unless the scan found the bin's free space
    /// clearly shorter.
    fn keeps_carried_free(&self, k: usize) -> bool {
        let r = self.next_fr[k];
        !r.is_nan() && self.beyond_coverage(k, self.next_fa[k]) && self.scan_fr[k] >= r - EDGE_NEARER
    }

    /// Moves the kept obstacle points into the new robot frame (`delta`: the new pose in the
    /// previous frame), each bin keeping the nearest that lands in it.
    fn carry_points(&mut self, delta: &Pose) {
        let inv = delta.inverse();
        let (s, c) = inv.yaw.sin_cos();
        let (grid, n, max_depth) = (self.grid(), self.n, self.max_depth);
        // Slices of the one length, as in `ingest_scan`.
        let (px, py) = (&self.px[..n], &self.py[..n]);
        let (next_px, next_py, next_r) = (&mut self.next_px[..n], &mut self.next_py[..n], &mut self.next_r[..n]);
        next_px.fill(f64::NAN);
        next_py.fill(f64::NAN);
        next_r.fill(f64::INFINITY);
        for k in 0..n {
            if px[k].is_nan() {
                continue;
            }
            let (x, y) = (px[k], py[k]);
            let (qx, qy) = (inv.x + c * x - s * y, inv.y + s * x + c * y);
            let r = (qx * qx + qy * qy).sqrt();
            if r < max_depth {
                let j = grid.index_of(fast_atan2(qy, qx));
                if r < next_r[j] {
                    next_px[j] = qx;
                    next_py[j] = qy;
                    next_r[j] = r;
                }
            }
        }
    }

    /// Carries the known free region into the new robot frame. The region is the polygon
    /// through each bin's boundary point (at least the body's radius out: the robot stood
    /// there). Each new bin keeps the carried boundary point that lands in it if its ray reaches
    /// that point inside the region (exact, so that turning on the spot loses nothing), else the
    /// point where its ray leaves the region. Carrying the boundary points alone would be wrong
    /// after a translation: the ray from the new position to a carried point may cross space no
    /// ray saw, such as the hidden side of a post the robot passes outside its field of view.
    fn carry_free_region(&mut self, delta: &Pose) {
        let inv = delta.inverse();
        let (s, c) = inv.yaw.sin_cos();
        let free_depth = FREE_DEPTH_FACTOR * self.max_depth;
        let body = self.body_radius;
        // The new position must lie inside the old region (a step shorter than the body's
        // radius always does); otherwise nothing of it is known to be visible from there.
        let at = self.index_of(fast_atan2(delta.y, delta.x));
        let reach_at = if self.fr[at].is_nan() { body } else { self.fr[at].max(body) };
        if hypot(delta.x, delta.y) >= reach_at {
            self.next_fr.fill(f64::NAN);
            return;
        }
        let (grid, n) = (self.grid(), self.n);
        // Slices of the one length, as in `ingest_scan`.
        let (fr, fa, px, py, cos, sin) =
            (&self.fr[..n], &self.fa[..n], &self.px[..n], &self.py[..n], &self.cos[..n], &self.sin[..n]);
        let (vx, vy, vr, va, vbin) =
            (&mut self.vx[..n], &mut self.vy[..n], &mut self.vr[..n], &mut self.va[..n], &mut self.vbin[..n]);
        let (exit, next_fr, next_fa) = (&mut self.exit[..n], &mut self.next_fr[..n], &mut self.next_fa[..n]);
        for k in 0..n {
            // The boundary point: the free space's end, or a nearer obstacle point, never inside
            // the body.
            // Its norm r (the norms are `hypot`s) decides two comparisons. Where a squared norm
            // decides them beyond doubt (`sure_less`), r is never computed: most bins.
            let (mut x, mut y, mut r2, mut r) = if fr[k].is_nan() {
                (0.0, 0.0, 0.0, Some(0.0))
            } else {
                let (sa, ca) = fa[k].sin_cos();
                (ca * fr[k], sa * fr[k], fr[k] * fr[k], None)
            };
            if !px[k].is_nan() {
                let (qx, qy) = (px[k], py[k]);
                let p2 = qx * qx + qy * qy;
                let decided = if r.is_none() { sure_less(p2, r2) } else { None };
                // Whether the point is nearer, and its norm if that had to be computed.
                let (nearer, rp) = match decided {
                    Some(nearer) => (nearer, None),
                    None => {
                        let rb = *r.get_or_insert_with(|| hypot(x, y));
                        let rp = hypot(qx, qy);
                        (rp < rb, Some(rp))
                    }
                };
                if nearer {
                    (x, y, r2, r) = (qx, qy, p2, rp);
                }
            }
            let inside = match r {
                Some(r) => r < body,
                None => sure_less(r2, body * body).unwrap_or_else(|| *r.insert(hypot(x, y)) < body),
            };
            if inside {
                let r = r.unwrap_or_else(|| hypot(x, y));
                (x, y) = if r > 1e-9 { (x * body / r, y * body / r) } else { (cos[k] * body, sin[k] * body) };
            }
            let (qx, qy) = (inv.x + c * x - s * y, inv.y + s * x + c * y);
            let a = fast_atan2(qy, qx);
            vx[k] = qx;
            vy[k] = qy;
            vr[k] = hypot(qx, qy);
            va[k] = a;
            vbin[k] = grid.index_of(a) as u32;
        }
        exit.fill(f64::INFINITY);
        let ni = n as isize;
        for k in 0..n {
            let l = if k + 1 == n { 0 } else { k + 1 };
            let (px, py, qx, qy) = (vx[k], vy[k], vx[l], vy[l]);
            let (ex, ey) = (qx - px, qy - py);
            // The edge's nearest and farthest distance from the new origin bound every crossing.
            let len2 = ex * ex + ey * ey;
            let t = if len2 > 0.0 { (-(px * ex + py * ey) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let near = hypot(px + t * ex, py + t * ey);
            let far = vr[k].max(vr[l]);
            if !(near.is_finite() && far.is_finite()) {
                // Only a pose delta far beyond any real motion gets here; the bins it would
                // have bounded stay unknown.
                continue;
            }
            let cross_pe = px * ey - py * ex;
            // The bins between the edge's ends, the shorter way round (an edge not through the
            // origin subtends less than half a turn).
            let (a, b) = (vbin[k] as isize, vbin[l] as isize);
            let mut span = b - a;
            if span > ni / 2 {
                span -= ni;
            } else if span < -ni / 2 {
                span += ni;
            }
            let step = if span >= 0 { 1 } else { -1 };
            for i in 0..=span.abs() {
                let j = grid.wrap_index(a + i * step);
                let den = cos[j] * ey - sin[j] * ex;
                let hit = if den.abs() > 1e-12 { cross_pe / den } else { near };
                let hit = hit.max(near).min(far);
                if hit < exit[j] {
                    exit[j] = hit;
                }
            }
        }
        // Each new bin: the nearest carried point landing in it, kept if it is where the ray
        // leaves the region (within a hair: the ray runs along the bin's centre, the point a
        // little beside it), else the exit point on the bin's centre ray.
        next_fr.fill(f64::INFINITY);
        for k in 0..n {
            let j = vbin[k] as usize;
            let r = vr[k];
            if r < next_fr[j] && r <= exit[j] * 1.02 + 0.01 {
                next_fr[j] = r;
                next_fa[j] = va[k];
            }
        }
        for j in 0..n {
            if !next_fr[j].is_finite() {
                let e = exit[j];
                next_fr[j] = if e.is_finite() { e } else { f64::NAN };
                next_fa[j] = grid.angle(j as isize);
            }
            if next_fr[j] > free_depth {
                next_fr[j] = free_depth;
            }
        }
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
        self.beams.offset.clear();
        self.beams.bin.clear();
        for i in 0..(scan.beam_count as usize).min(MAX_BEAMS) {
            let a = scan.mount_yaw as f64 + scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
            let (s, c) = a.sin_cos();
            // At most MAX_BEAMS beams, the tables' capacity: no push is refused.
            let _ = self.beams.cos.push(c);
            let _ = self.beams.sin.push(s);
            let bin = self.index_of(a) as u32;
            let _ = self.beams.offset.push(self.offset_in_bin(bin as usize, a));
            let _ = self.beams.bin.push(bin);
        }
        let grid = self.grid();
        self.beams.skips_bins =
            self.beams.bin.windows(2).any(|w| steps_to_cover(grid, w[0] as usize, w[1] as usize).is_some());
        self.beams.clear_key = None;
        self.beams.runs.clear();
        let bins = self.beams.bin.as_slice();
        for (i, &bin) in bins.iter().enumerate() {
            if bins.get(i + 1) != Some(&bin) {
                // At most one run per beam, the capacity: no push is refused.
                let _ = self.beams.runs.push((bin, i as u32 + 1));
            }
        }
    }

    /// Rebuilds the free-space ends of beams without a return if the reach or the mount differ
    /// from the cached ones (the expressions of [`Egocircle::ingest_scan`]'s general loop).
    fn prepare_clear(&mut self, free_reach: f64, (mx, my): (f64, f64)) {
        let key = Some((free_reach.to_bits(), mx.to_bits(), my.to_bits()));
        let b = &mut self.beams;
        if b.clear_key == key {
            return;
        }
        b.clear_key = key;
        b.clear_x.clear();
        b.clear_y.clear();
        b.clear_r.clear();
        for (&dc, &ds) in b.cos.iter().zip(b.sin.iter()) {
            let (fx, fy) = (mx + dc * free_reach, my + ds * free_reach);
            // As many as the directions, within the same capacity: no push is refused.
            let _ = b.clear_x.push(fx);
            let _ = b.clear_y.push(fy);
            let _ = b.clear_r.push((fx * fx + fy * fy).sqrt());
        }
    }

    /// The bearings of the boundary points [`ScanBins::mark_free_boundary_at`] kept.
    fn resolve_free_bearings(&mut self) {
        for k in 0..self.n {
            if self.scan_fpend[k] {
                self.scan_fa[k] = fast_atan2(self.scan_fy[k], self.scan_fx[k]);
            }
        }
    }

    /// Bins the scan into `scan_px/py` and marks the bins it covers in `observed`.
    fn ingest_scan(&mut self, scan: &LaserScan) -> ScanStats {
        self.ingest_scan_with(scan, true)
    }

    /// [`Egocircle::ingest_scan`], binning a scan at the base origin run by run where
    /// `by_runs` (the tests compare the two ways).
    fn ingest_scan_with(&mut self, scan: &LaserScan, by_runs: bool) -> ScanStats {
        self.scan_px.fill(f64::NAN);
        self.scan_py.fill(f64::NAN);
        self.scan_r.fill(f64::INFINITY);
        self.scan_fr.fill(f64::INFINITY);
        self.scan_fpend.fill(false);
        self.observed.fill(false);
        self.scan_alo.fill(f64::INFINITY);
        self.scan_ahi.fill(f64::NEG_INFINITY);
        let mut stats = ScanStats::default();
        if validate::check_scan(scan).is_err() {
            return stats;
        }
        self.prepare_beams(scan);
        let (inc, beams) = (scan.angle_increment as f64, scan.beam_count as f64);
        self.view_half = (0.5 * inc * beams).min(core::f64::consts::PI);
        self.view_centre =
            crate::geometry::wrap(scan.mount_yaw as f64 + scan.angle_min as f64 + 0.5 * inc * (beams - 1.0));
        let (mx, my) = (scan.mount_x as f64, scan.mount_y as f64);
        // A sensor at the base origin sees each beam in a fixed bin at its range.
        let centred = mx == 0.0 && my == 0.0;
        // Beyond this, a ray from the sensor is outside the egocircle whatever the mount offset.
        let reach = self.max_depth + hypot(mx, my);
        // How far a beam without a return shows free space: the sensor's range, within memory.
        let free_reach = (scan.range_max as f64).min(FREE_DEPTH_FACTOR * self.max_depth);
        let (grid, n, max_depth) = (self.grid(), self.n, self.max_depth);
        self.prepare_clear(free_reach, (mx, my));
        let Self { beams, cos, sin, .. } = self;
        // The arrays the loop writes, as slices of the one length: the loop keeps their
        // addresses in registers instead of reloading them from the egocircle after each store.
        let mut bins = ScanBins {
            px: &mut self.scan_px[..n],
            py: &mut self.scan_py[..n],
            r: &mut self.scan_r[..n],
            fr: &mut self.scan_fr[..n],
            fa: &mut self.scan_fa[..n],
            fx: &mut self.scan_fx[..n],
            fy: &mut self.scan_fy[..n],
            fpend: &mut self.scan_fpend[..n],
            observed: &mut self.observed[..n],
            alo: &mut self.scan_alo[..n],
            ahi: &mut self.scan_ahi[..n],
        };
        let (cos, sin) = (&cos[..n], &sin[..n]);
        // Binned at the base origin, each beam has its bin in the table, and whether any bins
        // lie between consecutive beams is known from the table alone.
        let interpolate = !centred || beams.skips_bins;
        let ranges = scan.valid_ranges();
        let m = ranges.len();
        let (beam_cos, beam_sin, beam_bin, beam_offset) =
            (&beams.cos[..m], &beams.sin[..m], &beams.bin[..m], &beams.offset[..m]);
        if by_runs && !interpolate {
            let stats = bins.bin_runs_at_origin(scan, beams, max_depth);
            self.resolve_free_bearings();
            return stats;
        }
        let mut prev: Option<(usize, f64)> = None;
        for (i, &r) in ranges.iter().enumerate() {
            let (dc, ds) = (beam_cos[i], beam_sin[i]);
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
            let (k, range, ex, ey, offset) = if centred {
                (beam_bin[i] as usize, t, dc * t, ds * t, beam_offset[i])
            } else {
                let (ex, ey) = (mx + dc * t, my + ds * t);
                let a = fast_atan2(ey, ex);
                let k = grid.index_of(a);
                (k, (ex * ex + ey * ey).sqrt(), ex, ey, grid.offset_in_bin(k, a))
            };
            bins.alo[k] = bins.alo[k].min(offset);
            bins.ahi[k] = bins.ahi[k].max(offset);
            if point && range < max_depth {
                bins.mark_point(k, ex, ey, range);
            }
            if point {
                bins.mark_free_boundary_at(k, range, ex, ey);
            } else {
                let (fx, fy) = (mx + dc * free_reach, my + ds * free_reach);
                bins.mark_free_boundary_at(k, (fx * fx + fy * fy).sqrt(), fx, fy);
            }
            bins.observed[k] = true;
            // Bins between two consecutive beams (a lidar coarser than the egocircle) are
            // covered too; they take the nearer of the two readings along their own bearing,
            // which never invents free space.
            let this_range = if point { range } else { f64::INFINITY };
            if let Some((pk, pr)) = prev
                && interpolate
                && let Some(gap) = steps_to_cover(grid, pk, k)
            {
                let near = pr.min(this_range);
                for s in 1..gap {
                    let j = grid.wrap_index(pk as isize + s as isize);
                    bins.observed[j] = true;
                    // Covered across, between two beams.
                    bins.alo[j] = -0.5 * grid.width;
                    bins.ahi[j] = 0.5 * grid.width;
                    if near < max_depth {
                        let (x, y) = (cos[j] * near, sin[j] * near);
                        bins.mark_point(j, x, y, near);
                    }
                    // Free space between two beams: as far as the nearer free boundary.
                    let free = bins.fr[pk].min(bins.fr[k]);
                    if free.is_finite() {
                        bins.mark_free_boundary(j, free, grid.angle(j as isize));
                    }
                }
            }
            prev = Some((k, this_range));
        }
        self.resolve_free_bearings();
        stats
    }
}

/// Whether a < b, from their squares `a2` and `b2` with rounding errors of a few units in the
/// last place (a and b being `hypot`s, or a range times a unit vector's norm): `None` unless
/// the squares differ beyond doubt.
#[inline]
fn sure_less(a2: f64, b2: f64) -> Option<bool> {
    // Far beyond the squares' relative errors (about 1e-15); tiny squares may have lost their
    // relative precision to underflow.
    const SURE: f64 = 1e-12;
    const TINY: f64 = 1e-200;
    if !(a2 > TINY && b2 > TINY) {
        None
    } else if a2 < b2 * (1.0 - SURE) {
        Some(true)
    } else if a2 > b2 * (1.0 + SURE) {
        Some(false)
    } else {
        None
    }
}

/// The counter-clockwise steps from bin `from` to bin `to` of consecutive beams when bins lie
/// between them that the binning covers: more than one step, less than a quarter turn.
fn steps_to_cover(grid: BinGrid, from: usize, to: usize) -> Option<usize> {
    let steps = if to >= from { to - from } else { to + grid.n - from };
    (steps > 1 && steps < grid.n / 4).then_some(steps)
}

/// The per-bin arrays of the scan being binned ([`Egocircle::ingest_scan`]).
struct ScanBins<'a> {
    px: &'a mut [f64],
    py: &'a mut [f64],
    r: &'a mut [f64],
    fr: &'a mut [f64],
    fa: &'a mut [f64],
    fx: &'a mut [f64],
    fy: &'a mut [f64],
    fpend: &'a mut [bool],
    observed: &'a mut [bool],
    alo: &'a mut [f64],
    ahi: &'a mut [f64],
}

impl ScanBins<'_> {
    /// Bins the beams of a sensor at the base origin with no bins between consecutive beams, as
    /// the general loop of [`Egocircle::ingest_scan`] does, one run of a bin's beams at a time: a
    /// run keeps the index of its nearest return and of its nearest free boundary in registers,
    /// and the points are computed for those two beams alone (the same products of the same
    /// factors). Within a run as across runs, the first of equally near beams wins, as there.
    /// The beams without a return end their free space at `beams.clear_x`, `clear_y` (range
    /// `clear_r`): the same expressions, computed once per lidar.
    fn bin_runs_at_origin(
        &mut self,
        scan: &LaserScan,
        beams: &super::egocircle::BeamTable,
        max_depth: f64,
    ) -> ScanStats {
        let ranges = scan.valid_ranges();
        let m = ranges.len();
        let (beam_cos, beam_sin, beam_offset) = (&beams.cos[..m], &beams.sin[..m], &beams.offset[..m]);
        let (clear_x, clear_y, clear_r) = (&beams.clear_x[..m], &beams.clear_y[..m], &beams.clear_r[..m]);
        // The readings as the general loop classifies them: with the range limits finite
        // (`check_scan`), a comparison with them is false for NaN, and only +inf or a finite
        // range beyond the maximum exceeds it.
        let (lo, hi) = (scan.range_min, scan.range_max);
        // A reading below the minimum range (-inf) is an obstacle at the minimum range.
        let range_min = (lo as f64).max(0.0);
        let mut valid_beams = 0;
        let mut start = 0;
        // Every beam's reading is taken apart into selects, not branches: a run mixes returns
        // and beams without one, in no order a predictor could learn.
        for &(bin, end) in beams.runs.as_slice() {
            let (k, end) = (bin as usize, (end as usize).min(m));
            let (mut alo, mut ahi, mut observed) = (self.alo[k], self.ahi[k], false);
            let (mut pr, mut pi) = (self.r[k], usize::MAX);
            let (mut fr, mut fi) = (self.fr[k], usize::MAX);
            for i in start..end {
                let r = ranges[i];
                let valid = r >= lo && r <= hi;
                let clear = r > hi;
                let point = valid | (r == f32::NEG_INFINITY);
                let usable = point | clear;
                valid_beams += valid as u32;
                observed |= usable;
                let offset = beam_offset[i];
                alo = if usable && offset < alo { offset } else { alo };
                ahi = if usable && offset > ahi { offset } else { ahi };
                let t = if valid { r as f64 } else { range_min };
                let nearer = point & (t < max_depth) & (t < pr);
                pr = if nearer { t } else { pr };
                pi = if nearer { i } else { pi };
                let br = if point { t } else { clear_r[i] };
                let shorter = usable & (br < fr);
                fr = if shorter { br } else { fr };
                fi = if shorter { i } else { fi };
            }
            (self.alo[k], self.ahi[k]) = (alo, ahi);
            self.observed[k] |= observed;
            if pi != usize::MAX {
                (self.px[k], self.py[k], self.r[k]) = (beam_cos[pi] * pr, beam_sin[pi] * pr, pr);
            }
            if fi != usize::MAX {
                let (x, y) =
                    if ranges[fi] > hi { (clear_x[fi], clear_y[fi]) } else { (beam_cos[fi] * fr, beam_sin[fi] * fr) };
                (self.fx[k], self.fy[k], self.fr[k], self.fpend[k]) = (x, y, fr, true);
            }
            start = end;
        }
        ScanStats { valid_beams, invalid_beams: m as u32 - valid_beams }
    }

    /// An obstacle point at (`x`, `y`), `range` from the origin, unless bin `k` has a nearer one.
    #[inline]
    fn mark_point(&mut self, k: usize, x: f64, y: f64, range: f64) {
        if range < self.r[k] {
            self.px[k] = x;
            self.py[k] = y;
            self.r[k] = range;
        }
    }

    /// A free-space boundary at `range` along `bearing`.
    #[inline]
    fn mark_free_boundary(&mut self, k: usize, range: f64, bearing: f64) {
        if range < self.fr[k] {
            self.fr[k] = range;
            self.fa[k] = bearing;
            self.fpend[k] = false;
        }
    }

    /// A free-space boundary at the beam's point (`x`, `y`), `range` from the origin. Its
    /// bearing is left to [`Egocircle::resolve_free_bearings`]: most beams of a bin are not its
    /// nearest, and the bearing's atan2 is the dearest part of binning a beam.
    #[inline]
    fn mark_free_boundary_at(&mut self, k: usize, range: f64, x: f64, y: f64) {
        if range < self.fr[k] {
            self.fr[k] = range;
            self.fx[k] = x;
            self.fy[k] = y;
            self.fpend[k] = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use core::f64::consts::PI;

    use super::*;
    use crate::geometry::V2;
    use crate::perception::test_scans::full_scan;
    use proptest::prelude::*;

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
    fn a_lidar_coarser_than_the_egocircle_covers_the_bins_between_its_beams() {
        let mut e = Egocircle::new(512, 3.0);
        // Four bins per beam, a wall 2 m away all round (the bins between the last beam and
        // the first, across the scan's seam, are not covered).
        e.update(&Pose::default(), Some(&full_scan(128, 5.0, |_| 2.0)), 0.0);
        for i in 0..=508 {
            assert!((e.range(i) - 2.0).abs() < 1e-4, "bin {i}: {}", e.range(i));
        }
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
    fn the_free_region_carried_by_a_step_is_what_the_old_one_holds_from_the_new_position() {
        // Inside a ring of radius 2 m, seen all round, the robot steps 0.1 m ahead (no scan):
        // along every bearing the ring is where the known free space ends.
        let mut e = Egocircle::new(512, 3.0);
        e.set_self_radius(0.2, 0.0);
        e.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| 2.0)), 0.0);
        e.update(&Pose::new(0.1, 0.0, 0.3), None, 0.0);
        for k in 0..512 {
            let a = e.angle(k as isize) + 0.3;
            // Distance from (0.1, 0) along bearing a (old frame) to the circle of radius 2.
            let (c, s) = (a.cos(), a.sin());
            let b = 0.1 * c;
            let want = -b + (b * b + 4.0 - 0.01).sqrt();
            let got = e.known_free(k as isize);
            assert!((got - want).abs() < 0.02, "bin {k}: known free {got}, ring at {want} ({s})");
        }
    }

    #[test]
    fn turning_on_the_spot_with_a_narrow_lidar_leaves_the_whole_circle_known_free() {
        // Inside a ring of radius 2 m, a 60-degree lidar turning 10 degrees per scan.
        let mut e = Egocircle::new(512, 3.0);
        e.set_self_radius(0.2, 0.0);
        let mut scan = full_scan(640, 5.0, |_| 2.0);
        scan.angle_min = -(30f32.to_radians());
        scan.angle_increment = 60f32.to_radians() / 639.0;
        e.update(&Pose::default(), Some(&scan), 0.0);
        for _ in 0..36 {
            e.update(&Pose::new(0.0, 0.0, 10f64.to_radians()), Some(&scan), 0.0);
        }
        for k in 0..512 {
            let got = e.known_free(k as isize);
            assert!((got - 2.0).abs() < 0.01, "bin {k}: known free {got}");
        }
    }

    #[test]
    fn the_hidden_side_of_a_post_driven_past_is_not_known_free() {
        // A square post 0.2 m wide, 1 m ahead, seen from the front by a 90-degree lidar; then
        // the robot slides 1.4 m to the right without looking (a holonomic base).
        let mut e = Egocircle::new(512, 3.0);
        e.set_self_radius(0.2, 0.0);
        let mut scan = full_scan(960, 5.0, |_| f32::INFINITY);
        scan.angle_min = -(45f32.to_radians());
        scan.angle_increment = 90f32.to_radians() / 959.0;
        for (i, r) in scan.ranges.iter_mut().take(960).enumerate() {
            let a = scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
            // The post's front face: x = 1, |y| <= 0.1.
            *r = if a.tan().abs() <= 0.1 { (1.0 / a.cos()) as f32 } else { f32::INFINITY };
        }
        e.update(&Pose::default(), Some(&scan), 0.0);
        for _ in 0..28 {
            e.update(&Pose::new(0.0, -0.05, 0.0), None, 0.0);
        }
        // The robot is at (0, -1.4) of the first frame; the post's right side, x in [1, 1.2] at
        // y = -0.1 of that frame, is never seen: the bearing to its far corner must not be
        // known free as far as the corner.
        let corner = V2::new(1.2, 1.3);
        let k = e.index_of(corner.y.atan2(corner.x)) as isize;
        assert!(e.known_free(k) < corner.norm() - 0.05, "known free {} past the hidden corner", e.known_free(k));
        // What the robot's body swept is known free: back along the slide, and on into the
        // space the first scan saw.
        let back = e.index_of(PI / 2.0) as isize;
        assert!(e.known_free(back) > 1.5, "known free back along the slide {}", e.known_free(back));
        // Ahead of the new position lies space the first scan's cone never covered (|y| > x of
        // the first frame up to x = 1.4): not known beyond the body.
        let ahead = e.index_of(0.0) as isize;
        assert!(e.known_free(ahead) < 0.5, "ahead known free {}", e.known_free(ahead));
    }

    #[test]
    fn the_field_of_view_of_the_last_valid_scan_is_kept() {
        let mut e = Egocircle::new(512, 3.0);
        assert_eq!(e.view().1, PI, "all round before any scan");
        let mut scan = narrow_scan_of_wall(&Pose::default(), V2::new(1.0, -0.25), V2::new(1.0, 0.25));
        scan.mount_yaw = 0.5;
        e.update(&Pose::default(), Some(&scan), 0.0);
        let (centre, half) = e.view();
        assert!((centre - 0.5).abs() < 1e-6 && (half - 30f64.to_radians()).abs() < 1e-3, "{centre} {half}");
        // A malformed scan changes nothing; a scan all round gives pi.
        let mut bad = scan;
        bad.beam_count = 0;
        e.update(&Pose::default(), Some(&bad), 0.0);
        assert_eq!(e.view(), (centre, half));
        e.update(&Pose::default(), Some(&full_scan(3840, 5.0, |_| 2.0)), 0.0);
        assert!(e.view().1 > PI - 1e-3, "{:?}", e.view());
    }

    /// A 60-degree scan of 640 beams from `pose` (world frame) of the wall segment `a`-`b`.
    fn narrow_scan_of_wall(pose: &Pose, a: V2, b: V2) -> LaserScan {
        let mut scan = full_scan(640, 5.0, |_| f32::INFINITY);
        scan.angle_min = -(30f32.to_radians());
        scan.angle_increment = 60f32.to_radians() / 639.0;
        let e = b - a;
        for (i, r) in scan.ranges.iter_mut().take(640).enumerate() {
            let ang = pose.yaw + scan.angle_min as f64 + i as f64 * scan.angle_increment as f64;
            let d = V2::new(ang.cos(), ang.sin());
            let den = d.x * e.y - d.y * e.x;
            let w = a - pose.pos();
            let t = (w.x * e.y - w.y * e.x) / den;
            let u = (w.x * d.y - w.y * d.x) / den;
            *r = if den.abs() > 1e-12 && t > 0.0 && (0.0..=1.0).contains(&u) { t as f32 } else { f32::INFINITY };
        }
        scan
    }

    #[test]
    fn a_surface_leaving_a_narrow_field_of_view_slowly_is_remembered() {
        // A wall face ahead on the left, passed at 0.2 m/s with 20 updates a second (1 cm per
        // update): the points of the face drift out of the field of view by far less than a
        // bin per update. Replacing a whole bin at the field of view's edge with each scan
        // erased every one of them as it left.
        let (a, b) = (V2::new(1.0, -0.25), V2::new(1.0, 0.25));
        let yaw = -1.0f64;
        // From here the whole face is within 3 degrees of the heading.
        let start = V2::new(-0.4, 2.2);
        let heading = V2::new((-1.1f64).cos(), (-1.1f64).sin());
        let mut e = Egocircle::new(512, 3.0);
        let mut last = Pose::new(start.x, start.y, yaw);
        for step in 0..=240 {
            let p = start + heading * (0.01 * step as f64);
            let pose = Pose::new(p.x, p.y, yaw);
            e.update(&last.relative(&pose), Some(&narrow_scan_of_wall(&pose, a, b)), 0.0);
            last = pose;
        }
        // Every point is on the face, and the face is remembered beyond the left edge of the
        // field of view out to its far end (82 degrees off the heading now).
        let far_end = {
            let q = last.inverse().apply(b);
            q.y.atan2(q.x)
        };
        assert!(far_end > 80f64.to_radians(), "the far end at {far_end} rad");
        let (mut outside, mut widest) = (0, 0.0f64);
        for k in 0..512 {
            if let Some(q) = e.point(k) {
                let w = last.apply(q);
                assert!((w.x - 1.0).abs() < 1e-6 && w.y.abs() <= 0.25 + 1e-6, "a point off the face: {w:?}");
                let bearing = q.y.atan2(q.x);
                if bearing > 31f64.to_radians() {
                    outside += 1;
                    widest = widest.max(bearing);
                }
            }
        }
        assert!(outside >= 20, "{outside} points beyond the field of view");
        assert!(widest > far_end - 3f64.to_radians(), "remembered out to {widest} rad, the face to {far_end}");
    }

    #[test]
    fn the_sensor_mount_offset_is_applied() {
        let mut e = Egocircle::new(360, 3.0);
        let mut scan = full_scan(360, 5.0, |a| if a.abs() < 0.01 { 1.0 } else { f32::INFINITY });
        scan.mount_x = 0.5;
        e.update(&Pose::default(), Some(&scan), 0.0);
        assert!((e.range(e.index_of(0.0) as isize) - 1.5).abs() < 1e-4);
    }

    /// A scan of `ranges` over `fov` \[rad\] centred ahead of a sensor turned by `mount_yaw`, with
    /// the range limits 0.05 m and 10 m.
    fn scan_of(ranges: &[f32], fov: f32, mount_yaw: f32) -> LaserScan {
        let mut s = LaserScan {
            angle_min: -fov / 2.0,
            angle_increment: fov / ranges.len() as f32,
            range_min: 0.05,
            range_max: 10.0,
            beam_count: ranges.len() as u32,
            mount_yaw,
            ..LaserScan::EMPTY
        };
        s.ranges[..ranges.len()].copy_from_slice(ranges);
        s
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
            let s = scan_of(&ranges[..beams], fov, 0.0);
            let st = e.update(&Pose::new(0.1, 0.0, 0.05), Some(&s), 0.2);
            prop_assert_eq!(st.valid_beams + st.invalid_beams, beams as u32);
            for k in 0..bins as isize {
                prop_assert!(e.range(k).is_finite() && e.range(k) > 0.0 && e.range(k) <= 3.0);
                prop_assert!(e.inflated_range(k).is_finite());
            }
        }

        /// Binning at the base origin run by run gives what the general loop gives, bit for bit:
        /// every reading (returns, too close, no return, nothing said), one beam per bin or
        /// several, equally near returns in one bin, and a scan whose ends share a bin.
        #[test]
        fn binning_by_runs_is_the_general_loop(
            beams in 2usize..1200,
            fov in 0.2f32..6.4,
            ranges in proptest::collection::vec(prop_oneof![
                Just(f32::NAN), Just(f32::INFINITY), Just(f32::NEG_INFINITY), Just(0.01f32), Just(12.0f32),
                Just(1.5f32), -1.0f32..11.0
            ], 1200),
            bins in prop_oneof![Just(512usize), 16usize..700],
            mount_yaw in -0.5f32..0.5,
        ) {
            let s = scan_of(&ranges[..beams], fov, mount_yaw);
            let (mut a, mut b) = (Egocircle::new(bins, 3.0), Egocircle::new(bins, 3.0));
            let sa = a.ingest_scan_with(&s, true);
            let sb = b.ingest_scan_with(&s, false);
            // Only a lidar at least as fine as the egocircle is binned by runs.
            prop_assume!(!a.beams.skips_bins);
            prop_assert_eq!(sa, sb);
            let bits = |e: &Egocircle| {
                let f = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                (
                    [f(&e.scan_px), f(&e.scan_py), f(&e.scan_r), f(&e.scan_fr), f(&e.scan_fa)],
                    [f(&e.scan_alo), f(&e.scan_ahi)],
                    e.observed.clone(),
                )
            };
            let (ba, bb) = (bits(&a), bits(&b));
            prop_assert_eq!(&ba.0, &bb.0);
            // The covered bearings decide comparisons only, where -0.0 and 0.0 are one.
            let same = |x: &[u64], y: &[u64]| x.iter().zip(y).all(|(&p, &q)| f64::from_bits(p) == f64::from_bits(q));
            prop_assert!(same(&ba.1[0], &bb.1[0]) && same(&ba.1[1], &bb.1[1]));
            prop_assert_eq!(&ba.2, &bb.2);
        }

        /// Where `sure_less` answers, it gives the comparison of the norms themselves: of a
        /// range times a unit vector (the free boundary) against a point's, and of either against
        /// a radius, down to ties within a few units in the last place.
        #[test]
        fn a_sure_comparison_of_squares_is_the_comparison_of_the_norms(
            range in 1e-3f64..10.0,
            bearing in -PI..PI,
            x in -10.0f64..10.0,
            y in -10.0f64..10.0,
            ulps in -8i64..8,
        ) {
            let (s, c) = bearing.sin_cos();
            let (bx, by) = (c * range, s * range);
            // A point at the boundary's own norm, give or take a few units in the last place:
            // the ties the squares cannot decide.
            let near = f64::from_bits((hypot(bx, by).to_bits() as i64 + ulps) as u64);
            for (px, py) in [(x, y), (bx * near / range, by * near / range)] {
                let p2 = px * px + py * py;
                let apart = (hypot(px, py) - range).abs() > 1e-9 * range;
                prop_assert!(!apart || sure_less(p2, range * range).is_some(), "undecided");
                if let Some(less) = sure_less(p2, range * range) {
                    prop_assert_eq!(less, hypot(px, py) < hypot(bx, by));
                }
                if let Some(less) = sure_less(range * range, p2) {
                    prop_assert_eq!(less, hypot(bx, by) < hypot(px, py));
                }
                let radius = near;
                if let Some(less) = sure_less(p2, radius * radius) {
                    prop_assert_eq!(less, hypot(px, py) < radius);
                }
            }
        }
    }
}
