//! The recovery both local planners use when none of their candidates is feasible: turn in place
//! to look. The reference implementation's stuck rule stops and rotates; with a narrow field of
//! view the turn is what uncovers the space the robot never saw (nothing is known free there).

use interfaces::geometry::Footprint;

use super::Command;
use crate::geometry::{Pose, V2};
use crate::perception::Egocircle;

/// Turning in place towards the local goal, or on round in the last direction.
#[derive(Debug, Clone, PartialEq)]
pub struct LookAround {
    /// Direction of the last turn (+1 counter-clockwise).
    sign: f64,
}

impl Default for LookAround {
    fn default() -> Self {
        Self { sign: 1.0 }
    }
}

impl LookAround {
    /// The turn at `omega` [rad/s] for a local goal at `goal` (robot frame): towards the goal if
    /// it lies more than 0.3 rad off the heading, else on in the last direction. Stop instead if
    /// `omega` is zero (the recovery is off) or if turning would bring `footprint` into contact
    /// with what the egocircle holds (checked in perception space over 0.4 s; a robot already in
    /// contact may turn only where the contact does not deepen).
    pub fn command(&mut self, ego: &Egocircle, footprint: &Footprint, goal: V2, omega: f64) -> Command {
        if omega <= 0.0 {
            return Command::STOP;
        }
        let bearing = goal.y.atan2(goal.x);
        if bearing.abs() > 0.3 {
            self.sign = bearing.signum();
        }
        let omega = omega * self.sign;
        let (d0, hit0) = ego.check_pose(&Pose::default(), footprint, 0.0, 1.0);
        let turns_clear = (1..=4).all(|k| {
            let p = Pose::new(0.0, 0.0, omega * 0.1 * k as f64);
            let (d, hit) = ego.check_pose(&p, footprint, 0.0, 1.0);
            !hit || (hit0 && d >= d0)
        });
        if turns_clear { Command { v_x: 0.0, v_y: 0.0, omega } } else { Command::STOP }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FP: Footprint = Footprint::Circle { radius: 0.2 };

    #[test]
    fn it_turns_towards_a_goal_off_the_heading_and_keeps_that_direction() {
        let ego = Egocircle::known_open(512, 3.0);
        let mut look = LookAround::default();
        assert_eq!(look.command(&ego, &FP, V2::new(0.0, -2.0), 0.6).omega, -0.6, "goal on the right");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.0), 0.6).omega, -0.6, "goal ahead: on round");
        assert_eq!(look.command(&ego, &FP, V2::new(-1.0, 1.0), 0.6).omega, 0.6, "goal behind on the left");
        assert_eq!(look.command(&ego, &FP, V2::new(0.0, 2.0), 0.0), Command::STOP, "recovery off");
    }

    #[test]
    fn a_turn_that_would_bring_the_body_into_contact_becomes_a_stop() {
        // A square body sweeps wider than it stands. A point 30 degrees to the left, 0.25 m away,
        // clears the front edge now; turning right swings the front-left corner into it, turning
        // left swings the body away.
        let fp = Footprint::Rectangle { front: 0.2, rear: 0.2, half_width: 0.2 };
        let mut ego = Egocircle::known_open(512, 3.0);
        ego.set_bin(ego.index_of(30f64.to_radians()) as isize, 0.25, 0.2);
        let mut look = LookAround::default();
        assert_eq!(look.command(&ego, &fp, V2::new(0.0, -2.0), 0.6), Command::STOP, "right: contact");
        assert_eq!(look.command(&ego, &fp, V2::new(0.0, 2.0), 0.6).omega, 0.6, "left: clear");
    }
}
