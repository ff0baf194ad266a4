//! The cell-by-cell ray traversal (Amanatides & Woo) and its accelerations: jumps by the
//! distance transform and across empty blocks, and bundles of neighbouring rays that jump
//! together. Every acceleration lands on the state the plain traversal reaches.

use super::{BLOCK_SHIFT, World};

/// A ray jumps by the distance transform from cells at least this far [cells] from an obstacle
/// (closer, single cell steps are cheaper).
const MIN_JUMP_CLEARANCE: u8 = 4;
/// Rays of a lidar scan are cast in bundles of at most this many neighbours.
const FAN_BUNDLE: usize = 64;
/// A bundle splits when it cannot advance at least this far [cells] at once.
const MIN_BUNDLE_JUMP: f64 = 1.0;
/// The jump is the centre-to-centre distance less a cell diagonal (the ray point and the obstacle
/// may sit anywhere in their cells), less a margin for rounding [cells].
const JUMP_MARGIN: f64 = std::f64::consts::SQRT_2 + 1e-6;

impl World {
    /// Distance \[m\] along the ray from (`ox`, `oy`) in the unit direction (`dx`, `dy`) to the
    /// first occupied cell, if it lies within `max_range`; `f64::INFINITY` otherwise. A ray that
    /// starts in an occupied cell returns 0.
    pub fn cast(&self, ox: f64, oy: f64, dx: f64, dy: f64, max_range: f64) -> f64 {
        self.traverse::<true>(ox, oy, dx, dy, max_range, 0.0)
    }

    /// [`World::cast`] for a fan of rays from one origin, `dirs` being unit directions, best in
    /// angular order (a lidar scan: neighbours are bundled); writes each ray's distance to `out`. Neighbouring
    /// rays share their jumps through free space as a bundle: where the distance transform
    /// proves a cone around the bundle free, every ray of it is advanced at once; a bundle that
    /// comes close to an obstacle splits in two. Results are bit-identical to casting each ray
    /// alone.
    pub fn cast_fan(&self, ox: f64, oy: f64, dirs: &[(f64, f64)], max_range: f64, out: &mut [f64]) {
        let n = dirs.len().min(out.len());
        let inv_res = 1.0 / self.res;
        let (u0, v0) = ((ox - self.origin_x) * inv_res, (oy - self.origin_y) * inv_res);
        let t_max = max_range * inv_res;
        if !t_max.is_finite() {
            // The bundles' cone tests need a finite horizon; such a range is a caller's mistake
            // (configurations are validated), cast ray by ray.
            for (&(dx, dy), o) in dirs[..n].iter().zip(&mut out[..n]) {
                *o = self.cast_plain(ox, oy, dx, dy, max_range);
            }
            return;
        }
        let mut lo = 0;
        while lo < n {
            let hi = (lo + FAN_BUNDLE).min(n);
            self.bundle(ox, oy, u0, v0, &dirs[lo..hi], t_max, max_range, 0.0, &mut out[lo..hi]);
            lo = hi;
        }
    }

    /// Advances the bundle `dirs` from `t0` [cells], up to which all its rays are known to cross
    /// only free cells, then splits it or casts its single ray.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn bundle(
        &self,
        ox: f64,
        oy: f64,
        u0: f64,
        v0: f64,
        dirs: &[(f64, f64)],
        t_max: f64,
        max_range: f64,
        t0: f64,
        out: &mut [f64],
    ) {
        if dirs.len() == 1 {
            out[0] = self.traverse::<true>(ox, oy, dirs[0].0, dirs[0].1, max_range, t0);
            return;
        }
        let (a, b) = (dirs[0], dirs[dirs.len() - 1]);
        let (sx, sy) = (a.0 + b.0, a.1 + b.1);
        // (sqrt rather than hypot: this runs per beam and level, and hypot is slow.)
        let norm = (sx * sx + sy * sy).sqrt();
        let mut t = t0;
        if norm > 1e-3 && norm.is_finite() {
            let c = (sx / norm, sy / norm);
            // No ray of the bundle is farther than `k` (chord length) from the central direction,
            // so at parameter t every ray point is within k t of the central ray's point.
            let k2 = dirs.iter().map(|d| (d.0 - c.0) * (d.0 - c.0) + (d.1 - c.1) * (d.1 - c.1)).fold(0.0, f64::max);
            let k = k2.sqrt() + 1e-12;
            // A wide bundle would hardly advance: split it at once.
            if k < 0.5 {
                loop {
                    if t > t_max {
                        out.fill(f64::INFINITY);
                        return;
                    }
                    let r = self.free_radius(u0 + t * c.0, v0 + t * c.1);
                    // Free within r of the central point at t: a ray point at t' is within
                    // (t' - t) + k t' of it, so all rays are free before (r + t) / (1 + k).
                    let next = (r + t) / (1.0 + k);
                    if next - t < MIN_BUNDLE_JUMP {
                        break;
                    }
                    t = next;
                }
            }
        }
        let mid = dirs.len() / 2;
        let (left, right) = out.split_at_mut(mid);
        self.bundle(ox, oy, u0, v0, &dirs[..mid], t_max, max_range, t, left);
        self.bundle(ox, oy, u0, v0, &dirs[mid..], t_max, max_range, t, right);
    }

    /// Lower bound [cells] of the distance from grid point (u, v) to any occupied cell, less the
    /// rounding margin (may be negative).
    #[inline]
    fn free_radius(&self, u: f64, v: f64) -> f64 {
        if !(u.is_finite() && v.is_finite()) {
            return 0.0;
        }
        let (ix, iy) = (floor_i64(u), floor_i64(v));
        if ix >= 0 && iy >= 0 && ix < self.width && iy < self.height {
            self.ray_grid[(iy * self.width + ix) as usize] as f64 - JUMP_MARGIN
        } else {
            // Every obstacle lies inside the map.
            let dx = (-u).max(u - self.width as f64).max(0.0);
            let dy = (-v).max(v - self.height as f64).max(0.0);
            dx.hypot(dy) - 1e-6
        }
    }

    /// [`World::cast`] without the block grid: the plain cell-by-cell traversal, slower and with
    /// bit-identical results (the reference the tests and the benchmark compare against).
    pub fn cast_plain(&self, ox: f64, oy: f64, dx: f64, dy: f64, max_range: f64) -> f64 {
        self.traverse::<false>(ox, oy, dx, dy, max_range, 0.0)
    }

    /// The traversal, starting at the state it has at `t_start` [cells] (all crossings earlier
    /// than it taken), for rays known to cross only free cells before then.
    fn traverse<const SKIP: bool>(&self, ox: f64, oy: f64, dx: f64, dy: f64, max_range: f64, t_start: f64) -> f64 {
        const NONE: f64 = f64::INFINITY;
        let inv_res = 1.0 / self.res;
        // Grid units: one cell is 1, so t counts cells along the ray.
        let u0 = (ox - self.origin_x) * inv_res;
        let v0 = (oy - self.origin_y) * inv_res;
        let t_max = max_range * inv_res;
        let far = 1.0e9;
        if !(u0.abs() < far && v0.abs() < far && dx.is_finite() && dy.is_finite() && t_max >= 0.0) {
            return NONE;
        }
        if dx == 0.0 && dy == 0.0 {
            return NONE;
        }
        let (sx, inv_dx) = step_of(dx);
        let (sy, inv_dy) = step_of(dy);
        // Time at which the ray leaves column ix / row iy, computed from the index alone (never
        // accumulated) so that a jump over a block lands on exactly the traversal's state.
        let tx = |ix: i64| -> f64 {
            match sx {
                1 => ((ix + 1) as f64 - u0) * inv_dx,
                -1 => (ix as f64 - u0) * inv_dx,
                _ => NONE,
            }
        };
        let ty = |iy: i64| -> f64 {
            match sy {
                1 => ((iy + 1) as f64 - v0) * inv_dy,
                -1 => (iy as f64 - v0) * inv_dy,
                _ => NONE,
            }
        };
        let (w, h) = (self.width, self.height);
        let mut ix = floor_i64(u0);
        let mut iy = floor_i64(v0);
        let mut t_enter = 0.0f64;
        if t_start > 0.0 {
            if t_start > t_max {
                return NONE;
            }
            let nx = first_at_or_after(ix, sx, u0 + t_start * dx, |c| tx(c) >= t_start);
            let ny = first_at_or_after(iy, sy, v0 + t_start * dy, |r| ty(r) >= t_start);
            if nx != ix {
                t_enter = tx(nx - sx);
            }
            if ny != iy {
                t_enter = t_enter.max(ty(ny - sy));
            }
            (ix, iy) = (nx, ny);
        }
        loop {
            let inside = ix >= 0 && iy >= 0 && ix < w && iy < h;
            let clear = if inside { self.ray_grid[(iy * w + ix) as usize] } else { 0 };
            if inside {
                if clear == 0 {
                    return t_enter * self.res;
                }
            } else if (ix < 0 && sx <= 0) || (ix >= w && sx >= 0) || (iy < 0 && sy <= 0) || (iy >= h && sy >= 0) {
                // Outside the map and not heading back in.
                return NONE;
            }
            if SKIP {
                if clear >= MIN_JUMP_CLEARANCE {
                    let jump = clear as f64 - JUMP_MARGIN;
                    // No occupied cell lies within `jump` cells of the ray point at t_enter, so
                    // every cell entered before t_enter + jump is free: move to the traversal's
                    // state at that time (all crossings earlier than it taken).
                    let target = t_enter + jump;
                    if target > t_max {
                        return NONE;
                    }
                    let nx = first_at_or_after(ix, sx, u0 + target * dx, |c| tx(c) >= target);
                    let ny = first_at_or_after(iy, sy, v0 + target * dy, |r| ty(r) >= target);
                    if nx != ix {
                        t_enter = t_enter.max(tx(nx - sx));
                    }
                    if ny != iy {
                        t_enter = t_enter.max(ty(ny - sy));
                    }
                    (ix, iy) = (nx, ny);
                    continue;
                }
                let (bx, by) = (ix >> BLOCK_SHIFT, iy >> BLOCK_SHIFT);
                if self.block_empty(bx, by) {
                    let x_last = if sx > 0 { ((bx + 1) << BLOCK_SHIFT) - 1 } else { bx << BLOCK_SHIFT };
                    let y_last = if sy > 0 { ((by + 1) << BLOCK_SHIFT) - 1 } else { by << BLOCK_SHIFT };
                    let (tx_b, ty_b) = (tx(x_last), ty(y_last));
                    // The traversal leaves through the x face exactly when it steps x out of the
                    // last column before it steps y out of the last row (same tie rule as below).
                    if tx_b < ty_b {
                        t_enter = tx_b;
                        if t_enter > t_max {
                            return NONE;
                        }
                        iy = first_index(iy, y_last, sy, v0 + tx_b * dy, |r| ty(r) > tx_b);
                        ix = x_last + sx;
                    } else {
                        t_enter = ty_b;
                        if t_enter > t_max {
                            return NONE;
                        }
                        ix = first_index(ix, x_last, sx, u0 + ty_b * dx, |c| tx(c) >= ty_b);
                        iy = y_last + sy;
                    }
                    continue;
                }
            }
            let (a, b) = (tx(ix), ty(iy));
            if a < b {
                t_enter = a;
                ix += sx;
            } else {
                t_enter = b;
                iy += sy;
            }
            if t_enter > t_max {
                return NONE;
            }
        }
    }
}

/// `x.floor() as i64` without the library call that `floor` becomes on baseline x86-64 (no
/// SSE4.1); exact for |x| < 2^53, saturating like `as` beyond.
#[inline]
pub(super) fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i.saturating_sub(1) } else { i }
}

/// Direction of travel along one axis, and the inverse of the direction component.
#[inline]
pub(super) fn step_of(d: f64) -> (i64, f64) {
    if d > 0.0 {
        (1, 1.0 / d)
    } else if d < 0.0 {
        (-1, 1.0 / d)
    } else {
        (0, 0.0)
    }
}

/// First index from `from` towards `last` (inclusive, stepping `step`) for which the monotone
/// predicate `pred` holds; one exists by construction. `estimate` is the coordinate where the
/// answer is expected, so the search usually takes a step or two.
#[inline]
pub(super) fn first_index(from: i64, last: i64, step: i64, estimate: f64, pred: impl Fn(i64) -> bool) -> i64 {
    if step == 0 {
        return from;
    }
    let (lo, hi) = if step > 0 { (from, last) } else { (last, from) };
    let mut i = if estimate.is_finite() { floor_i64(estimate).clamp(lo, hi) } else { from };
    while !pred(i) && i != last {
        i += step;
    }
    while i != from && pred(i - step) {
        i -= step;
    }
    i
}

/// First index from `from` onwards (stepping `step`) for which the monotone predicate holds; it
/// holds eventually. `estimate` is where the answer is expected.
#[inline]
pub(super) fn first_at_or_after(from: i64, step: i64, estimate: f64, pred: impl Fn(i64) -> bool) -> i64 {
    if step == 0 {
        return from;
    }
    let e = if estimate.is_finite() { floor_i64(estimate) } else { from };
    let mut i = if (e - from) * step < 0 { from } else { e };
    while !pred(i) {
        i += step;
    }
    while i != from && pred(i - step) {
        i -= step;
    }
    i
}
