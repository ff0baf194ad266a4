//! planner-service with `[clock] trigger = "scan"`: each arriving scan starts a cycle at once
//! (through the scan topic's arrival event, no polling), and without scans the period acts as a
//! watchdog, so the cycles go on and find the sensor stale.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, Publisher, Subscriber, topics};
use pgap_tests::TestDomain;

/// A 360-degree scan of a ring of obstacles 2.5 m away.
fn scan(stamp_ns: u64, seq: u64) -> LaserScan {
    let mut s = pgap_tests::full_turn_scan(stamp_ns, seq, 720);
    s.ranges[..720].fill(2.5);
    s
}

struct Feed {
    scans: Publisher<LaserScan>,
    odom: Publisher<Odometry>,
    status: Subscriber<PlannerStatus>,
    seq: u64,
    statuses: Vec<PlannerStatus>,
}

impl Feed {
    /// For `secs`: odometry every 10 ms, a scan every `scan_every` (none if `None`); returns the
    /// stamps of the scans published.
    fn run(&mut self, secs: f64, scan_every: Option<Duration>) -> Vec<u64> {
        let mut sent = Vec::new();
        let started = Instant::now();
        let mut next_scan = started;
        while started.elapsed() < Duration::from_secs_f64(secs) {
            self.seq += 1;
            let now = wall_now_ns();
            self.odom.publish(&Odometry { stamp_ns: now, seq: self.seq, ..Default::default() }).unwrap();
            if let Some(every) = scan_every
                && Instant::now() >= next_scan
            {
                next_scan += every;
                let s = scan(wall_now_ns(), self.seq);
                self.scans.publish_with(|m| *m = s).unwrap();
                sent.push(s.stamp_ns);
            }
            let statuses = &mut self.statuses;
            self.status.drain(|s| statuses.push(*s)).unwrap();
            std::thread::sleep(Duration::from_millis(2));
        }
        sent
    }
}

#[test]
fn scans_start_the_cycles_and_the_period_is_their_watchdog() {
    let mut td = TestDomain::new("strig");
    td.spawn(td.command("planner-service").args(["--set", "rate_hz=20", "--set", "clock.trigger=\"scan\""]));
    let ipc = Ipc::open(td.domain(), "scan-trigger-test").unwrap();
    let mut feed = Feed {
        scans: ipc.publisher(&topics::SCAN).unwrap(),
        odom: ipc.publisher(&topics::ODOM).unwrap(),
        status: ipc.subscriber(&topics::PLANNER_STATUS).unwrap(),
        seq: 0,
        statuses: Vec::new(),
    };
    let started = Instant::now();
    while feed.statuses.is_empty() {
        feed.run(0.2, Some(Duration::from_millis(50)));
        assert!(started.elapsed() < Duration::from_secs(60), "planner-service did not start");
    }

    // Scans every 30 ms, faster than the 20 Hz period: a cycle for each, each planning with the
    // scan that started it (a 20 Hz timer would run 36 cycles in this time and skip scans).
    feed.statuses.clear();
    let sent = feed.run(2.0, Some(Duration::from_millis(30)));
    let cycles = feed.statuses.len();
    let used: BTreeSet<u64> = feed
        .statuses
        .iter()
        .filter(|s| s.scan_age_ns != u64::MAX)
        .map(|s| s.stamp_ns.saturating_sub(s.scan_age_ns.min(s.stamp_ns)))
        .collect();
    let seen = sent.iter().filter(|t| used.iter().any(|u| u.abs_diff(**t) < 20_000_000)).count();
    assert!(cycles as f64 >= 0.8 * sent.len() as f64, "{cycles} cycles for {} scans", sent.len());
    assert!(seen as f64 >= 0.8 * sent.len() as f64, "{seen} of {} scans planned with", sent.len());
    // The age at the command is the wake-up plus the cycle, far below the period (a timer's
    // cycle would find a scan up to a whole period old, 25 ms on average).
    let mut ages: Vec<u64> = feed.statuses.iter().map(|s| s.scan_age_ns).filter(|a| *a != u64::MAX).collect();
    ages.sort_unstable();
    let median = ages[ages.len() / 2];
    assert!(median < 10_000_000, "median scan age at the command {median} ns");

    // No scans: the watchdog runs a cycle every 75 ms (1.5 periods) and the sensor is stale.
    feed.statuses.clear();
    feed.run(1.5, None);
    let n = feed.statuses.len();
    assert!((12..=30).contains(&n), "{n} watchdog cycles in 1.5 s");
    let last = feed.statuses.last().unwrap();
    assert_eq!(last.planner_state(), Some(PlannerState::SensorStale), "{last:?}");
    assert_eq!(last.heap_allocs_after_warmup, 0, "{last:?}");
}
