//! The arc guard: the last check on every command, in perception space.

use core::cell::OnceCell;

use super::Command;
use crate::geometry::Pose;
use crate::perception::Egocircle;
use crate::pg::config::PgConfig;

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
    // The clearance where the robot stands, needed only once a roll-out touches something.
    let d0 = OnceCell::new();
    let safe = |k: f64| {
        let (vx, vy, w) = (cmd.v_x * k, cmd.v_y * k, cmd.omega);
        let steps = 8;
        let dt = c.guard_horizon / steps as f64;
        let mut p = Pose::default();
        for _ in 0..steps {
            let (s, co) = p.yaw.sin_cos();
            p = Pose::new(p.x + (co * vx - s * vy) * dt, p.y + (s * vx + co * vy) * dt, p.yaw + w * dt);
            // Already too close: only moves that gain clearance are allowed.
            if let Some(d) = ego.contact(&p, fp, margin, 1.0)
                && d < *d0.get_or_init(|| ego.check_pose(&Pose::default(), fp, margin, 1.0).0) + 1e-4
            {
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
}
