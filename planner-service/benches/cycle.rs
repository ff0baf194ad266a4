//! Speed of the Potential Gap planner core on scans ray-cast from the benchmark worlds.
//!
//! `cargo bench -p planner-service --bench cycle` prints, before criterion's statistics, the
//! median, 99th percentile and maximum of a full cycle and of one trajectory (synthesis,
//! perception-space collision check and scoring), each timed individually.

#[path = "../tests/common/world_scans.rs"]
mod world_scans;

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group};
use planner_service::fixed::FixedVec;
use planner_service::geometry::V2;
use planner_service::pg::field::{GapField, integrate};
use planner_service::pg::score::score;
use planner_service::pg::{PgConfig, PlanInput, Planner};
use world_scans::{BENCH_WORLDS, Situation, situations};

fn input(c: &Situation) -> PlanInput<'_> {
    PlanInput { scan: Some(&c.scan), pose: c.pose, local_goal: c.local_goal, velocity: Default::default(), path: &[] }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Times every cycle and every trajectory individually over all situations, several rounds.
fn percentiles(label: &str, cases: &[Situation]) {
    let cfg = PgConfig::default();
    let mut planner = Planner::new(cfg.clone());
    let mut cycles = Vec::new();
    let mut trajectories = Vec::new();
    let mut out = FixedVec::with_capacity(cfg.trajectory.max_poses);
    let mut gaps = 0usize;
    for _round in 0..10 {
        for c in cases {
            let t = Instant::now();
            black_box(planner.plan(&input(c)));
            cycles.push(t.elapsed().as_secs_f64() * 1e6);
            let goal = c.pose.inverse().apply(c.local_goal);
            for g in planner.gaps() {
                gaps += 1;
                let t = Instant::now();
                let f = GapField::new(g, cfg.trajectory.sigma);
                integrate(&f, V2::zeros(), &cfg.trajectory, &mut out);
                black_box(score(&out, planner.egocircle(), goal, &cfg));
                trajectories.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    cycles.sort_by(f64::total_cmp);
    trajectories.sort_by(f64::total_cmp);
    eprintln!(
        "{label}: full cycle p50 {:.1} us, p99 {:.1} us, max {:.1} us ({} cycles); one trajectory p50 {:.2} us, p99 {:.2} us ({} trajectories, {:.1} per cycle)",
        percentile(&cycles, 0.5),
        percentile(&cycles, 0.99),
        cycles[cycles.len() - 1],
        cycles.len(),
        percentile(&trajectories, 0.5),
        percentile(&trajectories, 0.99),
        trajectories.len(),
        gaps as f64 / cycles.len() as f64
    );
}

fn bench(c: &mut Criterion) {
    for (label, fov) in [("360deg_3840beams", 360.0), ("60deg_640beams", 60.0)] {
        let cases = situations(BENCH_WORLDS, fov, 20);
        percentiles(label, &cases);
        let mut planner = Planner::new(PgConfig::default());
        let mut i = 0;
        c.bench_function(&format!("cycle/{label}"), |b| {
            b.iter(|| {
                i = (i + 1) % cases.len();
                black_box(planner.plan(&input(&cases[i])).command)
            })
        });
        let cfg = PgConfig::default();
        let mut out = FixedVec::with_capacity(cfg.trajectory.max_poses);
        let mut planner = Planner::new(cfg.clone());
        c.bench_function(&format!("trajectory/{label}"), |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                let mut done = 0;
                let mut k = 0;
                while done < iters {
                    k = (k + 1) % cases.len();
                    planner.plan(&input(&cases[k]));
                    let goal = cases[k].pose.inverse().apply(cases[k].local_goal);
                    for g in planner.gaps() {
                        if done == iters {
                            break;
                        }
                        let t = Instant::now();
                        let f = GapField::new(g, cfg.trajectory.sigma);
                        integrate(&f, V2::zeros(), &cfg.trajectory, &mut out);
                        black_box(score(&out, planner.egocircle(), goal, &cfg));
                        total += t.elapsed();
                        done += 1;
                    }
                }
                total
            })
        });
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
