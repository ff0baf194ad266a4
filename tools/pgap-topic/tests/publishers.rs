//! Counting the live publishers of a topic: a second live publisher is seen, a killed one is not
//! (its slot stays registered until the dead node is cleaned up).

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use interfaces::ipc::{PublisherWatch, WatchChange};
use interfaces::{Domain, Ipc, topics};

fn test_domain(tag: &str) -> Domain {
    let name = format!("tp{}{tag}", std::process::id());
    Domain::new(&name, std::env::temp_dir().join(format!("pgap-it-{name}"))).unwrap()
}

/// `pgap-topic pub cmd_vel` repeating for a long time: a publisher in another process.
fn publisher_process(domain: &Domain) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pgap-topic"))
        .arg("--domain")
        .arg(domain.name())
        .arg("--ipc-root")
        .arg(domain.root())
        .args(["pub", "cmd_vel", r#"{"stamp_ns":0,"seq":1,"v_x":0.0,"v_y":0.0,"omega":0.0}"#])
        .args(["--repeat", "100000", "--rate", "5", "--wait-subscriber", "0"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn until(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

#[test]
fn live_publishers_count_other_processes_and_ignore_dead_ones() {
    let domain = test_domain("l");
    let ipc = Ipc::open(&domain, "publishers-test").unwrap();
    let sub = ipc.subscriber(&topics::CMD_VEL).unwrap();
    assert_eq!((sub.registered_publishers(), sub.live_publishers().unwrap()), (0, 0));
    let own = ipc.publisher(&topics::CMD_VEL).unwrap();
    assert_eq!((own.registered_publishers(), own.live_publishers().unwrap()), (1, 1));

    let mut child = publisher_process(&domain);
    assert!(until(Duration::from_secs(30), || sub.registered_publishers() == 2), "the second publisher never appeared");
    assert_eq!(sub.live_publishers().unwrap(), 2, "a second live process publishes");

    child.kill().unwrap();
    child.wait().unwrap();
    // Nobody has cleaned up the dead node: its publisher is still registered, but not alive.
    assert_eq!(sub.registered_publishers(), 2);
    assert_eq!(sub.live_publishers().unwrap(), 1);
    assert_eq!(own.live_publishers().unwrap(), 1);
    // Once cleaned up it is gone from the registered count too.
    let report = ipc.cleanup_dead_nodes();
    assert_eq!(report.cleaned, 1, "{report:?}");
    assert_eq!(sub.registered_publishers(), 1);
    drop(own);
    assert_eq!(sub.registered_publishers(), 0);
    domain.remove_leftovers();
}

#[test]
fn the_watch_asks_for_the_live_count_only_when_more_are_registered() {
    let mut w = PublisherWatch::new(1, 500);
    let mut asked = 0;
    let mut live = |n: usize| {
        asked += 1;
        Ok(n)
    };
    assert_eq!(w.update(1, 0, || live(1)), None);
    assert!(!w.conflict());
    // A dead predecessor still registered: one check, no conflict, no check again until due.
    assert_eq!(w.update(2, 10, || live(1)), None);
    assert_eq!(w.update(2, 20, || live(1)), None);
    assert!(!w.conflict());
    // A second live publisher: found at the next due check.
    assert_eq!(w.update(2, 510, || live(2)), Some(WatchChange::Conflict(2)));
    assert!(w.conflict());
    // A change of the registered count is checked at once.
    assert_eq!(w.update(3, 520, || live(3)), None);
    assert_eq!(w.live(), 3);
    assert_eq!(w.update(1, 530, || live(1)), Some(WatchChange::Cleared));
    assert_eq!(asked, 3);
    // A failing count is taken as all registered publishers alive.
    assert_eq!(w.update(2, 540, || Err(interfaces::IpcError::Domain("x".into()))), Some(WatchChange::Conflict(2)));
}
