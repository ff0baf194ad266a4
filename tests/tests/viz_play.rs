//! `pgap-topic play` at a scaled pace into a domain where `pgap-topic record --mcap` records:
//! the play takes the log's span divided by the rate, and the MCAP the recorder writes holds the
//! played messages on the channels of `pgap_topic::viz` (read with the `mcap` crate).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use interfaces::log::LogReader;
use interfaces::topics::TopicId;
use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;

#[test]
fn play_at_twice_the_pace_into_record_mcap() {
    let dir = Scratch::new("vizplay");
    let log = dir.0.join("run.pgaplog");
    let o = TestDomain::new("vizpr")
        .command("sim-feeder")
        .args(["run", "--family", "sector", "--seed", "0", "--robot", "holonomic", "--timeout", "3"])
        .arg("--scenarios")
        .arg(pgap_tests::repo_root().join("worlds/scenarios.csv"))
        .arg("--out")
        .arg(dir.0.join("out"))
        .arg("--record")
        .arg(&log)
        .output()
        .unwrap();
    assert!(log.is_file(), "no log: {}", String::from_utf8_lossy(&o.stderr));
    let mut counts: BTreeMap<TopicId, u64> = BTreeMap::new();
    let (mut first, mut last) = (None, 0);
    for f in LogReader::open(&log).unwrap() {
        let f = f.unwrap();
        first.get_or_insert(f.recv_ns);
        last = f.recv_ns;
        *counts.entry(f.message.topic()).or_default() += 1;
    }
    let span_s = (last - first.unwrap()) as f64 * 1e-9;
    assert!(span_s > 2.0, "a log of the run: {span_s} s");

    let mut td = TestDomain::new("vizpl");
    let mcap_file = dir.0.join("played.mcap");
    let mut rec = td.command("pgap-topic");
    rec.args(["record", "--mcap", "--duration", "8"]).arg(&mcap_file);
    rec.stderr(std::fs::File::create(dir.0.join("record.log")).unwrap());
    td.spawn(&mut rec);
    std::thread::sleep(Duration::from_secs(1));

    let started = Instant::now();
    let o = td.command("pgap-topic").args(["play", "--rate", "2"]).arg(&log).output().unwrap();
    let took = started.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "play: {err}");
    let total: u64 = counts.values().sum();
    assert!(err.contains(&format!("published {total} messages")), "{err}");
    // The pace: the span at twice the speed, plus the half second play lingers at the end.
    let due = span_s / 2.0 + 0.5;
    assert!(took >= due - 0.1 && took < due + 2.0, "play took {took:.2} s, due {due:.2} s");

    let rec = td.children().last_mut().unwrap();
    let status = pgap_tests::eventually(Duration::from_secs(20), || rec.try_wait().unwrap()).expect("record stops");
    assert!(status.success(), "record: {}", std::fs::read_to_string(dir.0.join("record.log")).unwrap_or_default());
    let bytes = std::fs::read(&mcap_file).unwrap();
    let mut seen: BTreeMap<String, (String, u64)> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        seen.entry(m.channel.topic.clone()).or_insert((schema, 0)).1 += 1;
    }
    assert_eq!(seen.get("/scan").map(|s| &s.0[..]), Some("foxglove.LaserScan"), "{seen:?}");
    assert_eq!(seen.get("/planner/gaps").map(|s| &s.0[..]), Some("foxglove.SceneUpdate"), "{seen:?}");
    // A recorder on a loaded machine may lose samples (counted, never waited for): most arrive.
    for (topic, channel) in [(TopicId::Scan, "/scan"), (TopicId::Gaps, "/pgap/gaps"), (TopicId::Odom, "/pgap/odom")] {
        let (want, got) = (counts[&topic], seen.get(channel).map_or(0, |s| s.1));
        assert!(got <= want && got * 10 >= want * 8, "{channel}: {got} recorded of {want} played");
    }
}
