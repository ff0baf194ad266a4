//! The simulator's perfect localiser (`[localizer] source = "ground-truth"`, off by default):
//! the map -> odom transform an external localiser (AMCL, fiducials) would publish on
//! `pgap/localization`, computed from the ground truth and the odometry the planner receives:
//! `map_from_odom = T_map_base(truth) * T_odom_base(odometry)^-1`.
//!
//! The odometry (the shim's, or the simulator's own) is paired with the ground truth at its
//! stamp, kept for the last steps in a fixed ring; in lockstep both are the same in every run,
//! so the transform is too.

use interfaces::geometry::wrap_left_open;
use interfaces::msg::{Localization, Odometry, Pose2D};

/// Ground-truth poses kept for pairing with odometry stamps [steps].
const RING: usize = 64;

/// `a * b` for planar poses (b expressed in a's frame).
pub fn compose(a: &Pose2D, b: &Pose2D) -> Pose2D {
    let (s, c) = a.yaw.sin_cos();
    Pose2D { x: a.x + c * b.x - s * b.y, y: a.y + s * b.x + c * b.y, yaw: wrap_left_open(a.yaw + b.yaw) }
}

/// The inverse of a planar pose.
pub fn inverse(a: &Pose2D) -> Pose2D {
    let (s, c) = a.yaw.sin_cos();
    Pose2D { x: -(c * a.x + s * a.y), y: s * a.x - c * a.y, yaw: wrap_left_open(-a.yaw) }
}

/// The map -> odom transform that puts `odom` (the base in the odom frame) on `truth` (the base
/// in the map frame).
pub fn map_from_odom(truth: &Pose2D, odom: &Pose2D) -> Pose2D {
    compose(truth, &inverse(odom))
}

/// The perfect localiser: ground truth by time, and the rate it publishes at.
#[derive(Debug, Clone)]
pub struct GroundTruthLocalizer {
    truths: [(u64, Pose2D); RING],
    len: usize,
    next: usize,
    period_ns: u64,
    next_due_ns: u64,
    seq: u64,
}

impl GroundTruthLocalizer {
    /// Publishing at `rate_hz` of simulated time.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            truths: [(0, Pose2D::default()); RING],
            len: 0,
            next: 0,
            period_ns: (1e9 / rate_hz).round().max(1.0) as u64,
            next_due_ns: 0,
            seq: 0,
        }
    }

    /// The ground truth at `stamp_ns` (call once per step).
    pub fn truth(&mut self, stamp_ns: u64, pose: Pose2D) {
        self.truths[self.next] = (stamp_ns, pose);
        self.next = (self.next + 1) % RING;
        self.len = (self.len + 1).min(RING);
    }

    /// The transform for the newest odometry received, when one is due; `None` before the
    /// next period or without the ground truth of the odometry's time (nearest kept stamp: on
    /// the wall clock the stamps of the two clocks differ slightly).
    pub fn localize(&mut self, odom: &Odometry) -> Option<Localization> {
        if odom.stamp_ns < self.next_due_ns {
            return None;
        }
        let (at, truth) = self.truths[..self.len].iter().min_by_key(|(t, _)| t.abs_diff(odom.stamp_ns))?;
        if at.abs_diff(odom.stamp_ns) > self.period_ns {
            return None;
        }
        self.next_due_ns = odom.stamp_ns + self.period_ns;
        self.seq += 1;
        Some(Localization {
            stamp_ns: odom.stamp_ns,
            seq: self.seq,
            map_from_odom: map_from_odom(truth, &odom.pose),
            quality: 1.0,
            flags: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Pose2D, b: &Pose2D) -> bool {
        (a.x - b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12 && wrap_left_open(a.yaw - b.yaw).abs() < 1e-12
    }

    #[test]
    fn the_transform_puts_the_odometry_pose_on_the_ground_truth() {
        let truth = Pose2D { x: 3.0, y: -1.0, yaw: 2.5 };
        let odom = Pose2D { x: 3.2, y: -0.7, yaw: 2.4 };
        let t = map_from_odom(&truth, &odom);
        assert!(close(&compose(&t, &odom), &truth));
        assert!(close(&compose(&inverse(&odom), &odom), &Pose2D::default()));
        // Exact odometry: identity.
        assert!(close(&map_from_odom(&truth, &truth), &Pose2D::default()));
    }

    #[test]
    fn it_publishes_at_its_rate_with_the_truth_of_the_odometrys_time() {
        let mut l = GroundTruthLocalizer::new(10.0);
        const MS: u64 = 1_000_000;
        let odom = |t: u64| Odometry {
            stamp_ns: t,
            pose: Pose2D { x: t as f64 * 1e-9, ..Default::default() },
            ..Default::default()
        };
        assert_eq!(l.localize(&odom(0)), None, "no ground truth yet");
        let mut published = Vec::new();
        for k in 0..50u64 {
            let t = 1000 * MS + k * 10 * MS;
            // The truth lies 1 cm to the left of the odometry, whatever the time.
            l.truth(t, Pose2D { x: t as f64 * 1e-9, y: 0.01, yaw: 0.0 });
            if let Some(m) = l.localize(&odom(t)) {
                assert!((m.map_from_odom.y - 0.01).abs() < 1e-12 && m.map_from_odom.x.abs() < 1e-12, "{m:?}");
                published.push(m.stamp_ns);
            }
        }
        // 0.5 s at 10 Hz.
        assert_eq!(published.len(), 5, "{published:?}");
        assert!(published.windows(2).all(|w| w[1] - w[0] == 100 * MS));
    }
}
