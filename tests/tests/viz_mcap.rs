//! MCAP written by the project, read back by readers it did not write: the `mcap` crate's and
//! the Python `mcap` package's. A real lockstep run (`sim-feeder run --record --mcap`) gives the
//! source log; `pgap-topic mcap` converts it too; both MCAP files must hold the channels, schema
//! names and encodings of `pgap_topic::viz` and as many messages as the log says.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use foxglove::Decode;
use interfaces::log::{LogMessage, LogReader};
use interfaces::topics::TopicId;
use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;

/// One channel as a reader sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Seen {
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    count: u64,
}

/// Channels of an MCAP file, read with the `mcap` crate; also decodes the first scan.
fn read_with_mcap_crate(path: &Path) -> (BTreeMap<String, Seen>, Option<foxglove::schemas::LaserScan>) {
    let bytes = std::fs::read(path).unwrap();
    let mut channels: BTreeMap<String, Seen> = BTreeMap::new();
    let mut first_scan = None;
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let schema = m.channel.schema.as_ref();
        let e = channels.entry(m.channel.topic.clone()).or_insert_with(|| Seen {
            schema: schema.map(|s| s.name.clone()).unwrap_or_default(),
            schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
            message_encoding: m.channel.message_encoding.clone(),
            count: 0,
        });
        e.count += 1;
        if m.channel.topic == "/scan" && first_scan.is_none() {
            first_scan = Some(foxglove::schemas::LaserScan::decode(&m.data[..]).expect("a protobuf LaserScan"));
        }
    }
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
    let total: u64 = channels.values().map(|c| c.count).sum();
    assert_eq!(summary.stats.expect("statistics").message_count, total, "statistics of {}", path.display());
    (channels, first_scan)
}

/// Per-topic message counts of a log, and its first scan's beam count.
fn log_counts(path: &Path) -> (BTreeMap<TopicId, u64>, u32) {
    let mut counts = BTreeMap::new();
    let mut beams = 0;
    for f in LogReader::open(path).unwrap() {
        let f = f.unwrap();
        if let (LogMessage::Scan(s), 0) = (&f.message, beams) {
            beams = s.beam_count;
        }
        *counts.entry(f.message.topic()).or_insert(0u64) += 1;
    }
    (counts, beams)
}

/// What the log's counts imply for every channel.
fn expected(counts: &BTreeMap<TopicId, u64>) -> BTreeMap<String, (&'static str, &'static str, &'static str, u64)> {
    let n = |t| counts.get(&t).copied().unwrap_or(0);
    let mut e = BTreeMap::new();
    let pb = |name, count| (name, "protobuf", "protobuf", count);
    e.insert("/scan".to_owned(), pb("foxglove.LaserScan", n(TopicId::Scan)));
    e.insert("/tf".to_owned(), pb("foxglove.FrameTransforms", n(TopicId::Scan) + n(TopicId::Odom)));
    e.insert("/planner/trajectory".to_owned(), pb("foxglove.PosesInFrame", n(TopicId::Trajectory)));
    e.insert("/goal".to_owned(), pb("foxglove.PoseInFrame", n(TopicId::Goal)));
    e.insert("/planner/gaps".to_owned(), pb("foxglove.SceneUpdate", n(TopicId::Gaps)));
    e.insert("/planner/global_path".to_owned(), pb("foxglove.PosesInFrame", n(TopicId::GlobalPath)));
    e.insert("/map".to_owned(), pb("foxglove.Grid", 1));
    for t in TopicId::ALL {
        if t != TopicId::Scan {
            e.insert(format!("/{}", t.name()), (t.type_name(), "jsonschema", "json", n(t)));
        }
    }
    // A channel without messages is not in the file (readers see channels through messages).
    e.retain(|_, v| v.3 > 0);
    e
}

fn assert_channels(what: &str, seen: &BTreeMap<String, Seen>, want: &BTreeMap<String, (&str, &str, &str, u64)>) {
    let got: BTreeMap<String, (&str, &str, &str, u64)> = seen
        .iter()
        .map(|(k, s)| (k.clone(), (&s.schema[..], &s.schema_encoding[..], &s.message_encoding[..], s.count)))
        .collect();
    assert_eq!(&got, want, "{what}: channels (schema, schema encoding, message encoding, count)");
}

#[test]
fn mcap_of_a_lockstep_run_reads_back_with_the_mcap_crate_and_python() {
    let td = TestDomain::new("vizmc");
    let dir = Scratch::new("vizmcap");
    let (log, direct, converted) = (dir.0.join("run.pgaplog"), dir.0.join("direct.mcap"), dir.0.join("converted.mcap"));
    let scenarios = pgap_tests::repo_root().join("worlds/scenarios.csv");
    let o = td
        .command("sim-feeder")
        .args(["run", "--family", "sector", "--seed", "0", "--robot", "holonomic", "--timeout", "8"])
        .arg("--scenarios")
        .arg(&scenarios)
        .arg("--out")
        .arg(dir.0.join("out"))
        .arg("--record")
        .arg(&log)
        .arg("--mcap")
        .arg(&direct)
        .output()
        .unwrap();
    let result: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.0.join("out/result.json"))
            .unwrap_or_else(|e| panic!("no result.json ({e}): {}", String::from_utf8_lossy(&o.stderr))),
    )
    .unwrap();
    assert_eq!(result["record"]["mcap"], direct.display().to_string(), "{result}");
    assert!(result["record"]["error"].is_null(), "{result}");

    let o = td.command("pgap-topic").arg("mcap").arg(&log).arg(&converted).output().unwrap();
    assert!(o.status.success(), "pgap-topic mcap: {}", String::from_utf8_lossy(&o.stderr));

    let (counts, beams) = log_counts(&log);
    assert!(counts.get(&TopicId::Scan).copied().unwrap_or(0) > 10, "a run of scans: {counts:?}");
    assert!(
        counts.contains_key(&TopicId::PlannerStatus)
            && counts.contains_key(&TopicId::Gaps)
            && counts.contains_key(&TopicId::GlobalPath),
        "{counts:?}"
    );
    let want = expected(&counts);
    for (what, path) in [("sim-feeder run --mcap", &direct), ("pgap-topic mcap", &converted)] {
        let (seen, scan) = read_with_mcap_crate(path);
        assert_channels(what, &seen, &want);
        let scan = scan.expect("a scan");
        assert_eq!(scan.ranges.len(), beams as usize, "{what}: every beam of the scan");
        assert_eq!(scan.frame_id, "lidar");
        assert!(scan.ranges.iter().any(|r| r.is_finite() && *r > 0.0), "{what}: returns in the scan");
    }

    // The Python reader.
    let script = pgap_tests::repo_root().join("tests/python/mcap_summary.py");
    let has_module = Command::new("python3").args(["-c", "import mcap"]).output().is_ok_and(|o| o.status.success());
    if !has_module {
        let msg = "the Python `mcap` package is missing (`python3 -m pip install mcap`, as .ci/run does)";
        assert!(std::env::var_os("PGAP_REQUIRE_PYTHON_MCAP").is_none(), "{msg}");
        eprintln!("SKIPPED the Python reader: {msg}");
        return;
    }
    let o = Command::new("python3").arg(&script).arg(&converted).output().unwrap();
    assert!(o.status.success(), "python mcap: {}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let seen: BTreeMap<String, Seen> = v["channels"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, c)| {
            let s = |f: &str| c[f].as_str().unwrap().to_owned();
            let seen = Seen {
                schema: s("schema"),
                schema_encoding: s("schema_encoding"),
                message_encoding: s("message_encoding"),
                count: c["count"].as_u64().unwrap(),
            };
            (k.clone(), seen)
        })
        .collect();
    assert_channels("Python mcap", &seen, &want);
    assert_eq!(v["statistics_messages"].as_u64(), Some(want.values().map(|c| c.3).sum()), "{v}");
}

#[test]
fn a_truncated_log_converts_what_it_has_and_names_the_file() {
    let td = TestDomain::new("viztr");
    let dir = Scratch::new("viztrunc");
    let log = dir.0.join("cut.pgaplog");
    let mut w = interfaces::log::LogWriter::create(&log, &interfaces::log::LogHeader::new("test", "d")).unwrap();
    for i in 0..5u64 {
        let odom = interfaces::msg::Odometry { stamp_ns: i * 100_000_000, seq: i, ..Default::default() };
        w.write(TopicId::Odom, odom.stamp_ns, &odom).unwrap();
    }
    drop(w.into_inner().unwrap());
    let bytes = std::fs::read(&log).unwrap();
    std::fs::write(&log, &bytes[..bytes.len() - 3]).unwrap();
    let out = dir.0.join("cut.mcap");
    let o = td.command("pgap-topic").arg("mcap").arg(&log).arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cut.pgaplog") && err.contains("truncated"), "{err}");
    let (seen, _) = read_with_mcap_crate(&out);
    assert_eq!(seen["/pgap/odom"].count, 4, "the frames before the cut are kept");

    let o = td.command("pgap-topic").arg("mcap").arg(dir.0.join("none.pgaplog")).arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("none.pgaplog"), "{err}");
}
