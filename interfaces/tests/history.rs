//! Latched topics: history reaches a subscriber that connects late.

use interfaces::{Domain, Ipc, topics};

fn test_domain(tag: &str) -> Domain {
    let name = format!("th{}{tag}", std::process::id());
    Domain::new(&name, std::env::temp_dir().join(format!("pgap-it-{name}"))).unwrap()
}

#[test]
fn a_late_subscriber_gets_the_latched_value_without_a_new_message() {
    let domain = test_domain("h");
    let ipc = Ipc::open(&domain, "history-test").unwrap();
    let estop = ipc.publisher(&topics::ESTOP).unwrap();
    estop.publish(&interfaces::msg::EmergencyStop { stamp_ns: 5, engage: 1, source: 9 }).unwrap();
    let late = ipc.subscriber(&topics::ESTOP).unwrap();
    let mut got = None;
    late.drain(|m| got = Some(*m)).unwrap();
    assert_eq!(got, None, "history arrives with the publisher's next connection update");
    estop.deliver_history().unwrap();
    late.drain(|m| got = Some(*m)).unwrap();
    assert_eq!(got.map(|m| (m.engage, m.source)), Some((1, 9)));
    domain.remove_leftovers();
}
