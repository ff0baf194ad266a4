//! Command line, configuration loading and dispatch of the `sim-feeder` binary.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, CommandFactory, Parser, Subcommand, ValueEnum};
use interfaces::cli::DaemonArgs;
use interfaces::clock::Participant;
use interfaces::exit;
use sim_feeder::SimConfig;
use sim_feeder::config::RobotModel;

mod bench;
mod children;
mod ports;
mod record;
mod resources;
mod run;
mod serve;

const ABOUT: &str = "Simulator of the Potential Gap stack: world, lidar, base, bumper; scenario runner";

const LONG_ABOUT: &str = "\
Simulator of the Potential Gap stack. It loads a ROS map_server map as the world, simulates a \
lidar (pgap/scan), a base with odometry (pgap/odom) and a bumper, and either runs in real time or \
in lockstep, where simulated time advances in fixed steps and the other daemons run their cycles \
on it (deterministic, many times faster than real time).

Three subcommands:
  run    one benchmark scenario end to end: starts planner-service (and driver-shim for the \
diff-drive robot) in a fresh isolated domain, publishes the goal, and reports exactly one outcome \
(exit code 0 success, 10 collision, 11 abort, 12 timeout; 1 an error during the run).
  bench  many runs in parallel (families x seeds x fields of view x robots x planners), each as `run` does it, aggregated into DIR/runs.csv, DIR/summary.json and DIR/report.md with plots.
  bench --shard K/N makes only every N-th of those runs, starting with run K, and `bench merge DIR..` combines the slices' output directories into the outputs of the whole campaign (docs/CAMPAIGNS.md).
  serve  the simulator alone, as a daemon, for deployment-like runs and fault tests.

Configuration: --config FILE and --set KEY=VALUE layer the simulator's own settings (see \
--print-default-config); `run` and `bench` pass --planner-set KEY=VALUE to planner-service and \
--shim-set KEY=VALUE to driver-shim as their --set. Lockstep is the key clock.mode (`run` always \
uses it; `serve --set clock.mode=lockstep`).

Exit codes: 0 done, 1 runtime failure, 2 usage error (also bare `sim-feeder`, which prints this \
help), 3 configuration error; `run`: 10 collision, 11 abort, 12 timeout (README.md, section Exit codes).

Examples:
  sim-feeder run --scenarios worlds/scenarios.csv --family sector --seed 0
  sim-feeder run --scenarios worlds/scenarios.csv --family dense --seed 3 --fov 60 --robot unicycle
  sim-feeder run --scenarios worlds/scenarios.csv --family sector --seed 0 \\
      --planner-set planner.trajectory.sigma=0.4
  sim-feeder bench --scenarios worlds/scenarios.csv --family sector --seeds 0 --fov 60,360 \\
      --planner potential-gap,dwa
  sim-feeder bench --scenarios worlds/scenarios.csv --paper --family sector --seeds 0 --fov 360
  sim-feeder bench --scenarios worlds/scenarios.csv --family sector,office --seeds 0 --shard 2/2
  sim-feeder serve --map worlds/sector.yaml --start -9,6.2,0
  sim-feeder serve --map worlds/sector.yaml --start -9,6.2,0 --set clock.mode=lockstep \\
      --participants planner
  sim-feeder --print-default-config";

/// The command line.
#[derive(Debug, Parser)]
#[command(name = "sim-feeder", version, about = ABOUT, long_about = LONG_ABOUT, arg_required_else_help = true)]
pub struct Cli {
    /// The simulator's configuration and domain (the domain: `serve`, `run --attach`).
    #[command(flatten)]
    config: DaemonArgs,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one scenario with planner-service (and driver-shim) and report its outcome
    Run(RunArgs),
    /// Run many scenarios in parallel and aggregate their outcomes and figures
    Bench(BenchArgs),
    /// Run the simulator as a standalone daemon
    Serve(ServeArgs),
}

/// Local planner on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Planner {
    /// Potential Gap (planner-service's default)
    PotentialGap,
    /// The dynamic window approach baseline (planner-service `local_planner = "dwa"`)
    Dwa,
}

impl Planner {
    fn kind(self) -> sim_feeder::bench::PlannerKind {
        match self {
            Planner::PotentialGap => sim_feeder::bench::PlannerKind::PotentialGap,
            Planner::Dwa => sim_feeder::bench::PlannerKind::Dwa,
        }
    }
}

/// The daemons a run starts: where they are and which configuration overrides they get.
#[derive(Debug, Args)]
#[command(next_help_heading = "Child processes")]
struct ChildArgs {
    /// Directory holding planner-service and driver-shim [default: the directory of sim-feeder]
    #[arg(long, value_name = "DIR")]
    bin_dir: Option<PathBuf>,
    /// Override one planner-service configuration key, passed as its --set KEY=VALUE after the
    /// run's own, e.g. --planner-set planner.trajectory.sigma=0.4 (repeatable)
    #[arg(long, value_name = "KEY=VALUE")]
    planner_set: Vec<String>,
    /// Override one driver-shim configuration key, passed as its --set KEY=VALUE after the run's
    /// own, e.g. --shim-set limits.max_linear_velocity=0.3 (repeatable)
    #[arg(long, value_name = "KEY=VALUE")]
    shim_set: Vec<String>,
}

/// `sim-feeder bench`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct BenchArgs {
    #[command(subcommand)]
    action: Option<BenchAction>,
    /// Scenario CSV, as for `run`
    #[arg(long, value_name = "FILE.csv", required = true)]
    scenarios: Option<PathBuf>,
    /// Families to run, comma separated [default: every family of the file]
    #[arg(long, value_name = "F[,F..]", value_delimiter = ',')]
    family: Vec<String>,
    /// Seeds to run: seeds and inclusive ranges, e.g. 0-9 or 0-4,7 [default: every seed of the file]
    #[arg(long, value_name = "A-B")]
    seeds: Option<String>,
    /// Lidar fields of view in degrees, comma separated [default: 360; with --paper the paper's seven]
    #[arg(long, value_name = "D[,D..]", value_delimiter = ',')]
    fov: Vec<String>,
    /// Robot models, comma separated [default: diff-drive; with --paper all three]
    #[arg(long, value_enum, value_name = "MODEL", value_delimiter = ',')]
    robot: Vec<Robot>,
    /// Local planners, comma separated; several are run side by side on the same scenarios
    /// [default: potential-gap]
    #[arg(long, value_enum, value_name = "PLANNER", value_delimiter = ',')]
    planner: Vec<Planner>,
    /// The paper's experiment matrix: robots holonomic, unicycle, diff-drive times fields of view
    /// 60, 90, 120, 180, 240, 300, 360 (an explicit --robot or --fov narrows it; --family and
    /// --seeds select the scenarios, e.g. --seeds 0-9,40-59 for 30 per family)
    #[arg(long)]
    paper: bool,
    /// A planner variant, NAME or NAME:KEY=VALUE[,KEY=VALUE..] (repeatable): every selected run is
    /// made once per variant with the same seeds, the pairs passed to planner-service as --set
    /// overrides, e.g. --variant default --variant nodirect:planner.gaps.direct_goal=false
    /// [default: one variant "default" without overrides]
    #[arg(long, value_name = "NAME[:KEY=VALUE,..]")]
    variant: Vec<String>,
    /// Simulated sensor and odometry imperfections: "realistic" is 1.5 % wheel slip with odometry
    /// noise, 1 cm range noise and 0.5 % dropped beams (sim-feeder/README.md); applied before
    /// --set
    #[arg(long, value_enum, default_value = "none")]
    noise: Noise,
    /// A localiser on pgap/localization: "ground-truth" publishes the map -> odom transform that
    /// corrects the odometry's drift, and the goal is sent in the map frame [config:
    /// localizer.source; default none]
    #[arg(long, value_enum, value_name = "SOURCE")]
    localizer: Option<Localizer>,
    /// Runs in parallel, each with its own three processes and domain [default: one per core].
    /// When the jobs fill every CPU of this process's affinity mask (at least two), each job
    /// slot's runs are pinned to one of them: a lockstep run keeps only one CPU busy, and pinned,
    /// its hand-overs between processes stay on that CPU
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Output directory: runs.csv, summary.json, report.md, the plots and runs/<run>/ with each
    /// run's result, picture, logs and command
    #[arg(long, value_name = "DIR", default_value = "runs/bench")]
    out: PathBuf,
    /// Timeout of each run in simulated seconds [config: run.timeout_s; default 600]
    #[arg(long, value_name = "S")]
    timeout: Option<f64>,
    /// Record every run's messages and keep the .pgaplog of the runs that did not succeed (for
    /// `planner-service replay`); successful runs' logs are deleted
    #[arg(long)]
    keep_failed_logs: bool,
    /// Make only the K-th of N disjoint slices of the selected runs (every N-th run of the plan,
    /// starting with run K), for a campaign spread over machines or cluster tasks; `bench merge`
    /// puts the slices' output directories back together (docs/CAMPAIGNS.md)
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    #[command(flatten)]
    children: ChildArgs,
}

/// What `sim-feeder bench` does besides running a selection.
#[derive(Debug, Subcommand)]
enum BenchAction {
    /// Combine the output directories of a sharded campaign (`bench --shard K/N`, every slice
    /// once) into the runs.csv, summary.json and report.md one unsharded bench would write
    Merge(MergeArgs),
}

/// `sim-feeder bench merge`.
#[derive(Debug, Args)]
struct MergeArgs {
    /// Output directories of the slices (each holds a shard.json), in any order
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Output directory of the whole campaign; the runs' directories are copied into its runs/
    /// unless it is one of the slices' directories
    #[arg(long, value_name = "DIR", default_value = "runs/bench")]
    out: PathBuf,
}

/// Noise preset on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Noise {
    /// Exact odometry and lidar
    None,
    /// Wheel slip, odometry noise, range noise and dropped beams of a real base
    Realistic,
}

impl Noise {
    fn preset(self) -> sim_feeder::config::NoisePreset {
        match self {
            Noise::None => sim_feeder::config::NoisePreset::None,
            Noise::Realistic => sim_feeder::config::NoisePreset::Realistic,
        }
    }
}

/// Localiser on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Localizer {
    /// No localiser: the planner's map is its odom frame
    None,
    /// A perfect localiser fed by the simulator's ground truth, 10 Hz of simulated time
    GroundTruth,
}

impl Localizer {
    /// As a configuration override.
    fn setting(self) -> String {
        let source = match self {
            Localizer::None => sim_feeder::config::LocalizerSource::None,
            Localizer::GroundTruth => sim_feeder::config::LocalizerSource::GroundTruth,
        };
        format!("localizer.source=\"{}\"", source.name())
    }
}

/// Robot model on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Robot {
    /// Differential drive with second-order wheel dynamics, driven through driver-shim
    DiffDrive,
    /// Ideal unicycle (v, omega) driven by pgap/cmd_vel
    Unicycle,
    /// Ideal holonomic base (v_x, v_y, omega) driven by pgap/cmd_vel
    Holonomic,
}

impl Robot {
    fn model(self) -> RobotModel {
        match self {
            Robot::DiffDrive => RobotModel::DiffDrive,
            Robot::Unicycle => RobotModel::Unicycle,
            Robot::Holonomic => RobotModel::Holonomic,
        }
    }
}

/// Options that select the robot and its lidar (shorthands for configuration keys).
#[derive(Debug, Args)]
#[command(next_help_heading = "Robot and lidar")]
struct RobotArgs {
    /// Robot model [config: base.model; default diff-drive]
    #[arg(long, value_enum)]
    robot: Option<Robot>,
    /// Lidar field of view in degrees, 60..=360 [config: lidar.fov_deg; default 360]
    #[arg(long, value_name = "DEG")]
    fov: Option<f64>,
    /// Lidar beam count [config: lidar.beams; default: 3840 per 360 degrees of field of view]
    #[arg(long, value_name = "N")]
    lidar_beams: Option<u32>,
}

impl RobotArgs {
    /// The options as configuration overrides, applied after --set.
    fn overrides(&self) -> Vec<String> {
        let mut o = Vec::new();
        if let Some(r) = self.robot {
            o.push(format!("base.model=\"{}\"", r.model().name()));
        }
        if let Some(f) = self.fov {
            o.push(format!("lidar.fov_deg={f:?}"));
        }
        if let Some(b) = self.lidar_beams {
            o.push(format!("lidar.beams={b}"));
        }
        o
    }
}

/// `sim-feeder run`.
#[derive(Debug, Args)]
struct RunArgs {
    /// Scenario CSV (columns family, seed, map, known_map, start_x, start_y, start_yaw, goal_x,
    /// goal_y; map paths relative to the file)
    #[arg(long, value_name = "FILE.csv")]
    scenarios: PathBuf,
    /// Scenario family (dense, campus, office, sector, ...)
    #[arg(long, value_name = "F")]
    family: String,
    /// Scenario seed; also seeds the simulator's noise
    #[arg(long, value_name = "S")]
    seed: u64,
    /// Timeout in simulated seconds [config: run.timeout_s; default 600]
    #[arg(long, value_name = "S")]
    timeout: Option<f64>,
    /// A localiser on pgap/localization: "ground-truth" publishes the map -> odom transform that
    /// corrects the odometry's drift, and the goal is sent in the map frame [config:
    /// localizer.source; default none]
    #[arg(long, value_enum, value_name = "SOURCE")]
    localizer: Option<Localizer>,
    /// Output directory for result.json, run.svg and the children's logs [default: runs/<family>-<seed>]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Write every message of the run (published and received, stamped with simulated time) to
    /// this .pgaplog, for `planner-service replay`
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Write every message of the run as MCAP to this file too, for Foxglove (the channels of
    /// `pgap-topic mcap`, the known map included)
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Also start `pgap-topic foxglove` in the run's domain, serving the run to the Foxglove app
    /// on ws://127.0.0.1:PORT (open it with docs/foxglove-layout.json); with --realtime to watch
    /// it at its real pace (a lockstep run is over in a moment). It only subscribes: the run is
    /// the same with or without it. Its output goes to pgap-topic.log in --out
    #[arg(long, value_name = "PORT", conflicts_with = "attach")]
    foxglove: Option<u16>,
    /// Attach to daemons already running in the domain given by --domain/--ipc-root (or
    /// PGAP_DOMAIN/PGAP_IPC_ROOT, or [ipc] of --config) instead of starting them; nothing is
    /// spawned or cleaned up
    #[arg(long)]
    attach: bool,
    /// Run on the wall clock instead of in lockstep, to measure latency: the simulation steps
    /// in real time, the daemons run on their own clocks (clock.mode="wall"), and result.json
    /// gets the p50/p99/max of scan-to-command, odometry-to-command and command-to-wheel
    /// latency. The outcome is not reproducible run to run, so benchmarks never use this
    #[arg(long, conflicts_with = "attach")]
    realtime: bool,
    /// With --attach: the lockstep participants to wait for, comma separated (planner,
    /// driver-shim, tool) [default: planner, plus driver-shim for diff-drive]
    #[arg(long, value_name = "LIST", requires = "attach", value_delimiter = ',', value_parser = parse_participant)]
    participants: Vec<Participant>,
    #[command(flatten)]
    robot: RobotArgs,
    #[command(flatten)]
    children: ChildArgs,
}

/// `sim-feeder serve`.
#[derive(Debug, Args)]
struct ServeArgs {
    /// World map (map_server YAML)
    #[arg(long, value_name = "FILE.yaml")]
    map: PathBuf,
    /// Start pose in the map frame: x [m], y [m], yaw [rad]
    #[arg(long, value_name = "X,Y,YAW", default_value = "0,0,0", allow_hyphen_values = true)]
    start: String,
    /// With --set clock.mode=lockstep: the lockstep participants to wait for every step, comma
    /// separated (planner, driver-shim, tool)
    /// [default: planner, plus driver-shim for diff-drive]
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = parse_participant)]
    participants: Vec<Participant>,
    /// Seed of the simulator's noise
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Stop after this much simulated time [s] (default: run until SIGINT/SIGTERM)
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    #[command(flatten)]
    robot: RobotArgs,
}

fn parse_participant(s: &str) -> Result<Participant, String> {
    Participant::ALL
        .into_iter()
        .find(|p| p.name() == s.trim())
        .ok_or_else(|| format!("unknown participant '{s}' (planner, driver-shim, tool)"))
}

/// Default lockstep participants of a robot model.
fn default_participants(model: RobotModel) -> Vec<Participant> {
    match model {
        RobotModel::DiffDrive => vec![Participant::Planner, Participant::DriverShim],
        RobotModel::Unicycle | RobotModel::Holonomic => vec![Participant::Planner],
    }
}

/// Loads the layered configuration with `extra` overrides last, and validates it; the error
/// lists every problem.
fn load_config(args: &DaemonArgs, extra: &[String]) -> Result<SimConfig> {
    let mut overrides = args.set.clone();
    overrides.extend_from_slice(extra);
    Ok(SimConfig::load(args.config.as_deref(), &overrides)?)
}

/// The lockstep switch as the configuration override every participant gets.
pub(crate) const LOCKSTEP: &str = sim_feeder::config::LOCKSTEP_SETTING;

/// Runs the command line; returns the process exit code.
pub fn main(cli: Cli) -> Result<u8> {
    if cli.config.print_default_config {
        print!("{}", SimConfig::default().annotated());
        return Ok(exit::SUCCESS);
    }
    let Some(command) = cli.command else {
        // Options but no subcommand (bare `sim-feeder` prints the help): a usage error.
        Cli::command()
            .error(clap::error::ErrorKind::MissingSubcommand, "a subcommand is required: run, bench or serve")
            .exit();
    };
    match command {
        Command::Run(args) => {
            let mut extra = args.robot.overrides();
            if let Some(t) = args.timeout {
                extra.push(format!("run.timeout_s={t:?}"));
            }
            if let Some(l) = args.localizer {
                extra.push(l.setting());
            }
            if !args.realtime {
                extra.push(LOCKSTEP.into());
            }
            let cfg = load_config(&cli.config, &extra)?;
            run::run(&args, &cli.config, cfg)
        }
        Command::Bench(BenchArgs { action: Some(BenchAction::Merge(m)), .. }) => bench::merge(&m.dirs, &m.out),
        Command::Bench(args) => {
            if cli.config.domain.domain.is_some() || cli.config.domain.ipc_root.is_some() {
                Cli::command()
                    .error(
                        clap::error::ErrorKind::ArgumentConflict,
                        "bench runs every scenario in a private domain of its own: --domain and --ipc-root do not apply",
                    )
                    .exit();
            }
            // The runs load and validate the configuration themselves; this catches a mistake
            // once, before anything starts. The noise preset comes first, as in the runs.
            let mut preset: Vec<String> = args.noise.preset().overrides().iter().map(|s| (*s).to_owned()).collect();
            // The localiser too: every run gets it as a --set, after the preset.
            preset.extend(args.localizer.map(Localizer::setting));
            let config = DaemonArgs { set: [preset, cli.config.set.clone()].concat(), ..cli.config };
            load_config(&config, &[LOCKSTEP.to_owned()])?;
            bench::bench(&args, &config)
        }
        Command::Serve(args) => {
            let cfg = load_config(&cli.config, &args.robot.overrides())?;
            serve::serve(&args, &cli.config, cfg)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn robot_options_become_configuration_overrides() {
        let cli = Cli::try_parse_from([
            "sim-feeder",
            "run",
            "--scenarios",
            "s.csv",
            "--family",
            "dense",
            "--seed",
            "2",
            "--fov",
            "60",
            "--robot",
            "holonomic",
            "--set",
            "lidar.noise_std=0.01",
        ])
        .unwrap();
        let Some(Command::Run(args)) = &cli.command else { panic!("run") };
        let cfg = load_config(&cli.config, &args.robot.overrides()).unwrap();
        assert_eq!(cfg.base.model, RobotModel::Holonomic);
        assert_eq!(cfg.lidar.beam_count(), 640);
        assert_eq!(cfg.lidar.noise_std, 0.01);
        let cli = Cli::try_parse_from(["sim-feeder", "serve", "--map", "m.yaml", "--fov", "10"]).unwrap();
        let Some(Command::Serve(args)) = &cli.command else { panic!("serve") };
        let e = load_config(&cli.config, &args.robot.overrides()).unwrap_err();
        assert!(format!("{e:#}").contains("lidar.fov_deg"), "{e:#}");
    }

    #[test]
    fn participants_parse_by_name() {
        assert_eq!(parse_participant("driver-shim"), Ok(Participant::DriverShim));
        assert!(parse_participant("planer").is_err());
        let cli = Cli::try_parse_from([
            "sim-feeder",
            "run",
            "--scenarios",
            "s.csv",
            "--family",
            "d",
            "--seed",
            "0",
            "--participants",
            "tool",
        ]);
        assert!(cli.is_err(), "--participants needs --attach");
    }
}
