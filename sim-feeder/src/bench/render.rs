//! The bench's text outputs: `runs.csv` (one row per run), `summary.json` and `report.md`.

use std::fmt::Write as _;

use super::plot::Plot;
use super::summary::{Counts, DEFINITIONS, Groups, Summary};
use super::{RunRow, fov_key};
use crate::error::SimError;
use crate::report::Outcome;

/// The fixed columns of `runs.csv`, before the scenario's extra columns.
pub const RUN_COLUMNS: [&str; 22] = [
    "family",
    "seed",
    "fov",
    "robot",
    "planner",
    "variant",
    "outcome",
    "sim_time_s",
    "wall_time_s",
    "path_len_m",
    "min_clearance_m",
    "planner_cycle_us_p50",
    "planner_cycle_us_p99",
    "planner_cycle_us_max",
    "planner_cycles",
    "planner_allocs_per_cycle_max",
    "planner_heap_allocs_after_warmup",
    "trajectories_evaluated_mean",
    "cycles_gap",
    "cycles_direct",
    "cycles_kept",
    "cycles_none",
];
/// The columns after the extra ones.
pub const TRAILING_COLUMNS: [&str; 3] = ["run_dir", "log", "error"];

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

fn fixed(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(String::new, |v| format!("{v:.decimals$}"))
}

/// `runs.csv`: one row per run in `rows`' order. The scenarios' extra columns follow the fixed
/// ones, in first-seen order; an extra column named like a fixed one gets the prefix `scenario_`.
pub fn runs_csv(rows: &[RunRow]) -> Result<String, SimError> {
    let mut extra: Vec<&str> = Vec::new();
    for r in rows {
        for (k, _) in &r.job.extra {
            if !extra.contains(&k.as_str()) {
                extra.push(k);
            }
        }
    }
    let fixed_names = |k: &str| RUN_COLUMNS.contains(&k) || TRAILING_COLUMNS.contains(&k);
    let mut header: Vec<String> = RUN_COLUMNS.iter().map(|s| (*s).to_owned()).collect();
    header.extend(extra.iter().map(|k| if fixed_names(k) { format!("scenario_{k}") } else { (*k).to_owned() }));
    header.extend(TRAILING_COLUMNS.iter().map(|s| (*s).to_owned()));
    let err = |e: csv::Error| SimError::Selection(format!("runs.csv: {e}"));
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(&header).map_err(err)?;
    for r in rows {
        let p = r.planner.as_ref();
        let mut rec = vec![
            r.job.family.clone(),
            r.job.seed.to_string(),
            fov_key(r.job.fov_deg),
            r.job.robot.name().to_owned(),
            r.job.planner.name().to_owned(),
            r.job.variant.name.clone(),
            r.outcome.name().to_owned(),
            fixed(r.sim_time_s, 2),
            fixed(r.wall_time_s, 3),
            fixed(r.path_len_m, 3),
            fixed(r.min_clearance_m, 4),
            opt(p.and_then(|p| p.cycle_us_p50)),
            opt(p.and_then(|p| p.cycle_us_p99)),
            opt(p.and_then(|p| p.cycle_us_max)),
            opt(p.map(|p| p.cycles)),
            opt(p.and_then(|p| p.cycle_heap_allocs_max)),
            opt(p.and_then(|p| p.heap_allocs_after_warmup)),
            fixed(p.and_then(|p| p.trajectories_evaluated_mean), 2),
            opt(p.map(|p| p.candidates.gap)),
            opt(p.map(|p| p.candidates.direct)),
            opt(p.map(|p| p.candidates.kept)),
            opt(p.map(|p| p.candidates.none)),
        ];
        for k in &extra {
            rec.push(r.job.extra.iter().find(|(h, _)| h == k).map(|(_, v)| v.clone()).unwrap_or_default());
        }
        rec.push(r.run_dir.clone());
        rec.push(r.log.clone().unwrap_or_default());
        rec.push(r.error.clone().unwrap_or_default());
        w.write_record(&rec).map_err(err)?;
    }
    let bytes = w.into_inner().map_err(|e| SimError::Selection(format!("runs.csv: {e}")))?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// `summary.json`.
pub fn summary_json(s: &Summary) -> String {
    serde_json::to_string_pretty(s).unwrap_or_else(|e| format!("{{\"error\":{:?}}}", e.to_string()))
}

/// What the report shows besides the summary.
#[derive(Debug, Clone, Copy)]
pub struct ReportInput<'a> {
    /// The aggregated figures.
    pub summary: &'a Summary,
    /// Every run that ended, in plan order.
    pub rows: &'a [RunRow],
    /// The charts (written next to the report).
    pub plots: &'a [Plot],
    /// The bench's command line.
    pub command: &'a str,
}

fn cell(t: &str) -> String {
    t.replace('|', "\\|")
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_owned(), |v| format!("{:.1}", 100.0 * v))
}

fn num<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or_else(|| "–".to_owned(), |v| v.to_string())
}

/// A 95 % interval in percent: `93.1–99.4`.
fn interval(v: Option<[f64; 2]>) -> String {
    v.map_or_else(|| "–".to_owned(), |[l, h]| format!("{:.1}–{:.1}", 100.0 * l, 100.0 * h))
}

/// A rate with its interval: `97.5 [93.1–99.4]`.
fn rate_ci(rate: Option<f64>, ci: Option<[f64; 2]>) -> String {
    match rate {
        Some(_) => format!("{} [{}]", pct(rate), interval(ci)),
        None => "–".to_owned(),
    }
}

const TABLE_COLUMNS: usize = 23;
const TABLE_HEAD: &str = "| runs | success | collision | abort | timeout | off goal | error | success % | success 95 % CI | collision % | collision 95 % CI | time to goal s | sim s | realtime factor | cycle p50 µs | cycle p99 µs | cycle max µs | allocs/cycle max | cycles gap % | direct % | kept % | none % | on direct-goal trajectory % |";

fn counts_cells(c: &Counts) -> String {
    let sh = &c.candidate_shares;
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
        c.runs,
        c.success,
        c.collision,
        c.abort,
        c.timeout,
        c.off_goal,
        c.error,
        pct(c.success_rate),
        interval(c.success_ci95),
        pct(c.collision_rate),
        interval(c.collision_ci95),
        c.time_to_goal_s_mean.map_or_else(|| "–".to_owned(), |t| format!("{t:.1}")),
        c.sim_s,
        c.realtime_factor.map_or_else(|| "–".to_owned(), |f| format!("{f:.1}")),
        num(c.planner_cycle_us_p50),
        num(c.planner_cycle_us_p99),
        num(c.planner_cycle_us_max),
        num(c.planner_allocs_per_cycle_max),
        pct(sh.gap),
        pct(sh.direct),
        pct(sh.kept),
        pct(sh.none),
        pct(sh.on_direct_trajectory),
    )
}

fn counts_table(out: &mut String, key: &str, groups: &Groups<Counts>) {
    let _ = writeln!(out, "| {key} {TABLE_HEAD}");
    let _ = writeln!(out, "|---{}", "|---:".repeat(TABLE_COLUMNS) + "|");
    for (k, c) in &groups.0 {
        let _ = writeln!(out, "| {} {}", cell(k), counts_cells(c));
    }
    out.push('\n');
}

/// Per variant: one row each, then a table per variant by field of view, and the variants side
/// by side when there are several.
fn variant_tables(out: &mut String, s: &Summary) {
    let _ = writeln!(out, "## Per variant\n");
    counts_table(out, "variant", &s.per_variant);
    for (name, per_fov) in &s.per_variant_fov.0 {
        let sets = s.variants.get(name).map_or_else(String::new, |v| v.join(", "));
        let what =
            if sets.is_empty() { "the planner's configuration as it is".to_owned() } else { format!("`{sets}`") };
        let _ = writeln!(out, "### Variant {}: {}\n", cell(name), cell(&what));
        counts_table(out, "fov", per_fov);
    }
    if s.per_variant.0.len() > 1 {
        let _ =
            writeln!(out, "Variants side by side per field of view (success and collision %, 95 % Wilson interval):\n");
        let _ = write!(out, "| fov |");
        for (name, _) in &s.per_variant.0 {
            let _ = write!(out, " {} success % | {} collision % | runs |", cell(name), cell(name));
        }
        let _ = writeln!(out, "\n|---:|{}", "---:|".repeat(3 * s.per_variant.0.len()));
        for (fov, _) in &s.per_fov.0 {
            let _ = write!(out, "| {fov} |");
            for (name, _) in &s.per_variant.0 {
                match s.per_variant_fov.get(name).and_then(|g| g.get(fov)) {
                    Some(c) => {
                        let _ = write!(
                            out,
                            " {} | {} | {} |",
                            rate_ci(c.success_rate, c.success_ci95),
                            rate_ci(c.collision_rate, c.collision_ci95),
                            c.runs
                        );
                    }
                    None => out.push_str(" – | – | – |"),
                }
            }
            out.push('\n');
        }
        out.push('\n');
    }
}

/// The matrix of each configuration (planner/variant): rows robot, columns field of view, the
/// success and the collision rate with their 95 % Wilson intervals.
fn matrix_tables(out: &mut String, s: &Summary) {
    let _ = writeln!(out, "## Matrix: robot x field of view\n");
    let _ = writeln!(
        out,
        "Success and collision rate in % with the 95 % Wilson score interval, runs per cell in brackets.\n"
    );
    let fovs: Vec<&String> = s.per_fov.0.iter().map(|(k, _)| k).collect();
    for (config, robots) in &s.matrix.0 {
        for (what, success) in [("success", true), ("collision", false)] {
            let _ = writeln!(out, "### {} {what} %\n", cell(config));
            let _ = write!(out, "| robot |");
            for f in &fovs {
                let _ = write!(out, " {f}° |");
            }
            let _ = writeln!(out, "\n|---|{}", "---:|".repeat(fovs.len()));
            for (robot, per_fov) in &robots.0 {
                let _ = write!(out, "| {} |", cell(robot));
                for f in &fovs {
                    match per_fov.get(f) {
                        Some(c) => {
                            let v = if success {
                                rate_ci(c.success_rate, c.success_ci95)
                            } else {
                                rate_ci(c.collision_rate, c.collision_ci95)
                            };
                            let _ = write!(out, " {v} ({}) |", c.runs);
                        }
                        None => out.push_str(" – |"),
                    }
                }
                out.push('\n');
            }
            out.push('\n');
        }
    }
}

/// `report.md`: the tables (overall, per planner, per variant, the robot x field of view matrix,
/// per family, per field of view, per robot), the charts, and every run that did not succeed
/// with its picture and kept log.
pub fn report_md(input: &ReportInput<'_>) -> String {
    let s = input.summary;
    let o = &s.overall;
    let mut out = String::new();
    let _ = writeln!(out, "# Benchmark report\n");
    let _ = writeln!(out, "```\n{}\n```\n", input.command);
    let _ = writeln!(
        out,
        "{} runs{} with {} parallel jobs in {:.0} s of wall time: {} s simulated, realtime factor {} per run \
         (sum of simulated time / sum of the runs' wall time), {} for the whole bench \
         (simulated time / the bench's wall time).\n",
        o.runs,
        if s.interrupted {
            format!(" of {} planned (interrupted: {} not run)", s.planned, s.not_run)
        } else {
            String::new()
        },
        s.jobs,
        s.wall_s,
        format_args!("{:.0}", o.sim_s),
        o.realtime_factor.map_or_else(|| "–".to_owned(), |f| format!("{f:.1}")),
        s.bench_realtime_factor.map_or_else(|| "–".to_owned(), |f| format!("{f:.1}")),
    );
    let _ = writeln!(out, "Data: [runs.csv](runs.csv) (one row per run), [summary.json](summary.json).\n");

    let _ = writeln!(out, "## Overall\n");
    let _ = writeln!(out, "{TABLE_HEAD}");
    let _ = writeln!(out, "{}", "|---:".repeat(TABLE_COLUMNS) + "|");
    let _ = writeln!(out, "{}\n", counts_cells(o));
    let _ = writeln!(out, "## Per planner\n");
    counts_table(&mut out, "planner", &s.per_planner);
    let planners = s.planners();
    if planners.len() > 1 {
        let _ = writeln!(out, "Success % per field of view, side by side:\n");
        let _ = write!(out, "| fov |");
        for p in &planners {
            let _ = write!(out, " {} success % | {} collision | {} runs |", p.label(), p.label(), p.label());
        }
        let _ = writeln!(out, "\n|---:|{}", "---:|".repeat(3 * planners.len()));
        for (fov, _) in &s.per_fov.0 {
            let _ = write!(out, "| {fov} |");
            for p in &planners {
                match s.per_planner_fov.get(p.name()).and_then(|g| g.get(fov)) {
                    Some(c) => {
                        let _ = write!(out, " {} | {} | {} |", pct(c.success_rate), c.collision, c.runs);
                    }
                    None => out.push_str(" – | – | – |"),
                }
            }
            out.push('\n');
        }
        out.push('\n');
    }
    let _ = writeln!(out, "## Per planner and field of view\n");
    let flat = Groups(
        s.per_planner_fov
            .0
            .iter()
            .flat_map(|(p, g)| g.0.iter().map(move |(f, c)| (format!("{p} / {f}"), c.clone())))
            .collect(),
    );
    counts_table(&mut out, "planner / fov", &flat);
    variant_tables(&mut out, s);
    matrix_tables(&mut out, s);
    let _ = writeln!(out, "## Per family\n");
    counts_table(&mut out, "family", &s.per_family);
    let _ = writeln!(out, "## Per field of view\n");
    counts_table(&mut out, "fov", &s.per_fov);
    let _ = writeln!(out, "## Per robot model\n");
    counts_table(&mut out, "robot", &s.per_robot);

    let _ = writeln!(out, "## Plots\n");
    for p in input.plots {
        let _ = writeln!(out, "### {}\n\n![{}]({})\n", p.title, p.title, p.file);
    }

    let failed: Vec<&RunRow> = input.rows.iter().filter(|r| r.outcome != Outcome::Success).collect();
    let _ = writeln!(out, "## Failed runs\n");
    if failed.is_empty() {
        let _ = writeln!(out, "None: every run succeeded.\n");
    }
    for (i, r) in failed.iter().enumerate() {
        let _ = writeln!(out, "### {}. {}: {}\n", i + 1, r.job.title(), r.outcome.name());
        let mut facts = Vec::new();
        if let Some(t) = r.sim_time_s {
            facts.push(format!("{t:.1} s simulated"));
        }
        if let Some(p) = r.path_len_m {
            facts.push(format!("{p:.2} m driven"));
        }
        if let Some(c) = r.min_clearance_m {
            facts.push(format!("min clearance {c:.3} m"));
        }
        if !facts.is_empty() {
            let _ = writeln!(out, "{}.\n", facts.join(", "));
        }
        if let Some(e) = &r.error {
            let _ = writeln!(out, "Error: `{}`\n", e.replace('`', "'"));
        }
        if let Some(pic) = &r.picture {
            let _ = writeln!(out, "![{}]({pic})\n", r.job.title());
        }
        let _ = writeln!(out, "Run directory: [{}]({}/)", r.run_dir, r.run_dir);
        match &r.log {
            Some(l) => {
                let _ = writeln!(out, "; message log: `{l}` (`planner-service replay {l}`)\n");
            }
            None => out.push_str("; no message log kept\n\n"),
        }
    }

    let _ = writeln!(out, "## Definitions\n");
    for (k, v) in DEFINITIONS {
        let _ = writeln!(out, "- `{k}`: {v}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::plot::report_plots;
    use crate::bench::summary::BenchInfo;
    use crate::bench::summary::tests::rows;

    #[test]
    fn runs_csv_has_one_row_per_run_with_the_scenarios_columns() {
        let mut rows = rows();
        rows[0].job.extra.push(("outcome".into(), "clash".into()));
        rows[1].log = Some("runs/x/run.pgaplog".into());
        let text = runs_csv(&rows).unwrap();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = r.headers().unwrap().iter().map(str::to_owned).collect();
        assert_eq!(header[..RUN_COLUMNS.len()], RUN_COLUMNS.map(str::to_owned));
        assert_eq!(header[RUN_COLUMNS.len()..], ["note", "scenario_outcome", "run_dir", "log", "error"]);
        let records: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        assert_eq!(records.len(), rows.len());
        let col = |name: &str| header.iter().position(|h| h == name).unwrap();
        let first = &records[0];
        assert_eq!(&first[col("family")], "dense");
        assert_eq!(&first[col("fov")], "60");
        assert_eq!(&first[col("planner")], "potential-gap");
        assert_eq!(&first[col("variant")], "default");
        assert_eq!(&first[col("cycles_gap")], "0");
        assert_eq!(&first[col("outcome")], "success");
        assert_eq!(&first[col("sim_time_s")], "100.00");
        assert_eq!(&first[col("planner_cycle_us_p50")], "2000");
        assert_eq!(&first[col("note")], "dense0");
        assert_eq!(&first[col("scenario_outcome")], "clash");
        assert_eq!(&first[col("run_dir")], "potential-gap_unicycle_fov60_dense_0");
        assert_eq!(&records[1][col("log")], "runs/x/run.pgaplog");
        let error = &records[3];
        assert_eq!((&error[col("outcome")], &error[col("sim_time_s")]), ("error", ""));
        assert_eq!(&error[col("error")], "child failed");
    }

    #[test]
    fn the_report_has_every_table_plot_and_failed_run() {
        let mut rows = rows();
        rows[1].picture = Some("runs/b/run.svg".into());
        rows[1].log = Some("runs/b/run.pgaplog".into());
        let s = Summary::new(&rows, BenchInfo { wall_s: 8.0, planned: 6, interrupted: false, jobs: 2 });
        let plots = report_plots(&rows);
        let md = report_md(&ReportInput { summary: &s, rows: &rows, plots: &plots, command: "sim-feeder bench" });
        for h in [
            "## Overall",
            "## Per planner",
            "## Per family",
            "## Per field of view",
            "## Per robot model",
            "## Plots",
            "## Failed runs",
            "## Definitions",
        ] {
            assert!(md.contains(h), "{h} missing:\n{md}");
        }
        assert!(md.contains("| potential-gap / 360 |"), "{md}");
        assert!(md.contains("PG success %"), "side by side table:\n{md}");
        assert!(md.contains("(outcomes_fov_unicycle.svg)"));
        // 4 runs did not succeed: collision, error, timeout, abort.
        let failed = (1..=9).filter(|i| md.contains(&format!("\n### {i}. "))).count();
        assert_eq!(failed, 4, "{md}");
        assert!(md.contains("office 0, fov 60, unicycle, potential-gap: collision"), "{md}");
        assert!(md.contains("![office 0, fov 60, unicycle, potential-gap](runs/b/run.svg)"));
        assert!(md.contains("`runs/b/run.pgaplog`"));
        assert!(md.contains("Error: `child failed`"));
        // Overall row: 6 runs, 2 successes of 5 executed, with the Wilson intervals of 2 of 5
        // (11.8-76.9 %) and 1 of 5 collisions (3.6-62.4 %).
        assert!(md.contains("| 6 | 2 | 1 | 1 | 1 | 0 | 1 | 40.0 | 11.8–76.9 | 20.0 | 3.6–62.4 |"), "{md}");
        assert!(
            md.contains("## Per variant") && md.contains("### Variant default: the planner's configuration as it is")
        );
        // The matrix: rows robot, columns fov, for each configuration.
        assert!(md.contains("### potential-gap/default success %"), "{md}");
        assert!(md.contains("### dwa/default collision %"), "{md}");
        assert!(md.contains("| robot | 60° | 360° |"), "{md}");
        // PG unicycle at 60: dense 0 success, office 0 collision: 50 % [9.5–90.5] of 2.
        assert!(md.contains("| unicycle | 50.0 [9.5–90.5] (2) |"), "{md}");
    }
}
