//! The bench's text outputs: `runs.csv` (one row per run), `summary.json` and `report.md`.

use std::fmt::Write as _;

use super::plot::Plot;
use super::summary::{Counts, DEFINITIONS, Groups, Summary};
use super::{RunRow, fov_key};
use crate::error::SimError;
use crate::report::Outcome;

/// The fixed columns of `runs.csv`, before the scenario's extra columns.
pub const RUN_COLUMNS: [&str; 17] = [
    "family",
    "seed",
    "fov",
    "robot",
    "planner",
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

const TABLE_HEAD: &str = "| runs | success | collision | abort | timeout | error | success % | time to goal s | sim s | realtime factor | cycle p50 µs | cycle p99 µs | cycle max µs | allocs/cycle max |";

fn counts_cells(c: &Counts) -> String {
    format!(
        "| {} | {} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {} | {} | {} | {} |",
        c.runs,
        c.success,
        c.collision,
        c.abort,
        c.timeout,
        c.error,
        pct(c.success_rate),
        c.time_to_goal_s_mean.map_or_else(|| "–".to_owned(), |t| format!("{t:.1}")),
        c.sim_s,
        c.realtime_factor.map_or_else(|| "–".to_owned(), |f| format!("{f:.1}")),
        num(c.planner_cycle_us_p50),
        num(c.planner_cycle_us_p99),
        num(c.planner_cycle_us_max),
        num(c.planner_allocs_per_cycle_max),
    )
}

fn counts_table(out: &mut String, key: &str, groups: &Groups<Counts>) {
    let _ = writeln!(out, "| {key} {TABLE_HEAD}");
    let _ = writeln!(out, "|---{}", "|---:".repeat(14) + "|");
    for (k, c) in &groups.0 {
        let _ = writeln!(out, "| {} {}", cell(k), counts_cells(c));
    }
    out.push('\n');
}

/// `report.md`: the tables (overall, per planner, per family, per field of view, per robot), the
/// charts, and every run that did not succeed with its picture and kept log.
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
    let _ = writeln!(out, "{}", "|---:".repeat(14) + "|");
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
        assert_eq!(md.matches("\n### ").count() - plots.len(), 4, "{md}");
        assert!(md.contains("office 0, fov 60, unicycle, potential-gap: collision"), "{md}");
        assert!(md.contains("![office 0, fov 60, unicycle, potential-gap](runs/b/run.svg)"));
        assert!(md.contains("`runs/b/run.pgaplog`"));
        assert!(md.contains("Error: `child failed`"));
        // Overall row: 6 runs, 2 successes of 5 executed.
        assert!(md.contains("| 6 | 2 | 1 | 1 | 1 | 1 | 40.0 |"), "{md}");
    }
}
