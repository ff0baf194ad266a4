//! Benchmarks of many runs (`sim-feeder bench`): which runs to make, what each one gave, and the
//! bench's outputs rendered as strings (the binary runs the processes and writes the files).
//!
//! - this module: the selection (families, seeds, fields of view, robots, planners, planner
//!   variants), the paper's experiment matrix, one [`Job`] per run and the [`RunRow`] it
//!   produced;
//! - [`summary`]: counts and merged compute-time figures, overall and per group;
//! - [`render`]: `runs.csv`, `summary.json`, `report.md`;
//! - [`plot`]: the outcome-share bar charts (SVG);
//! - [`shard`]: slices of a campaign (`--shard K/N`) and their merge.

use std::ops::RangeInclusive;

use serde::{Deserialize, Serialize};

use crate::config::RobotModel;
use crate::error::SimError;
use crate::report::Outcome;
use crate::scenario::Scenario;
use crate::stats::PlannerFigures;

pub mod plot;
pub mod render;
pub mod shard;
pub mod summary;

/// Fields of view of the paper's experiments \[deg\].
pub const PAPER_FOVS: [f64; 7] = [60.0, 90.0, 120.0, 180.0, 240.0, 300.0, 360.0];
/// Robot models of the paper's experiments, in its order.
pub const PAPER_ROBOTS: [RobotModel; 3] = [RobotModel::Holonomic, RobotModel::Unicycle, RobotModel::DiffDrive];
/// Every robot model, in report order.
pub const ROBOT_ORDER: [RobotModel; 3] = PAPER_ROBOTS;

/// The local planner a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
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

    /// planner-service `KEY=VALUE` overrides selecting this planner. Potential Gap is the
    /// default and gets none, so a bench run is the same command as a plain `sim-feeder run`.
    pub fn planner_sets(self) -> Vec<String> {
        match self {
            PlannerKind::PotentialGap => Vec::new(),
            PlannerKind::Dwa => vec![format!("local_planner=\"{}\"", self.name())],
        }
    }
}

/// Name of the variant a bench runs when none is given: the planner's configuration as it is.
pub const DEFAULT_VARIANT: &str = "default";

/// A planner configuration under test: a name and planner-service `--set KEY=VALUE` overrides
/// (the same mechanism as `sim-feeder run --planner-set KEY=VALUE`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Variant {
    /// Name in results and run directories.
    pub name: String,
    /// `KEY=VALUE` overrides, in order.
    pub sets: Vec<String>,
}

impl Variant {
    /// The implicit variant: no overrides.
    pub fn baseline() -> Self {
        Self { name: DEFAULT_VARIANT.to_owned(), sets: Vec::new() }
    }

    /// planner-service arguments of the variant: `--set KEY=VALUE` for each override.
    pub fn planner_args(&self) -> Vec<String> {
        self.sets.iter().flat_map(|s| ["--set".to_owned(), s.clone()]).collect()
    }
}

/// Parses `NAME` or `NAME:KEY=VALUE[,KEY=VALUE..]`. The name is 1 to 64 letters, digits, '-',
/// '_', '.', '+', not starting with '.' (it becomes part of directory names and CSV cells); a
/// comma inside brackets, braces or quotes belongs to the value (`footprint=[[0.1,0.2],...]`).
pub fn parse_variant(text: &str) -> Result<Variant, SimError> {
    let err = |m: String| SimError::Selection(format!("variant '{text}': {m}"));
    let (name, rest) = match text.split_once(':') {
        Some((n, r)) => (n.trim(), Some(r)),
        None => (text.trim(), None),
    };
    let name_ok = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | '+');
    if name.is_empty() || name.len() > 64 || name.starts_with('.') || !name.chars().all(name_ok) {
        return Err(err(format!(
            "the name '{name}' must be 1 to 64 letters, digits, '-', '_', '.', '+' (no commas, colons or path separators), not starting with '.'"
        )));
    }
    let mut sets = Vec::new();
    if let Some(rest) = rest.filter(|r| !r.trim().is_empty()) {
        for part in split_top_level(rest).map_err(err)? {
            let part = part.trim();
            match part.split_once('=') {
                Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
                    sets.push(format!("{}={}", k.trim(), v.trim()))
                }
                _ => return Err(err(format!("'{part}' is not KEY=VALUE"))),
            }
        }
    }
    Ok(Variant { name: name.to_owned(), sets })
}

/// Splits at the commas outside brackets, braces and double quotes.
fn split_top_level(text: &str) -> Result<Vec<&str>, String> {
    let (mut depth, mut quoted, mut escaped, mut start) = (0i32, false, false, 0);
    let mut parts = Vec::new();
    for (i, c) in text.char_indices() {
        if quoted {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => quoted = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => quoted = true,
            '[' | '{' => depth += 1,
            ']' | '}' => depth -= 1,
            ',' if depth == 0 => {
                parts.push(&text[start..i]);
                start = i + 1;
            }
            _ => {}
        }
        if depth < 0 {
            return Err("unbalanced brackets".into());
        }
    }
    if quoted || depth != 0 {
        return Err("unbalanced brackets or quotes".into());
    }
    parts.push(&text[start..]);
    Ok(parts)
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

/// Parses one field of view \[deg\], 60..=360 (the simulator's range).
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

/// What a bench runs: every combination of the selected scenarios, fields of view, robots,
/// planners and planner variants.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Families to run, in this order; empty: every family of the file, in file order.
    pub families: Vec<String>,
    /// Seeds to run; `None`: every seed of the file.
    pub seeds: Option<SeedSet>,
    /// Fields of view \[deg\].
    pub fovs: Vec<f64>,
    /// Robot models.
    pub robots: Vec<RobotModel>,
    /// Local planners.
    pub planners: Vec<PlannerKind>,
    /// Planner variants, each run on the same scenarios; empty: the [`Variant::baseline`].
    pub variants: Vec<Variant>,
}

/// One run of a bench.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Job {
    /// Scenario family.
    pub family: String,
    /// Scenario seed.
    pub seed: u64,
    /// Lidar field of view \[deg\].
    pub fov_deg: f64,
    /// Robot model.
    pub robot: RobotModel,
    /// Local planner.
    pub planner: PlannerKind,
    /// Planner variant.
    pub variant: Variant,
    /// The scenario's extra columns (header, value), in file order.
    pub extra: Vec<(String, String)>,
}

impl Job {
    /// The run's directory name: `potential-gap_diff-drive_fov360_dense_3`, prefixed by the
    /// variant's name and '_' unless it is the default variant (characters other than letters,
    /// digits, '-', '.' in the family become '_').
    pub fn dir_name(&self) -> String {
        let family: String = self
            .family
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '.' { c } else { '_' })
            .collect();
        let prefix =
            if self.variant.name == DEFAULT_VARIANT { String::new() } else { format!("{}_", self.variant.name) };
        format!(
            "{prefix}{}_{}_fov{}_{}_{}",
            self.planner.name(),
            self.robot.name(),
            fov_key(self.fov_deg),
            family,
            self.seed
        )
    }

    /// One line naming the run: `dense 3, fov 60, diff-drive, potential-gap`, with `, variant
    /// NAME` for a variant other than the default.
    pub fn title(&self) -> String {
        let mut t = format!(
            "{} {}, fov {}, {}, {}",
            self.family,
            self.seed,
            fov_key(self.fov_deg),
            self.robot.name(),
            self.planner.name()
        );
        if self.variant.name != DEFAULT_VARIANT {
            t.push_str(", variant ");
            t.push_str(&self.variant.name);
        }
        t
    }
}

/// The variants of `sel` (the baseline when none); two variants of one name are an error.
fn variants(sel: &Selection) -> Result<Vec<Variant>, SimError> {
    if sel.variants.is_empty() {
        return Ok(vec![Variant::baseline()]);
    }
    for (i, v) in sel.variants.iter().enumerate() {
        if sel.variants[..i].iter().any(|w| w.name == v.name) {
            return Err(SimError::Selection(format!("variant '{}' is given twice", v.name)));
        }
    }
    Ok(sel.variants.clone())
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
/// scenario in file order (families in the order given, if given), each once per variant.
pub fn plan(scenarios: &[Scenario], sel: &Selection) -> Result<Vec<Job>, SimError> {
    let (fovs, robots, planners) = normalise(sel);
    let variants = variants(sel)?;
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
    let mut jobs = Vec::with_capacity(chosen.len() * fovs.len() * robots.len() * planners.len() * variants.len());
    // Variants innermost: a scenario's runs of every variant are next to each other, so an
    // interrupted bench has compared the variants on the same scenarios.
    for &planner in &planners {
        for &robot in &robots {
            for &fov_deg in &fovs {
                for s in &chosen {
                    for variant in &variants {
                        jobs.push(Job {
                            family: s.family.clone(),
                            seed: s.seed,
                            fov_deg,
                            robot,
                            planner,
                            variant: variant.clone(),
                            extra: s.extra.clone(),
                        });
                    }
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
    /// Field of view \[deg\].
    pub fov_deg: f64,
    /// Robot model name.
    pub robot: String,
    /// Simulated duration \[s\].
    pub sim_time_s: f64,
    /// Wall time of the simulation loop \[s\].
    pub wall_time_s: f64,
    /// Distance driven \[m\].
    pub path_length_m: f64,
    /// Smallest clearance \[m\].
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The run.
    pub job: Job,
    /// Its directory, relative to the bench's output directory.
    pub run_dir: String,
    /// How it ended; `Error` also when it could not be executed or left no usable result.
    pub outcome: Outcome,
    /// What went wrong, for `Error`.
    pub error: Option<String>,
    /// Simulated duration \[s\] (absent without a result).
    pub sim_time_s: Option<f64>,
    /// Wall time of the simulation loop \[s\].
    pub wall_time_s: Option<f64>,
    /// Distance driven \[m\].
    pub path_len_m: Option<f64>,
    /// Smallest clearance \[m\].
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
            variants: vec![],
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
    fn variants_parse_with_their_overrides_and_bad_names_are_refused() {
        let v = parse_variant("nodirect:planner.gaps.direct_goal=false, planner.control.guard_horizon = 0").unwrap();
        assert_eq!(v.name, "nodirect");
        assert_eq!(v.sets, ["planner.gaps.direct_goal=false", "planner.control.guard_horizon=0"]);
        assert_eq!(
            v.planner_args(),
            ["--set", "planner.gaps.direct_goal=false", "--set", "planner.control.guard_horizon=0"]
        );
        // Commas inside a TOML array or string stay in the value.
        let v = parse_variant(r#"fp:a.b=[[0.1,0.2],[0.3,0.4]],c="x,y""#).unwrap();
        assert_eq!(v.sets, ["a.b=[[0.1,0.2],[0.3,0.4]]", r#"c="x,y""#]);
        assert_eq!(parse_variant("plain").unwrap(), Variant { name: "plain".into(), sets: vec![] });
        assert_eq!(parse_variant("plain:").unwrap().sets, Vec::<String>::new());
        for bad in ["", ":a=1", "a/b:x=1", "a,b:x=1", "..:x=1", ".hidden", "a b", "v:x", "v:=1", "v:x=", "v:a=[1,2"] {
            let e = parse_variant(bad).unwrap_err().to_string();
            assert!(e.contains("variant"), "{bad}: {e}");
        }
        assert!(parse_variant(&"x".repeat(65)).is_err());
        // ':' separates the name, so a name cannot hold one; a value can.
        assert_eq!(parse_variant("t:a.b=\"1:2\"").unwrap().sets, ["a.b=\"1:2\""]);
    }

    #[test]
    fn every_variant_runs_the_same_scenarios_in_its_own_directories() {
        let base = Selection {
            families: vec!["dense".into()],
            seeds: Some(parse_seeds("0-1").unwrap()),
            fovs: vec![60.0],
            robots: vec![RobotModel::DiffDrive],
            planners: vec![PlannerKind::PotentialGap],
            variants: vec![Variant::baseline(), parse_variant("nodirect:planner.gaps.direct_goal=false").unwrap()],
        };
        let jobs = plan(&scenarios(), &base).unwrap();
        assert_eq!(jobs.len(), 4);
        // Each scenario once per variant, side by side.
        assert_eq!((jobs[0].variant.name.as_str(), jobs[1].variant.name.as_str()), ("default", "nodirect"));
        assert_eq!((jobs[0].seed, jobs[2].seed), (jobs[1].seed, jobs[3].seed), "the same seeds");
        assert_eq!(jobs[0].dir_name(), "potential-gap_diff-drive_fov60_dense_0");
        assert_eq!(jobs[1].dir_name(), "nodirect_potential-gap_diff-drive_fov60_dense_0");
        assert_eq!(jobs[1].title(), "dense 0, fov 60, diff-drive, potential-gap, variant nodirect");
        assert!(jobs[0].variant.planner_args().is_empty());
        assert_eq!(jobs[1].variant.planner_args(), ["--set", "planner.gaps.direct_goal=false"]);
        // No variant: the baseline alone.
        let one = plan(&scenarios(), &Selection { variants: vec![], ..base.clone() }).unwrap();
        assert_eq!(one.len(), 2);
        assert_eq!(one[0].variant, Variant::baseline());
        let twice = Selection { variants: vec![Variant::baseline(), Variant::baseline()], ..base };
        assert!(plan(&scenarios(), &twice).unwrap_err().to_string().contains("twice"));
    }

    #[test]
    fn dwa_is_selected_through_a_planner_setting() {
        assert!(PlannerKind::PotentialGap.planner_sets().is_empty());
        assert_eq!(PlannerKind::Dwa.planner_sets(), ["local_planner=\"dwa\""]);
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
                variants: vec![],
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
