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
//!
//! One file per job: this one loads the grid; `traversal` holds the ray-by-ray caster, `sweep`
//! the lidar scan caster and `distance` the distance transform with the clearance queries built
//! on it. The bumper's shape and its distance to a cell are
//! [`interfaces::geometry::Footprint`], the planner's footprint type.

mod distance;
mod sweep;
mod traversal;

#[cfg(test)]
mod tests;

use std::path::Path;

use interfaces::map::{OCCUPIED, OccupancyMap};

pub use sweep::ScanScratch;

use crate::error::SimError;
use distance::distance_transform;
use sweep::{FaceRun, face_runs};

/// log2 of the block size of the acceleration grid \[cells\].
pub const BLOCK_SHIFT: u32 = 3;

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
    /// The sweep caster's face runs (see [`World::cast_scan`]), grouped by tiles of
    /// `2^EDGE_TILE_SHIFT` cells: tile `t` holds `runs[run_start[t]..run_start[t + 1]]`.
    edge_tiles_w: i64,
    edge_tiles_h: i64,
    run_start: Vec<u32>,
    runs: Vec<FaceRun>,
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
        let (edge_tiles_w, edge_tiles_h, run_start, runs) = face_runs(&occ, width, height);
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
            run_start,
            runs,
        }
    }

    /// The underlying map.
    pub fn map(&self) -> &OccupancyMap {
        &self.map
    }

    /// Cell size \[m\].
    pub fn resolution(&self) -> f64 {
        self.res
    }

    /// Lower-left and upper-right corners of the map \[m\].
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
}
