//! Revolutions to `LaserScan`s: measurements between two start flags binned into the configured
//! number of beams, converted to the planner's frame and stamped.
//!
//! - RPLIDAR angles run clockwise seen from above; REP-103 angles counter-clockwise, so a beam's
//!   angle is the negated device angle (a sensor mounted upside down keeps the device's sense:
//!   `inverted`). Beams cover [-pi, pi) in `beams` equal steps.
//! - A beam keeps the nearest valid measurement that falls into it (the conservative choice for
//!   collision avoidance); a beam whose measurements were all invalid is +inf, "no return".
//!   Measurements with distance 0, below `min_quality`, or outside [range_min, range_max] are
//!   not returns. A beam that no measurement fell into at all (more beams than measurements per
//!   turn) is not "free": it takes the nearer of its neighbours.
//! - `stamp_ns` is the time of the revolution's first measurement (the ROS convention for a
//!   scan's stamp); the revolution's last measurement time is reported with it.
//! - The partial revolution before the first start flag, and a revolution with fewer than
//!   `min_samples` measurements (a stream that broke up), are dropped and counted.

use interfaces::msg::{LaserScan, MAX_BEAMS};

use crate::protocol::FULL_TURN_Q6;
use crate::stream::Sample;

/// How revolutions become scans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanGeometry {
    /// Beams per scan (1..=MAX_BEAMS).
    pub beams: u32,
    /// \[m\]
    pub range_min: f32,
    /// \[m\]
    pub range_max: f32,
    /// Smallest quality that counts as a return.
    pub min_quality: u8,
    /// Mounted upside down: device angles are counter-clockwise on the robot.
    pub inverted: bool,
    /// Angle of the device's zero in the sensor frame \[rad\] (added after the sense conversion).
    pub angle_offset: f32,
    /// Sensor pose on the base: x \[m\], y \[m\], yaw \[rad\].
    pub mount: (f32, f32, f32),
    /// Fewest measurements of a usable revolution.
    pub min_samples: u32,
}

/// Beams without a measurement (NaN) take the nearer of their neighbours on the circle (+inf if
/// neither had one).
fn fill_holes(r: &mut [f32]) {
    let n = r.len();
    if n < 2 {
        r.iter_mut().filter(|x| x.is_nan()).for_each(|x| *x = f32::INFINITY);
        return;
    }
    let first = r[0];
    let mut prev = r[n - 1];
    for i in 0..n {
        let cur = r[i];
        if cur.is_nan() {
            let next = if i + 1 < n { r[i + 1] } else { first };
            // `min` ignores a NaN operand; both NaN stay NaN, then +inf.
            let m = prev.min(next);
            r[i] = if m.is_nan() { f32::INFINITY } else { m };
        }
        prev = cur;
    }
}

/// A finished revolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Revolution {
    /// Time of the first measurement \[ns\] (the scan's stamp).
    pub first_ns: u64,
    /// Time of the last measurement \[ns\].
    pub last_ns: u64,
    /// Measurements in the revolution.
    pub samples: u32,
    /// Beams with a return.
    pub returns: u32,
}

/// Counters of the assembler.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssemblerStats {
    /// Revolutions completed.
    pub revolutions: u64,
    /// Revolutions dropped (partial first one, too few measurements).
    pub dropped: u64,
}

/// Accumulates measurements into revolutions (no allocation after construction).
#[derive(Debug, Clone)]
pub struct Assembler {
    geom: ScanGeometry,
    current: Box<[f32; MAX_BEAMS]>,
    done: Box<[f32; MAX_BEAMS]>,
    cur_first: Option<u64>,
    cur_last: u64,
    cur_samples: u32,
    cur_first_angle_q6: Option<u32>,
    prev_angle_q6: Option<u32>,
    /// False until the first start flag: the revolution in progress began mid-turn.
    started: bool,
    last: Option<Revolution>,
    seq: u64,
    stats: AssemblerStats,
}

impl Assembler {
    /// An assembler for a validated geometry.
    pub fn new(geom: ScanGeometry) -> Self {
        Self {
            geom,
            current: Box::new([f32::INFINITY; MAX_BEAMS]),
            done: Box::new([f32::INFINITY; MAX_BEAMS]),
            cur_first: None,
            cur_last: 0,
            cur_samples: 0,
            cur_first_angle_q6: None,
            prev_angle_q6: None,
            started: false,
            last: None,
            seq: 0,
            stats: AssemblerStats::default(),
        }
    }

    /// Counters.
    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// Forgets the revolution in progress (after the stream was interrupted).
    pub fn reset(&mut self) {
        self.started = false;
        self.prev_angle_q6 = None;
        self.clear_current();
    }

    fn clear_current(&mut self) {
        self.cur_first_angle_q6 = None;
        // NaN: no measurement fell into the beam yet; +inf: only invalid ones.
        self.current[..self.geom.beams as usize].fill(f32::NAN);
        self.cur_first = None;
        self.cur_samples = 0;
    }

    /// The beam index of a device angle [q6, clockwise].
    fn beam(&self, angle_q6: u32) -> usize {
        let deg = f64::from(angle_q6) / 64.0;
        let sense = if self.geom.inverted { 1.0 } else { -1.0 };
        let a = (sense * deg).to_radians() + f64::from(self.geom.angle_offset);
        let tau = core::f64::consts::TAU;
        // Position in [0, 1) of the turn starting at -pi.
        let u = ((a + core::f64::consts::PI) / tau).rem_euclid(1.0);
        let n = self.geom.beams as usize;
        ((u * n as f64).round() as usize) % n
    }

    /// Whether `s` begins a new revolution: the device's start flag, or the angle wrapping
    /// through zero (a start node lost on the line must not merge two revolutions). A start flag
    /// right after a wrap that was already taken as the boundary does not count twice.
    fn is_boundary(&self, s: &Sample) -> bool {
        let half = FULL_TURN_Q6 / 2;
        let Some(prev) = self.prev_angle_q6 else { return s.m.start };
        let wrapped = prev > s.m.angle_q6 + half;
        let span = prev.saturating_sub(self.cur_first_angle_q6.unwrap_or(prev));
        wrapped || (s.m.start && span > half)
    }

    /// Adds one measurement; returns the revolution it completed, if any (then
    /// [`Assembler::fill`] writes it).
    pub fn push(&mut self, s: Sample) -> Option<Revolution> {
        let mut finished = None;
        let boundary = self.is_boundary(&s);
        self.prev_angle_q6 = Some(s.m.angle_q6);
        if boundary {
            if self.started && self.cur_samples > 0 {
                if self.cur_samples >= self.geom.min_samples {
                    let n = self.geom.beams as usize;
                    fill_holes(&mut self.current[..n]);
                    let returns = self.current[..n].iter().filter(|r| r.is_finite()).count() as u32;
                    core::mem::swap(&mut self.current, &mut self.done);
                    let rev = Revolution {
                        first_ns: self.cur_first.unwrap_or(self.cur_last),
                        last_ns: self.cur_last,
                        samples: self.cur_samples,
                        returns,
                    };
                    self.last = Some(rev);
                    self.seq += 1;
                    self.stats.revolutions += 1;
                    finished = Some(rev);
                } else {
                    self.stats.dropped += 1;
                }
            } else if !self.started && self.cur_samples > 0 {
                self.stats.dropped += 1;
            }
            self.started = true;
            self.clear_current();
        }
        self.cur_first.get_or_insert(s.time_ns);
        self.cur_first_angle_q6.get_or_insert(s.m.angle_q6);
        self.cur_last = s.time_ns;
        self.cur_samples += 1;
        let d = s.m.distance_m() as f32;
        let g = &self.geom;
        let i = self.beam(s.m.angle_q6);
        let valid = s.m.distance_q2 > 0 && s.m.quality >= g.min_quality && d >= g.range_min && d <= g.range_max;
        let r = &mut self.current[i];
        if valid && (r.is_nan() || d < *r) {
            *r = d;
        } else if r.is_nan() {
            *r = f32::INFINITY;
        }
        finished
    }

    /// Writes the last completed revolution into `scan` (in place, e.g. a loaned sample).
    pub fn fill(&self, scan: &mut LaserScan) {
        let g = &self.geom;
        let n = g.beams as usize;
        let rev = self.last.unwrap_or(Revolution { first_ns: 0, last_ns: 0, samples: 0, returns: 0 });
        scan.stamp_ns = rev.first_ns;
        scan.seq = self.seq;
        (scan.mount_x, scan.mount_y, scan.mount_yaw) = g.mount;
        scan.angle_min = -core::f32::consts::PI;
        scan.angle_increment = core::f32::consts::TAU / n as f32;
        scan.range_min = g.range_min;
        scan.range_max = g.range_max;
        scan.beam_count = g.beams;
        scan.ranges[..n].copy_from_slice(&self.done[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::Measurement;

    fn geom() -> ScanGeometry {
        ScanGeometry {
            beams: 360,
            range_min: 0.15,
            range_max: 12.0,
            min_quality: 1,
            inverted: false,
            angle_offset: 0.0,
            mount: (0.1, -0.05, 0.2),
            min_samples: 100,
        }
    }

    fn sample(deg: f64, m: f64, start: bool, t: u64) -> Sample {
        Sample {
            m: Measurement {
                angle_q6: (deg * 64.0).round() as u32,
                distance_q2: (m * 4000.0) as u32,
                quality: 30,
                start,
            },
            time_ns: t,
        }
    }

    /// One revolution of `n` measurements, one every 100 us, starting at `t0`.
    fn revolution(a: &mut Assembler, n: u32, t0: u64, range: impl Fn(f64) -> f64) -> Vec<Revolution> {
        (0..n)
            .filter_map(|k| {
                let deg = f64::from(k) * 360.0 / f64::from(n);
                a.push(sample(deg, range(deg), k == 0, t0 + u64::from(k) * 100_000))
            })
            .collect()
    }

    #[test]
    fn a_revolution_becomes_a_counter_clockwise_scan_stamped_at_its_first_measurement() {
        let mut a = Assembler::new(geom());
        // A partial revolution (no start flag) is dropped.
        for k in 0..50 {
            assert!(a.push(sample(200.0 + f64::from(k), 3.0, false, 1)).is_none());
        }
        // Device angle 90 (clockwise: the robot's right) sees 1 m, everything else 3 m.
        assert!(revolution(&mut a, 720, 1_000_000_000, |d| if (d - 90.0).abs() < 0.1 { 1.0 } else { 3.0 }).is_empty());
        let done = revolution(&mut a, 720, 2_000_000_000, |_| 5.0);
        assert_eq!(
            done,
            [Revolution {
                first_ns: 1_000_000_000,
                last_ns: 1_000_000_000 + 719 * 100_000,
                samples: 720,
                returns: 360
            }]
        );
        assert_eq!(a.stats(), AssemblerStats { revolutions: 1, dropped: 1 });
        let mut scan = LaserScan::EMPTY;
        a.fill(&mut scan);
        assert_eq!(scan.stamp_ns, 1_000_000_000);
        assert_eq!((scan.mount_x, scan.mount_y, scan.mount_yaw), (0.1, -0.05, 0.2));
        assert_eq!(scan.beam_count, 360);
        interfaces::validate::check_scan(&scan).unwrap();
        // Clockwise 90 degrees is -pi/2 counter-clockwise: beam (-pi/2 + pi) / (2 pi / 360) = 90.
        assert_eq!(scan.ranges[90], 1.0);
        assert_eq!(scan.ranges[270], 3.0);
        assert_eq!(scan.ranges[180], 3.0, "device zero is straight ahead");
        assert!(scan.ranges[..360].iter().all(|r| *r == 1.0 || *r == 3.0));
    }

    #[test]
    fn invalid_measurements_are_no_returns_and_the_nearest_return_wins() {
        let mut a = Assembler::new(ScanGeometry { inverted: true, ..geom() });
        revolution(&mut a, 720, 0, |d| {
            if d < 10.0 {
                0.0
            } else if d < 20.0 {
                20.0
            } else {
                2.0
            }
        });
        // Two more measurements in the beam of device angle 359.6 (inverted: -0.4 degrees, beam 180).
        a.push(sample(359.6, 0.5, false, 1));
        assert!(a.push(sample(359.7, 0.1, false, 2)).is_none(), "below range_min: ignored");
        let done = revolution(&mut a, 720, 1, |_| 2.0);
        assert_eq!(done.len(), 1);
        let mut scan = LaserScan::EMPTY;
        a.fill(&mut scan);
        // The nearest valid return wins over 2.0 m from device angle 359.5.
        assert_eq!(scan.ranges[180], 0.5);
        // Inverted: device 45 degrees is +45 counter-clockwise: beam 180 + 45.
        assert_eq!(scan.ranges[225], 2.0);
        // 0..10 degrees had distance 0, 10..20 beyond range_max: no return (+inf).
        assert!(scan.ranges[181..190].iter().all(|r| r.is_infinite()));
        assert!(scan.ranges[190..200].iter().all(|r| r.is_infinite()));
        assert_eq!(scan.ranges[200], 2.0);
    }

    #[test]
    fn beams_without_measurements_take_their_nearer_neighbour_not_free_space() {
        let mut a = Assembler::new(ScanGeometry { beams: 720, ..geom() });
        // 360 measurements per turn into 720 beams: every other beam gets none.
        revolution(&mut a, 360, 0, |d| if d < 100.0 { 1.0 } else { 3.0 });
        assert_eq!(revolution(&mut a, 360, 1, |_| 2.0).len(), 1);
        let mut scan = LaserScan::EMPTY;
        a.fill(&mut scan);
        assert!(scan.ranges[..720].iter().all(|r| *r == 1.0 || *r == 3.0), "no hole reads as free");
        let nearer = scan.ranges[..720].iter().filter(|r| **r == 1.0).count();
        assert!(nearer > 200, "{nearer}");
    }

    #[test]
    fn a_lost_start_node_does_not_merge_two_revolutions() {
        let mut a = Assembler::new(geom());
        revolution(&mut a, 720, 0, |_| 2.0);
        // The next revolution's start node is lost: the wrap through zero closes the first.
        let done: Vec<_> = (1..720).filter_map(|k| a.push(sample(f64::from(k) * 0.5, 2.0, false, 5))).collect();
        assert_eq!(done.len(), 1);
        assert_eq!(done[0].samples, 720);
        // A start flag shortly after that wrap does not close the revolution again.
        let mut b = Assembler::new(geom());
        revolution(&mut b, 720, 0, |_| 2.0);
        assert!(b.push(sample(359.9, 2.0, false, 1)).is_none());
        assert!(b.push(sample(0.1, 2.0, false, 2)).is_some(), "the wrap");
        assert!(b.push(sample(0.3, 2.0, true, 3)).is_none(), "the late start flag");
    }

    #[test]
    fn a_revolution_with_too_few_measurements_is_dropped() {
        let mut a = Assembler::new(geom());
        revolution(&mut a, 720, 0, |_| 2.0);
        assert!(revolution(&mut a, 50, 1, |_| 2.0).len() == 1);
        assert!(revolution(&mut a, 720, 2, |_| 2.0).is_empty(), "the 50-sample revolution is dropped");
        assert_eq!(a.stats(), AssemblerStats { revolutions: 1, dropped: 1 });
    }
}
