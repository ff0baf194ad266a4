//! Every parameter of the Potential Gap planner, with unit, default and valid range.
//!
//! Defaults are the reference implementation's effective values
//! (docs: DEPARTURES.md lists changes) for the nonholonomic robot; [`PgConfig::holonomic`] is the
//! paper's idealised holonomic setting. The daemon nests this under `[planner]`.

use core::f64::consts::PI;

use interfaces::config_section;
use interfaces::params::{Range, RangeError, Section, check_range};
use serde::{Deserialize, Serialize};

/// Which preset a configuration starts from (the command line's `--preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// Differential drive: radial extension and projection on, tau_GA = 3 pi / 4.
    Nonholonomic,
    /// Fully actuated first-order robot: tau_GA = pi/2, wider merging, r_max 0.5 m.
    Holonomic,
}

impl Preset {
    /// Every preset, in the order `--help` lists them.
    pub const ALL: [Preset; 2] = [Preset::Nonholonomic, Preset::Holonomic];

    /// The name as written on the command line and in logs.
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Nonholonomic => "nonholonomic",
            Preset::Holonomic => "holonomic",
        }
    }
}

/// A name that is no preset.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown preset '{0}': expected nonholonomic or holonomic")]
pub struct UnknownPreset(pub String);

impl core::str::FromStr for Preset {
    type Err = UnknownPreset;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| UnknownPreset(s.to_owned()))
    }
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

/// Shape of the robot for collision checking: the one footprint type of the workspace.
pub use interfaces::geometry::Footprint;

config_section! {
    /// `[planner.robot]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct RobotConfig {
        /// Motion model: "nonholonomic" or "holonomic".
        pub kinematics: Kinematics = Kinematics::Nonholonomic, any;
        /// Footprint for perception-space collision checking: { shape = "circle", radius } or
        /// { shape = "rectangle", front, rear, half_width } [m]; radius within (0, 2], the
        /// rectangle's extents within (0, 5].
        pub footprint: Footprint = Footprint::Circle { radius: 0.2 }, any;
        /// Inscribed radius r_ins [m] used by gap detection (a gap must be wider than 2 r_ins)
        /// and scoring.
        pub inscribed_radius: f64 = 0.2, left_open(0.0, 2.0);
    }
}

config_section! {
    /// `[planner.egocircle]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct EgocircleConfig {
        /// Number of bins N around the robot.
        pub bins: usize = 512, closed(16, 8192);
        /// Depth beyond which nothing is kept [m]; empty bins read this.
        pub max_depth: f64 = 3.0, left_open(0.5, 30.0);
        /// Space never observed (outside a narrow field of view) counts as free this far beyond
        /// the footprint's inscribed radius around the robot's current position [m], for the
        /// collision check: a centred narrow lidar never sees the flanks of the next few
        /// decimetres of its own path.
        pub unknown_free: f64 = 0.2, closed(0.0, 30.0);
        /// Path length along a candidate trajectory within which its footprint must lie in
        /// space known to be free [m]; beyond it space never observed counts as free, as in the
        /// paper (the robot observes it on the way, or re-plans before it gets there).
        pub known_horizon: f64 = 0.3, closed(0.0, 1000.0);
    }
}

config_section! {
    /// `[planner.gaps]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct GapConfig {
        /// tau_alpha: a gap whose near-side angle exceeds this is radial [rad]. Default 3 pi / 4,
        /// range (pi/2, pi].
        pub tau_alpha: f64 = 3.0 * PI / 4.0, left_open(PI / 2.0, PI);
        /// c_a: largest angular span over which swept gap prioritisation merges [rad]. Default
        /// pi/2 (nonholonomic; 128 of 512 bins), pi for the holonomic preset; range (0, 2 pi].
        pub merge_angle: f64 = PI / 2.0, left_open(0.0, 2.0 * PI);
        /// c_d: largest range difference of a radial and a swept gap that merge [m].
        pub merge_distance: f64 = 0.2, closed(0.0, 5.0);
        /// tau_GA: gaps wider than this are closed to this width around the goal bearing [rad].
        /// Default 3 pi / 4 (nonholonomic, radial extension halves it below pi/2), pi/2
        /// (holonomic); range [0.1, pi]. The reference's effective pi puts the chord of a closed
        /// gap with equidistant endpoints through the robot itself, leaving no gap region;
        /// 3 pi / 4 keeps it a proper triangle.
        pub close_angle: f64 = 0.75 * PI, closed(0.1, PI);
        /// Convert radial gaps into swept gaps by rotating the far side.
        pub radial_conversion: bool = true, any;
        /// epsilon_1 of radial conversion and local-goal placement [m].
        pub eps1: f64 = 0.2, left_open(0.0, 2.0);
        /// epsilon_2 of radial conversion and local-goal placement [m].
        pub eps2: f64 = 0.2, left_open(0.0, 2.0);
        /// Radial extension: shift the gap's polar origin behind the robot by the free radius.
        /// On for the nonholonomic preset, off for the holonomic one.
        pub radial_extension: bool = true, any;
        /// Gaps kept after simplification (the buffers are sized from it); at most the capacity
        /// of the `pgap/gaps` message, which reports every one.
        pub max_gaps: usize = 64, closed(1, interfaces::msg::MAX_GAPS);
        /// Add a straight trajectory to the local goal when it is visible in free space outside
        /// every gap (a goal in front of a wall lies in no gap).
        pub direct_goal: bool = true, any;
        /// The reference implementation's visible-goal rule: when the local goal is visible
        /// (within two robot radii, inside the free disc of the egocircle, or nearer than every
        /// range within 45 degrees of its bearing), every gap's local goal is the local goal
        /// itself and its trajectory flows straight to it. Off by default: measured on its own
        /// in FAILURE-ANALYSIS.md (cause 5), not yet in the ablation that chooses the defaults.
        pub visible_goal: bool = false, any;
    }
}

config_section! {
    /// `[planner.trajectory]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrajectoryConfig {
        /// sigma: angular band of the circulation terms [rad].
        pub sigma: f64 = 0.3, left_open(0.0, 3.0);
        /// Euler integration step of the field [s].
        pub dt: f64 = 0.01, left_open(0.0, 0.1);
        /// Integration horizon [s].
        pub horizon: f64 = 10.0, left_open(0.0, 60.0);
        /// Smallest distance between kept poses [m]; at most a quarter of egocircle.max_depth.
        pub pose_spacing: f64 = 0.05, left_open(0.0, 1.0);
        /// Integration stops this far beyond the gap's endpoint ranges [m].
        pub pass_margin: f64 = 0.18, closed(0.0, 2.0);
        /// Integration stops this close to the gap's goal [m].
        pub goal_reached: f64 = 0.1, left_open(0.0, 1.0);
        /// Poses kept per trajectory (buffers are sized from it).
        pub max_poses: usize = 160, closed(8, 4096);
    }
}

config_section! {
    /// `[planner.scoring]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct ScoringConfig {
        /// Poses closer than inflation_ratio * r_ins to an obstacle make a trajectory
        /// infeasible.
        pub inflation_ratio: f64 = 1.2, closed(1.0, 3.0);
        /// When no trajectory is feasible at `inflation_ratio` (clutter), they are scored again
        /// at this smaller ratio before giving up. At most inflation_ratio; equal to it disables
        /// the re-scoring (the default, 1.2 = the default inflation_ratio: set both when raising
        /// the clearance). Off by default: the 280-scenario ablation shows no gain from it
        /// (docs/DEPARTURES.md); 1.1 is the value measured.
        pub relaxed_inflation_ratio: f64 = 1.2, closed(1.0, 3.0);
        /// c_obs: obstacle cost weight (negative).
        pub c_obs: f64 = -1.0, closed(-100.0, 0.0);
        /// w1: weight of the final pose's distance to the local goal [1/m].
        pub w1: f64 = 10.0, closed(0.0, 1000.0);
        /// w2: decay of the obstacle cost with distance [1/m].
        pub w2: f64 = 3.0, left_open(0.0, 100.0);
        /// r_max: obstacles farther than this cost nothing [m]. Default 0.3 (nonholonomic), 0.5
        /// (holonomic).
        pub r_max: f64 = 0.3, left_open(0.0, 5.0);
        /// Poses summed into the score.
        pub poses: usize = 30, closed(1, 4096);
        /// Extra clearance added to the footprint in the perception-space collision check [m].
        pub collision_margin: f64 = 0.0, closed(0.0, 1.0);
        /// Switching hysteresis: a new trajectory replaces the executing one only if it scores
        /// higher by this much per pose compared. The reference's factor 1 (a margin of 30 with
        /// 30 poses, i.e. 3 m of end-point distance at w1 = 10) keeps a poor trajectory far too
        /// long.
        pub switch_margin: f64 = 0.1, closed(0.0, 10.0);
    }
}

config_section! {
    /// `[planner.control]`
    #[derive(Debug, Clone, PartialEq)]
    pub struct ControlConfig {
        /// The target pose is this many poses ahead of the nearest one. Default 4 (the
        /// reference's 2 puts the target 0.1 m ahead, so v = k_x * 0.1 m = 0.2 m/s, under half
        /// the speed limit; 4 halved the time to goal on the benchmark worlds with no loss of
        /// success), 2 in the holonomic preset.
        pub lookahead_poses: usize = 4, closed(0, 100);
        /// k_x: gain on the forward error [1/s].
        pub k_x: f64 = 2.0, closed(0.0, 50.0);
        /// k_y: gain on the lateral error [1/s].
        pub k_y: f64 = 3.5, closed(0.0, 50.0);
        /// k_turn: gain on the heading error [1/s] (the holonomic preset: 3.0).
        pub k_turn: f64 = 0.5, closed(0.0, 50.0);
        /// lambda_y: lateral error to yaw rate in the nonholonomic conversion [rad/m].
        pub lambda_y: f64 = 1.0, closed(0.0, 50.0);
        /// The command is rolled forward this long and checked in perception space; its
        /// translation is reduced if the body would hit an obstacle [s]; 0 disables.
        pub guard_horizon: f64 = 0.6, closed(0.0, 5.0);
        /// Clearance added to the footprint for that check [m].
        pub guard_margin: f64 = 0.02, closed(0.0, 1.0);
        /// With no feasible trajectory the robot turns in place at this rate to look around (a
        /// narrow field of view uncovers unknown space) [rad/s]; 0 stops instead.
        pub look_omega: f64 = 0.6, closed(0.0, 5.0);
        /// Holonomic base: translate only in directions inside the last scan's field of view,
        /// shrunk by `view_margin` on each side (the translation outside is projected onto the
        /// nearer edge of the view; the heading turns meanwhile), so that the body never moves
        /// into space the sensor cannot see (docs/DEPARTURES.md). No effect with a view all
        /// round, nor on a nonholonomic base, which always moves along its heading.
        pub translate_in_view: bool = true, any;
        /// Margin inside each edge of the field of view for `translate_in_view` [rad].
        pub view_margin: f64 = 0.1, closed(0.0, 3.2);
    }
}

config_section! {
    /// `[planner.projection]`: the safety projection operator on the command.
    #[derive(Debug, Clone, PartialEq)]
    pub struct ProjectionConfig {
        /// Apply the projection operator.
        pub enabled: bool = true, any;
        /// r_min: at this obstacle distance the approaching component is fully removed [m];
        /// smaller than r_nom.
        pub r_min: f64 = 0.36, left_open(0.0, 10.0);
        /// r_nom: beyond this obstacle distance the command is untouched [m].
        pub r_nom: f64 = 1.0, left_open(0.0, 10.0);
        /// Nonholonomic base: apply the projection to the velocity the base realises, (v, 0), as
        /// well as to the planar control u: the forward speed becomes v (1 - psi n_x^2) while
        /// it approaches the nearest obstacle (n: unit vector away from it), so a head-on
        /// approach ends at r_min.
        pub realized: bool = true, any;
    }
}

config_section! {
    /// `[planner.limits]`: output limits of the command for the real base.
    #[derive(Debug, Clone, PartialEq)]
    pub struct LimitsConfig {
        /// Largest forward speed [m/s].
        pub max_v_x: f64 = 0.5, left_open(0.0, 10.0);
        /// Largest lateral speed [m/s] (holonomic only).
        pub max_v_y: f64 = 0.5, closed(0.0, 10.0);
        /// Largest yaw rate [rad/s].
        pub max_omega: f64 = 1.5, left_open(0.0, 20.0);
    }
}

config_section! {
    /// The whole planner configuration (`[planner]` of the daemon's file).
    #[derive(Debug, Clone, PartialEq)]
    pub struct PgConfig {
        /// Robot model and footprint.
        pub robot: RobotConfig = RobotConfig::default(), section;
        /// Egocircle resolution and depth.
        pub egocircle: EgocircleConfig = EgocircleConfig::default(), section;
        /// Gap detection and manipulation.
        pub gaps: GapConfig = GapConfig::default(), section;
        /// Field integration.
        pub trajectory: TrajectoryConfig = TrajectoryConfig::default(), section;
        /// Trajectory scoring.
        pub scoring: ScoringConfig = ScoringConfig::default(), section;
        /// Trajectory controller.
        pub control: ControlConfig = ControlConfig::default(), section;
        /// Safety projection operator.
        pub projection: ProjectionConfig = ProjectionConfig::default(), section;
        /// Output limits.
        pub limits: LimitsConfig = LimitsConfig::default(), section;
    }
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
        // Radial extension (the paper's PG+RE for narrow fields of view) stays on: with the
        // translation kept in view it removes the Dense aborts at 60 degrees (README,
        // "Holonomic robot with a narrow field of view").
        c.scoring.r_max = 0.5;
        // The paper's idealised setting; 4 poses did not help the holonomic robot (measured).
        c.control.lookahead_poses = 2;
        // The reference's 0.5 lets the heading lag the motion, and with a narrow lidar the robot
        // then translates into space it never saw; chosen on the development scenarios at every
        // field of view (README, "Holonomic heading gain").
        c.control.k_turn = 3.0;
        c
    }

    /// Pushes every value out of range and every broken consistency rule, each named
    /// `<prefix>.<section>.<field>`.
    pub fn check(&self, prefix: &str, out: &mut Vec<RangeError>) {
        self.check_ranges(prefix, out);
        self.check_rules(prefix, out);
    }

    /// The rules that relate fields, which a range per field cannot express.
    pub fn check_rules(&self, prefix: &str, out: &mut Vec<RangeError>) {
        let field = |f: &str| interfaces::params::join(prefix, f);
        // The footprint is an enum, so its ranges are checked here rather than declared.
        let extent = Range::left_open(0.0, 5.0);
        match self.robot.footprint {
            Footprint::Circle { radius } => {
                check_range(radius, Range::left_open(0.0, 2.0), prefix, "robot.footprint.radius", out);
            }
            Footprint::Rectangle { front, rear, half_width } => {
                check_range(front, extent, prefix, "robot.footprint.front", out);
                check_range(rear, extent, prefix, "robot.footprint.rear", out);
                check_range(half_width, extent, prefix, "robot.footprint.half_width", out);
            }
        }
        let s = &self.scoring;
        if s.relaxed_inflation_ratio > s.inflation_ratio.max(1.0) {
            out.push(RangeError::rule(
                field("scoring.relaxed_inflation_ratio"),
                s.relaxed_inflation_ratio,
                format!("at most {} = {}", field("scoring.inflation_ratio"), s.inflation_ratio),
            ));
        }
        let p = &self.projection;
        if p.r_min >= p.r_nom {
            out.push(RangeError::rule(
                field("projection.r_min"),
                p.r_min,
                format!("smaller than {} = {}", field("projection.r_nom"), p.r_nom),
            ));
        }
        let (t, e) = (&self.trajectory, &self.egocircle);
        if t.pose_spacing * 4.0 > e.max_depth {
            out.push(RangeError::rule(
                field("trajectory.pose_spacing"),
                t.pose_spacing,
                format!("at most a quarter of {} = {}", field("egocircle.max_depth"), e.max_depth),
            ));
        }
    }

    /// [`check`](Self::check) as one result: the first problem, or `Ok`.
    pub fn validate(&self, prefix: &str) -> Result<(), RangeError> {
        let mut out = Vec::new();
        self.check(prefix, &mut out);
        out.into_iter().next().map_or(Ok(()), Err)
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
        assert!(c.validate("planner").unwrap_err().field.contains("planner.egocircle.bins"));
        let mut c = PgConfig::default();
        c.projection.r_min = 1.0;
        c.projection.r_nom = 0.5;
        assert!(c.validate("planner").unwrap_err().field.contains("planner.projection.r_min"));
        let mut c = PgConfig::default();
        c.trajectory.sigma = f64::NAN;
        assert!(c.validate("planner").unwrap_err().field.contains("planner.trajectory.sigma"));
        let mut c = PgConfig::default();
        c.robot.footprint = Footprint::Rectangle { front: 0.3, rear: -0.1, half_width: 0.2 };
        assert!(c.validate("p").unwrap_err().field.contains("p.robot.footprint.rear"));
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
