//! The live view: `pgap-topic foxglove` in the domain of a lockstep run (the real planner-service,
//! `sim-feeder run --attach`), and a plain WebSocket client speaking the Foxglove protocol
//! (`foxglove.websocket.v1`, which the SDK names `foxglove.sdk.v1`; written here from the
//! protocol's specification) that subscribes to the scan, the gaps, the map and the planner status
//! and decodes what it receives.

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use foxglove::Decode;
use pgap_tests::TestDomain;
use pgap_tests::sim::Scratch;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Socket = WebSocket<MaybeTlsStream<TcpStream>>;

/// Connects offering the protocol under both its names, as the Foxglove app does: the spec's
/// `foxglove.websocket.v1` and `foxglove.sdk.v1`, the name the official SDK's server accepts (the
/// same protocol, renamed when the SDK replaced the ws-protocol libraries).
fn connect(port: u16) -> Socket {
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.websocket.v1, foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::connect(req).expect("a WebSocket connection");
    assert_eq!(resp.headers().get("Sec-WebSocket-Protocol").map(|v| v.to_str().unwrap()), Some("foxglove.sdk.v1"));
    if let MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    }
    ws
}

/// Reads one message, `None` on a read timeout.
fn read(ws: &mut Socket) -> Option<Message> {
    match ws.read() {
        Ok(m) => Some(m),
        Err(tungstenite::Error::Io(e))
            if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) =>
        {
            None
        }
        Err(e) => panic!("WebSocket: {e}"),
    }
}

/// A binary `messageData` frame: opcode 0x01, subscription id u32, log time u64, payload.
fn message_data(b: &[u8]) -> Option<(u32, u64, &[u8])> {
    if b.len() < 13 || b[0] != 0x01 {
        return None;
    }
    Some((u32::from_le_bytes(b[1..5].try_into().ok()?), u64::from_le_bytes(b[5..13].try_into().ok()?), &b[13..]))
}

#[test]
fn a_foxglove_client_receives_decodable_scans_gaps_and_status_of_a_live_lockstep_run() {
    let mut td = TestDomain::new("vizlv");
    let dir = Scratch::new("vizlive");
    let worlds = pgap_tests::repo_root().join("worlds");
    let known = worlds.join("sector_known.yaml");
    let toml_str = |p: &std::path::Path| format!("{:?}", p.display().to_string());
    let mut planner = td.command("planner-service");
    planner
        .args(["--preset", "holonomic", "--set", "clock.mode=\"lockstep\""])
        .args(["--set", &format!("global.known_map={}", toml_str(&known))])
        .args(["--set", &format!("flight_recorder.directory={}", toml_str(&dir.0.join("incidents")))])
        .stderr(std::fs::File::create(dir.0.join("planner.log")).unwrap());
    td.spawn(&mut planner);

    let mut bridge = td.command("pgap-topic");
    bridge
        .args(["foxglove", "--port", "0", "--map"])
        .arg(&known)
        .stderr(std::fs::File::create(dir.0.join("bridge.log")).unwrap());
    let lines = td.spawn_lines(&mut bridge);
    let line = lines.wait_for(Duration::from_secs(10), |l| l.contains("ws://")).expect("the server's address");
    let port: u16 = line.split("ws://127.0.0.1:").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();

    let mut ws = connect(port);
    // serverInfo, then the advertisements of every channel.
    let mut channels: BTreeMap<String, (u64, String)> = BTreeMap::new();
    let mut json_schemas: BTreeMap<String, serde_json::Value> = BTreeMap::new();
    let mut server_info = None;
    let deadline = Instant::now() + Duration::from_secs(5);
    while (server_info.is_none() || !channels.contains_key("/scan")) && Instant::now() < deadline {
        let Some(Message::Text(t)) = read(&mut ws) else { continue };
        let v: serde_json::Value = serde_json::from_str(&t).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => server_info = Some(v),
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    let name = c["topic"].as_str().unwrap().to_owned();
                    if c["schemaEncoding"] == "jsonschema" {
                        json_schemas.insert(name.clone(), serde_json::from_str(c["schema"].as_str().unwrap()).unwrap());
                    }
                    channels.insert(name, (c["id"].as_u64().unwrap(), c["schemaName"].as_str().unwrap().to_owned()));
                }
            }
            _ => {}
        }
    }
    assert!(server_info.is_some(), "no serverInfo");
    for (topic, schema) in [
        ("/scan", "foxglove.LaserScan"),
        ("/tf", "foxglove.FrameTransforms"),
        ("/map", "foxglove.Grid"),
        ("/planner/gaps", "foxglove.SceneUpdate"),
        ("/pgap/gaps", "pgap::Gaps.v1"),
        ("/planner/global_path", "foxglove.PosesInFrame"),
        ("/pgap/planner_status", interfaces::topics::TopicId::PlannerStatus.type_name()),
    ] {
        assert_eq!(channels.get(topic).map(|c| &c.1[..]), Some(schema), "{topic} advertised: {channels:?}");
    }
    check_layout(&channels, &json_schemas);
    let subscribe = |topics: &[(u32, &str)]| {
        let subs: Vec<_> =
            topics.iter().map(|(id, t)| serde_json::json!({"id": id, "channelId": channels[*t].0})).collect();
        serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string()
    };
    const SCAN: u32 = 1;
    const STATUS: u32 = 2;
    const MAP: u32 = 3;
    const GAPS: u32 = 4;
    const GAPS_JSON: u32 = 5;
    ws.send(Message::text(subscribe(&[
        (SCAN, "/scan"),
        (STATUS, "/pgap/planner_status"),
        (MAP, "/map"),
        (GAPS, "/planner/gaps"),
        (GAPS_JSON, "/pgap/gaps"),
    ])))
    .unwrap();

    // The run starts once subscribed, so that the client sees it from its first scan. The bridge
    // drains 4-sample buffers every 10 ms and lockstep does not wait for it, so what it forwards
    // grows with the run's wall time, not its simulated time: 30 s simulated (the goal is 81 s
    // away) last long enough for 20 of each at 200x and more.
    let scenarios = worlds.join("scenarios.csv");
    let mut run = td.command("sim-feeder");
    run.args(["run", "--attach", "--participants", "planner", "--robot", "holonomic", "--family", "sector"])
        .args(["--seed", "0", "--timeout", "30"])
        .arg("--scenarios")
        .arg(&scenarios)
        .arg("--out")
        .arg(dir.0.join("out"))
        .stdout(std::process::Stdio::null());
    td.spawn(&mut run);

    let (mut scans, mut statuses, mut maps, mut scenes, mut gaps) = (Vec::new(), Vec::new(), 0, Vec::new(), Vec::new());
    // Lockstep runs as fast as the planner computes and never waits for the bridge, which then
    // loses samples (counted, not waited for): read until enough arrived or the run is over.
    let deadline = Instant::now() + Duration::from_secs(25);
    let mut over: Option<Instant> = None;
    while (scans.len() < 20 || statuses.len() < 20 || maps == 0 || gaps.len() < 20)
        && Instant::now() < deadline
        && over.is_none_or(|t| t.elapsed() < Duration::from_secs(2))
    {
        if over.is_none() && td.children().last_mut().unwrap().try_wait().unwrap().is_some() {
            over = Some(Instant::now());
        }
        let Some(Message::Binary(b)) = read(&mut ws) else { continue };
        let Some((sub, _, payload)) = message_data(&b) else { continue };
        match sub {
            SCAN => scans.push(foxglove::schemas::LaserScan::decode(payload).expect("a protobuf LaserScan")),
            STATUS => statuses.push(serde_json::from_slice::<serde_json::Value>(payload).expect("JSON status")),
            MAP => {
                let g = foxglove::schemas::Grid::decode(payload).expect("a protobuf Grid");
                assert_eq!((g.cell_stride, g.row_stride), (1, g.column_count), "one byte per cell");
                assert_eq!(g.data.len() % g.column_count as usize, 0, "whole rows");
                assert!(g.column_count > 10 && !g.data.is_empty(), "a map grid");
                maps += 1;
            }
            GAPS => scenes.push(foxglove::schemas::SceneUpdate::decode(payload).expect("a protobuf SceneUpdate")),
            GAPS_JSON => gaps.push(serde_json::from_slice::<serde_json::Value>(payload).expect("JSON gaps")),
            other => panic!("a message of subscription {other}, never asked for"),
        }
    }
    assert!(scans.len() >= 20, "scans received: {}", scans.len());
    assert!(statuses.len() >= 20, "statuses received: {}", statuses.len());
    let beams = scans[0].ranges.len();
    assert!(beams >= 100, "a full scan: {beams} beams");
    for s in &scans {
        assert_eq!((s.frame_id.as_str(), s.ranges.len()), ("lidar", beams));
        assert!(s.end_angle > s.start_angle);
        // Inside the sector world something is always within the lidar's range.
        assert!(s.ranges.iter().any(|r| r.is_finite() && *r > 0.0));
    }
    let stamps: Vec<u64> = statuses.iter().map(|s| s["cycle"].as_u64().unwrap()).collect();
    assert!(stamps.windows(2).all(|w| w[0] < w[1]), "cycles in order: {stamps:?}");
    assert!(statuses.iter().any(|s| s["state_name"] != "idle"), "the planner took the goal: {statuses:?}");

    // The gaps: the scene of each cycle (in order on its channel) has one entity per gap of the
    // raw message, and as many gaps as the planner's status reported for that cycle.
    let status_of: BTreeMap<u64, &serde_json::Value> =
        statuses.iter().map(|s| (s["cycle"].as_u64().unwrap(), s)).collect();
    let n = scenes.len().min(gaps.len());
    assert!(n >= 5, "gap messages: {} scenes, {} raw", scenes.len(), gaps.len());
    eprintln!("received {} scans, {} statuses, {} maps, {n} gap cycles", scans.len(), statuses.len(), maps);
    let (mut compared, mut with_gaps) = (0, 0);
    for (scene, raw) in scenes.iter().zip(&gaps).take(n) {
        let count = raw["gap_count"].as_u64().unwrap();
        let cycle = raw["cycle"].as_u64().unwrap();
        assert_eq!(raw["gaps"].as_array().unwrap().len() as u64, count);
        assert_eq!(scene.entities.len() as u64, count, "cycle {cycle}: one entity per gap");
        assert_eq!(scene.deletions.len(), 1, "each cycle replaces the previous one's gaps");
        for (k, e) in scene.entities.iter().enumerate() {
            assert_eq!((e.id.as_str(), e.frame_id.as_str()), (format!("gap/{k}").as_str(), "odom"));
            assert_eq!(e.lines.len(), 2, "sides and mouth");
            assert_eq!(e.lines[0].points.len(), 3, "right side, origin, left side");
            assert_eq!(e.spheres.len(), 1, "the local goal");
            assert!(e.metadata.iter().any(|kv| kv.key == "cycle" && kv.value == cycle.to_string()));
        }
        with_gaps += usize::from(count > 0);
        if let Some(s) = status_of.get(&cycle) {
            compared += 1;
            if count > 0 {
                assert_eq!(s["gaps"].as_u64().unwrap().min(64), count, "cycle {cycle}: status {s}");
            }
        }
    }
    assert!(with_gaps > 0, "the planner found gaps in some cycle");
    assert!(compared > 0, "the status of some gap cycle was received");
}

/// Every topic of docs/foxglove-layout.json is a channel the server advertises, and every message
/// path of its panels (`/pgap/odom.twist.v_x`) a field of the channel's JSON schema.
fn check_layout(channels: &BTreeMap<String, (u64, String)>, json_schemas: &BTreeMap<String, serde_json::Value>) {
    let layout: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(pgap_tests::repo_root().join("docs/foxglove-layout.json")).unwrap(),
    )
    .expect("the layout is JSON");
    let mut paths = Vec::new();
    fn walk(v: &serde_json::Value, paths: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(o) => {
                for (k, v) in o {
                    match (k.as_str(), v) {
                        ("topicPath" | "value", serde_json::Value::String(p)) if p.starts_with('/') => {
                            paths.push(p.clone())
                        }
                        ("topics", serde_json::Value::Object(t)) => paths.extend(t.keys().cloned()),
                        _ => walk(v, paths),
                    }
                }
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| walk(v, paths)),
            _ => {}
        }
    }
    walk(&layout, &mut paths);
    assert!(paths.len() >= 8, "the layout's topics and message paths: {paths:?}");
    for p in &paths {
        let (topic, field) = match p.split_once('.') {
            Some((t, f)) => (t, Some(f)),
            None => (p.as_str(), None),
        };
        assert!(channels.contains_key(topic), "layout topic {topic} is not advertised: {channels:?}");
        if let Some(field) = field {
            let mut schema = &json_schemas[topic];
            for key in field.split('.') {
                schema = &schema["properties"][key];
                assert!(!schema.is_null(), "layout path {p}: no field {key} in the schema of {topic}");
            }
        }
    }
}
