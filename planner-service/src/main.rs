//! planner-service: the Potential Gap local-planning daemon.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use interfaces::cli::DaemonArgs;
use interfaces::exit::{self, ConfigProblem};
use interfaces::map::OccupancyMap;
use interfaces::rt::RtAllocator;
use planner_service::config::ServiceConfig;
use planner_service::global::GlobalPlanner;
use planner_service::pg::Preset;

mod daemon;

#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

#[derive(Parser, Debug)]
#[command(
    name = "planner-service",
    version,
    about = "Potential Gap local planner: scans and odometry in, velocity commands out",
    long_about = "Potential Gap local planner daemon.\n\n\
        Subscribes to pgap/scan, pgap/odom and pgap/goal, plans at a fixed rate (default 20 Hz) \
        with a global planner on the known map (if any) and the Potential Gap local planner, and \
        publishes pgap/cmd_vel, pgap/planner_status and pgap/trajectory over iceoryx2 shared \
        memory.\n\n\
        Configuration comes in layers: the preset's defaults, then --config FILE, then each \
        --set KEY=VALUE. Start from `planner-service --print-default-config > planner.toml`. \
        With the simulator's lockstep clock: --set clock.mode=lockstep.\n\n\
        Exit codes: 0 done, 1 runtime failure, 2 usage error, 3 configuration error; replay: 20 \
        diverged, 21 start not reproducible (README.md, \"Exit codes\").\n\n\
        Examples:\n  \
        planner-service --config deploy/config/planner-service.toml\n  \
        planner-service --check-config --config deploy/config/planner-service.toml\n  \
        planner-service --print-default-config --preset holonomic\n  \
        planner-service --set global.known_map=worlds/sector_known.yaml --set rate_hz=10"
)]
struct Cli {
    #[command(flatten)]
    args: DaemonArgs,
    /// Defaults to start from (also of --print-default-config): the differential-drive robot or
    /// the ideal holonomic one
    #[arg(long, global = true, default_value = "nonholonomic", value_parser = preset_parser(), help_heading = "Configuration")]
    preset: Preset,
    #[command(subcommand)]
    command: Option<Command>,
}

/// `--preset`: the planner library knows its presets by name, the command line lists them (the
/// library itself does not depend on clap).
fn preset_parser() -> impl clap::builder::TypedValueParser<Value = Preset> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Preset::ALL.map(Preset::name)).try_map(|s| s.parse::<Preset>())
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Feed a recorded log (.pgaplog) through the planner in-process and compare its commands
    /// with the recorded ones; exits 0 if every command is reproduced, 20 at the first
    /// difference, 21 if the log starts mid-run (a flight-recorder window) and its start cannot
    /// be reproduced, 1 if the log cannot be read.
    ///
    /// The configuration is rebuilt from the planner arguments stored in the log's header; the
    /// options given here (--config, --set, --preset) apply on top of them.
    Replay {
        /// The log.
        log: PathBuf,
    },
}

fn main() -> ExitCode {
    interfaces::exit::require_cpu("planner-service");
    interfaces::logging::init();
    match run() {
        Ok(code) => ExitCode::from(code),
        Err(e) => interfaces::exit::report("planner-service", &e),
    }
}

fn run() -> Result<u8> {
    let cli = Cli::parse();
    if let Some(Command::Replay { log }) = &cli.command {
        return replay(&cli, log);
    }
    if cli.args.print_default_config {
        print!("{}", ServiceConfig::preset(cli.preset).annotated());
        return Ok(exit::SUCCESS);
    }
    let cfg = ServiceConfig::load(cli.preset, cli.args.config.as_deref(), &cli.args.set)?;
    let known = match &cfg.global.known_map {
        Some(path) => Some(
            OccupancyMap::load(path)
                .map_err(|e| ConfigProblem(format!("global.known_map: {:#}", anyhow::Error::new(e))))?,
        ),
        None => None,
    };
    // Without a map the planning window is centred on the odom origin, where odometry starts.
    let global = GlobalPlanner::new(&cfg.global, known.as_ref(), (0.0, 0.0))
        .map_err(|e| ConfigProblem(format!("building the global planner: {:#}", anyhow::Error::new(e))))?;
    // Before the check's exit: a domain that start-up would refuse fails the check too.
    let domain = cli.args.resolve_domain(&cfg.ipc)?;
    if cli.args.check_config {
        let (w, h) = global.size();
        println!(
            "configuration OK: {} Hz on the {} clock, {} bins, {} m deep, kinematics {:?}; global grid {w} x {h} \
             cells of {} m{}; domain '{}' at '{}'",
            cfg.rate_hz,
            cfg.clock.mode.name(),
            cfg.planner.egocircle.bins,
            cfg.planner.egocircle.max_depth,
            cfg.planner.robot.kinematics,
            global.resolution(),
            match &cfg.global.known_map {
                Some(p) => format!(" from {}", p.display()),
                None => " (no known map)".into(),
            },
            domain.name(),
            domain.root().display()
        );
        return Ok(exit::SUCCESS);
    }
    daemon::run(cfg, global, domain)?;
    Ok(exit::SUCCESS)
}

/// `planner-service replay LOG`.
fn replay(cli: &Cli, path: &std::path::Path) -> Result<u8> {
    let reader =
        interfaces::log::LogReader::open(path).with_context(|| format!("cannot open log '{}'", path.display()))?;
    let header = reader.header().clone();
    let mut frames = Vec::new();
    for f in reader {
        match f {
            Ok(f) => frames.push(f),
            Err(interfaces::log::LogError::Truncated { offset }) => {
                eprintln!("planner-service: the log ends mid-frame at byte {offset}; replaying what precedes it");
                break;
            }
            Err(e) => return Err(e).with_context(|| format!("reading '{}'", path.display())),
        }
    }
    // The recorded run's own arguments, then this command line's on top. Logs written before
    // the lockstep switch became `--set clock.mode=lockstep` carry `--lockstep`; replay runs
    // in-process, where the clock does not matter.
    let recorded_args = header.planner_args.iter().filter(|a| *a != "--lockstep").cloned();
    let recorded = Cli::try_parse_from(std::iter::once("planner-service".to_owned()).chain(recorded_args))
        .with_context(|| format!("the log's planner arguments {:?} do not parse", header.planner_args))?;
    let preset = if cli.preset != Preset::Nonholonomic { cli.preset } else { recorded.preset };
    let file = cli.args.config.clone().or(recorded.args.config.clone());
    let mut sets = recorded.args.set.clone();
    sets.extend(cli.args.set.iter().cloned());
    let cfg = ServiceConfig::load(preset, file.as_deref(), &sets)?;
    let known = match &cfg.global.known_map {
        Some(p) => Some(OccupancyMap::load(p)?),
        None => None,
    };
    let global = GlobalPlanner::new(&cfg.global, known.as_ref(), (0.0, 0.0))?;
    let report = planner_service::replay::replay(&frames, &cfg, global);
    println!(
        "replayed {} cycles of '{}' ({}): {} of {} recorded commands reproduced exactly",
        report.cycles,
        path.display(),
        if header.note.is_empty() { header.producer.as_str() } else { header.note.as_str() },
        report.identical,
        report.compared
    );
    use planner_service::replay::Verdict;
    let verdict = report.verdict();
    let change = |d: &planner_service::replay::Divergence| {
        format!(
            "at cycle {} (t = {:.3} s): recorded (v_x {}, v_y {}, omega {}), replayed (v_x {}, v_y {}, omega {})",
            d.cycle,
            d.stamp_ns as f64 * 1e-9,
            d.recorded.0,
            d.recorded.1,
            d.recorded.2,
            d.replayed.0,
            d.replayed.1,
            d.replayed.2
        )
    };
    match verdict {
        Verdict::Reproduced => {}
        Verdict::Empty => {
            bail!("the log holds no planning cycle with a recorded command (pgap/planner_status and pgap/cmd_vel)")
        }
        Verdict::Diverged(d) => println!("first divergence {}", change(&d)),
        Verdict::PrefixUnreproducible { first_planner_cycle, first, agrees_from } => {
            println!(
                "cannot reproduce the start of this log: it begins at planner cycle {first_planner_cycle}, mid-run, \
                 without the planner's memory of the cycles before (egocircle, executing trajectory, global \
                 path), so a difference says nothing about the planner; first difference {}",
                change(&first)
            );
            match agrees_from {
                Some(c) => println!("the commands agree from cycle {c} to the end of the log"),
                None => println!("the commands still differ at the end of the log"),
            }
        }
    }
    Ok(verdict.exit_code())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printed_default_configuration_is_the_presets() {
        for preset in [Preset::Nonholonomic, Preset::Holonomic] {
            let printed = ServiceConfig::preset(preset).annotated();
            let parsed: ServiceConfig = toml::from_str(&printed).expect("the printed defaults parse");
            assert_eq!(parsed, ServiceConfig::preset(preset), "{preset:?}");
        }
        assert_ne!(ServiceConfig::preset(Preset::Holonomic), ServiceConfig::preset(Preset::Nonholonomic));
    }

    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}
