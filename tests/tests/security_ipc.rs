//! Security properties of a running domain (the three real daemons on the wall clock):
//! - every shared-memory object of the domain (`/dev/shm/<domain prefix>*`) belongs to this user
//!   and grants nothing to group or others (iceoryx2 0.10 makes its node counter 0666 on purpose;
//!   `interfaces::ipc` restricts it to 0600);
//! - the domain's iceoryx2 root directory is 0700 and everything under it belongs to this user;
//!   files grant nothing to group or others. iceoryx2 creates its own directories below the root
//!   0750 and re-applies that mode after mkdir (no umask changes it): group read/search is
//!   accepted there, as the 0700 root keeps everyone else out, but never group write or anything
//!   for others;
//! - no daemon has a network socket open (let alone a listener): every socket among a daemon's
//!   file descriptors is an AF_UNIX socket (found in `/proc/<pid>/net/unix`) and none appears in
//!   its TCP, UDP or raw socket tables.

use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::Duration;

use pgap_tests::fault::{GOAL, Role, Stack, UP};

/// (path, mode, uid) of `dir` and everything below it (symbolic links not followed).
fn walk(dir: &Path, out: &mut Vec<(PathBuf, u32, u32)>) {
    let meta = std::fs::symlink_metadata(dir).unwrap();
    out.push((dir.to_owned(), meta.permissions().mode(), meta.uid()));
    if meta.is_dir() {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            walk(&e.path(), out);
        }
    }
}

/// Socket inodes among the open file descriptors of `pid`.
fn socket_inodes(pid: u32) -> BTreeSet<u64> {
    let mut inodes = BTreeSet::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/fd")).unwrap().flatten() {
        if let Ok(target) = std::fs::read_link(e.path()) {
            let t = target.to_string_lossy();
            if let Some(n) = t.strip_prefix("socket:[").and_then(|r| r.strip_suffix(']')) {
                inodes.insert(n.parse().unwrap());
            }
        }
    }
    inodes
}

/// Inodes listed in one of `/proc/<pid>/net/*` (column `inode_col`, header line skipped).
fn table_inodes(pid: u32, table: &str, inode_col: usize) -> BTreeSet<u64> {
    let Ok(text) = std::fs::read_to_string(format!("/proc/{pid}/net/{table}")) else {
        return BTreeSet::new();
    };
    text.lines().skip(1).filter_map(|l| l.split_whitespace().nth(inode_col)?.parse().ok()).collect()
}

#[test]
fn shared_memory_and_ipc_root_are_owner_only_and_the_daemons_open_no_network_socket() {
    let mut s = Stack::new("secur");
    s.start_all();
    // Every topic and event in use: a goal, driving.
    s.send_goal(GOAL.0, GOAL.1);
    assert!(s.drive_on(UP), "the robot does not drive");
    s.pump(Duration::from_millis(500));
    // SAFETY: getuid(2) has no preconditions.
    let uid = unsafe { libc::getuid() };

    // Shared memory of the domain.
    let prefix = s.domain().prefix();
    let mut shm = Vec::new();
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let m = std::fs::symlink_metadata(e.path()).unwrap();
            shm.push((e.path(), m.permissions().mode(), m.uid()));
        }
    }
    assert!(shm.len() >= 10, "expected the domain's shared memory under /dev/shm/{prefix}*: {shm:?}");
    for (p, mode, owner) in &shm {
        assert_eq!(*owner, uid, "{} belongs to uid {owner}", p.display());
        assert_eq!(mode & 0o077, 0, "{} is accessible to group or others: mode {:o}", p.display(), mode & 0o7777);
    }

    // The iceoryx2 root directory of the domain and everything in it.
    let root = s.domain().root().to_owned();
    let root_mode = std::fs::metadata(&root).unwrap().permissions().mode() & 0o7777;
    assert_eq!(root_mode, 0o700, "root {} has mode {root_mode:o}", root.display());
    let mut tree = Vec::new();
    walk(&root, &mut tree);
    assert!(tree.len() > 5, "the root holds the domain's records: {tree:?}");
    for (p, mode, owner) in &tree {
        assert_eq!(*owner, uid, "{} belongs to uid {owner}", p.display());
        let allowed = if p.is_dir() && p != &root { 0o050 } else { 0 };
        assert_eq!(
            mode & 0o077 & !allowed,
            0,
            "{} is accessible to group or others: mode {:o}",
            p.display(),
            mode & 0o7777
        );
    }
    let modes = |v: &[(PathBuf, u32, u32)], dirs: bool| {
        v.iter()
            .filter(|(p, _, _)| p.is_dir() == dirs)
            .map(|(_, m, _)| format!("{:o}", m & 0o7777))
            .collect::<BTreeSet<_>>()
    };
    eprintln!(
        "{} shared-memory objects (modes {:?}); root {root_mode:o}; {} entries below it (file modes {:?}, directory modes {:?})",
        shm.len(),
        modes(&shm, false),
        tree.len() - 1,
        modes(&tree, false),
        modes(&tree[1..], true),
    );

    // Sockets of the daemons.
    for role in Role::ALL {
        let pid = s.pid(role);
        let sockets = socket_inodes(pid);
        let unix = table_inodes(pid, "unix", 6);
        let mut inet = BTreeSet::new();
        for table in ["tcp", "tcp6", "udp", "udp6", "udplite", "udplite6", "raw", "raw6"] {
            inet.extend(table_inodes(pid, table, 9));
        }
        let netlink = table_inodes(pid, "netlink", 8);
        let packet = table_inodes(pid, "packet", 8);
        for inode in &sockets {
            assert!(!inet.contains(inode), "{role:?} (pid {pid}) has an IP socket open (inode {inode})");
            assert!(!packet.contains(inode), "{role:?} (pid {pid}) has a packet socket open (inode {inode})");
            assert!(
                unix.contains(inode) || netlink.contains(inode),
                "{role:?} (pid {pid}): socket inode {inode} is not AF_UNIX"
            );
        }
        eprintln!("{}: {} sockets, all AF_UNIX/netlink, none IP", role.bin(), sockets.len());
    }
    for role in Role::ALL {
        assert!(s.alive(role));
    }
}
