//! pgap-inproc: runs benchmark scenarios with the whole stack in one process (no IPC), in
//! parallel, for diagnosing the planner and comparing configurations quickly. The benchmark of
//! record is `sim-feeder bench`, which runs the real processes.

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::Result;
use clap::Parser;
use planner_service::config::ServiceConfig;
use planner_service::pg::Preset;
use sim_feeder::config::SimConfig;

#[derive(Parser, Debug)]
#[command(name = "pgap-inproc", about = "Run scenarios with the whole stack in one process (development tool)")]
struct Cli {
    /// Scenario file.
    #[arg(long, default_value = "worlds/scenarios.csv")]
    scenarios: PathBuf,
    /// Families to run (comma-separated); all by default.
    #[arg(long, value_delimiter = ',')]
    family: Vec<String>,
    /// Seeds to run (comma-separated); all by default.
    #[arg(long, value_delimiter = ',')]
    seed: Vec<u64>,
    /// Lidar field of view \[deg\].
    #[arg(long, default_value_t = 360.0)]
    fov: f64,
    /// Robot model: diff-drive, unicycle, holonomic.
    #[arg(long, default_value = "diff-drive")]
    robot: String,
    /// Planner configuration override (repeatable), as planner-service --set.
    #[arg(long = "set")]
    sets: Vec<String>,
    /// Driver-shim configuration override (repeatable), as `sim-feeder run --shim-set`: after the
    /// settings `sim-feeder run` gives the shim (lockstep clock, simulated back end, the base's
    /// wheel geometry).
    #[arg(long = "shim-set")]
    shim_sets: Vec<String>,
    /// Write an SVG per run into this directory.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Close-up snapshots of the planner's view at these simulated times \[s\] (comma-separated),
    /// written next to the run's SVG (needs --svg).
    #[arg(long, value_delimiter = ',')]
    snapshot: Vec<f64>,
    /// Parallel runs.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
}

fn main() -> Result<()> {
    interfaces::exit::require_cpu("pgap-inproc");
    let cli = Cli::parse();
    let preset = if cli.robot == "holonomic" { Preset::Holonomic } else { Preset::Nonholonomic };
    let planner = ServiceConfig::load(preset, None, &cli.sets)?;
    let mut sim_sets = vec![format!("lidar.fov_deg={}", cli.fov), format!("base.model=\"{}\"", cli.robot)];
    if cli.robot != "diff-drive" {
        sim_sets.push("base.dynamics=\"first-order\"".into());
    }
    let defaults = SimConfig::default();
    let sim_cfg: SimConfig = interfaces::config::layered(&defaults, None, &sim_sets)?;
    let shim = pgap_tests::inproc::shim_config(&sim_cfg, &cli.shim_sets)?;
    let all = pgap_tests::inproc::scenarios(&cli.scenarios)?;
    let todo: Vec<_> = all
        .into_iter()
        .filter(|s| cli.family.is_empty() || cli.family.contains(&s.family))
        .filter(|s| cli.seed.is_empty() || cli.seed.contains(&s.seed))
        .collect();
    if let Some(dir) = &cli.svg {
        std::fs::create_dir_all(dir)?;
    }
    let queue = Mutex::new(todo.into_iter());
    let tally = Mutex::new((0usize, 0usize, 0usize, 0usize, 0usize, 0usize));
    std::thread::scope(|s| {
        for _ in 0..cli.jobs.max(1) {
            s.spawn(|| loop {
                let Some(sc) = queue.lock().unwrap().next() else { return };
                let mut write_snap = |t: f64, svg: String| {
                    if let Some(dir) = &cli.svg {
                        let _ = std::fs::write(dir.join(format!("{}-{}-t{:.1}.svg", sc.family, sc.seed, t)), svg);
                    }
                };
                match pgap_tests::inproc::run_with_snapshots(&sc, &planner, &shim, &sim_cfg, sc.seed, &cli.snapshot, &mut write_snap) {
                    Ok(r) => {
                        println!(
                            "outcome={} family={} seed={} sim_time_s={:.1} path_len_m={:.2} min_clearance_m={:.3} planner={}",
                            r.outcome.name(), sc.family, sc.seed, r.sim_time_s, r.path_len_m, r.min_clearance_m, r.planner
                        );
                        let mut t = tally.lock().unwrap();
                        match r.outcome.name() {
                            "success" => t.0 += 1,
                            "collision" => t.1 += 1,
                            "abort" => t.2 += 1,
                            "timeout" => t.3 += 1,
                            "off_goal" => t.5 += 1,
                            _ => t.4 += 1,
                        }
                        if let Some(dir) = &cli.svg {
                            let _ = std::fs::write(dir.join(format!("{}-{}.svg", sc.family, sc.seed)), &r.svg);
                        }
                    }
                    Err(e) => println!("error family={} seed={}: {e:#}", sc.family, sc.seed),
                }
            });
        }
    });
    let t = tally.into_inner().unwrap();
    println!("success {} collision {} abort {} timeout {} off_goal {} error {}", t.0, t.1, t.2, t.3, t.5, t.4);
    Ok(())
}
