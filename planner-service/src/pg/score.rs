//! Perception-space collision checking and the trajectory score J(T) (paper sections II-C, II-D).
//!
//! J(T) = sum over the first `poses` poses of C(d) - w1 |p_end - p*|, where d is the distance of
//! a pose to the nearest egocircle point and
//! C(d) = c_obs exp(-w2 (d - r_infl)) for r_infl <= d <= r_max, 0 beyond r_max,
//! with r_infl = inflation_ratio * r_ins. A trajectory is infeasible if a pose comes closer than
//! r_infl to an obstacle or its footprint fails the perception-space check; higher is better.

use super::config::PgConfig;
use crate::geometry::{Pose, V2};
use crate::perception::Egocircle;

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

/// Obstacle cost C(d) of a pose at distance `d` \[m\] from the nearest obstacle.
#[inline]
pub fn obstacle_cost(d: f64, cfg: &PgConfig) -> f64 {
    let s = &cfg.scoring;
    // At r_max and beyond nothing is charged (distances are reported capped at r_max).
    if d >= s.r_max { 0.0 } else { s.c_obs * (-s.w2 * (d - s.inflation_ratio * cfg.robot.inscribed_radius)).exp() }
}

/// Checks and scores `poses` (robot frame) against the egocircle and `local_goal` (robot frame).
///
/// A robot that already stands too close to an obstacle (its first pose fails a check) may still
/// follow a trajectory that backs out: one whose clearance never shrinks while it is too close
/// and that is clear again within [`ESCAPE_LENGTH`]. Sliding along the obstacle is not backing
/// out.
pub fn score(poses: &[Pose], ego: &Egocircle, local_goal: V2, cfg: &PgConfig) -> Score {
    score_with(poses, ego, local_goal, cfg, cfg.scoring.inflation_ratio)
}

/// [`score`] with the clearance threshold `inflation_ratio * r_ins` of the caller's choice (the
/// planner relaxes it when nothing is feasible at the nominal ratio).
pub fn score_with(poses: &[Pose], ego: &Egocircle, local_goal: V2, cfg: &PgConfig, inflation_ratio: f64) -> Score {
    let Some(first) = poses.first() else {
        return Score::NONE;
    };
    let s = &cfg.scoring;
    let r_infl = inflation_ratio * cfg.robot.inscribed_radius;
    let cap = s.r_max.max(r_infl);
    let footprint = &cfg.robot.footprint;
    let (d0, start_collides) = ego.check_pose(first, footprint, s.collision_margin, cap);
    let mut escaping = start_collides || d0 < r_infl;
    let mut prev_d = d0;
    let infeasible = |i| Score { value: f64::NEG_INFINITY, feasible: false, collision_at: Some(i) };
    let mut value = obstacle_cost(d0, cfg);
    let mut along = 0.0;
    for i in 1..poses.len() {
        let p = &poses[i];
        along += (p.pos() - poses[i - 1].pos()).norm();
        let (d, collides) =
            ego.check_pose_along(p, footprint, s.collision_margin, cap, along, cfg.egocircle.known_horizon);
        if escaping {
            if d < prev_d - 1e-6 || along > ESCAPE_LENGTH {
                return infeasible(i);
            }
            escaping = collides || d < r_infl;
        } else if collides || d < r_infl {
            return infeasible(i);
        }
        prev_d = d;
        if i < s.poses {
            value += obstacle_cost(d, cfg);
        }
    }
    if escaping && poses.len() > 1 {
        return infeasible(poses.len() - 1);
    }
    let end = poses[poses.len() - 1].pos();
    value -= s.w1 * (end - local_goal).norm();
    Score { value, feasible: true, collision_at: None }
}

/// A trajectory starting too close to an obstacle must be clear within this path length \[m\].
pub const ESCAPE_LENGTH: f64 = 0.5;

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(from: V2, to: V2, n: usize) -> Vec<Pose> {
        (0..=n)
            .map(|i| {
                let p = from + (to - from) * (i as f64 / n as f64);
                Pose::new(p.x, p.y, (to - from).y.atan2((to - from).x))
            })
            .collect()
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
        let mut e = Egocircle::known_open(512, 3.0);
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
    fn a_robot_too_close_may_back_away_but_not_approach_or_slide_along() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 0.22, 0.2);
        let away = straight(V2::zeros(), V2::new(-1.0, 0.0), 20);
        assert!(score(&away, &e, V2::new(-1.0, 0.0), &cfg).feasible);
        let closer = straight(V2::zeros(), V2::new(0.1, 0.0), 4);
        assert!(!score(&closer, &e, V2::new(0.1, 0.0), &cfg).feasible);
        // A wall 0.22 m to the left, along the robot: driving along it never gets clear.
        let mut wall = Egocircle::known_open(512, 3.0);
        for k in 0..512 {
            let a = wall.angle(k);
            if a.sin() > 0.08 {
                wall.set_bin(k, 0.22 / a.sin(), 0.2);
            }
        }
        let along = straight(V2::zeros(), V2::new(2.0, 0.0), 40);
        assert!(!score(&along, &wall, V2::new(2.0, 0.0), &cfg).feasible);
        let off = straight(V2::zeros(), V2::new(0.5, -1.5), 40);
        assert!(score(&off, &wall, V2::new(0.5, -1.5), &cfg).feasible);
    }

    #[test]
    fn space_never_observed_blocks_a_trajectory_only_within_the_known_horizon() {
        let mut cfg = PgConfig::default();
        cfg.egocircle.known_horizon = 0.3;
        // Only the half-plane ahead (x > 0) was ever observed, free to 5 m.
        let mut e = Egocircle::new(512, 3.0);
        e.set_self_radius(0.2, 0.05);
        e.set_known_free(5.0, 0.2);
        for k in 0..512 {
            if e.angle(k).cos() < 0.0 {
                e.forget_bin(k);
            }
        }
        // Ahead, then turning into the unobserved half-plane 1 m on: feasible (the robot will
        // have observed it, or re-planned, before it gets there).
        let mut turn = straight(V2::zeros(), V2::new(1.0, 0.0), 20);
        turn.extend(straight(V2::new(1.0, 0.0), V2::new(-0.5, 1.5), 30).into_iter().skip(1));
        assert!(score(&turn, &e, V2::new(-0.5, 1.5), &cfg).feasible);
        // Straight back into it: the first 0.3 m leave the known free space.
        let back = straight(V2::zeros(), V2::new(-1.0, 0.0), 20);
        let s = score(&back, &e, V2::new(-1.0, 0.0), &cfg);
        assert!(!s.feasible && s.collision_at.is_some_and(|i| i <= 6), "{s:?}");
        // With the horizon covering the whole trajectory the turn is infeasible too.
        cfg.egocircle.known_horizon = 1000.0;
        assert!(!score(&turn, &e, V2::new(-0.5, 1.5), &cfg).feasible);
    }
}
