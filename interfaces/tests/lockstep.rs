//! The lockstep protocol between the simulator (master) and a participant, in two threads with a
//! node each, exactly as between processes.

use std::time::Duration;

use interfaces::clock::{CycleTimer, LockstepMaster, Participant, ParticipantSet};
use interfaces::{Domain, Ipc, ShutdownFlag};

fn test_domain(tag: &str) -> Domain {
    let name = format!("tl{}{tag}", std::process::id());
    Domain::new(&name, std::env::temp_dir().join(format!("pgap-it-{name}"))).unwrap()
}

#[test]
fn a_participant_runs_its_cycles_on_simulated_time_and_is_woken_only_for_them() {
    let domain = test_domain("a");
    let stop = ShutdownFlag::manual();
    let participant = std::thread::spawn({
        let (domain, stop) = (domain.clone(), stop.clone());
        move || {
            let ipc = Ipc::open(&domain, "participant").unwrap();
            // 20 ms period on a 10 ms step: a cycle every second tick.
            let mut timer = CycleTimer::lockstep(&ipc, Participant::Planner, Duration::from_millis(20)).unwrap();
            let mut times = Vec::new();
            while let Some(tick) = timer.wait(&stop).unwrap() {
                times.push(tick.now_ns);
                timer.done().unwrap();
            }
            times
        }
    });
    let ipc = Ipc::open(&domain, "master").unwrap();
    let step = Duration::from_millis(10);
    let mut master = LockstepMaster::new(&ipc, &[Participant::Planner], step, Duration::from_secs(10)).unwrap();
    // What the participant acknowledges, seen by a third party.
    let acks = ipc.subscriber(&interfaces::topics::SIM_ACK).unwrap();
    let mut acked = Vec::new();
    let t0 = 1_000_000_000u64;
    assert_eq!(master.start(t0, Duration::from_secs(20), &stop).unwrap(), ParticipantSet::EMPTY);
    let started = std::time::Instant::now();
    for k in 1..=100u64 {
        let report = master.tick(t0 + k * 10_000_000, &stop).unwrap();
        assert!(report.missing.is_empty(), "tick {k}: {}", report.missing);
        acks.drain(|a| acked.push((a.stamp_ns, a.next_due_ns))).unwrap();
    }
    eprintln!("100 lockstep ticks took {:?}", started.elapsed());
    stop.set();
    let times = participant.join().unwrap();
    domain.remove_leftovers();
    // Cycles at t0, t0 + 20 ms, ..., t0 + 1000 ms: every one on simulated time, none skipped.
    let expected: Vec<u64> = (0..=50).map(|i| t0 + i * 20_000_000).collect();
    assert_eq!(times, expected);
    // Woken and acknowledging only at its cycles, not at the ticks between them, each ack
    // announcing the next cycle.
    let expected_acks: Vec<(u64, u64)> = (0..=50).map(|i| (t0 + i * 20_000_000, t0 + (i + 1) * 20_000_000)).collect();
    assert_eq!(acked, expected_acks);
}

#[test]
fn a_missing_participant_is_reported_instead_of_hanging_the_simulation() {
    let domain = test_domain("m");
    let stop = ShutdownFlag::manual();
    let ipc = Ipc::open(&domain, "master").unwrap();
    let mut master = LockstepMaster::new(
        &ipc,
        &[Participant::Planner, Participant::DriverShim],
        Duration::from_millis(10),
        Duration::from_millis(200),
    )
    .unwrap();
    let missing = master.start(1, Duration::from_millis(300), &stop).unwrap();
    assert_eq!(missing, ParticipantSet::of(&[Participant::Planner, Participant::DriverShim]));
    let report = master.tick(2, &stop).unwrap();
    assert_eq!(report.missing.to_string(), "planner, driver-shim");
    master.forget(report.missing);
    assert!(master.tick(3, &stop).unwrap().missing.is_empty());
    domain.remove_leftovers();
}
