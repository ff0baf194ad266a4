//! Benchmarks of many runs (`sim-feeder bench`): which runs to make, what each one gave, and the
//! bench's outputs rendered as strings (the binary runs the processes and writes the files).
//!
//! - this module: the selection (families, seeds, fields of view, robots, planners), the
//!   paper's experiment matrix, one [`Job`] per run and the [`RunRow`] it produced;
//! - [`summary`]: counts and merged compute-time figures, overall and per group;
//! - [`render`]: `runs.csv`, `summary.json`, `report.md`;
//! - [`plot`]: the outcome-share bar charts (SVG).

use std::ops::RangeInclusive;

use serde::Deserialize;

use crate::config::RobotModel;
use crate::error::SimError;
use crate::report::Outcome;
use crate::scenario::Scenario;
use crate::stats::PlannerFigures;

pub mod plot;
pub mod render;
pub mod summary;

/// Fields of view of the paper's experiments [deg].
pub const PAPER_FOVS: [f64; 7] = [60.0, 90.0, 120.0, 180.0, 240.0, 300.0, 360.0];
/// Robot models of the paper's experiments, in its order.
pub const PAPER_ROBOTS: [RobotModel; 3] = [RobotModel::Holonomic, RobotModel::Unicycle, RobotModel::DiffDrive];
/// Every robot model, in report order.
pub const ROBOT_ORDER: [RobotModel; 3] = PAPER_ROBOTS;

/// The local planner a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum PlannerKind {
    /// Potential Gap (planner-service's default).
    PotentialGap,
    /// The dynamic window approach baseline.
    Dwa,
}

impl PlannerKind {
    /// Every planner, in report order.
    pub const ALL: [PlannerKind; 2] = [PlannerKind::PotentialGap, PlannerKind::Dwa];

    /// Name on the command line and in results (planner-service's `local_planner` value).
    pub const fn name(self) -> &'static str {
        match self {
            PlannerKind::PotentialGap => "potential-gap",
            PlannerKind::Dwa => "dwa",
        }
    }

    /// Short label for plots.
    pub const fn label(self) -> &'static str {
        match self {
            PlannerKind::PotentialGap => "PG",
            PlannerKind::Dwa => "DWA",
        }
    }

    /// planner-service arguments selecting this planner. Potential Gap is the default and gets
    /// none, so a bench run is the same command as a plain `sim-feeder run`.
    pub fn planner_args(self) -> Vec<String> {
        match self {
            PlannerKind::PotentialGap => Vec::new(),
            PlannerKind::Dwa => vec!["--set".to_owned(), format!("local_planner=\"{}\"", self.name())],
        }
    }
}

/// An inclusive set of seeds, e.g. `0-9` or `0-4,7`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedSet(Vec<RangeInclusive<u64>>);

impl SeedSet {
    /// Whether `seed` is selected.
    pub fn contains(&self, seed: u64) -> bool {
        self.0.iter().any(|r| r.contains(&seed))
    }
}

/// Parses seeds: comma-separated seeds `S` or inclusive ranges `A-B`.
pub fn parse_seeds(text: &str) -> Result<SeedSet, SimError> {
    let err = |m: String| SimError::Selection(format!("seeds '{text}': {m}"));
    let num =
        |s: &str| s.trim().parse::<u64>().map_err(|_| err(format!("'{}' is not a non-negative integer", s.trim())));
    let mut ranges = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        if part.is_empty() {
            return Err(err("empty element".into()));
        }
        let r = match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a > b {
                    return Err(err(format!("range {a}-{b} is empty")));
                }
                a..=b
            }
            None => {
                let s = num(part)?;
                s..=s
            }
        };
        ranges.push(r);
    }
    Ok(SeedSet(ranges))
}

/// Parses one field of view [deg], 60..=360 (the simulator's range).
pub fn parse_fov(text: &str) -> Result<f64, SimError> {
    let v: f64 =
        text.trim().parse().map_err(|_| SimError::Selection(format!("field of view '{text}' is not a number")))?;
    if !(60.0..=360.0).contains(&v) {
        return Err(SimError::Selection(format!("field of view {v} is outside 60..=360 degrees")));
    }
    Ok(v)
}

/// A group key for a field of view: `360`, `67.5`.
pub fn fov_key(fov: f64) -> String {
    format!("{fov}")
}

/// What a bench runs: every combination of the selected scenarios, fields of view, robots and
/// planners.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Families to run, in this order; empty: every family of the file, in file order.
    pub families: Vec<String>,
    /// Seeds to run; `None`: every seed of the file.
    pub seeds: Option<SeedSet>,
    /// Fields of view [deg].
    pub fovs: Vec<f64>,
    /// Robot models.
    pub robots: Vec<RobotModel>,
    /// Local planners.
    pub planners: Vec<PlannerKind>,
}

/// One run of a bench.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Scenario family.
    pub family: String,
    /// Scenario seed.
    pub seed: u64,
    /// Lidar field of view [deg].
    pub fov_deg: f64,
    /// Robot model.
    pub robot: RobotModel,
    /// Local planner.
    pub planner: PlannerKind,
    /// The scenario's extra columns (header, value), in file order.
    pub extra: Vec<(String, String)>,
}

impl Job {
    /// The run's directory name: `potential-gap_diff-drive_fov360_dense_3` (characters other than
    /// letters, digits, '-', '.' in the family become '_').
    pub fn dir_name(&self) -> String {
        let family: String = self
            .family
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '.' { c } else { '_' })
            .collect();
        format!("{}_{}_fov{}_{}_{}", self.planner.name(), self.robot.name(), fov_key(self.fov_deg), family, self.seed)
    }

    /// One line naming the run: `dense 3, fov 60, diff-drive, potential-gap`.
    pub fn title(&self) -> String {
        format!(
            "{} {}, fov {}, {}, {}",
            self.family,
            self.seed,
            fov_key(self.fov_deg),
            self.robot.name(),
            self.planner.name()
        )
    }
}

/// Sorts and de-duplicates fields of view; de-duplicates robots and planners keeping their order.
fn normalise(sel: &Selection) -> (Vec<f64>, Vec<RobotModel>, Vec<PlannerKind>) {
    let mut fovs = sel.fovs.clone();
    fovs.sort_by(f64::total_cmp);
    fovs.dedup();
    let mut robots = Vec::new();
    for r in &sel.robots {
        if !robots.contains(r) {
            robots.push(*r);
        }
    }
    let mut planners = Vec::new();
    for p in &sel.planners {
        if !planners.contains(p) {
            planners.push(*p);
        }
    }
    (fovs, robots, planners)
}

/// The runs of `sel` over `scenarios`: for each planner, robot and field of view, every selected
/// scenario in file order (families in the order given, if given).
pub fn plan(scenarios: &[Scenario], sel: &Selection) -> Result<Vec<Job>, SimError> {
    let (fovs, robots, planners) = normalise(sel);
    if fovs.is_empty() || robots.is_empty() || planners.is_empty() {
        return Err(SimError::Selection("no field of view, robot or planner selected".into()));
    }
    let mut families: Vec<&str> = Vec::new();
    for s in scenarios {
        if !families.contains(&s.family.as_str()) {
            families.push(&s.family);
        }
    }
    for f in &sel.families {
        if !families.contains(&f.as_str()) {
            return Err(SimError::Selection(format!(
                "no family '{f}' in the scenario file (families: {})",
                families.join(", ")
            )));
        }
    }
    let order: Vec<&str> =
        if sel.families.is_empty() { families } else { sel.families.iter().map(String::as_str).collect() };
    let mut chosen: Vec<&Scenario> = Vec::new();
    for f in &order {
        chosen.extend(
            scenarios.iter().filter(|s| s.family == *f && sel.seeds.as_ref().is_none_or(|set| set.contains(s.seed))),
        );
    }
    if chosen.is_empty() {
        return Err(SimError::Selection("the families and seeds given select no scenario".into()));
    }
    let mut jobs = Vec::with_capacity(chosen.len() * fovs.len() * robots.len() * planners.len());
    for &planner in &planners {
        for &robot in &robots {
            for &fov_deg in &fovs {
                for s in &chosen {
                    jobs.push(Job {
                        family: s.family.clone(),
                        seed: s.seed,
                        fov_deg,
                        robot,
                        planner,
                        extra: s.extra.clone(),
                    });
                }
            }
        }
    }
    Ok(jobs)
}

/// The part of a run's `result.json` a bench uses.
#[derive(Debug, Clone, Deserialize)]
pub struct ResultDigest {
    /// How the run ended.
    pub outcome: Outcome,
    /// What went wrong, for `error`.
    pub error: Option<String>,
    /// Scenario family.
    pub family: String,
    /// Scenario seed.
    pub seed: u64,
    /// Field of view [deg].
    pub fov_deg: f64,
    /// Robot model name.
    pub robot: String,
    /// Simulated duration [s].
    pub sim_time_s: f64,
    /// Wall time of the simulation loop [s].
    pub wall_time_s: f64,
    /// Distance driven [m].
    pub path_length_m: f64,
    /// Smallest clearance [m].
    pub min_clearance_m: Option<f64>,
    /// The planner's figures.
    #[serde(default)]
    pub planner: Option<PlannerFigures>,
}

/// Parses a run's `result.json`.
pub fn parse_result(text: &str) -> Result<ResultDigest, String> {
    serde_json::from_str(text).map_err(|e| format!("malformed result.json: {e}"))
}

/// What one run of a bench gave.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRow {
    /// The run.
    pub job: Job,
    /// Its directory, relative to the bench's output directory.
    pub run_dir: String,
    /// How it ended; `Error` also when it could not be executed or left no usable result.
    pub outcome: Outcome,
    /// What went wrong, for `Error`.
    pub error: Option<String>,
    /// Simulated duration [s] (absent without a result).
    pub sim_time_s: Option<f64>,
    /// Wall time of the simulation loop [s].
    pub wall_time_s: Option<f64>,
    /// Distance driven [m].
    pub path_len_m: Option<f64>,
    /// Smallest clearance [m].
    pub min_clearance_m: Option<f64>,
    /// The planner's figures.
    pub planner: Option<PlannerFigures>,
    /// The run's picture, relative to the bench's output directory, if it exists.
    pub picture: Option<String>,
    /// The run's kept message log, relative likewise.
    pub log: Option<String>,
}

impl RunRow {
    /// A row from the run's result; a result for another run than `job` is an error.
    pub fn from_result(job: Job, run_dir: String, r: ResultDigest) -> Self {
        let mismatch = (r.family != job.family
            || r.seed != job.seed
            || r.fov_deg != job.fov_deg
            || r.robot != job.robot.name())
        .then(|| format!("result.json is for {} {} fov {} {}, not this run", r.family, r.seed, r.fov_deg, r.robot));
        let (outcome, error) = match mismatch {
            Some(m) => (Outcome::Error, Some(m)),
            None => (r.outcome, r.error),
        };
        Self {
            job,
            run_dir,
            outcome,
            error,
            sim_time_s: Some(r.sim_time_s),
            wall_time_s: Some(r.wall_time_s),
            path_len_m: Some(r.path_length_m),
            min_clearance_m: r.min_clearance_m,
            planner: r.planner,
            picture: None,
            log: None,
        }
    }

    /// A run that could not be executed or left no usable result.
    pub fn failed(job: Job, run_dir: String, error: String) -> Self {
        Self {
            job,
            run_dir,
            outcome: Outcome::Error,
            error: Some(error),
            sim_time_s: None,
            wall_time_s: None,
            path_len_m: None,
            min_clearance_m: None,
            planner: None,
            picture: None,
            log: None,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use interfaces::msg::Pose2D;
    use std::path::PathBuf;

    pub(crate) fn scenarios() -> Vec<Scenario> {
        let sc = |family: &str, seed| Scenario {
            family: family.into(),
            seed,
            map: PathBuf::from("m.yaml"),
            known_map: PathBuf::from("k.yaml"),
            start: Pose2D::default(),
            goal: (1.0, 0.0),
            extra: vec![("note".into(), format!("{family}{seed}"))],
        };
        vec![sc("dense", 0), sc("dense", 1), sc("dense", 2), sc("office", 0), sc("office", 1), sc("sector", 5)]
    }

    #[test]
    fn seeds_parse_as_lists_and_inclusive_ranges() {
        let s = parse_seeds("0-2, 7").unwrap();
        assert!(s.contains(0) && s.contains(2) && s.contains(7));
        assert!(!s.contains(3) && !s.contains(8));
        assert!(parse_seeds("4").unwrap().contains(4));
        for bad in ["", "1,", "a-3", "3-1", "-2", "1-2-3"] {
            let e = parse_seeds(bad).unwrap_err().to_string();
            assert!(e.contains("seeds"), "{bad}: {e}");
        }
    }

    #[test]
    fn fields_of_view_are_checked_against_the_simulators_range() {
        assert_eq!(parse_fov("60").unwrap(), 60.0);
        assert_eq!(parse_fov(" 67.5 ").unwrap(), 67.5);
        assert!(parse_fov("59.9").is_err() && parse_fov("361").is_err() && parse_fov("wide").is_err());
        assert_eq!(fov_key(360.0), "360");
        assert_eq!(fov_key(67.5), "67.5");
    }

    #[test]
    fn the_plan_is_every_combination_in_a_stable_order() {
        let sel = Selection {
            families: vec![],
            seeds: Some(parse_seeds("0-1").unwrap()),
            fovs: vec![360.0, 60.0, 360.0],
            robots: vec![RobotModel::DiffDrive, RobotModel::Holonomic],
            planners: vec![PlannerKind::PotentialGap, PlannerKind::Dwa],
        };
        let jobs = plan(&scenarios(), &sel).unwrap();
        // 4 scenarios (dense 0-1, office 0-1; sector 5 is out) x 2 fovs x 2 robots x 2 planners.
        assert_eq!(jobs.len(), 32);
        assert_eq!(jobs[0].title(), "dense 0, fov 60, diff-drive, potential-gap");
        assert_eq!(jobs[3].title(), "office 1, fov 60, diff-drive, potential-gap");
        assert_eq!(jobs[4].fov_deg, 360.0);
        assert_eq!(jobs[16].planner, PlannerKind::Dwa);
        assert_eq!(jobs[0].extra, vec![("note".to_owned(), "dense0".to_owned())]);
        assert_eq!(jobs[0].dir_name(), "potential-gap_diff-drive_fov60_dense_0");
        let names: std::collections::HashSet<String> = jobs.iter().map(Job::dir_name).collect();
        assert_eq!(names.len(), jobs.len(), "every run has its own directory");

        let only = Selection { families: vec!["sector".into(), "dense".into()], seeds: None, ..sel.clone() };
        let jobs = plan(&scenarios(), &only).unwrap();
        assert_eq!((jobs[0].family.as_str(), jobs[1].family.as_str()), ("sector", "dense"));
        let e = plan(&scenarios(), &Selection { families: vec!["campus".into()], ..sel.clone() }).unwrap_err();
        assert!(e.to_string().contains("dense, office, sector"), "{e}");
        let e = plan(&scenarios(), &Selection { seeds: Some(parse_seeds("9").unwrap()), ..sel }).unwrap_err();
        assert!(e.to_string().contains("no scenario"), "{e}");
    }

    #[test]
    fn dwa_is_selected_through_a_planner_setting() {
        assert!(PlannerKind::PotentialGap.planner_args().is_empty());
        assert_eq!(PlannerKind::Dwa.planner_args(), ["--set", "local_planner=\"dwa\""]);
    }

    #[test]
    fn a_result_for_another_run_is_an_error() {
        let job = plan(
            &scenarios(),
            &Selection {
                families: vec!["dense".into()],
                seeds: Some(parse_seeds("1").unwrap()),
                fovs: vec![90.0],
                robots: vec![RobotModel::Unicycle],
                planners: vec![PlannerKind::PotentialGap],
            },
        )
        .unwrap()
        .remove(0);
        let text = r#"{"outcome":"collision","error":null,"family":"dense","seed":1,"fov_deg":90.0,"robot":"unicycle",
            "sim_time_s":12.5,"wall_time_s":0.5,"path_length_m":3.0,"min_clearance_m":0.0,"extra_field":1}"#;
        let row = RunRow::from_result(job.clone(), "r".into(), parse_result(text).unwrap());
        assert_eq!((row.outcome, row.sim_time_s, row.planner.is_none()), (Outcome::Collision, Some(12.5), true));
        let other = text.replace("\"seed\":1", "\"seed\":2");
        let row = RunRow::from_result(job, "r".into(), parse_result(&other).unwrap());
        assert_eq!(row.outcome, Outcome::Error);
        assert!(row.error.unwrap().contains("dense 2"));
        assert!(parse_result("{").is_err());
    }
}
