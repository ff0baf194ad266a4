//! The projection operator (paper section II-D) and the conversion of its planar velocity for a
//! nonholonomic base.

use super::Command;
use crate::geometry::{V2, unit};
use crate::perception::Egocircle;
use crate::pg::config::{Kinematics, PgConfig};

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

/// The projection operator on the planar velocity `u` (for a holonomic base, `u` kept inside the
/// field of view first), then the holonomic output or the nonholonomic conversion v = u1,
/// omega = omega + lambda_y u2 (the correction may slow the robot down, never speed it up; no
/// reversing).
pub(crate) fn project_and_convert(u: V2, omega: f64, ego: &Egocircle, cfg: &PgConfig) -> Command {
    match cfg.robot.kinematics {
        Kinematics::Holonomic => {
            // The view shapes the control; the projection comes after it, so that what it
            // removed is never turned back towards the obstacle.
            let u = if cfg.control.translate_in_view {
                let (centre, half) = ego.view();
                into_view(u, centre, half, cfg.control.view_margin)
            } else {
                u
            };
            let v = project(u, ego, cfg);
            Command { v_x: v.x, v_y: v.y, omega }
        }
        Kinematics::Nonholonomic => {
            let projected = project(u, ego, cfg);
            let mut v = projected.x.min(u.x).max(0.0);
            // The base realises (v, 0), not u: the part of u that the projection removed may
            // have been lateral, leaving a forward speed that still approaches the obstacle.
            // The projection of the realised velocity w = (v, 0) keeps the forward part of
            // w - psi (w.n) n, i.e. v (1 - psi n_x^2): a head-on approach ends at r_min, an
            // oblique one slows in proportion.
            if cfg.projection.realized
                && let Some((psi, n)) = barrier(ego, cfg)
                && psi > 0.0
                && n.x < 0.0
            {
                v = (v * (1.0 - psi * n.x * n.x)).max(0.0);
            }
            Command { v_x: v, v_y: 0.0, omega: omega + cfg.control.lambda_y * projected.y }
        }
    }
}

/// `v` if its direction lies within `half - margin` of bearing `centre`, else its projection
/// onto the nearer edge of that cone (zero if it points away from the edge). A view within a
/// hundredth of a radian of all round restricts nothing.
fn into_view(v: V2, centre: f64, half: f64, margin: f64) -> V2 {
    if half >= core::f64::consts::PI - 0.01 || (v.x == 0.0 && v.y == 0.0) {
        return v;
    }
    let h = (half - margin).max(0.0);
    let off = crate::geometry::wrap(v.y.atan2(v.x) - centre);
    if off.abs() <= h {
        return v;
    }
    let edge = centre + h.copysign(off);
    let e = V2::new(edge.cos(), edge.sin());
    let along = v.dot(&e);
    if along > 0.0 { e * along } else { V2::zeros() }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn a_holonomic_translation_is_kept_inside_the_field_of_view() {
        use core::f64::consts::PI;
        let (centre, half, margin) = (0.0, 30f64.to_radians(), 0.1);
        let edge = half - margin;
        let inside = V2::new(0.4, 0.1);
        assert_eq!(into_view(inside, centre, half, margin), inside);
        // 90 degrees to the left: onto the left edge, shortened by the cosine between them.
        let p = into_view(V2::new(0.0, 0.4), centre, half, margin);
        assert!((p.y.atan2(p.x) - edge).abs() < 1e-12, "{p:?}");
        assert!((p.norm() - 0.4 * (PI / 2.0 - edge).cos()).abs() < 1e-12, "{p:?}");
        // To the right, and a sensor mounted facing left: the nearer edge each time.
        let p = into_view(V2::new(0.1, -0.4), centre, half, margin);
        assert!((p.y.atan2(p.x) + edge).abs() < 1e-12, "{p:?}");
        let p = into_view(V2::new(0.4, 0.0), PI / 2.0, half, margin);
        assert!((p.y.atan2(p.x) - (PI / 2.0 - edge)).abs() < 1e-12, "{p:?}");
        // Away from both edges: no translation; a view all round restricts nothing.
        assert_eq!(into_view(V2::new(-0.4, -0.01), centre, half, margin), V2::zeros());
        assert_eq!(into_view(V2::new(-0.4, 0.0), 0.0, PI, margin), V2::new(-0.4, 0.0));
    }

    #[test]
    fn only_a_holonomic_base_with_the_rule_on_is_kept_in_view() {
        let mut e = Egocircle::known_open(512, 3.0);
        e.set_view(0.0, 30f64.to_radians());
        let sideways = V2::new(0.0, 0.4);
        let mut cfg = PgConfig::holonomic();
        cfg.projection.enabled = false;
        cfg.control.translate_in_view = false;
        assert_eq!(project_and_convert(sideways, 0.0, &e, &cfg).v_y, 0.4);
        cfg.control.translate_in_view = true;
        let c = project_and_convert(sideways, 0.0, &e, &cfg);
        assert!(c.v_y > 0.0 && c.v_y < 0.4 && c.v_x > 0.0, "{c:?}");
    }

    #[test]
    fn keeping_the_translation_in_view_never_undoes_the_projection() {
        // An obstacle at r_min, 60 degrees to the right, outside a 60-degree view, and a command
        // 45 degrees to the right: kept in view it points 24 degrees right, still towards the
        // obstacle, and the projection after it cancels that approach. Projecting first leaves
        // (0.127, 0.073), 30 degrees left, which the view turns to its left edge, 24 degrees:
        // towards the obstacle again at 0.015 m/s.
        let mut e = Egocircle::known_open(512, 3.0);
        let bearing = -60f64.to_radians();
        e.set_bin(e.index_of(bearing) as isize, 0.36, 0.2);
        e.set_view(0.0, 30f64.to_radians());
        let cfg = PgConfig::holonomic();
        let c = project_and_convert(V2::new(0.4, -0.4), 0.0, &e, &cfg);
        let towards = V2::new(bearing.cos(), bearing.sin());
        assert!(c.v_x > 0.0, "{c:?}");
        assert!(V2::new(c.v_x, c.v_y).dot(&towards) < 1e-3, "approaches the obstacle: {c:?}");
    }
}
