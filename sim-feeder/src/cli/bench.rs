//! `sim-feeder bench`: many `sim-feeder run`s in parallel, each a separate process with its own
//! private domain and its own three daemons, then the aggregate outputs of `sim_feeder::bench`.
//!
//! Runs are separate processes (this executable's `run`), not threads, so a run that crashes or
//! hangs cannot take the bench with it, and each run is exactly the command a user would type to
//! reproduce it (`DIR/runs/<run>/command.txt`).

use std::fs;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use interfaces::ShutdownFlag;
use interfaces::exit::ConfigProblem;
use sim_feeder::bench::plot::report_plots;
use sim_feeder::bench::render::{ReportInput, report_md, runs_csv, summary_json};
use sim_feeder::bench::shard::{self, IndexedRow, SHARD_FILE, SHARD_FORMAT, Shard, ShardRecord};
use sim_feeder::bench::summary::{BenchInfo, Summary};
use sim_feeder::bench::{self, Job, RunRow, Selection};
use sim_feeder::report::Outcome;
use sim_feeder::scenario;

use super::BenchArgs;
use super::children::{reap_by, request_stop};
use interfaces::cli::DaemonArgs;

/// Grace between SIGTERM and SIGKILL for a run being interrupted.
const STOP_GRACE: Duration = Duration::from_secs(5);

/// What one run was started with.
struct RunSpec<'a> {
    exe: &'a Path,
    scenarios: &'a Path,
    args: &'a BenchArgs,
    config: &'a DaemonArgs,
    out: &'a Path,
}

/// Runs the bench; returns the exit code (0 when every run ended, 1 when interrupted or when a
/// run could not be executed; the outcomes themselves are results, not errors).
pub fn bench(args: &BenchArgs, config: &DaemonArgs) -> Result<u8> {
    let Some(scenarios) = args.scenarios.as_deref() else {
        return Err(ConfigProblem("bench: --scenarios FILE.csv is required".into()).into());
    };
    // The scenario file, the selection and the shard configure the bench: their errors are
    // configuration errors (exit code 3).
    let (all, shard) = scenario::load_scenarios(scenarios)
        .map_err(anyhow::Error::from)
        .and_then(|list| {
            let all = bench::plan(&list, &selection(args)?)?;
            let shard = args.shard.as_deref().map(shard::parse_shard).transpose()?.unwrap_or(Shard::WHOLE);
            Ok((all, shard))
        })
        .map_err(|e| ConfigProblem(format!("{e:#}")))?;
    let mine = shard::select(&all, shard);
    if config.check_config {
        println!("bench selection is valid: {} runs (shard {shard}: {})", all.len(), mine.len());
        return Ok(0);
    }
    let (indices, jobs): (Vec<usize>, Vec<Job>) = mine.into_iter().unzip();
    let parallel = args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let runs_dir = args.out.join("runs");
    fs::create_dir_all(&runs_dir).with_context(|| format!("cannot create '{}'", runs_dir.display()))?;
    let exe = std::env::current_exe().context("cannot find the sim-feeder executable")?;
    let stop = ShutdownFlag::install()?;
    let cpus = slot_cpus(parallel);

    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} runs, eta {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let spec = RunSpec { exe: &exe, scenarios, args, config, out: &args.out };
    let next = AtomicUsize::new(0);
    let rows: Mutex<Vec<(usize, RunRow)>> = Mutex::new(Vec::with_capacity(jobs.len()));
    let started = Instant::now();
    std::thread::scope(|s| {
        for slot in 0..parallel.min(jobs.len()) {
            let cpu = cpus.get(slot % cpus.len().max(1)).copied();
            let (spec, jobs, next, rows, bar, stop) = (&spec, &jobs, &next, &rows, &bar, &stop);
            s.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= jobs.len() || stop.is_set() {
                        break;
                    }
                    let Some(row) = execute(spec, &jobs[i], cpu, stop) else { break };
                    if row.outcome != Outcome::Success {
                        bar.println(format!("{:<8} {}", row.outcome.name(), row.job.title()));
                    }
                    bar.inc(1);
                    rows.lock().unwrap_or_else(|e| e.into_inner()).push((i, row));
                }
            });
        }
    });
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let mut rows = rows.into_inner().unwrap_or_else(|e| e.into_inner());
    rows.sort_by_key(|(i, _)| *i);
    let info = BenchInfo { wall_s, planned: jobs.len() as u64, interrupted: stop.is_set(), jobs: parallel };
    let record = ShardRecord {
        format: SHARD_FORMAT,
        shard,
        selected: all.len() as u64,
        digest: shard::selection_digest(&all),
        wall_s,
        interrupted: info.interrupted,
        jobs: parallel,
        rows: rows.iter().map(|(i, r)| IndexedRow { index: indices[*i], row: r.clone() }).collect(),
    };
    let rows: Vec<RunRow> = rows.into_iter().map(|(_, r)| r).collect();
    let summary = write_outputs(&args.out, &rows, info, &record)?;
    Ok(print_summary(&summary, &args.out))
}

/// `sim-feeder bench merge`: the whole campaign from its slices' output directories.
pub fn merge(dirs: &[std::path::PathBuf], out: &Path) -> Result<u8> {
    let mut records = Vec::with_capacity(dirs.len());
    for d in dirs {
        let path = d.join(SHARD_FILE);
        let text = fs::read_to_string(&path).with_context(|| format!("cannot read '{}'", path.display()))?;
        records.push(ShardRecord::parse(&text).map_err(|e| anyhow::anyhow!("'{}': {e}", path.display()))?);
    }
    let (rows, info) = shard::merge(&records).map_err(|e| ConfigProblem(e.to_string()))?;
    fs::create_dir_all(out.join("runs")).with_context(|| format!("cannot create '{}'", out.display()))?;
    let out_is = |d: &Path| fs::canonicalize(d).ok() == fs::canonicalize(out).ok();
    for (d, r) in dirs.iter().zip(&records) {
        if out_is(d) {
            continue;
        }
        for x in &r.rows {
            let to = out.join(&x.row.run_dir);
            let _ = fs::remove_dir_all(&to);
            copy_dir(&d.join(&x.row.run_dir), &to)
                .with_context(|| format!("cannot copy run '{}' of '{}'", x.row.run_dir, d.display()))?;
        }
    }
    let first = &records[0];
    let mut whole = ShardRecord {
        shard: Shard::WHOLE,
        wall_s: info.wall_s,
        interrupted: info.interrupted,
        jobs: info.jobs,
        rows: records.iter().flat_map(|r| r.rows.iter().cloned()).collect(),
        ..first.clone()
    };
    whole.rows.sort_by_key(|x| x.index);
    let summary = write_outputs(out, &rows, info, &whole)?;
    Ok(print_summary(&summary, out))
}

/// Copies the files of directory `from` (a run's: results, picture, logs) into `to`, recursively.
fn copy_dir(from: &Path, to: &Path) -> std::io::Result<()> {
    fs::create_dir_all(to)?;
    for e in fs::read_dir(from)? {
        let e = e?;
        let target = to.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &target)?;
        } else {
            fs::copy(e.path(), target)?;
        }
    }
    Ok(())
}

/// Writes runs.csv, summary.json, the plots, report.md and shard.json into `out`.
fn write_outputs(out: &Path, rows: &[RunRow], info: BenchInfo, record: &ShardRecord) -> Result<Summary> {
    let summary = Summary::new(rows, info);
    let plots = report_plots(rows);
    let write = |name: &str, text: &str| {
        let path = out.join(name);
        fs::write(&path, text).with_context(|| format!("cannot write '{}'", path.display()))
    };
    write("runs.csv", &runs_csv(rows)?)?;
    write("summary.json", &summary_json(&summary))?;
    for p in &plots {
        write(&p.file, &p.svg)?;
    }
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    write("report.md", &report_md(&ReportInput { summary: &summary, rows, plots: &plots, command: &command }))?;
    write(SHARD_FILE, &record.to_json())?;
    Ok(summary)
}

/// Prints the one-line summary; the exit code: 1 when interrupted or when a run could not be
/// executed, else 0.
fn print_summary(summary: &Summary, out: &Path) -> u8 {
    let o = &summary.overall;
    println!(
        "runs={} success={} collision={} abort={} timeout={} off_goal={} error={} sim_s={:.0} wall_s={:.1} \
         realtime_factor={} planner_cycle_us_p50={} p99={} max={} allocs_per_cycle_max={} report={}",
        o.runs,
        o.success,
        o.collision,
        o.abort,
        o.timeout,
        o.off_goal,
        o.error,
        o.sim_s,
        summary.wall_s,
        o.realtime_factor.map_or_else(|| "-".to_owned(), |f| format!("{f:.1}")),
        figure(o.planner_cycle_us_p50),
        figure(o.planner_cycle_us_p99),
        figure(o.planner_cycle_us_max),
        figure(o.planner_allocs_per_cycle_max),
        out.join("report.md").display(),
    );
    if summary.interrupted {
        eprintln!("sim-feeder: bench interrupted: {} of {} runs not made", summary.not_run, summary.planned);
        return 1;
    }
    if o.error > 0 { 1 } else { 0 }
}

fn figure<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| v.to_string())
}

/// The selection of the command line; `--paper` is the paper's matrix.
fn selection(args: &BenchArgs) -> Result<Selection> {
    let seeds = args.seeds.as_deref().map(bench::parse_seeds).transpose()?;
    let fovs = if args.paper && args.fov.is_empty() {
        bench::PAPER_FOVS.to_vec()
    } else if args.fov.is_empty() {
        vec![360.0]
    } else {
        args.fov.iter().map(|f| bench::parse_fov(f)).collect::<Result<_, _>>()?
    };
    let robots = if args.paper && args.robot.is_empty() {
        bench::PAPER_ROBOTS.to_vec()
    } else if args.robot.is_empty() {
        vec![sim_feeder::config::RobotModel::DiffDrive]
    } else {
        args.robot.iter().map(|r| r.model()).collect()
    };
    let planners = if args.planner.is_empty() {
        vec![bench::PlannerKind::PotentialGap]
    } else {
        args.planner.iter().map(|p| p.kind()).collect()
    };
    let variants = args.variant.iter().map(|v| bench::parse_variant(v)).collect::<Result<_, _>>()?;
    Ok(Selection { families: args.family.clone(), seeds, fovs, robots, planners, variants })
}

/// The `sim-feeder` arguments of one run.
fn run_command(spec: &RunSpec<'_>, job: &Job, dir: &Path, log: Option<&Path>) -> Vec<String> {
    let mut a: Vec<String> = Vec::new();
    if let Some(c) = &spec.config.config {
        a.extend(["--config".to_owned(), c.display().to_string()]);
    }
    for s in &spec.config.set {
        a.extend(["--set".to_owned(), s.clone()]);
    }
    a.extend([
        "run".to_owned(),
        "--scenarios".to_owned(),
        spec.scenarios.display().to_string(),
        "--family".to_owned(),
        job.family.clone(),
        "--seed".to_owned(),
        job.seed.to_string(),
        "--fov".to_owned(),
        bench::fov_key(job.fov_deg),
        "--robot".to_owned(),
        job.robot.name().to_owned(),
        "--out".to_owned(),
        dir.display().to_string(),
    ]);
    if let Some(t) = spec.args.timeout {
        a.extend(["--timeout".to_owned(), format!("{t:?}")]);
    }
    if let Some(l) = log {
        a.extend(["--record".to_owned(), l.display().to_string()]);
    }
    if let Some(b) = &spec.args.children.bin_dir {
        a.extend(["--bin-dir".to_owned(), b.display().to_string()]);
    }
    // The planner's selection, the user's overrides for every run, then the variant's, which
    // thus win where they name the same key.
    let planner_sets = job.planner.planner_sets().into_iter().chain(spec.args.children.planner_set.iter().cloned());
    for p in planner_sets.chain(job.variant.sets.iter().cloned()) {
        a.extend(["--planner-set".to_owned(), p]);
    }
    for p in &spec.args.children.shim_set {
        a.extend(["--shim-set".to_owned(), p.clone()]);
    }
    a
}

/// Runs one job to its end; `None` when the bench was interrupted before the run ended (the run
/// is then not counted).
fn execute(spec: &RunSpec<'_>, job: &Job, cpu: Option<usize>, stop: &ShutdownFlag) -> Option<RunRow> {
    let run_dir = format!("runs/{}", job.dir_name());
    let dir = spec.out.join(&run_dir);
    let log_file = spec.args.keep_failed_logs.then(|| dir.join("run.pgaplog"));
    let failed = |e: String| Some(RunRow::failed(job.clone(), run_dir.clone(), e));
    // A result left by an earlier bench in the same directory must not be taken for this run's.
    let _ = fs::remove_dir_all(&dir);
    if let Err(e) = fs::create_dir_all(&dir) {
        return failed(format!("cannot create '{}': {e}", dir.display()));
    }
    let argv = run_command(spec, job, &dir, log_file.as_deref());
    let _ = fs::write(dir.join("command.txt"), format!("sim-feeder {}\n", argv.join(" ")));
    let output = match fs::File::create(dir.join("sim-feeder.log")) {
        Ok(f) => f,
        Err(e) => return failed(format!("cannot create the run's log: {e}")),
    };
    let child = output.try_clone().map_err(|e| e.to_string()).and_then(|err| {
        let mut cmd = Command::new(spec.exe);
        cmd.args(&argv).stdin(Stdio::null()).stdout(output).stderr(err);
        if let Some(cpu) = cpu {
            pin_to(&mut cmd, cpu);
        }
        cmd.spawn().map_err(|e| e.to_string())
    });
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return failed(format!("cannot start sim-feeder run: {e}")),
    };
    let status = wait(&mut child, stop)?;
    let result = fs::read_to_string(dir.join("result.json"));
    let mut row = match result.map_err(|e| e.to_string()).and_then(|t| bench::parse_result(&t)) {
        Ok(r) => RunRow::from_result(job.clone(), run_dir.clone(), r),
        Err(e) => RunRow::failed(
            job.clone(),
            run_dir.clone(),
            format!("sim-feeder run ended ({status}) without a usable result.json ({e}); see {run_dir}/sim-feeder.log"),
        ),
    };
    if dir.join("run.svg").is_file() {
        row.picture = Some(format!("{run_dir}/run.svg"));
    }
    if let Some(l) = &log_file {
        if row.outcome == Outcome::Success {
            // Only failed runs' logs are kept: a log is about 0.5 MB per simulated second.
            let _ = fs::remove_file(l);
        } else if l.is_file() {
            row.log = Some(format!("{run_dir}/run.pgaplog"));
        }
    }
    Some(row)
}

/// The CPUs the `parallel` job slots pin their runs to (slot `k` to entry `k` modulo the
/// length), from the CPUs this process may use (its affinity mask, which a cgroup's cpuset or a
/// cluster's task binding narrows). Empty, so nothing is pinned, unless the slots fill every one
/// of at least two CPUs: a bench that leaves CPUs free shares the machine, and pinning could put
/// it on the CPUs of another bench that sees the same mask.
///
/// Why pin: a lockstep run is a chain of three processes handing each tick to one another, so
/// it never keeps more than one CPU busy. Left to the scheduler, the parallel runs' processes
/// migrate between the CPUs, and every hand-over that crosses to another CPU costs a wake-up
/// there. Pinned, each run's hand-overs stay on its own CPU. Outcomes do not depend on it (the
/// lockstep order is fixed); only the wall time does.
fn slot_cpus(parallel: usize) -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity only writes it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a valid, writable cpu_set_t of the size passed.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0 {
        return Vec::new();
    }
    // SAFETY: CPU_ISSET reads the set for an index below CPU_SETSIZE.
    let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect();
    if cpus.len() < 2 || parallel < cpus.len() { Vec::new() } else { cpus }
}

/// Makes the child `cmd` starts (and so its daemons, which inherit the mask) run on `cpu` only.
fn pin_to(cmd: &mut Command, cpu: usize) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and only builds a cpu_set_t on
    // the stack and makes one system call, both async-signal-safe. A failure to pin is not an
    // error: the run is the same, only slower.
    unsafe {
        cmd.pre_exec(move || {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
            Ok(())
        });
    }
}

/// Waits for the run; on a bench interruption stops it (SIGTERM, then SIGKILL) and gives `None`.
fn wait(child: &mut Child, stop: &ShutdownFlag) -> Option<std::process::ExitStatus> {
    loop {
        match child.try_wait() {
            Ok(Some(s)) => return Some(s),
            Ok(None) => {}
            Err(_) => return child.wait().ok(),
        }
        if stop.is_set() {
            request_stop(child);
            reap_by(child, Instant::now() + STOP_GRACE);
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_slots_are_pinned_only_when_they_fill_every_cpu_this_process_may_use() {
        assert!(slot_cpus(1).is_empty(), "a single slot keeps every CPU");
        // As many slots as anyone could ask for fill the mask, whatever it holds.
        let mask = slot_cpus(usize::MAX);
        if mask.is_empty() {
            return; // a single CPU: nothing to spread the slots over
        }
        assert!(mask.windows(2).all(|w| w[0] < w[1]), "in order, each once: {mask:?}");
        assert_eq!(slot_cpus(mask.len()), mask, "slots filling the mask pin one per CPU");
        assert!(slot_cpus(mask.len() - 1).is_empty(), "slots that leave a CPU free are not pinned");
    }

    #[test]
    fn a_pinned_child_runs_on_its_cpu_only() {
        let Some(&cpu) = slot_cpus(usize::MAX).last() else {
            return; // a single CPU: nothing to pin to
        };
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "grep Cpus_allowed_list /proc/self/status"]).stdout(Stdio::piped());
        pin_to(&mut cmd, cpu);
        let out = cmd.output().expect("sh runs");
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(text.split_whitespace().last(), Some(cpu.to_string().as_str()), "{text}");
    }
}
