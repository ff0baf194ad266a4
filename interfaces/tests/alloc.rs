//! Which IPC calls allocate, measured with the counting allocator: the facts the real-time
//! design of the daemons rests on.

use std::time::Duration;

use interfaces::msg::{LaserScan, VelocityCommand};
use interfaces::rt::{self, AllocWindow, RtAllocator};
use interfaces::{Domain, Ipc, topics};

#[global_allocator]
static ALLOC: RtAllocator = RtAllocator;

fn test_domain(tag: &str) -> Domain {
    let name = format!("ta{}{tag}", std::process::id());
    Domain::new(&name, std::env::temp_dir().join(format!("pgap-it-{name}"))).unwrap()
}

#[test]
fn publishing_uses_only_the_reserved_pool_and_receiving_never_allocates() {
    let domain = test_domain("p");
    // A fresh thread, so that nothing else of the test harness runs on it.
    let result = std::thread::spawn({
        let domain = domain.clone();
        move || {
            let ipc = Ipc::open(&domain, "alloc-test").unwrap();
            let cmd_pub = ipc.publisher(&topics::CMD_VEL).unwrap();
            let cmd_sub = ipc.subscriber(&topics::CMD_VEL).unwrap();
            let scan_pub = ipc.publisher(&topics::SCAN).unwrap();
            let scan_sub = ipc.subscriber(&topics::SCAN).unwrap();
            let notifier = ipc.notifier(topics::SIM_ACK_EVENT).unwrap();
            let listener = ipc.listener(topics::SIM_ACK_EVENT).unwrap();
            let mut scan = LaserScan::EMPTY;
            let cmd = VelocityCommand { v_x: 0.3, ..Default::default() };

            // Without the pool every loan reaches the heap.
            let w = AllocWindow::start();
            cmd_pub.publish(&cmd).unwrap();
            let heap_per_loan = w.heap_allocs();

            rt::use_reserved_pool();
            for _ in 0..3 {
                cmd_pub.publish(&cmd).unwrap();
                scan_pub.publish_with(|s| s.beam_count = 10).unwrap();
                cmd_sub.drain(|_| {}).unwrap();
                scan_sub.latest_into(&mut scan).unwrap();
                notifier.notify(1).unwrap();
                listener.wait(Duration::from_millis(1), |_| {}).unwrap();
            }
            let w = AllocWindow::start();
            let mut received = 0;
            for i in 0..100 {
                cmd_pub.publish(&VelocityCommand { seq: i, ..cmd }).unwrap();
                scan_pub.publish_with(|s| s.seq = i).unwrap();
                received += cmd_sub.drain(|_| {}).unwrap();
                scan_sub.latest_into(&mut scan).unwrap();
                notifier.notify(2).unwrap();
                listener.wait(Duration::from_millis(1), |_| {}).unwrap();
                listener.poll(|_| {}).unwrap();
            }
            (heap_per_loan, w.heap_allocs(), w.pool_allocs(), w.loans(), received, scan.seq, rt::pool_blocks_in_use())
        }
    })
    .join()
    .unwrap();
    domain.remove_leftovers();
    let (heap_per_loan, heap, pool, loans, received, last_seq, in_use) = result;
    assert!(heap_per_loan >= 1, "iceoryx2 is expected to allocate per loan");
    assert_eq!(heap, 0, "publish, drain, notify and wait must not touch the heap");
    assert_eq!(pool, 200, "one pool block per loan");
    assert_eq!(loans, 200, "the IPC layer counts every loan");
    assert_eq!(received, 100);
    assert_eq!(last_seq, 99);
    assert_eq!(in_use, 0, "every pool block is returned after send");
}
