//! The planning grid: static and dynamic obstacle layers and the inflated cost derived from them.
//!
//! Each cell has a flag byte (obstacle layers, unknown, near-wall) and a cost level byte:
//! [`OBSTACLE`] for an obstacle cell, [`LETHAL`] for a cell whose centre lies within the robot
//! radius of one, otherwise 0..=[`MAX_PENALTY`] decaying linearly with the distance to the nearest
//! obstacle. Distances are measured from the cell centre to the nearest point of the obstacle
//! cell's square, so a non-lethal cell centre keeps the robot's circle off the wall.
//!
//! Inflation is recomputed only inside the region whose obstacles changed since the last plan. It
//! stamps a precomputed kernel around each obstacle cell on the boundary of an obstacle (an
//! interior obstacle cell is never the nearest one to a free cell), keeping the maximum level.

use interfaces::map::{OCCUPIED, OccupancyMap, UNKNOWN};

use super::GlobalError;
use super::astar::STEPS;
use super::config::GlobalConfig;

/// Cost level of an obstacle cell (never entered).
pub(crate) const OBSTACLE: u8 = 255;
/// Cost level of a cell within the robot radius of an obstacle.
pub(crate) const LETHAL: u8 = 254;
/// Highest cost level of a traversable cell.
pub(crate) const MAX_PENALTY: u8 = 253;

/// Obstacle of the known map; rays never clear it.
pub(crate) const STATIC: u8 = 1 << 0;
/// Obstacle marked from a scan.
pub(crate) const DYNAMIC: u8 = 1 << 1;
/// Unknown in the known map.
pub(crate) const UNKNOWN_CELL: u8 = 1 << 2;
/// Centre within `robot_radius + resolution * sqrt(2) / 2` of an obstacle: a straight segment
/// crossing only cells without this flag keeps every point of it outside the robot radius.
pub(crate) const NEAR: u8 = 1 << 3;
const OBSTACLE_MASK: u8 = STATIC | DYNAMIC;

/// Tolerance of distance comparisons [m], so that e.g. 2 * 0.1 counts as exactly 0.2.
const DIST_EPS: f64 = 1e-9;

/// Finest known-map resolution accepted [m/cell]: a millimetre, finer than any map a robot uses.
pub(crate) const MIN_MAP_RESOLUTION: f64 = 1e-3;
/// Coarsest known-map resolution accepted [m/cell].
pub(crate) const MAX_MAP_RESOLUTION: f64 = 100.0;

/// An inclusive rectangle of cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct CellRect {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl CellRect {
    fn cell(x: usize, y: usize) -> Self {
        Self { x0: x, y0: y, x1: x, y1: y }
    }

    fn include(&mut self, x: usize, y: usize) {
        self.x0 = self.x0.min(x);
        self.y0 = self.y0.min(y);
        self.x1 = self.x1.max(x);
        self.y1 = self.y1.max(y);
    }

    /// Grown by `by` cells on every side, clipped to a `width` x `height` grid.
    fn grown(self, by: usize, width: usize, height: usize) -> Self {
        Self {
            x0: self.x0.saturating_sub(by),
            y0: self.y0.saturating_sub(by),
            x1: (self.x1 + by).min(width - 1),
            y1: (self.y1 + by).min(height - 1),
        }
    }

    fn contains(&self, x: i64, y: i64) -> bool {
        x >= self.x0 as i64 && x <= self.x1 as i64 && y >= self.y0 as i64 && y <= self.y1 as i64
    }
}

#[derive(Debug, Clone, Copy)]
struct KernelCell {
    dx: i32,
    dy: i32,
    level: u8,
    near: bool,
}

/// Counts of one [`update_obstacles`](super::GlobalPlanner::update_obstacles) call.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ObstacleUpdate {
    /// Cells newly marked as obstacles.
    pub marked: u32,
    /// Marked cells cleared by rays.
    pub cleared: u32,
    /// Points that were not finite or fell outside the grid (rays still clear up to the edge).
    pub ignored: u32,
}

/// Geometry and layers of the planning grid.
pub(crate) struct CostGrid {
    width: usize,
    height: usize,
    resolution: f64,
    origin: (f64, f64),
    flags: Vec<u8>,
    level: Vec<u8>,
    /// Where in its cell the return that last marked it lay: x and y in 256ths of a cell (low
    /// and high byte), so that a ray clears the mark only if it passes by that point.
    hit: Vec<u16>,
    /// [`GlobalConfig::clear_ray_reach`] in cells.
    clear_reach: f64,
    kernel: Vec<KernelCell>,
    /// Largest |dx| or |dy| of the kernel [cells].
    reach: usize,
    /// Cells whose obstacle state changed since the last inflation.
    dirty: Option<CellRect>,
    /// Step cost factor by cost level (lethal cells only when leaving lethal space).
    multiplier: [f32; 256],
    unknown_cost: f32,
    /// Per cell, the cost factor of a step into it ([`CostGrid::multiplier`]), and the steps of
    /// [`STEPS`] the search may take out of it (bit k for step k): kept with the levels, so that
    /// an expansion reads one byte per cell instead of the levels of up to three cells per step.
    step_cost: Vec<f32>,
    moves: Vec<u8>,
}

/// A vector of `n` copies of `fill`, or an error instead of an abort when memory is short.
pub(crate) fn filled_vec<T: Clone>(n: usize, fill: T) -> Result<Vec<T>, GlobalError> {
    let mut v = empty_vec(n)?;
    v.resize(n, fill);
    Ok(v)
}

/// An empty vector with room for exactly `n` elements.
pub(crate) fn empty_vec<T>(n: usize) -> Result<Vec<T>, GlobalError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| GlobalError::OutOfMemory { bytes: n.saturating_mul(size_of::<T>()) as u64 })?;
    Ok(v)
}

impl CostGrid {
    /// The grid over the known map (resampled), or an empty window centred on `center`.
    pub fn new(cfg: &GlobalConfig, known: Option<&OccupancyMap>, center: (f64, f64)) -> Result<Self, GlobalError> {
        let res = cfg.resolution;
        let (origin, extent) = match known {
            Some(map) => {
                let (ox, oy) = map.origin();
                let mres = map.resolution();
                if !(mres.is_finite() && mres > 0.0 && ox.is_finite() && oy.is_finite()) {
                    return Err(GlobalError::InvalidMap(format!(
                        "resolution {mres} and origin ({ox}, {oy}) must be finite, resolution positive"
                    )));
                }
                if !(MIN_MAP_RESOLUTION..=MAX_MAP_RESOLUTION).contains(&mres) {
                    return Err(GlobalError::InvalidMap(format!(
                        "resolution {mres} m/cell is outside [{MIN_MAP_RESOLUTION}, {MAX_MAP_RESOLUTION}] m/cell"
                    )));
                }
                if map.width() == 0 || map.height() == 0 || map.cells().len() != map.width() * map.height() {
                    return Err(GlobalError::InvalidMap(format!("map of {} x {} cells", map.width(), map.height())));
                }
                ((ox, oy), (map.width() as f64 * mres, map.height() as f64 * mres))
            }
            None => {
                if !(center.0.is_finite() && center.1.is_finite()) {
                    return Err(GlobalError::InvalidCenter { x: center.0, y: center.1 });
                }
                let half = (cfg.window_size / res).ceil() * res / 2.0;
                ((center.0 - half, center.1 - half), (2.0 * half, 2.0 * half))
            }
        };
        // Cell counts as f64 first: a huge map must be refused, not wrapped.
        let w = (extent.0 / res - DIST_EPS).ceil().max(1.0);
        let h = (extent.1 / res - DIST_EPS).ceil().max(1.0);
        if (w * h).is_nan() || w * h > cfg.max_cells as f64 {
            return Err(GlobalError::TooLarge { width: w, height: h, max_cells: cfg.max_cells });
        }
        let (width, height) = (w as usize, h as usize);
        let n = width * height;

        let mut flags = filled_vec(n, 0u8)?;
        if let Some(map) = known {
            resample(map, res, width, height, &mut flags);
        }
        let (kernel, reach) = build_kernel(cfg)?;
        let mut multiplier = [0f32; 256];
        for (lvl, m) in multiplier.iter_mut().enumerate().take(MAX_PENALTY as usize + 1) {
            *m = (1.0 + cfg.cost_scale * lvl as f64 / MAX_PENALTY as f64) as f32;
        }
        // Inside lethal space the steps cost double the highest penalty: a start there leaves by
        // the shortest way out rather than sliding along the wall.
        multiplier[LETHAL as usize] = (2.0 * (1.0 + cfg.cost_scale)) as f32;
        multiplier[OBSTACLE as usize] = f32::INFINITY;

        let mut grid = Self {
            width,
            height,
            resolution: res,
            origin,
            flags,
            level: filled_vec(n, 0u8)?,
            hit: filled_vec(n, CELL_CENTRE)?,
            clear_reach: cfg.clear_ray_reach / res,
            kernel,
            reach,
            dirty: Some(CellRect { x0: 0, y0: 0, x1: width - 1, y1: height - 1 }),
            multiplier,
            unknown_cost: cfg.unknown_cost as f32,
            step_cost: filled_vec(n, 0.0f32)?,
            moves: filled_vec(n, 0u8)?,
        };
        grid.inflate_dirty();
        Ok(grid)
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    pub fn origin(&self) -> (f64, f64) {
        self.origin
    }

    pub fn len(&self) -> usize {
        self.flags.len()
    }

    /// Cell of a world point, `None` if not finite or outside the grid.
    #[inline]
    pub fn cell_of(&self, p: (f64, f64)) -> Option<(usize, usize)> {
        let u = (p.0 - self.origin.0) / self.resolution;
        let v = (p.1 - self.origin.1) / self.resolution;
        // The negated comparison also refuses NaN.
        if !(u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64) {
            return None;
        }
        Some(((u as usize).min(self.width - 1), (v as usize).min(self.height - 1)))
    }

    #[inline]
    pub fn index(&self, x: usize, y: usize) -> usize {
        y * self.width + x
    }

    #[inline]
    pub fn coords(&self, i: usize) -> (usize, usize) {
        (i % self.width, i / self.width)
    }

    /// World position of the centre of cell `i`.
    #[inline]
    pub fn center(&self, i: usize) -> (f64, f64) {
        let (x, y) = self.coords(i);
        (self.origin.0 + (x as f64 + 0.5) * self.resolution, self.origin.1 + (y as f64 + 0.5) * self.resolution)
    }

    #[inline]
    pub fn level(&self, i: usize) -> u8 {
        self.level[i]
    }

    #[inline]
    pub fn flags(&self, i: usize) -> u8 {
        self.flags[i]
    }

    /// Step cost factor of entering cell `i` (infinite for an obstacle).
    #[inline]
    pub fn multiplier(&self, i: usize) -> f32 {
        self.step_cost[i]
    }

    /// The steps the search may take out of cell `i` (bit k for [`STEPS`]`[k]`): into the grid,
    /// never into an obstacle, into lethal space only from lethal space, and diagonally only
    /// where it may enter both cells beside the step (no corner cutting).
    #[inline]
    pub fn moves(&self, i: usize) -> u8 {
        self.moves[i]
    }

    /// Recomputes `step_cost` and `moves` on `rect` from the levels.
    fn refresh_moves(&mut self, rect: CellRect) {
        let (w, h) = (self.width, self.height);
        for y in rect.y0..=rect.y1 {
            for x in rect.x0..=rect.x1 {
                let i = y * w + x;
                let m = self.multiplier[self.level[i] as usize];
                self.step_cost[i] = if self.flags[i] & UNKNOWN_CELL != 0 { m + self.unknown_cost } else { m };
                self.moves[i] = if x > 0 && y > 0 && x + 1 < w && y + 1 < h && self.level[i] < LETHAL {
                    // The common case, without branches: inside the grid, from a cell outside
                    // lethal space, which may enter exactly the cells outside lethal space.
                    let open = |j: usize| u8::from(self.level[j] < LETHAL);
                    let (e, n, west, s) = (open(i + 1), open(i + w), open(i - 1), open(i - w));
                    let (ne, nw, sw, se) = (open(i + w + 1), open(i + w - 1), open(i - w - 1), open(i - w + 1));
                    // Bits in STEPS order: E, N, W, S, then NE, NW, SW, SE with their two sides.
                    e | n << 1
                        | west << 2
                        | s << 3
                        | (ne & e & n) << 4
                        | (nw & west & n) << 5
                        | (sw & west & s) << 6
                        | (se & e & s) << 7
                } else {
                    self.moves_of(x, y)
                };
            }
        }
    }

    /// The steps the search may take out of cell (`x`, `y`), by the rules of [`CostGrid::moves`].
    fn moves_of(&self, x: usize, y: usize) -> u8 {
        let (w, h) = (self.width as i64, self.height as i64);
        let from_lethal = self.level[y * self.width + x] >= LETHAL;
        let enterable = |cx: i64, cy: i64| match self.level[(cy * w + cx) as usize] {
            OBSTACLE => false,
            LETHAL => from_lethal,
            _ => true,
        };
        let (cx, cy) = (x as i64, y as i64);
        let mut moves = 0u8;
        for (step, &(dx, dy, _)) in STEPS.iter().enumerate() {
            let (nx, ny) = (cx + dx as i64, cy + dy as i64);
            if nx < 0 || ny < 0 || nx >= w || ny >= h || !enterable(nx, ny) {
                continue;
            }
            if dx != 0 && dy != 0 && !(enterable(nx, cy) && enterable(cx, ny)) {
                continue;
            }
            moves |= 1 << step;
        }
        moves
    }

    /// Recomputes the cost levels where obstacles changed since the last call.
    pub fn inflate_dirty(&mut self) {
        let Some(dirty) = self.dirty.take() else {
            return;
        };
        let (w, h) = (self.width, self.height);
        // Levels can change within the kernel's reach of a changed cell, and depend on the
        // obstacles within the reach of those.
        let target = dirty.grown(self.reach, w, h);
        let sources = target.grown(self.reach, w, h);
        for y in target.y0..=target.y1 {
            let row = y * w;
            for i in row + target.x0..=row + target.x1 {
                self.flags[i] &= !NEAR;
                self.level[i] = if self.flags[i] & OBSTACLE_MASK != 0 { OBSTACLE } else { 0 };
            }
        }
        for y in sources.y0..=sources.y1 {
            for x in sources.x0..=sources.x1 {
                if self.is_boundary_obstacle(x, y) {
                    self.stamp(x, y, &target);
                }
            }
        }
        // A cell's moves depend on its neighbours' levels too.
        self.refresh_moves(target.grown(1, w, h));
    }

    fn is_obstacle_at(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.flags[y as usize * self.width + x as usize] & OBSTACLE_MASK != 0
    }

    fn is_boundary_obstacle(&self, x: usize, y: usize) -> bool {
        if self.flags[self.index(x, y)] & OBSTACLE_MASK == 0 {
            return false;
        }
        let (x, y) = (x as i64, y as i64);
        // Cells beyond the grid count as free: conservative, the stamp is clipped anyway.
        !(self.is_obstacle_at(x - 1, y)
            && self.is_obstacle_at(x + 1, y)
            && self.is_obstacle_at(x, y - 1)
            && self.is_obstacle_at(x, y + 1))
    }

    fn stamp(&mut self, x: usize, y: usize, target: &CellRect) {
        for k in &self.kernel {
            let (cx, cy) = (x as i64 + k.dx as i64, y as i64 + k.dy as i64);
            if !target.contains(cx, cy) {
                continue;
            }
            let i = cy as usize * self.width + cx as usize;
            if k.level > self.level[i] {
                self.level[i] = k.level;
            }
            if k.near {
                self.flags[i] |= NEAR;
            }
        }
    }

    fn mark_dirty(&mut self, x: usize, y: usize) {
        match &mut self.dirty {
            Some(r) => r.include(x, y),
            None => self.dirty = Some(CellRect::cell(x, y)),
        }
    }

    /// Marks cell (x, y) as a scan obstacle at its centre; true if it was not an obstacle before.
    #[cfg(test)]
    pub fn mark(&mut self, x: usize, y: usize) -> bool {
        let i = self.index(x, y);
        self.hit[i] = CELL_CENTRE;
        self.set_dynamic(x, y)
    }

    /// Marks a scan obstacle at world point `p`, which lies in cell (x, y): as
    /// [`mark`](Self::mark), remembering where in the cell the return lay.
    pub fn mark_at(&mut self, x: usize, y: usize, p: (f64, f64)) -> bool {
        let i = self.index(x, y);
        let sub = |v: f64, c: usize| (((v - c as f64) * 256.0) as i64).clamp(0, 255) as u16;
        let (u, v) = ((p.0 - self.origin.0) / self.resolution, (p.1 - self.origin.1) / self.resolution);
        self.hit[i] = sub(u, x) | (sub(v, y) << 8);
        self.set_dynamic(x, y)
    }

    /// Sets the scan-obstacle flag of (x, y); true if it was not set and no known wall is there.
    fn set_dynamic(&mut self, x: usize, y: usize) -> bool {
        let i = self.index(x, y);
        if self.flags[i] & OBSTACLE_MASK != 0 {
            return false;
        }
        self.flags[i] |= DYNAMIC;
        self.mark_dirty(x, y);
        true
    }

    /// Clears a scan obstacle at (x, y) (never a known wall); true if one was cleared.
    pub fn clear(&mut self, x: usize, y: usize) -> bool {
        let i = self.index(x, y);
        if self.flags[i] & DYNAMIC == 0 {
            return false;
        }
        self.flags[i] &= !DYNAMIC;
        // A known wall under the mark stays: the cost does not change.
        if self.flags[i] & STATIC == 0 {
            self.mark_dirty(x, y);
        }
        true
    }

    /// Removes every scan obstacle.
    pub fn clear_all_dynamic(&mut self) {
        for y in 0..self.height {
            for x in 0..self.width {
                self.clear(x, y);
            }
        }
    }

    /// Clears scan obstacles on the cells of the ray from `from` to `to`, stopping before the cell
    /// of `to` when `keep_end` (a return: the end cell is the obstacle), and only where the ray
    /// passes within `global.clear_ray_reach` of the return that marked the cell. The ray is
    /// clipped to the grid first, so any finite or infinite input takes at most width + height
    /// steps.
    pub fn clear_ray(&mut self, from: (f64, f64), to: (f64, f64), keep_end: bool) -> u32 {
        let res = self.resolution;
        let a = ((from.0 - self.origin.0) / res, (from.1 - self.origin.1) / res);
        let b = ((to.0 - self.origin.0) / res, (to.1 - self.origin.1) / res);
        let Some(Clipped { a, b, end_clipped }) = clip_segment(a, b, self.width as f64, self.height as f64) else {
            return 0;
        };
        let cell =
            |p: (f64, f64)| ((p.0 as usize).min(self.width - 1) as i64, (p.1 as usize).min(self.height - 1) as i64);
        let (mut x, mut y) = cell(a);
        let end = cell(b);
        let keep_end = keep_end && !end_clipped;
        // Amanatides-Woo traversal of every cell the segment crosses, from the exact end points
        // (a line between cell centres would miss cells at the edge of a doorway).
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let sign = |d: f64| {
            if d > 0.0 {
                1
            } else if d < 0.0 {
                -1
            } else {
                0
            }
        };
        let (sx, sy) = (sign(dx), sign(dy));
        let boundary_t = |p: f64, c: i64, d: f64| {
            if d > 0.0 {
                ((c + 1) as f64 - p) / d
            } else if d < 0.0 {
                (p - c as f64) / -d
            } else {
                f64::INFINITY
            }
        };
        let (mut t_x, mut t_y) = (boundary_t(a.0, x, dx), boundary_t(a.1, y, dy));
        let (dt_x, dt_y) = (1.0 / dx.abs(), 1.0 / dy.abs());
        let mut cleared = 0;
        let len = dx.hypot(dy);
        // Each step moves one cell towards the end cell; the bound holds even if rounding makes
        // the walk miss it.
        for _ in 0..=(end.0 - x).abs() + (end.1 - y).abs() {
            let is_end = (x, y) == end;
            let inside = x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height;
            // Most cells hold no scan obstacle: the flag first, the geometry only for a mark.
            if inside
                && !(is_end && keep_end)
                && self.flags[self.index(x as usize, y as usize)] & DYNAMIC != 0
                && self.ray_meets_hit(x as usize, y as usize, a, (dx, dy), len)
                && self.clear(x as usize, y as usize)
            {
                cleared += 1;
            }
            if is_end {
                break;
            }
            if t_x <= t_y {
                x += sx;
                t_x += dt_x;
            } else {
                y += sy;
                t_y += dt_y;
            }
        }
        cleared
    }

    /// True if the ray from `a` along `d` (length `len`, grid units) passes within the clearing
    /// reach of the return recorded in cell (x, y). A zero-length ray meets everything.
    fn ray_meets_hit(&self, x: usize, y: usize, a: (f64, f64), d: (f64, f64), len: f64) -> bool {
        if len <= 0.0 {
            return true;
        }
        let h = self.hit[self.index(x, y)];
        let px = x as f64 + (f64::from(h & 0xff) + 0.5) / 256.0 - a.0;
        let py = y as f64 + (f64::from(h >> 8) + 0.5) / 256.0 - a.1;
        (d.0 * py - d.1 * px).abs() / len <= self.clear_reach
    }
}

/// [`CostGrid::hit`] of a cell marked without a return's position: its centre.
const CELL_CENTRE: u16 = 0x8080;

/// Or-combines the known map's cells into planning cells: occupied if any overlapping map cell
/// is, unknown if all of them are.
fn resample(map: &OccupancyMap, res: f64, width: usize, height: usize, flags: &mut [u8]) {
    let mres = map.resolution();
    // Map cell range [lo, hi) overlapping [a, b) in metres from the origin (at least one cell);
    // the tolerance keeps equal resolutions from spilling into the neighbouring cell through
    // rounding. Clipped to the map: cells outside it are unknown anyway, and a grid cell much
    // larger than the map's cells must not loop over millions of cells beyond its edge.
    let span = |a: f64, b: f64, cells: usize| {
        let lo = (a / mres + 1e-6).floor() as i64;
        let hi = ((b / mres - 1e-6).ceil() as i64).max(lo.saturating_add(1));
        (lo.clamp(0, cells as i64), hi.clamp(0, cells as i64))
    };
    for py in 0..height {
        let (my0, my1) = span(py as f64 * res, (py + 1) as f64 * res, map.height());
        for px in 0..width {
            let (mx0, mx1) = span(px as f64 * res, (px + 1) as f64 * res, map.width());
            let (mut occupied, mut all_unknown) = (false, true);
            for my in my0..my1 {
                for mx in mx0..mx1 {
                    match map.get(mx, my) {
                        OCCUPIED => occupied = true,
                        UNKNOWN => {}
                        _ => all_unknown = false,
                    }
                }
            }
            flags[py * width + px] = if occupied {
                STATIC
            } else if all_unknown {
                UNKNOWN_CELL
            } else {
                0
            };
        }
    }
}

/// The stamp around one obstacle cell and its reach in cells.
fn build_kernel(cfg: &GlobalConfig) -> Result<(Vec<KernelCell>, usize), GlobalError> {
    let res = cfg.resolution;
    let lethal = cfg.robot_radius;
    let zero = cfg.inflation_radius;
    let near = lethal + res * std::f64::consts::FRAC_1_SQRT_2;
    let reach = ((zero.max(near) / res).ceil() as usize) + 1;
    let side = 2 * reach + 1;
    let mut kernel = empty_vec(side * side)?;
    let r = reach as i32;
    for dy in -r..=r {
        for dx in -r..=r {
            if dx == 0 && dy == 0 {
                continue;
            }
            // Centre of the cell to the nearest point of the obstacle cell's square.
            let ex = (dx.abs() as f64 - 0.5).max(0.0) * res;
            let ey = (dy.abs() as f64 - 0.5).max(0.0) * res;
            let d = ex.hypot(ey);
            let level = if d <= lethal + DIST_EPS {
                LETHAL
            } else if d < zero - DIST_EPS {
                let t = (zero - d) / (zero - lethal);
                ((t * MAX_PENALTY as f64).ceil() as u8).clamp(1, MAX_PENALTY)
            } else {
                0
            };
            let is_near = d <= near + DIST_EPS;
            if level > 0 || is_near {
                kernel.push(KernelCell { dx, dy, level, near: is_near });
            }
        }
    }
    Ok((kernel, reach))
}

/// A segment clipped to the grid, in cell units.
struct Clipped {
    a: (f64, f64),
    b: (f64, f64),
    /// The original end lay outside the grid.
    end_clipped: bool,
}

/// Clips segment a-b to the rectangle [0, w) x [0, h) (Liang-Barsky); `None` if the segment
/// misses the rectangle or is not finite.
fn clip_segment(a: (f64, f64), b: (f64, f64), w: f64, h: f64) -> Option<Clipped> {
    if !(a.0.is_finite() && a.1.is_finite()) || b.0.is_nan() || b.1.is_nan() {
        return None;
    }
    // An infinitely far end (a ray without a return reported as infinity) is pulled in to a point
    // well beyond the grid along the same direction.
    let far = 4.0 * (w + h);
    let pull = |v: f64| if v.is_finite() { v } else { v.signum() * far };
    let b = (pull(b.0), pull(b.1));
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    if !(dx.is_finite() && dy.is_finite()) {
        return None;
    }
    // Just inside the far edges so that the end cell is the last row or column.
    let (xmax, ymax) = (w * (1.0 - 1e-12), h * (1.0 - 1e-12));
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0), (dx, xmax - a.0), (-dy, a.1), (dy, ymax - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| ((a.0 + t * dx).clamp(0.0, xmax), (a.1 + t * dy).clamp(0.0, ymax));
    Some(Clipped { a: at(t0), b: at(t1), end_clipped: t1 < 1.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cfg() -> GlobalConfig {
        GlobalConfig { window_size: 6.0, ..GlobalConfig::default() }
    }

    fn level_at(g: &CostGrid, p: (f64, f64)) -> u8 {
        let (x, y) = g.cell_of(p).unwrap();
        g.level(g.index(x, y))
    }

    /// Reference: the kernel stamped around every obstacle cell of the whole grid.
    fn expected_levels(g: &CostGrid, cfg: &GlobalConfig) -> Vec<u8> {
        let (kernel, _) = build_kernel(cfg).unwrap();
        let mut levels = vec![0u8; g.len()];
        for i in (0..g.len()).filter(|&i| g.flags(i) & OBSTACLE_MASK != 0) {
            let (x, y) = g.coords(i);
            for k in &kernel {
                let (cx, cy) = (x as i64 + k.dx as i64, y as i64 + k.dy as i64);
                if cx >= 0 && cy >= 0 && (cx as usize) < g.width() && (cy as usize) < g.height() {
                    let j = g.index(cx as usize, cy as usize);
                    levels[j] = levels[j].max(k.level);
                }
            }
        }
        for (i, l) in levels.iter_mut().enumerate() {
            if g.flags(i) & OBSTACLE_MASK != 0 {
                *l = OBSTACLE;
            }
        }
        levels
    }

    #[test]
    fn inflation_cost_is_monotone_in_distance() {
        let c = cfg();
        let mut g = CostGrid::new(&c, None, (0.0, 0.0)).unwrap();
        let (x, y) = g.cell_of((0.05, 0.05)).unwrap();
        g.mark(x, y);
        g.inflate_dirty();
        let mut previous = OBSTACLE;
        // Along +x, +y and the diagonal: never increasing, lethal within the robot radius of the
        // obstacle's square, zero from the inflation radius on.
        for dir in [(1.0, 0.0), (0.0, 1.0), (std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2)] {
            previous = OBSTACLE;
            for step in 0..30 {
                let d = step as f64 * 0.1;
                let lvl = level_at(&g, (0.05 + d * dir.0, 0.05 + d * dir.1));
                assert!(lvl <= previous, "level rises at {d} m along {dir:?}");
                previous = lvl;
            }
        }
        assert_eq!(previous, 0);
        assert_eq!(level_at(&g, (0.25, 0.05)), LETHAL, "0.15 m from the square: lethal");
        assert!(level_at(&g, (0.35, 0.05)) < LETHAL, "0.25 m from the square: not lethal");
        assert!(level_at(&g, (0.35, 0.05)) > level_at(&g, (0.45, 0.05)));
        assert!(level_at(&g, (0.55, 0.05)) > 0, "0.45 m from the square: some cost");
        assert_eq!(level_at(&g, (0.65, 0.05)), 0, "0.55 m from the square: no cost");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(32))]
        /// The moves kept with the levels are the rules applied to the levels, at the borders,
        /// in lethal space and in obstacles too, after construction and after an update.
        #[test]
        fn kept_moves_follow_the_levels(
            walls in proptest::collection::vec((0i64..24, 0i64..24), 0..40),
            marks in proptest::collection::vec((0usize..24, 0usize..24), 0..20),
        ) {
            let mut map = OccupancyMap::new(24, 24, 0.1, 0.0, 0.0, interfaces::map::FREE);
            for &(x, y) in &walls {
                map.set(x, y, OCCUPIED);
            }
            let mut g = CostGrid::new(&cfg(), Some(&map), (0.0, 0.0)).unwrap();
            let check = |g: &CostGrid| {
                for i in 0..g.len() {
                    let (x, y) = g.coords(i);
                    prop_assert_eq!(g.moves(i), g.moves_of(x, y), "cell ({}, {})", x, y);
                    let m = g.multiplier[g.level(i) as usize];
                    let m = if g.flags(i) & UNKNOWN_CELL != 0 { m + g.unknown_cost } else { m };
                    prop_assert_eq!(g.multiplier(i).to_bits(), m.to_bits());
                }
                Ok(())
            };
            check(&g)?;
            for &(x, y) in &marks {
                g.mark(x, y);
            }
            g.inflate_dirty();
            check(&g)?;
        }
    }

    #[test]
    fn resampling_marks_a_planning_cell_occupied_if_any_map_cell_is() {
        let mut map = OccupancyMap::new(20, 20, 0.05, 0.0, 0.0, UNKNOWN);
        map.set(3, 3, OCCUPIED); // in planning cell (1, 1)
        map.set(10, 0, interfaces::map::FREE); // makes planning cell (5, 0) known
        let c = GlobalConfig { robot_radius: 0.0, inflation_radius: 0.0, ..cfg() };
        let g = CostGrid::new(&c, Some(&map), (f64::NAN, 0.0)).unwrap();
        assert_eq!((g.width(), g.height()), (10, 10));
        assert_eq!(g.flags(g.index(1, 1)), STATIC);
        assert_eq!(g.flags(g.index(2, 1)) & STATIC, 0);
        assert_eq!(g.flags(g.index(5, 0)), 0);
        assert_eq!(g.flags(g.index(4, 0)), UNKNOWN_CELL);
        // Same resolution: one to one, no spill into neighbours.
        let c = GlobalConfig { resolution: 0.05, ..c };
        let g = CostGrid::new(&c, Some(&map), (0.0, 0.0)).unwrap();
        let occupied = (0..g.len()).filter(|&i| g.flags(i) & STATIC != 0).count();
        assert_eq!(occupied, 1);
    }

    #[test]
    fn rays_clear_scan_marks_but_not_known_walls() {
        let mut map = OccupancyMap::new(60, 60, 0.1, -3.0, -3.0, interfaces::map::FREE);
        map.set(40, 30, OCCUPIED);
        let mut g = CostGrid::new(&cfg(), Some(&map), (0.0, 0.0)).unwrap();
        let wall = g.index(40, 30);
        for x in 31..=45 {
            g.mark(x, 30);
        }
        // A ray along y = 0.05 from x = 0 to a return at x = 1.45: clears 31..=43 except the known
        // wall (12 cells), keeps the end cell 44 and the cell 45 beyond.
        let cleared = g.clear_ray((0.05, 0.05), (1.45, 0.05), true);
        assert_eq!(cleared, 12);
        assert_eq!(g.flags(wall) & STATIC, STATIC);
        assert_ne!(g.flags(g.index(44, 30)) & DYNAMIC, 0);
        assert_ne!(g.flags(g.index(45, 30)) & DYNAMIC, 0);
        assert_eq!(g.flags(g.index(35, 30)) & DYNAMIC, 0);
        // Without a return the end cell is cleared as well.
        assert_eq!(g.clear_ray((0.05, 0.05), (1.45, 0.05), false), 1);
    }

    #[test]
    fn a_ray_clears_a_mark_only_where_it_passes_by_the_return() {
        // Window grid centred on the origin; the cell holding (1.02, 0.02) has the return there.
        let mut g = CostGrid::new(&cfg(), None, (0.0, 0.0)).unwrap();
        let p = (1.02, 0.02);
        let (x, y) = g.cell_of(p).unwrap();
        let i = g.index(x, y);
        assert!(g.mark_at(x, y, p));
        // A ray to a return 2 m ahead that crosses the cell 3 cm beside the return (a ray
        // grazing a post's edge) leaves the mark.
        assert_eq!(g.clear_ray((0.0, 0.05), (2.0, 0.05), true), 0);
        assert_ne!(g.flags(i) & DYNAMIC, 0, "grazing ray: kept");
        // One through the return's position clears it.
        assert_eq!(g.clear_ray((0.0, 0.0), (2.0, 0.0392), true), 1);
        assert_eq!(g.flags(i) & DYNAMIC, 0, "ray through the return: cleared");
    }

    #[test]
    fn rays_are_clipped_to_the_grid() {
        let mut g = CostGrid::new(&cfg(), None, (0.0, 0.0)).unwrap();
        for x in 0..g.width() {
            g.mark(x, 30);
        }
        let n = g.clear_ray((-50.0, 0.05), (f64::INFINITY, 0.05), true);
        assert_eq!(n as usize, g.width(), "the far end was cut off, so every cell is cleared");
        assert_eq!(g.clear_ray((0.0, 0.0), (f64::NAN, 1.0), false), 0);
        assert_eq!(g.clear_ray((100.0, 100.0), (200.0, 100.0), false), 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

        #[test]
        fn incremental_inflation_equals_a_full_recomputation(
            ops in proptest::collection::vec((0usize..40, 0usize..40, any::<bool>()), 1..40),
            walls in proptest::collection::vec((0i64..40, 0i64..40), 0..20),
        ) {
            let mut map = OccupancyMap::new(40, 40, 0.1, 0.0, 0.0, interfaces::map::FREE);
            for &(x, y) in &walls {
                map.set(x, y, OCCUPIED);
            }
            let c = cfg();
            let mut g = CostGrid::new(&c, Some(&map), (0.0, 0.0)).unwrap();
            // Inflate after every few operations, as plans interleave with scans.
            for (n, &(x, y, add)) in ops.iter().enumerate() {
                if add { g.mark(x, y); } else { g.clear(x, y); }
                if n % 3 == 0 { g.inflate_dirty(); }
            }
            g.inflate_dirty();
            prop_assert_eq!(&g.level, &expected_levels(&g, &c));
        }

        #[test]
        fn ray_clearing_never_panics_and_stays_bounded(
            a in (any::<f64>(), any::<f64>()),
            b in (any::<f64>(), any::<f64>()),
            keep in any::<bool>(),
        ) {
            let mut g = CostGrid::new(&cfg(), None, (0.0, 0.0)).unwrap();
            let n = g.clear_ray(a, b, keep);
            prop_assert_eq!(n, 0, "nothing was marked");
            let near = ((a.0 % 5.0), (a.1 % 5.0));
            g.clear_ray(near, b, keep);
        }
    }
}
