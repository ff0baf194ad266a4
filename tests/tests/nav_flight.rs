//! planner-service's flight recorder: on SIGUSR1 (and on an aborted goal) it writes the last
//! seconds of its inputs and outputs as a log that `planner-service replay` reads.

use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::log::{LogMessage, LogReader};
use interfaces::msg::*;
use interfaces::{Ipc, topics};
use pgap_tests::TestDomain;

fn scan(stamp_ns: u64, seq: u64) -> LaserScan {
    pgap_tests::ring_scan(stamp_ns, seq, 2.0)
}

#[test]
fn sigusr1_writes_a_replayable_log_of_the_last_seconds() {
    let mut td = TestDomain::new("flight");
    let dir = td.domain().root().join("incidents");
    let child = td.spawn(
        td.command("planner-service").arg("--set").arg(format!("flight_recorder.directory=\"{}\"", dir.display())),
    );
    let pid = child.id() as i32;
    let ipc = Ipc::open(td.domain(), "flight-test").unwrap();
    let scans = ipc.publisher(&topics::SCAN).unwrap();
    let odom = ipc.publisher(&topics::ODOM).unwrap();
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    let mut cycles = 0u64;
    let started = Instant::now();
    // Feed it for a while so the ring holds something.
    while started.elapsed() < Duration::from_secs(3) || cycles < 20 {
        assert!(started.elapsed() < Duration::from_secs(60), "planner-service does not cycle");
        let now = wall_now_ns();
        let s = scan(now, cycles);
        scans.publish_with(|m| *m = s).unwrap();
        odom.publish(&Odometry { stamp_ns: now, ..Default::default() }).unwrap();
        status.drain(|st| cycles = st.cycle).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGUSR1) }, 0);
    let log = pgap_tests::eventually(Duration::from_secs(20), || {
        std::fs::read_dir(&dir)
            .ok()?
            .flatten()
            .map(|e| e.path())
            .find(|p| p.extension().is_some_and(|x| x == "pgaplog"))
    })
    .expect("an incident log appears");
    // The writer may still be flushing: wait until it parses whole.
    let frames = pgap_tests::eventually(Duration::from_secs(10), || {
        let r = LogReader::open(&log).ok()?;
        let frames: Result<Vec<_>, _> = r.collect();
        frames.ok()
    })
    .expect("the log reads back");
    let statuses = frames.iter().filter(|f| matches!(f.message, LogMessage::PlannerStatus(_))).count();
    let scans_in = frames.iter().filter(|f| matches!(f.message, LogMessage::Scan(_))).count();
    let cmds = frames.iter().filter(|f| matches!(f.message, LogMessage::CmdVel(_))).count();
    assert!(statuses >= 20 && cmds == statuses, "{statuses} statuses, {cmds} commands");
    assert!(scans_in >= 10, "{scans_in} scans");
    assert!(LogReader::open(&log).unwrap().header().note.contains("signal"));
    // And the replay tool reads it (this log starts mid-run, so only the reading is checked).
    let out = td.command("planner-service").arg("replay").arg(&log).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("replayed") && text.contains("cycles"), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
}
