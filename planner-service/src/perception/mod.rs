//! Perception shared by both local planners: the egocircle (storage, scan ingest) and the
//! perception-space collision check.

mod collision;
mod egocircle;
mod ingest;

pub use egocircle::Egocircle;
pub use ingest::ScanStats;

#[cfg(test)]
pub(crate) mod test_scans {
    /// A 360-degree scan with `beams` beams from the base origin, ranges from `f(angle)`.
    pub(crate) fn full_scan(beams: usize, range_max: f32, f: impl Fn(f64) -> f32) -> interfaces::msg::LaserScan {
        let mut s = interfaces::msg::LaserScan {
            stamp_ns: 1,
            angle_min: -core::f32::consts::PI,
            angle_increment: core::f32::consts::TAU / beams as f32,
            range_min: 0.05,
            range_max,
            beam_count: beams as u32,
            ..interfaces::msg::LaserScan::EMPTY
        };
        for i in 0..beams {
            let a = s.angle_min as f64 + i as f64 * s.angle_increment as f64;
            s.ranges[i] = f(a);
        }
        s
    }
}
