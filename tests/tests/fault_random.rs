//! Randomised fault injection: SIGKILL of a random daemon at a random time while the robot
//! drives through the Sector world on the wall clock, then a restart, 20 times (seeded). After
//! every fault the stack must recover and the robot must never touch an obstacle.
//!
//! `PGAP_FAULT_SEED` (default 2024) and `PGAP_FAULT_KILLS` (default 20) change the schedule.

use std::time::{Duration, Instant};

use pgap_tests::fault::{CMD_TIMEOUT_S, Role, SplitMix, Stack, UP, WORST_BRAKING_S, watchdog_tripped};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

#[test]
fn random_kills_of_the_three_daemons_cause_no_collision_and_the_stack_recovers_each_time() {
    let seed = env_u64("PGAP_FAULT_SEED", 2024);
    let kills = env_u64("PGAP_FAULT_KILLS", 20) as usize;
    let mut rng = SplitMix(seed);
    let mut s = Stack::new("fkrand");
    s.start_all();
    s.send_far_goal();
    assert!(s.drive_on(UP), "the robot did not start driving; planner log:\n{}", s.log_text(Role::Planner));
    let started = Instant::now();
    let mut watchdog_stops = Vec::new();
    let mut counts = [0usize; 3];
    for k in 0..kills {
        let role = Role::ALL[rng.below(3)];
        let drive = Duration::from_secs_f64(rng.range_f64(0.2, 3.0));
        let down = Duration::from_secs_f64(rng.range_f64(0.05, 1.5));
        s.pump(drive);
        let was_moving = s.moving();
        let killed = Instant::now();
        s.kill9(role);
        s.pump(down);
        if role == Role::Planner {
            // The shim holds the base alone until the planner is back: wait for it to stop (the
            // restarted planner would command zero itself).
            assert!(s.wait_base_at_rest(Duration::from_secs(20)), "kill {k}: the base did not stop");
            s.pump(Duration::from_millis(100));
            if let Some(stop) = s.watchdog_stop_after(killed).filter(watchdog_tripped) {
                let after = stop.command_age_ns as f64 * 1e-9;
                assert!(
                    after <= CMD_TIMEOUT_S + WORST_BRAKING_S + 0.5,
                    "kill {k}: at rest {after} s after the last command"
                );
                watchdog_stops.push(after);
            }
        }
        let generation = s.restart(role);
        s.wait_up(role, generation);
        counts[match role {
            Role::Sim => 0,
            Role::Planner => 1,
            Role::Shim => 2,
        }] += 1;
        eprintln!(
            "kill {k:2}: {:15} after {:.2} s of driving (moving: {was_moving}), down {:.2} s, restart {generation}",
            role.bin(),
            drive.as_secs_f64(),
            down.as_secs_f64()
        );
        let recovered = s.drive_on(UP);
        assert!(
            recovered,
            "kill {k} ({role:?}): the stack did not drive again: {:?} {:?}\n{}",
            s.status(),
            s.drive(),
            s.log_text(Role::Planner)
        );
        let collisions = s.collisions();
        assert!(collisions.is_empty(), "kill {k} ({role:?}): collision {collisions:?}");
    }
    s.pump(Duration::from_secs(1));
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died on its own");
    }
    let panics = s.panics();
    assert!(panics.is_empty(), "panics: {panics:?}");
    let collisions = s.collisions();
    assert!(collisions.is_empty(), "collisions: {collisions:?}");
    let clearance = s.min_clearance();
    assert!(clearance > 0.0, "odometry (ground truth) touched an obstacle: {clearance}");
    eprintln!(
        "{kills} kills (sim {}, planner {}, shim {}) in {:.0} s, seed {seed}: no collision, min clearance {clearance:.3} m; \
         watchdog stops after planner kills at {:?} s",
        counts[0],
        counts[1],
        counts[2],
        started.elapsed().as_secs_f64(),
        watchdog_stops.iter().map(|v| (v * 1000.0).round() / 1000.0).collect::<Vec<_>>()
    );
}
