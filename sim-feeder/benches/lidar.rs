//! Lidar scan cost on the benchmark worlds: `cargo bench -p sim-feeder --bench lidar`.
//!
//! The figure that matters is a 3840-beam, 360-degree scan on dense_0 (0.02 m cells), which must
//! take well under 1 ms; the 640-beam, 60-degree scan of the narrow-FoV experiments, and the plain
//! (unaccelerated) traversal for comparison, are measured too.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use interfaces::msg::Pose2D;
use sim_feeder::World;
use sim_feeder::config::LidarConfig;
use sim_feeder::lidar::Lidar;

fn world(name: &str) -> World {
    World::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../worlds").join(name)).expect("bundled world")
}

/// Poses along the dense benchmark's corridor, from the start side to the goal side.
fn poses() -> Vec<Pose2D> {
    (0..8).map(|i| Pose2D { x: -9.0 + 2.4 * i as f64, y: 6.2 - 1.3 * i as f64, yaw: 0.4 * i as f64 }).collect()
}

fn scans(c: &mut Criterion) {
    let dense = world("dense_0.yaml");
    let office = world("office_0.yaml");
    let poses = poses();
    let cases = [
        ("dense_0 3840 beams 360 deg", &dense, LidarConfig { fov_deg: 360.0, ..Default::default() }),
        ("dense_0 640 beams 60 deg", &dense, LidarConfig { fov_deg: 60.0, ..Default::default() }),
        ("office_0 3840 beams 360 deg", &office, LidarConfig { fov_deg: 360.0, ..Default::default() }),
    ];
    for (name, w, cfg) in cases {
        let mut lidar = Lidar::new(&cfg, 0).unwrap();
        let mut ranges = vec![0f32; lidar.beam_count()];
        let mut k = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                k = (k + 1) % poses.len();
                let p = if name.starts_with("office") { Pose2D { x: -2.34, y: 13.34, yaw: -0.785 } } else { poses[k] };
                lidar.scan(w, black_box(&p), &mut ranges);
                black_box(&ranges);
            })
        });
    }
    // The same 3840-beam scan with the plain cell-by-cell traversal.
    let beams: Vec<(f64, f64)> =
        (0..3840).map(|i| (-std::f64::consts::PI + i as f64 * std::f64::consts::TAU / 3840.0).sin_cos()).collect();
    let mut k = 0;
    c.bench_function("dense_0 3840 beams 360 deg plain traversal", |b| {
        b.iter(|| {
            k = (k + 1) % poses.len();
            let p = poses[k];
            let mut sum = 0.0f64;
            for &(s, co) in &beams {
                let r = dense.cast_plain(p.x, p.y, co, s, 5.0);
                if r.is_finite() {
                    sum += r;
                }
            }
            black_box(sum)
        })
    });
}

criterion_group!(benches, scans);
criterion_main!(benches);
