//! Map alignment: the map -> odom transform an external localiser publishes on
//! `pgap/localization`, checked, aged, and applied to points.
//!
//! Without any transform the map is the odom frame (identity), exactly as before localisation
//! existed: every conversion then returns its input unchanged, bit for bit. A stale transform
//! stays in use (the last estimate is better than none; odometry drifts slowly), with its
//! staleness counted and reported. An odometry reset starts a new odom frame: the transform
//! held, and any computed before the reset, no longer fit it and are dropped.

use interfaces::msg::Localization;
use interfaces::validate::{self, StampPolicy, StreamClock};

use super::events::LocalizationRejection;
use crate::config::ServiceConfig;
use crate::geometry::{Pose, V2};

/// What taking a localisation message changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Taken {
    /// The stream's clock stepped by this much \[ns\] (0: no step).
    pub clock_step_ns: i64,
}

/// How the transform's freshness changed at a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// The held transform became older than `localization.max_age`.
    BecameStale {
        /// Its age \[ns\].
        age_ns: u64,
    },
    /// A fresh transform arrived after a stale spell.
    Fresh,
}

/// The map -> odom transform held by the navigator.
#[derive(Debug, Clone)]
pub struct Alignment {
    policy: StampPolicy,
    clock: StreamClock,
    /// The newest accepted transform (map_from_odom), its inverse, and its stamp carried onto
    /// the navigator's clock.
    latest: Option<(Pose, Pose, u64)>,
    /// Changes with every accepted transform (what was converted with the old one is redone).
    version: u64,
    stale: bool,
    rejected: u64,
    stale_spells: u64,
    /// Stamp (navigator's clock) of the last odometry reset: transforms stamped before it
    /// belong to the old odom frame.
    reset_ns: u64,
}

impl Alignment {
    /// No transform yet, for `cfg`.
    pub fn new(cfg: &ServiceConfig) -> Self {
        Self {
            policy: StampPolicy {
                max_age_ns: (cfg.localization.max_age * 1e9) as u64,
                max_future_ns: (cfg.navigation.max_future * 1e9) as u64,
            },
            clock: StreamClock::default(),
            latest: None,
            version: 0,
            stale: false,
            rejected: 0,
            stale_spells: 0,
            reset_ns: 0,
        }
    }

    /// Checks and takes a message received at `now_ns`: a well-formed transform, not older than
    /// `localization.max_age`, not from the future, newer than the last. Rejections are counted.
    pub fn take(&mut self, loc: &Localization, now_ns: u64) -> Result<Taken, LocalizationRejection> {
        let r = validate::check_localization(loc)
            .map_err(LocalizationRejection::Invalid)
            .and_then(|()| self.clock.check(&self.policy, loc.stamp_ns, now_ns).map_err(LocalizationRejection::Stamp))
            .and_then(|stamp| {
                if stamp.local_stamp_ns < self.reset_ns {
                    Err(LocalizationRejection::BeforeOdometryReset)
                } else {
                    Ok(stamp)
                }
            });
        match r {
            Ok(stamp) => {
                let t = &loc.map_from_odom;
                let t = Pose::new(t.x, t.y, t.yaw);
                self.latest = Some((t, t.inverse(), stamp.local_stamp_ns));
                self.version += 1;
                Ok(Taken { clock_step_ns: stamp.clock_step_ns })
            }
            Err(e) => {
                self.rejected += 1;
                Err(e)
            }
        }
    }

    /// The odometry was reset at `reset_ns` (navigator's clock): drops the transform held and
    /// refuses those stamped before the reset. True if a transform was held.
    pub fn forget(&mut self, reset_ns: u64) -> bool {
        self.reset_ns = reset_ns;
        self.stale = false;
        let held = self.latest.take().is_some();
        if held {
            self.version += 1;
        }
        held
    }

    /// Ages the held transform at `now_ns`: reports when it became stale or fresh again.
    pub fn check_age(&mut self, now_ns: u64) -> Option<Freshness> {
        let (_, _, stamp) = self.latest?;
        let age_ns = now_ns.saturating_sub(stamp);
        let stale = age_ns > self.policy.max_age_ns;
        if stale == self.stale {
            return None;
        }
        self.stale = stale;
        if stale {
            self.stale_spells += 1;
            Some(Freshness::BecameStale { age_ns })
        } else {
            Some(Freshness::Fresh)
        }
    }

    /// The held transform (map_from_odom), fresh or stale; `None` before the first one.
    pub fn map_from_odom(&self) -> Option<Pose> {
        self.latest.map(|(t, _, _)| t)
    }

    /// True once a transform was accepted.
    pub fn is_known(&self) -> bool {
        self.latest.is_some()
    }

    /// True while the held transform is older than `localization.max_age`.
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// Changes with every accepted transform.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Messages rejected since start.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Times the held transform went stale since start.
    pub fn stale_spells(&self) -> u64 {
        self.stale_spells
    }

    /// Steps of the stream's clock taken so far.
    pub fn clock_steps(&self) -> u64 {
        self.clock.steps()
    }

    /// An odom-frame point in the map frame (unchanged without a transform).
    #[inline]
    pub fn to_map(&self, p: V2) -> V2 {
        match &self.latest {
            Some((t, _, _)) => t.apply(p),
            None => p,
        }
    }

    /// A map-frame point in the odom frame (unchanged without a transform).
    #[inline]
    pub fn to_odom(&self, p: V2) -> V2 {
        match &self.latest {
            Some((_, inv, _)) => inv.apply(p),
            None => p,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use interfaces::msg::Pose2D;

    const S: u64 = 1_000_000_000;

    fn loc(stamp_ns: u64, x: f64, y: f64, yaw: f64) -> Localization {
        Localization { stamp_ns, map_from_odom: Pose2D { x, y, yaw }, quality: 1.0, ..Default::default() }
    }

    fn close(a: V2, b: V2) -> bool {
        (a - b).norm() < 1e-12
    }

    #[test]
    fn without_a_transform_points_pass_unchanged_bit_for_bit() {
        let a = Alignment::new(&ServiceConfig::default());
        for p in [V2::new(1.5, -2.25), V2::new(-0.0, 1e-300), V2::new(1e6, -1e6)] {
            assert_eq!(a.to_map(p).x.to_bits(), p.x.to_bits());
            assert_eq!(a.to_odom(p).y.to_bits(), p.y.to_bits());
        }
        assert!(!a.is_known());
    }

    #[test]
    fn map_and_odom_conversions_are_inverse_and_follow_rep_105() {
        let mut a = Alignment::new(&ServiceConfig::default());
        // The odom frame's origin at (2, 1) in the map, turned a quarter left.
        a.take(&loc(S, 2.0, 1.0, core::f64::consts::FRAC_PI_2), S).unwrap();
        // One metre ahead along odom x is one metre along map y from the odom origin.
        assert!(close(a.to_map(V2::new(1.0, 0.0)), V2::new(2.0, 2.0)));
        assert!(close(a.to_odom(V2::new(2.0, 2.0)), V2::new(1.0, 0.0)));
        for p in [V2::new(0.3, -7.0), V2::new(-4.0, 2.5)] {
            assert!(close(a.to_odom(a.to_map(p)), p));
            assert!(close(a.to_map(a.to_odom(p)), p));
        }
        // map_from_odom * pose_odom is the pose in the map: the same point, with the two yaws added.
        let t = a.map_from_odom().unwrap();
        let pose_odom = Pose::new(1.0, 0.0, 0.25);
        let pose_map = t.compose(&pose_odom);
        assert!(close(pose_map.pos(), a.to_map(pose_odom.pos())));
        assert!((pose_map.yaw - (0.25 + core::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        // Distances are the same in both frames (a goal reached in one is reached in the other).
        let (p, q) = (V2::new(0.0, 0.0), V2::new(3.0, 4.0));
        assert!(((a.to_map(p) - a.to_map(q)).norm() - 5.0).abs() < 1e-12);
    }

    #[test]
    fn malformed_stale_and_out_of_order_transforms_are_rejected_and_counted() {
        let mut a = Alignment::new(&ServiceConfig::default());
        assert!(matches!(a.take(&loc(S, f64::NAN, 0.0, 0.0), S), Err(LocalizationRejection::Invalid(_))));
        assert!(matches!(
            a.take(&Localization { quality: 2.0, ..loc(S, 0.0, 0.0, 0.0) }, S),
            Err(LocalizationRejection::Invalid(_))
        ));
        a.take(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        assert!(matches!(a.take(&loc(S, 2.0, 0.0, 0.0), S + 1), Err(LocalizationRejection::Stamp(_))), "repeated");
        // 3 s old against the default max_age of 2 s.
        assert!(matches!(a.take(&loc(2 * S, 2.0, 0.0, 0.0), 5 * S), Err(LocalizationRejection::Stamp(_))));
        assert_eq!(a.rejected(), 4);
        assert_eq!(a.map_from_odom(), Some(Pose::new(1.0, 0.0, 0.0)), "the last good one is kept");
    }

    #[test]
    fn an_odometry_reset_drops_the_transform_and_refuses_those_of_the_old_frame() {
        let mut a = Alignment::new(&ServiceConfig::default());
        a.take(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        let v = a.version();
        assert!(a.forget(S + 500));
        assert!(!a.is_known() && a.version() > v);
        assert_eq!(a.to_odom(V2::new(2.0, 3.0)), V2::new(2.0, 3.0), "no transform: identity");
        // Computed before the reset (for the old frame), delivered after it.
        assert_eq!(a.take(&loc(S + 400, 1.0, 0.0, 0.0), S + 600), Err(LocalizationRejection::BeforeOdometryReset));
        assert_eq!(a.rejected(), 1);
        a.take(&loc(S + 700, -3.0, 0.0, 0.0), S + 700).unwrap();
        assert_eq!(a.map_from_odom(), Some(Pose::new(-3.0, 0.0, 0.0)));
        assert!(a.forget(2 * S), "a held transform is reported dropped");
        assert!(!a.forget(2 * S + 1), "nothing held: nothing dropped");
    }

    #[test]
    fn a_transform_older_than_max_age_stays_in_use_and_its_staleness_is_reported_once() {
        let mut a = Alignment::new(&ServiceConfig::default());
        assert_eq!(a.check_age(S), None, "nothing held, nothing to age");
        a.take(&loc(S, 1.0, 0.0, 0.0), S).unwrap();
        assert_eq!(a.check_age(2 * S), None);
        assert_eq!(a.check_age(3 * S + 1), Some(Freshness::BecameStale { age_ns: 2 * S + 1 }));
        assert_eq!(a.check_age(4 * S), None, "reported once");
        assert!(a.is_stale());
        assert_eq!(a.map_from_odom(), Some(Pose::new(1.0, 0.0, 0.0)));
        a.take(&loc(4 * S, 1.5, 0.0, 0.0), 4 * S).unwrap();
        assert_eq!(a.check_age(4 * S), Some(Freshness::Fresh));
        assert_eq!(a.stale_spells(), 1);
    }
}
