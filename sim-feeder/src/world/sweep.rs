//! The lidar scan caster: an angular sweep over the obstacle faces in range, bit-identical to
//! casting each beam with the traversal.

use std::f64::consts::{PI, TAU};

use interfaces::geometry::fast_atan2;

use super::World;
use super::traversal::floor_i64;

/// log2 of the tile size of the sweep caster's face lists [cells].
pub(super) const EDGE_TILE_SHIFT: u32 = 4;

/// Cells per tile (2^EDGE_TILE_SHIFT squared).
const TILE_CELLS: usize = 1 << (2 * EDGE_TILE_SHIFT);

/// Most face runs a tile can hold: every run has a cell and a side of its own.
const TILE_RUNS: usize = 4 * TILE_CELLS;

/// Squared distance [cells^2] within which a run is near the origin: every beam is tried.
const NEAR2: f64 = 4.0;

/// Occupied cells of one tile side by side along a grid line, each with a neighbour across the
/// line, on the same side, that is not occupied (or lies outside the map): faces through which
/// a ray may enter the obstacles. The traversal enters every cell from a 4-neighbour it crossed
/// before, so the first occupied cell a ray enters, it enters through such a face.
///
/// A run along a column has its faces on the line x = `line` (a ray crosses them moving in x),
/// its cells in column `cell` and rows `first..=last`; a run along a row likewise with x and y
/// exchanged. `FROM_BELOW`: the free side is the lower one (the cells' left or lower faces), so
/// a ray enters through them moving up the axis, from an origin with a lower index than `cell`.
#[derive(Debug, Clone, Copy)]
pub(super) struct FaceRun {
    line: i32,
    cell: i32,
    first: i32,
    last: i32,
    kind: u8,
}

/// [`FaceRun::kind`]: the faces lie on a line x = const (the run goes along a column).
const X_FACES: u8 = 1;
/// [`FaceRun::kind`]: the free side of the faces is towards lower indices.
const FROM_BELOW: u8 = 2;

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
    runs: Box<TileRuns>,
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
            runs: Box::default(),
        }
    }
}

/// The face runs of one tile that a beam may enter, as the sweep caster visits them, relative to
/// the origin [cells]: the faces' line (`line`), the start and end of the run along it (`lo`,
/// `hi`: the first cell's lower face and the last cell's upper face), and from those
/// ([`TileRuns::extents`]) their angular extents in beam indices and the nearest a beam may
/// enter them.
#[derive(Debug, Clone)]
struct TileRuns {
    kind: [u8; TILE_RUNS],
    /// Whether the run has a row (column) at or above the origin's, and at or below it: a ray
    /// moving up (down) the axis along the faces reaches only those.
    reach_up: [bool; TILE_RUNS],
    reach_down: [bool; TILE_RUNS],
    line: [f64; TILE_RUNS],
    lo: [f64; TILE_RUNS],
    hi: [f64; TILE_RUNS],
    x0: [f64; TILE_RUNS],
    x1: [f64; TILE_RUNS],
    below: [f64; TILE_RUNS],
    /// Within two cells of the origin: every beam is tried.
    near: [bool; TILE_RUNS],
}

impl Default for TileRuns {
    fn default() -> Self {
        Self {
            kind: [0; TILE_RUNS],
            reach_up: [false; TILE_RUNS],
            reach_down: [false; TILE_RUNS],
            line: [0.0; TILE_RUNS],
            lo: [0.0; TILE_RUNS],
            hi: [0.0; TILE_RUNS],
            x0: [0.0; TILE_RUNS],
            x1: [0.0; TILE_RUNS],
            below: [0.0; TILE_RUNS],
            near: [false; TILE_RUNS],
        }
    }
}

impl TileRuns {
    /// For the first `count` runs: the angular extent [`x0`, `x1`] in beam indices of a scan
    /// starting at `a0` (in [0, 2 pi)) with `1 / inv_inc` between beams, and the nearest a beam
    /// may enter the run (`below`, with the rounding margin).
    ///
    /// A run's faces form a segment, whose directions from the origin are the arc between its
    /// ends' directions (less than pi wide: a run is at most a tile long, and a run within two
    /// cells of the origin is near). Without branches, so that the loop vectorises; a near run's
    /// values are not used.
    #[inline(always)]
    fn extents(&mut self, count: usize, a0: f64, inv_inc: f64) {
        for i in 0..count {
            let (line, lo, hi) = (self.line[i], self.lo[i], self.hi[i]);
            let along = lo.max(-hi).max(0.0);
            let d2 = line * line + along * along;
            self.near[i] = d2 <= NEAR2;
            let x_faces = self.kind[i] & X_FACES != 0;
            let (xa, ya, xb, yb) = if x_faces { (line, lo, line, hi) } else { (lo, line, hi, line) };
            let (ta, tb) = (fast_atan2(ya, xa), fast_atan2(yb, xb));
            let mut span = tb - ta;
            span += if span < -PI { TAU } else { 0.0 };
            span -= if span > PI { TAU } else { 0.0 };
            let half = 0.5 * span.abs() + SWEEP_ANGLE_MARGIN;
            self.below[i] = d2.sqrt() * (1.0 - 1e-6) - 1e-6;
            let mut rel = ta + 0.5 * span - a0;
            rel += if rel < 0.0 { TAU } else { 0.0 };
            rel += if rel < 0.0 { TAU } else { 0.0 };
            self.x0[i] = (rel - half) * inv_inc;
            self.x1[i] = (rel + half) * inv_inc;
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
    /// reach a face, the distances come from `dirs`). Results are bit-identical to
    /// [`World::cast_plain`] ray by ray.
    ///
    /// An angular sweep instead of one traversal per ray: every run of obstacle faces (occupied
    /// cells side by side along a grid line within a tile, free on the same side) open towards
    /// the origin and within range is projected onto the beams whose angle
    /// falls in its angular extent, and each of those beams takes the time at which the
    /// traversal would enter a cell through those faces (the same expressions of the same
    /// crossing times), minimum over the runs. The cell-by-cell traversal visits cell (cx, cy)
    /// exactly when it crosses into column cx before it crosses out of row cy and into row cy no
    /// later than out of column cx (its tie rule: on equal crossing times it steps in y first),
    /// and it enters the cell at the later of the two crossings into it. Through a face at
    /// x = k, at the crossing time t of that line, it thus enters the cell of row cy when the
    /// ray crosses into row cy at or before t and out of it after t; over a run of rows these
    /// intervals join end to end, so the run is one test: entered at t when t lies in
    /// [into the first row, out of the last row). Through a face at y = k likewise, with the
    /// column's interval closed at both ends (the tie rule). The traversal stops at the first
    /// occupied cell, which it enters through a face open towards the origin, and each face it
    /// passes through leads into an occupied cell it visits: the minimum over the runs is its
    /// result. The cost grows with the runs of obstacle boundary in range, not with the free
    /// space the rays cross: a straight wall is a run per tile, not a cell each.
    ///
    /// Two culls leave the minima unchanged. A tile no beam's angle falls near (the tile's
    /// angular extent, with the runs' margin) holds no face any beam crosses. And the tiles are
    /// visited nearest first: a beam enters no cell of a tile sooner than the tile's distance
    /// from the origin, so a tile is skipped when every beam that may reach it already hits
    /// something nearer (beyond rounding). The minimum over the runs does not depend on their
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
        let ScanScratch { inv_dx, inv_dy, best, tiles, order, runs } = scratch;
        inv_dx.resize(n, 0.0);
        inv_dy.resize(n, 0.0);
        best.clear();
        // Branch-free, so that the divisions vectorise.
        for ((&(dx, dy), ix), iy) in dirs[..n].iter().zip(inv_dx.iter_mut()).zip(inv_dy.iter_mut()) {
            // As the traversal: a non-finite or zero direction hits nothing (both inverses 0
            // make every face unreachable below); otherwise each inverse is the traversal's
            // (`step_of`), 0 for a zero component.
            let ok = dx.is_finite() && dy.is_finite() && !(dx == 0.0 && dy == 0.0);
            let (rx, ry) = (1.0 / dx, 1.0 / dy);
            *ix = if ok && dx != 0.0 { rx } else { 0.0 };
            *iy = if ok && dy != 0.0 { ry } else { 0.0 };
        }
        best.resize(n, f64::INFINITY);
        let (inv_dx, inv_dy, best) = (&inv_dx[..n], &inv_dy[..n], &mut best[..n]);
        let inv_inc = 1.0 / increment;
        let turn_beams = TAU * inv_inc;
        let a0 = angle0.rem_euclid(TAU);
        // A face crossed at t <= t_max lies within t_max of the origin (the margin covers the
        // rounding of the crossing times).
        let reach = t_max + 1e-6;
        let reach2 = reach * reach;
        let tile = 1i64 << EDGE_TILE_SHIFT;
        let clamp_tile = |c: f64, count: i64| (floor_i64(c) >> EDGE_TILE_SHIFT).clamp(0, count - 1);
        let (tx0, tx1) = (clamp_tile(u0 - reach, self.edge_tiles_w), clamp_tile(u0 + reach, self.edge_tiles_w));
        let (ty0, ty1) = (clamp_tile(v0 - reach, self.edge_tiles_h), clamp_tile(v0 + reach, self.edge_tiles_h));
        // The tiles in range that hold faces and that some beam may reach, nearest first: a tile
        // whose beams all hit something nearer than the tile is then skipped.
        tiles.clear();
        order.clear();
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                let t = (ty * self.edge_tiles_w + tx) as usize;
                if self.run_start[t] == self.run_start[t + 1] {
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
            // Every face of the tile is at least `dist` from the origin, so a beam crosses it no
            // sooner (the crossing times are exact to a few ulps, the directions unit to 1e-15):
            // when every beam that may reach the tile already hits something nearer, none of its
            // faces can lower a beam's best time (the update is strict).
            let below = visit.dist * (1.0 - 1e-6) - 1e-6;
            if visit.beams.iter().all(|&(lo, hi)| best[lo as usize..hi as usize].iter().all(|&b| b < below)) {
                continue;
            }
            let t = visit.tile as usize;
            // First the tile's runs a beam may enter (cheap tests), then their angular extents
            // in one loop without branches (it vectorises), then the beams.
            let mut count = 0;
            for r in &self.runs[self.run_start[t] as usize..self.run_start[t + 1] as usize] {
                let x_faces = r.kind & X_FACES != 0;
                // The origin's coordinates across and along the faces.
                let ((o_across, across), (o_along, along)) =
                    if x_faces { ((ix0, u0), (iy0, v0)) } else { ((iy0, v0), (ix0, u0)) };
                // The faces look towards the origin's side.
                let open =
                    if r.kind & FROM_BELOW != 0 { i64::from(r.cell) > o_across } else { i64::from(r.cell) < o_across };
                if !open {
                    continue;
                }
                // Offsets from the origin as the traversal computes them: its crossing time of
                // the line at index k is (k as f64 - u0) * inv_dx.
                let line = f64::from(r.line) - across;
                let (lo, hi) = (f64::from(r.first) - along, f64::from(r.last + 1) - along);
                let off = lo.max(-hi).max(0.0);
                if line * line + off * off > reach2 {
                    continue;
                }
                // A tile holds at most TILE_RUNS runs.
                runs.kind[count] = r.kind;
                runs.reach_up[count] = i64::from(r.last) >= o_along;
                runs.reach_down[count] = i64::from(r.first) <= o_along;
                runs.line[count] = line;
                runs.lo[count] = lo;
                runs.hi[count] = hi;
                count += 1;
            }
            runs.extents(count, a0, inv_inc);
            for c in 0..count {
                let kind = runs.kind[c];
                let (across, along) = if kind & X_FACES != 0 { (inv_dx, inv_dy) } else { (inv_dy, inv_dx) };
                let face = RunFace {
                    line: runs.line[c],
                    lo: runs.lo[c],
                    hi: runs.hi[c],
                    toward: if kind & FROM_BELOW != 0 { 1.0 } else { -1.0 },
                    reach_up: runs.reach_up[c],
                    reach_down: runs.reach_down[c],
                };
                let sweep = |lo: usize, hi: usize, best: &mut [f64]| {
                    if kind & X_FACES != 0 {
                        face.sweep::<false>(&mut best[lo..hi], &across[lo..hi], &along[lo..hi]);
                    } else {
                        face.sweep::<true>(&mut best[lo..hi], &across[lo..hi], &along[lo..hi]);
                    }
                };
                if runs.near[c] {
                    // Next to the origin the angular extent is wide: try every beam.
                    sweep(0, n, best);
                    continue;
                }
                let (x0, x1, below) = (runs.x0[c], runs.x1[c], runs.below[c]);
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

/// One face run as a beam meets it, relative to the origin [cells]: its faces on the line
/// `line` across the axis, from `lo` to `hi` along it; `toward` the sign a ray's motion across
/// the axis has towards the faces; whether the run has rows (columns) a ray moving up the axis
/// along the faces reaches (`reach_up`: one at or above the origin's), and moving down.
#[derive(Debug, Clone, Copy)]
struct RunFace {
    line: f64,
    lo: f64,
    hi: f64,
    toward: f64,
    reach_up: bool,
    reach_down: bool,
}

impl RunFace {
    /// Lowers each beam's `best` time to the time it enters a cell through these faces, given
    /// the beams' inverse direction components across the faces' axis and along it. With
    /// `CLOSED`, the faces lie on a line y = k, whose interval along x includes its upper end
    /// (the traversal steps in y first on a tie). Without branches, so that it vectorises.
    #[inline(always)]
    fn sweep<const CLOSED: bool>(&self, best: &mut [f64], across: &[f64], along: &[f64]) {
        // A ray that never moves along the axis stays in the origin's row: inside the run when
        // the run reaches both ways from it.
        let still = if self.reach_up && self.reach_down { f64::INFINITY } else { f64::NEG_INFINITY };
        for ((b, &c), &l) in best.iter_mut().zip(across).zip(along) {
            // The crossing time of the line, and the crossings into the first and out of the
            // last row (column) of the run the ray reaches, in its order: for a ray moving down
            // the axis they swap. A ray that starts in a row (column) of the run crosses the
            // line at t >= 0 (or -0.0), after a lower end at or below 0, so the rows it never
            // enters below need no case of their own; a ray that never moves along the axis
            // stays in the origin's row.
            let t = self.line * c;
            let (p, q) = (self.lo * l, self.hi * l);
            let first = if p < q { p } else { q };
            // Both ends are computed and one selected, and `best` is stored unconditionally:
            // branches on the beam's values would keep the loop from vectorising.
            let up = if self.reach_up { q } else { f64::NEG_INFINITY };
            let down = if self.reach_down { p } else { f64::NEG_INFINITY };
            let last = if l > 0.0 {
                up
            } else if l < 0.0 {
                down
            } else {
                still
            };
            let within = if CLOSED { t <= last } else { t < last };
            let enters = (c * self.toward > 0.0) & (first <= t) & within & (t < *b);
            *b = if enters { t } else { *b };
        }
    }
}

/// The beam ranges (at most three, ends exclusive, empty ones as (0, 0)) that hold every beam of
/// a scan of `n` beams from angle `a0` (in [0, 2 pi)) at `1 / inv_inc` apart that may cross a
/// face of the tile with lower-left corner (`bx`, `by`), seen from (`u0`, `v0`); `None` when no
/// beam may.
///
/// The tile lies within `TILE_RADIUS` of its centre, so (farther than that) within
/// asin(R / D) <= R / sqrt(D^2 - R^2) of the centre's direction; with the angular margin and
/// index rounding of the runs' extents, the ranges hold every beam that crosses a face of it.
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

/// Angular slack [rad] of the sweep caster's beam selection: far more than the error of
/// [`fast_atan2`] and of the beam directions' angles.
pub(super) const SWEEP_ANGLE_MARGIN: f64 = 1e-4;

/// The sweep caster's face runs by tile: tiles across, tiles up, each tile's start in the list
/// (and the end), and the list.
pub(super) fn face_runs(occ: &[u8], width: i64, height: i64) -> (i64, i64, Vec<u32>, Vec<FaceRun>) {
    const SIDE: usize = 1 << EDGE_TILE_SHIFT;
    let tile = SIDE as i64;
    let (tw, th) = ((width + tile - 1) >> EDGE_TILE_SHIFT, (height + tile - 1) >> EDGE_TILE_SHIFT);
    let at = |x: i64, y: i64| x >= 0 && y >= 0 && x < width && y < height && occ[(y * width + x) as usize] != 0;
    let mut start = Vec::with_capacity((tw * th + 1) as usize);
    let mut runs = Vec::new();
    // Per cell of a tile (x fastest): which of its faces are open, in the order of `kinds`.
    let mut open = [[false; 4]; TILE_CELLS];
    let kinds = [X_FACES | FROM_BELOW, X_FACES, FROM_BELOW, 0];
    for ty in 0..th {
        for tx in 0..tw {
            start.push(runs.len() as u32);
            let (x0, y0) = (tx * tile, ty * tile);
            let (nx, ny) = ((width - x0).min(tile) as usize, (height - y0).min(tile) as usize);
            let mut any = false;
            for j in 0..ny {
                for i in 0..nx {
                    let (x, y) = (x0 + i as i64, y0 + j as i64);
                    let o = &mut open[j * SIDE + i];
                    if at(x, y) {
                        *o = [!at(x - 1, y), !at(x + 1, y), !at(x, y - 1), !at(x, y + 1)];
                        any |= o.iter().any(|&f| f);
                    } else {
                        *o = [false; 4];
                    }
                }
            }
            if !any {
                continue;
            }
            // Along each column of the tile the runs open to the left, then to the right; along
            // each row, open below, then above.
            for (side, &kind) in kinds.iter().enumerate() {
                let x_faces = kind & X_FACES != 0;
                let (cells, steps) = if x_faces { (nx, ny) } else { (ny, nx) };
                for c in 0..cells {
                    let mut first: Option<usize> = None;
                    for k in 0..=steps {
                        let here = k < steps && open[if x_faces { k * SIDE + c } else { c * SIDE + k }][side];
                        if let Some(f) = first
                            && !here
                        {
                            let (cell, base) = if x_faces { (x0 + c as i64, y0) } else { (y0 + c as i64, x0) };
                            runs.push(FaceRun {
                                line: (if kind & FROM_BELOW != 0 { cell } else { cell + 1 }) as i32,
                                cell: cell as i32,
                                first: (base + f as i64) as i32,
                                last: (base + k as i64 - 1) as i32,
                                kind,
                            });
                            first = None;
                        }
                        if here && first.is_none() {
                            first = Some(k);
                        }
                    }
                }
            }
        }
    }
    start.push(runs.len() as u32);
    (tw, th, start, runs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_boundaries_are_one_run_per_side_and_tile() {
        // A 5 x 3 block in the first tile, and a wall one cell thick across the first two.
        let (w, h) = (40i64, 20i64);
        let mut occ = vec![0u8; (w * h) as usize];
        for y in 4..7 {
            for x in 2..7 {
                occ[(y * w + x) as usize] = 1;
            }
        }
        for x in 10..30 {
            occ[(12 * w + x) as usize] = 1;
        }
        let (tw, th, start, runs) = face_runs(&occ, w, h);
        assert_eq!((tw, th), (3, 2));
        let tile = |t: usize| -> Vec<(u8, i32, i32, i32, i32)> {
            runs[start[t] as usize..start[t + 1] as usize]
                .iter()
                .map(|r| (r.kind, r.line, r.cell, r.first, r.last))
                .collect()
        };
        let (left, right, down, up) = (X_FACES | FROM_BELOW, X_FACES, FROM_BELOW, 0);
        // (kind, line of the faces, column or row of the cells, first, last along the line)
        #[rustfmt::skip]
        let first_tile = [
            (left, 2, 2, 4, 6), (left, 10, 10, 12, 12),
            (right, 7, 6, 4, 6),
            (down, 4, 4, 2, 6), (down, 12, 12, 10, 15),
            (up, 7, 6, 2, 6), (up, 13, 12, 10, 15),
        ];
        assert_eq!(tile(0), first_tile);
        // The wall goes on in the second tile, without a face where it crosses the tile border.
        assert_eq!(tile(1), [(right, 30, 29, 12, 12), (down, 12, 12, 16, 29), (up, 13, 12, 16, 29)]);
        assert!((2..6).all(|t| tile(t).is_empty()));
    }
}
