//! Harness for the headless integration tests: an isolated iceoryx2 domain per test, the real
//! binaries of the workspace spawned into it, and cleanup on every exit path.
//!
//! Each [`TestDomain`] has its own domain name (iceoryx2 prefix) and root directory, so tests run
//! in parallel without seeing each other. Dropping it kills the children it spawned and removes
//! what iceoryx2 leaves behind.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use interfaces::Domain;

pub mod fault;
pub mod inproc;
pub mod odrive;
pub mod shim;
pub mod sim;

/// Cycles planner-service counts as warm-up (`interfaces::rt::warmup::PLANNER`).
pub const PLANNER_WARMUP_CYCLES: u64 = interfaces::rt::warmup::PLANNER;

/// Checks what planner-service's statuses say of its real-time cycles after warm-up: no heap
/// allocation, and exactly as many pool allocations as the cycle loaned samples (iceoryx2's one
/// small allocation per loan), so that any other small allocation, which the pool would serve
/// unseen, fails. Returns the number of cycles checked; the message names the first bad one.
pub fn check_cycle_allocations<'a>(
    statuses: impl IntoIterator<Item = &'a interfaces::msg::PlannerStatus>,
) -> Result<usize, String> {
    let mut checked = 0;
    for s in statuses.into_iter().filter(|s| s.cycle > PLANNER_WARMUP_CYCLES) {
        if s.cycle_heap_allocs != 0 || s.cycle_loans == 0 || s.cycle_pool_allocs != s.cycle_loans {
            return Err(format!(
                "cycle {}: {} heap allocation(s), {} pool allocation(s) for {} loan(s) (state {:?})",
                s.cycle,
                s.cycle_heap_allocs,
                s.cycle_pool_allocs,
                s.cycle_loans,
                s.planner_state()
            ));
        }
        checked += 1;
    }
    Ok(checked)
}

/// Directory holding the workspace's binaries (the profile directory of the test binary).
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("PGAP_BIN_DIR") {
        return PathBuf::from(dir);
    }
    // target/<profile>/deps/<test binary>
    let exe = std::env::current_exe().expect("path of the test binary");
    exe.parent().and_then(Path::parent).expect("target/<profile>").to_path_buf()
}

/// Path of the workspace binary `name`; panics with a hint when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.exists(),
        "{} is missing: run the README's test command (`cargo test --workspace`), \
         which builds every binary first",
        path.display()
    );
    path
}

/// A well-formed 360-beam, 360-degree scan with every beam at `range` \[m\] (a ring of
/// obstacles), as a lidar driver would publish it.
pub fn ring_scan(stamp_ns: u64, seq: u64, range: f32) -> interfaces::msg::LaserScan {
    let mut s = full_turn_scan(stamp_ns, seq, 360);
    s.ranges[..360].fill(range);
    s
}

/// The header of a well-formed 360-degree scan of `beams` beams (0.05-5 m), every range zero.
pub fn full_turn_scan(stamp_ns: u64, seq: u64, beams: u32) -> interfaces::msg::LaserScan {
    interfaces::msg::LaserScan {
        stamp_ns,
        seq,
        angle_min: -core::f32::consts::PI,
        angle_increment: core::f32::consts::TAU / beams as f32,
        range_min: 0.05,
        range_max: 5.0,
        beam_count: beams,
        ..interfaces::msg::LaserScan::EMPTY
    }
}

/// Root of the repository.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// An isolated domain for one test.
pub struct TestDomain {
    domain: Domain,
    children: Vec<Child>,
}

impl TestDomain {
    /// A fresh domain; `tag` (a few letters) helps to recognise leftovers.
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tag: String = tag.chars().filter(|c| c.is_ascii_alphanumeric()).take(6).collect();
        let name = format!("t{}{tag}{n}", std::process::id());
        let root = interfaces::domain::scratch_base().join("pgap-tests").join(&name);
        let domain = Domain::new(&name, root).expect("valid test domain");
        domain.remove_leftovers();
        Self { domain, children: Vec::new() }
    }

    /// The domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// A command for workspace binary `name` with the domain in its environment.
    pub fn command(&self, name: &str) -> Command {
        let mut c = Command::new(bin(name));
        c.env("PGAP_DOMAIN", self.domain.name())
            .env("PGAP_IPC_ROOT", self.domain.root())
            .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()))
            .stdin(Stdio::null());
        c
    }

    /// Spawns `cmd`; the child is killed when the domain is dropped.
    pub fn spawn(&mut self, cmd: &mut Command) -> &mut Child {
        let child = cmd.spawn().expect("spawn a workspace binary");
        self.children.push(child);
        self.children.last_mut().unwrap()
    }

    /// Spawns `cmd` with its standard output piped and returns a line reader for it.
    pub fn spawn_lines(&mut self, cmd: &mut Command) -> Lines {
        let child = self.spawn(cmd.stdout(Stdio::piped()));
        Lines::new(child.stdout.take().expect("piped stdout"))
    }

    /// The children spawned so far, in order.
    pub fn children(&mut self) -> &mut [Child] {
        &mut self.children
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
        self.domain.remove_leftovers();
    }
}

/// Lines of a child's standard output, read on a thread so that waits can time out.
pub struct Lines {
    rx: std::sync::mpsc::Receiver<String>,
}

impl Lines {
    fn new(out: ChildStdout) -> Self {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self { rx }
    }

    /// The next line, or `None` if none arrives within `timeout` or the stream ended.
    pub fn next_within(&self, timeout: Duration) -> Option<String> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Reads lines until `pred` accepts one (returned) or `timeout` passes.
    pub fn wait_for(&self, timeout: Duration, mut pred: impl FnMut(&str) -> bool) -> Option<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            let line = self.next_within(left)?;
            if pred(&line) {
                return Some(line);
            }
        }
    }
}

/// Polls `f` every 10 ms until it returns `Some` or `timeout` passes.
pub fn eventually<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() > deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A 360-degree, 720-beam scan of a ring of obstacles 2.5 m away with an opening of 1 rad ahead
/// (the way out), for the tests that play the lidar themselves.
pub fn ring_scan_open_ahead(stamp_ns: u64, seq: u64) -> interfaces::msg::LaserScan {
    let mut s = full_turn_scan(stamp_ns, seq, 720);
    for i in 0..720 {
        let a = s.angle_min + i as f32 * s.angle_increment;
        s.ranges[i] = if a.abs() < 0.5 { f32::INFINITY } else { 2.5 };
    }
    s
}
