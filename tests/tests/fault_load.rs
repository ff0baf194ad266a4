//! The stack under CPU load: two busy-looping stress processes saturate both cores while the
//! three real daemons run on the wall clock (none has a real-time priority in tests).
//!
//! - The planner keeps its cycle or counts each miss: every cycle whose compute time exceeded the
//!   period raises `deadline_overruns`, and cycles run plus overruns account for every period of
//!   the observed time (skipped periods count as overruns).
//! - The shim's watchdog still holds: freezing the planner (SIGSTOP) under load stops the base
//!   within the command timeout plus braking (generously bounded), and the frozen time shows up
//!   as overruns when it resumes.
//!
//! The main test prints p50/p99/max of the planner's compute time and the overruns over 6 s idle
//! and 8 s under load; `cycle_figures_idle_and_under_load` (ignored: it takes a minute) does the
//! same over `PGAP_LOAD_SECS` (default 30) seconds each.

use std::time::{Duration, Instant};

use interfaces::msg::{PlannerState, PlannerStatus};
use pgap_tests::fault::{CMD_TIMEOUT_S, GOAL, Role, Stack, UP, WORST_BRAKING_S, percentile, watchdog_tripped};

/// A stress process per core: `sh` busy-looping, killed (by pid) and reaped when dropped. Separate
/// processes, as a real co-located load would be, not threads sharing the test's scheduling.
struct Load {
    children: Vec<std::process::Child>,
}

impl Load {
    fn start(n: usize) -> Self {
        let children = (0..n)
            .map(|_| {
                std::process::Command::new("sh")
                    .args(["-c", "while :; do :; done"])
                    .stdin(std::process::Stdio::null())
                    .spawn()
                    .expect("spawn a stress process")
            })
            .collect();
        Self { children }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

const PERIOD_NS: u64 = 50_000_000; // planner-service default 20 Hz

/// Checks the statuses received in order: each overrunning cycle is counted, and every period of
/// the observed time is a cycle run or an overrun. Returns (cycles, overruns, periods).
fn check_accounting(statuses: &[PlannerStatus]) -> (u64, u64, f64) {
    assert!(statuses.len() > 20, "too few statuses: {}", statuses.len());
    for w in statuses.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!(b.cycle > a.cycle, "cycles out of order: {} then {}", a.cycle, b.cycle);
        assert!(b.deadline_overruns >= a.deadline_overruns);
        if b.cycle == a.cycle + 1 && b.compute_ns > PERIOD_NS {
            assert!(
                b.deadline_overruns > a.deadline_overruns,
                "an overrun of {} ns was not counted: {b:?}",
                b.compute_ns
            );
        }
        assert!(b.worst_compute_ns >= b.compute_ns);
    }
    let (first, last) = (statuses[0], statuses[statuses.len() - 1]);
    let cycles = last.cycle - first.cycle;
    let overruns = last.deadline_overruns - first.deadline_overruns;
    let periods = (last.stamp_ns - first.stamp_ns) as f64 / PERIOD_NS as f64;
    assert!(
        (cycles + overruns) as f64 >= 0.9 * periods - 2.0,
        "{cycles} cycles and {overruns} overruns in {periods:.0} periods: missed periods went uncounted"
    );
    (cycles, overruns, periods)
}

fn statuses_between(s: &Stack, from: Instant, to: Instant) -> Vec<PlannerStatus> {
    s.logs.status.iter().filter(|(t, _)| *t >= from && *t <= to).map(|(_, st)| *st).collect()
}

#[test]
fn under_full_cpu_load_overruns_are_counted_and_the_watchdog_still_stops_the_base() {
    let mut s = Stack::new("fload");
    s.start_all();
    s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot does not drive");
    // Idle figures first, then the same time with both cores saturated (figures printed, never
    // asserted on: the machine is shared; the accounting of overruns is asserted).
    let idle = drive_for(&mut s, Duration::from_secs(6));
    let load = Load::start(2);
    let loaded = drive_for(&mut s, Duration::from_secs(8));
    println!("planner-service cycle figures (rate 20 Hz, driving the Sector world):");
    figures("idle", &idle);
    figures("2 busy", &loaded);
    assert!(s.drive_on(UP), "not driving under load: {:?}", s.status());

    // Freeze the planner: the shim must stop the base by itself.
    let moving = s.drive().unwrap();
    let pid = s.pid(Role::Planner);
    let before = s.status().unwrap();
    let frozen = Instant::now();
    // SAFETY: kill(2) on our own child.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGSTOP) }, 0);
    let rest = s.wait_base_at_rest(Duration::from_secs(30));
    s.pump(Duration::from_millis(500));
    let frozen_s = frozen.elapsed().as_secs_f64();
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGCONT) }, 0);
    assert!(rest, "the base did not stop with the planner frozen: {:?}", s.odom());
    let stop = s.watchdog_stop_after(frozen).expect("a drive state at rest");
    let after_s = stop.command_age_ns as f64 * 1e-9;
    eprintln!(
        "under load, planner frozen while v={:.2} omega={:.2}: at rest {after_s:.3} s after the last command",
        moving.v_x, moving.omega
    );
    assert!(watchdog_tripped(&stop), "{stop:?}");
    assert!(after_s <= CMD_TIMEOUT_S + WORST_BRAKING_S + 1.0, "stopped {after_s} s after the last command");

    // Resumed: the frozen periods are counted as overruns, navigation goes on.
    let resumed = s.pump_until(UP, |s| s.status().is_some_and(|st| st.cycle > before.cycle + 5));
    assert!(resumed, "the planner did not resume");
    let after = s.status().unwrap();
    let counted = after.deadline_overruns - before.deadline_overruns;
    eprintln!("planner frozen {frozen_s:.2} s under load: {counted} overruns counted on resumption");
    assert!(counted as f64 >= 0.8 * frozen_s * 20.0 - 5.0, "{counted} overruns counted for {frozen_s:.1} s frozen");
    assert!(
        s.pump_until(UP, |s| s.status().is_some_and(|st| st.planner_state() == Some(PlannerState::Navigating))
            && s.moving()),
        "no navigation after the freeze: {:?}",
        s.status()
    );
    drop(load);
    for role in Role::ALL {
        assert!(s.alive(role), "{role:?} died");
    }
    assert!(s.collisions().is_empty(), "{:?}", s.collisions());
    assert!(s.panics().is_empty(), "{:?}", s.panics());
}

/// Keeps the robot driving for `d` (re-sending a goal when one ends); the statuses received.
fn drive_for(s: &mut Stack, d: Duration) -> Vec<PlannerStatus> {
    let from = Instant::now();
    while from.elapsed() < d {
        assert!(s.drive_on(UP), "the robot does not drive: {:?}", s.status());
        s.pump(Duration::from_millis(200));
    }
    statuses_between(s, from, Instant::now())
}

fn figures(label: &str, statuses: &[PlannerStatus]) {
    let mut compute: Vec<u64> = statuses.iter().map(|s| s.compute_ns).collect();
    let (cycles, overruns, periods) = check_accounting(statuses);
    let us = |v: u64| v as f64 / 1000.0;
    let p50 = percentile(&mut compute, 50.0);
    let p99 = percentile(&mut compute, 99.0);
    let max = *compute.iter().max().unwrap();
    let heap = statuses.last().unwrap().heap_allocs_after_warmup;
    println!(
        "{label:>10}: {n} cycles observed ({cycles} run, {periods:.0} periods), compute p50 {:.0} us, p99 {:.0} us, max {:.0} us, \
         deadline overruns {overruns}, heap allocs after warm-up {heap}",
        us(p50),
        us(p99),
        us(max),
        n = statuses.len()
    );
}

#[test]
#[ignore = "one minute of measurement; run with --run-ignored only and read its output"]
fn cycle_figures_idle_and_under_load() {
    let secs: u64 = std::env::var("PGAP_LOAD_SECS").ok().and_then(|v| v.parse().ok()).unwrap_or(30);
    let mut s = Stack::new("ffig");
    s.start_all();
    s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot does not drive");
    let idle = drive_for(&mut s, Duration::from_secs(secs));
    let load = Load::start(2);
    let loaded = drive_for(&mut s, Duration::from_secs(secs));
    drop(load);
    println!("planner-service cycle figures (rate 20 Hz, {secs} s each, driving the Sector world):");
    figures("idle", &idle);
    figures("2 busy", &loaded);
    assert!(s.collisions().is_empty());
}
