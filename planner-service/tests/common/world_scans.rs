//! Realistic scans for tests and benchmarks: ray-cast with the simulator's lidar from the
//! benchmark worlds, at free poses along each scenario's straight line from start to goal,
//! facing the goal.

use std::path::{Path, PathBuf};

use interfaces::geometry::Footprint;
use interfaces::msg::{LaserScan, NavGoal, Odometry, Pose2D};
use planner_service::cycle::CycleInputs;
use planner_service::geometry::{Pose, V2};
use sim_feeder::config::LidarConfig;
use sim_feeder::lidar::Lidar;
use sim_feeder::world::World;

/// One planning situation: a scan, the robot's pose, and a local goal ahead.
pub struct Situation {
    pub scan: Box<LaserScan>,
    pub pose: Pose,
    pub local_goal: V2,
}

pub fn worlds_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds")
}

/// A scenario line: world file, start (x, y) and goal (x, y) [m].
pub type ScenarioLine<'a> = (&'a str, (f64, f64), (f64, f64));

/// Up to `per_world` situations from each of `maps` (world file, start, goal), for a lidar of
/// `fov_deg` degrees (the benchmark's beam density: 3840 beams per turn).
pub fn situations(maps: &[ScenarioLine<'_>], fov_deg: f64, per_world: usize) -> Vec<Situation> {
    let lidar_cfg = LidarConfig { fov_deg, ..LidarConfig::default() };
    let mut lidar = Lidar::new(&lidar_cfg, 7).expect("lidar");
    let robot = Footprint::Circle { radius: 0.2 };
    let mut out = Vec::new();
    for (file, start, goal) in maps {
        let world = World::load(&worlds_dir().join(file)).expect("world loads");
        let (s, g) = (V2::new(start.0, start.1), V2::new(goal.0, goal.1));
        let heading = (g - s).y.atan2((g - s).x);
        let mut found = 0;
        for k in 0..(per_world * 20) {
            if found == per_world {
                break;
            }
            let t = (k as f64 + 0.5) / (per_world * 20) as f64;
            let p = s + (g - s) * t;
            let base = Pose2D { x: p.x, y: p.y, yaw: heading };
            if world.clearance(&robot, &base, 1.0) < 0.3 {
                continue;
            }
            let mut scan = Box::new(LaserScan::EMPTY);
            lidar.fill(&world, &base, 1_000_000_000 + k as u64, k as u64, &mut scan);
            let ahead = p + (g - s).normalize() * 2.5;
            out.push(Situation { scan, pose: Pose::new(p.x, p.y, heading), local_goal: ahead });
            found += 1;
        }
    }
    out
}

/// The benchmark worlds with one scenario line each.
pub const BENCH_WORLDS: &[ScenarioLine<'static>] = &[
    ("dense_0.yaml", (-9.0, 6.1996), (8.0, 4.6432)),
    ("dense_3.yaml", (-9.0, -4.7166), (8.0, 0.7961)),
    ("campus_1.yaml", (-13.0, 0.5), (13.0, -10.0)),
    ("office_0.yaml", (-2.34, 13.34), (17.44, 25.05)),
    ("sector.yaml", (-9.0, 6.1996), (9.0, 4.6432)),
];

/// One cycle's inputs as the daemon's subscribers would hand them over: at most one goal, one
/// scan and one odometry message.
#[allow(dead_code, reason = "included by test binaries that do not all run whole cycles")]
pub struct OneEach<'a> {
    pub goal: Option<&'a NavGoal>,
    pub scan: &'a LaserScan,
    pub odom: &'a Odometry,
}

impl CycleInputs for OneEach<'_> {
    fn goals(&mut self, take: &mut dyn FnMut(&NavGoal)) {
        self.goal.into_iter().for_each(take);
    }

    fn scans(&mut self, take: &mut dyn FnMut(&LaserScan)) {
        take(self.scan);
    }

    fn odometry(&mut self, take: &mut dyn FnMut(&Odometry)) {
        take(self.odom);
    }
}
