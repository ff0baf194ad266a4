//! The C and C++ examples, compiled with the system compilers and linked against libpgap (the C
//! one statically, the C++ one against the shared library), run against a real planner-service
//! in an isolated domain. The planner's own status shows that it consumed their scans (its
//! `invalid_beams` count is the example's signature of NaN and +inf beams, and no scan was
//! rejected), took their goal, and commanded forward motion.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use interfaces::msg::{PlannerState, PlannerStatus, VelocityCommand};
use interfaces::{Ipc, topics};
use pgap_tests::{TestDomain, bin_dir, repo_root};

fn includes(cmd: &mut Command) -> &mut Command {
    cmd.arg("-I")
        .arg(repo_root().join("vendor-kit/libpgap/include"))
        .arg("-I")
        .arg(repo_root().join("interfaces/include"))
}

fn compile(compiler: &str, args: &[&str], source: &str, out: &Path, link: &[String]) {
    let mut cmd = Command::new(compiler);
    cmd.args(args).args(["-Wall", "-Wextra", "-Werror", "-pedantic"]);
    includes(&mut cmd).arg(repo_root().join(source)).args(link).arg("-o").arg(out);
    let output = cmd.output().unwrap_or_else(|e| panic!("the system compiler '{compiler}' is needed: {e}"));
    assert!(output.status.success(), "{cmd:?}:\n{}", String::from_utf8_lossy(&output.stderr));
}

/// Where cargo put `libpgap.a` and `libpgap.so` for this build: `deps/` holds them after both
/// `cargo build` and `cargo test` (only `cargo build` copies them up into the profile directory,
/// and that copy may be older).
fn lib_dir() -> PathBuf {
    let built = |d: &Path| d.join("libpgap.a").exists() && d.join("libpgap.so").exists();
    let dir = bin_dir();
    let deps = dir.join("deps");
    if built(&deps) {
        return deps;
    }
    assert!(built(&dir), "libpgap not built in {} or {}", deps.display(), dir.display());
    dir
}

struct Seen {
    last_status: Option<PlannerStatus>,
    navigating: Option<PlannerStatus>,
    moving_cmds: usize,
}

/// Runs `exe` against a planner-service and returns the example's summary line and what the test
/// saw of the planner meanwhile.
fn run_example(tag: &str, exe: &Path) -> (String, Seen) {
    let mut td = TestDomain::new(tag);
    let incidents = td.domain().root().join("incidents");
    td.spawn(
        td.command("planner-service")
            .args(["--set", "rate_hz=20", "--set"])
            .arg(format!("flight_recorder.directory=\"{}\"", incidents.display())),
    );
    let ipc = Ipc::open(td.domain(), "examples-test").unwrap();
    let status = ipc.subscriber(&topics::PLANNER_STATUS).unwrap();
    let cmds = ipc.subscriber(&topics::CMD_VEL).unwrap();
    let mut example = Command::new(exe);
    example
        .arg("120")
        .env("PGAP_DOMAIN", td.domain().name())
        .env("PGAP_IPC_ROOT", td.domain().root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped());
    let lines = td.spawn_lines(&mut example);
    let mut seen = Seen { last_status: None, navigating: None, moving_cmds: 0 };
    let started = Instant::now();
    let exit = loop {
        status
            .drain(|s: &PlannerStatus| {
                seen.last_status = Some(*s);
                if s.planner_state() == Some(PlannerState::Navigating) {
                    seen.navigating = Some(*s);
                }
            })
            .unwrap();
        cmds.drain(|c: &VelocityCommand| seen.moving_cmds += usize::from(c.v_x > 0.0)).unwrap();
        if let Some(exit) = td.children()[1].try_wait().unwrap() {
            break exit;
        }
        assert!(started.elapsed() < Duration::from_secs(180), "{} did not finish", exe.display());
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut out = Vec::new();
    while let Some(l) = lines.next_within(Duration::from_secs(5)) {
        out.push(l);
    }
    assert!(exit.success(), "{} failed ({exit}):\n{}", exe.display(), out.join("\n"));
    let summary = out.iter().rev().find(|l| l.contains("invalid_beams_per_scan=")).cloned();
    (summary.unwrap_or_else(|| panic!("no summary from {}:\n{}", exe.display(), out.join("\n"))), seen)
}

fn field(line: &str, key: &str) -> u64 {
    let v = line.split_whitespace().find_map(|w| w.strip_prefix(key).and_then(|w| w.strip_prefix('=')));
    v.unwrap_or_else(|| panic!("no {key} in {line}")).parse().unwrap()
}

fn check(summary: &str, seen: &Seen, goal_id: u64) {
    let signature = field(summary, "invalid_beams_per_scan");
    let nav = seen.navigating.unwrap_or_else(|| panic!("the planner never navigated: {:?}", seen.last_status));
    // The planner read this example's scans: its per-scan count of "no return" beams is exactly
    // the example's NaN and +inf beams, none was rejected, and it navigates to the example's goal.
    assert_eq!(u64::from(nav.invalid_beams), signature, "{nav:?}");
    assert_eq!(nav.rejected_scans, 0, "{nav:?}");
    assert_eq!(nav.rejected_odometry, 0, "{nav:?}");
    assert_eq!(nav.goal_id, goal_id, "{nav:?}");
    assert!(nav.gaps > 0, "the opening ahead is a gap: {nav:?}");
    assert!(seen.moving_cmds > 0, "the planner commanded forward motion");
    assert!(field(summary, "moving_cmds") >= 20, "the example received the commands: {summary}");
}

#[test]
fn the_c_example_links_statically_and_drives_the_planner() {
    let dir = tempdir("c");
    let exe = dir.join("fake_lidar_c");
    let lib = lib_dir().join("libpgap.a");
    let link = [lib.display().to_string(), "-pthread".into(), "-ldl".into(), "-lm".into(), "-lrt".into()];
    compile("cc", &["-std=c11"], "vendor-kit/examples/c/fake_lidar.c", &exe, &link);
    let (summary, seen) = run_example("exc", &exe);
    check(&summary, &seen, 1801);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_cpp_example_links_the_shared_library_and_drives_the_planner() {
    let dir = tempdir("cpp");
    let exe = dir.join("fake_lidar_cpp");
    let lib = lib_dir();
    let link = [format!("-L{}", lib.display()), "-lpgap".into(), format!("-Wl,-rpath,{}", lib.display())];
    compile("c++", &["-std=c++17"], "vendor-kit/examples/cpp/fake_lidar.cpp", &exe, &link);
    let (summary, seen) = run_example("excpp", &exe);
    check(&summary, &seen, 1802);
    let _ = std::fs::remove_dir_all(dir);
}

fn tempdir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pgap-examples-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
