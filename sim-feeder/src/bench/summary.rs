//! Aggregation of a bench's runs: outcome counts with 95 % Wilson intervals, simulated and wall
//! time, the planner's compute-time distribution merged over runs and the shares of the
//! candidates it executed, overall and per planner, variant, family, field of view, robot,
//! planner x field of view, variant x field of view, and the matrix of configuration x robot x
//! field of view.

use serde::Serialize;
use serde::ser::SerializeMap;

use super::{PlannerKind, ROBOT_ORDER, RunRow, fov_key};
use crate::report::Outcome;
use crate::stats::{CandidateCounts, CycleHistogram, Z_95, wilson_interval};

/// What the definitions in `summary.json` say, also shown in the report.
pub const DEFINITIONS: [(&str, &str); 13] = [
    (
        "runs",
        "runs that ended (each with exactly one outcome: success, collision, abort, timeout, off_goal (the planner stopped reporting the goal reached, outside its tolerance by ground truth), or error when it could not be executed or gave no usable result); runs stopped by an interruption are not counted",
    ),
    ("success_rate", "success / (runs - error): the share of the executed runs that reached the goal"),
    ("collision_rate", "collision / (runs - error)"),
    (
        "success_ci95, collision_ci95",
        "95 % Wilson score interval [low, high] of the rate (z = 1.96, no continuity correction); null without executed runs",
    ),
    (
        "candidate_cycles",
        "planning cycles of all runs by the candidate the planner executed (PlannerStatus.candidate): gap (a new trajectory through a gap), direct (the direct-goal candidate), kept (the executing trajectory), none (nothing feasible: stop or look-around), sampled (DWA), not_planned (no goal, reached, stale, aborted); relaxed and look_around count the cycles with those flags",
    ),
    (
        "candidate_shares",
        "each candidate's cycles / the planned cycles (gap + direct + kept + none + sampled), over all runs of the group; on_direct_trajectory: the cycles executing a direct-goal trajectory, new or kept (what the robot drove on); direct_of_new: direct / (gap + direct), of the new trajectories chosen",
    ),
    ("sim_s", "sum of the runs' simulated time [s]"),
    ("time_to_goal_s_mean", "mean simulated time of the successful runs, start to goal reached [s]"),
    ("run_wall_s", "sum of the runs' wall time of the simulation loop [s] (without process start-up and shut-down)"),
    (
        "realtime_factor",
        "sim_s / run_wall_s: how much faster than real time one run goes on average, whatever the number of parallel jobs",
    ),
    (
        "wall_s",
        "elapsed wall time of the whole bench [s]; bench_realtime_factor = sim_s / wall_s includes the parallel jobs and the process overhead",
    ),
    (
        "planner_cycle_us_p50/p99/max",
        "planner compute time per cycle (receive, plan, publish) [us] over every cycle after the first 20 of every run: percentiles (nearest rank) of the merged log-bucket histograms, at most 1.6 % above the exact value; max is exact",
    ),
    (
        "planner_allocs_per_cycle_max",
        "largest heap-allocation count of one planning cycle after the warm-up, over all runs",
    ),
];

/// Accumulates the figures of a set of runs.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    counts: [u64; Outcome::ALL.len()],
    sim_s: f64,
    success_sim_s: f64,
    run_wall_s: f64,
    cycles: u64,
    histogram: CycleHistogram,
    allocs_max: Option<u32>,
    candidates: CandidateCounts,
}

impl Tally {
    /// Adds one run.
    pub fn add(&mut self, row: &RunRow) {
        self.counts[row.outcome.index()] += 1;
        // Runs that gave a result count with their time, also when they ended in an error.
        self.sim_s += row.sim_time_s.unwrap_or(0.0);
        self.run_wall_s += row.wall_time_s.unwrap_or(0.0);
        if row.outcome == Outcome::Success {
            self.success_sim_s += row.sim_time_s.unwrap_or(0.0);
        }
        if let Some(p) = &row.planner {
            self.cycles += p.cycles;
            self.histogram.merge(&p.cycle_us_histogram);
            self.candidates.merge(&p.candidates);
            if let Some(a) = p.cycle_heap_allocs_max {
                self.allocs_max = Some(self.allocs_max.unwrap_or(0).max(a));
            }
        }
    }

    /// Runs that ended with `outcome`.
    pub fn count(&self, outcome: Outcome) -> u64 {
        self.counts[outcome.index()]
    }

    /// The figures.
    pub fn counts(&self) -> Counts {
        let runs = self.counts.iter().sum();
        let executed = runs - self.count(Outcome::Error);
        let rate = |k: u64| (executed > 0).then(|| k as f64 / executed as f64);
        let ci = |k: u64| wilson_interval(k, executed, Z_95).map(|(l, h)| [l, h]);
        let c = &self.candidates;
        let planned = c.planned();
        let share = |k: u64| (planned > 0).then(|| k as f64 / planned as f64);
        Counts {
            runs,
            success: self.count(Outcome::Success),
            collision: self.count(Outcome::Collision),
            abort: self.count(Outcome::Abort),
            timeout: self.count(Outcome::Timeout),
            off_goal: self.count(Outcome::OffGoal),
            error: self.count(Outcome::Error),
            success_rate: rate(self.count(Outcome::Success)),
            success_ci95: ci(self.count(Outcome::Success)),
            collision_rate: rate(self.count(Outcome::Collision)),
            collision_ci95: ci(self.count(Outcome::Collision)),
            sim_s: self.sim_s,
            time_to_goal_s_mean: {
                let n = self.count(Outcome::Success);
                (n > 0).then(|| self.success_sim_s / n as f64)
            },
            run_wall_s: self.run_wall_s,
            realtime_factor: (self.run_wall_s > 0.0).then(|| self.sim_s / self.run_wall_s),
            planner_cycles: self.cycles,
            planner_cycles_measured: self.histogram.count(),
            planner_cycle_us_p50: self.histogram.quantile(0.5),
            planner_cycle_us_p99: self.histogram.quantile(0.99),
            planner_cycle_us_max: self.histogram.max(),
            planner_cycle_us_mean: self.histogram.mean(),
            planner_allocs_per_cycle_max: self.allocs_max,
            candidate_cycles: *c,
            candidate_shares: CandidateShares {
                gap: share(c.gap),
                direct: share(c.direct),
                kept: share(c.kept),
                none: share(c.none),
                sampled: share(c.sampled),
                relaxed: share(c.relaxed),
                look_around: share(c.look_around),
                on_direct_trajectory: share(c.on_direct_trajectory),
                direct_of_new: (c.gap + c.direct > 0).then(|| c.direct as f64 / (c.gap + c.direct) as f64),
            },
        }
    }
}

/// Shares of the planned cycles (see [`DEFINITIONS`]); `None` without planned cycles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CandidateShares {
    /// A new trajectory through a gap.
    pub gap: Option<f64>,
    /// The direct-goal candidate.
    pub direct: Option<f64>,
    /// The executing trajectory, kept.
    pub kept: Option<f64>,
    /// Nothing feasible.
    pub none: Option<f64>,
    /// DWA's velocity samples.
    pub sampled: Option<f64>,
    /// Scored at the relaxed clearance.
    pub relaxed: Option<f64>,
    /// Turned in place to look around.
    pub look_around: Option<f64>,
    /// Executing (new or kept) a direct-goal trajectory: what the robot drove on.
    pub on_direct_trajectory: Option<f64>,
    /// direct / (gap + direct): of the new trajectories chosen, the direct-goal ones.
    pub direct_of_new: Option<f64>,
}

/// The figures of a set of runs (see [`DEFINITIONS`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Counts {
    /// Runs that ended.
    pub runs: u64,
    /// Of those, successes.
    pub success: u64,
    /// Collisions.
    pub collision: u64,
    /// Aborts.
    pub abort: u64,
    /// Timeouts.
    pub timeout: u64,
    /// Runs the planner ended at the goal by its odometry, away from it by ground truth.
    pub off_goal: u64,
    /// Runs that could not be executed or gave no usable result.
    pub error: u64,
    /// success / (runs - error).
    pub success_rate: Option<f64>,
    /// 95 % Wilson interval of the success rate.
    pub success_ci95: Option<[f64; 2]>,
    /// collision / (runs - error).
    pub collision_rate: Option<f64>,
    /// 95 % Wilson interval of the collision rate.
    pub collision_ci95: Option<[f64; 2]>,
    /// Sum of simulated time \[s\].
    pub sim_s: f64,
    /// Mean simulated time of the successful runs \[s\].
    pub time_to_goal_s_mean: Option<f64>,
    /// Sum of the runs' simulation-loop wall time \[s\].
    pub run_wall_s: f64,
    /// sim_s / run_wall_s.
    pub realtime_factor: Option<f64>,
    /// Planner statuses (cycles) seen.
    pub planner_cycles: u64,
    /// Of those, after each run's warm-up: the sample of the compute-time figures.
    pub planner_cycles_measured: u64,
    /// Median compute time per cycle \[µs\].
    pub planner_cycle_us_p50: Option<u32>,
    /// 99th percentile \[µs\].
    pub planner_cycle_us_p99: Option<u32>,
    /// Largest \[µs\].
    pub planner_cycle_us_max: Option<u32>,
    /// Mean \[µs\].
    pub planner_cycle_us_mean: Option<f64>,
    /// Largest heap allocations of one cycle after warm-up.
    pub planner_allocs_per_cycle_max: Option<u32>,
    /// Planning cycles per executed candidate.
    pub candidate_cycles: CandidateCounts,
    /// Their shares of the planned cycles.
    pub candidate_shares: CandidateShares,
}

/// Named groups in a fixed order; serialised as a JSON object in that order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Groups<T>(pub Vec<(String, T)>);

impl<T: Serialize> Serialize for Groups<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            m.serialize_entry(k, v)?;
        }
        m.end()
    }
}

impl<T> Groups<T> {
    /// The group named `key`.
    pub fn get(&self, key: &str) -> Option<&T> {
        self.0.iter().find(|(k, _)| k == key).map(|(_, v)| v)
    }
}

/// Groups `rows` by `key`, ordered by `rank` (then by first appearance).
fn group<K: Ord + Clone>(rows: &[RunRow], key: impl Fn(&RunRow) -> (K, String)) -> Vec<(String, Vec<&RunRow>)> {
    let mut groups: Vec<(K, String, Vec<&RunRow>)> = Vec::new();
    for r in rows {
        let (rank, name) = key(r);
        match groups.iter_mut().find(|g| g.1 == name) {
            Some(g) => g.2.push(r),
            None => groups.push((rank, name, vec![r])),
        }
    }
    // Stable: equal ranks keep their first-appearance order.
    groups.sort_by(|a, b| a.0.cmp(&b.0));
    groups.into_iter().map(|(_, n, rs)| (n, rs)).collect()
}

fn tally(rows: &[&RunRow]) -> Counts {
    let mut t = Tally::default();
    rows.iter().for_each(|r| t.add(r));
    t.counts()
}

fn robot_rank(r: &RunRow) -> usize {
    ROBOT_ORDER.iter().position(|m| *m == r.job.robot).unwrap_or(usize::MAX)
}

/// Ordering key of a field of view (the bit pattern orders non-negative floats).
fn fov_rank(r: &RunRow) -> u64 {
    r.job.fov_deg.to_bits()
}

/// The rows grouped per planner, in report order.
pub fn by_planner(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (r.job.planner, r.job.planner.name().to_owned()))
}

/// The rows grouped per planner variant, in the order given.
pub fn by_variant(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (0, r.job.variant.name.clone()))
}

/// The rows grouped per configuration (planner and variant): `potential-gap/default`.
pub fn by_configuration(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (r.job.planner, configuration_key(r)))
}

/// The key of a run's configuration: `planner/variant`.
pub fn configuration_key(r: &RunRow) -> String {
    format!("{}/{}", r.job.planner.name(), r.job.variant.name)
}

/// The rows grouped per family, in first-appearance (file) order.
pub fn by_family(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (0, r.job.family.clone()))
}

/// The rows grouped per field of view, ascending.
pub fn by_fov(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (fov_rank(r), fov_key(r.job.fov_deg)))
}

/// The rows grouped per robot model, in the paper's order.
pub fn by_robot(rows: &[RunRow]) -> Vec<(String, Vec<&RunRow>)> {
    group(rows, |r| (robot_rank(r), r.job.robot.name().to_owned()))
}

fn counts_of(groups: Vec<(String, Vec<&RunRow>)>) -> Groups<Counts> {
    Groups(groups.into_iter().map(|(k, rs)| (k, tally(&rs))).collect())
}

/// `outer` groups, each split by `inner`.
fn nested(
    outer: Vec<(String, Vec<&RunRow>)>,
    inner: impl Fn(&[RunRow]) -> Vec<(String, Vec<&RunRow>)>,
) -> Groups<Groups<Counts>> {
    Groups(
        outer
            .into_iter()
            .map(|(k, rs)| {
                let owned: Vec<RunRow> = rs.into_iter().cloned().collect();
                (k, counts_of(inner(&owned)))
            })
            .collect(),
    )
}

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Over every run.
    #[serde(flatten)]
    pub overall: Counts,
    /// Elapsed wall time of the bench \[s\].
    pub wall_s: f64,
    /// sim_s / wall_s.
    pub bench_realtime_factor: Option<f64>,
    /// Runs selected.
    pub planned: u64,
    /// Runs selected but not counted (the bench was interrupted).
    pub not_run: u64,
    /// Whether the bench was interrupted (Ctrl-C, SIGTERM).
    pub interrupted: bool,
    /// Runs executed in parallel.
    pub jobs: usize,
    /// Per local planner.
    pub per_planner: Groups<Counts>,
    /// Per scenario family.
    pub per_family: Groups<Counts>,
    /// Per field of view \[deg\].
    pub per_fov: Groups<Counts>,
    /// Per robot model.
    pub per_robot: Groups<Counts>,
    /// Per local planner, then per field of view.
    pub per_planner_fov: Groups<Groups<Counts>>,
    /// Per planner variant (the same scenarios each).
    pub per_variant: Groups<Counts>,
    /// Per planner variant, then per field of view.
    pub per_variant_fov: Groups<Groups<Counts>>,
    /// Per configuration (`planner/variant`), then robot, then field of view: the paper's matrix.
    pub matrix: Groups<Groups<Groups<Counts>>>,
    /// The variants' planner overrides (`KEY=VALUE`), by name.
    pub variants: Groups<Vec<String>>,
    /// What the figures mean.
    pub definitions: Groups<&'static str>,
}

/// Everything about a bench besides its rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchInfo {
    /// Elapsed wall time \[s\].
    pub wall_s: f64,
    /// Runs selected.
    pub planned: u64,
    /// Whether it was interrupted.
    pub interrupted: bool,
    /// Parallel jobs.
    pub jobs: usize,
}

impl Summary {
    /// Aggregates `rows` (the runs that ended).
    pub fn new(rows: &[RunRow], info: BenchInfo) -> Self {
        let all: Vec<&RunRow> = rows.iter().collect();
        let overall = tally(&all);
        let matrix = Groups(
            by_configuration(rows)
                .into_iter()
                .map(|(k, rs)| {
                    let owned: Vec<RunRow> = rs.into_iter().cloned().collect();
                    (k, nested(by_robot(&owned), by_fov))
                })
                .collect(),
        );
        let mut variants: Vec<(String, Vec<String>)> = Vec::new();
        for r in rows {
            if !variants.iter().any(|(n, _)| *n == r.job.variant.name) {
                variants.push((r.job.variant.name.clone(), r.job.variant.sets.clone()));
            }
        }
        Self {
            bench_realtime_factor: (info.wall_s > 0.0).then(|| overall.sim_s / info.wall_s),
            wall_s: info.wall_s,
            planned: info.planned,
            not_run: info.planned.saturating_sub(overall.runs),
            interrupted: info.interrupted,
            jobs: info.jobs,
            per_planner: counts_of(by_planner(rows)),
            per_family: counts_of(by_family(rows)),
            per_fov: counts_of(by_fov(rows)),
            per_robot: counts_of(by_robot(rows)),
            per_planner_fov: nested(by_planner(rows), by_fov),
            per_variant: counts_of(by_variant(rows)),
            per_variant_fov: nested(by_variant(rows), by_fov),
            matrix,
            variants: Groups(variants),
            definitions: Groups(DEFINITIONS.to_vec().into_iter().map(|(k, v)| (k.to_owned(), v)).collect()),
            overall,
        }
    }

    /// The planners that ran, in report order.
    pub fn planners(&self) -> Vec<PlannerKind> {
        PlannerKind::ALL.into_iter().filter(|p| self.per_planner.get(p.name()).is_some()).collect()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::bench::tests::scenarios;
    use crate::bench::{Job, Selection, Variant, parse_seeds, parse_variant, plan};
    use crate::config::RobotModel;
    use crate::stats::{PlannerFigures, PlannerTally};
    use interfaces::msg::PlannerStatus;

    fn figures(compute_us: &[u64], allocs: u32) -> PlannerFigures {
        let mut t = PlannerTally::default();
        for (i, us) in compute_us.iter().enumerate() {
            let cycle = 21 + i as u64;
            t.status(&PlannerStatus { cycle, compute_ns: us * 1000, cycle_heap_allocs: allocs, ..Default::default() });
        }
        t.figures()
    }

    pub(crate) fn row(job: &Job, outcome: Outcome, sim: f64, wall: f64, compute_us: &[u64]) -> RunRow {
        let mut r = RunRow::failed(job.clone(), job.dir_name(), "x".into());
        r.outcome = outcome;
        r.error = (outcome == Outcome::Error).then(|| "child failed".to_owned());
        if outcome != Outcome::Error {
            r.sim_time_s = Some(sim);
            r.wall_time_s = Some(wall);
            r.path_len_m = Some(sim * 0.3);
            r.min_clearance_m = Some(0.25);
            r.planner = Some(figures(compute_us, if outcome == Outcome::Timeout { 3 } else { 0 }));
        }
        r
    }

    /// Four runs of two planners at two fields of view.
    pub(crate) fn rows() -> Vec<RunRow> {
        let sel = Selection {
            families: vec!["dense".into(), "office".into()],
            seeds: Some(parse_seeds("0").unwrap()),
            fovs: vec![60.0, 360.0],
            robots: vec![RobotModel::Unicycle],
            planners: vec![PlannerKind::PotentialGap, PlannerKind::Dwa],
            variants: vec![],
        };
        let jobs = plan(&scenarios(), &sel).unwrap();
        assert_eq!(jobs.len(), 8);
        vec![
            row(&jobs[0], Outcome::Success, 100.0, 2.0, &[1000, 2000, 3000]),
            row(&jobs[1], Outcome::Collision, 50.0, 1.0, &[4000]),
            row(&jobs[2], Outcome::Success, 80.0, 2.0, &[100, 100]),
            row(&jobs[3], Outcome::Error, 0.0, 0.0, &[]),
            row(&jobs[4], Outcome::Timeout, 600.0, 10.0, &[50, 60]),
            row(&jobs[6], Outcome::Abort, 20.0, 1.0, &[70]),
        ]
    }

    #[test]
    fn counts_rates_and_realtime_factors_follow_their_definitions() {
        let rows = rows();
        let s = Summary::new(&rows, BenchInfo { wall_s: 8.0, planned: 8, interrupted: true, jobs: 2 });
        let o = &s.overall;
        assert_eq!((o.runs, o.success, o.collision, o.abort, o.timeout, o.error), (6, 2, 1, 1, 1, 1));
        assert_eq!(o.success_rate, Some(2.0 / 5.0));
        assert_eq!((o.sim_s, o.run_wall_s), (850.0, 16.0));
        assert_eq!(o.realtime_factor, Some(850.0 / 16.0));
        assert_eq!(s.bench_realtime_factor, Some(850.0 / 8.0));
        assert_eq!((s.planned, s.not_run), (8, 2));
        // Compute times: every cycle of every run, merged.
        assert_eq!(o.planner_cycles_measured, 9);
        assert_eq!(o.planner_cycle_us_max, Some(4000));
        // Sorted: 50 60 70 100 100 1000 2000 3000 4000; nearest rank 5 of 9 is 100 (exact below 128).
        assert_eq!(o.planner_cycle_us_p50, Some(100));
        assert!(o.planner_cycle_us_p99.unwrap() >= 4000 - 64);
        assert_eq!(o.planner_allocs_per_cycle_max, Some(3));

        let pg = s.per_planner.get("potential-gap").unwrap();
        assert_eq!((pg.runs, pg.success, pg.error), (4, 2, 1));
        let dwa = s.per_planner.get("dwa").unwrap();
        assert_eq!((dwa.runs, dwa.timeout, dwa.abort), (2, 1, 1));
        assert_eq!(s.per_fov.0.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>(), ["60", "360"]);
        assert_eq!(s.per_fov.get("60").unwrap().runs, 3);
        assert_eq!(s.per_family.0.iter().map(|(k, _)| k.as_str()).collect::<Vec<_>>(), ["dense", "office"]);
        assert_eq!(s.per_family.get("dense").unwrap().runs, 4);
        assert_eq!(s.per_robot.get("unicycle").unwrap().runs, 6);
        let pg360 = s.per_planner_fov.get("potential-gap").unwrap().get("360").unwrap();
        assert_eq!((pg360.runs, pg360.success, pg360.error), (2, 1, 1));
        assert_eq!(s.per_planner_fov.get("dwa").unwrap().get("360").unwrap().abort, 1);
        assert_eq!(s.planners(), [PlannerKind::PotentialGap, PlannerKind::Dwa]);
    }

    #[test]
    fn rates_have_wilson_intervals_and_candidates_their_shares_in_every_group() {
        let variants = vec![Variant::baseline(), parse_variant("nodirect:planner.gaps.direct_goal=false").unwrap()];
        let sel = Selection {
            families: vec!["dense".into()],
            seeds: Some(parse_seeds("0-1").unwrap()),
            fovs: vec![60.0, 360.0],
            robots: vec![RobotModel::DiffDrive, RobotModel::Holonomic],
            planners: vec![PlannerKind::PotentialGap],
            variants,
        };
        let jobs = plan(&scenarios(), &sel).unwrap();
        assert_eq!(jobs.len(), 16);
        let rows: Vec<RunRow> = jobs
            .iter()
            .enumerate()
            .map(|(i, j)| {
                // The variant "nodirect" collides in its first run of each robot and fov pair.
                let o = if j.variant.name == "nodirect" && j.seed == 0 { Outcome::Collision } else { Outcome::Success };
                let mut r = row(j, o, 10.0, 1.0, &[100]);
                let c = &mut r.planner.as_mut().unwrap().candidates;
                (c.gap, c.direct, c.kept, c.none, c.not_planned, c.relaxed) = (i as u64 % 2, 1, 2, 0, 5, 1);
                r
            })
            .collect();
        let s = Summary::new(&rows, BenchInfo { wall_s: 1.0, planned: 16, interrupted: false, jobs: 2 });
        let d = s.per_variant.get("default").unwrap();
        assert_eq!((d.runs, d.success, d.collision), (8, 8, 0));
        assert_eq!((d.success_rate, d.collision_rate), (Some(1.0), Some(0.0)));
        let (lo, hi) = wilson_interval(8, 8, Z_95).unwrap();
        assert_eq!(d.success_ci95, Some([lo, hi]));
        let [c_lo, c_hi] = d.collision_ci95.unwrap();
        assert!(c_lo == 0.0 && (c_hi - (1.0 - lo)).abs() < 1e-12, "mirror of 8 of 8: {c_lo} {c_hi}");
        let n = s.per_variant.get("nodirect").unwrap();
        assert_eq!((n.runs, n.collision), (8, 4));
        let (lo, hi) = wilson_interval(4, 8, Z_95).unwrap();
        assert_eq!(n.collision_ci95, Some([lo, hi]));
        assert_eq!(s.per_variant_fov.get("nodirect").unwrap().get("60").unwrap().collision, 2);
        // Configuration, robot, field of view: 2 runs per cell.
        let cell = s.matrix.get("potential-gap/nodirect").unwrap().get("holonomic").unwrap().get("360").unwrap();
        assert_eq!((cell.runs, cell.success, cell.collision), (2, 1, 1));
        assert_eq!(s.matrix.get("potential-gap/default").unwrap().0.len(), 2);
        assert_eq!(s.variants.get("nodirect").unwrap(), &["planner.gaps.direct_goal=false".to_owned()]);
        assert_eq!(s.variants.get("default").unwrap(), &Vec::<String>::new());
        // Candidates: per run gap 0 or 1, direct 1, kept 2: 16 runs plan 8 + 16 + 32 = 56 cycles.
        let c = &s.overall.candidate_cycles;
        assert_eq!((c.gap, c.direct, c.kept, c.not_planned, c.planned()), (8, 16, 32, 80, 56));
        let sh = &s.overall.candidate_shares;
        assert_eq!(
            (sh.gap, sh.direct, sh.kept, sh.none),
            (Some(8.0 / 56.0), Some(16.0 / 56.0), Some(32.0 / 56.0), Some(0.0))
        );
        assert_eq!(sh.relaxed, Some(16.0 / 56.0));
        assert_eq!((sh.direct_of_new, sh.on_direct_trajectory), (Some(16.0 / 24.0), Some(0.0)));
        // Every group has them.
        assert_eq!(s.per_family.get("dense").unwrap().candidate_shares, *sh);
        // No executed run: no rate, no interval.
        let err = Summary::new(
            &super::tests::rows()[3..4],
            BenchInfo { wall_s: 1.0, planned: 1, interrupted: false, jobs: 1 },
        );
        assert_eq!((err.overall.success_ci95, err.overall.collision_rate), (None, None));
        assert_eq!(err.overall.candidate_shares.gap, None);
    }

    #[test]
    fn summary_json_has_the_documented_fields_in_order() {
        let s = Summary::new(&rows(), BenchInfo { wall_s: 8.0, planned: 6, interrupted: false, jobs: 2 });
        let text = serde_json::to_string(&s).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        for k in [
            "runs",
            "success",
            "collision",
            "abort",
            "timeout",
            "off_goal",
            "error",
            "sim_s",
            "wall_s",
            "realtime_factor",
            "planner_cycle_us_p50",
            "planner_cycle_us_p99",
            "planner_cycle_us_max",
            "planner_allocs_per_cycle_max",
            "per_family",
            "per_fov",
            "per_robot",
            "per_planner",
            "per_planner_fov",
            "per_variant",
            "per_variant_fov",
            "matrix",
            "variants",
            "success_ci95",
            "collision_rate",
            "collision_ci95",
            "candidate_cycles",
            "candidate_shares",
            "definitions",
        ] {
            assert!(v.get(k).is_some(), "{k} missing in {text}");
        }
        assert_eq!(v["per_fov"]["360"]["runs"], 3);
        // Groups keep their report order (60 before 360) in the file.
        assert!(text.find("\"60\":").unwrap() < text.find("\"360\":").unwrap());
    }
}
