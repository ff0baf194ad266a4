//! The planner-service configuration file: one TOML with every parameter of the daemon, the
//! planner core and the global planner.

use std::path::Path;

use interfaces::IpcConfig;
use interfaces::config::ConfigError;
use interfaces::config_section;
use interfaces::params::{RangeError, Section};
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};

use crate::dwa::DwaConfig;
use crate::flight::FlightRecorderConfig;
use crate::global::GlobalConfig;
use crate::pg::{PgConfig, Preset};

pub use interfaces::config::{ClockMode, CycleTrigger};

/// Which local planner turns local goals into commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LocalPlannerKind {
    /// Potential Gap.
    PotentialGap,
    /// The dynamic window approach baseline (Nav2 DWB style).
    Dwa,
}

config_section! {
    /// `[navigation]`: goal handling and the safety rules around the local planner.
    #[derive(Debug, Clone, PartialEq)]
    pub struct NavConfig {
        /// A scan or odometry older than this stops the robot (state sensor stale) [s].
        pub max_sensor_age: f64 = 0.3, left_open(0.0, 10.0);
        /// Messages stamped further ahead of this process's clock are rejected [s].
        pub max_future: f64 = 0.1, closed(0.0, 10.0);
        /// Goals older than this when received are rejected [s].
        pub max_goal_age: f64 = 10.0, left_open(0.0, 3600.0);
        /// Goal tolerance when the goal message gives 0 [m].
        pub goal_tolerance: f64 = 0.5, left_open(0.0, 10.0);
        /// The goal is aborted if the distance still to go (along the global path, else
        /// straight) has not shrunk by `progress_distance` for this long [s].
        pub progress_timeout: f64 = 60.0, left_open(0.0, 3600.0);
        /// Progress that resets the progress timer [m].
        pub progress_distance: f64 = 0.3, left_open(0.0, 10.0);
        /// The goal is aborted after this long without a feasible trajectory [s].
        pub blocked_timeout: f64 = 20.0, left_open(0.0, 3600.0);
        /// The goal is aborted after this many consecutive failed global plans.
        pub global_failures: u32 = 3, closed(1, 100);
        /// The local goal is taken from the global path within this distance of the robot [m];
        /// 0 means 0.9 of the egocircle depth.
        pub lookahead: f64 = 0.0, closed(0.0, 30.0);
        /// Odometry moving farther than this between two messages is a jump and rejected [m].
        pub max_odom_jump: f64 = 1.0, left_open(0.0, 100.0);
    }
}

config_section! {
    /// `[localization]`: the optional map -> odom transform on `pgap/localization`. Without a
    /// publisher the map is the odom frame, as it always was.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LocalizationConfig {
        /// A transform older than this is stale: the last one stays in use, and the staleness is
        /// counted and logged [s].
        pub max_age: f64 = 2.0, left_open(0.0, 3600.0);
        /// A map-frame goal waits this long for a first transform (state sensor stale, reason
        /// no_localization), then is aborted with that reason [s].
        pub wait_timeout: f64 = 5.0, left_open(0.0, 3600.0);
    }
}

config_section! {
    /// `[clock]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct ClockConfig {
        /// "wall" (deployment) or "lockstep" (the simulator's clock).
        pub mode: ClockMode = ClockMode::Wall, any;
        /// On the wall clock, what starts a cycle: "timer" (every 1/rate_hz) or "scan" (each
        /// new scan, with 1/rate_hz as the watchdog: no scan within it, the cycle runs and finds
        /// the sensor stale). Lockstep ignores it: the simulator's ticks start every cycle.
        pub trigger: CycleTrigger = CycleTrigger::Timer, any;
    }
}

config_section! {
    /// The whole planner-service configuration.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ServiceConfig {
        /// Planning cycle rate [Hz].
        pub rate_hz: f64 = 20.0, closed(1.0, 200.0);
        /// The local planner: "potential-gap" or "dwa".
        pub local_planner: LocalPlannerKind = LocalPlannerKind::PotentialGap, any;
        /// Clock selection.
        pub clock: ClockConfig = ClockConfig::default(), section;
        /// Goal handling and safety rules.
        pub navigation: NavConfig = NavConfig::default(), section;
        /// The optional localiser's transform (map -> odom).
        pub localization: LocalizationConfig = LocalizationConfig::default(), section;
        /// The Potential Gap planner core (its robot, egocircle and limits also serve DWA).
        pub planner: PgConfig = PgConfig::default(), section;
        /// The DWA baseline (used when `local_planner = "dwa"`).
        pub dwa: DwaConfig = DwaConfig::default(), section;
        /// The global planner.
        pub global: GlobalConfig = global_defaults(&PgConfig::default()), section;
        /// Domain and IPC root.
        pub ipc: IpcConfig = IpcConfig::default(), section;
        /// Optional real-time set-up of the planning thread.
        pub realtime: RealtimeConfig = RealtimeConfig::default(), section;
        /// The flight recorder.
        pub flight_recorder: FlightRecorderConfig = FlightRecorderConfig::default(), section;
    }
}

/// The global planner's defaults for `planner`: its lethal radius is the footprint's inscribed
/// one.
fn global_defaults(planner: &PgConfig) -> GlobalConfig {
    GlobalConfig { robot_radius: planner.robot.footprint.inscribed_radius(), ..GlobalConfig::default() }
}

impl ServiceConfig {
    /// Defaults with the planner core of `preset`.
    pub fn preset(preset: Preset) -> Self {
        let planner = PgConfig::preset(preset);
        Self { global: global_defaults(&planner), planner, ..Self::default() }
    }

    /// Loads `preset` defaults, then `file`, then `overrides` (`KEY=VALUE`), and validates;
    /// the error lists every problem with its file position or override.
    pub fn load(preset: Preset, file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        interfaces::config::load_checked(&Self::preset(preset), file, overrides, Self::check)
    }

    /// The annotated TOML of this configuration, as `--print-default-config` prints it.
    pub fn annotated(&self) -> String {
        interfaces::params::annotated_toml(self)
    }

    /// Pushes every value out of range and every broken consistency rule.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        self.check_ranges("", out);
        // The nested sections' own cross-field rules (their ranges are already in).
        self.planner.check_rules("planner", out);
        self.dwa.check_rules(out);
        self.global.check_rules(out);
        let circumscribed = self.planner.robot.footprint.circumscribed_radius();
        if self.global.robot_radius > circumscribed + 1e-9 {
            out.push(RangeError::rule(
                "global.robot_radius",
                self.global.robot_radius,
                format!("at most the footprint's circumscribed radius {circumscribed}"),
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

    #[test]
    fn the_shared_sections_range_errors_name_the_field() {
        let sets = ["realtime.fifo_priority=100", "realtime.cpu=5000", "flight_recorder.seconds=0"];
        let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
        let Err(ConfigError::Problems(p)) = ServiceConfig::load(Preset::Nonholonomic, None, &sets) else {
            panic!("accepted {sets:?}")
        };
        let fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(fields, ["realtime.fifo_priority", "realtime.cpu", "flight_recorder.seconds"]);
        // Their documentation and defaults are in the annotated file, which loads back.
        let text = ServiceConfig::default().annotated();
        for key in ["[ipc]\n", "[realtime]\n", "# Range: [0, 99].\nfifo_priority = 0\n", "# How much to keep [s]."] {
            assert!(text.contains(key), "{key} missing from\n{text}");
        }
        assert_eq!(toml::from_str::<ServiceConfig>(&text).unwrap(), ServiceConfig::default());
    }

    #[test]
    fn every_range_error_is_reported_at_once() {
        let sets = ["planner.egocircle.bins=8", "dwa.sim_step=2.0", "navigation.global_failures=0", "rate_hz=0"];
        let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
        let Err(ConfigError::Problems(p)) = ServiceConfig::load(Preset::Nonholonomic, None, &sets) else {
            panic!("accepted {sets:?}")
        };
        let mut fields: Vec<&str> = p.iter().map(|p| p.field.as_str()).collect();
        fields.sort_unstable();
        // dwa.sim_step breaks its range and the sim_step <= sim_time rule.
        let want = ["dwa.sim_step", "dwa.sim_step", "navigation.global_failures", "planner.egocircle.bins", "rate_hz"];
        assert_eq!(fields, want, "{p:?}");
        assert!(p.iter().all(|p| matches!(&p.origin, interfaces::config::Origin::Set(a) if a.starts_with(&p.field))));
    }

    #[test]
    fn the_deployed_example_parses_and_validates() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/config/planner-service.toml");
        let c = ServiceConfig::load(Preset::Nonholonomic, Some(&file), &[]).unwrap();
        c.validate().unwrap();
    }
}
