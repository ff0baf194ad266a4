//! The Potential Gap trajectory controller (paper section II-D): tracks the executed trajectory,
//! then hands the command to the safety layer ([`crate::safety`]: projection operator,
//! nonholonomic conversion, arc guard) that the DWA baseline shares.

use super::config::PgConfig;
use crate::geometry::{Pose, V2, wrap};
use crate::perception::Egocircle;
use crate::safety::{Command, arc_guard, project_and_convert};

/// Index of the trajectory pose nearest to the robot (at the origin, heading 0) by position plus
/// 0.5 (1 - |q . q_ref|), the quaternion distance of the headings.
pub fn nearest_pose(poses: &[Pose]) -> usize {
    let mut best = (f64::INFINITY, 0);
    for (i, p) in poses.iter().enumerate() {
        let q = (0.5 * p.yaw).cos().abs();
        let m = p.pos().norm() + 0.5 * (1.0 - q);
        if m < best.0 {
            best = (m, i);
        }
    }
    best.1
}

/// Tracks `poses` (robot frame): SE(2) error to the pose `lookahead_poses` after the nearest,
/// u = (k_x x_e, k_y y_e, k_turn theta_e), the projection operator on the planar part, then the
/// holonomic output or the nonholonomic conversion v = u1, omega = lambda_y u2 + u3, and finally
/// the output limits (scaling all components together so the path's curvature is kept).
pub fn track(poses: &[Pose], ego: &Egocircle, cfg: &PgConfig) -> Command {
    track_guarded(poses, ego, cfg).0
}

/// [`track`], also telling whether the arc guard cancelled the translation (the command moved
/// before the guard and does not after it), as opposed to a controller that turns in place
/// because the trajectory starts behind or beside the robot.
pub fn track_guarded(poses: &[Pose], ego: &Egocircle, cfg: &PgConfig) -> (Command, bool) {
    if poses.len() < 2 {
        return (Command::STOP, false);
    }
    let c = &cfg.control;
    let near = nearest_pose(poses);
    let target = poses[(near + c.lookahead_poses).min(poses.len() - 1)];
    // The robot is the origin of the frame, so g_cur^-1 g_des is the target pose itself.
    let e = Pose::new(target.x, target.y, wrap(target.yaw));
    let u = V2::new(c.k_x * e.x, c.k_y * e.y);
    let u3 = c.k_turn * e.yaw;
    let l = &cfg.limits;
    let cmd = project_and_convert(u, u3, ego, cfg);
    let mut k: f64 = 1.0;
    if cmd.v_x.abs() > l.max_v_x {
        k = k.min(l.max_v_x / cmd.v_x.abs());
    }
    if cmd.v_y.abs() > l.max_v_y {
        k = k.min(if l.max_v_y > 0.0 { l.max_v_y / cmd.v_y.abs() } else { 0.0 });
    }
    if cmd.omega.abs() > l.max_omega {
        k = k.min(l.max_omega / cmd.omega.abs());
    }
    let cmd = Command { v_x: cmd.v_x * k, v_y: cmd.v_y * k, omega: cmd.omega * k };
    let moved = cmd.v_x != 0.0 || cmd.v_y != 0.0;
    let out = arc_guard(cmd, ego, cfg);
    (out, moved && out.v_x == 0.0 && out.v_y == 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    fn line(dx: f64, dy: f64, n: usize) -> Vec<Pose> {
        (0..n).map(|i| Pose::new(dx * i as f64, dy * i as f64, dy.atan2(dx))).collect()
    }

    #[test]
    fn a_straight_trajectory_ahead_gives_forward_motion() {
        let cfg = PgConfig::default();
        let e = Egocircle::known_open(512, 3.0);
        let c = track(&line(0.05, 0.0, 40), &e, &cfg);
        // k_x * 4 poses of 0.05 m = 0.4 m/s, within the 0.5 m/s limit.
        assert!((c.v_x - 0.4).abs() < 1e-9, "k_x * 4 poses of 0.05 m: {c:?}");
        assert_eq!(c.omega, 0.0);
    }

    #[test]
    fn nonholonomic_conversion_turns_towards_a_lateral_target() {
        let cfg = PgConfig::default();
        let e = Egocircle::known_open(512, 3.0);
        let c = track(&line(0.0, 0.05, 40), &e, &cfg);
        assert_eq!(c.v_y, 0.0);
        assert!(c.omega > 0.0 && c.v_x >= 0.0);
        let mut h = PgConfig::holonomic();
        h.projection.enabled = false;
        let c = track(&line(0.0, 0.05, 40), &e, &h);
        assert!(c.v_y > 0.0);
    }

    #[test]
    fn a_nonholonomic_base_is_slowed_by_the_projection_of_what_it_realises() {
        // An obstacle 0.3 m away, 45 degrees to the right, and a target ahead and to the left:
        // the projection of u removes little (u points half away from the obstacle), but the
        // base realises (v, 0), which approaches the obstacle head-on at v cos 45.
        let mut cfg = PgConfig::default();
        cfg.control.guard_horizon = 0.0;
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(-PI / 4.0) as isize, 0.3, 0.2);
        let left_ahead: Vec<Pose> = (0..40).map(|i| Pose::new(0.05 * i as f64, 0.04 * i as f64, 0.67)).collect();
        cfg.projection.realized = false;
        let planar = track(&left_ahead, &e, &cfg);
        cfg.projection.realized = true;
        let realized = track(&left_ahead, &e, &cfg);
        // psi(0.3) = (1.2 - 0.36) / 0.64 = 1.31 and n_x^2 = 0.5: v (1 - 0.66).
        assert!(planar.v_x > 0.3, "{planar:?}");
        assert!(realized.v_x < 0.5 * planar.v_x && realized.v_x > 0.0, "{realized:?} vs {planar:?}");
        assert_eq!(realized.omega, planar.omega, "the turn is the projection's of u");
        // Moving away from the obstacle is untouched.
        let mut behind = Egocircle::known_open(512, 3.0);
        behind.set_bin(behind.index_of(-3.0 * PI / 4.0) as isize, 0.3, 0.2);
        let c = track(&left_ahead, &behind, &cfg);
        cfg.projection.realized = false;
        assert_eq!(c, track(&left_ahead, &behind, &cfg));
    }

    #[test]
    fn limits_scale_all_components_together() {
        let mut cfg = PgConfig::default();
        cfg.limits.max_omega = 0.2;
        cfg.projection.enabled = false;
        let e = Egocircle::known_open(512, 3.0);
        let poses: Vec<Pose> = (0..40)
            .map(|i| {
                let a = i as f64 * 0.05;
                Pose::new(a.sin(), 1.0 - a.cos(), a)
            })
            .collect();
        let free = {
            let mut c = cfg.clone();
            c.limits.max_omega = 20.0;
            track(&poses, &e, &c)
        };
        let lim = track(&poses, &e, &cfg);
        assert!(lim.omega.abs() <= 0.2 + 1e-12);
        assert!(((lim.omega / lim.v_x) - (free.omega / free.v_x)).abs() < 1e-9, "curvature kept");
    }

    #[test]
    fn a_turn_in_place_is_told_apart_from_a_stop_by_the_arc_guard() {
        let cfg = PgConfig::default();
        let open = Egocircle::known_open(512, 3.0);
        // A trajectory behind the robot: the nonholonomic conversion turns in place (v = 0).
        let behind = line(-0.05, 0.0, 40);
        let (c, stopped) = track_guarded(&behind, &open, &cfg);
        assert!(c.v_x == 0.0 && c.omega != 0.0 && !stopped, "turning towards it: {c:?}");
        // Straight ahead into a post 0.25 m away: the guard cancels the translation.
        let mut post = Egocircle::known_open(512, 3.0);
        for k in -4..=4 {
            post.set_bin(post.index_of(0.0) as isize + k, 0.25, 0.2);
        }
        let mut no_projection = cfg.clone();
        no_projection.projection.enabled = false;
        let (c, stopped) = track_guarded(&line(0.05, 0.0, 40), &post, &no_projection);
        assert!(c.v_x == 0.0 && stopped, "stopped by the guard: {c:?}");
    }
}
