//! The Debian package `pgap` (cargo-deb, `[package.metadata.deb]` in planner-service/Cargo.toml):
//! built from the binaries this test run already has (`--no-build`, no second build), it holds
//! the daemons, pgap-topic, the units, the sysusers.d and tmpfiles.d entries and the example
//! configuration as conffiles; extracted to a scratch root, its units pass
//! `systemd-analyze verify` with their ExecStart binaries resolved inside that root, its
//! sysusers.d entry creates the `pgap` user and its tmpfiles.d entry a private `/run/pgap`.

use std::collections::BTreeSet;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

use pgap_tests::{bin, bin_dir, repo_root};

/// The cargo-deb version .ci/run installs (the `--profile dev --no-build` use is checked with it).
const CARGO_DEB_INSTALL: &str = "cargo install cargo-deb --locked --version 3.8.0";

const BINARIES: [&str; 5] = ["planner-service", "driver-shim", "sim-feeder", "pgap-topic", "pgap-rplidar"];
const UNITS: [&str; 5] = [
    "pgap.target",
    "pgap-driver-shim.service",
    "pgap-planner.service",
    "pgap-sim-feeder.service",
    "pgap-rplidar.service",
];
const CONFIGS: [&str; 4] = ["planner-service.toml", "driver-shim.toml", "sim-feeder.toml", "rplidar.toml"];

struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn run(cmd: &mut Command) -> Output {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".into())
}

/// Builds the package from the binaries in this test's profile directory; returns its path.
fn build_package(out_dir: &Path) -> PathBuf {
    let version = Command::new(cargo()).args(["deb", "--version"]).output();
    assert!(
        version.as_ref().is_ok_and(|o| o.status.success()),
        "cargo-deb is not installed; install it with `{CARGO_DEB_INSTALL}` (.ci/run does)"
    );
    for b in BINARIES {
        bin(b);
    }
    // The profile whose binaries `cargo test` built: target/debug is cargo's `dev` profile.
    // cargo-deb warns that it is meant for release builds; the package built here is for
    // checking, a robot's comes from `cargo build --release` (docs/DEPLOYMENT.md).
    let profile = match bin_dir().file_name().and_then(|n| n.to_str()) {
        Some("debug") | None => "dev".to_owned(),
        Some(other) => other.to_owned(),
    };
    let started = Instant::now();
    run(Command::new(cargo())
        .current_dir(repo_root())
        .args(["deb", "-p", "planner-service", "--no-build", "--fast", "--profile", &profile, "--output"])
        .arg(out_dir));
    eprintln!("cargo deb took {:.1} s", started.elapsed().as_secs_f64());
    let debs: Vec<PathBuf> = std::fs::read_dir(out_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "deb"))
        .collect();
    assert_eq!(debs.len(), 1, "one .deb in {}: {debs:?}", out_dir.display());
    debs.into_iter().next().unwrap()
}

/// `dpkg-deb -c`: path (without the leading `.`) → mode string, for files only.
fn contents(deb: &Path) -> Vec<(String, String)> {
    let out = run(Command::new("dpkg-deb").arg("-c").arg(deb));
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| {
            let fields: Vec<&str> = l.split_whitespace().collect();
            let (mode, path) = (fields.first()?, fields.last()?);
            (!mode.starts_with('d')).then(|| (path.trim_start_matches('.').to_owned(), (*mode).to_owned()))
        })
        .collect()
}

/// Copies the host's standard targets and slices (sysinit.target, ...) into the scratch root so
/// that `systemd-analyze --root` finds the units' implicit dependencies, as on a real system.
fn add_host_targets(root: &Path) {
    let dir = root.join("usr/lib/systemd/system");
    for host_dir in ["/usr/lib/systemd/system", "/lib/systemd/system"] {
        let Ok(entries) = std::fs::read_dir(host_dir) else { continue };
        for e in entries.flatten() {
            let name = e.file_name();
            let n = name.to_string_lossy();
            if (n.ends_with(".target") || n.ends_with(".slice")) && !dir.join(&name).exists() {
                // Symlinked aliases resolve to their target's contents.
                if let Ok(bytes) = std::fs::read(e.path()) {
                    std::fs::write(dir.join(&name), bytes).unwrap();
                }
            }
        }
    }
}

/// The tools the package test needs beyond the toolchain: cargo-deb, dpkg-deb and systemd's.
/// On a developer's machine without them the test says what is missing and skips, so that
/// `cargo test --workspace` needs only the toolchain and the C compilers; `.ci/run` installs
/// cargo-deb and sets `PGAP_REQUIRE_PACKAGE_TOOLS=1`, so in CI a missing tool fails the test.
fn missing_tools() -> Vec<&'static str> {
    let works = |cmd: &mut Command| cmd.output().is_ok_and(|o| o.status.success());
    let mut missing = Vec::new();
    if !works(Command::new(cargo()).args(["deb", "--version"])) {
        missing.push("cargo-deb");
    }
    if !works(Command::new("dpkg-deb").arg("--version")) {
        missing.push("dpkg-deb");
    }
    for tool in ["systemd-analyze", "systemd-sysusers", "systemd-tmpfiles"] {
        if !works(Command::new(tool).arg("--version")) {
            missing.push(tool);
        }
    }
    missing
}

#[test]
fn the_debian_package_installs_the_stack_and_its_units_verify() {
    let missing = missing_tools();
    if !missing.is_empty() {
        let msg = format!(
            "the package test needs {}: install cargo-deb with `{CARGO_DEB_INSTALL}` and Debian's \
             dpkg and systemd packages",
            missing.join(", ")
        );
        assert!(std::env::var_os("PGAP_REQUIRE_PACKAGE_TOOLS").is_none(), "{msg}");
        eprintln!("SKIPPED: {msg}");
        return;
    }
    let scratch = Scratch(std::env::temp_dir().join(format!("pgap-package-{}", std::process::id())));
    let out_dir = scratch.0.join("out");
    std::fs::create_dir_all(&out_dir).unwrap();
    let deb = build_package(&out_dir);

    // Contents: exactly the stack, where Debian policy puts it.
    let files = contents(&deb);
    let paths: BTreeSet<&str> = files.iter().map(|(p, _)| p.as_str()).collect();
    let mut expected: BTreeSet<String> = BTreeSet::new();
    expected.extend(BINARIES.iter().map(|b| format!("/usr/bin/{b}")));
    expected.extend(UNITS.iter().map(|u| format!("/usr/lib/systemd/system/{u}")));
    expected.extend(CONFIGS.iter().map(|c| format!("/etc/pgap/{c}")));
    expected.extend(
        [
            "/usr/lib/sysusers.d/pgap.conf",
            "/usr/lib/tmpfiles.d/pgap.conf",
            "/usr/share/doc/pgap/DEPLOYMENT.md",
            "/usr/share/doc/pgap/INTERFACES.md",
            "/usr/share/doc/pgap/copyright",
            "/usr/share/pgap/worlds/sector.yaml",
            "/usr/share/pgap/worlds/sector.png",
        ]
        .map(String::from),
    );
    let expected_refs: BTreeSet<&str> = expected.iter().map(String::as_str).collect();
    assert_eq!(paths, expected_refs, "package contents");
    for (path, mode) in &files {
        let want = if path.starts_with("/usr/bin/") { "-rwxr-xr-x" } else { "-rw-r--r--" };
        assert_eq!(mode, want, "{path}");
    }

    // Control: the name, what it depends on, and /etc/pgap's files as conffiles.
    let control = run(Command::new("dpkg-deb").arg("-f").arg(&deb).args(["Package", "Architecture", "Depends"]));
    let control = String::from_utf8(control.stdout).unwrap();
    assert!(control.contains("Package: pgap\n"), "{control}");
    let depends = control.lines().find_map(|l| l.strip_prefix("Depends: ")).expect("Depends");
    assert!(depends.contains("libc6") && depends.contains("systemd"), "Depends: {depends}");
    let ctl = scratch.0.join("control");
    run(Command::new("dpkg-deb").arg("-e").arg(&deb).arg(&ctl));
    let conffiles = std::fs::read_to_string(ctl.join("conffiles")).expect("a conffiles list");
    let conffiles: BTreeSet<&str> = conffiles.lines().collect();
    let want: BTreeSet<String> = CONFIGS.iter().map(|c| format!("/etc/pgap/{c}")).collect();
    assert_eq!(conffiles, want.iter().map(String::as_str).collect(), "conffiles");
    for script in ["postinst", "prerm", "postrm"] {
        let path = ctl.join(script);
        let mode = std::fs::metadata(&path).unwrap_or_else(|_| panic!("no {script}")).permissions().mode();
        assert_eq!(mode & 0o111, 0o111, "{script} executable");
        run(Command::new("sh").arg("-n").arg(&path));
    }
    let postinst = std::fs::read_to_string(ctl.join("postinst")).unwrap();
    assert!(postinst.contains("systemd-sysusers") && postinst.contains("systemd-tmpfiles"), "{postinst}");

    // Extracted: the files are the repository's.
    let root = scratch.0.join("root");
    run(Command::new("dpkg-deb").arg("-x").arg(&deb).arg(&root));
    for c in CONFIGS {
        let packaged = std::fs::read(root.join("etc/pgap").join(c)).unwrap();
        assert_eq!(packaged, std::fs::read(repo_root().join("deploy/config").join(c)).unwrap(), "{c}");
    }
    for u in UNITS {
        let packaged = std::fs::read(root.join("usr/lib/systemd/system").join(u)).unwrap();
        assert_eq!(packaged, std::fs::read(repo_root().join("deploy/systemd").join(u)).unwrap(), "{u}");
    }
    // The packaged daemons accept the packaged configuration.
    for (daemon, config) in [("planner-service", "planner-service.toml"), ("driver-shim", "driver-shim.toml")] {
        run(Command::new(root.join("usr/bin").join(daemon))
            .arg("--check-config")
            .arg("--config")
            .arg(root.join("etc/pgap").join(config)));
    }

    // The units verify inside the root: ExecStart= and ExecStartPre= must name the packaged
    // binaries. Unknown keys are only warnings, so any message about a unit fails the test.
    assert!(
        Command::new("systemd-analyze").arg("--version").output().is_ok_and(|o| o.status.success()),
        "systemd-analyze is required (Debian package systemd)"
    );
    add_host_targets(&root);
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(format!("--root={}", root.display()))
        .args(UNITS)
        .output()
        .unwrap();
    let said = text(&out);
    assert!(out.status.success() && said.trim().is_empty(), "systemd-analyze verify --root: {said}");

    // sysusers.d: the pgap user, no login, in dialout; tmpfiles.d: /run/pgap owner-only.
    run(Command::new("systemd-sysusers").arg(format!("--root={}", root.display())).arg("pgap.conf"));
    let passwd = std::fs::read_to_string(root.join("etc/passwd")).unwrap();
    let pgap = passwd.lines().find(|l| l.starts_with("pgap:")).unwrap_or_else(|| panic!("no pgap user: {passwd}"));
    let fields: Vec<&str> = pgap.split(':').collect();
    assert!(fields[6].ends_with("nologin"), "{pgap}");
    let uid: u32 = fields[2].parse().unwrap();
    assert!(uid > 0 && uid < 1000, "a system user: {pgap}");
    let group = std::fs::read_to_string(root.join("etc/group")).unwrap();
    let dialout = group.lines().find(|l| l.starts_with("dialout:")).expect("dialout group");
    assert!(dialout.rsplit(':').next().unwrap().split(',').any(|m| m == "pgap"), "{dialout}");
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        run(Command::new("systemd-tmpfiles").arg(format!("--root={}", root.display())).args(["--create", "pgap.conf"]));
        let run_dir = std::fs::metadata(root.join("run/pgap")).expect("/run/pgap created");
        assert!(run_dir.is_dir());
        assert_eq!(run_dir.mode() & 0o7777, 0o700, "/run/pgap mode");
        assert_eq!(run_dir.uid(), uid, "/run/pgap owned by pgap");
    } else {
        eprintln!("not root: the tmpfiles.d entry's chown is not tried");
    }
}
