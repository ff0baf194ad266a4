//! Every example of every binary's `--help` runs. The examples are the lines under "Examples:"
//! that start with the binary's name; each runs from the repository root (its paths are the
//! repository's files) in an isolated domain (PGAP_DOMAIN/PGAP_IPC_ROOT). One that starts a
//! daemon must come up and stay up, then stop cleanly on SIGTERM; any other must exit 0. Output
//! directories of `sim-feeder run`/`bench` go to a scratch directory.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::Duration;

use pgap_tests::sim::Scratch;
use pgap_tests::{TestDomain, bin, repo_root};

/// Every binary and subcommand with a help text.
const HELPS: [&[&str]; 16] = [
    &["planner-service"],
    &["planner-service", "replay"],
    &["driver-shim"],
    &["sim-feeder"],
    &["sim-feeder", "run"],
    &["sim-feeder", "bench"],
    &["sim-feeder", "serve"],
    &["pgap-topic"],
    &["pgap-topic", "echo"],
    &["pgap-topic", "pub"],
    &["pgap-topic", "record"],
    &["pgap-topic", "mcap"],
    &["pgap-topic", "foxglove"],
    &["pgap-topic", "play"],
    &["pgap-topic", "render"],
    &["pgap-rplidar"],
];

/// The binaries whose top-level help must show examples.
const WITH_EXAMPLES: [&str; 5] = ["planner-service", "driver-shim", "sim-feeder", "pgap-topic", "pgap-rplidar"];

/// The examples of `help`: the lines after "Examples:" up to a blank line, each starting with
/// `name`; a line ending in `\` continues on the next. Any other line there fails the test (an
/// example clap wrapped, or prose among the examples).
fn examples(help: &str, name: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut inside = false;
    let mut continued = false;
    for line in help.lines() {
        let t = line.trim();
        if t == "Examples:" {
            inside = true;
        } else if inside && t.is_empty() {
            inside = false;
        } else if inside {
            let (text, more) = match t.strip_suffix('\\') {
                Some(head) => (head.trim_end(), true),
                None => (t, false),
            };
            if continued {
                let last = out.last_mut().unwrap();
                last.push(' ');
                last.push_str(text);
            } else {
                assert!(t.starts_with(&format!("{name} ")), "not a runnable example of {name}: {line:?}");
                out.push(text.to_owned());
            }
            continued = more;
        }
    }
    out
}

/// Splits a shell command line: words, '...' and "..." quoting, backslash escapes, and a
/// `# comment` at the end.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut has_word = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\'' => {
                has_word = true;
                for c in chars.by_ref() {
                    if c == '\'' {
                        break;
                    }
                    cur.push(c);
                }
            }
            '"' => {
                has_word = true;
                while let Some(c) = chars.next() {
                    match c {
                        '"' => break,
                        '\\' => cur.extend(chars.next()),
                        c => cur.push(c),
                    }
                }
            }
            '\\' => {
                has_word = true;
                cur.extend(chars.next());
            }
            '#' if !has_word => break,
            c if c.is_whitespace() => {
                if has_word {
                    out.push(std::mem::take(&mut cur));
                    has_word = false;
                }
            }
            c => {
                has_word = true;
                cur.push(c);
            }
        }
    }
    if has_word {
        out.push(cur);
    }
    out
}

fn help_text(args: &[&str]) -> String {
    let o = std::process::Command::new(bin(args[0])).args(&args[1..]).arg("--help").output().unwrap();
    assert!(o.status.success(), "{args:?} --help failed");
    String::from_utf8(o.stdout).unwrap()
}

/// A command that starts a long-running process rather than doing one thing and exiting.
fn is_daemon(w: &[String]) -> bool {
    let one_shot = w.iter().any(|a| a == "--check-config" || a == "--print-default-config");
    match w[0].as_str() {
        "planner-service" => !one_shot && w.get(1).is_none_or(|a| a != "replay"),
        "driver-shim" | "pgap-rplidar" => !one_shot,
        "sim-feeder" => !one_shot && w.get(1).is_some_and(|a| a == "serve"),
        "pgap-topic" => w.get(1).is_some_and(|a| a == "foxglove"),
        _ => false,
    }
}

fn stop(child: &mut Child, what: &str) {
    // SAFETY: sends SIGTERM to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = pgap_tests::eventually(Duration::from_secs(20), || child.try_wait().unwrap())
        .unwrap_or_else(|| panic!("{what}: did not stop within 20 s of SIGTERM"));
    assert_eq!(status.code(), Some(0), "{what}: not a clean stop: {status:?}");
}

/// Runs one example in `td`; `scratch` takes its outputs.
fn run_example(td: &mut TestDomain, w: &[String], scratch: &Scratch, n: usize) {
    let what = w.join(" ");
    let mut cmd = td.command(&w[0]);
    cmd.args(&w[1..]).current_dir(repo_root());
    if w[0] == "sim-feeder" && w.get(1).is_some_and(|a| a == "run" || a == "bench") && !w.iter().any(|a| a == "--out") {
        cmd.arg("--out").arg(scratch.0.join(format!("out{n}")));
    }
    if is_daemon(w) {
        let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        std::thread::sleep(Duration::from_secs(2));
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            let _ = std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err);
            panic!("{what}: exited at start ({status:?}): {err}");
        }
        stop(&mut child, &what);
    } else {
        let o = cmd.output().unwrap();
        assert!(
            o.status.success(),
            "{what}: {:?}\n{}\n{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
}

#[test]
fn the_words_of_an_example_are_split_like_a_shell() {
    assert_eq!(words("a --x 'q {\"a\":1}' \"b c\" d\\ e   # note"), ["a", "--x", "q {\"a\":1}", "b c", "d e"]);
    assert_eq!(words("a b=\"/x\" c#d"), ["a", "b=/x", "c#d"]);
}

#[test]
fn every_help_example_runs() {
    let scratch = Scratch::new("help");
    let mut all = Vec::new();
    for args in HELPS {
        let found = examples(&help_text(args), args[0]);
        if WITH_EXAMPLES.contains(&args[0]) && args.len() == 1 {
            assert!(!found.is_empty(), "{args:?} --help shows no example");
        }
        all.extend(found);
    }
    all.sort();
    all.dedup();
    let (topic, others): (Vec<_>, Vec<_>) = all.iter().map(|l| words(l)).partition(|w| w[0] == "pgap-topic");
    // The examples that read a log (or view a domain) run in a domain of their own, on the log of
    // a short lockstep run in place of the logs they name; their outputs go to the scratch
    // directory.
    let with_log =
        |w: &Vec<String>| w.get(1).is_some_and(|a| ["mcap", "play", "render", "foxglove"].contains(&a.as_str()));
    let (logs, topic): (Vec<_>, Vec<_>) = topic.into_iter().partition(with_log);
    let log = scratch.0.join("example.pgaplog");
    let o = TestDomain::new("helplg")
        .command("sim-feeder")
        .args(["run", "--scenarios", "worlds/scenarios.csv", "--family", "sector", "--seed", "0"])
        .args(["--robot", "holonomic", "--timeout", "2"])
        .arg("--out")
        .arg(scratch.0.join("logrun"))
        .arg("--record")
        .arg(&log)
        .current_dir(repo_root())
        .output()
        .unwrap();
    assert!(log.is_file(), "no log for the examples: {}", String::from_utf8_lossy(&o.stderr));
    let mut td = TestDomain::new("helplg");
    for (n, w) in logs.iter().enumerate() {
        let w: Vec<String> = w
            .iter()
            .map(|a| match a.rsplit_once('.').map(|(_, ext)| ext) {
                Some("pgaplog") => log.display().to_string(),
                Some("mcap" | "png") => scratch.0.join(Path::new(a).file_name().unwrap()).display().to_string(),
                _ => a.clone(),
            })
            .collect();
        run_example(&mut td, &w, &scratch, 3000 + n);
    }
    let n_logs = logs.len();
    for (n, w) in others.iter().enumerate() {
        let mut td = TestDomain::new("help");
        run_example(&mut td, w, &scratch, n);
    }
    // pgap-topic's examples act on a running stack: a planner (goals) and a driver-shim
    // (e-stops); `clean` runs after they stopped, on what they left.
    let mut td = TestDomain::new("helptp");
    let mut planner = td.command("planner-service").stdout(Stdio::null()).spawn().unwrap();
    let mut shim = td.command("driver-shim").stdout(Stdio::null()).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let (clean, live): (Vec<_>, Vec<_>) = topic.iter().partition(|w| w.get(1).is_some_and(|a| a == "clean"));
    for (n, w) in live.iter().enumerate() {
        run_example(&mut td, w, &scratch, 1000 + n);
    }
    stop(&mut planner, "planner-service");
    stop(&mut shim, "driver-shim");
    for w in clean {
        run_example(&mut td, w, &scratch, 2000);
    }
    assert!(n_logs >= 8, "only {n_logs} examples of mcap, play, render and foxglove");
    assert!(others.len() + topic.len() + n_logs >= 20, "only {} examples found", others.len() + topic.len() + n_logs);
}
