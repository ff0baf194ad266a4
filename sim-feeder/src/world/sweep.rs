//! The lidar scan caster: an angular sweep over the obstacle cells in range, bit-identical to
//! casting each beam with the traversal.

use interfaces::geometry::fast_atan2;

use super::World;
use super::traversal::floor_i64;

/// log2 of the tile size of the sweep caster's cell lists [cells].
pub(super) const EDGE_TILE_SHIFT: u32 = 4;

/// An occupied cell with at least one 4-neighbour that is not occupied (or lies outside the map):
/// only such a cell can be the first occupied cell a ray enters, since the traversal enters every
/// cell from a 4-neighbour it crossed before.
#[derive(Debug, Clone, Copy)]
pub(super) struct EdgeCell {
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

/// Per-beam and per-tile scratch of [`World::cast_scan`], kept by the caller so that a scan
/// allocates nothing (the tile list grows to the largest count once, on the first scans).
#[derive(Debug, Clone, Default)]
pub struct ScanScratch {
    inv_dx: Vec<f64>,
    inv_dy: Vec<f64>,
    best: Vec<f64>,
    tiles: Vec<TileVisit>,
    /// The visiting order of `tiles`: the bits of a tile's distance from the origin (a
    /// non-negative `f32`) above its position in `tiles` (which follows the tile index), so that
    /// sorting is by distance and deterministic; sorting these keys moves 8 bytes, not a visit.
    order: Vec<u64>,
    cells: Box<TileCells>,
}

impl ScanScratch {
    /// Scratch for scans of up to `beams` beams without allocating.
    pub fn with_capacity(beams: usize) -> Self {
        Self {
            inv_dx: Vec::with_capacity(beams),
            inv_dy: Vec::with_capacity(beams),
            best: Vec::with_capacity(beams),
            tiles: Vec::new(),
            order: Vec::new(),
            cells: Box::default(),
        }
    }
}

/// Cells of one tile per tile (2^EDGE_TILE_SHIFT squared).
const TILE_CELLS: usize = 1 << (2 * EDGE_TILE_SHIFT);

/// The cells of one tile that a beam may enter, as the sweep caster visits them: their indices,
/// their centres relative to the origin [cells], and from those ([`TileCells::extents`]) their
/// angular extents in beam indices and the nearest a beam may enter them.
#[derive(Debug, Clone)]
struct TileCells {
    cx: [i64; TILE_CELLS],
    cy: [i64; TILE_CELLS],
    px: [f64; TILE_CELLS],
    py: [f64; TILE_CELLS],
    x0: [f64; TILE_CELLS],
    x1: [f64; TILE_CELLS],
    below: [f64; TILE_CELLS],
    /// Within two cells of the origin: every beam is tried.
    near: [bool; TILE_CELLS],
}

impl Default for TileCells {
    fn default() -> Self {
        Self {
            cx: [0; TILE_CELLS],
            cy: [0; TILE_CELLS],
            px: [0.0; TILE_CELLS],
            py: [0.0; TILE_CELLS],
            x0: [0.0; TILE_CELLS],
            x1: [0.0; TILE_CELLS],
            below: [0.0; TILE_CELLS],
            near: [false; TILE_CELLS],
        }
    }
}

impl TileCells {
    /// For the first `count` cells: the angular extent [`x0`, `x1`] in beam indices of a scan
    /// starting at `a0` (in [0, 2 pi)) with `1 / inv_inc` between beams, and the nearest a beam
    /// may enter the cell (`below`, with the rounding margin).
    ///
    /// The cell lies within CELL_RADIUS of its centre, at distance d from the origin, so within
    /// asin(r / d) <= r / q of the centre's direction, q = sqrt(d^2 - r^2), and no nearer than
    /// d - r >= q - r. Without branches, so that the loop vectorises; a near cell's values are
    /// not used.
    #[inline(always)]
    fn extents(&mut self, count: usize, a0: f64, inv_inc: f64) {
        let cells = self.px[..count]
            .iter()
            .zip(&self.py[..count])
            .zip(self.x0[..count].iter_mut().zip(&mut self.x1[..count]))
            .zip(self.below[..count].iter_mut().zip(&mut self.near[..count]));
        for (((&px, &py), (x0, x1)), (below, near)) in cells {
            let d2 = px * px + py * py;
            *near = d2 <= 4.0;
            let q = (d2 - CELL_RADIUS * CELL_RADIUS).max(1.0).sqrt();
            let half = CELL_RADIUS / q + SWEEP_ANGLE_MARGIN;
            *below = (q - CELL_RADIUS) * (1.0 - 1e-6) - 1e-6;
            let mut rel = fast_atan2(py, px) - a0;
            rel += if rel < 0.0 { std::f64::consts::TAU } else { 0.0 };
            rel += if rel < 0.0 { std::f64::consts::TAU } else { 0.0 };
            *x0 = (rel - half) * inv_inc;
            *x1 = (rel + half) * inv_inc;
        }
    }
}

/// A tile the sweep caster visits: its index, its distance from the origin [cells] and the beam
/// ranges that may reach its cells.
#[derive(Debug, Clone, Copy)]
struct TileVisit {
    tile: u32,
    dist: f64,
    beams: [(u32, u32); 3],
}

impl World {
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
    ///
    /// Two culls leave the minima unchanged. A tile no beam's angle falls near (the tile's
    /// angular extent, with the cells' margin) holds no cell any beam enters. And the tiles are
    /// visited nearest first: a beam enters no cell of a tile sooner than the tile's distance
    /// from the origin, so a tile is skipped when every beam that may reach it already hits
    /// something nearer (beyond rounding). The minimum over the cells does not depend on their
    /// order: entry times are never NaN once stored, and a zero entry time is always -0.0.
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
        let ScanScratch { inv_dx, inv_dy, best, tiles, order, cells } = scratch;
        inv_dx.resize(n, 0.0);
        inv_dy.resize(n, 0.0);
        best.clear();
        // Branch-free, so that the divisions vectorise.
        for ((&(dx, dy), ix), iy) in dirs[..n].iter().zip(inv_dx.iter_mut()).zip(inv_dy.iter_mut()) {
            // As the traversal: a non-finite or zero direction hits nothing (both inverses 0
            // make every cell but the origin's unreachable below); otherwise each inverse is
            // the traversal's (`step_of`), 0 for a zero component.
            let ok = dx.is_finite() && dy.is_finite() && !(dx == 0.0 && dy == 0.0);
            let (rx, ry) = (1.0 / dx, 1.0 / dy);
            *ix = if ok && dx != 0.0 { rx } else { 0.0 };
            *iy = if ok && dy != 0.0 { ry } else { 0.0 };
        }
        best.resize(n, f64::INFINITY);
        let (inv_dx, inv_dy, best) = (&inv_dx[..n], &inv_dy[..n], &mut best[..n]);
        let inv_inc = 1.0 / increment;
        let turn_beams = std::f64::consts::TAU * inv_inc;
        let a0 = angle0.rem_euclid(std::f64::consts::TAU);
        // A cell entered at t <= t_max has a point within t_max of the origin (the margin covers
        // the rounding of the crossing times).
        let reach = t_max + 1e-6;
        let reach2 = reach * reach;
        let tile = 1i64 << EDGE_TILE_SHIFT;
        let clamp_tile = |c: f64, count: i64| (floor_i64(c) >> EDGE_TILE_SHIFT).clamp(0, count - 1);
        let (tx0, tx1) = (clamp_tile(u0 - reach, self.edge_tiles_w), clamp_tile(u0 + reach, self.edge_tiles_w));
        let (ty0, ty1) = (clamp_tile(v0 - reach, self.edge_tiles_h), clamp_tile(v0 + reach, self.edge_tiles_h));
        // The tiles in range that hold cells and that some beam may reach, nearest first: a tile
        // whose beams all hit something nearer than the tile is then skipped.
        tiles.clear();
        order.clear();
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let t = (ty * self.edge_tiles_w + tx) as usize;
                if self.edge_start[t] == self.edge_start[t + 1] {
                    continue;
                }
                let (bx, by) = ((tx * tile) as f64, (ty * tile) as f64);
                let (x1, y1) = (bx + tile as f64, by + tile as f64);
                let dx = (bx - u0).max(u0 - x1).max(0.0);
                let dy = (by - v0).max(v0 - y1).max(0.0);
                let d2 = dx * dx + dy * dy;
                if d2 > reach2 {
                    continue;
                }
                let Some(beams) = tile_beams(u0, v0, bx, by, a0, inv_inc, n) else {
                    continue;
                };
                let dist = d2.sqrt();
                order.push((u64::from((dist as f32).to_bits()) << 32) | tiles.len() as u64);
                tiles.push(TileVisit { tile: t as u32, dist, beams });
            }
        }
        order.sort_unstable();
        for &key in order.iter() {
            let visit = &tiles[(key & 0xffff_ffff) as usize];
            // Every cell of the tile is at least `dist` from the origin, so a beam enters it no
            // sooner (the crossing times are exact to a few ulps, the directions unit to 1e-15):
            // when every beam that may reach the tile already hits something nearer, none of its
            // cells can lower a beam's best time (the update is strict).
            let below = visit.dist * (1.0 - 1e-6) - 1e-6;
            if visit.beams.iter().all(|&(lo, hi)| best[lo as usize..hi as usize].iter().all(|&b| b < below)) {
                continue;
            }
            let t = visit.tile as usize;
            // First the tile's cells a beam may enter (cheap tests), then their angular extents
            // in one loop without branches (it vectorises: a square root, two divisions and a
            // polynomial per cell), then the beams.
            let mut count = 0;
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
                if box_beyond(u0, v0, fx, fy, fx + 1.0, fy + 1.0, reach2) {
                    continue;
                }
                // A tile holds at most TILE_CELLS cells.
                cells.cx[count] = cx;
                cells.cy[count] = cy;
                cells.px[count] = fx + 0.5 - u0;
                cells.py[count] = fy + 0.5 - v0;
                count += 1;
            }
            cells.extents(count, a0, inv_inc);
            for c in 0..count {
                let (cx, cy) = (cells.cx[c], cells.cy[c]);
                let (mx, my) = (cx.cmp(&ix0), cy.cmp(&iy0));
                let (fx, fy) = (cx as f64, cy as f64);
                // Face offsets as the traversal computes them: its crossing time of the
                // face at column index k is (k as f64 - u0) * inv_dx.
                let (xa, xb) = (fx - u0, (cx + 1) as f64 - u0);
                let (ya, yb) = (fy - v0, (cy + 1) as f64 - v0);
                // Off the origin's row and column, `crossings` is a sign test and two products
                // per axis: that loop, without branches, vectorises.
                let off_axes = mx != std::cmp::Ordering::Equal && my != std::cmp::Ordering::Equal;
                let axis = |rel: std::cmp::Ordering, lower: f64, upper: f64| {
                    if rel == std::cmp::Ordering::Greater { (lower, upper, 1.0) } else { (upper, lower, -1.0) }
                };
                let ((ax, bx, sx), (ay, by, sy)) = (axis(mx, xa, xb), axis(my, ya, yb));
                let sweep = |lo: usize, hi: usize, best: &mut [f64]| {
                    if off_axes {
                        let beams = best[lo..hi].iter_mut().zip(&inv_dx[lo..hi]).zip(&inv_dy[lo..hi]);
                        for ((b, &ix), &iy) in beams {
                            let (nx, ex, ny, ey) = (ax * ix, bx * ix, ay * iy, by * iy);
                            let t_enter = nx.max(ny);
                            let enters = (ix * sx > 0.0) & (iy * sy > 0.0) & (nx < ey) & (ny <= ex);
                            if enters & (t_enter < *b) {
                                *b = t_enter;
                            }
                        }
                        return;
                    }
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
                if cells.near[c] {
                    // Next to the origin the angular extent is wide: try every beam.
                    sweep(0, n, best);
                    continue;
                }
                let (x0, x1, below) = (cells.x0[c], cells.x1[c], cells.below[c]);
                let mut try_beams = |x0: f64, x1: f64| {
                    let (lo, hi) = beam_range(x0, x1, n);
                    if lo < hi && best[lo..hi].iter().any(|&b| b >= below) {
                        sweep(lo, hi, best);
                    }
                };
                try_beams(x0, x1);
                // The extent may wrap around: a turn lower and higher too, where that range
                // holds a beam (the others are empty).
                if x1 - turn_beams > -2.0 {
                    try_beams(x0 - turn_beams, x1 - turn_beams);
                }
                if x0 + turn_beams < n as f64 {
                    try_beams(x0 + turn_beams, x1 + turn_beams);
                }
            }
        }
        for (o, &t) in out.iter_mut().zip(best.iter()) {
            *o = if t <= t_max { t * self.res } else { f64::INFINITY };
        }
    }
}

/// Whether the box [x0, x1] x [y0, y1] lies farther than sqrt(`reach2`) from (px, py): squared,
/// because this runs per edge cell and scan and `hypot` is slow (a box at the limit holds no hit
/// within range: `reach` has a margin over the range).
#[inline(always)]
fn box_beyond(px: f64, py: f64, x0: f64, y0: f64, x1: f64, y1: f64, reach2: f64) -> bool {
    let dx = (x0 - px).max(px - x1).max(0.0);
    let dy = (y0 - py).max(py - y1).max(0.0);
    dx * dx + dy * dy > reach2
}

/// The beam ranges (at most three, ends exclusive, empty ones as (0, 0)) that hold every beam of
/// a scan of `n` beams from angle `a0` (in [0, 2 pi)) at `1 / inv_inc` apart that may enter a
/// cell of the tile with lower-left corner (`bx`, `by`), seen from (`u0`, `v0`); `None` when no
/// beam may.
///
/// The tile lies within `TILE_RADIUS` of its centre, so (farther than that) within
/// asin(R / D) <= R / sqrt(D^2 - R^2) of the centre's direction; the same angular margin and
/// index rounding as the cells' extents make the ranges hold every beam of every cell's extent.
/// Near the origin: every beam.
#[inline]
fn tile_beams(u0: f64, v0: f64, bx: f64, by: f64, a0: f64, inv_inc: f64, n: usize) -> Option<[(u32, u32); 3]> {
    let half_tile = 0.5 * (1u32 << EDGE_TILE_SHIFT) as f64;
    let (px, py) = (bx + half_tile - u0, by + half_tile - v0);
    let d2 = px * px + py * py;
    let near = TILE_RADIUS + 1.0;
    if d2 <= near * near {
        return Some([(0, n as u32), (0, 0), (0, 0)]);
    }
    let half = TILE_RADIUS / (d2 - TILE_RADIUS * TILE_RADIUS).sqrt() + SWEEP_ANGLE_MARGIN;
    if half >= std::f64::consts::PI {
        return Some([(0, n as u32), (0, 0), (0, 0)]);
    }
    let mut rel = fast_atan2(py, px) - a0;
    while rel < 0.0 {
        rel += std::f64::consts::TAU;
    }
    let mut out = [(0, 0); 3];
    let mut any = false;
    for (k, turn) in [-std::f64::consts::TAU, 0.0, std::f64::consts::TAU].into_iter().enumerate() {
        let lo = floor_i64((rel + turn - half) * inv_inc).max(0);
        let hi = (floor_i64((rel + turn + half) * inv_inc) + 2).min(n as i64);
        if lo < hi {
            out[k] = (lo as u32, hi as u32);
            any = true;
        }
    }
    any.then_some(out)
}

/// The beams to try for an angular extent of beam indices [`x0`, `x1`] in a scan of `n` beams:
/// from the beam below the extent to the one above it (ends exclusive, clamped to the scan).
/// Truncation, not floor: both agree for x >= 0, and below 0 the start is clamped to 0 either
/// way while the end grows by at most one beam, which only tries one more.
#[inline(always)]
fn beam_range(x0: f64, x1: f64, n: usize) -> (usize, usize) {
    let lo = (x0 as i64).max(0);
    let hi = (x1 as i64 + 2).min(n as i64);
    (lo as usize, hi.max(lo) as usize)
}

/// Radius [cells] of a disc about a tile's centre that holds the tile (more than
/// 2^EDGE_TILE_SHIFT / sqrt(2)).
const TILE_RADIUS: f64 = (1u32 << EDGE_TILE_SHIFT) as f64 * 0.707_2;

/// Radius [cells] of a disc about a cell's centre that holds the cell (more than sqrt(1/2)).
const CELL_RADIUS: f64 = 0.707_2;
/// Angular slack [rad] of the sweep caster's beam selection: far more than the error of
/// [`fast_atan2`] and of the beam directions' angles.
pub(super) const SWEEP_ANGLE_MARGIN: f64 = 1e-4;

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

/// The sweep caster's cells by tile: tiles across, tiles up, each tile's start in the list (and
/// the end), and the list.
pub(super) fn edge_cells(occ: &[u8], width: i64, height: i64) -> (i64, i64, Vec<u32>, Vec<EdgeCell>) {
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
