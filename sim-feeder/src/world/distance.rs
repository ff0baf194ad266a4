//! The Euclidean distance transform of the grid, and the clearance and collision queries of the
//! footprint that it bounds from below.

use interfaces::geometry::{Footprint, point_box_distance};
use interfaces::msg::Pose2D;

use super::World;

impl World {
    /// Lower bound \[m\] of the distance from point (x, y) to any occupied cell (infinite when the
    /// map has none).
    pub fn obstacle_distance_lower_bound(&self, x: f64, y: f64) -> f64 {
        let (ix, iy) = self.map.cell_of(x, y);
        if ix >= 0 && iy >= 0 && ix < self.width && iy < self.height {
            // Centres: |p - q| >= d_c - h for the nearest occupied centre q, and a cell's points
            // lie within h (half the cell diagonal) of its centre.
            let d = self.edt[(iy * self.width + ix) as usize] as f64 * self.res;
            (d - self.res * std::f64::consts::SQRT_2).max(0.0)
        } else if !self.has_obstacles {
            f64::INFINITY
        } else {
            let (x0, y0, x1, y1) = self.bounds();
            point_box_distance(x, y, x0, y0, x1, y1)
        }
    }

    /// Upper bound [m] of the distance from point (x, y) to the nearest occupied cell.
    fn obstacle_distance_upper_bound(&self, x: f64, y: f64) -> f64 {
        let (ix, iy) = self.map.cell_of(x, y);
        let (cx, cy) = (ix.clamp(0, self.width - 1), iy.clamp(0, self.height - 1));
        let d = self.edt[(cy * self.width + cx) as usize] as f64 * self.res;
        if d.is_infinite() {
            return d;
        }
        let (ccx, ccy) = self.map.cell_center(cx, cy);
        d + (x - ccx).hypot(y - ccy)
    }

    /// Clearance \[m\] of the footprint at `pose`: the distance to the nearest occupied cell, 0 in
    /// contact. Exact when below `cap`; returns `cap` when the clearance is at least `cap` (pass
    /// `f64::INFINITY` for the exact value at any distance).
    pub fn clearance(&self, fp: &Footprint, pose: &Pose2D, cap: f64) -> f64 {
        let radius = fp.circumscribed_radius();
        if self.obstacle_distance_lower_bound(pose.x, pose.y) - radius >= cap {
            return cap;
        }
        // The centre lies inside the footprint, so the centre's distance bounds the clearance.
        let ub = self.obstacle_distance_upper_bound(pose.x, pose.y);
        if ub.is_infinite() {
            return cap;
        }
        let limit = cap.min(ub + 1e-9);
        let best = self.nearest_in_reach(fp, pose, radius + limit, limit);
        best.min(cap)
    }

    /// True when the footprint at `pose` touches or overlaps an occupied cell.
    pub fn collides(&self, fp: &Footprint, pose: &Pose2D) -> bool {
        let radius = fp.circumscribed_radius();
        if self.obstacle_distance_lower_bound(pose.x, pose.y) > radius {
            return false;
        }
        self.contact_in_reach(fp, pose, radius)
    }

    /// Smallest footprint distance over the occupied cells within `reach` of the centre, or
    /// `best` if none is closer; returns at the first contact.
    fn nearest_in_reach(&self, fp: &Footprint, pose: &Pose2D, reach: f64, mut best: f64) -> f64 {
        self.scan_reach(fp, pose, reach, |d| {
            best = best.min(d);
            d == 0.0
        });
        best
    }

    /// True if an occupied cell within `reach` of the centre touches the footprint.
    fn contact_in_reach(&self, fp: &Footprint, pose: &Pose2D, reach: f64) -> bool {
        let mut contact = false;
        self.scan_reach(fp, pose, reach, |d| {
            contact = d == 0.0;
            contact
        });
        contact
    }

    /// Calls `visit` with the footprint distance of every occupied cell within `reach` of the
    /// centre until it returns true.
    fn scan_reach(&self, fp: &Footprint, pose: &Pose2D, reach: f64, mut visit: impl FnMut(f64) -> bool) {
        let (ix0, iy0) = self.map.cell_of(pose.x - reach, pose.y - reach);
        let (ix1, iy1) = self.map.cell_of(pose.x + reach, pose.y + reach);
        let (ix0, iy0) = (ix0.max(0), iy0.max(0));
        let (ix1, iy1) = (ix1.min(self.width - 1), iy1.min(self.height - 1));
        if ix0 > ix1 {
            return;
        }
        for iy in iy0..=iy1 {
            let row = &self.occ[(iy * self.width) as usize..((iy + 1) * self.width) as usize];
            let y0 = self.origin_y + iy as f64 * self.res;
            // Mostly free cells: a run of them is passed over with one vectorised test.
            for (run, cells) in row[ix0 as usize..=ix1 as usize].chunks(FREE_RUN).enumerate() {
                if cells.iter().fold(0, |acc, &c| acc | c) == 0 {
                    continue;
                }
                for (j, &c) in cells.iter().enumerate() {
                    if c == 0 {
                        continue;
                    }
                    let ix = ix0 + (run * FREE_RUN + j) as i64;
                    let x0 = self.origin_x + ix as f64 * self.res;
                    if visit(fp.distance_to_box(pose, x0, y0, x0 + self.res, y0 + self.res)) {
                        return;
                    }
                }
            }
        }
    }
}

/// Cells tested at once for being all free by [`World::scan_reach`].
const FREE_RUN: usize = 32;

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher): distance from each cell
/// centre to the nearest occupied cell centre, in cells.
pub(super) fn distance_transform(occ: &[u8], width: usize, height: usize) -> Vec<f32> {
    const FAR: f64 = 1.0e20;
    let mut sq = vec![FAR; width * height];
    for (s, &o) in sq.iter_mut().zip(occ) {
        if o != 0 {
            *s = 0.0;
        }
    }
    let n = width.max(height);
    let mut f = vec![0.0f64; n];
    let mut d = vec![0.0f64; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    for x in 0..width {
        for y in 0..height {
            f[y] = sq[y * width + x];
        }
        transform_1d(&f[..height], &mut d[..height], &mut v, &mut z);
        for y in 0..height {
            sq[y * width + x] = d[y];
        }
    }
    for y in 0..height {
        f[..width].copy_from_slice(&sq[y * width..(y + 1) * width]);
        transform_1d(&f[..width], &mut d[..width], &mut v, &mut z);
        sq[y * width..(y + 1) * width].copy_from_slice(&d[..width]);
    }
    sq.iter().map(|&s| if s >= FAR * 0.5 { f32::INFINITY } else { s.sqrt() as f32 }).collect()
}

/// One-dimensional squared distance transform: d[q] = min_p (q - p)^2 + f[p] (lower envelope of
/// parabolas).
fn transform_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        // z[0] is -inf, so the loop always stops at k = 0 at the latest.
        let mut s = (fq - (f[v[k]] + (v[k] * v[k]) as f64)) / (2.0 * (q - v[k]) as f64);
        while s <= z[k] {
            k -= 1;
            s = (fq - (f[v[k]] + (v[k] * v[k]) as f64)) / (2.0 * (q - v[k]) as f64);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    let mut k = 0usize;
    for (q, out) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let diff = q as f64 - p as f64;
        *out = diff * diff + f[p];
    }
}
