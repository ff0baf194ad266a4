//! The simulated world: an occupancy grid from a map_server map, with exact ray casting and exact
//! footprint-versus-cell geometry.
//!
//! Only occupied cells are obstacles; free, unknown and out-of-map space is empty (a lidar sees
//! nothing there and the robot may drive through it).
//!
//! Ray casting is an exact cell-by-cell traversal (Amanatides & Woo). It is accelerated without
//! changing any result: where the distance transform says the nearest obstacle is far, the ray
//! jumps that far, and a ray in an empty block of `2^BLOCK_SHIFT` cells (or outside the map) jumps
//! to where it leaves the block. A jump lands exactly on the state the cell-by-cell traversal
//! reaches, because crossing times are computed from the cell index alone, never accumulated.
//! Clearance queries are bounded from below by a Euclidean distance transform and refined
//! exactly over the few cells that can matter.

use std::path::Path;

use interfaces::map::{OCCUPIED, OccupancyMap};
use interfaces::msg::Pose2D;

use crate::error::SimError;

/// log2 of the block size of the acceleration grid [cells].
pub const BLOCK_SHIFT: u32 = 3;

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
fn point_box_distance(px: f64, py: f64, x0: f64, y0: f64, x1: f64, y1: f64) -> f64 {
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

/// An occupancy grid prepared for simulation.
#[derive(Debug, Clone)]
pub struct World {
    map: OccupancyMap,
    width: i64,
    height: i64,
    res: f64,
    origin_x: f64,
    origin_y: f64,
    /// 1 for occupied cells, row-major, row 0 at the bottom.
    occ: Vec<u8>,
    blocks_w: i64,
    blocks_h: i64,
    /// 1 for blocks holding at least one occupied cell.
    blocks: Vec<u8>,
    /// Distance from each cell centre to the nearest occupied cell centre [cells]; infinite in a
    /// map without obstacles.
    edt: Vec<f32>,
    /// What the ray caster reads, one byte per cell so a scan's cells stay in cache: the distance
    /// transform rounded down and capped at 255 cells (a lower bound); 0 exactly for occupied
    /// cells.
    ray_grid: Vec<u8>,
    has_obstacles: bool,
    /// The sweep caster's cells (see [`World::cast_scan`]), grouped by tiles of
    /// `2^EDGE_TILE_SHIFT` cells: tile `t` holds `edges[edge_start[t]..edge_start[t + 1]]`.
    edge_tiles_w: i64,
    edge_tiles_h: i64,
    edge_start: Vec<u32>,
    edges: Vec<EdgeCell>,
}

/// log2 of the tile size of the sweep caster's cell lists [cells].
const EDGE_TILE_SHIFT: u32 = 4;

/// An occupied cell with at least one 4-neighbour that is not occupied (or lies outside the map):
/// only such a cell can be the first occupied cell a ray enters, since the traversal enters every
/// cell from a 4-neighbour it crossed before.
#[derive(Debug, Clone, Copy)]
struct EdgeCell {
    ix: i32,
    iy: i32,
    /// Which neighbours are not occupied: `OPEN_LEFT` (ix - 1), `OPEN_RIGHT`, `OPEN_DOWN`
    /// (iy - 1), `OPEN_UP`.
    open: u8,
}

const OPEN_LEFT: u8 = 1;
const OPEN_RIGHT: u8 = 2;
const OPEN_DOWN: u8 = 4;
const OPEN_UP: u8 = 8;

/// Per-beam scratch of [`World::cast_scan`], kept by the caller so that a scan allocates nothing.
#[derive(Debug, Clone, Default)]
pub struct ScanScratch {
    inv_dx: Vec<f64>,
    inv_dy: Vec<f64>,
    best: Vec<f64>,
}

impl ScanScratch {
    /// Scratch for scans of up to `beams` beams without allocating.
    pub fn with_capacity(beams: usize) -> Self {
        Self { inv_dx: Vec::with_capacity(beams), inv_dy: Vec::with_capacity(beams), best: Vec::with_capacity(beams) }
    }
}

impl World {
    /// Loads a map_server map (YAML + PNG/PGM) as a world.
    pub fn load(yaml: &Path) -> Result<Self, SimError> {
        Ok(Self::from_map(OccupancyMap::load(yaml)?))
    }

    /// A world from a map already in memory.
    pub fn from_map(map: OccupancyMap) -> Self {
        let (width, height) = (map.width() as i64, map.height() as i64);
        let occ: Vec<u8> = map.cells().iter().map(|&c| u8::from(c == OCCUPIED)).collect();
        let blocks_w = (width + (1 << BLOCK_SHIFT) - 1) >> BLOCK_SHIFT;
        let blocks_h = (height + (1 << BLOCK_SHIFT) - 1) >> BLOCK_SHIFT;
        let mut blocks = vec![0u8; (blocks_w * blocks_h) as usize];
        for iy in 0..height {
            for ix in 0..width {
                if occ[(iy * width + ix) as usize] != 0 {
                    blocks[((iy >> BLOCK_SHIFT) * blocks_w + (ix >> BLOCK_SHIFT)) as usize] = 1;
                }
            }
        }
        let edt = distance_transform(&occ, width as usize, height as usize);
        let has_obstacles = occ.contains(&1);
        let ray_grid = edt.iter().map(|&d| if d.is_finite() { d.min(255.0).floor() as u8 } else { 255 }).collect();
        let (origin_x, origin_y) = map.origin();
        let res = map.resolution();
        let (edge_tiles_w, edge_tiles_h, edge_start, edges) = edge_cells(&occ, width, height);
        Self {
            map,
            width,
            height,
            res,
            origin_x,
            origin_y,
            occ,
            blocks_w,
            blocks_h,
            blocks,
            edt,
            ray_grid,
            has_obstacles,
            edge_tiles_w,
            edge_tiles_h,
            edge_start,
            edges,
        }
    }

    /// The underlying map.
    pub fn map(&self) -> &OccupancyMap {
        &self.map
    }

    /// Cell size [m].
    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// Lower-left and upper-right corners of the map [m].
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        (
            self.origin_x,
            self.origin_y,
            self.origin_x + self.width as f64 * self.res,
            self.origin_y + self.height as f64 * self.res,
        )
    }

    /// True if cell (ix, iy) is an obstacle (never outside the map).
    #[inline]
    pub fn is_occupied(&self, ix: i64, iy: i64) -> bool {
        ix >= 0 && iy >= 0 && ix < self.width && iy < self.height && self.occ[(iy * self.width + ix) as usize] != 0
    }

    /// True unless the block holds an occupied cell; blocks outside the map are empty.
    #[inline]
    fn block_empty(&self, bx: i64, by: i64) -> bool {
        bx < 0
            || by < 0
            || bx >= self.blocks_w
            || by >= self.blocks_h
            || self.blocks[(by * self.blocks_w + bx) as usize] == 0
    }

    /// Distance [m] along the ray from (`ox`, `oy`) in the unit direction (`dx`, `dy`) to the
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

    /// [`World::cast_fan`] split in two halves of whole bundles cast in parallel on rayon's pool:
    /// the same rays are cast the same way, so the results are identical.
    pub fn cast_fan_parallel(&self, ox: f64, oy: f64, dirs: &[(f64, f64)], max_range: f64, out: &mut [f64]) {
        let n = dirs.len().min(out.len());
        if n < 8 * FAN_BUNDLE {
            self.cast_fan(ox, oy, dirs, max_range, out);
            return;
        }
        let half = (n / 2).div_ceil(FAN_BUNDLE) * FAN_BUNDLE;
        let (d0, d1) = dirs[..n].split_at(half);
        let (o0, o1) = out[..n].split_at_mut(half);
        rayon::join(|| self.cast_fan(ox, oy, d0, max_range, o0), || self.cast_fan(ox, oy, d1, max_range, o1));
    }

    /// [`World::cast_fan`] for a lidar scan: `dirs[i]` is the unit direction at angle
    /// `angle0 + i * increment` (to well within 1e-6 rad; only used to find the beams that may
    /// reach a cell, the distances come from `dirs`). Results are bit-identical to
    /// [`World::cast_plain`] ray by ray.
    ///
    /// An angular sweep instead of one traversal per ray: every occupied cell with a free side
    /// towards the origin and within range is projected onto the beams whose angle falls in its
    /// angular extent, and each of those beams takes the time at which the traversal would enter
    /// the cell (the same expressions of the same crossing times), minimum over the cells. The
    /// cell-by-cell traversal visits cell (cx, cy) exactly when it crosses into column cx before
    /// it crosses out of row cy and into row cy no later than out of column cx (its tie rule:
    /// on equal crossing times it steps in y first), and it enters the cell at the later of the
    /// two crossings into it; it stops at the first occupied cell it visits, which is the one it
    /// enters first. So the minimum entry time over the visited occupied cells is its result.
    /// The cost grows with the obstacle boundary in range, not with the free space the rays cross.
    #[allow(clippy::too_many_arguments)]
    pub fn cast_scan(
        &self,
        ox: f64,
        oy: f64,
        angle0: f64,
        increment: f64,
        dirs: &[(f64, f64)],
        max_range: f64,
        scratch: &mut ScanScratch,
        out: &mut [f64],
    ) {
        let n = dirs.len().min(out.len());
        let out = &mut out[..n];
        if !self.has_obstacles {
            out.fill(f64::INFINITY);
            return;
        }
        let inv_res = 1.0 / self.res;
        let (u0, v0) = ((ox - self.origin_x) * inv_res, (oy - self.origin_y) * inv_res);
        let t_max = max_range * inv_res;
        let (ix0, iy0) = (floor_i64(u0), floor_i64(v0));
        let sane = u0.abs() < 1.0e9 && v0.abs() < 1.0e9 && (0.0..1.0e9).contains(&t_max);
        if !(sane && increment > 0.0 && increment.is_finite() && angle0.is_finite()) || self.is_occupied(ix0, iy0) {
            // Degenerate input, or a sensor inside an obstacle (every ray reads 0): the
            // traversal handles these.
            self.cast_fan(ox, oy, &dirs[..n], max_range, out);
            return;
        }
        let ScanScratch { inv_dx, inv_dy, best } = scratch;
        inv_dx.clear();
        inv_dy.clear();
        best.clear();
        for &(dx, dy) in &dirs[..n] {
            // As the traversal: a non-finite or zero direction hits nothing (both inverses 0
            // make every cell but the origin's unreachable below).
            let ok = dx.is_finite() && dy.is_finite() && !(dx == 0.0 && dy == 0.0);
            inv_dx.push(if ok { step_of(dx).1 } else { 0.0 });
            inv_dy.push(if ok { step_of(dy).1 } else { 0.0 });
        }
        best.resize(n, f64::INFINITY);
        let (inv_dx, inv_dy, best) = (&inv_dx[..n], &inv_dy[..n], &mut best[..n]);
        let inv_inc = 1.0 / increment;
        let a0 = angle0.rem_euclid(std::f64::consts::TAU);
        // A cell entered at t <= t_max has a point within t_max of the origin (the margin covers
        // the rounding of the crossing times).
        let reach = t_max + 1e-6;
        let tile = 1i64 << EDGE_TILE_SHIFT;
        let clamp_tile = |c: f64, count: i64| (floor_i64(c) >> EDGE_TILE_SHIFT).clamp(0, count - 1);
        let (tx0, tx1) = (clamp_tile(u0 - reach, self.edge_tiles_w), clamp_tile(u0 + reach, self.edge_tiles_w));
        let (ty0, ty1) = (clamp_tile(v0 - reach, self.edge_tiles_h), clamp_tile(v0 + reach, self.edge_tiles_h));
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let (bx, by) = ((tx * tile) as f64, (ty * tile) as f64);
                if point_box_distance(u0, v0, bx, by, bx + tile as f64, by + tile as f64) > reach {
                    continue;
                }
                let t = (ty * self.edge_tiles_w + tx) as usize;
                for e in &self.edges[self.edge_start[t] as usize..self.edge_start[t + 1] as usize] {
                    let (cx, cy) = (e.ix as i64, e.iy as i64);
                    let (mx, my) = (cx.cmp(&ix0), cy.cmp(&iy0));
                    // The traversal enters a cell from the neighbour on the origin's side.
                    let from_x = match mx {
                        std::cmp::Ordering::Greater => e.open & OPEN_LEFT,
                        std::cmp::Ordering::Less => e.open & OPEN_RIGHT,
                        std::cmp::Ordering::Equal => 0,
                    };
                    let from_y = match my {
                        std::cmp::Ordering::Greater => e.open & OPEN_DOWN,
                        std::cmp::Ordering::Less => e.open & OPEN_UP,
                        std::cmp::Ordering::Equal => 0,
                    };
                    if from_x | from_y == 0 {
                        continue;
                    }
                    let (fx, fy) = (cx as f64, cy as f64);
                    if point_box_distance(u0, v0, fx, fy, fx + 1.0, fy + 1.0) > reach {
                        continue;
                    }
                    // Face offsets as the traversal computes them: its crossing time of the
                    // face at column index k is (k as f64 - u0) * inv_dx.
                    let (xa, xb) = (fx - u0, (cx + 1) as f64 - u0);
                    let (ya, yb) = (fy - v0, (cy + 1) as f64 - v0);
                    let sweep = |lo: usize, hi: usize, best: &mut [f64]| {
                        for i in lo..hi {
                            let Some((nx, ex)) = crossings(mx, xa, xb, inv_dx[i]) else {
                                continue;
                            };
                            let Some((ny, ey)) = crossings(my, ya, yb, inv_dy[i]) else {
                                continue;
                            };
                            if nx < ey && ny <= ex {
                                let t_enter = nx.max(ny);
                                if t_enter < best[i] {
                                    best[i] = t_enter;
                                }
                            }
                        }
                    };
                    let (px, py) = (fx + 0.5 - u0, fy + 0.5 - v0);
                    let d2 = px * px + py * py;
                    if d2 <= 4.0 {
                        // Next to the origin the angular extent is wide: try every beam.
                        sweep(0, n, best);
                        continue;
                    }
                    // The cell lies within CELL_RADIUS of its centre, so within asin(r / d)
                    // <= r / sqrt(d^2 - r^2) of the centre's direction.
                    let half = CELL_RADIUS / (d2 - CELL_RADIUS * CELL_RADIUS).sqrt() + SWEEP_ANGLE_MARGIN;
                    let mut rel = approx_atan2(py, px) - a0;
                    while rel < 0.0 {
                        rel += std::f64::consts::TAU;
                    }
                    // The extent may wrap around: try it a turn lower and higher too.
                    for turn in [-std::f64::consts::TAU, 0.0, std::f64::consts::TAU] {
                        let lo = floor_i64((rel + turn - half) * inv_inc).max(0);
                        let hi = (floor_i64((rel + turn + half) * inv_inc) + 2).min(n as i64);
                        if lo < hi {
                            sweep(lo as usize, hi as usize, best);
                        }
                    }
                }
            }
        }
        for (o, &t) in out.iter_mut().zip(best.iter()) {
            *o = if t <= t_max { t * self.res } else { f64::INFINITY };
        }
    }

    /// Advances the bundle `dirs` from `t0` [cells], up to which all its rays are known to cross
    /// only free cells, then splits it or casts its single ray.
    #[allow(clippy::too_many_arguments)]
    fn bundle(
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

    /// Lower bound [m] of the distance from point (x, y) to any occupied cell (infinite when the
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

    /// Clearance [m] of the footprint at `pose`: the distance to the nearest occupied cell, 0 in
    /// contact. Exact when below `cap`; returns `cap` when the clearance is at least `cap` (pass
    /// `f64::INFINITY` for the exact value at any distance).
    pub fn clearance(&self, fp: &Footprint, pose: &Pose2D, cap: f64) -> f64 {
        let radius = fp.bounding_radius();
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
        let radius = fp.bounding_radius();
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
        for iy in iy0..=iy1 {
            let row = &self.occ[(iy * self.width) as usize..((iy + 1) * self.width) as usize];
            let y0 = self.origin_y + iy as f64 * self.res;
            for ix in ix0..=ix1 {
                if row[ix as usize] == 0 {
                    continue;
                }
                let x0 = self.origin_x + ix as f64 * self.res;
                if visit(fp.distance_to_box(pose, x0, y0, x0 + self.res, y0 + self.res)) {
                    return;
                }
            }
        }
    }
}

/// `x.floor() as i64` without the library call that `floor` becomes on baseline x86-64 (no
/// SSE4.1); exact for |x| < 2^53, saturating like `as` beyond.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i.saturating_sub(1) } else { i }
}

/// Radius [cells] of a disc about a cell's centre that holds the cell (more than sqrt(1/2)).
const CELL_RADIUS: f64 = 0.707_2;
/// Angular slack [rad] of the sweep caster's beam selection: far more than the error of
/// [`approx_atan2`] and of the beam directions' angles.
const SWEEP_ANGLE_MARGIN: f64 = 1e-4;

/// For the sweep caster: the traversal's crossing times into and out of a cell along one axis,
/// given the cell's side of the origin (`rel`, cell index against origin index), the offsets of
/// the cell's lower and upper faces from the origin, and the inverse direction component; `None`
/// when the ray never reaches that column (row). In the origin's column the ray never crosses
/// in (-inf), and a ray along the other axis never crosses out (+inf).
#[inline(always)]
fn crossings(rel: std::cmp::Ordering, lower: f64, upper: f64, inv: f64) -> Option<(f64, f64)> {
    match rel {
        std::cmp::Ordering::Greater => (inv > 0.0).then_some((lower * inv, upper * inv)),
        std::cmp::Ordering::Less => (inv < 0.0).then_some((upper * inv, lower * inv)),
        std::cmp::Ordering::Equal => Some((
            f64::NEG_INFINITY,
            if inv > 0.0 {
                upper * inv
            } else if inv < 0.0 {
                lower * inv
            } else {
                f64::INFINITY
            },
        )),
    }
}

/// `atan2(y, x)` to within 1e-5 rad (a polynomial on one octant): the sweep caster only needs it
/// to select beams, with a margin.
#[inline]
fn approx_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let z = lo / hi;
    let z2 = z * z;
    let mut r = z
        * (0.999_977_26
            + z2 * (-0.332_623_47
                + z2 * (0.193_543_46 + z2 * (-0.116_432_87 + z2 * (0.052_653_32 - z2 * 0.011_721_2)))));
    if ay > ax {
        r = std::f64::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = std::f64::consts::PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// The sweep caster's cells by tile: tiles across, tiles up, each tile's start in the list (and
/// the end), and the list.
fn edge_cells(occ: &[u8], width: i64, height: i64) -> (i64, i64, Vec<u32>, Vec<EdgeCell>) {
    let tile = 1i64 << EDGE_TILE_SHIFT;
    let (tw, th) = ((width + tile - 1) >> EDGE_TILE_SHIFT, (height + tile - 1) >> EDGE_TILE_SHIFT);
    let at = |x: i64, y: i64| x >= 0 && y >= 0 && x < width && y < height && occ[(y * width + x) as usize] != 0;
    let mut start = Vec::with_capacity((tw * th + 1) as usize);
    let mut edges = Vec::new();
    for ty in 0..th {
        for tx in 0..tw {
            start.push(edges.len() as u32);
            for iy in ty * tile..((ty + 1) * tile).min(height) {
                for ix in tx * tile..((tx + 1) * tile).min(width) {
                    if !at(ix, iy) {
                        continue;
                    }
                    let open = [
                        (ix - 1, iy, OPEN_LEFT),
                        (ix + 1, iy, OPEN_RIGHT),
                        (ix, iy - 1, OPEN_DOWN),
                        (ix, iy + 1, OPEN_UP),
                    ]
                    .iter()
                    .filter(|&&(x, y, _)| !at(x, y))
                    .fold(0, |acc, &(_, _, bit)| acc | bit);
                    if open != 0 {
                        edges.push(EdgeCell { ix: ix as i32, iy: iy as i32, open });
                    }
                }
            }
        }
    }
    start.push(edges.len() as u32);
    (tw, th, start, edges)
}

/// Direction of travel along one axis, and the inverse of the direction component.
#[inline]
fn step_of(d: f64) -> (i64, f64) {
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
fn first_index(from: i64, last: i64, step: i64, estimate: f64, pred: impl Fn(i64) -> bool) -> i64 {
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
fn first_at_or_after(from: i64, step: i64, estimate: f64, pred: impl Fn(i64) -> bool) -> i64 {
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

/// Exact Euclidean distance transform (Felzenszwalb & Huttenlocher): distance from each cell
/// centre to the nearest occupied cell centre, in cells.
fn distance_transform(occ: &[u8], width: usize, height: usize) -> Vec<f32> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::map::FREE;
    use proptest::prelude::*;

    /// A map of `w` x `h` cells of `res` metres with the origin at (0, 0).
    fn empty(w: usize, h: usize, res: f64) -> OccupancyMap {
        OccupancyMap::new(w, h, res, 0.0, 0.0, FREE)
    }

    /// True distance along a ray to the nearest occupied cell (slab test against every cell).
    fn brute_force_cast(world: &World, ox: f64, oy: f64, dx: f64, dy: f64, max_range: f64) -> f64 {
        let m = world.map();
        let res = m.resolution();
        let mut best = f64::INFINITY;
        for iy in 0..m.height() as i64 {
            for ix in 0..m.width() as i64 {
                if !world.is_occupied(ix, iy) {
                    continue;
                }
                let (x0, y0) = (ix as f64 * res, iy as f64 * res);
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for (o, d, lo, hi) in [(ox, dx, x0, x0 + res), (oy, dy, y0, y0 + res)] {
                    if d == 0.0 {
                        if o < lo || o > hi {
                            t0 = f64::INFINITY;
                        }
                    } else {
                        let (a, b) = ((lo - o) / d, (hi - o) / d);
                        t0 = t0.max(a.min(b));
                        t1 = t1.min(a.max(b));
                    }
                }
                if t0 <= t1 && t0 < best {
                    best = t0;
                }
            }
        }
        if best <= max_range { best } else { f64::INFINITY }
    }

    fn brute_force_clearance(world: &World, fp: &Footprint, pose: &Pose2D) -> f64 {
        let m = world.map();
        let res = m.resolution();
        let mut best = f64::INFINITY;
        for iy in 0..m.height() as i64 {
            for ix in 0..m.width() as i64 {
                if world.is_occupied(ix, iy) {
                    let (x0, y0) = (ix as f64 * res, iy as f64 * res);
                    best = best.min(fp.distance_to_box(pose, x0, y0, x0 + res, y0 + res));
                }
            }
        }
        best
    }

    #[test]
    fn a_ray_hits_a_wall_at_the_known_distance() {
        // 10 m x 10 m at 0.05 m, wall cells from x = 7.0 m.
        let mut m = empty(200, 200, 0.05);
        for iy in 0..200 {
            m.set(140, iy, OCCUPIED);
        }
        let w = World::from_map(m);
        let r = w.cast(2.0, 5.0, 1.0, 0.0, 20.0);
        assert!((r - 5.0).abs() < 1e-9, "{r}");
        // At 60 degrees the slant distance is 5 / cos(60 deg) = 10.
        let a = 60f64.to_radians();
        let r = w.cast(2.0, 1.0, a.cos(), a.sin(), 20.0);
        assert!((r - 10.0).abs() < 1e-9, "{r}");
        assert_eq!(w.cast(2.0, 5.0, 1.0, 0.0, 4.9), f64::INFINITY, "beyond range: no return");
        assert_eq!(w.cast(2.0, 5.0, -1.0, 0.0, 20.0), f64::INFINITY, "away from the wall");
    }

    #[test]
    fn rays_at_a_disc_return_the_distance_to_its_cells() {
        // A disc of radius 1 m at (5, 5) rasterised at 0.02 m: every ray from (1, 5) that hits
        // it reads within one cell diagonal of the analytic circle.
        let res = 0.02;
        let mut m = empty(500, 500, res);
        for iy in 0..500 {
            for ix in 0..500 {
                let (cx, cy) = m.cell_center(ix, iy);
                if (cx - 5.0).hypot(cy - 5.0) <= 1.0 {
                    m.set(ix, iy, OCCUPIED);
                }
            }
        }
        let w = World::from_map(m);
        for k in -10..=10 {
            let a = k as f64 * 0.02;
            let (dx, dy) = (a.cos(), a.sin());
            // Ray (1,5) + t d against the circle |p - (5,5)| = 1.
            let (fx, fy) = (1.0 - 5.0, 0.0);
            let b = fx * dx + fy * dy;
            let c = fx * fx + fy * fy - 1.0;
            let t = -b - (b * b - c).sqrt();
            let r = w.cast(1.0, 5.0, dx, dy, 10.0);
            assert!((r - t).abs() <= res * std::f64::consts::SQRT_2, "angle {a}: {r} vs {t}");
            assert!((r - brute_force_cast(&w, 1.0, 5.0, dx, dy, 10.0)).abs() < 1e-9);
        }
    }

    #[test]
    fn a_ray_starting_in_an_obstacle_reads_zero_and_rays_outside_the_map_find_it() {
        let mut m = empty(10, 10, 0.1);
        m.set(5, 5, OCCUPIED);
        let w = World::from_map(m);
        assert_eq!(w.cast(0.55, 0.55, 1.0, 0.0, 5.0), 0.0);
        // From outside the map (x < 0), heading in.
        let r = w.cast(-1.0, 0.55, 1.0, 0.0, 5.0);
        assert!((r - 1.5).abs() < 1e-9, "{r}");
        assert_eq!(w.cast(-1.0, 0.55, -1.0, 0.0, 5.0), f64::INFINITY);
        assert_eq!(w.cast(f64::NAN, 0.5, 1.0, 0.0, 5.0), f64::INFINITY);
    }

    #[test]
    fn accelerated_casts_equal_plain_traversal_on_the_bundled_worlds() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
        for name in ["dense_0.yaml", "office_3.yaml", "sector.yaml"] {
            let w = World::load(&root.join(name)).unwrap();
            let (x0, y0, x1, y1) = w.bounds();
            let mut seed = 12345u64;
            let mut rnd = || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..20_000 {
                let (ox, oy) = (x0 - 1.0 + rnd() * (x1 - x0 + 2.0), y0 - 1.0 + rnd() * (y1 - y0 + 2.0));
                let a = rnd() * std::f64::consts::TAU;
                let (dx, dy) = (a.cos(), a.sin());
                let fast = w.cast(ox, oy, dx, dy, 8.0);
                let plain = w.cast_plain(ox, oy, dx, dy, 8.0);
                assert_eq!(fast.to_bits(), plain.to_bits(), "{name}: ray ({ox}, {oy}) at {a}");
            }
            // Whole scans as the lidar casts them (bundled fans), against ray-by-ray traversal.
            let mut out = vec![0.0; 3840];
            for _ in 0..40 {
                let (ox, oy) = (x0 + rnd() * (x1 - x0), y0 + rnd() * (y1 - y0));
                let (yaw, fov) = (rnd() * 7.0, if rnd() < 0.5 { std::f64::consts::TAU } else { 1.0 + rnd() * 5.0 });
                let n = if rnd() < 0.5 { 3840 } else { 640 };
                let inc = if fov >= std::f64::consts::TAU { fov / n as f64 } else { fov / (n - 1) as f64 };
                let dirs: Vec<(f64, f64)> =
                    (0..n).map(|i| (yaw - 0.5 * fov + i as f64 * inc).sin_cos()).map(|(s, c)| (c, s)).collect();
                w.cast_fan(ox, oy, &dirs, 5.0, &mut out[..n]);
                for (i, &(dx, dy)) in dirs.iter().enumerate() {
                    assert_eq!(
                        out[i].to_bits(),
                        w.cast_plain(ox, oy, dx, dy, 5.0).to_bits(),
                        "{name}: fan from ({ox}, {oy}), beam {i}"
                    );
                }
            }
            // Axis-aligned rays from cell corners: the traversal's tie rules matter here.
            for k in 0..200 {
                let (ox, oy) = (x0 + (k as f64 * 7.0).rem_euclid(x1 - x0), y0 + (k as f64 * 3.0).rem_euclid(y1 - y0));
                let (ox, oy) =
                    ((ox / w.resolution()).round() * w.resolution(), (oy / w.resolution()).round() * w.resolution());
                for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.6, 0.8), (-0.8, -0.6)] {
                    assert_eq!(
                        w.cast(ox, oy, dx, dy, 8.0).to_bits(),
                        w.cast_plain(ox, oy, dx, dy, 8.0).to_bits(),
                        "{name}: ({ox}, {oy}) towards ({dx}, {dy})"
                    );
                }
            }
        }
    }

    /// Beam directions as the lidar makes them: a table of angles rotated by the sensor's yaw.
    fn scan_dirs(yaw: f64, angle_min: f64, inc: f64, n: usize) -> Vec<(f64, f64)> {
        let (s, c) = yaw.sin_cos();
        (0..n)
            .map(|i| (angle_min + i as f64 * inc).sin_cos())
            .map(|(bs, bc)| (c * bc - s * bs, s * bc + c * bs))
            .collect()
    }

    /// Asserts that the sweep caster equals the plain traversal bit for bit on every beam.
    #[allow(clippy::too_many_arguments)]
    fn assert_sweep_equals_plain(
        w: &World,
        ox: f64,
        oy: f64,
        a0: f64,
        inc: f64,
        dirs: &[(f64, f64)],
        max: f64,
        what: &str,
    ) {
        let mut out = vec![0.0; dirs.len()];
        w.cast_scan(ox, oy, a0, inc, dirs, max, &mut ScanScratch::default(), &mut out);
        for (i, &(dx, dy)) in dirs.iter().enumerate() {
            let plain = w.cast_plain(ox, oy, dx, dy, max);
            assert_eq!(out[i].to_bits(), plain.to_bits(), "{what}: from ({ox}, {oy}), beam {i}: {} vs {plain}", out[i]);
        }
    }

    #[test]
    fn sweep_scans_equal_plain_traversal_on_the_bundled_worlds() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
        for name in ["dense_0.yaml", "office_0.yaml", "office_3.yaml", "sector.yaml", "campus_0.yaml"] {
            let w = World::load(&root.join(name)).unwrap();
            let (x0, y0, x1, y1) = w.bounds();
            let mut seed = 987654321u64;
            let mut rnd = || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            for k in 0..60 {
                // Mostly inside the map, some outside it (rays may enter it from there).
                let m = if k % 10 == 0 { 1.0 } else { 0.0 };
                let (ox, oy) = (x0 - m + rnd() * (x1 - x0 + 2.0 * m), y0 - m + rnd() * (y1 - y0 + 2.0 * m));
                let yaw = rnd() * 14.0 - 7.0;
                let (n, fov) = match k % 3 {
                    0 => (3840, std::f64::consts::TAU),
                    1 => (640, 60f64.to_radians()),
                    _ => (2 + (rnd() * 2000.0) as usize, 0.1 + rnd() * 6.0),
                };
                let full = k % 3 == 0;
                let inc = if full { fov / n as f64 } else { fov / (n - 1) as f64 };
                let amin = if full { -std::f64::consts::PI } else { -0.5 * fov };
                let max = [5.0, 8.0, 0.5 + rnd() * 10.0][k % 3];
                let dirs = scan_dirs(yaw, amin, inc, n);
                assert_sweep_equals_plain(&w, ox, oy, yaw + amin, inc, &dirs, max, name);
            }
            // Sensors on cell corners and edges, axis-aligned and diagonal beams: the tie rules.
            let res = w.resolution();
            for k in 0..100 {
                let (ox, oy) = (x0 + (k as f64 * 7.3).rem_euclid(x1 - x0), y0 + (k as f64 * 3.1).rem_euclid(y1 - y0));
                let (ox, oy) = (((ox - x0) / res).round() * res + x0, ((oy - y0) / res).round() * res + y0);
                let (ox, oy) = if k % 2 == 0 { (ox, oy) } else { (ox + 0.5 * res, oy) };
                let axes = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)];
                assert_sweep_equals_plain(&w, ox, oy, 0.0, std::f64::consts::FRAC_PI_2, &axes, 8.0, name);
                let h = std::f64::consts::FRAC_1_SQRT_2;
                let diagonals = [(h, h), (-h, h), (-h, -h), (h, -h)];
                assert_sweep_equals_plain(
                    &w,
                    ox,
                    oy,
                    std::f64::consts::FRAC_PI_4,
                    std::f64::consts::FRAC_PI_2,
                    &diagonals,
                    8.0,
                    name,
                );
            }
        }
    }

    #[test]
    fn sweep_scans_handle_degenerate_input_like_the_traversal() {
        let mut m = empty(40, 40, 0.1);
        for i in 0..40 {
            m.set(i, 0, OCCUPIED);
            m.set(i, 39, OCCUPIED);
            m.set(20, i, OCCUPIED);
        }
        let w = World::from_map(m);
        let dirs = scan_dirs(0.3, -std::f64::consts::PI, std::f64::consts::TAU / 360.0, 360);
        // In an occupied cell every beam reads 0; the range may be 0 or not finite.
        assert_sweep_equals_plain(
            &w,
            2.05,
            1.5,
            0.3 - std::f64::consts::PI,
            std::f64::consts::TAU / 360.0,
            &dirs,
            5.0,
            "inside",
        );
        for max in [0.0, 1e-3, f64::INFINITY, f64::NAN, -1.0] {
            assert_sweep_equals_plain(
                &w,
                1.0,
                1.5,
                0.3 - std::f64::consts::PI,
                std::f64::consts::TAU / 360.0,
                &dirs,
                max,
                "range",
            );
        }
        // Non-finite and zero directions hit nothing; a NaN origin hits nothing.
        let odd = [(f64::NAN, 0.0), (0.0, 0.0), (f64::INFINITY, 0.0), (1.0, 0.0)];
        // Beam 3 is the valid one: its table angle -0.3 + 3 * 0.1 is the angle of (1, 0).
        assert_sweep_equals_plain(&w, 1.0, 1.5, -0.3, 0.1, &odd, 5.0, "odd directions");
        assert_sweep_equals_plain(&w, f64::NAN, 1.5, -0.3, 0.1, &odd, 5.0, "NaN origin");
        // No obstacles at all.
        let none = World::from_map(empty(10, 10, 0.1));
        assert_sweep_equals_plain(&none, 0.5, 0.5, 0.0, 0.1, &odd, 5.0, "empty");
    }

    #[test]
    fn approx_atan2_is_within_its_bound() {
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            let a = -std::f64::consts::PI + k as f64 * std::f64::consts::TAU / 200_000.0;
            for r in [1e-3, 1.0, 7.5, 300.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let e = (approx_atan2(y, x) - y.atan2(x)).abs();
                // -pi and pi are the same direction.
                worst = worst.max(e.min((e - std::f64::consts::TAU).abs()));
            }
        }
        // Well inside the margin the sweep adds to every cell's angular extent.
        assert!(worst < SWEEP_ANGLE_MARGIN / 10.0, "{worst}");
        assert_eq!(approx_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn the_bumper_touches_at_exactly_the_contact_distance() {
        // Dyadic sizes, so every coordinate is exact: wall cells span x in [1.0, 1.25].
        let mut m = empty(8, 8, 0.25);
        for iy in 0..8 {
            m.set(4, iy, OCCUPIED);
        }
        let w = World::from_map(m);
        let circle = Footprint::Circle { radius: 0.25 };
        let at = |x: f64| Pose2D { x, y: 1.0, yaw: 0.3 };
        assert!(w.collides(&circle, &at(0.75)), "touching is a collision");
        assert!(!w.collides(&circle, &at(0.75 - 1e-12)));
        assert_eq!(w.clearance(&circle, &at(0.75), f64::INFINITY), 0.0);
        assert_eq!(w.clearance(&circle, &at(0.5), f64::INFINITY), 0.25);
        let rect = Footprint::Rectangle { length: 0.5, width: 0.25 };
        let at0 = |x: f64| Pose2D { x, y: 1.0, yaw: 0.0 };
        assert!(w.collides(&rect, &at0(0.75)));
        assert!(!w.collides(&rect, &at0(0.75 - 1e-12)));
        // Turned by 90 degrees the rectangle's half extent towards the wall is 0.125.
        let turned = |x: f64| Pose2D { x, y: 1.0, yaw: std::f64::consts::FRAC_PI_2 };
        assert!(!w.collides(&rect, &turned(0.8)));
        assert!(w.collides(&rect, &turned(0.875 + 1e-12)));
        assert!((w.clearance(&rect, &turned(0.5), f64::INFINITY) - 0.375).abs() < 1e-12);
    }

    #[test]
    fn worlds_load_through_the_shared_map_loader_and_bad_files_name_themselves() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds");
        let w = World::load(&root.join("dense_0.yaml")).unwrap();
        let (x0, y0, x1, y1) = w.bounds();
        assert!((x1 - x0 - 1004.0 * 0.02).abs() < 1e-9 && (y1 - y0 - 1004.0 * 0.02).abs() < 1e-9);
        assert!(w.is_occupied(0, 0) || w.is_occupied(1, 1) || w.is_occupied(2, 2), "the border wall");
        let e = World::load(&root.join("no_such_world.yaml")).unwrap_err().to_string();
        assert!(e.contains("no_such_world.yaml"), "{e}");
    }

    #[test]
    fn fast_floor_matches_floor() {
        for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999_999, -2.000_001, 1e15 + 0.5, -7e12, f64::NAN, 1e300, -1e300] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
    }

    #[test]
    fn the_distance_transform_matches_brute_force() {
        let mut m = empty(23, 17, 1.0);
        for (ix, iy) in [(3, 4), (20, 1), (11, 15), (12, 15)] {
            m.set(ix, iy, OCCUPIED);
        }
        let w = World::from_map(m);
        for iy in 0..17i64 {
            for ix in 0..23i64 {
                let want = [(3, 4), (20, 1), (11, 15), (12, 15)]
                    .iter()
                    .map(|&(x, y): &(i64, i64)| ((x - ix) as f64).hypot((y - iy) as f64))
                    .fold(f64::INFINITY, f64::min);
                let got = w.edt[(iy * 23 + ix) as usize] as f64;
                assert!((got - want).abs() < 1e-5, "({ix}, {iy}): {got} vs {want}");
            }
        }
        let none = World::from_map(empty(5, 5, 1.0));
        assert!(none.edt.iter().all(|d| d.is_infinite()));
        assert_eq!(
            none.clearance(&Footprint::Circle { radius: 0.2 }, &Pose2D::default(), f64::INFINITY),
            f64::INFINITY
        );
    }

    fn random_world(cells: &[bool], w: usize, res: f64) -> World {
        let h = cells.len() / w;
        let mut m = empty(w, h, res);
        for (i, &c) in cells.iter().enumerate() {
            if c {
                m.set((i % w) as i64, (i / w) as i64, OCCUPIED);
            }
        }
        World::from_map(m)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn ray_casts_equal_the_true_distance_along_the_ray(
            cells in proptest::collection::vec(proptest::bool::weighted(0.08), 24 * 24),
            ox in -0.5f64..2.9, oy in -0.5f64..2.9, a in 0.0f64..std::f64::consts::TAU, max in 0.1f64..4.0,
        ) {
            let w = random_world(&cells, 24, 0.1);
            let (dx, dy) = (a.cos(), a.sin());
            let fast = w.cast(ox, oy, dx, dy, max);
            let plain = w.cast_plain(ox, oy, dx, dy, max);
            prop_assert_eq!(fast.to_bits(), plain.to_bits());
            let truth = brute_force_cast(&w, ox, oy, dx, dy, max);
            // Never shorter than the true distance, and equal to it up to rounding.
            if truth.is_finite() {
                prop_assert!(fast >= truth - 1e-9 && fast <= truth + 1e-9, "{} vs {}", fast, truth);
            } else {
                prop_assert!(fast.is_infinite() || (fast - max).abs() < 1e-9, "{} vs none", fast);
            }
        }

        #[test]
        fn fans_equal_ray_by_ray_traversal(
            cells in proptest::collection::vec(proptest::bool::weighted(0.03), 64 * 64),
            ox in -1.0f64..7.4, oy in -1.0f64..7.4, yaw in -3.2f64..3.2, fov in 0.1f64..6.3,
            n in 2usize..300, max in 0.5f64..8.0,
        ) {
            let w = random_world(&cells, 64, 0.1);
            let inc = fov / (n - 1) as f64;
            let dirs: Vec<(f64, f64)> = (0..n).map(|i| (yaw + i as f64 * inc).sin_cos()).map(|(s, c)| (c, s)).collect();
            let mut out = vec![0.0; n];
            w.cast_fan(ox, oy, &dirs, max, &mut out);
            for (i, &(dx, dy)) in dirs.iter().enumerate() {
                prop_assert_eq!(out[i].to_bits(), w.cast_plain(ox, oy, dx, dy, max).to_bits(), "beam {}", i);
            }
        }

        #[test]
        fn sweep_scans_equal_ray_by_ray_traversal(
            cells in proptest::collection::vec(proptest::bool::weighted(0.06), 48 * 48),
            ox in -1.0f64..5.8, oy in -1.0f64..5.8, yaw in -7.0f64..7.0, fov in 0.05f64..6.3,
            n in 2usize..400, max in 0.0f64..8.0, full in any::<bool>(), snap in any::<bool>(),
        ) {
            let w = random_world(&cells, 48, 0.1);
            // Origins on the cell grid now and then: crossing-time ties.
            let (ox, oy) = if snap { ((ox * 10.0).round() / 10.0, (oy * 20.0).round() / 20.0) } else { (ox, oy) };
            let (inc, amin) = if full {
                (std::f64::consts::TAU / n as f64, -std::f64::consts::PI)
            } else {
                (fov / (n - 1) as f64, -0.5 * fov)
            };
            let dirs = scan_dirs(yaw, amin, inc, n);
            let mut out = vec![0.0; n];
            w.cast_scan(ox, oy, yaw + amin, inc, &dirs, max, &mut ScanScratch::default(), &mut out);
            for (i, &(dx, dy)) in dirs.iter().enumerate() {
                prop_assert_eq!(out[i].to_bits(), w.cast_plain(ox, oy, dx, dy, max).to_bits(), "beam {}", i);
            }
        }

        #[test]
        fn clearance_and_bumper_agree_with_brute_force(
            cells in proptest::collection::vec(proptest::bool::weighted(0.05), 20 * 20),
            x in -0.5f64..2.5, y in -0.5f64..2.5, yaw in -3.2f64..3.2,
            rect in any::<bool>(), r in 0.05f64..0.4, cap in 0.05f64..3.0,
        ) {
            let w = random_world(&cells, 20, 0.1);
            let fp = if rect { Footprint::Rectangle { length: 2.0 * r, width: r } } else { Footprint::Circle { radius: r } };
            let pose = Pose2D { x, y, yaw };
            let truth = brute_force_clearance(&w, &fp, &pose);
            let exact = w.clearance(&fp, &pose, f64::INFINITY);
            prop_assert!((exact - truth).abs() < 1e-9 || (exact.is_infinite() && truth.is_infinite()), "{} vs {}", exact, truth);
            let capped = w.clearance(&fp, &pose, cap);
            prop_assert!((capped - truth.min(cap)).abs() < 1e-9, "{} vs {}", capped, truth.min(cap));
            prop_assert_eq!(w.collides(&fp, &pose), truth == 0.0);
            prop_assert!(w.obstacle_distance_lower_bound(x, y) - fp.bounding_radius() <= truth + 1e-9);
        }
    }
}
