//! The C entry points called as C would call them: bad arguments are rejected with their codes
//! and a message, handles stay on their thread, loans are checked, messages are validated, and
//! what is published arrives through the project's own IPC layer.

use std::ffi::{CStr, CString};
use std::ptr;

use interfaces::msg::{LaserScan, NavGoal, Odometry, VelocityCommand};
use interfaces::{Ipc, topics};
use pgap::*;
use pgap_tests::TestDomain;

fn last_error() -> String {
    // SAFETY: the library returns a valid NUL-terminated string.
    unsafe { CStr::from_ptr(pgap_last_error_message()) }.to_string_lossy().into_owned()
}

fn open(td: &TestDomain, name: &str) -> *mut pgap_node {
    let domain = CString::new(td.domain().name()).unwrap();
    let root = CString::new(td.domain().root().to_str().unwrap()).unwrap();
    let name = CString::new(name).unwrap();
    let mut node = ptr::null_mut();
    // SAFETY: valid strings and out-pointer.
    let rc = unsafe { pgap_node_open(domain.as_ptr(), root.as_ptr(), name.as_ptr(), &mut node) };
    assert_eq!(rc, PGAP_OK, "{}", last_error());
    assert!(!node.is_null());
    node
}

fn fill_scan(s: &mut LaserScan, seq: u64) {
    *s = pgap_tests::ring_scan(pgap_now_ns(), seq, 2.0);
}

#[test]
fn null_and_malformed_arguments_are_rejected_with_a_message() {
    let td = TestDomain::new("ffinul");
    let name = CString::new("n").unwrap();
    let mut node = ptr::null_mut();
    // SAFETY (whole test): every pointer passed is null, valid, or deliberately wrong in a way
    // the library must detect (checked magic, not dereferenced past it).
    unsafe {
        assert_eq!(pgap_node_open(ptr::null(), ptr::null(), name.as_ptr(), ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert!(last_error().contains("'out'"), "{}", last_error());
        assert_eq!(pgap_node_open(ptr::null(), ptr::null(), ptr::null(), &mut node), PGAP_ERR_NULL_ARGUMENT);
        assert!(last_error().contains("node_name"));
        let bad_domain = CString::new("no/slashes").unwrap();
        assert_eq!(pgap_node_open(bad_domain.as_ptr(), ptr::null(), name.as_ptr(), &mut node), PGAP_ERR_IPC);
        assert!(last_error().contains("domain name"), "{}", last_error());
        let relative = CString::new("relative/root").unwrap();
        assert_eq!(pgap_node_open(bad_domain.as_ptr(), relative.as_ptr(), name.as_ptr(), &mut node), PGAP_ERR_IPC);
        let not_utf8 = [0xffu8, 0xfe, 0];
        assert_eq!(
            pgap_node_open(not_utf8.as_ptr().cast(), ptr::null(), name.as_ptr(), &mut node),
            PGAP_ERR_INVALID_ARGUMENT
        );
        assert!(node.is_null(), "nothing is returned on failure");

        let node = open(&td, "ffi-null");
        let mut publisher = ptr::null_mut();
        assert_eq!(pgap_scan_publisher_create(ptr::null_mut(), &mut publisher), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_scan_publisher_create(node, ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_scan_loan(ptr::null_mut(), &mut ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_scan_publish(ptr::null_mut(), ptr::null_mut(), ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_cmd_vel_latest(ptr::null_mut(), ptr::null_mut(), ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_goal_send(ptr::null_mut(), ptr::null(), ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_node_close(ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);

        // A handle of another kind is recognised, not used.
        let mut sub = ptr::null_mut();
        assert_eq!(pgap_cmd_vel_subscriber_create(node, &mut sub), PGAP_OK);
        let mut sample = ptr::null_mut();
        assert_eq!(pgap_scan_loan(sub.cast(), &mut sample), PGAP_ERR_INVALID_ARGUMENT);
        assert!(last_error().contains("not a live handle"), "{}", last_error());
        assert_eq!(pgap_node_close(sub.cast()), PGAP_ERR_INVALID_ARGUMENT);
        // Misaligned pointers.
        let mut cmd = VelocityCommand::default();
        let mut n = 0u32;
        let odd = (ptr::from_mut(&mut cmd) as *mut u8).add(1).cast::<VelocityCommand>();
        assert_eq!(pgap_cmd_vel_latest(sub, odd, &mut n), PGAP_ERR_INVALID_ARGUMENT);
        assert_eq!(pgap_cmd_vel_latest(sub, &mut cmd, ptr::null_mut()), PGAP_ERR_NULL_ARGUMENT);
        assert_eq!(pgap_cmd_vel_latest(sub, &mut cmd, &mut n), PGAP_OK);
        assert_eq!(n, 0, "nothing published yet");

        // A node with open ports refuses to close; it closes once they are gone.
        assert_eq!(pgap_node_close(node), PGAP_ERR_BUSY);
        assert_eq!(pgap_cmd_vel_subscriber_destroy(sub), PGAP_OK);
        assert_eq!(pgap_node_close(node), PGAP_OK);
        let name = CStr::from_ptr(pgap_error_name(-100)).to_str().unwrap();
        assert_eq!(name, "PGAP_ERR_UNKNOWN");
    }
}

#[test]
fn handles_stay_on_the_thread_that_created_them() {
    let td = TestDomain::new("ffithr");
    let node = open(&td, "ffi-thread");
    let mut publisher = ptr::null_mut();
    // SAFETY: valid pointers; the other thread only passes them back to the library.
    unsafe {
        assert_eq!(pgap_odom_publisher_create(node, &mut publisher), PGAP_OK);
        let (node_addr, pub_addr) = (node as usize, publisher as usize);
        let codes = std::thread::spawn(move || {
            let node = node_addr as *mut pgap_node;
            let publisher = pub_addr as *mut pgap_odom_publisher;
            let odom = Odometry { stamp_ns: pgap_now_ns(), ..Default::default() };
            let mut other = ptr::null_mut();
            let codes = [
                pgap_odom_publish_copy(publisher, &odom, ptr::null_mut()),
                pgap_odom_publisher_create(node, &mut other),
                pgap_odom_publisher_destroy(publisher),
                pgap_node_close(node),
            ];
            (codes, last_error())
        })
        .join()
        .unwrap();
        assert_eq!(codes.0, [PGAP_ERR_WRONG_THREAD; 4]);
        assert!(codes.1.contains("another thread"), "{}", codes.1);
        // The owner thread's error state is its own.
        assert!(!last_error().contains("another thread"));

        // A thread of its own may open its own node and publish.
        let (domain, root) = (td.domain().name().to_owned(), td.domain().root().to_owned());
        let rc = std::thread::spawn(move || {
            let d = CString::new(domain).unwrap();
            let r = CString::new(root.to_str().unwrap()).unwrap();
            let n = CString::new("ffi-thread-2").unwrap();
            let mut node = ptr::null_mut();
            let mut publisher = ptr::null_mut();
            let odom = Odometry { stamp_ns: pgap_now_ns(), ..Default::default() };
            [
                pgap_node_open(d.as_ptr(), r.as_ptr(), n.as_ptr(), &mut node),
                pgap_odom_publisher_create(node, &mut publisher),
                pgap_odom_publish_copy(publisher, &odom, ptr::null_mut()),
                pgap_odom_publisher_destroy(publisher),
                pgap_node_close(node),
            ]
        })
        .join()
        .unwrap();
        assert_eq!(rc, [PGAP_OK; 5]);
        assert_eq!(pgap_odom_publisher_destroy(publisher), PGAP_OK);
        assert_eq!(pgap_node_close(node), PGAP_OK);
    }
}

#[test]
fn loans_are_checked_and_invalid_messages_stay_on_loan() {
    let td = TestDomain::new("ffiloan");
    let ipc = Ipc::open(td.domain(), "ffi-reader").unwrap();
    let scans = ipc.subscriber(&topics::SCAN).unwrap();
    let goals = ipc.subscriber(&topics::GOAL).unwrap();
    let node = open(&td, "ffi-loan");
    // SAFETY: valid pointers, or deliberately foreign samples the library must refuse.
    unsafe {
        let mut publisher = ptr::null_mut();
        assert_eq!(pgap_scan_publisher_create(node, &mut publisher), PGAP_OK);
        let mut sample: *mut LaserScan = ptr::null_mut();
        let mut foreign = LaserScan::EMPTY;
        assert_eq!(pgap_scan_publish(publisher, &mut foreign, ptr::null_mut()), PGAP_ERR_NOT_LOANED);
        assert_eq!(pgap_scan_loan(publisher, &mut sample), PGAP_OK);
        assert!(!sample.is_null() && sample.is_aligned());
        assert_eq!((*sample).beam_count, 0, "a loan starts empty");
        let mut second = ptr::null_mut();
        assert_eq!(pgap_scan_loan(publisher, &mut second), PGAP_ERR_BUSY);
        assert_eq!(pgap_scan_publish(publisher, &mut foreign, ptr::null_mut()), PGAP_ERR_NOT_LOANED);
        // Out of range: too many beams. Rejected, still on loan, fixable.
        (*sample).beam_count = 5000;
        assert_eq!(pgap_scan_publish(publisher, sample, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        assert!(last_error().contains("beam_count 5000"), "{}", last_error());
        fill_scan(&mut *sample, 7);
        let mut delivered = 99u32;
        assert_eq!(pgap_scan_publish(publisher, sample, &mut delivered), PGAP_OK);
        assert_eq!(delivered, 1, "the test's subscriber");
        assert_eq!(pgap_scan_publish(publisher, sample, ptr::null_mut()), PGAP_ERR_NOT_LOANED, "sent already");
        // (read while the publisher lives: iceoryx2 withdraws the samples of a closed publisher)
        let mut got = Vec::new();
        scans.drain(|s| got.push((s.seq, s.beam_count, s.ranges[10]))).unwrap();
        assert_eq!(got, [(7, 360, 2.0)], "only the valid scan was sent");
        // Discard returns the loan; a destroy with a loan outstanding is fine too.
        assert_eq!(pgap_scan_loan(publisher, &mut sample), PGAP_OK);
        assert_eq!(pgap_scan_discard(publisher, sample), PGAP_OK);
        assert_eq!(pgap_scan_loan(publisher, &mut sample), PGAP_OK);
        assert_eq!(pgap_scan_publisher_destroy(publisher), PGAP_OK);

        // Goals: an unknown command or frame and a zero id are refused; a good goal arrives.
        let mut gp = ptr::null_mut();
        assert_eq!(pgap_goal_publisher_create(node, &mut gp), PGAP_OK);
        let bad = NavGoal { goal_id: 5, x: 1.0, command: 7, ..Default::default() };
        assert_eq!(pgap_goal_send(gp, &bad, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        let zero_id = NavGoal { goal_id: 0, x: 1.0, ..Default::default() };
        assert_eq!(pgap_goal_send(gp, &zero_id, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        let nan = NavGoal { goal_id: 5, x: f64::NAN, ..Default::default() };
        assert_eq!(pgap_goal_send(gp, &nan, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        let unknown_frame = NavGoal { goal_id: 5, x: 1.0, frame: 2, ..Default::default() };
        assert_eq!(pgap_goal_send(gp, &unknown_frame, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        let good = NavGoal { stamp_ns: pgap_now_ns(), goal_id: 5, x: 1.0, y: 2.0, ..Default::default() };
        assert_eq!(pgap_goal_send(gp, &good, ptr::null_mut()), PGAP_OK);
        let mut ids = Vec::new();
        goals.drain(|g| ids.push((g.goal_id, g.y))).unwrap();
        assert_eq!(ids, [(5, 2.0)]);
        assert_eq!(pgap_goal_publisher_destroy(gp), PGAP_OK);

        // Odometry: non-finite is refused, loaned and copied odometry arrive.
        let mut op = ptr::null_mut();
        assert_eq!(pgap_odom_publisher_create(node, &mut op), PGAP_OK);
        let mut o: *mut Odometry = ptr::null_mut();
        assert_eq!(pgap_odom_loan(op, &mut o), PGAP_OK);
        (*o).pose.x = f64::INFINITY;
        assert_eq!(pgap_odom_publish(op, o, ptr::null_mut()), PGAP_ERR_INVALID_MESSAGE);
        (*o).pose.x = 1.0;
        assert_eq!(pgap_odom_publish(op, o, ptr::null_mut()), PGAP_OK);
        assert_eq!(pgap_odom_publisher_destroy(op), PGAP_OK);
        assert_eq!(pgap_node_close(node), PGAP_OK);
    }
}

#[test]
fn subscribers_return_the_newest_message_and_the_count() {
    let td = TestDomain::new("ffisub");
    let ipc = Ipc::open(td.domain(), "ffi-writer").unwrap();
    let node = open(&td, "ffi-sub");
    // SAFETY: valid pointers.
    unsafe {
        let mut sub = ptr::null_mut();
        assert_eq!(pgap_cmd_vel_subscriber_create(node, &mut sub), PGAP_OK);
        let cmds = ipc.publisher(&topics::CMD_VEL).unwrap();
        for seq in 1..=3 {
            cmds.publish(&VelocityCommand { seq, v_x: 0.1 * seq as f64, ..Default::default() }).unwrap();
        }
        let mut out = VelocityCommand::default();
        let mut n = 0;
        assert_eq!(pgap_cmd_vel_latest(sub, &mut out, &mut n), PGAP_OK);
        assert_eq!((n, out.seq), (3, 3));
        assert_eq!(pgap_cmd_vel_latest(sub, &mut out, &mut n), PGAP_OK);
        assert_eq!((n, out.seq), (0, 3), "nothing new: out untouched");
        assert_eq!(pgap_cmd_vel_subscriber_destroy(sub), PGAP_OK);

        let mut ss = ptr::null_mut();
        let mut ds = ptr::null_mut();
        assert_eq!(pgap_status_subscriber_create(node, &mut ss), PGAP_OK);
        assert_eq!(pgap_drive_state_subscriber_create(node, &mut ds), PGAP_OK);
        let status = ipc.publisher(&topics::PLANNER_STATUS).unwrap();
        status.publish(&interfaces::msg::PlannerStatus { cycle: 42, ..Default::default() }).unwrap();
        let drive = ipc.publisher(&topics::DRIVE_STATE).unwrap();
        drive.publish(&interfaces::msg::DriveState { cycle: 9, ..Default::default() }).unwrap();
        let mut st = interfaces::msg::PlannerStatus::default();
        let mut dst = interfaces::msg::DriveState::default();
        assert_eq!(pgap_status_latest(ss, &mut st, &mut n), PGAP_OK);
        assert_eq!((n, st.cycle), (1, 42));
        assert_eq!(pgap_drive_state_latest(ds, &mut dst, &mut n), PGAP_OK);
        assert_eq!((n, dst.cycle), (1, 9));
        assert_eq!(pgap_status_subscriber_destroy(ss), PGAP_OK);
        assert_eq!(pgap_drive_state_subscriber_destroy(ds), PGAP_OK);
        assert_eq!(pgap_node_close(node), PGAP_OK);
    }
}
