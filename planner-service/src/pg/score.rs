//! Perception-space collision checking and the trajectory score J(T) (paper sections II-C, II-D).
//!
//! J(T) = sum over the first `poses` poses of C(d) - w1 |p_end - p*|, where d is the distance of
//! a pose to the nearest egocircle point and
//! C(d) = c_obs exp(-w2 (d - r_infl)) for r_infl <= d <= r_max, 0 beyond r_max,
//! with r_infl = inflation_ratio * r_ins. A trajectory is infeasible if a pose comes closer than
//! r_infl to an obstacle or its footprint fails the perception-space check; higher is better.

use super::config::PgConfig;
use super::egocircle::Egocircle;
use super::geom::{Pose, V2};

/// Score of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// J(T); meaningful for comparison only when feasible.
    pub value: f64,
    /// No pose collides.
    pub feasible: bool,
    /// Index of the first pose in collision.
    pub collision_at: Option<usize>,
}

impl Score {
    /// The score of a trajectory that does not exist.
    pub const NONE: Score = Score { value: f64::NEG_INFINITY, feasible: false, collision_at: None };
}

/// Obstacle cost C(d) of a pose at distance `d` [m] from the nearest obstacle.
#[inline]
pub fn obstacle_cost(d: f64, cfg: &PgConfig) -> f64 {
    let s = &cfg.scoring;
    // At r_max and beyond nothing is charged (distances are reported capped at r_max).
    if d >= s.r_max {
        0.0
    } else {
        s.c_obs * (-s.w2 * (d - s.inflation_ratio * cfg.robot.inscribed_radius)).exp()
    }
}

/// Checks and scores `poses` (robot frame) against the egocircle and `local_goal` (robot frame).
///
/// A robot that already stands too close to an obstacle (its first pose fails a check) may still
/// follow a trajectory that never brings it closer: otherwise it could never back out.
pub fn score(poses: &[Pose], ego: &Egocircle, local_goal: V2, cfg: &PgConfig) -> Score {
    let Some(first) = poses.first() else { return Score::NONE };
    let s = &cfg.scoring;
    let r_infl = s.inflation_ratio * cfg.robot.inscribed_radius;
    let cap = s.r_max.max(r_infl);
    let footprint = &cfg.robot.footprint;
    let (d0, start_collides) = ego.check_pose(first, footprint, s.collision_margin, cap);
    let mut value = 0.0;
    for (i, p) in poses.iter().enumerate() {
        let (d, collides) = if i == 0 { (d0, start_collides) } else { ego.check_pose(p, footprint, s.collision_margin, cap) };
        if i > 0 {
            let not_closer = d >= d0 - 1e-6;
            if (d < r_infl && !not_closer) || (collides && !(start_collides && not_closer)) {
                return Score { value: f64::NEG_INFINITY, feasible: false, collision_at: Some(i) };
            }
        }
        if i < s.poses {
            value += obstacle_cost(d, cfg);
        }
    }
    let end = poses[poses.len() - 1].pos();
    value -= s.w1 * (end - local_goal).norm();
    Score { value, feasible: true, collision_at: None }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pg::geom::Pose;

    fn straight(from: V2, to: V2, n: usize) -> Vec<Pose> {
        (0..=n).map(|i| {
            let p = from + (to - from) * (i as f64 / n as f64);
            Pose::new(p.x, p.y, (to - from).y.atan2((to - from).x))
        }).collect()
    }

    #[test]
    fn cost_is_zero_beyond_r_max_and_grows_towards_obstacles() {
        let cfg = PgConfig::default();
        assert_eq!(obstacle_cost(0.31, &cfg), 0.0);
        assert!(obstacle_cost(0.25, &cfg) < obstacle_cost(0.29, &cfg));
        assert!(obstacle_cost(0.29, &cfg) < 0.0);
    }

    #[test]
    fn a_path_into_a_wall_is_infeasible_and_a_clear_one_scores_by_its_end() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::new(512, 3.0);
        // A wall point 1.5 m ahead.
        for k in -8..=8 {
            e.set_bin(e.index_of(0.0) as isize + k, 1.5, 0.2);
        }
        let into = straight(V2::zeros(), V2::new(2.0, 0.0), 40);
        let s = score(&into, &e, V2::new(2.0, 0.0), &cfg);
        assert!(!s.feasible && s.collision_at.is_some());
        let aside = straight(V2::zeros(), V2::new(0.0, 2.0), 40);
        let near = score(&aside, &e, V2::new(0.0, 2.0), &cfg);
        let far = score(&aside, &e, V2::new(0.0, 3.0), &cfg);
        assert!(near.feasible && far.feasible);
        assert!((near.value - far.value - 10.0).abs() < 1e-9, "w1 per metre of end distance");
    }

    #[test]
    fn a_robot_too_close_may_back_away_but_not_approach() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::new(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 0.22, 0.2);
        let away = straight(V2::zeros(), V2::new(-1.0, 0.0), 20);
        assert!(score(&away, &e, V2::new(-1.0, 0.0), &cfg).feasible);
        let closer = straight(V2::zeros(), V2::new(0.1, 0.0), 4);
        assert!(!score(&closer, &e, V2::new(0.1, 0.0), &cfg).feasible);
    }
}
