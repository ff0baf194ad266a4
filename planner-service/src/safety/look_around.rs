//! The recovery both local planners use when none of their candidates is feasible: turn in place
//! to look. The reference implementation's stuck rule stops and rotates; with a narrow field of
//! view the turn is what uncovers the space the robot never saw (nothing is known free there).

use interfaces::geometry::Footprint;

use super::Command;
use crate::geometry::{Pose, V2};
use crate::perception::Egocircle;

/// Turning in place to look: one direction for a whole episode of infeasible cycles.
///
/// Re-choosing the direction every cycle (towards the goal whenever it drifts off the heading)
/// locks a narrow lidar into a limit cycle: the robot swings a few tenths of a radian either side
/// of the goal bearing and never sees the flank a trajectory needs, so it turns there until the
/// navigator gives up. Keeping the direction makes it sweep the whole circle, as the reference
/// implementation's stuck rule does.
#[derive(Debug, Clone, PartialEq)]
pub struct LookAround {
    /// Direction of the turn (+1 counter-clockwise).
    sign: f64,
    /// A look-around episode is under way (the last cycle turned).
    turning: bool,
}

impl Default for LookAround {
    fn default() -> Self {
        Self { sign: 1.0, turning: false }
    }
}

impl LookAround {
    /// The turn at `omega` [rad/s] for a local goal at `goal` (robot frame). An episode starts
    /// towards the goal if it lies more than 0.3 rad off the heading, else in the last
    /// direction, and keeps that direction until [`LookAround::end`]. A turn that would bring
    /// `footprint` into contact with what the egocircle holds (checked in perception space over
    /// 0.4 s; a robot already in contact may turn only where the contact does not deepen) gives
    /// way to the opposite turn, and to a stop if that is blocked too. Stop as well if `omega`
    /// is zero (the recovery is off).
    pub fn command(&mut self, ego: &Egocircle, footprint: &Footprint, goal: V2, omega: f64) -> Command {
        if omega <= 0.0 {
            return Command::STOP;
        }
        if !self.turning {
            let bearing = goal.y.atan2(goal.x);
            if bearing.abs() > 0.3 {
                self.sign = bearing.signum();
            }
            self.turning = true;
        }
        let (d0, hit0) = ego.check_pose(&Pose::default(), footprint, 0.0, 1.0);
        let turns_clear = |omega: f64| {
            (1..=4).all(|k| {
                let p = Pose::new(0.0, 0.0, omega * 0.1 * k as f64);
                let (d, hit) = ego.check_pose(&p, footprint, 0.0, 1.0);
                !hit || (hit0 && d >= d0)
            })
        };
        for sign in [self.sign, -self.sign] {
            if turns_clear(omega * sign) {
                self.sign = sign;
                return Command { v_x: 0.0, v_y: 0.0, omega: omega * sign };
            }
        }
        Command::STOP
    }

    /// Ends the episode: a trajectory is feasible again, or the planner was reset.
    pub fn end(&mut self) {
        self.turning = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FP: Footprint = Footprint::Circle { radius: 0.2 };

    #[test]
    fn an_episode_starts_towards_the_goal_and_keeps_its_direction() {
        let ego = Egocircle::known_open(512, 3.0);
        let mut look = LookAround::default();
        assert_eq!(look.command(&ego, &FP, V2::new(0.0, -2.0), 0.6).omega, -0.6, "goal on the right");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.0), 0.6).omega, -0.6, "goal ahead: on round");
        assert_eq!(
            look.command(&ego, &FP, V2::new(-1.0, 1.0), 0.6).omega,
            -0.6,
            "goal now on the left, but the episode keeps sweeping the same way"
        );
        look.end();
        assert_eq!(look.command(&ego, &FP, V2::new(-1.0, 1.0), 0.6).omega, 0.6, "a new episode: towards the goal");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.0), 0.0), Command::STOP, "recovery off");
    }

    #[test]
    fn an_episode_sweeps_the_whole_circle_when_the_goal_is_nearly_ahead() {
        // The limit cycle this rule prevents: a goal 0.2 rad to the left of the heading; a
        // per-cycle choice turns back towards it each time it passes 0.3 rad.
        let ego = Egocircle::known_open(512, 3.0);
        let mut look = LookAround::default();
        let goal_world = V2::new(3.0 * 0.2f64.cos(), 3.0 * 0.2f64.sin());
        let mut yaw: f64 = 0.0;
        let mut swept: f64 = 0.0;
        for _ in 0..400 {
            let goal = crate::geometry::rotate(goal_world, -yaw);
            let w = look.command(&ego, &FP, goal, 0.6).omega;
            yaw += w * 0.05;
            swept = swept.max(yaw.abs());
        }
        assert!(swept > 2.0 * core::f64::consts::PI, "swept only {swept} rad");
    }
    #[test]
    fn a_turn_that_would_bring_the_body_into_contact_gives_way_to_the_other_turn_or_a_stop() {
        // A square body sweeps wider than it stands. A point 30 degrees to the left, 0.25 m away,
        // clears the front edge now; turning right swings the front-left corner into it, turning
        // left swings the body away.
        let fp = Footprint::Rectangle { front: 0.2, rear: 0.2, half_width: 0.2 };
        let mut ego = Egocircle::known_open(512, 3.0);
        ego.set_bin(ego.index_of(30f64.to_radians()) as isize, 0.25, 0.2);
        let mut look = LookAround::default();
        assert_eq!(look.command(&ego, &fp, V2::new(0.0, -2.0), 0.6).omega, 0.6, "right: contact, so left");
        look.end();
        assert_eq!(look.command(&ego, &fp, V2::new(0.0, 2.0), 0.6).omega, 0.6, "left: clear");
        // Both ways blocked: a point 30 degrees to the right as well.
        ego.set_bin(ego.index_of(-30f64.to_radians()) as isize, 0.25, 0.2);
        look.end();
        assert_eq!(look.command(&ego, &fp, V2::new(0.0, -2.0), 0.6), Command::STOP, "both ways: contact");
    }
}
