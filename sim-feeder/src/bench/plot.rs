//! Outcome-share bar charts in the style of the paper's figures: one stacked bar per group
//! (success, collision, abort, timeout, off goal as shares of the executed runs) with the success
//! percentage above it, and one bar per configuration (planner, variant) within a group when
//! several ran.

use std::fmt::Write as _;

use super::summary::{Tally, by_family, by_fov, by_planner, by_robot, by_variant};
use super::{PlannerKind, RunRow};
use crate::report::Outcome;

/// The stacked segments, bottom to top, with their colours.
const SEGMENTS: [(Outcome, &str); 5] = [
    (Outcome::Success, "#2e7d32"),
    (Outcome::Collision, "#c62828"),
    (Outcome::Abort, "#ef6c00"),
    (Outcome::Timeout, "#78909c"),
    (Outcome::OffGoal, "#8e24aa"),
];

/// One bar: the runs of one configuration in one group.
#[derive(Debug, Clone)]
pub struct Bar {
    /// Label under the bar (the planner, the variant, or both), empty with a single one.
    pub label: String,
    /// The runs.
    pub tally: Tally,
}

/// Bars side by side under one label (a field of view, a robot model, a family).
#[derive(Debug, Clone)]
pub struct BarGroup {
    /// Label under the group.
    pub label: String,
    /// The bars.
    pub bars: Vec<Bar>,
}

/// A chart.
#[derive(Debug, Clone)]
pub struct Chart {
    /// Title line.
    pub title: String,
    /// The groups, left to right.
    pub groups: Vec<BarGroup>,
}

/// A chart ready to be written next to the report.
#[derive(Debug, Clone)]
pub struct Plot {
    /// File name (no directory).
    pub file: String,
    /// What it shows.
    pub title: String,
    /// SVG text.
    pub svg: String,
}

const BAR_W: f64 = 28.0;
const BAR_GAP: f64 = 4.0;
const GROUP_GAP: f64 = 26.0;
const LEFT: f64 = 48.0;
const TOP: f64 = 62.0;
const PLOT_H: f64 = 220.0;
const BOTTOM: f64 = 58.0;

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Renders `chart` as SVG.
pub fn outcome_chart_svg(chart: &Chart) -> String {
    let group_w = |g: &BarGroup| g.bars.len() as f64 * BAR_W + (g.bars.len().saturating_sub(1)) as f64 * BAR_GAP;
    let inner: f64 = chart.groups.iter().map(|g| group_w(g) + GROUP_GAP).sum();
    // Wide enough for the legend and the footnote whatever the number of bars.
    let width = (LEFT + inner + 16.0).max(480.0);
    let height = TOP + PLOT_H + BOTTOM;
    let base = TOP + PLOT_H;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.0} {height:.0}" font-family="sans-serif">"##
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="white"/>"##);
    let _ = writeln!(s, r##"<text x="{LEFT}" y="18" font-size="13">{}</text>"##, escape(&chart.title));
    let mut lx = LEFT;
    for (o, colour) in SEGMENTS {
        let _ = writeln!(s, r##"<rect x="{lx}" y="28" width="10" height="10" fill="{colour}"/>"##);
        let _ = writeln!(s, r##"<text x="{}" y="37" font-size="10">{}</text>"##, lx + 13.0, o.name());
        lx += 20.0 + 6.5 * o.name().len() as f64;
    }
    // Axis with 0, 25, 50, 75, 100 %.
    for k in 0..=4 {
        let y = base - PLOT_H * k as f64 / 4.0;
        let _ = writeln!(
            s,
            r##"<line x1="{LEFT}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd" stroke-width="1"/><text x="{}" y="{}" font-size="9" text-anchor="end">{}%</text>"##,
            width - 10.0,
            LEFT - 4.0,
            y + 3.0,
            25 * k
        );
    }
    let mut x = LEFT + GROUP_GAP / 2.0;
    for g in &chart.groups {
        let gw = group_w(g);
        for (i, bar) in g.bars.iter().enumerate() {
            let bx = x + i as f64 * (BAR_W + BAR_GAP);
            let executed: u64 = SEGMENTS.iter().map(|(o, _)| bar.tally.count(*o)).sum();
            if executed > 0 {
                let mut y = base;
                for (o, colour) in SEGMENTS {
                    let h = PLOT_H * bar.tally.count(o) as f64 / executed as f64;
                    if h > 0.0 {
                        y -= h;
                        let _ = writeln!(
                            s,
                            r##"<rect x="{bx:.1}" y="{y:.2}" width="{BAR_W}" height="{h:.2}" fill="{colour}"><title>{}: {} of {executed}</title></rect>"##,
                            o.name(),
                            bar.tally.count(o)
                        );
                    }
                }
                let pct = 100.0 * bar.tally.count(Outcome::Success) as f64 / executed as f64;
                let _ = writeln!(
                    s,
                    r##"<text x="{:.1}" y="{}" font-size="9" text-anchor="middle">{pct:.0}%</text>"##,
                    bx + BAR_W / 2.0,
                    TOP - 4.0
                );
            } else {
                let _ = writeln!(
                    s,
                    r##"<rect x="{bx:.1}" y="{TOP}" width="{BAR_W}" height="{PLOT_H}" fill="none" stroke="#bbb" stroke-dasharray="3 3"/>"##
                );
            }
            let errors = bar.tally.count(Outcome::Error);
            let n = if errors > 0 { format!("n={executed}+{errors}e") } else { format!("n={executed}") };
            let cx = bx + BAR_W / 2.0;
            if !bar.label.is_empty() {
                let _ = writeln!(
                    s,
                    r##"<text x="{cx:.1}" y="{}" font-size="9" text-anchor="middle">{}</text>"##,
                    base + 12.0,
                    escape(&bar.label)
                );
            }
            let _ = writeln!(
                s,
                r##"<text x="{cx:.1}" y="{}" font-size="7.5" fill="#555" text-anchor="middle">{n}</text>"##,
                base + 22.0
            );
        }
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{}" font-size="11" text-anchor="middle">{}</text>"##,
            x + gw / 2.0,
            base + 38.0,
            escape(&g.label)
        );
        x += gw + GROUP_GAP;
    }
    let _ = writeln!(
        s,
        r##"<text x="{LEFT}" y="{}" font-size="8" fill="#555">bars: shares of the executed runs; above: success share; n = runs (+ errors, not in the bars)</text>"##,
        height - 6.0
    );
    let _ = writeln!(s, "</svg>");
    s
}

/// A configuration of a bench: a planner and a variant, with its bar label.
struct Config {
    planner: PlannerKind,
    variant: String,
    label: String,
}

/// The configurations that ran, in report order, labelled by what tells them apart.
fn configurations(rows: &[RunRow]) -> Vec<Config> {
    let planners: Vec<PlannerKind> =
        by_planner(rows).iter().filter_map(|(k, _)| PlannerKind::ALL.into_iter().find(|p| p.name() == k)).collect();
    let variants: Vec<String> = by_variant(rows).into_iter().map(|(k, _)| k).collect();
    let mut configs = Vec::new();
    for &planner in &planners {
        for variant in &variants {
            if rows.iter().any(|r| r.job.planner == planner && r.job.variant.name == *variant) {
                let label = match (planners.len() > 1, variants.len() > 1) {
                    (true, true) => format!("{}/{variant}", planner.label()),
                    (false, true) => variant.clone(),
                    _ => planner.label().to_owned(),
                };
                configs.push(Config { planner, variant: variant.clone(), label });
            }
        }
    }
    configs
}

/// Groups `rows` into bars per configuration within the groups `groups` makes.
fn chart(title: String, groups: Vec<(String, Vec<&RunRow>)>, configs: &[Config]) -> Chart {
    let groups = groups
        .into_iter()
        .map(|(label, rs)| BarGroup {
            label,
            bars: configs
                .iter()
                .map(|c| {
                    let mut tally = Tally::default();
                    rs.iter()
                        .filter(|r| r.job.planner == c.planner && r.job.variant.name == c.variant)
                        .for_each(|r| tally.add(r));
                    Bar { label: if configs.len() > 1 { c.label.clone() } else { String::new() }, tally }
                })
                .collect(),
        })
        .collect();
    Chart { title, groups }
}

/// The report's charts: outcomes per field of view for each robot model, per robot model and
/// per family; with one bar per configuration (planner, variant) in each group when several ran.
pub fn report_plots(rows: &[RunRow]) -> Vec<Plot> {
    let configs = configurations(rows);
    let which = if configs.is_empty() {
        String::new()
    } else {
        format!(" ({})", configs.iter().map(|c| c.label.as_str()).collect::<Vec<_>>().join(" vs "))
    };
    let mut plots = Vec::new();
    for (robot, rs) in by_robot(rows) {
        let owned: Vec<RunRow> = rs.into_iter().cloned().collect();
        let groups = by_fov(&owned).into_iter().map(|(k, v)| (format!("{k}°"), v)).collect();
        let title = format!("Outcomes per field of view, {robot}{which}");
        let c = chart(title.clone(), groups, &configs);
        plots.push(Plot { file: format!("outcomes_fov_{robot}.svg"), title, svg: outcome_chart_svg(&c) });
    }
    let title = format!("Outcomes per robot model{which}");
    let c = chart(title.clone(), by_robot(rows), &configs);
    plots.push(Plot { file: "outcomes_robot.svg".into(), title, svg: outcome_chart_svg(&c) });
    let title = format!("Outcomes per scenario family{which}");
    let c = chart(title.clone(), by_family(rows), &configs);
    plots.push(Plot { file: "outcomes_family.svg".into(), title, svg: outcome_chart_svg(&c) });
    plots
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::summary::tests::rows;

    #[test]
    fn the_charts_stack_the_outcome_shares_with_the_success_share_on_top() {
        let plots = report_plots(&rows());
        let files: Vec<&str> = plots.iter().map(|p| p.file.as_str()).collect();
        assert_eq!(files, ["outcomes_fov_unicycle.svg", "outcomes_robot.svg", "outcomes_family.svg"]);
        let fov = &plots[0].svg;
        assert!(fov.starts_with("<svg") && fov.trim_end().ends_with("</svg>"));
        assert!(plots[0].title.contains("PG vs DWA"), "{}", plots[0].title);
        // 60°, PG: dense success, office collision: two half bars, 50 % success.
        assert!(fov.contains("success: 1 of 2") && fov.contains("collision: 1 of 2") && fov.contains(">50%<"), "{fov}");
        // 360°, PG: one success and one error (not in the bar): 100 %, n=1+1e.
        assert!(fov.contains(">100%<") && fov.contains("n=1+1e"), "{fov}");
        // 60°, DWA: one timeout; 360°, DWA: one abort.
        assert!(fov.contains("timeout: 1 of 1") && fov.contains("abort: 1 of 1"));
        assert!(fov.contains(">60°<") && fov.contains(">360°<") && fov.contains(">DWA<"));
        assert_eq!(fov.matches(">PG<").count(), 2);
        // Variants of one planner: a bar each, labelled by the variant.
        let mut two = rows();
        for r in &mut two[3..] {
            r.job.variant = crate::bench::parse_variant("nodirect:a=1").unwrap();
        }
        two.retain(|r| r.job.planner == PlannerKind::PotentialGap || r.job.variant.name == "nodirect");
        let fov = &report_plots(&two)[0];
        assert!(fov.title.contains("(PG/default vs PG/nodirect vs DWA/nodirect)"), "{}", fov.title);
        assert!(fov.svg.contains(">PG/nodirect<"), "{}", fov.svg);
        // A group without executed runs is drawn as an empty outline.
        let empty = outcome_chart_svg(&Chart {
            title: "t".into(),
            groups: vec![BarGroup {
                label: "x".into(),
                bars: vec![Bar { label: String::new(), tally: Tally::default() }],
            }],
        });
        assert!(empty.contains("stroke-dasharray") && empty.contains("n=0"));
    }
}
