//! pgap-topic: look at and inject messages on the Potential Gap topics, like `ros2 topic`; play
//! logs back, convert them to MCAP and serve the topics live to Foxglove.
//!
//! Messages are JSON on the command line and one JSON object per line on output, with the field
//! names of the message types (docs/INTERFACES.md).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use interfaces::domain::DomainArgs;
use interfaces::log::LogWriter;
use interfaces::msg::*;
use interfaces::topics::{self, Topic, TopicId, TopicVisitor};
use interfaces::{Ipc, IpcConfig, ShutdownFlag, Subscriber};
use serde::Deserialize;

mod live;
mod play;

#[derive(Parser, Debug)]
#[command(
    name = "pgap-topic",
    version,
    about = "List, print and publish messages on the Potential Gap topics",
    long_about = "List, print and publish messages on the Potential Gap shared-memory topics.\n\n\
        Topics are named by their service name (pgap/scan) or short name (scan). Messages are \
        JSON objects with the field names of docs/INTERFACES.md.\n\n\
        `pub` waits for a subscriber and fails (exit code 1) if none appears; an e-stop is \
        confirmed by driver-shim's pgap/drive_state and a goal by the planner's \
        pgap/planner_status, or the command fails.\n\n\
        Exit codes: 0 done, 1 failure (not delivered, not confirmed), 2 usage error, 3 an unusable \
        domain, 130 interrupted (README.md, section Exit codes).\n\n\
        Examples:\n  pgap-topic list\n  pgap-topic echo planner_status --count 5\n  \
        pgap-topic pub estop '{\"stamp_ns\":0,\"engage\":1,\"source\":7}'   # stop\n  \
        pgap-topic pub estop '{\"stamp_ns\":0,\"engage\":0,\"source\":7}'   # release\n  \
        pgap-topic pub goal \\\n  \
        '{\"stamp_ns\":0,\"goal_id\":1,\"x\":3.0,\"y\":1.0,\"yaw\":0.0,\
        \"tolerance\":0.5,\"command\":0,\"_reserved\":0}'\n  \
        pgap-topic clean   # remove what a stopped domain left in /dev/shm and its root\n  \
        pgap-topic foxglove --map worlds/sector_known.yaml   # then open ws://localhost:8765 in Foxglove\n  \
        pgap-topic mcap runs/incident.pgaplog incident.mcap\n  \
        pgap-topic play runs/incident.pgaplog --rate 0.5\n  \
        pgap-topic render runs/run.pgaplog run.png"
)]
struct Cli {
    #[command(flatten)]
    domain: DomainArgs,
    #[command(subcommand)]
    command: Command,
}

/// Longest duration any option accepts \[s\]: long enough for any session, short enough that no
/// deadline computed from it overflows.
const MAX_SECONDS: f64 = 365.0 * 24.0 * 3600.0;
/// Highest accepted `--rate` \[Hz\].
const MAX_RATE_HZ: f64 = 1000.0;

#[derive(Subcommand, Debug)]
enum Command {
    /// Print every topic with its message type, size and QoS.
    List,
    /// Print messages of a topic as JSON lines.
    Echo {
        /// Topic name (pgap/scan or scan).
        topic: String,
        /// Stop after this many messages.
        #[arg(long)]
        count: Option<usize>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
        timeout: Option<f64>,
    },
    /// Publish a message given as JSON. Waits for a subscriber (exit code 1 if none appears),
    /// keeps the message available until it is read, and confirms an e-stop by the drive state
    /// and a goal by the planner status (exit code 1 when not confirmed).
    Pub {
        /// Topic name (pgap/scan or scan).
        topic: String,
        /// The message as a JSON object; a `stamp_ns` of 0 is replaced by the current time.
        json: String,
        /// Publish this many times.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        repeat: u64,
        /// Rate of repeated publishing \[Hz\], above 0 and at most 1000.
        #[arg(long, default_value_t = 10.0, value_parser = rate_hz)]
        rate: f64,
        /// Wait up to this many seconds for a subscriber before the first message; none is an
        /// error.
        #[arg(long, value_name = "SECONDS", default_value_t = 2.0, value_parser = seconds)]
        wait_subscriber: f64,
        /// e-stop and goal: wait up to this many seconds for driver-shim's drive state or the
        /// planner's status to show the message took effect; none is an error.
        #[arg(long, value_name = "SECONDS", default_value_t = 3.0, value_parser = seconds)]
        confirm_timeout: f64,
        /// e-stop and goal: do not wait for the confirmation (no driver-shim or planner runs).
        #[arg(long)]
        no_confirm: bool,
        /// Other topics: keep the publisher this many seconds after the last message, so that
        /// subscribers reading at their own rate still find it (a publisher's samples vanish with it).
        #[arg(long, value_name = "SECONDS", default_value_t = 0.5, value_parser = seconds)]
        linger: f64,
    },
    /// Record every topic into a log file (the .pgaplog format, see docs/INTERFACES.md) until
    /// interrupted; `planner-service replay FILE` feeds it back through the planner.
    Record {
        /// Output file.
        file: PathBuf,
        /// Stop after this many seconds.
        #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
        duration: Option<f64>,
        /// planner-service's arguments in the recorded run, kept in the header for replay
        /// (repeatable, e.g. --planner-arg=--preset --planner-arg=holonomic).
        #[arg(long = "planner-arg", allow_hyphen_values = true)]
        planner_args: Vec<String>,
        /// Free text kept in the header.
        #[arg(long, default_value = "")]
        note: String,
        /// Write FILE as MCAP (the channels of `pgap-topic mcap`) instead of a .pgaplog; the
        /// messages go to FILE.pgaplog.part while recording, which is converted and removed at
        /// the end (and stays usable if the recorder is killed).
        #[arg(long)]
        mcap: bool,
        /// With --mcap: the known map (a map_server YAML) to include.
        #[arg(long, value_name = "YAML", requires = "mcap")]
        map: Option<PathBuf>,
    },
    /// Convert a log (runs, flight-recorder incidents, `record`) into MCAP for Foxglove, with
    /// the channels and schemas of the live view (`foxglove`); docs/VISUALIZATION.md lists them.
    #[command(after_help = "Examples:\n  pgap-topic mcap runs/sector-0/run.pgaplog run.mcap\n  \
        pgap-topic mcap incident.pgaplog incident.mcap --map worlds/sector_known.yaml")]
    Mcap {
        /// The .pgaplog to read.
        input: PathBuf,
        /// The MCAP file to write (replaced if it exists).
        output: PathBuf,
        /// The known map (a map_server YAML) to include; by default the one named by the
        /// planner's `global.known_map` setting in the log's header, if any.
        #[arg(long, value_name = "YAML")]
        map: Option<PathBuf>,
    },
    /// Serve the domain's topics to the Foxglove app (Foxglove WebSocket protocol) until
    /// interrupted; open ws://HOST:PORT in Foxglove with docs/foxglove-layout.json. Only
    /// subscribes: never slows the planner (losses are counted and printed).
    #[command(after_help = "Examples:\n  pgap-topic foxglove --map worlds/sector_known.yaml\n  \
        pgap-topic foxglove --port 8766 --host 0.0.0.0   # reachable from other machines")]
    Foxglove {
        /// Address to listen on (0.0.0.0 to be reachable from other machines).
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port to listen on (0: any free port, printed).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// The known map (a map_server YAML) to show as /map.
        #[arg(long, value_name = "YAML")]
        map: Option<PathBuf>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "SECONDS", value_parser = positive_seconds)]
        duration: Option<f64>,
        /// Messages queued per client before the oldest are dropped.
        #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(16..=1_000_000))]
        backlog: u64,
    },
    /// Publish a log's messages back onto the topics, at the recorded pace scaled by --rate,
    /// to watch a recorded run or incident live or feed it to a changed planner.
    #[command(after_help = "Examples:\n  pgap-topic play incident.pgaplog\n  \
        pgap-topic play run.pgaplog --rate 0.25 --only scan --only odom --only goal --restamp")]
    Play {
        /// The .pgaplog to play.
        file: PathBuf,
        /// Speed factor on the recorded pace (2: twice as fast), above 0 and at most 1000.
        #[arg(long, default_value_t = 1.0, value_parser = rate_hz)]
        rate: f64,
        /// Publish as fast as possible, ignoring the recorded pace.
        #[arg(long, conflicts_with = "rate")]
        fast: bool,
        /// Only this topic (repeatable; all by default).
        #[arg(long, value_name = "TOPIC")]
        only: Vec<String>,
        /// Replace every message's stamp by the current time (for a planner on the wall clock).
        #[arg(long)]
        restamp: bool,
    },
    /// Draw a PNG of a log: the known map, the path driven, and at one moment the scan, the
    /// gaps with their local goals, the trajectory and the goal.
    #[command(after_help = "Examples:\n  pgap-topic render run.pgaplog run.png --at 12.5")]
    Render {
        /// The .pgaplog to read.
        input: PathBuf,
        /// The PNG to write.
        output: PathBuf,
        /// The moment drawn, seconds after the log's first message (default: the middle).
        #[arg(long, value_name = "SECONDS", value_parser = seconds)]
        at: Option<f64>,
        /// The known map (map_server YAML); by default the one the log's header names.
        #[arg(long, value_name = "YAML")]
        map: Option<PathBuf>,
        /// Pixels per metre.
        #[arg(long, default_value_t = 40.0, value_parser = pixels_per_metre)]
        scale: f64,
        /// Draw only a square of this half-width [m] around the robot at the moment drawn (a
        /// close-up); by default the whole map.
        #[arg(long, value_name = "METRES", value_parser = half_width)]
        around: Option<f64>,
    },
    /// Remove what a domain leaves behind once every process of it has exited (or was killed):
    /// the resources of dead processes, iceoryx2's management segment in /dev/shm and the empty
    /// root directory. Refuses while a live process is in the domain.
    Clean,
}

/// `--timeout 1e300` or `nan` must be a usage error, not a panic in `Duration::from_secs_f64`.
fn seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && (0.0..=MAX_SECONDS).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a number of seconds from 0 to {MAX_SECONDS}")),
    }
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    match seconds(s) {
        Ok(v) if v > 0.0 => Ok(v),
        _ => Err(format!("'{s}' is not a number of seconds above 0 and at most {MAX_SECONDS}")),
    }
}

fn pixels_per_metre(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && (1.0..=400.0).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a scale from 1 to 400 pixels per metre")),
    }
}

fn half_width(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && (0.1..=1000.0).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a half-width from 0.1 to 1000 m")),
    }
}

fn rate_hz(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= MAX_RATE_HZ => Ok(v),
        _ => Err(format!("'{s}' is not a rate above 0 and at most {MAX_RATE_HZ} Hz")),
    }
}

/// A signal ended `pub` before it was done: the exit code says so (128 + SIGINT, as a shell).
#[derive(Debug, thiserror::Error)]
#[error("interrupted by a signal after {sent} message(s), before {what}")]
struct Interrupted {
    sent: u64,
    what: &'static str,
}

fn main() -> ExitCode {
    interfaces::exit::require_cpu("pgap-topic");
    interfaces::logging::init();
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<Interrupted>().is_some() => {
            eprintln!("pgap-topic: error: {e:#}");
            ExitCode::from(interfaces::exit::INTERRUPTED)
        }
        Err(e) => interfaces::exit::report("pgap-topic", &e),
    }
}

fn run(cli: Cli) -> Result<()> {
    // An unusable name or root is a configuration error (exit code 3).
    let domain = cli.domain.resolve_domain(&IpcConfig::default())?;
    match cli.command {
        Command::List => {
            println!("{:<22} {:<28} {:>7}  QoS", "topic", "type", "bytes");
            for t in TopicId::ALL {
                let (size, qos) = (t.message_size(), t.qos());
                println!(
                    "{:<22} {:<28} {:>7}  history {} buffer {} publishers {} subscribers {}",
                    t.name(),
                    t.type_name(),
                    size,
                    qos.history_size,
                    qos.subscriber_buffer,
                    qos.max_publishers,
                    qos.max_subscribers
                );
            }
            Ok(())
        }
        Command::Echo { topic, count, timeout } => {
            let id = parse_topic(&topic)?;
            let ipc = Ipc::open(&domain, "pgap-topic")?;
            let stop = ShutdownFlag::install()?;
            let deadline = timeout.and_then(|s| Instant::now().checked_add(Duration::from_secs_f64(s)));
            id.visit(&mut Echo { ipc: &ipc, count, deadline, stop: &stop })
        }
        Command::Pub { topic, json, repeat, rate, wait_subscriber, confirm_timeout, no_confirm, linger } => {
            let id = parse_topic(&topic)?;
            let value = parse_json_object(&json)?;
            let ipc = Ipc::open(&domain, "pgap-topic")?;
            let stop = ShutdownFlag::install()?;
            let confirm = if no_confirm { None } else { Confirmation::for_message(&ipc, id, &value)? };
            let opts = PubOptions {
                repeat,
                period: Duration::from_secs_f64(1.0 / rate),
                wait: Duration::from_secs_f64(wait_subscriber),
                confirm_timeout: Duration::from_secs_f64(confirm_timeout),
                linger: Duration::from_secs_f64(linger),
            };
            id.visit(&mut Publish { ipc: &ipc, value: Some(value), opts: &opts, confirm, stop: &stop })
        }
        Command::Record { file, duration, planner_args, note, mcap, map } => {
            let ipc = Ipc::open(&domain, "pgap-recorder")?;
            let stop = ShutdownFlag::install()?;
            let mut header = interfaces::log::LogHeader::new("pgap-topic record", domain.name());
            header.planner_args = planner_args;
            header.note = note;
            let duration = duration.map(Duration::from_secs_f64);
            if !mcap {
                return record(&ipc, &file, &header, duration, &stop);
            }
            let mut part = file.clone().into_os_string();
            part.push(".pgaplog.part");
            let part = PathBuf::from(part);
            record(&ipc, &part, &header, duration, &stop)?;
            let summary = pgap_topic::mcap::convert_file(&part, &file, map.as_deref())?;
            std::fs::remove_file(&part).with_context(|| format!("cannot remove '{}'", part.display()))?;
            eprintln!("pgap-topic: wrote {} messages into {}", summary.frames, file.display());
            Ok(())
        }
        Command::Mcap { input, output, map } => {
            let summary = pgap_topic::mcap::convert_file(&input, &output, map.as_deref())?;
            let channels: Vec<String> = summary.channels.0.iter().map(|(c, n)| format!("{c} {n}")).collect();
            println!(
                "{}: {} messages into {} ({}{})",
                input.display(),
                summary.frames,
                output.display(),
                channels.join(", "),
                summary.map.map(|m| format!("; map {}", m.display())).unwrap_or_default()
            );
            Ok(())
        }
        Command::Foxglove { host, port, map, duration, backlog } => {
            let ipc = Ipc::open(&domain, "pgap-foxglove")?;
            let stop = ShutdownFlag::install()?;
            let opts = live::LiveOptions {
                host,
                port,
                map,
                duration: duration.map(Duration::from_secs_f64),
                backlog: backlog as usize,
            };
            live::serve(&ipc, &opts, &stop)
        }
        Command::Play { file, rate, fast, only, restamp } => {
            let only = only.iter().map(|t| parse_topic(t)).collect::<Result<Vec<_>>>()?;
            let ipc = Ipc::open(&domain, "pgap-player")?;
            let stop = ShutdownFlag::install()?;
            let opts = play::PlayOptions { rate: (!fast).then_some(rate), only, restamp };
            let sent = play::play(&ipc, &file, &opts, &stop)?;
            // A publisher's samples vanish with it: give subscribers a moment to read the last.
            nap(&stop, Duration::from_millis(500));
            eprintln!("pgap-topic: published {sent} messages from {}", file.display());
            if stop.is_set() {
                return Err(Interrupted { sent, what: "the end of the log" }.into());
            }
            Ok(())
        }
        Command::Render { input, output, at, map, scale, around } => {
            let opts = pgap_topic::render::RenderOptions { at_s: at, map, pixels_per_m: scale, around_m: around };
            let r = pgap_topic::render::render_file(&input, &output, &opts)?;
            println!(
                "{}: {} x {} pixels at {:.2} s into the log, {}",
                output.display(),
                r.width,
                r.height,
                r.at_s,
                r.drawn
            );
            Ok(())
        }
        Command::Clean => {
            let report = interfaces::ipc::clean_domain(&domain)?;
            let mut removed = Vec::new();
            if report.dead_nodes > 0 {
                removed.push(format!("the resources of {} dead process(es)", report.dead_nodes));
            }
            if report.management_segment {
                removed.push("iceoryx2's management segment".to_owned());
            }
            if report.root_removed {
                removed.push(format!("the root directory '{}'", domain.root().display()));
            }
            if removed.is_empty() {
                println!("domain '{}': nothing to clean", domain.name());
            } else {
                println!("domain '{}': removed {}", domain.name(), removed.join(", "));
            }
            if !report.remaining.is_empty() {
                bail!(
                    "left in place (in use by a domain of the same name with another root, or not iceoryx2's): {}",
                    report.remaining.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
                );
            }
            Ok(())
        }
    }
}

/// Drains every topic each millisecond into the log, in topic-code order; losses (a subscriber
/// buffer overflowing between two drains) show as gaps in the messages' sequence numbers.
fn record(
    ipc: &Ipc,
    file: &std::path::Path,
    header: &interfaces::log::LogHeader,
    duration: Option<Duration>,
    stop: &ShutdownFlag,
) -> Result<()> {
    let mut log = LogWriter::create(file, header).with_context(|| format!("cannot create '{}'", file.display()))?;
    let mut subscribe = Subscribe { ipc };
    let subs = TopicId::ALL.into_iter().map(|t| t.visit(&mut subscribe)).collect::<Result<Vec<_>>>()?;
    let started = Instant::now();
    let mut frames = 0u64;
    while !stop.is_set() && duration.is_none_or(|d| started.elapsed() < d) {
        let now = interfaces::clock::wall_now_ns();
        for sub in &subs {
            frames += sub.drain_into(&mut log, now)?;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    log.flush()?;
    eprintln!("pgap-topic: recorded {frames} messages into {}", file.display());
    Ok(())
}

/// One topic's subscriber in the recorder, its message type erased.
trait RecordedTopic {
    /// Writes every waiting message into `log`, received at `now`; the count written.
    fn drain_into(&self, log: &mut LogWriter<BufWriter<File>>, now: u64) -> Result<u64>;
}

impl<T: Message> RecordedTopic for (TopicId, Subscriber<T>) {
    fn drain_into(&self, log: &mut LogWriter<BufWriter<File>>, now: u64) -> Result<u64> {
        let (id, sub) = self;
        let mut written = 0;
        let mut failure = None;
        sub.drain(|m| {
            if failure.is_none() {
                match log.write(*id, now, m) {
                    Ok(()) => written += 1,
                    Err(e) => failure = Some(e),
                }
            }
        })?;
        match failure {
            Some(e) => Err(e.into()),
            None => Ok(written),
        }
    }
}

/// Subscribes to a topic for the recorder.
struct Subscribe<'a> {
    ipc: &'a Ipc,
}

impl TopicVisitor for Subscribe<'_> {
    type Output = Result<Box<dyn RecordedTopic>>;
    fn visit<T: Message>(&mut self, id: TopicId, topic: &'static Topic<T>) -> Self::Output {
        Ok(Box::new((id, self.ipc.subscriber(topic)?)))
    }
}

fn parse_topic(name: &str) -> Result<TopicId> {
    match TopicId::parse(name) {
        Some(t) => Ok(t),
        None => bail!("unknown topic '{name}'; `pgap-topic list` shows them"),
    }
}

/// `echo`: prints a topic's messages as JSON lines.
struct Echo<'a> {
    ipc: &'a Ipc,
    count: Option<usize>,
    deadline: Option<Instant>,
    stop: &'a ShutdownFlag,
}

impl TopicVisitor for Echo<'_> {
    type Output = Result<()>;
    fn visit<T: Message>(&mut self, _: TopicId, topic: &'static Topic<T>) -> Result<()> {
        let Echo { ipc, count, deadline, stop } = *self;
        let sub = ipc.subscriber(topic)?;
        let mut seen = 0usize;
        let stdout = std::io::stdout();
        while !stop.is_set() && count.is_none_or(|c| seen < c) && deadline.is_none_or(|d| Instant::now() < d) {
            let mut out = stdout.lock();
            let mut failure = None;
            sub.drain(|m| {
                if count.is_none_or(|c| seen < c) {
                    seen += 1;
                    if let Err(e) = serde_json::to_writer(&mut out, m).map_err(anyhow::Error::from).and_then(|_| {
                        writeln!(out)?;
                        Ok(())
                    }) {
                        failure = Some(e);
                    }
                }
            })?;
            out.flush()?;
            drop(out);
            if let Some(e) = failure {
                return Err(e);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }
}

fn parse_json_object(json: &str) -> Result<serde_json::Value> {
    let value: serde_json::Value = serde_json::from_str(json).context("the message is not valid JSON")?;
    if !value.is_object() {
        bail!("the message must be a JSON object with the field names of docs/INTERFACES.md");
    }
    Ok(value)
}

/// A message to publish, kept as JSON so that an automatic stamp can be set for every send. The
/// stamp is set in the JSON and the message decoded again: going through the decoded message
/// instead would lose every non-finite float (JSON has none; serde_json writes them as null), so
/// a scan with +inf "no return" ranges could not be re-stamped.
struct Template<T: Message> {
    value: serde_json::Value,
    /// The message as given, when its stamp is not to be replaced.
    fixed: Option<T>,
}

impl<T: Message> Template<T> {
    fn new(value: serde_json::Value) -> Result<Self> {
        let msg = T::deserialize(&value).with_context(|| format!("the message is not a {} in JSON", T::TYPE_NAME))?;
        Ok(Self { fixed: (msg.stamp_ns() != 0).then_some(msg), value })
    }

    /// The message, stamped now if its `stamp_ns` was 0.
    fn stamped(&mut self) -> Result<T> {
        if let Some(m) = self.fixed {
            return Ok(m);
        }
        let now = interfaces::clock::wall_now_ns();
        self.value["stamp_ns"] = now.into();
        let msg = T::deserialize(&self.value).with_context(|| format!("stamping the {}", T::TYPE_NAME))?;
        if msg.stamp_ns() != now {
            bail!("cannot set stamp_ns of the {}: it would be sent with stamp {}", T::TYPE_NAME, msg.stamp_ns());
        }
        Ok(msg)
    }
}

struct PubOptions {
    repeat: u64,
    period: Duration,
    wait: Duration,
    confirm_timeout: Duration,
    linger: Duration,
}

/// How often an unconfirmed e-stop or goal is sent again (both are idempotent: the e-stop is a
/// latch, the planner ignores a goal id it has just seen).
const RESEND: Duration = Duration::from_millis(200);
/// How long the state before a goal is waited for (the planner publishes its status every
/// cycle, 50 ms at the default rate).
const PRIME: Duration = Duration::from_millis(500);
/// Polling step of every wait (also how quickly a signal is noticed).
const POLL: Duration = Duration::from_millis(5);

/// `pub`: publishes the message (taken on the first visit) on the visited topic.
struct Publish<'a> {
    ipc: &'a Ipc,
    value: Option<serde_json::Value>,
    opts: &'a PubOptions,
    confirm: Option<Confirmation>,
    stop: &'a ShutdownFlag,
}

impl TopicVisitor for Publish<'_> {
    type Output = Result<()>;
    fn visit<T: Message>(&mut self, _: TopicId, topic: &'static Topic<T>) -> Result<()> {
        let value = self.value.take().context("the message was already published")?;
        publish(self.ipc, topic, value, self.opts, self.confirm.take(), self.stop)
    }
}

fn publish<T: Message>(
    ipc: &Ipc,
    topic: &Topic<T>,
    value: serde_json::Value,
    opts: &PubOptions,
    mut confirm: Option<Confirmation>,
    stop: &ShutdownFlag,
) -> Result<()> {
    let mut template = Template::<T>::new(value)?;
    let publisher = ipc.publisher(topic)?;
    // A sample sent before any subscriber is connected reaches nobody (commands and goals keep
    // no history): send until one has it.
    let deadline = Instant::now() + opts.wait;
    if let Some(c) = confirm.as_mut() {
        c.prime(deadline.min(Instant::now() + PRIME), stop)?;
    }
    loop {
        if let Some(c) = confirm.as_mut() {
            c.before_send()?;
        }
        if publisher.publish(&template.stamped()?)? > 0 {
            break;
        }
        if stop.is_set() {
            return Err(Interrupted { sent: 0, what: "a subscriber appeared" }.into());
        }
        if Instant::now() >= deadline {
            bail!(
                "no subscriber of {} appeared within {} s: nothing was delivered (is the receiving process \
                 running in domain '{}' with root '{}'?)",
                topic.name,
                opts.wait.as_secs_f64(),
                ipc.domain().name(),
                ipc.domain().root().display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut sent = 1;
    while sent < opts.repeat {
        if !nap(stop, opts.period) {
            return Err(Interrupted { sent, what: "every repetition was sent" }.into());
        }
        publisher.publish(&template.stamped()?)?;
        sent += 1;
    }
    let Some(mut confirm) = confirm else {
        // The samples live in the publisher's memory: dropping it before the subscribers' next
        // read would take them away unread.
        if !nap(stop, opts.linger) {
            return Err(Interrupted { sent, what: "the linger time was over" }.into());
        }
        return Ok(());
    };
    let deadline = Instant::now() + opts.confirm_timeout;
    let mut last_send = Instant::now();
    loop {
        match confirm.check()? {
            Check::Confirmed(what) => {
                eprintln!("pgap-topic: {what}");
                return Ok(());
            }
            Check::Refused(why) => bail!("{why}"),
            Check::Pending => {}
        }
        if stop.is_set() {
            return Err(Interrupted { sent, what: "the message was confirmed" }.into());
        }
        if Instant::now() >= deadline {
            bail!("{}", confirm.not_confirmed(opts.confirm_timeout));
        }
        if last_send.elapsed() >= RESEND && confirm.resend() {
            publisher.publish(&template.stamped()?)?;
            sent += 1;
            last_send = Instant::now();
        }
        std::thread::sleep(POLL);
    }
}

/// Sleeps for `d` unless a signal arrives first (then false).
fn nap(stop: &ShutdownFlag, d: Duration) -> bool {
    let end = Instant::now() + d;
    loop {
        if stop.is_set() {
            return false;
        }
        let now = Instant::now();
        if now >= end {
            return true;
        }
        std::thread::sleep(POLL.min(end - now));
    }
}

enum Check {
    Pending,
    Confirmed(String),
    Refused(String),
}

/// Watches the topic that shows whether a latched command took effect: `pgap/drive_state` for
/// an e-stop, `pgap/planner_status` for a goal.
enum Confirmation {
    Estop { sub: Subscriber<DriveState>, engage: bool, last: Option<DriveState> },
    Goal { sub: Subscriber<PlannerStatus>, goal: NavGoal, baseline: Option<u64>, last: Option<PlannerStatus> },
}

impl Confirmation {
    /// The watcher for a message on `id`, subscribed before the message is sent.
    fn for_message(ipc: &Ipc, id: TopicId, value: &serde_json::Value) -> Result<Option<Self>> {
        let parse = || format!("the message is not a {} in JSON", id.type_name());
        Ok(match id {
            TopicId::Estop => {
                let m = EmergencyStop::deserialize(value).with_context(parse)?;
                Some(Self::Estop { sub: ipc.subscriber(&topics::DRIVE_STATE)?, engage: m.engages(), last: None })
            }
            TopicId::Goal => {
                let goal = NavGoal::deserialize(value).with_context(parse)?;
                Some(Self::Goal { sub: ipc.subscriber(&topics::PLANNER_STATUS)?, goal, baseline: None, last: None })
            }
            _ => None,
        })
    }

    /// Waits until `until` for the planner's status before a goal is sent, so that a rejection
    /// of the goal can be told by the rejection count rising (a new subscriber gets the latched
    /// status only at the planner's next publish).
    fn prime(&mut self, until: Instant, stop: &ShutdownFlag) -> Result<()> {
        while let Self::Goal { baseline: None, .. } = self {
            self.before_send()?;
            if stop.is_set() || Instant::now() >= until {
                break;
            }
            std::thread::sleep(POLL);
        }
        Ok(())
    }

    /// Notes the state before the message can have arrived (the planner's rejection count).
    fn before_send(&mut self) -> Result<()> {
        if let Self::Goal { sub, baseline, last, .. } = self {
            let mut s = PlannerStatus::default();
            if sub.latest_into(&mut s)? {
                *baseline = Some(s.rejected_goals);
                *last = Some(s);
            }
        }
        Ok(())
    }

    fn check(&mut self) -> Result<Check> {
        match self {
            Self::Estop { sub, engage, last } => {
                let mut s = DriveState::default();
                if !sub.latest_into(&mut s)? {
                    return Ok(Check::Pending);
                }
                *last = Some(s);
                let latched = s.flags & drive_flags::ESTOP_LATCHED != 0;
                Ok(match (*engage, latched) {
                    (true, true) => Check::Confirmed(format!(
                        "e-stop engaged: driver-shim reports the latch (applied v_x {} m/s)",
                        s.v_x
                    )),
                    (false, false) => Check::Confirmed("e-stop released: driver-shim reports no latch".into()),
                    _ => Check::Pending,
                })
            }
            Self::Goal { sub, goal, baseline, last } => {
                let mut s = PlannerStatus::default();
                if !sub.latest_into(&mut s)? {
                    return Ok(Check::Pending);
                }
                *last = Some(s);
                let state = s.planner_state();
                let cancel = goal.command == GoalCommand::Cancel.code();
                if cancel {
                    // While the sensors are stale the status cannot tell a cancelled goal from a
                    // waiting one: not confirmed (the timeout says why).
                    let pursued = matches!(
                        state,
                        Some(PlannerState::Navigating | PlannerState::Blocked | PlannerState::SensorStale)
                    );
                    if !pursued || (goal.goal_id != 0 && s.goal_id != goal.goal_id) {
                        return Ok(Check::Confirmed(format!(
                            "the planner pursues no goal{}: {}",
                            if goal.goal_id == 0 { String::new() } else { format!(" {}", goal.goal_id) },
                            state.map_or("unknown state", |st| st.name())
                        )));
                    }
                } else if s.goal_id == goal.goal_id {
                    return Ok(Check::Confirmed(format!(
                        "the planner took goal {}: {}",
                        goal.goal_id,
                        state.map_or("unknown state", |st| st.name())
                    )));
                }
                if let Some(b) = *baseline
                    && s.rejected_goals > b
                {
                    return Ok(Check::Refused(format!(
                        "the planner rejected the goal (its rejected_goals rose from {b} to {}; its log names the \
                         reason: a goal_id of 0, a non-finite value, an unknown command, a stale or future stamp)",
                        s.rejected_goals
                    )));
                }
                Ok(Check::Pending)
            }
        }
    }

    /// Whether another copy may be sent: not once the planner has rejected one.
    fn resend(&self) -> bool {
        match self {
            Self::Estop { .. } => true,
            Self::Goal { baseline, last, .. } => match (baseline, last) {
                (Some(b), Some(s)) => s.rejected_goals <= *b,
                _ => true,
            },
        }
    }

    fn not_confirmed(&self, timeout: Duration) -> String {
        let t = timeout.as_secs_f64();
        match self {
            Self::Estop { engage, last: None, .. } => format!(
                "the e-stop {} is NOT confirmed: no pgap/drive_state from driver-shim within {t} s (is driver-shim running \
                 in this domain?)",
                if *engage { "engagement" } else { "release" }
            ),
            Self::Estop { engage, last: Some(s), .. } => format!(
                "the e-stop {} is NOT confirmed: driver-shim's drive state still shows the latch {} after {t} s (flags {:#x})",
                if *engage { "engagement" } else { "release" },
                if *engage { "released" } else { "engaged" },
                s.flags
            ),
            Self::Goal { last: None, .. } => format!(
                "the goal is NOT confirmed: no pgap/planner_status from planner-service within {t} s (is planner-service \
                 running in this domain?)"
            ),
            Self::Goal { goal, last: Some(s), .. } if goal.command == GoalCommand::Cancel.code() => format!(
                "the cancel of goal {} is NOT confirmed within {t} s: the planner's status shows goal {} ({}){}",
                goal.goal_id,
                s.goal_id,
                s.planner_state().map_or("unknown state", |st| st.name()),
                if s.planner_state() == Some(PlannerState::SensorStale) {
                    "; with stale sensors the status cannot show whether a goal is still held"
                } else {
                    ""
                }
            ),
            Self::Goal { goal, last: Some(s), .. } => format!(
                "goal {} is NOT confirmed within {t} s: the planner's status shows goal {} ({}); a goal_id the planner \
                 has just seen is ignored as a repeat, so a new goal needs a new goal_id",
                goal.goal_id,
                s.goal_id,
                s.planner_state().map_or("unknown state", |st| st.name())
            ),
        }
    }
}
