//! The `[global]` section of the planner daemon's configuration.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Largest inflation reach accepted, in planning cells: the inflation kernel has about
/// (2 * reach + 1)^2 entries and is stamped around every wall cell.
pub const MAX_INFLATION_CELLS: f64 = 64.0;
/// Largest goal snapping reach accepted, in planning cells.
pub const MAX_SNAP_CELLS: f64 = 64.0;
/// Largest `max_cells` accepted: cell indices are `u32`, and the buffers take
/// [`BYTES_PER_CELL`](super::BYTES_PER_CELL) each.
pub const MAX_CELLS_LIMIT: u64 = 256_000_000;

/// Global planner parameters (`[global]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GlobalConfig {
    /// Known static map (map_server YAML; cells of unknown occupancy are traversable). The daemon
    /// loads it with `interfaces::map::OccupancyMap::load` and passes it to
    /// [`GlobalPlanner::new`](super::GlobalPlanner::new). Default none: plan on an empty window
    /// around the robot's start.
    pub known_map: Option<PathBuf>,
    /// Planning cell size [m]. The known map is resampled to it: a planning cell is occupied if any
    /// map cell overlapping it is. Default 0.1.
    pub resolution: f64,
    /// Side of the square planning grid centred on the robot's start when there is no known map
    /// [m]. Default 40.
    pub window_size: f64,
    /// Robot radius [m]: cells whose centre lies within it of an obstacle cell are lethal.
    /// Default 0.2.
    pub robot_radius: f64,
    /// Distance from an obstacle cell at which the inflation cost reaches zero [m], at least
    /// `robot_radius`. The cost decays linearly from `cost_scale` just outside the lethal zone to 0
    /// here, so paths keep clear of walls where there is room but still pass narrow doorways.
    /// Default 0.5.
    pub inflation_radius: f64,
    /// Weight of the inflation cost [1]: a step costs its length times (1 + inflation cost), the
    /// inflation cost being at most `cost_scale`. Default 10.
    pub cost_scale: f64,
    /// Extra step cost factor in cells of unknown occupancy [1], added like the inflation cost.
    /// Default 0 (the benchmark's known maps mark all open space unknown).
    pub unknown_cost: f64,
    /// A goal inside a lethal cell is moved to the nearest non-lethal cell within this distance
    /// [m]; farther away the goal is refused. Default 0.5.
    pub goal_snap_radius: f64,
    /// Scan rays clear the obstacles that earlier scans marked along the free space before each
    /// return; the known map's walls are never cleared. Default true.
    pub obstacle_clear_by_raytrace: bool,
    /// Period of the regular replanning [s]; the daemon also replans when the local planner finds
    /// no feasible gap. Default 1.0.
    pub replan_period: f64,
    /// Largest planning grid accepted [cells]; a larger known map or window is refused at start-up.
    /// Every cell takes [`BYTES_PER_CELL`](super::BYTES_PER_CELL) bytes. Default 4 000 000
    /// (200 x 200 m at 0.1 m, about 190 MB).
    pub max_cells: u64,
}

impl Default for GlobalConfig {
    fn default() -> Self {
        Self {
            known_map: None,
            resolution: 0.1,
            window_size: 40.0,
            robot_radius: 0.2,
            inflation_radius: 0.5,
            cost_scale: 10.0,
            unknown_cost: 0.0,
            goal_snap_radius: 0.5,
            obstacle_clear_by_raytrace: true,
            replan_period: 1.0,
            max_cells: 4_000_000,
        }
    }
}

impl GlobalConfig {
    /// Checks ranges and consistency; the message names the field as `global.<field>`.
    pub fn validate(&self) -> Result<(), String> {
        fn range(name: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("global.{name} = {v}: must be within [{lo}, {hi}] {unit}"))
            }
        }
        if let Some(path) = &self.known_map
            && path.as_os_str().is_empty()
        {
            return Err("global.known_map is empty: omit it to plan without a known map".into());
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0 && self.resolution <= 10.0) {
            return Err(format!("global.resolution = {}: must be within (0, 10] m", self.resolution));
        }
        range("window_size", self.window_size, 3.0 * self.resolution, 10_000.0, "m (at least 3 cells)")?;
        range("robot_radius", self.robot_radius, 0.0, 10.0, "m")?;
        range("inflation_radius", self.inflation_radius, self.robot_radius, 20.0, "m (at least global.robot_radius)")?;
        if self.inflation_radius > MAX_INFLATION_CELLS * self.resolution {
            return Err(format!(
                "global.inflation_radius = {}: at most {MAX_INFLATION_CELLS} cells of global.resolution = {} m",
                self.inflation_radius, self.resolution
            ));
        }
        range("cost_scale", self.cost_scale, 0.0, 1000.0, "")?;
        range("unknown_cost", self.unknown_cost, 0.0, 1000.0, "")?;
        range(
            "goal_snap_radius",
            self.goal_snap_radius,
            0.0,
            MAX_SNAP_CELLS * self.resolution,
            "m (at most 64 cells)",
        )?;
        if !(self.replan_period.is_finite() && self.replan_period > 0.0 && self.replan_period <= 3600.0) {
            return Err(format!("global.replan_period = {}: must be within (0, 3600] s", self.replan_period));
        }
        if !(1..=MAX_CELLS_LIMIT).contains(&self.max_cells) {
            return Err(format!("global.max_cells = {}: must be within [1, {MAX_CELLS_LIMIT}]", self.max_cells));
        }
        Ok(())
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
            assert!(e.starts_with(field), "{field}: {e}");
        }
    }
}
