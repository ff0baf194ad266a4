//! pgap-topic: look at and inject messages on the Potential Gap topics, like `ros2 topic`.
//!
//! Messages are JSON on the command line and one JSON object per line on output, with the field
//! names of the message types (docs/INTERFACES.md).

use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use interfaces::domain::DomainArgs;
use interfaces::msg::*;
use interfaces::topics::{self, Topic, TopicId};
use interfaces::{Ipc, IpcConfig, ShutdownFlag};

#[derive(Parser, Debug)]
#[command(
    name = "pgap-topic",
    version,
    about = "List, print and publish messages on the Potential Gap topics",
    long_about = "List, print and publish messages on the Potential Gap shared-memory topics.\n\n\
        Topics are named by their service name (pgap/scan) or short name (scan). Messages are \
        JSON objects with the field names of docs/INTERFACES.md.\n\n\
        Examples:\n  pgap-topic list\n  pgap-topic echo planner_status --count 5\n  \
        pgap-topic pub goal '{\"stamp_ns\":0,\"goal_id\":1,\"x\":3.0,\"y\":1.0,\"yaw\":0.0,\
        \"tolerance\":0.5,\"command\":0,\"_reserved\":0}'"
)]
struct Cli {
    #[command(flatten)]
    domain: DomainArgs,
    #[command(subcommand)]
    command: Command,
}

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
        #[arg(long)]
        timeout: Option<f64>,
    },
    /// Publish a message given as JSON.
    Pub {
        /// Topic name (pgap/scan or scan).
        topic: String,
        /// The message as a JSON object; a `stamp_ns` of 0 is replaced by the current time.
        json: String,
        /// Publish this many times.
        #[arg(long, default_value_t = 1)]
        repeat: u64,
        /// Rate of repeated publishing [Hz].
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Wait up to this many seconds for a subscriber before the first message.
        #[arg(long, default_value_t = 2.0)]
        wait_subscriber: f64,
    },
    /// Record every topic into a log file (the .pgaplog format, see docs/INTERFACES.md) until
    /// interrupted; `planner-service replay FILE` feeds it back through the planner.
    Record {
        /// Output file.
        file: PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// planner-service's arguments in the recorded run, kept in the header for replay
        /// (repeatable, e.g. --planner-arg=--preset --planner-arg=holonomic).
        #[arg(long = "planner-arg", allow_hyphen_values = true)]
        planner_args: Vec<String>,
        /// Free text kept in the header.
        #[arg(long, default_value = "")]
        note: String,
    },
}

/// Runs `$go!(topic)` with the typed topic constant of a [`TopicId`].
macro_rules! with_topic {
    ($id:expr, $go:ident) => {
        match $id {
            TopicId::Scan => $go!(topics::SCAN),
            TopicId::Odom => $go!(topics::ODOM),
            TopicId::CmdVel => $go!(topics::CMD_VEL),
            TopicId::WheelCmd => $go!(topics::WHEEL_CMD),
            TopicId::Goal => $go!(topics::GOAL),
            TopicId::PlannerStatus => $go!(topics::PLANNER_STATUS),
            TopicId::Trajectory => $go!(topics::TRAJECTORY),
            TopicId::DriveState => $go!(topics::DRIVE_STATE),
            TopicId::Estop => $go!(topics::ESTOP),
            TopicId::SimClock => $go!(topics::SIM_CLOCK),
        }
    };
}

fn main() -> Result<()> {
    interfaces::logging::init();
    let cli = Cli::parse();
    let domain = cli.domain.resolve(&IpcConfig::default())?;
    match cli.command {
        Command::List => {
            println!("{:<22} {:<28} {:>7}  QoS", "topic", "type", "bytes");
            for t in TopicId::ALL {
                let (size, qos) = dispatch_info(t);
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
            let deadline = timeout.map(|s| Instant::now() + Duration::from_secs_f64(s));
            macro_rules! go {
                ($t:expr) => {
                    echo(&ipc, &$t, count, deadline, &stop)
                };
            }
            with_topic!(id, go)
        }
        Command::Pub { topic, json, repeat, rate, wait_subscriber } => {
            let id = parse_topic(&topic)?;
            let ipc = Ipc::open(&domain, "pgap-topic")?;
            let opts = PubOptions {
                repeat,
                period: Duration::from_secs_f64(1.0 / rate.max(1e-3)),
                wait: Duration::from_secs_f64(wait_subscriber.max(0.0)),
            };
            macro_rules! go {
                ($t:expr) => {
                    publish(&ipc, &$t, &json, &opts)
                };
            }
            with_topic!(id, go)
        }
        Command::Record { file, duration, planner_args, note } => {
            let ipc = Ipc::open(&domain, "pgap-recorder")?;
            let stop = ShutdownFlag::install()?;
            let mut header = interfaces::log::LogHeader::new("pgap-topic record", domain.name());
            header.planner_args = planner_args;
            header.note = note;
            record(&ipc, &file, &header, duration.map(Duration::from_secs_f64), &stop)
        }
    }
}

/// Drains every topic each millisecond into the log; losses (a subscriber buffer overflowing
/// between two drains) show as gaps in the messages' sequence numbers.
fn record(
    ipc: &Ipc,
    file: &std::path::Path,
    header: &interfaces::log::LogHeader,
    duration: Option<Duration>,
    stop: &ShutdownFlag,
) -> Result<()> {
    use interfaces::log::LogWriter;
    let mut log = LogWriter::create(file, header).with_context(|| format!("cannot create '{}'", file.display()))?;
    let scan = ipc.subscriber(&topics::SCAN)?;
    let odom = ipc.subscriber(&topics::ODOM)?;
    let cmd = ipc.subscriber(&topics::CMD_VEL)?;
    let wheel = ipc.subscriber(&topics::WHEEL_CMD)?;
    let goal = ipc.subscriber(&topics::GOAL)?;
    let status = ipc.subscriber(&topics::PLANNER_STATUS)?;
    let traj = ipc.subscriber(&topics::TRAJECTORY)?;
    let drive = ipc.subscriber(&topics::DRIVE_STATE)?;
    let estop = ipc.subscriber(&topics::ESTOP)?;
    let clock = ipc.subscriber(&topics::SIM_CLOCK)?;
    let started = Instant::now();
    let mut frames = 0u64;
    let mut failure: Option<anyhow::Error> = None;
    while !stop.is_set() && duration.is_none_or(|d| started.elapsed() < d) {
        let now = interfaces::clock::wall_now_ns();
        macro_rules! take {
            ($sub:expr, $id:expr) => {
                $sub.drain(|m| {
                    if failure.is_none() {
                        match log.write($id, now, m) {
                            Ok(()) => frames += 1,
                            Err(e) => failure = Some(e.into()),
                        }
                    }
                })?;
            };
        }
        take!(clock, TopicId::SimClock);
        take!(scan, TopicId::Scan);
        take!(odom, TopicId::Odom);
        take!(goal, TopicId::Goal);
        take!(cmd, TopicId::CmdVel);
        take!(wheel, TopicId::WheelCmd);
        take!(status, TopicId::PlannerStatus);
        take!(traj, TopicId::Trajectory);
        take!(drive, TopicId::DriveState);
        take!(estop, TopicId::Estop);
        if let Some(e) = failure {
            return Err(e);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    log.flush()?;
    eprintln!("pgap-topic: recorded {frames} messages into {}", file.display());
    Ok(())
}

fn dispatch_info(id: TopicId) -> (usize, topics::Qos) {
    macro_rules! go {
        ($t:expr) => {
            info(&$t)
        };
    }
    with_topic!(id, go)
}

fn info<T: Message>(t: &Topic<T>) -> (usize, topics::Qos) {
    (core::mem::size_of::<T>(), t.qos)
}

fn parse_topic(name: &str) -> Result<TopicId> {
    match TopicId::parse(name) {
        Some(t) => Ok(t),
        None => bail!("unknown topic '{name}'; `pgap-topic list` shows them"),
    }
}

fn echo<T: Message>(
    ipc: &Ipc,
    topic: &Topic<T>,
    count: Option<usize>,
    deadline: Option<Instant>,
    stop: &ShutdownFlag,
) -> Result<()> {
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

struct PubOptions {
    repeat: u64,
    period: Duration,
    wait: Duration,
}

fn publish<T: Message>(ipc: &Ipc, topic: &Topic<T>, json: &str, opts: &PubOptions) -> Result<()> {
    let mut msg: T =
        serde_json::from_str(json).with_context(|| format!("'{json}' is not a {} in JSON", T::TYPE_NAME))?;
    let stamp_now = msg.stamp_ns() == 0;
    let publisher = ipc.publisher(topic)?;
    let started = Instant::now();
    for i in 0..opts.repeat {
        if stamp_now {
            set_stamp(&mut msg, interfaces::clock::wall_now_ns());
        }
        let mut delivered = publisher.publish(&msg)?;
        while i == 0 && delivered == 0 && started.elapsed() < opts.wait {
            std::thread::sleep(Duration::from_millis(10));
            if stamp_now {
                set_stamp(&mut msg, interfaces::clock::wall_now_ns());
            }
            delivered = publisher.publish(&msg)?;
        }
        if i + 1 < opts.repeat {
            std::thread::sleep(opts.period);
        }
    }
    Ok(())
}

/// Sets the stamp through the JSON form, the one field every message shares by name.
fn set_stamp<T: Message>(msg: &mut T, stamp_ns: u64) {
    if let Ok(serde_json::Value::Object(mut map)) = serde_json::to_value(&*msg) {
        map.insert("stamp_ns".into(), stamp_ns.into());
        if let Ok(m) = serde_json::from_value(serde_json::Value::Object(map)) {
            *msg = m;
        }
    }
}
