//! The pgap-topic binary against real daemons in isolated domains: a one-shot e-stop or goal
//! arrives and is confirmed or the command fails loudly; a one-shot message outlives the tool
//! until its subscriber reads it; automatic stamps work for every message; bad durations are
//! usage errors; `pub` stops cleanly on SIGINT and SIGTERM; `clean` removes a dead domain and
//! refuses a live one.

use std::io::Read;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

use interfaces::clock::wall_now_ns;
use interfaces::msg::*;
use interfaces::{Ipc, topics};
use pgap_tests::TestDomain;
use pgap_tests::shim::{ShimProbe, strip_ansi};

/// Upper bound for anything to start or finish on a loaded machine (not a timing assertion).
const UP: Duration = Duration::from_secs(30);

const ENGAGE: &str = r#"{"stamp_ns":0,"engage":1,"source":7}"#;
const RELEASE: &str = r#"{"stamp_ns":0,"engage":0,"source":7}"#;

fn goal_json(goal_id: u64) -> String {
    format!(
        r#"{{"stamp_ns":0,"goal_id":{goal_id},"x":3.0,"y":1.0,"yaw":0.0,"tolerance":0.5,"command":0,"_reserved":0}}"#
    )
}

fn topic(td: &TestDomain, args: &[&str]) -> Command {
    let mut c = td.command("pgap-topic");
    c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// Waits for `child` to exit while `each` runs every 10 ms; a child still running after [`UP`]
/// is killed and reported.
fn wait_while(child: &mut Child, mut each: impl FnMut()) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(start.elapsed() < UP, "pgap-topic did not exit within {UP:?}");
        each();
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn output_while(mut child: Child, each: impl FnMut()) -> Output {
    let status = wait_while(&mut child, each);
    let (mut stdout, mut stderr) = (Vec::new(), Vec::new());
    child.stdout.take().unwrap().read_to_end(&mut stdout).unwrap();
    child.stderr.take().unwrap().read_to_end(&mut stderr).unwrap();
    Output { status, stdout, stderr }
}

fn text(b: &[u8]) -> String {
    strip_ansi(&String::from_utf8_lossy(b))
}

#[test]
fn a_one_shot_estop_reaches_a_driving_shim_and_is_confirmed_by_its_drive_state() {
    let mut td = TestDomain::new("tpest");
    let mut probe = ShimProbe::new(&td);
    td.spawn(td.command("driver-shim").stdout(Stdio::null()).stderr(Stdio::null()));
    let moving = probe.wait_state(
        UP,
        |p| {
            p.send(0.4, 0.0);
        },
        |s| s.v_x == 0.4,
    );
    assert!(moving.is_some(), "the shim did not drive");
    // The issue's attack: five one-shot e-stops against a driving base, none of which arrived.
    for round in 0..5 {
        let child = topic(&td, &["pub", "estop", ENGAGE]).spawn().unwrap();
        let out = output_while(child, || {
            probe.send(0.4, 0.0);
            probe.poll();
        });
        let err = text(&out.stderr);
        assert!(out.status.success(), "round {round}: {err}");
        assert!(err.contains("e-stop engaged"), "{err}");
        // The confirmation is the shim's: its newest drive state (published before the tool
        // exited) shows the latch and no motion.
        probe.poll();
        let latched = *probe.state_log.last().expect("drive state");
        assert!(latched.flags & drive_flags::ESTOP_LATCHED != 0 && latched.v_x == 0.0, "{latched:?}");

        let child = topic(&td, &["pub", "estop", RELEASE]).spawn().unwrap();
        let out = output_while(child, || probe.poll());
        assert!(out.status.success(), "round {round}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains("e-stop released"));
        probe.poll();
        let released = *probe.state_log.last().expect("drive state");
        assert_eq!(released.flags & drive_flags::ESTOP_LATCHED, 0, "{released:?}");
    }
}

#[test]
fn without_a_receiver_or_its_confirmation_pub_fails_loudly() {
    let td = TestDomain::new("tpnone");
    // Nobody subscribes: nothing can be delivered.
    for (t, json) in [("estop", ENGAGE.to_owned()), ("goal", goal_json(3)), ("cmd_vel", cmd_json(0.2))] {
        let out = topic(&td, &["pub", t, &json, "--wait-subscriber", "0.3"]).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{t}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains("no subscriber of pgap/"), "{t}: {}", text(&out.stderr));
    }
    // The e-stop reaches a subscriber, but no driver-shim reports the latch.
    let ipc = Ipc::open(td.domain(), "bare-estop-reader").unwrap();
    let estop = ipc.subscriber(&topics::ESTOP).unwrap();
    let child = topic(&td, &["pub", "estop", ENGAGE, "--confirm-timeout", "0.5"]).spawn().unwrap();
    let mut got = 0;
    let out = output_while(child, || got += estop.drain(|_| {}).unwrap());
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("NOT confirmed: no pgap/drive_state"), "{}", text(&out.stderr));
    assert!(got > 0, "the e-stop was not delivered to the subscriber");
    // Told not to wait for a confirmation, the same succeeds.
    let child = topic(&td, &["pub", "estop", ENGAGE, "--no-confirm"]).spawn().unwrap();
    let out = output_while(child, || {
        let _ = estop.drain(|_| {});
    });
    assert!(out.status.success(), "{}", text(&out.stderr));
}

#[test]
fn a_goal_is_confirmed_by_the_planner_status_or_the_command_fails() {
    let mut td = TestDomain::new("tpgoal");
    let ipc = Ipc::open(td.domain(), "status-reader").unwrap();
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    td.spawn(td.command("planner-service").stdout(Stdio::null()).stderr(Stdio::null()));
    let mut last = PlannerStatus::default();
    pgap_tests::eventually(UP, || status.latest_into(&mut last).unwrap().then_some(())).expect("planner status");

    let out = topic(&td, &["pub", "goal", &goal_json(7)]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("the planner took goal 7"), "{}", text(&out.stderr));
    pgap_tests::eventually(UP, || (status.latest_into(&mut last).unwrap() && last.goal_id == 7).then_some(()))
        .expect("the status shows goal 7");

    // goal_id 0 is invalid: the planner counts the rejection, the tool reports it.
    let out = topic(&td, &["pub", "goal", &goal_json(0)]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("the planner rejected the goal"), "{}", text(&out.stderr));
    // A new goal, then the first id again: the planner ignores a recent id, which must not pass
    // for a delivered goal.
    assert!(topic(&td, &["pub", "goal", &goal_json(8)]).output().unwrap().status.success());
    let out = topic(&td, &["pub", "goal", &goal_json(7), "--confirm-timeout", "1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("ignored as a repeat"), "{}", text(&out.stderr));
}

fn cmd_json(v_x: f64) -> String {
    format!(r#"{{"stamp_ns":0,"seq":1,"v_x":{v_x},"v_y":0.0,"omega":0.0}}"#)
}

#[test]
fn a_one_shot_message_stays_until_a_subscriber_reading_at_50_hz_has_it() {
    let td = TestDomain::new("tpcmd");
    let ipc = Ipc::open(td.domain(), "cmd-reader").unwrap();
    let cmd = ipc.subscriber(&topics::CMD_VEL).unwrap();
    for round in 0..5 {
        let v = 0.1 * (round + 1) as f64;
        let mut child = topic(&td, &["pub", "cmd_vel", &cmd_json(v)]).spawn().unwrap();
        let mut got = Vec::new();
        // Read like driver-shim's cycle at 50 Hz.
        let status = wait_while(&mut child, || {
            std::thread::sleep(Duration::from_millis(10));
            cmd.drain(|c| got.push(*c)).unwrap();
        });
        assert!(status.success());
        assert_eq!(got.len(), 1, "round {round}: {got:?}");
        assert_eq!(got[0].v_x, v);
    }
}

#[test]
fn a_zero_stamp_is_replaced_even_when_the_message_has_infinite_ranges() {
    let td = TestDomain::new("tpstamp");
    let ipc = Ipc::open(td.domain(), "scan-reader").unwrap();
    let scan = ipc.subscriber(&topics::SCAN).unwrap();
    // 1e39 is beyond f32: the documented +inf "no return".
    let json = r#"{"stamp_ns":0,"seq":1,"mount_x":0.0,"mount_y":0.0,"mount_yaw":0.0,"angle_min":-0.5,
        "angle_increment":0.5,"range_min":0.05,"range_max":5.0,"beam_count":3,"ranges":[1e39,2.0,1e39]}"#;
    let before = wall_now_ns();
    let child = topic(&td, &["pub", "scan", json]).spawn().unwrap();
    let mut got = Vec::new();
    let out = output_while(child, || {
        scan.drain(|s| got.push(*s)).unwrap();
    });
    let after = wall_now_ns();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let s = got.first().expect("the scan arrived");
    assert!((before..=after).contains(&s.stamp_ns), "stamp {} not set by the tool", s.stamp_ns);
    assert_eq!(s.ranges[0], f32::INFINITY);
    assert_eq!(s.ranges[1], 2.0);
}

#[test]
fn bad_durations_and_rates_are_usage_errors_not_panics() {
    let td = TestDomain::new("tpdur");
    let cases: [&[&str]; 10] = [
        &["echo", "scan", "--timeout", "nan"],
        &["echo", "scan", "--timeout=-1"],
        &["echo", "scan", "--timeout", "1e300"],
        &["echo", "scan", "--timeout", "inf"],
        &["record", "x.pgaplog", "--duration=-1"],
        &["pub", "estop", ENGAGE, "--wait-subscriber", "1e300"],
        &["pub", "estop", ENGAGE, "--confirm-timeout", "nan"],
        &["pub", "cmd_vel", "{}", "--rate", "0"],
        &["pub", "cmd_vel", "{}", "--rate=-5"],
        &["pub", "cmd_vel", "{}", "--repeat", "0"],
    ];
    for args in cases {
        let out = topic(&td, args).output().unwrap();
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("invalid value") && !err.contains("panicked"), "{args:?}: {err}");
    }
    // Refused before joining the domain: no node was left behind.
    assert!(!td.domain().root().join("nodes").exists(), "a node was created");
}

#[test]
fn pub_stops_cleanly_on_sigint_and_sigterm() {
    let td = TestDomain::new("tpsig");
    let ipc = Ipc::open(td.domain(), "sig-reader").unwrap();
    let cmd = ipc.subscriber(&topics::CMD_VEL).unwrap();
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let mut child =
            topic(&td, &["pub", "cmd_vel", &cmd_json(0.1), "--repeat", "100000", "--rate", "20"]).spawn().unwrap();
        pgap_tests::eventually(UP, || (cmd.drain(|_| {}).unwrap() > 0).then_some(())).expect("publishing");
        // SAFETY: signalling our own child.
        assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
        let status = wait_while(&mut child, || {
            let _ = cmd.drain(|_| {});
        });
        assert_eq!(status.code(), Some(130), "signal {sig}: {status:?}");
        // A process that died of the signal would have left its node for cleanup.
        assert_eq!(ipc.cleanup_dead_nodes().cleaned, 0, "signal {sig}: pgap-topic left a dead node");
    }
}

fn segments(td: &TestDomain) -> Vec<String> {
    let prefix = td.domain().prefix();
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

#[test]
fn clean_removes_a_dead_domain_entirely_and_refuses_a_live_one() {
    let mut td = TestDomain::new("tpclean");
    // After a normal exit only the management segment and empty directories remain.
    let out = topic(&td, &["echo", "drive_state", "--timeout", "0.2"]).output().unwrap();
    assert!(out.status.success());
    let left = segments(&td);
    assert!(left.len() == 1 && left[0].ends_with(".global_mgmt"), "{left:?}");
    assert!(td.domain().root().join("nodes").is_dir());
    let out = topic(&td, &["clean"]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(segments(&td).is_empty() && !td.domain().root().exists(), "{}", text(&out.stdout));

    // A live process: refused, naming it, and nothing of it removed. The publisher's first
    // message arriving shows that its segments exist.
    let ipc = Ipc::open(td.domain(), "live-peer").unwrap();
    let sub = ipc.subscriber(&topics::CMD_VEL).unwrap();
    let publisher = td.spawn(td.command("pgap-topic").stdout(Stdio::null()).stderr(Stdio::null()).args([
        "pub",
        "cmd_vel",
        &cmd_json(0.1),
        "--repeat",
        "100000",
        "--rate",
        "20",
    ]));
    let pub_pid = publisher.id();
    pgap_tests::eventually(UP, || (sub.drain(|_| {}).unwrap() > 0).then_some(())).expect("the publisher runs");
    let before = segments(&td);
    let out = topic(&td, &["clean"]).output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("is in use") && err.contains("live-peer") && err.contains(&format!("pid {pub_pid}")), "{err}");
    assert_eq!(segments(&td), before, "clean removed segments of live processes");

    // Killed (kill -9) with the peer gone too: its resources stay until cleaned.
    drop(sub);
    drop(ipc);
    td.children()[0].kill().unwrap();
    td.children()[0].wait().unwrap();
    assert!(segments(&td).len() > 1, "nothing left by the killed process: {:?}", segments(&td));
    let out = topic(&td, &["clean"]).output().unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("1 dead process"), "{}", text(&out.stdout));
    assert!(segments(&td).is_empty(), "{:?}", segments(&td));
    assert!(!td.domain().root().exists());
    let out = topic(&td, &["clean"]).output().unwrap();
    assert!(out.status.success() && text(&out.stdout).contains("nothing to clean"));
}

/// The `pgap-topic pub` examples of a text (shell lines, `\` continuations joined), as
/// (topic, JSON) pairs.
fn pub_examples(text: &str) -> Vec<(String, String)> {
    let joined = text.replace("\\\n", " ");
    joined
        .lines()
        .filter_map(|l| {
            let rest = l.split_once("pgap-topic pub ")?.1;
            let (topic, json) = rest.split_once(" '")?;
            Some((topic.trim().to_owned(), json.split_once('\'')?.0.to_owned()))
        })
        .collect()
}

#[test]
fn the_pub_examples_of_the_help_and_of_deployment_md_work_against_the_stack() {
    let mut td = TestDomain::new("tpdoc");
    let help = topic(&td, &["--help"]).output().unwrap();
    let help = pub_examples(&text(&help.stdout));
    let deployment = std::fs::read_to_string(pgap_tests::repo_root().join("docs/DEPLOYMENT.md")).unwrap();
    let deployment = pub_examples(&deployment);
    for (name, examples) in [("--help", &help), ("DEPLOYMENT.md", &deployment)] {
        let mut topics: Vec<&str> = examples.iter().map(|(t, _)| t.as_str()).collect();
        topics.sort();
        assert_eq!(topics, ["estop", "estop", "goal"], "{name}: {examples:?}");
    }
    td.spawn(td.command("driver-shim").stdout(Stdio::null()).stderr(Stdio::null()));
    td.spawn(td.command("planner-service").stdout(Stdio::null()).stderr(Stdio::null()));
    for (name, examples) in [("--help", help), ("DEPLOYMENT.md", deployment)] {
        for (t, json) in examples {
            // The goal examples share goal_id 1: the second would be ignored as a repeat.
            let json = if name == "DEPLOYMENT.md" { json.replace("\"goal_id\":1", "\"goal_id\":2") } else { json };
            let out = topic(&td, &["pub", &t, &json, "--wait-subscriber", "30"]).output().unwrap();
            assert!(out.status.success(), "{name}: pub {t} {json}: {}", text(&out.stderr));
        }
    }
}
