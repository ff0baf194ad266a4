//! The trajectory controller, the nonholonomic conversion and the safety projection operator
//! (paper section II-D).

use super::config::{Kinematics, PgConfig};
use super::egocircle::Egocircle;
use super::geom::{Pose, V2, unit, wrap};

/// A velocity command in the robot frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Command {
    /// Forward velocity [m/s].
    pub v_x: f64,
    /// Leftward velocity [m/s] (zero for a nonholonomic robot).
    pub v_y: f64,
    /// Yaw rate [rad/s].
    pub omega: f64,
}

impl Command {
    /// Zero velocity.
    pub const STOP: Command = Command { v_x: 0.0, v_y: 0.0, omega: 0.0 };
}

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

/// The projection operator: removes the part of the planar velocity `u` that approaches the
/// nearest obstacle, in proportion to psi(d) = (r_min/d - r_min/r_nom) / (1 - r_min/r_nom);
/// at d = r_min the approaching component is cancelled, beyond r_nom nothing changes, and
/// motion away from the obstacle is never touched.
pub fn project(u: V2, ego: &Egocircle, cfg: &PgConfig) -> V2 {
    let Some((psi, n)) = barrier(ego, cfg) else { return u };
    let along = u.dot(&n);
    if psi >= 0.0 && along <= 0.0 { u - n * (psi * along) } else { u }
}

/// psi(d) of the nearest obstacle and the unit vector away from it, if one lies within r_nom
/// and the projection is enabled.
fn barrier(ego: &Egocircle, cfg: &PgConfig) -> Option<(f64, V2)> {
    let p = &cfg.projection;
    if !p.enabled {
        return None;
    }
    let (d, obstacle) = ego.nearest(V2::zeros(), p.r_nom);
    let obstacle = obstacle?;
    let d = d.max(1e-3);
    let psi = (p.r_min / d - p.r_min / p.r_nom) / (1.0 - p.r_min / p.r_nom);
    Some((psi, unit(-obstacle)))
}

/// Tracks `poses` (robot frame): SE(2) error to the pose `lookahead_poses` after the nearest,
/// u = (k_x x_e, k_y y_e, k_turn theta_e), the projection operator on the planar part, then the
/// holonomic output or the nonholonomic conversion v = u1, omega = lambda_y u2 + u3, and finally
/// the output limits (scaling all components together so the path's curvature is kept).
pub fn track(poses: &[Pose], ego: &Egocircle, cfg: &PgConfig) -> Command {
    if poses.len() < 2 {
        return Command::STOP;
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
    arc_guard(cmd, ego, cfg)
}

/// The safety layer for a command chosen by another local planner (the DWA baseline): the
/// projection operator on its planar velocity, converted for a nonholonomic base as in
/// [`track`] (slow down, never speed up; the lateral correction becomes a turn), the output
/// limits, then [`arc_guard`]. Potential Gap's own commands get the same steps inside [`track`].
pub fn guard_command(cmd: Command, ego: &Egocircle, cfg: &PgConfig) -> Command {
    let max_omega = cfg.limits.max_omega;
    let mut out = project_and_convert(V2::new(cmd.v_x, cmd.v_y), cmd.omega, ego, cfg);
    out.omega = out.omega.clamp(-max_omega, max_omega);
    arc_guard(out, ego, cfg)
}

/// The projection operator on the planar velocity `u`, then the holonomic output or the
/// nonholonomic conversion v = u1, omega = omega + lambda_y u2 (the correction may slow the
/// robot down, never speed it up; no reversing).
fn project_and_convert(u: V2, omega: f64, ego: &Egocircle, cfg: &PgConfig) -> Command {
    let projected = project(u, ego, cfg);
    match cfg.robot.kinematics {
        Kinematics::Holonomic => Command { v_x: projected.x, v_y: projected.y, omega },
        Kinematics::Nonholonomic => {
            let mut v = projected.x.min(u.x).max(0.0);
            // The base realises (v, 0), not u: the part of u that the projection removed may
            // have been lateral, leaving a forward speed that still approaches the obstacle.
            // The projection of the realised velocity w = (v, 0) keeps the forward part of
            // w - psi (w.n) n, i.e. v (1 - psi n_x^2): a head-on approach ends at r_min, an
            // oblique one slows in proportion.
            if cfg.projection.realized {
                if let Some((psi, n)) = barrier(ego, cfg) {
                    if psi > 0.0 && n.x < 0.0 {
                        v = (v * (1.0 - psi * n.x * n.x)).max(0.0);
                    }
                }
            }
            Command { v_x: v, v_y: 0.0, omega: omega + cfg.control.lambda_y * projected.y }
        }
    }
}

/// The last guard on the command: rolls the commanded velocity forward for
/// `control.guard_horizon` and checks the footprint (grown by `control.guard_margin`) in
/// perception space along the way. The projection operator assumes a fully actuated robot; a
/// differential drive that tracks imperfectly can still swing its body into an obstacle beside
/// it, which this catches. If the roll-out collides, the translation is scaled down (halved,
/// quartered, stopped) until it does not, keeping the turn; a command that only moves away from
/// the nearest obstacle is left alone.
pub fn arc_guard(cmd: Command, ego: &Egocircle, cfg: &PgConfig) -> Command {
    let c = &cfg.control;
    if c.guard_horizon <= 0.0 || (cmd.v_x == 0.0 && cmd.v_y == 0.0) {
        return cmd;
    }
    let fp = &cfg.robot.footprint;
    let margin = c.guard_margin;
    let (d0, _) = ego.check_pose(&Pose::default(), fp, margin, 1.0);
    let safe = |k: f64| {
        let (vx, vy, w) = (cmd.v_x * k, cmd.v_y * k, cmd.omega);
        let steps = 8;
        let dt = c.guard_horizon / steps as f64;
        let mut p = Pose::default();
        for _ in 0..steps {
            let (s, co) = p.yaw.sin_cos();
            p = Pose::new(p.x + (co * vx - s * vy) * dt, p.y + (s * vx + co * vy) * dt, p.yaw + w * dt);
            let (d, hit) = ego.check_pose(&p, fp, margin, 1.0);
            // Already too close: only moves that gain clearance are allowed.
            if hit && d < d0 + 1e-4 {
                return false;
            }
        }
        true
    };
    for k in [1.0, 0.5, 0.25] {
        if safe(k) {
            return Command { v_x: cmd.v_x * k, v_y: cmd.v_y * k, omega: cmd.omega };
        }
    }
    Command { v_x: 0.0, v_y: 0.0, omega: cmd.omega }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pg::config::PgConfig;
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
    fn projection_reduces_motion_towards_an_obstacle_inside_r_nom_only() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 0.6, 0.2);
        let towards = V2::new(0.4, 0.0);
        let p = project(towards, &e, &cfg);
        assert!(p.x < towards.x && p.x > 0.0, "reduced, not reversed at d > r_min: {p:?}");
        let away = V2::new(-0.4, 0.1);
        assert_eq!(project(away, &e, &cfg), away, "moving away is untouched");
        let sideways = V2::new(0.0, 0.4);
        assert!((project(sideways, &e, &cfg) - sideways).norm() < 1e-12);
        // At r_min the approaching component is cancelled exactly.
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 0.36, 0.2);
        assert!(project(towards, &e, &cfg).x.abs() < 1e-3);
        // Beyond r_nom nothing changes.
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 1.2, 0.2);
        assert_eq!(project(towards, &e, &cfg), towards);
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
    fn the_arc_guard_stops_a_swing_into_an_obstacle_beside_the_robot() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::known_open(512, 3.0);
        // A post 0.35 m ahead and slightly right.
        for k in -3..=3 {
            e.set_bin(e.index_of(-0.2) as isize + k, 0.35, 0.2);
        }
        let forward_right = Command { v_x: 0.3, v_y: 0.0, omega: -0.5 };
        let g = arc_guard(forward_right, &e, &cfg);
        assert!(g.v_x < forward_right.v_x, "slowed: {g:?}");
        assert_eq!(g.omega, forward_right.omega, "the turn is kept");
        let away = Command { v_x: 0.3, v_y: 0.0, omega: 1.5 };
        let e2 = {
            let mut e = Egocircle::known_open(512, 3.0);
            e.set_bin(e.index_of(-2.0) as isize, 0.5, 0.2);
            e
        };
        assert_eq!(arc_guard(away, &e2, &cfg), away, "nothing in the way: untouched");
    }

    #[test]
    fn another_planners_command_gets_the_projection_and_the_arc_guard() {
        let cfg = PgConfig::default();
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_bin(e.index_of(0.0) as isize, 0.5, 0.2);
        let straight_on = Command { v_x: 0.5, v_y: 0.0, omega: 0.0 };
        let g = guard_command(straight_on, &e, &cfg);
        assert!(g.v_x < 0.5 && g.v_x >= 0.0 && g.v_y == 0.0, "slowed towards the obstacle: {g:?}");
        let free = Egocircle::known_open(512, 3.0);
        assert_eq!(guard_command(straight_on, &free, &cfg), straight_on, "nothing near: untouched");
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
}
