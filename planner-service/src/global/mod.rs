//! The global planner: A* on an inflated grid from the known map and the scans.
//!
//! The planning grid covers the known map (resampled to [`GlobalConfig::resolution`]; cells of
//! unknown occupancy are traversable) or, without one, a square window around the robot's start.
//! Scans mark obstacles in a separate layer that rays clear again; the known walls stay. Cells
//! within the robot radius of an obstacle are lethal, and the step cost rises towards them over
//! the inflation radius, so paths keep clear of walls where there is room.
//!
//! Every buffer is allocated in [`GlobalPlanner::new`]; [`update_obstacles`] and [`plan`] never
//! allocate, so the daemon's global thread (not the planning thread, which only exchanges
//! requests and results with it) runs them with zero heap allocations. Memory is
//! [`BYTES_PER_CELL`] per grid cell (the office map of the benchmark, 920 x 655 cells at 0.1 m,
//! takes about 35 MB).
//!
//! The navigator asks for a plan for a new goal, every [`GlobalConfig::replan_period`], and
//! sooner (at most every quarter period) while the local planner finds no feasible gap; it feeds
//! the local planner the goal [`local_goal`] picks from the path.
//!
//! [`update_obstacles`]: GlobalPlanner::update_obstacles
//! [`plan`]: GlobalPlanner::plan

mod astar;
mod config;
mod grid;
mod path;

use interfaces::map::OccupancyMap;
use thiserror::Error;

pub use config::GlobalConfig;
pub use grid::ObstacleUpdate;
pub use path::local_goal;

use astar::Search;
use grid::{CostGrid, LETHAL, empty_vec};

/// Heap memory per planning cell \[bytes\]: layers (2), the step cost and allowed moves derived
/// from them (5), A* state (g 4, stamp 4, heap position 4, parent 1, open-list entry 16), where in
/// the cell its last return lay (2) and the path buffers (cell 4, world point 16).
pub const BYTES_PER_CELL: usize = 58;

/// The planner could not be built.
#[derive(Debug, Error)]
pub enum GlobalError {
    /// The configuration is invalid (the message names the field).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The known map cannot be used.
    #[error("known map unusable: {0}")]
    InvalidMap(String),
    /// Without a known map the grid is centred on the robot's start, which must be finite.
    #[error("grid centre ({x}, {y}) is not finite")]
    InvalidCenter {
        /// \[m\]
        x: f64,
        /// \[m\]
        y: f64,
    },
    /// The grid would exceed `global.max_cells`.
    #[error(
        "planning grid of {width} x {height} cells exceeds global.max_cells = {max_cells}: \
         raise global.resolution or global.max_cells, or shrink the map or global.window_size"
    )]
    TooLarge {
        /// \[cells\]
        width: f64,
        /// \[cells\]
        height: f64,
        /// The limit \[cells\].
        max_cells: u64,
    },
    /// A buffer could not be allocated.
    #[error("cannot allocate {bytes} bytes for the planning grid")]
    OutOfMemory {
        /// Size of the failed allocation \[bytes\].
        bytes: u64,
    },
}

/// No path could be planned.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlanError {
    /// The start is outside the planning grid (or not finite).
    #[error("start ({x}, {y}) is outside the planning grid or not finite")]
    StartOutsideGrid {
        /// \[m\]
        x: f64,
        /// \[m\]
        y: f64,
    },
    /// The goal is outside the planning grid (or not finite).
    #[error("goal ({x}, {y}) is outside the planning grid or not finite")]
    GoalOutsideGrid {
        /// \[m\]
        x: f64,
        /// \[m\]
        y: f64,
    },
    /// The goal lies within the robot radius of an obstacle, with no free cell within
    /// `global.goal_snap_radius`.
    #[error("goal ({x}, {y}) lies in an obstacle, with no free cell within global.goal_snap_radius")]
    GoalInObstacle {
        /// \[m\]
        x: f64,
        /// \[m\]
        y: f64,
    },
    /// Obstacles separate the start from the goal.
    #[error("no path from the start to the goal")]
    NoPath,
}

/// The global planner with all its buffers.
pub struct GlobalPlanner {
    grid: CostGrid,
    search: Search,
    clear_by_raytrace: bool,
    /// Cell offsets within the goal snapping radius, nearest first.
    snap_offsets: Vec<(i32, i32)>,
    cells: Vec<u32>,
    path: Vec<(f64, f64)>,
}

impl GlobalPlanner {
    /// Builds the planning grid over `known` (resampled), or without a map over a
    /// `cfg.window_size` square centred on `center` (ignored with a map), inflates it, and
    /// allocates every buffer the planner will use.
    pub fn new(cfg: &GlobalConfig, known: Option<&OccupancyMap>, center: (f64, f64)) -> Result<Self, GlobalError> {
        cfg.validate().map_err(|e| GlobalError::Config(e.to_string()))?;
        let grid = CostGrid::new(cfg, known, center)?;
        let cells = grid.len();
        let search = Search::new(cells)?;
        let snap = (cfg.goal_snap_radius / cfg.resolution).floor() as i32;
        let mut snap_offsets = empty_vec((2 * snap as usize + 1).pow(2))?;
        for dy in -snap..=snap {
            for dx in -snap..=snap {
                if dx * dx + dy * dy <= snap * snap {
                    snap_offsets.push((dx, dy));
                }
            }
        }
        // Nearest first; the order of equally near cells is fixed so snapping is deterministic.
        snap_offsets.sort_unstable_by_key(|&(dx, dy)| (dx * dx + dy * dy, dy, dx));
        Ok(Self {
            grid,
            search,
            clear_by_raytrace: cfg.obstacle_clear_by_raytrace,
            snap_offsets,
            cells: empty_vec(cells)?,
            // One more than the cells: start and goal in one cell give two points.
            path: empty_vec(cells + 1)?,
        })
    }

    /// Marks the returns of a scan as obstacles and, if `global.obstacle_clear_by_raytrace`,
    /// first clears earlier marks along every ray from `sensor_origin` (world frame \[m\]).
    ///
    /// `points` yields (end point \[m\], is a return); an end point that is not a return (e.g. the
    /// range limit) only clears. Clearing runs over all rays before marking, so a ray grazing
    /// another ray's return in the same scan does not erase it. Known walls are never cleared.
    /// Non-finite points are skipped. The inflated cost is brought up to date at the next
    /// [`plan`](Self::plan), only around the cells that changed. Never allocates.
    pub fn update_obstacles<I>(&mut self, sensor_origin: (f64, f64), points: I) -> ObstacleUpdate
    where
        I: IntoIterator<Item = ((f64, f64), bool)>,
        I::IntoIter: Clone,
    {
        let points = points.into_iter();
        let mut update = ObstacleUpdate::default();
        if self.clear_by_raytrace && sensor_origin.0.is_finite() && sensor_origin.1.is_finite() {
            for (p, is_return) in points.clone() {
                update.cleared += self.grid.clear_ray(sensor_origin, p, is_return);
            }
        }
        for (p, is_return) in points {
            if !is_return {
                continue;
            }
            match self.grid.cell_of(p) {
                Some((x, y)) => update.marked += u32::from(self.grid.mark_at(x, y, p)),
                None => update.ignored += 1,
            }
        }
        update
    }

    /// Removes every obstacle marked from scans.
    pub fn clear_scan_obstacles(&mut self) {
        self.grid.clear_all_dynamic();
    }

    /// Plans from `start` to `goal` (world frame \[m\]) and returns the path, start to goal: the
    /// exact start, then points at most one diagonal cell apart, then the exact goal (or the centre
    /// of the free cell a goal in an obstacle was moved to). The exact ends replace the centres of
    /// their cells, so the first and last steps are at most 1.5 diagonal cells.
    ///
    /// A start inside lethal space (the robot brushed a wall) is fine: the path leaves it by the
    /// cheapest way. Never allocates; the same grid and inputs always give the same path.
    pub fn plan(&mut self, start: (f64, f64), goal: (f64, f64)) -> Result<&[(f64, f64)], PlanError> {
        self.cells.clear();
        self.path.clear();
        let (sx, sy) = self.grid.cell_of(start).ok_or(PlanError::StartOutsideGrid { x: start.0, y: start.1 })?;
        let (gx, gy) = self.grid.cell_of(goal).ok_or(PlanError::GoalOutsideGrid { x: goal.0, y: goal.1 })?;
        self.grid.inflate_dirty();
        let start_cell = self.grid.index(sx, sy);
        let goal_cell = self.snap_goal(gx, gy).ok_or(PlanError::GoalInObstacle { x: goal.0, y: goal.1 })?;
        if !self.search.run(&self.grid, start_cell, goal_cell) {
            return Err(PlanError::NoPath);
        }
        self.search.extract(&self.grid, start_cell, goal_cell, &mut self.cells);
        path::smooth_into(&self.grid, &self.search, &self.cells, &mut self.path);
        let end = if goal_cell == self.grid.index(gx, gy) { goal } else { self.grid.center(goal_cell) };
        self.path[0] = start;
        match self.path.len() {
            1 => self.path.push(end),
            n => self.path[n - 1] = end,
        }
        Ok(&self.path)
    }

    /// The nearest cell to (x, y) that is not lethal, within the snapping radius.
    fn snap_goal(&self, x: usize, y: usize) -> Option<usize> {
        let (w, h) = (self.grid.width() as i64, self.grid.height() as i64);
        self.snap_offsets.iter().find_map(|&(dx, dy)| {
            let (cx, cy) = (x as i64 + dx as i64, y as i64 + dy as i64);
            if cx < 0 || cy < 0 || cx >= w || cy >= h {
                return None;
            }
            let i = self.grid.index(cx as usize, cy as usize);
            (self.grid.level(i) < LETHAL).then_some(i)
        })
    }

    /// Most points a path can have (grid cells + 1): the capacity a copy of the path needs.
    pub fn max_path_points(&self) -> usize {
        self.grid.len() + 1
    }

    /// The path of the last successful [`plan`](Self::plan); empty after a failed one.
    pub fn path(&self) -> &[(f64, f64)] {
        &self.path
    }

    /// Cells the last search expanded (a measure of its work).
    pub fn expanded_cells(&self) -> u32 {
        self.search.expanded()
    }

    /// Grid size \[cells\] (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.grid.width(), self.grid.height())
    }

    /// Cell size \[m\].
    pub fn resolution(&self) -> f64 {
        self.grid.resolution()
    }

    /// World position of the grid's lower-left corner \[m\].
    pub fn origin(&self) -> (f64, f64) {
        self.grid.origin()
    }

    /// True if the point lies in the grid's lethal zone (an obstacle or within the robot radius of
    /// one); `None` outside the grid. Reflects scans up to the last [`plan`](Self::plan).
    pub fn is_lethal(&self, p: (f64, f64)) -> Option<bool> {
        let (x, y) = self.grid.cell_of(p)?;
        Some(self.grid.level(self.grid.index(x, y)) >= LETHAL)
    }

    /// Step cost factor at the point (1 in open space, rising towards walls, infinite in an
    /// obstacle); `None` outside the grid. Reflects scans up to the last [`plan`](Self::plan).
    pub fn cost_factor(&self, p: (f64, f64)) -> Option<f32> {
        let (x, y) = self.grid.cell_of(p)?;
        Some(self.grid.multiplier(self.grid.index(x, y)))
    }
}

impl std::fmt::Debug for GlobalPlanner {
    // The grids are megabytes: show their shape only.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GlobalPlanner")
            .field("size", &self.size())
            .field("resolution", &self.resolution())
            .field("origin", &self.origin())
            .field("path_points", &self.path.len())
            .finish_non_exhaustive()
    }
}

#[cfg(test)]
mod tests;
