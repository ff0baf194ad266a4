//! The safety layer both local planners' commands pass through: the projection operator and the
//! nonholonomic conversion ([`project`], in `projection.rs`), then the arc guard
//! ([`arc_guard()`]). Potential Gap's controller applies them inside its tracking;
//! [`guard_command`] applies them to a command chosen by another planner (the DWA baseline), so
//! both are held to the same rules. [`LookAround`] is the recovery both use when nothing they
//! propose is feasible.

mod arc_guard;
mod look_around;
mod projection;

pub use arc_guard::arc_guard;
pub use look_around::LookAround;
pub use projection::project;
pub(crate) use projection::project_and_convert;

use crate::geometry::V2;
use crate::perception::Egocircle;
use crate::pg::config::PgConfig;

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

/// The safety layer for a command chosen by another local planner (the DWA baseline): the
/// projection operator on its planar velocity, converted for a nonholonomic base as Potential
/// Gap's controller does (slow down, never speed up; the lateral correction becomes a turn), the
/// output limits, then [`arc_guard()`]. Potential Gap's own commands get the same steps inside
/// [`crate::pg::control::track`].
pub fn guard_command(cmd: Command, ego: &Egocircle, cfg: &PgConfig) -> Command {
    let max_omega = cfg.limits.max_omega;
    let mut out = project_and_convert(V2::new(cmd.v_x, cmd.v_y), cmd.omega, ego, cfg);
    out.omega = out.omega.clamp(-max_omega, max_omega);
    arc_guard(out, ego, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
