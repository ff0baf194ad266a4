//! The `[global]` section of the planner daemon's configuration.

use std::path::PathBuf;

use interfaces::config_section;
use interfaces::params::{RangeError, Section};

/// Largest inflation reach accepted, in planning cells: the inflation kernel has about
/// (2 * reach + 1)^2 entries and is stamped around every wall cell.
pub const MAX_INFLATION_CELLS: f64 = 64.0;
/// Largest goal snapping reach accepted, in planning cells.
pub const MAX_SNAP_CELLS: f64 = 64.0;
/// Largest `max_cells` accepted: cell indices are `u32`, and the buffers take
/// [`BYTES_PER_CELL`](super::BYTES_PER_CELL) each.
pub const MAX_CELLS_LIMIT: u64 = 256_000_000;

config_section! {
    /// Global planner parameters (`[global]`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct GlobalConfig {
        /// Known static map (map_server YAML; cells of unknown occupancy are traversable). The
        /// daemon loads it with `interfaces::map::OccupancyMap::load` and passes it to
        /// [`GlobalPlanner::new`](super::GlobalPlanner::new). Default none: plan on an empty
        /// window around the robot's start.
        pub known_map: Option<PathBuf> = None, any;
        /// Planning cell size [m]. The known map is resampled to it: a planning cell is occupied
        /// if any map cell overlapping it is.
        pub resolution: f64 = 0.1, left_open(0.0, 10.0);
        /// Side of the square planning grid centred on the robot's start when there is no known
        /// map [m]; at least 3 cells.
        pub window_size: f64 = 40.0, closed(0.0, 10_000.0);
        /// Robot radius [m]: cells whose centre lies within it of an obstacle cell are lethal.
        pub robot_radius: f64 = 0.2, closed(0.0, 10.0);
        /// Distance from an obstacle cell at which the inflation cost reaches zero [m], at least
        /// `robot_radius` and at most 64 cells. The cost decays linearly from `cost_scale` just
        /// outside the lethal zone to 0 here, so paths keep clear of walls where there is room
        /// but still pass narrow doorways.
        pub inflation_radius: f64 = 0.5, closed(0.0, 20.0);
        /// Weight of the inflation cost [1]: a step costs its length times (1 + inflation cost),
        /// the inflation cost being at most `cost_scale`.
        pub cost_scale: f64 = 10.0, closed(0.0, 1000.0);
        /// Extra step cost factor in cells of unknown occupancy [1], added like the inflation
        /// cost. Default 0 (the benchmark's known maps mark all open space unknown).
        pub unknown_cost: f64 = 0.0, closed(0.0, 1000.0);
        /// A goal inside a lethal cell is moved to the nearest non-lethal cell within this
        /// distance [m], at most 64 cells; farther away the goal is refused.
        pub goal_snap_radius: f64 = 0.5, closed(0.0, MAX_SNAP_CELLS * 10.0);
        /// Scan rays clear the obstacles that earlier scans marked along the free space before
        /// each return; the known map's walls are never cleared.
        pub obstacle_clear_by_raytrace: bool = true, any;
        /// A ray clears a scan obstacle only if it passes within this distance of the return
        /// that marked the cell [m], not merely through the cell: a ray grazing a post passes
        /// through the cells of its edge without meeting the post, and clearing them made the
        /// global path flip between the two sides of a cluster of posts
        /// (docs/FAILURE-ANALYSIS.md, cause 7). At most 1.5 times the resolution; from 1.42
        /// times (a cell's diagonal) every cell the ray crosses is cleared, as before this
        /// rule.
        pub clear_ray_reach: f64 = 0.01, closed(0.0, 15.0);
        /// Period of the regular replanning [s]; the daemon also replans when the local planner
        /// finds no feasible gap.
        pub replan_period: f64 = 1.0, left_open(0.0, 3600.0);
        /// Largest planning grid accepted [cells]; a larger known map or window is refused at
        /// start-up. Every cell takes [`BYTES_PER_CELL`](super::BYTES_PER_CELL) bytes. Default
        /// 4 000 000 (200 x 200 m at 0.1 m, about 230 MB).
        pub max_cells: u64 = 4_000_000, closed(1, MAX_CELLS_LIMIT);
    }
}

impl GlobalConfig {
    /// Pushes every value out of range and every broken consistency rule, each named
    /// `global.<field>`.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        self.check_ranges("global", out);
        self.check_rules(out);
    }

    /// The rules that relate fields, which a range per field cannot express.
    pub fn check_rules(&self, out: &mut Vec<RangeError>) {
        if let Some(path) = &self.known_map
            && path.as_os_str().is_empty()
        {
            out.push(RangeError::rule("global.known_map", "\"\"", "a path: omit it to plan without a known map"));
        }
        let res = self.resolution;
        if self.clear_ray_reach > 1.5 * res {
            out.push(RangeError::rule(
                "global.clear_ray_reach",
                self.clear_ray_reach,
                "at most 1.5 times global.resolution (from a cell's diagonal on, every cell a ray crosses is cleared)",
            ));
        }
        if self.window_size < 3.0 * res {
            out.push(RangeError::rule(
                "global.window_size",
                self.window_size,
                format!("at least 3 cells of global.resolution = {res} m"),
            ));
        }
        if self.inflation_radius < self.robot_radius {
            out.push(RangeError::rule(
                "global.inflation_radius",
                self.inflation_radius,
                format!("at least global.robot_radius = {}", self.robot_radius),
            ));
        }
        if self.inflation_radius > MAX_INFLATION_CELLS * res {
            out.push(RangeError::rule(
                "global.inflation_radius",
                self.inflation_radius,
                format!("at most {MAX_INFLATION_CELLS} cells of global.resolution = {res} m"),
            ));
        }
        if self.goal_snap_radius > MAX_SNAP_CELLS * res {
            out.push(RangeError::rule(
                "global.goal_snap_radius",
                self.goal_snap_radius,
                format!("at most {MAX_SNAP_CELLS} cells of global.resolution = {res} m"),
            ));
        }
    }

    /// [`check`](Self::check) as one result: the first problem, or `Ok`.
    pub fn validate(&self) -> Result<(), RangeError> {
        let mut out = Vec::new();
        self.check(&mut out);
        out.into_iter().next().map_or(Ok(()), Err)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let c = GlobalConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        let back: GlobalConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let with_map: GlobalConfig = toml::from_str("known_map = \"maps/office.yaml\"\nresolution = 0.05").unwrap();
        assert_eq!(with_map.known_map.as_deref(), Some(std::path::Path::new("maps/office.yaml")));
        assert_eq!(with_map.window_size, 40.0, "missing keys take their defaults");
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = toml::from_str::<GlobalConfig>("resolutoin = 0.1").unwrap_err().to_string();
        assert!(e.contains("resolutoin"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_the_field() {
        type Case = (fn(&mut GlobalConfig), &'static str);
        let cases: [Case; 12] = [
            (|c| c.resolution = 0.0, "global.resolution"),
            (|c| c.resolution = f64::NAN, "global.resolution"),
            (|c| c.window_size = 0.1, "global.window_size"),
            (|c| c.robot_radius = -0.1, "global.robot_radius"),
            (|c| c.inflation_radius = 0.1, "global.inflation_radius"),
            (|c| c.inflation_radius = 19.0, "global.inflation_radius"),
            (|c| c.cost_scale = f64::INFINITY, "global.cost_scale"),
            (|c| c.unknown_cost = -1.0, "global.unknown_cost"),
            (|c| c.goal_snap_radius = 100.0, "global.goal_snap_radius"),
            (|c| c.replan_period = 0.0, "global.replan_period"),
            (|c| c.max_cells = 0, "global.max_cells"),
            (|c| c.known_map = Some(PathBuf::new()), "global.known_map"),
        ];
        for (break_it, field) in cases {
            let mut c = GlobalConfig::default();
            break_it(&mut c);
            let e = c.validate().unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }
}
