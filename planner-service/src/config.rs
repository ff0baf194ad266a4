//! The planner-service configuration file: one TOML with every parameter of the daemon, the
//! planner core and the global planner.

use std::path::Path;

use interfaces::IpcConfig;
use interfaces::config::ConfigError;
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};

use crate::dwa::DwaConfig;
use crate::flight::FlightRecorderConfig;
use crate::global::GlobalConfig;
use crate::pg::{PgConfig, Preset};

pub use interfaces::config::ClockMode;

/// Which local planner turns local goals into commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum LocalPlannerKind {
    /// Potential Gap.
    PotentialGap,
    /// The dynamic window approach baseline (Nav2 DWB style).
    Dwa,
}

/// `[navigation]`: goal handling and the safety rules around the local planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavConfig {
    /// A scan or odometry older than this stops the robot (state sensor stale) [s]. Default 0.3,
    /// range (0, 10].
    pub max_sensor_age: f64,
    /// Messages stamped further ahead of this process's clock are rejected [s]. Default 0.1,
    /// range [0, 10].
    pub max_future: f64,
    /// Goals older than this when received are rejected [s]. Default 10, range (0, 3600].
    pub max_goal_age: f64,
    /// Goal tolerance when the goal message gives 0 [m]. Default 0.5, range (0, 10].
    pub goal_tolerance: f64,
    /// The goal is aborted if the distance still to go (along the global path, else straight)
    /// has not shrunk by `progress_distance` for this long [s]. Default 60, range (0, 3600].
    pub progress_timeout: f64,
    /// Progress that resets the progress timer [m]. Default 0.3, range (0, 10].
    pub progress_distance: f64,
    /// The goal is aborted after this long without a feasible trajectory [s]. Default 20, range
    /// (0, 3600].
    pub blocked_timeout: f64,
    /// The goal is aborted after this many consecutive failed global plans. Default 3, range
    /// 1..=100.
    pub global_failures: u32,
    /// The local goal is taken from the global path within this distance of the robot [m];
    /// 0 means 0.9 of the egocircle depth. Default 0, range [0, 30].
    pub lookahead: f64,
    /// Odometry moving farther than this between two messages is a jump and rejected [m].
    /// Default 1.0, range (0, 100].
    pub max_odom_jump: f64,
}

impl Default for NavConfig {
    fn default() -> Self {
        Self {
            max_sensor_age: 0.3,
            max_future: 0.1,
            max_goal_age: 10.0,
            goal_tolerance: 0.5,
            progress_timeout: 60.0,
            progress_distance: 0.3,
            blocked_timeout: 20.0,
            global_failures: 3,
            lookahead: 0.0,
            max_odom_jump: 1.0,
        }
    }
}

impl NavConfig {
    fn validate(&self) -> Result<(), String> {
        let check = |name: &str, v: f64, lo: f64, hi: f64, lo_open: bool| {
            let ok = v.is_finite() && if lo_open { v > lo } else { v >= lo } && v <= hi;
            if ok {
                Ok(())
            } else {
                Err(format!(
                    "navigation.{name} = {v} is out of range: must be within {}{lo}, {hi}]",
                    if lo_open { "(" } else { "[" }
                ))
            }
        };
        check("max_sensor_age", self.max_sensor_age, 0.0, 10.0, true)?;
        check("max_future", self.max_future, 0.0, 10.0, false)?;
        check("max_goal_age", self.max_goal_age, 0.0, 3600.0, true)?;
        check("goal_tolerance", self.goal_tolerance, 0.0, 10.0, true)?;
        check("progress_timeout", self.progress_timeout, 0.0, 3600.0, true)?;
        check("progress_distance", self.progress_distance, 0.0, 10.0, true)?;
        check("blocked_timeout", self.blocked_timeout, 0.0, 3600.0, true)?;
        check("lookahead", self.lookahead, 0.0, 30.0, false)?;
        check("max_odom_jump", self.max_odom_jump, 0.0, 100.0, true)?;
        if !(1..=100).contains(&self.global_failures) {
            return Err(format!(
                "navigation.global_failures = {} is out of range: must be within 1..=100",
                self.global_failures
            ));
        }
        Ok(())
    }
}

/// `[clock]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockConfig {
    /// "wall" (deployment) or "lockstep" (the simulator's clock). Default "wall".
    pub mode: ClockMode,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self { mode: ClockMode::Wall }
    }
}

/// The whole planner-service configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// Planning cycle rate [Hz]. Default 20, range [1, 200].
    pub rate_hz: f64,
    /// The local planner: "potential-gap" or "dwa". Default "potential-gap".
    pub local_planner: LocalPlannerKind,
    /// Clock selection.
    pub clock: ClockConfig,
    /// Goal handling and safety rules.
    pub navigation: NavConfig,
    /// The Potential Gap planner core (its robot, egocircle and limits also serve DWA).
    pub planner: PgConfig,
    /// The DWA baseline (used when `local_planner = "dwa"`).
    pub dwa: DwaConfig,
    /// The global planner.
    pub global: GlobalConfig,
    /// Domain and IPC root.
    pub ipc: IpcConfig,
    /// Optional real-time set-up of the planning thread.
    pub realtime: RealtimeConfig,
    /// The flight recorder.
    pub flight_recorder: FlightRecorderConfig,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self::preset(Preset::Nonholonomic)
    }
}

impl ServiceConfig {
    /// Defaults with the planner core of `preset`.
    pub fn preset(preset: Preset) -> Self {
        let planner = PgConfig::preset(preset);
        let mut global = GlobalConfig::default();
        global.robot_radius = planner.robot.footprint.inscribed_radius();
        Self {
            rate_hz: 20.0,
            local_planner: LocalPlannerKind::PotentialGap,
            clock: ClockConfig::default(),
            navigation: NavConfig::default(),
            planner,
            dwa: DwaConfig::default(),
            global,
            ipc: IpcConfig::default(),
            realtime: RealtimeConfig::default(),
            flight_recorder: FlightRecorderConfig::default(),
        }
    }

    /// Loads `preset` defaults, then `file`, then `overrides` (`KEY=VALUE`), and validates;
    /// the error lists every problem with its file position or override.
    pub fn load(preset: Preset, file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        interfaces::config::load(&Self::preset(preset), file, overrides, Self::validate)
    }

    /// Checks every field; the message names it.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.rate_hz.is_finite() && (1.0..=200.0).contains(&self.rate_hz)) {
            return Err(format!("rate_hz = {} is out of range: must be within [1, 200]", self.rate_hz));
        }
        self.navigation.validate()?;
        self.planner.validate("planner")?;
        self.dwa.validate()?;
        self.global.validate()?;
        self.realtime.validate()?;
        self.flight_recorder.validate()?;
        if self.global.robot_radius > self.planner.robot.footprint.circumscribed_radius() + 1e-9 {
            return Err(format!(
                "global.robot_radius = {} exceeds the footprint's circumscribed radius {}",
                self.global.robot_radius,
                self.planner.robot.footprint.circumscribed_radius()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_and_presets_validate_and_round_trip() {
        for p in [Preset::Nonholonomic, Preset::Holonomic] {
            let c = ServiceConfig::preset(p);
            c.validate().unwrap();
            let text = toml::to_string(&c).unwrap();
            let back: ServiceConfig = toml::from_str(&text).unwrap();
            assert_eq!(back, c);
        }
    }

    #[test]
    fn overrides_and_errors_name_the_field() {
        let c = ServiceConfig::load(
            Preset::Nonholonomic,
            None,
            &["planner.trajectory.sigma=0.4".into(), "clock.mode=\"lockstep\"".into()],
        )
        .unwrap();
        assert_eq!(c.planner.trajectory.sigma, 0.4);
        assert_eq!(c.clock.mode, ClockMode::Lockstep);
        let e = ServiceConfig::load(Preset::Nonholonomic, None, &["planner.egocircle.bins=8".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("planner.egocircle.bins"), "{e}");
        let e = ServiceConfig::load(Preset::Nonholonomic, None, &["navigation.max_sensor_age=-1".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("navigation.max_sensor_age"), "{e}");
        let e = ServiceConfig::load(Preset::Nonholonomic, None, &["rate_hz=0".into()]).unwrap_err().to_string();
        assert!(e.contains("rate_hz"), "{e}");
        let e = ServiceConfig::load(Preset::Nonholonomic, None, &["planner.projection.r_min=2.0".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("planner.projection.r_min"), "{e}");
    }
}
