//! Every parameter of the Potential Gap planner, with unit, default and valid range.
//!
//! Defaults are the reference implementation's effective values
//! (docs: DEPARTURES.md lists changes) for the nonholonomic robot; [`PgConfig::holonomic`] is the
//! paper's idealised holonomic setting. The daemon nests this under `[planner]`.

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

/// Which preset a configuration starts from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// Differential drive: radial extension and projection on, tau_GA = 3 pi / 4.
    Nonholonomic,
    /// Fully actuated first-order robot: tau_GA = pi/2, wider merging, r_max 0.5 m.
    Holonomic,
}

/// How the robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kinematics {
    /// Differential drive / unicycle: v = u1, omega = lambda_y u2 + u3, v >= 0.
    Nonholonomic,
    /// Fully actuated: (v_x, v_y, omega) = u.
    Holonomic,
}

/// Shape of the robot for collision checking.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "shape", deny_unknown_fields)]
pub enum Footprint {
    /// A disc centred on the base origin.
    Circle {
        /// Radius [m], default 0.2, range (0, 2].
        radius: f64,
    },
    /// A rectangle around the base origin (x forward, y left).
    Rectangle {
        /// Extent ahead of the origin [m].
        front: f64,
        /// Extent behind the origin [m].
        rear: f64,
        /// Half width [m].
        half_width: f64,
    },
}

impl Footprint {
    /// Radius of the smallest disc around the origin that contains the footprint [m].
    pub fn circumscribed_radius(&self) -> f64 {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rectangle { front, rear, half_width } => front.max(rear).hypot(half_width),
        }
    }

    /// Radius of the largest disc around the origin inside the footprint [m].
    pub fn inscribed_radius(&self) -> f64 {
        match *self {
            Footprint::Circle { radius } => radius,
            Footprint::Rectangle { front, rear, half_width } => front.min(rear).min(half_width),
        }
    }
}

/// `[planner.robot]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Motion model. Default nonholonomic.
    pub kinematics: Kinematics,
    /// Footprint for perception-space collision checking. Default circle of radius 0.2 m.
    pub footprint: Footprint,
    /// Inscribed radius r_ins [m] used by gap detection (a gap must be wider than 2 r_ins) and
    /// scoring. Default 0.2, range (0, 2].
    pub inscribed_radius: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            kinematics: Kinematics::Nonholonomic,
            footprint: Footprint::Circle { radius: 0.2 },
            inscribed_radius: 0.2,
        }
    }
}

/// `[planner.egocircle]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EgocircleConfig {
    /// Number of bins N around the robot. Default 512, range 16..=8192.
    pub bins: usize,
    /// Depth beyond which nothing is kept [m]; empty bins read this. Default 3.0, range (0.5, 30].
    pub max_depth: f64,
    /// Space never observed (outside a narrow field of view) counts as free only this far
    /// beyond the footprint's inscribed radius [m], for the collision check. Default 0.5, range
    /// [0, 30].
    pub unknown_free: f64,
}

impl Default for EgocircleConfig {
    fn default() -> Self {
        Self { bins: 512, max_depth: 3.0, unknown_free: 0.5 }
    }
}

/// `[planner.gaps]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GapConfig {
    /// tau_alpha: a gap whose near-side angle exceeds this is radial [rad]. Default 3 pi / 4,
    /// range (pi/2, pi).
    pub tau_alpha: f64,
    /// c_a: largest angular span over which swept gap prioritisation merges [rad]. Default pi/2
    /// (nonholonomic; 128 of 512 bins), pi for the holonomic preset. Range (0, 2 pi].
    pub merge_angle: f64,
    /// c_d: largest range difference of a radial and a swept gap that merge [m]. Default 0.2,
    /// range [0, 5].
    pub merge_distance: f64,
    /// tau_GA: gaps wider than this are closed to this width around the goal bearing [rad].
    /// Default 3 pi / 4 (nonholonomic, radial extension halves it below pi/2), pi/2 (holonomic).
    /// Range [0.1, pi]. The reference's effective pi puts the chord of a closed gap with
    /// equidistant endpoints through the robot itself, leaving no gap region; 3 pi / 4 keeps it
    /// a proper triangle.
    pub close_angle: f64,
    /// Convert radial gaps into swept gaps by rotating the far side. Default true.
    pub radial_conversion: bool,
    /// epsilon_1 of radial conversion and local-goal placement [m]. Default 0.2, range (0, 2].
    pub eps1: f64,
    /// epsilon_2 of radial conversion and local-goal placement [m]. Default 0.2, range (0, 2].
    pub eps2: f64,
    /// Radial extension: shift the gap's polar origin behind the robot by the free radius.
    /// Default true (nonholonomic), false (holonomic).
    pub radial_extension: bool,
    /// Gaps kept after simplification (the buffers are sized from it). Default 64, range
    /// 1..=1024.
    pub max_gaps: usize,
    /// Add a straight trajectory to the local goal when it is visible in free space outside
    /// every gap (a goal in front of a wall lies in no gap). Default true.
    pub direct_goal: bool,
    /// The reference implementation's visible-goal rule: when the local goal is visible (within
    /// two robot radii, inside the free disc of the egocircle, or nearer than every range within
    /// 45 degrees of its bearing), every gap's local goal is the local goal itself and its
    /// trajectory flows straight to it. Default false: measured on its own in FAILURE-ANALYSIS.md
    /// (cause 5), not yet in the ablation that chooses the defaults.
    pub visible_goal: bool,
}

impl Default for GapConfig {
    fn default() -> Self {
        Self {
            tau_alpha: 3.0 * PI / 4.0,
            merge_angle: PI / 2.0,
            merge_distance: 0.2,
            close_angle: 0.75 * PI,
            radial_conversion: true,
            eps1: 0.2,
            eps2: 0.2,
            radial_extension: true,
            max_gaps: 64,
            direct_goal: true,
            visible_goal: false,
        }
    }
}

/// `[planner.trajectory]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// sigma: angular band of the circulation terms [rad]. Default 0.3, range (0, 3].
    pub sigma: f64,
    /// Euler integration step of the field [s]. Default 0.01, range (0, 0.1].
    pub dt: f64,
    /// Integration horizon [s]. Default 10, range (0, 60].
    pub horizon: f64,
    /// Smallest distance between kept poses [m]. Default 0.05, range (0, 1].
    pub pose_spacing: f64,
    /// Integration stops this far beyond the gap's endpoint ranges [m]. Default 0.18, range
    /// [0, 2].
    pub pass_margin: f64,
    /// Integration stops this close to the gap's goal [m]. Default 0.1, range (0, 1].
    pub goal_reached: f64,
    /// Poses kept per trajectory (buffers are sized from it). Default 160, range 8..=4096.
    pub max_poses: usize,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            sigma: 0.3,
            dt: 0.01,
            horizon: 10.0,
            pose_spacing: 0.05,
            pass_margin: 0.18,
            goal_reached: 0.1,
            max_poses: 160,
        }
    }
}

/// `[planner.scoring]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScoringConfig {
    /// Poses closer than inflation_ratio * r_ins to an obstacle make a trajectory infeasible.
    /// Default 1.2, range [1, 3].
    pub inflation_ratio: f64,
    /// When no trajectory is feasible at `inflation_ratio` (clutter), they are scored again at
    /// this smaller ratio before giving up; equal to `inflation_ratio` disables it. Default 1.1,
    /// range [1, inflation_ratio].
    pub relaxed_inflation_ratio: f64,
    /// c_obs: obstacle cost weight (negative). Default -1, range [-100, 0].
    pub c_obs: f64,
    /// w1: weight of the final pose's distance to the local goal [1/m]. Default 10, range
    /// [0, 1000].
    pub w1: f64,
    /// w2: decay of the obstacle cost with distance [1/m]. Default 3, range (0, 100].
    pub w2: f64,
    /// r_max: obstacles farther than this cost nothing [m]. Default 0.3 (nonholonomic), 0.5
    /// (holonomic). Range (0, 5].
    pub r_max: f64,
    /// Poses summed into the score. Default 30, range 1..=4096.
    pub poses: usize,
    /// Extra clearance added to the footprint in the perception-space collision check [m].
    /// Default 0.0, range [0, 1].
    pub collision_margin: f64,
    /// Switching hysteresis: a new trajectory replaces the executing one only if it scores
    /// higher by this much per pose compared. The reference's factor 1 (a margin of 30 with 30
    /// poses, i.e. 3 m of end-point distance at w1 = 10) keeps a poor trajectory far too long.
    /// Default 0.1, range [0, 10].
    pub switch_margin: f64,
}

impl Default for ScoringConfig {
    fn default() -> Self {
        Self {
            inflation_ratio: 1.2,
            relaxed_inflation_ratio: 1.1,
            c_obs: -1.0,
            w1: 10.0,
            w2: 3.0,
            r_max: 0.3,
            poses: 30,
            collision_margin: 0.0,
            switch_margin: 0.1,
        }
    }
}

/// `[planner.control]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// The target pose is this many poses ahead of the nearest one. Default 4 (the reference's
    /// 2 puts the target 0.1 m ahead, so v = k_x * 0.1 m = 0.2 m/s, under half the speed limit;
    /// 4 halved the time to goal on the benchmark worlds with no loss of success), 2 in the
    /// holonomic preset. Range 0..=100.
    pub lookahead_poses: usize,
    /// k_x: gain on the forward error [1/s]. Default 2, range [0, 50].
    pub k_x: f64,
    /// k_y: gain on the lateral error [1/s]. Default 3.5, range [0, 50].
    pub k_y: f64,
    /// k_turn: gain on the heading error [1/s]. Default 0.5, range [0, 50].
    pub k_turn: f64,
    /// lambda_y: lateral error to yaw rate in the nonholonomic conversion [rad/m]. Default 1,
    /// range [0, 50].
    pub lambda_y: f64,
    /// The command is rolled forward this long and checked in perception space; its
    /// translation is reduced if the body would hit an obstacle [s]; 0 disables. Default 0.6,
    /// range [0, 5].
    pub guard_horizon: f64,
    /// Clearance added to the footprint for that check [m]. Default 0.02, range [0, 1].
    pub guard_margin: f64,
    /// With no feasible trajectory the robot turns in place at this rate to look around (a
    /// narrow field of view uncovers unknown space) [rad/s]; 0 stops instead. Default 0.6,
    /// range [0, 5].
    pub look_omega: f64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            lookahead_poses: 4,
            k_x: 2.0,
            k_y: 3.5,
            k_turn: 0.5,
            lambda_y: 1.0,
            guard_horizon: 0.6,
            guard_margin: 0.02,
            look_omega: 0.6,
        }
    }
}

/// `[planner.projection]`: the safety projection operator on the command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProjectionConfig {
    /// Apply the projection operator. Default true.
    pub enabled: bool,
    /// r_min: at this obstacle distance the approaching component is fully removed [m].
    /// Default 0.36, range (0, r_nom).
    pub r_min: f64,
    /// r_nom: beyond this obstacle distance the command is untouched [m]. Default 1.0, range
    /// (r_min, 10].
    pub r_nom: f64,
    /// Nonholonomic base: apply the projection to the velocity the base realises, (v, 0), as
    /// well as to the planar control u: the forward speed becomes v (1 - psi n_x^2) while it
    /// approaches the nearest obstacle (n: unit vector away from it), so a head-on approach
    /// ends at r_min. Default true.
    pub realized: bool,
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        Self { enabled: true, r_min: 0.36, r_nom: 1.0, realized: true }
    }
}

/// `[planner.limits]`: output limits of the command for the real base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest forward speed [m/s]. Default 0.5, range (0, 10].
    pub max_v_x: f64,
    /// Largest lateral speed [m/s] (holonomic only). Default 0.5, range [0, 10].
    pub max_v_y: f64,
    /// Largest yaw rate [rad/s]. Default 1.5, range (0, 20].
    pub max_omega: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self { max_v_x: 0.5, max_v_y: 0.5, max_omega: 1.5 }
    }
}

/// The whole planner configuration (`[planner]` of the daemon's file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PgConfig {
    /// Robot model and footprint.
    pub robot: RobotConfig,
    /// Egocircle resolution and depth.
    pub egocircle: EgocircleConfig,
    /// Gap detection and manipulation.
    pub gaps: GapConfig,
    /// Field integration.
    pub trajectory: TrajectoryConfig,
    /// Trajectory scoring.
    pub scoring: ScoringConfig,
    /// Trajectory controller.
    pub control: ControlConfig,
    /// Safety projection operator.
    pub projection: ProjectionConfig,
    /// Output limits.
    pub limits: LimitsConfig,
}

impl PgConfig {
    /// The preset's configuration.
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Nonholonomic => Self::default(),
            Preset::Holonomic => Self::holonomic(),
        }
    }

    /// The paper's idealised holonomic setting.
    pub fn holonomic() -> Self {
        let mut c = Self::default();
        c.robot.kinematics = Kinematics::Holonomic;
        c.gaps.merge_angle = PI;
        c.gaps.close_angle = PI / 2.0;
        c.gaps.radial_extension = false;
        c.scoring.r_max = 0.5;
        // The paper's idealised setting; 4 poses did not help the holonomic robot (measured).
        c.control.lookahead_poses = 2;
        c
    }

    /// Checks every range and consistency rule; the message names the field as
    /// `<prefix>.<section>.<field>`.
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        let mut v = Check { prefix, err: None };
        let r = &self.robot;
        match r.footprint {
            Footprint::Circle { radius } => v.open("robot.footprint.radius", radius, 0.0, 2.0),
            Footprint::Rectangle { front, rear, half_width } => {
                v.open("robot.footprint.front", front, 0.0, 5.0);
                v.open("robot.footprint.rear", rear, 0.0, 5.0);
                v.open("robot.footprint.half_width", half_width, 0.0, 5.0);
            }
        }
        v.open("robot.inscribed_radius", r.inscribed_radius, 0.0, 2.0);
        let e = &self.egocircle;
        v.count("egocircle.bins", e.bins, 16, 8192);
        v.open("egocircle.max_depth", e.max_depth, 0.5, 30.0 + 1e-9);
        v.closed("egocircle.unknown_free", e.unknown_free, 0.0, 30.0);
        let g = &self.gaps;
        v.open("gaps.tau_alpha", g.tau_alpha, PI / 2.0, PI);
        v.open("gaps.merge_angle", g.merge_angle, 0.0, 2.0 * PI + 1e-9);
        v.closed("gaps.merge_distance", g.merge_distance, 0.0, 5.0);
        v.closed("gaps.close_angle", g.close_angle, 0.1, PI);
        v.open("gaps.eps1", g.eps1, 0.0, 2.0 + 1e-9);
        v.open("gaps.eps2", g.eps2, 0.0, 2.0 + 1e-9);
        v.count("gaps.max_gaps", g.max_gaps, 1, 1024);
        let t = &self.trajectory;
        v.open("trajectory.sigma", t.sigma, 0.0, 3.0 + 1e-9);
        v.open("trajectory.dt", t.dt, 0.0, 0.1 + 1e-12);
        v.open("trajectory.horizon", t.horizon, 0.0, 60.0 + 1e-9);
        v.open("trajectory.pose_spacing", t.pose_spacing, 0.0, 1.0 + 1e-12);
        v.closed("trajectory.pass_margin", t.pass_margin, 0.0, 2.0);
        v.open("trajectory.goal_reached", t.goal_reached, 0.0, 1.0 + 1e-12);
        v.count("trajectory.max_poses", t.max_poses, 8, 4096);
        let s = &self.scoring;
        v.closed("scoring.inflation_ratio", s.inflation_ratio, 1.0, 3.0);
        v.closed("scoring.relaxed_inflation_ratio", s.relaxed_inflation_ratio, 1.0, s.inflation_ratio.max(1.0));
        v.closed("scoring.c_obs", s.c_obs, -100.0, 0.0);
        v.closed("scoring.w1", s.w1, 0.0, 1000.0);
        v.open("scoring.w2", s.w2, 0.0, 100.0 + 1e-9);
        v.open("scoring.r_max", s.r_max, 0.0, 5.0 + 1e-9);
        v.count("scoring.poses", s.poses, 1, 4096);
        v.closed("scoring.collision_margin", s.collision_margin, 0.0, 1.0);
        v.closed("scoring.switch_margin", s.switch_margin, 0.0, 10.0);
        let c = &self.control;
        v.count("control.lookahead_poses", c.lookahead_poses, 0, 100);
        v.closed("control.k_x", c.k_x, 0.0, 50.0);
        v.closed("control.k_y", c.k_y, 0.0, 50.0);
        v.closed("control.k_turn", c.k_turn, 0.0, 50.0);
        v.closed("control.lambda_y", c.lambda_y, 0.0, 50.0);
        v.closed("control.guard_horizon", c.guard_horizon, 0.0, 5.0);
        v.closed("control.guard_margin", c.guard_margin, 0.0, 1.0);
        v.closed("control.look_omega", c.look_omega, 0.0, 5.0);
        let p = &self.projection;
        v.open("projection.r_min", p.r_min, 0.0, 10.0);
        v.open("projection.r_nom", p.r_nom, 0.0, 10.0 + 1e-9);
        if v.err.is_none() && p.r_min >= p.r_nom {
            v.err = Some(format!(
                "{prefix}.projection.r_min = {} must be smaller than {prefix}.projection.r_nom = {}",
                p.r_min, p.r_nom
            ));
        }
        let l = &self.limits;
        v.open("limits.max_v_x", l.max_v_x, 0.0, 10.0 + 1e-9);
        v.closed("limits.max_v_y", l.max_v_y, 0.0, 10.0);
        v.open("limits.max_omega", l.max_omega, 0.0, 20.0 + 1e-9);
        if v.err.is_none() && t.pose_spacing * 4.0 > e.max_depth {
            v.err = Some(format!(
                "{prefix}.trajectory.pose_spacing = {} is too coarse for {prefix}.egocircle.max_depth = {}",
                t.pose_spacing, e.max_depth
            ));
        }
        match v.err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

struct Check<'a> {
    prefix: &'a str,
    err: Option<String>,
}

impl Check<'_> {
    fn fail(&mut self, field: &str, value: impl core::fmt::Display, range: &str) {
        if self.err.is_none() {
            self.err = Some(format!("{}.{field} = {value} is out of range: must be {range}", self.prefix));
        }
    }

    /// lo < x <= hi
    fn open(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if !(x.is_finite() && x > lo && x <= hi) {
            self.fail(field, x, &format!("> {lo} and <= {hi}"));
        }
    }

    /// lo <= x <= hi
    fn closed(&mut self, field: &str, x: f64, lo: f64, hi: f64) {
        if !(x.is_finite() && x >= lo && x <= hi) {
            self.fail(field, x, &format!("within [{lo}, {hi}]"));
        }
    }

    fn count(&mut self, field: &str, x: usize, lo: usize, hi: usize) {
        if !(lo..=hi).contains(&x) {
            self.fail(field, x, &format!("within {lo}..={hi}"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid() {
        PgConfig::default().validate("planner").unwrap();
        PgConfig::holonomic().validate("planner").unwrap();
    }

    #[test]
    fn out_of_range_and_inconsistent_values_name_the_field() {
        let mut c = PgConfig::default();
        c.egocircle.bins = 8;
        assert!(c.validate("planner").unwrap_err().contains("planner.egocircle.bins"));
        let mut c = PgConfig::default();
        c.projection.r_min = 1.0;
        c.projection.r_nom = 0.5;
        assert!(c.validate("planner").unwrap_err().contains("planner.projection.r_min"));
        let mut c = PgConfig::default();
        c.trajectory.sigma = f64::NAN;
        assert!(c.validate("planner").unwrap_err().contains("planner.trajectory.sigma"));
        let mut c = PgConfig::default();
        c.robot.footprint = Footprint::Rectangle { front: 0.3, rear: -0.1, half_width: 0.2 };
        assert!(c.validate("p").unwrap_err().contains("p.robot.footprint.rear"));
    }

    #[test]
    fn the_configuration_round_trips_through_toml() {
        let c = PgConfig::holonomic();
        let text = toml::to_string(&c).unwrap();
        let back: PgConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
        let e = toml::from_str::<PgConfig>("[gaps]\nsigmaa = 1").unwrap_err().to_string();
        assert!(e.contains("sigmaa"), "{e}");
    }
}
