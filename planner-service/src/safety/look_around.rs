//! The recovery both local planners use when none of their candidates is feasible: turn in place
//! to look. The reference implementation's stuck rule stops and rotates; with a narrow field of
//! view the turn is what uncovers the space the robot never saw (nothing is known free there).

use core::f64::consts::PI;

use interfaces::geometry::Footprint;

use super::Command;
use crate::geometry::{Pose, V2};
use crate::perception::Egocircle;

/// Turning in place to look: a sweep about the goal's bearing that widens until it covers the
/// whole circle.
///
/// A swing of fixed width (the earlier rule: turn back towards the goal whenever it is more than
/// 0.3 rad off) locks a narrow lidar into a limit cycle that never shows the flank a trajectory
/// needs, so the robot turns there until the navigator gives up. One direction for the whole
/// episode (the reference implementation's stuck rule, rotate until something is feasible) shows
/// everything but turns the robot away from a goal that a glance to the other side would have
/// opened. The widening sweep tries the near bearings first and still ends in full turns.
#[derive(Debug, Clone, PartialEq)]
pub struct LookAround {
    /// Direction of the turn (+1 counter-clockwise).
    sign: f64,
    /// A look-around episode is under way (the last cycle turned).
    turning: bool,
    /// The turn reverses once the goal lies this far behind it [rad]; doubled at every reversal,
    /// and no reversal once it reaches pi.
    amplitude: f64,
}

/// The first swing's amplitude [rad]: the goal 0.3 rad off the heading on the other side.
const FIRST_AMPLITUDE: f64 = 0.3;

impl Default for LookAround {
    fn default() -> Self {
        Self { sign: 1.0, turning: false, amplitude: FIRST_AMPLITUDE }
    }
}

impl LookAround {
    /// The turn at `omega` [rad/s] for a local goal at `goal` (robot frame). An episode starts
    /// towards the goal if it lies more than 0.3 rad off the heading, else in the last
    /// direction; it reverses when the goal lies the amplitude behind the turn, and the
    /// amplitude doubles, until the sweep goes round for good. A turn that would bring
    /// `footprint` into contact with what the egocircle holds (checked in perception space over
    /// 0.4 s; a robot already in contact may turn only where the contact does not deepen) gives
    /// way to the opposite turn, and to a stop if that is blocked too. Stop as well if `omega`
    /// is zero (the recovery is off).
    pub fn command(&mut self, ego: &Egocircle, footprint: &Footprint, goal: V2, omega: f64) -> Command {
        if omega <= 0.0 {
            return Command::STOP;
        }
        let bearing = goal.y.atan2(goal.x);
        if !self.turning {
            if bearing.abs() > FIRST_AMPLITUDE {
                self.sign = bearing.signum();
            }
            self.amplitude = FIRST_AMPLITUDE;
            self.turning = true;
        } else if self.amplitude < PI && self.sign * bearing < -self.amplitude {
            self.sign = -self.sign;
            self.amplitude *= 2.0;
        }
        let at_start = ego.contact(&Pose::default(), footprint, 0.0, 1.0);
        let turns_clear = |omega: f64| {
            (1..=4).all(|k| {
                let p = Pose::new(0.0, 0.0, omega * 0.1 * k as f64);
                match ego.contact(&p, footprint, 0.0, 1.0) {
                    None => true,
                    Some(d) => at_start.is_some_and(|d0| d >= d0),
                }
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

    /// An episode is under way: the last command was a turn to look.
    pub fn in_episode(&self) -> bool {
        self.turning
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FP: Footprint = Footprint::Circle { radius: 0.2 };

    /// Turns the robot in place under the look-around for `steps` cycles of 0.05 s, with the
    /// goal fixed in the world at `goal_bearing`; the headings' lowest and highest (unwrapped).
    fn sweep(look: &mut LookAround, goal_bearing: f64, steps: usize) -> (f64, f64) {
        let ego = Egocircle::known_open(512, 3.0);
        let goal_world = V2::new(3.0 * goal_bearing.cos(), 3.0 * goal_bearing.sin());
        let (mut yaw, mut lo, mut hi) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..steps {
            let goal = crate::geometry::rotate(goal_world, -yaw);
            yaw += look.command(&ego, &FP, goal, 0.6).omega * 0.05;
            (lo, hi) = (lo.min(yaw), hi.max(yaw));
        }
        (lo, hi)
    }

    #[test]
    fn an_episode_starts_towards_the_goal_and_swings_wider_each_time() {
        let ego = Egocircle::known_open(512, 3.0);
        let mut look = LookAround::default();
        assert_eq!(look.command(&ego, &FP, V2::new(0.0, -2.0), 0.6).omega, -0.6, "goal on the right");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.0), 0.6).omega, -0.6, "goal ahead: on round");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.5), 0.6).omega, -0.6, "0.24 rad behind the turn: on");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.7), 0.6).omega, 0.6, "0.34 rad behind: back");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, -0.7), 0.6).omega, 0.6, "the next swing is wider");
        assert_eq!(look.command(&ego, &FP, V2::new(1.0, -1.0), 0.6).omega, -0.6, "0.79 rad behind: back");
        look.end();
        assert_eq!(look.command(&ego, &FP, V2::new(-1.0, 1.0), 0.6).omega, 0.6, "a new episode: towards the goal");
        assert_eq!(look.command(&ego, &FP, V2::new(2.0, 0.0), 0.0), Command::STOP, "recovery off");
    }

    #[test]
    fn an_episode_ends_in_full_turns_and_looks_near_the_goal_first() {
        // The limit cycle the fixed swing had: a goal 0.2 rad to the left of the heading.
        let mut look = LookAround::default();
        let (lo, hi) = sweep(&mut look, 0.2, 30);
        assert!(lo > -0.1 - 1e-9 && hi < 0.5 + 0.05, "the first swing stays near the goal: {lo} .. {hi}");
        let (lo, hi) = sweep(&mut LookAround::default(), 0.2, 1500);
        assert!(hi - lo > 2.0 * core::f64::consts::PI, "the sweep covers every heading: {lo} .. {hi}");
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
