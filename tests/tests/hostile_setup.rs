//! Settings that start-up refuses are refused by every daemon's `--check-config` too (the systemd
//! units run it as `ExecStartPre`), with one clear error line and no panic: domain names that
//! are paths or empty, relative roots, a root that is a regular file, roots too long for the
//! names iceoryx2 creates below them; and configuration or map files that are devices or FIFOs.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use pgap_tests::{bin, repo_root};

/// A scratch directory removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let d = std::env::temp_dir().join(format!("pgap-hostile-{}-{tag}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `cmd` to its end; a process still running after a minute is killed and reported as hung
/// (a FIFO without a writer used to block the loaders forever).
fn finish(mut cmd: Command) -> Output {
    let mut child = cmd
        .current_dir(repo_root())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{cmd:?} hung");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (mut stdout, mut stderr) = (Vec::new(), Vec::new());
    child.stdout.take().unwrap().read_to_end(&mut stdout).unwrap();
    child.stderr.take().unwrap().read_to_end(&mut stderr).unwrap();
    Output { status, stdout, stderr }
}

/// Workspace binary `name`, outside any domain the test runner's environment names.
fn daemon(name: &str) -> Command {
    let mut c = Command::new(bin(name));
    c.env_remove("PGAP_DOMAIN").env_remove("PGAP_IPC_ROOT");
    c
}

/// The three daemons' configuration checks, each with `extra` arguments.
fn checks(extra: &[&str], env: &[(&str, &str)]) -> Vec<(String, Output)> {
    let mut shim = daemon("driver-shim");
    shim.arg("--check-config").args(extra);
    let mut planner = daemon("planner-service");
    planner.arg("--check-config").args(extra);
    let mut sim = daemon("sim-feeder");
    sim.args(["serve", "--map", "worlds/sector.yaml", "--start", "-9,6.2,0", "--check-config"]).args(extra);
    [shim, planner, sim]
        .into_iter()
        .map(|mut c| {
            for (k, v) in env {
                c.env(k, v);
            }
            (format!("{c:?}"), finish(c))
        })
        .collect()
}

/// The command failed with the configuration-error exit code and an error line containing
/// `expected`, without a panic.
fn refused(what: &str, out: &Output, expected: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    let code = i32::from(interfaces::exit::CONFIG);
    assert_eq!(out.status.code(), Some(code), "{what}: must fail with exit code {code}\n{err}");
    assert!(err.contains(expected), "{what}: the error must say {expected:?}\n{err}");
    assert!(!err.contains("panicked"), "{what}: panicked\n{err}");
}

fn root_of_len(dir: &Path, len: usize) -> String {
    let base = format!("{}/", dir.display());
    assert!(base.len() < len);
    format!("{base}{}", "r".repeat(len - base.len()))
}

#[test]
fn check_config_refuses_the_domains_start_up_refuses() {
    let dir = Scratch::new("dom");
    let good_root = dir.0.join("root").display().to_string();
    let file = dir.0.join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let file = file.display().to_string();
    let below_file = format!("{file}/below");
    let long_165 = root_of_len(&dir.0, 165);
    let long_70 = root_of_len(&dir.0, 70);
    // As flags.
    let cases: [(&[&str], &str); 8] = [
        (&["--domain", "../x", "--ipc-root", &good_root], "domain name '../x'"),
        (&["--domain", "a/b", "--ipc-root", &good_root], "domain name 'a/b'"),
        (&["--domain=", "--ipc-root", &good_root], "domain name ''"),
        (&["--ipc-root", "relative/root"], "must be absolute"),
        (&["--ipc-root", &file], "not a directory"),
        (&["--ipc-root", &below_file], "not a directory"),
        (&["--ipc-root", &long_165], "at most 56 fit"),
        (&["--ipc-root", &long_70], "at most 56 fit"),
    ];
    for (args, expected) in cases {
        for (what, out) in checks(args, &[]) {
            refused(&what, &out, expected);
        }
    }
    // From the environment, as the units set it.
    for (env, expected) in [
        (&[("PGAP_DOMAIN", "../x"), ("PGAP_IPC_ROOT", good_root.as_str())][..], "domain name '../x'"),
        (&[("PGAP_IPC_ROOT", "relative/root")][..], "must be absolute"),
        (&[("PGAP_IPC_ROOT", file.as_str())][..], "not a directory"),
    ] {
        for (what, out) in checks(&[], env) {
            refused(&what, &out, expected);
        }
    }
    // From the configuration files' [ipc] section.
    let shim_cfg = dir.0.join("shim.toml");
    let planner_cfg = dir.0.join("planner.toml");
    let sim_cfg = dir.0.join("sim.toml");
    for (ipc, expected) in [
        ("domain = \"a/b\"".to_owned(), "domain name 'a/b'"),
        ("domain = \"\"".to_owned(), "domain name ''"),
        (format!("root_path = \"{file}\""), "not a directory"),
        (format!("root_path = \"{long_70}\""), "at most 56 fit"),
    ] {
        for cfg in [&shim_cfg, &planner_cfg, &sim_cfg] {
            std::fs::write(cfg, format!("[ipc]\n{ipc}\n")).unwrap();
        }
        let mut shim = daemon("driver-shim");
        shim.arg("--check-config").arg("--config").arg(&shim_cfg);
        let mut planner = daemon("planner-service");
        planner.arg("--check-config").arg("--config").arg(&planner_cfg);
        let mut sim = daemon("sim-feeder");
        sim.arg("--config").arg(&sim_cfg).args([
            "serve",
            "--map",
            "worlds/sector.yaml",
            "--start",
            "-9,6.2,0",
            "--check-config",
        ]);
        for c in [shim, planner, sim] {
            let what = format!("{c:?} with [ipc] {ipc}");
            refused(&what, &finish(c), expected);
        }
    }
    // The longest root that fits passes, and nothing was created by any check.
    let fits = root_of_len(&dir.0, 56);
    for (what, out) in checks(&["--ipc-root", &fits], &[]) {
        assert!(out.status.success(), "{what}: {}", String::from_utf8_lossy(&out.stderr));
    }
    assert!(!Path::new(&fits).exists(), "--check-config created the root");
}

#[test]
fn a_root_too_long_for_iceoryx2_is_a_clear_error_at_start_not_a_panic() {
    let dir = Scratch::new("long");
    // 165 bytes made iceoryx2 panic in named_concept.rs (exit 101); 70 bytes failed the lockstep
    // listener with only "ResourceCreationFailed".
    for (len, lockstep) in [(165, false), (70, true)] {
        let root = root_of_len(&dir.0, len);
        let mut shim = daemon("driver-shim");
        shim.args(["--ipc-root", &root]);
        if lockstep {
            shim.args(["--set", "clock.mode=lockstep"]);
        }
        let out = finish(shim);
        refused(&format!("driver-shim with a {len}-byte root"), &out, "at most 56 fit");
        assert!(!Path::new(&root).exists(), "the refused root was created");
    }
}

#[test]
fn configuration_and_map_files_that_are_devices_or_fifos_are_refused_at_once() {
    let dir = Scratch::new("files");
    let fifo = dir.0.join("fifo.toml");
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let root = dir.0.join("root").display().to_string();
    for (file, kind) in [(Path::new("/dev/zero"), "character device"), (fifo.as_path(), "FIFO")] {
        let mut shim = daemon("driver-shim");
        shim.args(["--check-config", "--ipc-root", &root, "--config"]).arg(file);
        let mut planner = daemon("planner-service");
        planner.args(["--check-config", "--ipc-root", &root, "--config"]).arg(file);
        let mut sim = daemon("sim-feeder");
        sim.arg("--config").arg(file).args(["serve", "--map", "worlds/sector.yaml", "--start", "-9,6.2,0"]);
        sim.args(["--check-config", "--ipc-root", &root]);
        for c in [shim, planner, sim] {
            let what = format!("{c:?}");
            refused(&what, &finish(c), kind);
        }
    }
    // A known map on /dev/zero, and a map whose image is a link to /dev/zero inside its directory.
    std::os::unix::fs::symlink("/dev/zero", dir.0.join("zero.png")).unwrap();
    let yaml = dir.0.join("m.yaml");
    std::fs::write(
        &yaml,
        "image: zero.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .unwrap();
    for map in [Path::new("/dev/zero"), yaml.as_path()] {
        let mut planner = daemon("planner-service");
        planner.args(["--check-config", "--ipc-root", &root, "--set"]).arg(format!("global.known_map={:?}", map));
        let mut sim = daemon("sim-feeder");
        sim.args(["serve", "--start", "0,0,0", "--check-config", "--ipc-root", &root, "--map"]).arg(map);
        for c in [planner, sim] {
            let what = format!("{c:?}");
            refused(&what, &finish(c), "character device");
        }
    }
}
