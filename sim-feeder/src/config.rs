//! The simulator's configuration: one TOML file in layers (see `interfaces::config::layered`).
//!
//! Every parameter is declared once ([`interfaces::config_section!`]) with its unit, default and
//! range; [`SimConfig::check`] reports every value out of range and every broken rule between
//! fields, and `--print-default-config` prints the generated annotated TOML.

use interfaces::IpcConfig;
use interfaces::config::ClockMode;
use interfaces::config_section;
use interfaces::msg::MAX_BEAMS;
use interfaces::params::{Range, RangeError, Section, check_range};
use interfaces::rt::RealtimeConfig;
use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// Angular resolution of the benchmark's sensors: 3840 beams over 360 degrees (and 640 over 60).
pub const BEAMS_PER_DEGREE: f64 = 3840.0 / 360.0;

/// No upper bound: finite and above the lower one.
const INF: f64 = f64::INFINITY;

config_section! {
    /// The whole configuration of `sim-feeder`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct SimConfig {
        /// Domain and iceoryx2 root directory (shared by every daemon).
        pub ipc: IpcConfig = IpcConfig::default(), section;
        /// Memory locking, priority and CPU of the simulation thread (shared by every daemon).
        pub realtime: RealtimeConfig = RealtimeConfig::default(), section;
        /// Simulated time and lockstep.
        pub clock: ClockConfig = ClockConfig::default(), section;
        /// The simulated lidar.
        pub lidar: LidarConfig = LidarConfig::default(), section;
        /// The simulated base.
        pub base: BaseConfig = BaseConfig::default(), section;
        /// Odometry published to the planner.
        pub odometry: OdometryConfig = OdometryConfig::default(), section;
        /// The wheel encoders of the differential-drive base (`pgap/wheel_state`).
        pub wheel_feedback: WheelFeedbackConfig = WheelFeedbackConfig::default(), section;
        /// The bumper footprint used for collisions and clearance.
        pub footprint: FootprintConfig = FootprintConfig::default(), section;
        /// Scenario outcome rules (`sim-feeder run`).
        pub run: RunConfig = RunConfig::default(), section;
        /// The simulated localiser on `pgap/localization` (`sim-feeder run`; off by default).
        pub localizer: LocalizerConfig = LocalizerConfig::default(), section;
    }
}

config_section! {
    /// `[clock]`: simulated time.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ClockConfig {
        /// "wall" (real time) or "lockstep" (simulated time, waits for every participant each
        /// step). `sim-feeder run` always runs in lockstep.
        pub mode: ClockMode = ClockMode::Wall, any;
        /// Simulated time per step [ms]. Sensors are published on this grid.
        pub step_ms: u64 = 10, closed(1, 100);
        /// Lockstep: wall time a participant may take to acknowledge one step before it is
        /// reported missing [s].
        pub ack_timeout_s: f64 = 10.0, left_open(0.0, INF);
        /// Lockstep: wall time to wait for every participant to join at start [s].
        pub start_timeout_s: f64 = 60.0, left_open(0.0, INF);
    }
}

config_section! {
    /// `[lidar]`: the simulated planar lidar.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LidarConfig {
        /// Number of beams. Unset (the default): the benchmark's angular resolution,
        /// round(fov_deg * 3840 / 360), i.e. 3840 beams for 360 degrees and 640 for 60.
        pub beams: Option<u32> = None, closed(2, MAX_BEAMS);
        /// Field of view [deg], centred on the sensor's forward axis.
        pub fov_deg: f64 = 360.0, closed(60.0, 360.0);
        /// Smallest range the sensor reports [m]; closer returns read -inf.
        pub range_min: f64 = 0.05, closed(0.0, INF);
        /// Largest range [m], above range_min; no return within it reads +inf.
        pub range_max: f64 = 5.0, left_open(0.0, 100.0);
        /// Scan rate [Hz], at most the step rate (1000 / clock.step_ms).
        pub rate_hz: f64 = 30.0, left_open(0.0, INF);
        /// Standard deviation of the Gaussian range noise [m] (seeded).
        pub noise_std: f64 = 0.0, closed(0.0, INF);
        /// Probability that a beam is dropped: it reads NaN (REP-117: an erroneous
        /// measurement), whatever it would have hit; drawn per beam and scan (seeded).
        pub dropout: f64 = 0.0, right_open(0.0, 1.0);
        /// Sensor position on the base, forward [m].
        pub mount_x: f64 = 0.0, closed(-10.0, 10.0);
        /// Sensor position on the base, left [m].
        pub mount_y: f64 = 0.0, closed(-10.0, 10.0);
        /// Sensor heading on the base [rad].
        pub mount_yaw: f64 = 0.0, closed(-10.0, 10.0);
    }
}

impl LidarConfig {
    /// The beam count in use: `beams`, or the benchmark's resolution for `fov_deg`.
    pub fn beam_count(&self) -> u32 {
        self.beams.unwrap_or_else(|| ((self.fov_deg * BEAMS_PER_DEGREE).round() as u32).clamp(2, MAX_BEAMS as u32))
    }
}

/// Sensor and odometry imperfections as a whole, selectable in a bench (`--noise`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoisePreset {
    /// Exact odometry and lidar (the defaults).
    None,
    /// A real base on a real floor; see [`NoisePreset::overrides`].
    Realistic,
}

impl NoisePreset {
    /// Name on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            NoisePreset::None => "none",
            NoisePreset::Realistic => "realistic",
        }
    }

    /// The preset as configuration overrides (`KEY=VALUE`), applied before `--set`.
    ///
    /// `realistic`: wheel slip makes odometry read 1.5 % more travel than driven, with white
    /// noise of 0.02 m/s and 0.03 rad/s per 10 ms step on the measured speeds (a random walk of
    /// about 2 mm and 0.2 degrees in 10 s); 1 cm Gaussian range noise; 0.5 % of the beams
    /// dropped (about 3 of the 640 beams of a 60-degree scan, 19 of 3840 at 360 degrees). Where
    /// the driver shim integrates the wheel encoders into odometry (diff-drive, the default), the
    /// same 1.5 % slip is in the encoders, with 0.002 rad of jitter on each reading (a
    /// 4096-count encoder's resolution) and 0.14 rad/s of noise on the measured wheel speeds
    /// (0.03 rad/s on the yaw rate, as above).
    pub const fn overrides(self) -> &'static [&'static str] {
        match self {
            NoisePreset::None => &[],
            NoisePreset::Realistic => &[
                "odometry.linear_scale_error=0.015",
                "odometry.linear_noise_std=0.02",
                "odometry.angular_noise_std=0.03",
                "lidar.noise_std=0.01",
                "lidar.dropout=0.005",
                "wheel_feedback.slip=0.015",
                "wheel_feedback.position_noise_std=0.002",
                "wheel_feedback.velocity_noise_std=0.14",
            ],
        }
    }
}

/// Which kinematic model the simulated base follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobotModel {
    /// Differential drive driven by `pgap/wheel_cmd` (through the driver shim).
    DiffDrive,
    /// Ideal unicycle (v, omega) driven by `pgap/cmd_vel`.
    Unicycle,
    /// Ideal holonomic base (v_x, v_y, omega) driven by `pgap/cmd_vel`.
    Holonomic,
}

impl RobotModel {
    /// Name used on the command line and in results.
    pub const fn name(self) -> &'static str {
        match self {
            RobotModel::DiffDrive => "diff-drive",
            RobotModel::Unicycle => "unicycle",
            RobotModel::Holonomic => "holonomic",
        }
    }
}

/// Wheel dynamics of the differential-drive model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Dynamics {
    /// Wheel speeds equal the command at once.
    FirstOrder,
    /// Wheel speeds follow the command through a motor time constant, with bounded acceleration.
    SecondOrder,
}

config_section! {
    /// `[base]`: the simulated base.
    #[derive(Debug, Clone, PartialEq)]
    pub struct BaseConfig {
        /// Kinematic model: "diff-drive", "unicycle" or "holonomic".
        pub model: RobotModel = RobotModel::DiffDrive, any;
        /// Wheel dynamics of "diff-drive": "first-order" or "second-order".
        pub dynamics: Dynamics = Dynamics::SecondOrder, any;
        /// Wheel radius [m] (must match the driver shim). Default: Kobuki's.
        pub wheel_radius: f64 = 0.035, left_open(0.0, 1.0);
        /// Distance between the wheels [m] (must match the driver shim). Default: Kobuki's.
        pub track_width: f64 = 0.23, left_open(0.0, 5.0);
        /// Second order: largest wheel acceleration [rad/s^2]. Default: 1 m/s^2 at the rim of a
        /// 0.035 m wheel.
        pub max_wheel_accel: f64 = 28.57, left_open(0.0, INF);
        /// Second order: motor time constant [s].
        pub motor_time_constant: f64 = 0.05, closed(0.0, 10.0);
        /// The base brings its wheels to zero when the command in use is older than this [s]
        /// (like a motor controller's watchdog; simulated time).
        pub command_timeout_s: f64 = 0.5, left_open(0.0, INF);
        /// Integration substeps per simulation step (exact arcs over each).
        pub substeps: u32 = 10, closed(1, 1000);
    }
}

config_section! {
    /// `[odometry]`: what the planner is told about the motion (ground truth stays private).
    #[derive(Debug, Clone, PartialEq)]
    pub struct OdometryConfig {
        /// Who publishes pgap/odom for the "diff-drive" base: "shim" (driver-shim integrates
        /// the wheel feedback of pgap/wheel_state, the deployed configuration), "sim" (the
        /// simulator's own odometry: ideal, or with the drift and noise below) or "external"
        /// (neither; another process publishes it). The ideal models ("unicycle",
        /// "holonomic") run without a shim: the simulator publishes their odometry whatever
        /// this says. The settings below apply to the simulator's odometry only.
        pub source: OdomSource = OdomSource::Shim, any;
        /// Publication rate [Hz], at most the step rate (1000 / clock.step_ms).
        pub rate_hz: f64 = 50.0, left_open(0.0, INF);
        /// Standard deviation of white noise on the measured forward and sideways speed [m/s];
        /// drawn once per step (seeded).
        pub linear_noise_std: f64 = 0.0, closed(0.0, INF);
        /// Standard deviation of white noise on the measured yaw rate [rad/s]; drawn once per
        /// step (seeded).
        pub angular_noise_std: f64 = 0.0, closed(0.0, INF);
        /// Systematic scale error of the measured speeds [1]: 0.01 reads 1 % too fast (drift).
        pub linear_scale_error: f64 = 0.0, open(-0.5, 0.5);
        /// Constant bias of the measured yaw rate [rad/s] (heading drift).
        pub angular_bias: f64 = 0.0, closed(-1.0, 1.0);
    }
}

impl OdometryConfig {
    /// True when odometry equals ground truth.
    pub fn is_exact(&self) -> bool {
        self.linear_noise_std == 0.0
            && self.angular_noise_std == 0.0
            && self.linear_scale_error == 0.0
            && self.angular_bias == 0.0
    }
}

config_section! {
    /// `[localizer]`: a perfect localiser fed by the ground truth (`sim-feeder run`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct LocalizerConfig {
        /// "none" (the default: no `pgap/localization`, the planner's map is its odom frame) or
        /// "ground-truth" (the map -> odom transform that puts the odometry the planner receives
        /// on the ground truth; the goal is then sent in the map frame).
        pub source: LocalizerSource = LocalizerSource::None, any;
        /// Publication rate of the transform, in simulated time [Hz].
        pub rate_hz: f64 = 10.0, left_open(0.0, 1000.0);
    }
}

/// What publishes `pgap/localization` in a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LocalizerSource {
    /// Nothing: no localiser.
    None,
    /// The simulator, from the ground truth.
    GroundTruth,
}

impl LocalizerSource {
    /// Name as written in the configuration and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            LocalizerSource::None => "none",
            LocalizerSource::GroundTruth => "ground-truth",
        }
    }
}

/// Which process publishes `pgap/odom` for a differential-drive base.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OdomSource {
    /// driver-shim, from the wheel feedback (`pgap/wheel_state`).
    Shim,
    /// The simulator (ideal odometry, or with the configured drift).
    Sim,
    /// Neither: another process.
    External,
}

impl OdomSource {
    /// Name as written in the configuration and in results.
    pub const fn name(self) -> &'static str {
        match self {
            OdomSource::Shim => "shim",
            OdomSource::Sim => "sim",
            OdomSource::External => "external",
        }
    }
}

config_section! {
    /// `[wheel_feedback]`: the simulated wheel encoders, published every step on
    /// pgap/wheel_state for a "diff-drive" base (the driver shim's sim back end reads them).
    /// Every effect is off by default; noise is seeded.
    #[derive(Debug, Clone, PartialEq)]
    pub struct WheelFeedbackConfig {
        /// Standard deviation of white noise on each reported wheel angle [rad]; drawn per
        /// message and wheel, not accumulated (encoder jitter).
        pub position_noise_std: f64 = 0.0, closed(0.0, 1.0);
        /// Standard deviation of white noise on each reported wheel velocity [rad/s]; drawn per
        /// message and wheel.
        pub velocity_noise_std: f64 = 0.0, closed(0.0, 100.0);
        /// Slip [1]: the fraction of the wheels' rotation that does not move the base (the
        /// encoders count it, the ground truth does not), so wheel odometry over-estimates
        /// distance and turn. 0 is no slip.
        pub slip: f64 = 0.0, closed(0.0, 0.5);
        /// A motor fault to inject into the reported wheel states, for tests of the driver
        /// shim's fault monitor: "none" (the default), "controller-error" (`error` =
        /// `fault_error_code`), "stall-left" (the left encoder stops: zero velocity, its angle
        /// frozen, whatever the command) or "lost" (no more wheel states).
        pub fault: FeedbackFault = FeedbackFault::None, any;
        /// When the injected fault starts, in simulated time since the start of the run [s].
        pub fault_at_s: f64 = 0.0, closed(0.0, 1.0e6);
        /// The controller error code a "controller-error" fault reports (ODrive axis error
        /// bits; non-zero).
        pub fault_error_code: u32 = 1, closed(1, u32::MAX);
    }
}

/// A motor fault the simulated wheel encoders can report (`[wheel_feedback] fault`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FeedbackFault {
    /// Nothing injected.
    None,
    /// The wheel states carry `fault_error_code` in `error`.
    ControllerError,
    /// The left wheel reports zero velocity and a frozen angle.
    StallLeft,
    /// No wheel states are published.
    Lost,
}

impl SimConfig {
    /// Whether the simulator itself publishes `pgap/odom` (always for the ideal models).
    pub fn sim_publishes_odometry(&self) -> bool {
        self.base.model != RobotModel::DiffDrive || self.odometry.source == OdomSource::Sim
    }

    /// Whether driver-shim publishes `pgap/odom` (a "diff-drive" base with source "shim").
    pub fn shim_publishes_odometry(&self) -> bool {
        self.base.model == RobotModel::DiffDrive && self.odometry.source == OdomSource::Shim
    }
}

/// Shape of the bumper footprint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FootprintShape {
    /// A disc of `radius` centred on the base origin.
    Circle,
    /// A `length` x `width` rectangle centred on the base origin, aligned with the base.
    Rectangle,
}

config_section! {
    /// `[footprint]`: the bumper. Only the selected shape's sizes are checked.
    #[derive(Debug, Clone, PartialEq)]
    pub struct FootprintConfig {
        /// "circle" (radius) or "rectangle" (length x width, centred, along the base).
        pub shape: FootprintShape = FootprintShape::Circle, any;
        /// Circle radius [m], within (0, 5]. Default: the benchmark's bumper.
        pub radius: f64 = 0.2, any;
        /// Rectangle extent along the base's x axis [m], within (0, 10].
        pub length: f64 = 0.4, any;
        /// Rectangle extent along the base's y axis [m], within (0, 10].
        pub width: f64 = 0.4, any;
    }
}

config_section! {
    /// `[run]`: outcome rules of `sim-feeder run`.
    #[derive(Debug, Clone, PartialEq)]
    pub struct RunConfig {
        /// Success when the ground-truth position is within this distance of the goal [m];
        /// also sent to the planner as the goal tolerance.
        pub goal_tolerance: f64 = 0.5, left_open(0.0, INF);
        /// Timeout in simulated time [s].
        pub timeout_s: f64 = 600.0, left_open(0.0, 1.0e7);
        /// How long after the planner reports the goal reached the robot may still come to rest
        /// inside the tolerance [s]; a robot still outside it then ends the run as `off_goal`.
        pub settle_s: f64 = 2.0, left_open(0.0, INF);
    }
}

/// The override that puts a daemon (or the simulator itself) on the simulator's lockstep clock.
pub const LOCKSTEP_SETTING: &str = "clock.mode=\"lockstep\"";

impl SimConfig {
    /// What driver-shim runs with on this simulated base, as `KEY=VALUE` overrides: the lockstep
    /// clock, the simulated back end and the base's wheel geometry. `sim-feeder run` gives them
    /// to the shim process, `pgap-inproc` loads its in-process shim core from them.
    pub fn shim_settings(&self) -> Vec<String> {
        vec![
            LOCKSTEP_SETTING.to_owned(),
            "backend.kind=\"sim\"".to_owned(),
            format!("kinematics.wheel_radius={:?}", self.base.wheel_radius),
            format!("kinematics.track_width={:?}", self.base.track_width),
        ]
    }

    /// What driver-shim additionally runs with when it publishes the odometry
    /// ([`SimConfig::shim_publishes_odometry`]; none otherwise): publishing on, from `start`.
    pub fn shim_odometry_settings(&self, start: interfaces::msg::Pose2D) -> Vec<String> {
        if !self.shim_publishes_odometry() {
            return Vec::new();
        }
        vec![
            "odometry.publish=true".to_owned(),
            format!("odometry.initial_x={:?}", start.x),
            format!("odometry.initial_y={:?}", start.y),
            format!("odometry.initial_yaw={:?}", start.yaw),
        ]
    }

    /// Simulated time per step \[ns\].
    pub fn step_ns(&self) -> u64 {
        self.clock.step_ms * 1_000_000
    }

    /// Loads the defaults, then `file`, then `overrides` (`KEY=VALUE`), and checks; the error
    /// lists every problem with its file position or override.
    pub fn load(file: Option<&std::path::Path>, overrides: &[String]) -> Result<Self, interfaces::config::ConfigError> {
        interfaces::config::load_checked(&Self::default(), file, overrides, Self::check)
    }

    /// The annotated TOML of this configuration, as `--print-default-config` prints it.
    pub fn annotated(&self) -> String {
        interfaces::params::annotated_toml(self)
    }

    /// Pushes every value out of range and every broken rule between fields.
    pub fn check(&self, out: &mut Vec<RangeError>) {
        self.check_ranges("", out);
        let c = &self.clock;
        let step_rate = 1000.0 / c.step_ms.max(1) as f64;
        let l = &self.lidar;
        if l.range_max <= l.range_min {
            out.push(RangeError::rule(
                "lidar.range_max",
                l.range_max,
                format!("above lidar.range_min = {}", l.range_min),
            ));
        }
        for (field, rate) in [("lidar.rate_hz", l.rate_hz), ("odometry.rate_hz", self.odometry.rate_hz)] {
            if rate > step_rate {
                out.push(RangeError::rule(
                    field,
                    rate,
                    format!("at most the step rate {step_rate} Hz (clock.step_ms = {})", c.step_ms),
                ));
            }
        }
        let f = &self.footprint;
        match f.shape {
            FootprintShape::Circle => check_range(f.radius, Range::left_open(0.0, 5.0), "footprint", "radius", out),
            FootprintShape::Rectangle => {
                check_range(f.length, Range::left_open(0.0, 10.0), "footprint", "length", out);
                check_range(f.width, Range::left_open(0.0, 10.0), "footprint", "width", out);
            }
        }
    }

    /// Checks every range and the consistency between fields; the error names the first
    /// problem's field ([`check`](Self::check) lists them all).
    pub fn validate(&self) -> Result<(), SimError> {
        let mut out = Vec::new();
        self.check(&mut out);
        out.into_iter().next().map_or(Ok(()), |e| Err(SimError::Config(e.to_string())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_benchmark_and_the_driver_shim() {
        let c = SimConfig::default();
        c.validate().unwrap();
        assert_eq!(c.lidar.beam_count(), 3840);
        let narrow = LidarConfig { fov_deg: 60.0, ..Default::default() };
        assert_eq!(narrow.beam_count(), 640);
        assert_eq!((c.base.wheel_radius, c.base.track_width), (0.035, 0.23));
        assert_eq!(c.step_ns(), 10_000_000);
    }

    #[test]
    fn defaults_round_trip_through_toml() {
        let c = SimConfig::default();
        let text = toml::to_string(&c).unwrap();
        let back: SimConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn the_printed_defaults_are_the_defaults() {
        let parsed: SimConfig = toml::from_str(&SimConfig::default().annotated()).unwrap();
        assert_eq!(parsed, SimConfig::default());
    }

    #[test]
    fn only_the_selected_footprint_shape_is_checked() {
        let c = SimConfig { footprint: FootprintConfig { length: -1.0, ..Default::default() }, ..Default::default() };
        c.validate().unwrap();
        let rect = FootprintConfig { shape: FootprintShape::Rectangle, ..c.footprint.clone() };
        let e = SimConfig { footprint: rect, ..c }.validate().unwrap_err().to_string();
        assert!(e.contains("footprint.length = -1 is out of range: must be within (0, 10]"), "{e}");
    }

    #[test]
    fn the_deployed_example_parses_and_validates() {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/config/sim-feeder.toml");
        SimConfig::load(Some(&file), &[]).unwrap();
    }

    #[test]
    fn out_of_range_values_name_the_field() {
        type Case = (fn(&mut SimConfig), &'static str);
        let cases: [Case; 11] = [
            (|c| c.lidar.fov_deg = 30.0, "lidar.fov_deg"),
            (|c| c.lidar.beams = Some(5000), "lidar.beams"),
            (|c| c.lidar.range_max = 0.01, "lidar.range_max"),
            (|c| c.lidar.rate_hz = 500.0, "lidar.rate_hz"),
            (|c| c.lidar.dropout = 1.0, "lidar.dropout"),
            (|c| c.base.wheel_radius = f64::NAN, "base.wheel_radius"),
            (|c| c.base.substeps = 0, "base.substeps"),
            (|c| c.clock.step_ms = 0, "clock.step_ms"),
            (|c| c.odometry.linear_scale_error = 2.0, "odometry.linear_scale_error"),
            (|c| c.footprint.radius = -1.0, "footprint.radius"),
            (|c| c.run.timeout_s = f64::INFINITY, "run.timeout_s"),
        ];
        for (mutate, field) in cases {
            let mut c = SimConfig::default();
            mutate(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e} should name {field}");
        }
    }

    #[test]
    fn the_realistic_noise_preset_is_valid_and_sets_what_it_documents() {
        let o: Vec<String> = NoisePreset::Realistic.overrides().iter().map(|s| (*s).to_owned()).collect();
        let c: SimConfig = interfaces::config::layered(&SimConfig::default(), None, &o).unwrap();
        c.validate().unwrap();
        assert_eq!((c.odometry.linear_scale_error, c.lidar.noise_std, c.lidar.dropout), (0.015, 0.01, 0.005));
        assert_eq!(c.wheel_feedback.slip, 0.015);
        assert!(!c.odometry.is_exact());
        assert!(NoisePreset::None.overrides().is_empty());
    }

    #[test]
    fn unknown_keys_are_rejected_by_layered_loading() {
        let e = interfaces::config::layered(&SimConfig::default(), None, &["lidar.beems=10".into()])
            .unwrap_err()
            .to_string();
        assert!(e.contains("beems"), "{e}");
        let c: SimConfig =
            interfaces::config::layered(&SimConfig::default(), None, &["base.model=\"holonomic\"".into()]).unwrap();
        assert_eq!(c.base.model, RobotModel::Holonomic);
    }
}
