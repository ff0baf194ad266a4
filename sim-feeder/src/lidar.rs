//! The simulated planar lidar: exact ray casts into the [`World`], seeded Gaussian range noise
//! and beam dropout, REP-117 readings (+inf: no return within range, -inf: closer than the minimum range).
//!
//! Beam convention: centred on the sensor's forward axis, `angle_min = -fov / 2`, counter-clockwise
//! increments of `fov / (beams - 1)`; a full turn uses `2 pi / beams` so no direction repeats.

use interfaces::msg::{LaserScan, MAX_BEAMS, Pose2D};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Normal;

use crate::config::LidarConfig;
use crate::error::SimError;
use crate::world::{ScanScratch, World};

/// RNG stream of the lidar noise (independent of the other noise sources of a run).
const NOISE_STREAM: u64 = 1;
/// RNG stream of the beam dropout: its own, so turning dropout on leaves the range noise as it was.
const DROPOUT_STREAM: u64 = 2;

/// A lidar with its beam table and noise source.
#[derive(Debug, Clone)]
pub struct Lidar {
    angle_min: f64,
    increment: f64,
    range_min: f64,
    range_max: f64,
    mount: Pose2D,
    /// (cos, sin) of each beam's angle in the sensor frame.
    beams: Vec<(f64, f64)>,
    /// Scratch: beam directions in the world and ranges of the scan being cast.
    world_dirs: Vec<(f64, f64)>,
    hits: Vec<f64>,
    scratch: ScanScratch,
    noise: Option<Normal<f64>>,
    rng: ChaCha8Rng,
    dropout: f64,
    drop_rng: ChaCha8Rng,
}

impl Lidar {
    /// A lidar as configured, its noise seeded with `seed`.
    pub fn new(cfg: &LidarConfig, seed: u64) -> Result<Self, SimError> {
        let n = cfg.beam_count();
        if !(2..=MAX_BEAMS as u32).contains(&n) {
            return Err(SimError::Config(format!("lidar.beams = {n}: must be 2..={MAX_BEAMS}")));
        }
        let fov = cfg.fov_deg.to_radians();
        let full_turn = cfg.fov_deg >= 360.0;
        let increment = if full_turn { std::f64::consts::TAU / n as f64 } else { fov / (n - 1) as f64 };
        let angle_min = if full_turn { -std::f64::consts::PI } else { -0.5 * fov };
        let beams: Vec<(f64, f64)> =
            (0..n).map(|i| (angle_min + i as f64 * increment).sin_cos()).map(|(s, c)| (c, s)).collect();
        let noise = if cfg.noise_std > 0.0 {
            Some(Normal::new(0.0, cfg.noise_std).map_err(|e| SimError::Config(format!("lidar.noise_std: {e}")))?)
        } else {
            None
        };
        if !(cfg.dropout >= 0.0 && cfg.dropout < 1.0) {
            return Err(SimError::Config(format!("lidar.dropout = {}: must be within [0, 1)", cfg.dropout)));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(NOISE_STREAM);
        let mut drop_rng = ChaCha8Rng::seed_from_u64(seed);
        drop_rng.set_stream(DROPOUT_STREAM);
        Ok(Self {
            angle_min,
            increment,
            range_min: cfg.range_min,
            range_max: cfg.range_max,
            mount: Pose2D { x: cfg.mount_x, y: cfg.mount_y, yaw: cfg.mount_yaw },
            world_dirs: vec![(0.0, 0.0); beams.len()],
            hits: vec![0.0; beams.len()],
            scratch: ScanScratch::with_capacity(beams.len()),
            beams,
            noise,
            rng,
            dropout: cfg.dropout,
            drop_rng,
        })
    }

    /// Number of beams.
    pub fn beam_count(&self) -> usize {
        self.beams.len()
    }

    /// Angle of beam 0 in the sensor frame \[rad\].
    pub fn angle_min(&self) -> f64 {
        self.angle_min
    }

    /// Angle between consecutive beams \[rad\].
    pub fn angle_increment(&self) -> f64 {
        self.increment
    }

    /// World pose of the sensor when the base is at `base`.
    pub fn sensor_pose(&self, base: &Pose2D) -> Pose2D {
        let (s, c) = base.yaw.sin_cos();
        Pose2D {
            x: base.x + c * self.mount.x - s * self.mount.y,
            y: base.y + s * self.mount.x + c * self.mount.y,
            yaw: base.yaw + self.mount.yaw,
        }
    }

    /// Casts every beam from the base pose `base` and writes the ranges \[m\] to `ranges`
    /// (which must hold at least [`Lidar::beam_count`] entries). Allocation-free.
    pub fn scan(&mut self, world: &World, base: &Pose2D, ranges: &mut [f32]) {
        let sensor = self.sensor_pose(base);
        let (s, c) = sensor.yaw.sin_cos();
        for (&(bc, bs), d) in self.beams.iter().zip(self.world_dirs.iter_mut()) {
            // Beam direction in the world: the sensor's rotation applied to the table entry.
            *d = (c * bc - s * bs, s * bc + c * bs);
        }
        // Beam i points at sensor.yaw + angle_min + i * increment (the table's angle, rotated).
        world.cast_scan(
            sensor.x,
            sensor.y,
            sensor.yaw + self.angle_min,
            self.increment,
            &self.world_dirs,
            self.range_max,
            &mut self.scratch,
            &mut self.hits,
        );
        if self.noise.is_none() && self.dropout <= 0.0 {
            // An exact lidar: the general loop below without its random draws, which
            // vectorises (the benchmark's lidar; a scan is thousands of beams).
            let range_min = self.range_min;
            for (&hit, out) in self.hits.iter().zip(ranges.iter_mut()) {
                *out = reading(hit, range_min);
            }
            return;
        }
        for (&hit, out) in self.hits.iter().zip(ranges.iter_mut()) {
            let r = match &self.noise {
                Some(n) if !hit.is_infinite() => (hit + self.rng.sample(n)).clamp(0.0, self.range_max),
                _ => hit,
            };
            *out = reading(r, self.range_min);
            if self.dropout > 0.0 && self.drop_rng.random_bool(self.dropout) {
                *out = f32::NAN;
            }
        }
    }

    /// Fills a complete [`LaserScan`] message in place (header and ranges).
    pub fn fill(&mut self, world: &World, base: &Pose2D, stamp_ns: u64, seq: u64, out: &mut LaserScan) {
        out.stamp_ns = stamp_ns;
        out.seq = seq;
        out.mount_x = self.mount.x as f32;
        out.mount_y = self.mount.y as f32;
        out.mount_yaw = self.mount.yaw as f32;
        out.angle_min = self.angle_min as f32;
        out.angle_increment = self.increment as f32;
        out.range_min = self.range_min as f32;
        out.range_max = self.range_max as f32;
        out.beam_count = self.beams.len() as u32;
        let n = self.beams.len();
        self.scan(world, base, &mut out.ranges[..n]);
    }
}

/// The REP-117 reading of a cast distance \[m\]: +inf without a return, -inf closer than the
/// minimum range.
#[inline]
fn reading(hit: f64, range_min: f64) -> f32 {
    if hit.is_infinite() {
        f32::INFINITY
    } else if hit < range_min {
        f32::NEG_INFINITY
    } else {
        hit as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::map::{FREE, OCCUPIED, OccupancyMap};

    fn walled_room() -> World {
        // 4 m x 4 m room at 0.05 m with walls one cell thick at the border.
        let mut m = OccupancyMap::new(80, 80, 0.05, -2.0, -2.0, FREE);
        for i in 0..80 {
            for (x, y) in [(i, 0), (i, 79), (0, i), (79, i)] {
                m.set(x, y, OCCUPIED);
            }
        }
        World::from_map(m)
    }

    #[test]
    fn beams_follow_the_rep_117_convention() {
        let full = Lidar::new(&LidarConfig { beams: Some(4), ..Default::default() }, 0).unwrap();
        assert_eq!(full.angle_min(), -std::f64::consts::PI);
        assert!((full.angle_increment() - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        let narrow = Lidar::new(&LidarConfig { fov_deg: 60.0, ..Default::default() }, 0).unwrap();
        assert_eq!(narrow.beam_count(), 640);
        assert!((narrow.angle_min() + 30f64.to_radians()).abs() < 1e-15);
        let last = narrow.angle_min() + 639.0 * narrow.angle_increment();
        assert!((last - 30f64.to_radians()).abs() < 1e-12, "the last beam is at +fov/2");
    }

    #[test]
    fn a_centred_sensor_sees_the_walls_at_their_distance_and_the_mount_offset_counts() {
        let w = walled_room();
        let cfg = LidarConfig { beams: Some(4), range_max: 10.0, ..Default::default() };
        let mut l = Lidar::new(&cfg, 0).unwrap();
        let mut r = [0f32; 4];
        // Beams at -pi, -pi/2, 0, pi/2; the inner wall faces are 1.95 m away.
        l.scan(&w, &Pose2D::default(), &mut r);
        for v in r {
            assert!((v - 1.95).abs() < 1e-5, "{r:?}");
        }
        let mounted = LidarConfig { mount_x: 0.5, ..cfg };
        let mut l = Lidar::new(&mounted, 0).unwrap();
        l.scan(&w, &Pose2D { x: 0.0, y: 0.0, yaw: std::f64::consts::FRAC_PI_2 }, &mut r);
        // The sensor sits at (0, 0.5) looking along +y: forward (beam 2) is 1.45 m.
        assert!((r[2] - 1.45).abs() < 1e-5 && (r[0] - 2.45).abs() < 1e-5, "{r:?}");
    }

    #[test]
    fn out_of_range_reads_plus_infinity_and_too_close_reads_minus_infinity() {
        let w = walled_room();
        let mut far = Lidar::new(&LidarConfig { beams: Some(4), range_max: 1.0, ..Default::default() }, 0).unwrap();
        let mut r = [0f32; 4];
        far.scan(&w, &Pose2D::default(), &mut r);
        assert!(r.iter().all(|v| *v == f32::INFINITY), "{r:?}");
        let cfg = LidarConfig { beams: Some(4), range_min: 0.5, ..Default::default() };
        let mut near = Lidar::new(&cfg, 0).unwrap();
        near.scan(&w, &Pose2D { x: 1.7, y: 0.0, yaw: 0.0 }, &mut r);
        assert_eq!(r[2], f32::NEG_INFINITY, "{r:?}");
    }

    #[test]
    fn dropout_reads_nan_at_its_rate_seeded_and_leaves_the_noise_as_it_was() {
        let w = walled_room();
        let noisy = LidarConfig { noise_std: 0.01, ..Default::default() };
        let dropping = LidarConfig { dropout: 0.05, ..noisy.clone() };
        let (mut plain, mut a, mut b) =
            (Lidar::new(&noisy, 3).unwrap(), Lidar::new(&dropping, 3).unwrap(), Lidar::new(&dropping, 3).unwrap());
        let n = a.beam_count();
        let (mut rp, mut ra, mut rb) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        let mut dropped = 0;
        for _ in 0..10 {
            plain.scan(&w, &Pose2D::default(), &mut rp);
            a.scan(&w, &Pose2D::default(), &mut ra);
            b.scan(&w, &Pose2D::default(), &mut rb);
            assert_eq!(
                ra.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                rb.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
            for (d, p) in ra.iter().zip(&rp) {
                if d.is_nan() {
                    dropped += 1;
                } else {
                    assert_eq!(d, p, "a beam that is not dropped has its noisy range");
                }
            }
        }
        // 38 400 beams at 5 %: 1920 expected, standard deviation 43.
        assert!((1700..2150).contains(&dropped), "{dropped}");
        assert!(Lidar::new(&LidarConfig { dropout: 1.0, ..Default::default() }, 0).is_err());
    }

    #[test]
    fn noise_is_seeded_and_centred_on_the_true_range() {
        let w = walled_room();
        let cfg = LidarConfig { noise_std: 0.01, ..Default::default() };
        let (mut a, mut b, mut c) =
            (Lidar::new(&cfg, 7).unwrap(), Lidar::new(&cfg, 7).unwrap(), Lidar::new(&cfg, 8).unwrap());
        let n = a.beam_count();
        let (mut ra, mut rb, mut rc) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        let p = Pose2D::default();
        a.scan(&w, &p, &mut ra);
        b.scan(&w, &p, &mut rb);
        c.scan(&w, &p, &mut rc);
        assert_eq!(ra, rb, "same seed, same noise");
        assert_ne!(ra, rc);
        let mut exact = Lidar::new(&LidarConfig::default(), 0).unwrap();
        let mut re = vec![0f32; n];
        exact.scan(&w, &p, &mut re);
        let err: Vec<f64> = ra.iter().zip(&re).map(|(a, e)| (*a - *e) as f64).collect();
        let mean = err.iter().sum::<f64>() / n as f64;
        let std = (err.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 0.002 && (std - 0.01).abs() < 0.002, "mean {mean}, std {std}");
    }
}
