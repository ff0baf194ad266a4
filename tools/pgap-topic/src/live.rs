//! `pgap-topic foxglove`: serves the domain's topics to the Foxglove app over the Foxglove
//! WebSocket protocol, with the channels of [`pgap_topic::viz`].
//!
//! It only subscribes. iceoryx2's safe overflow means a publisher never waits for this process:
//! when it polls too slowly, its own bounded buffers lose the oldest samples, and those losses are
//! counted from the sequence numbers. Each WebSocket client has a bounded backlog in the SDK too,
//! which drops rather than grows when a client is slow.

use std::any::Any;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use interfaces::map::OccupancyMap;
use interfaces::msg::*;
use interfaces::topics::{Topic, TopicId, TopicVisitor};
use interfaces::{Ipc, ShutdownFlag, Subscriber};
use pgap_topic::viz::Viz;

/// Options of the live server.
pub struct LiveOptions {
    /// Address to listen on.
    pub host: String,
    /// Port (0: any free one, printed).
    pub port: u16,
    /// Known map to show, if any.
    pub map: Option<PathBuf>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// Messages queued per client before the oldest are dropped.
    pub backlog: usize,
}

/// How often the topics are drained: often enough for a 40 Hz scan with the 4-sample buffers of
/// the sensor topics, seldom enough to cost next to nothing.
const POLL: Duration = Duration::from_millis(10);
/// The map is logged again this often, for clients that connect later (the protocol has no
/// latching).
const MAP_PERIOD: Duration = Duration::from_secs(2);
/// Counts are logged this often.
const REPORT_PERIOD: Duration = Duration::from_secs(10);

/// A sequence number of a message, for counting losses (topics without one: `None`).
fn sequence<T: Message>(msg: &T) -> Option<u64> {
    let any = msg as &dyn Any;
    None.or_else(|| any.downcast_ref::<LaserScan>().map(|m| m.seq))
        .or_else(|| any.downcast_ref::<Odometry>().map(|m| m.seq))
        .or_else(|| any.downcast_ref::<VelocityCommand>().map(|m| m.seq))
        .or_else(|| any.downcast_ref::<WheelCommand>().map(|m| m.seq))
        .or_else(|| any.downcast_ref::<PlannerStatus>().map(|m| m.cycle))
        .or_else(|| any.downcast_ref::<Gaps>().map(|m| m.cycle))
        .or_else(|| any.downcast_ref::<SimClock>().map(|m| m.tick))
}

/// One subscribed topic, its type erased.
trait LiveTopic {
    /// Logs every waiting message at `now`; returns (received, lost).
    fn drain(&mut self, viz: &mut Viz, now: u64) -> Result<(u64, u64)>;
}

struct Sub<T: Message> {
    id: TopicId,
    sub: Subscriber<T>,
    last: Option<u64>,
}

impl<T: Message> LiveTopic for Sub<T> {
    fn drain(&mut self, viz: &mut Viz, now: u64) -> Result<(u64, u64)> {
        let (mut got, mut lost) = (0, 0);
        let Self { id, sub, last } = self;
        sub.drain(|m| {
            got += 1;
            if let Some(s) = sequence(m) {
                // A restarted publisher starts again from a low number: not a loss.
                if let Some(l) = *last
                    && s > l
                {
                    lost += s - l - 1;
                }
                *last = Some(s);
            }
            viz.log(*id, now, m);
        })?;
        Ok((got, lost))
    }
}

struct Subscribe<'a>(&'a Ipc);

impl TopicVisitor for Subscribe<'_> {
    type Output = Result<Box<dyn LiveTopic>>;
    fn visit<T: Message>(&mut self, id: TopicId, topic: &'static Topic<T>) -> Self::Output {
        Ok(Box::new(Sub { id, sub: self.0.subscriber(topic)?, last: None }))
    }
}

/// Serves until `stop` is set or the duration passes; prints the address once listening.
pub fn serve(ipc: &Ipc, opts: &LiveOptions, stop: &ShutdownFlag) -> Result<()> {
    let map = match &opts.map {
        Some(p) => Some(OccupancyMap::load(p)?),
        None => None,
    };
    let mut viz = Viz::new().context("cannot create the Foxglove channels")?;
    let server = foxglove::WebSocketServer::new()
        .name(format!("pgap {}", ipc.domain().name()))
        .context(viz.context())
        .bind(opts.host.clone(), opts.port)
        .message_backlog_size(opts.backlog)
        .start_blocking()
        .with_context(|| format!("cannot serve on {}:{}", opts.host, opts.port))?;
    let mut topics = TopicId::ALL.into_iter().map(|t| t.visit(&mut Subscribe(ipc))).collect::<Result<Vec<_>>>()?;
    // Scripts (and the tests) read the port from this line when they asked for port 0.
    println!(
        "pgap-topic: Foxglove WebSocket server on ws://{}:{} (domain {})",
        opts.host,
        server.port(),
        ipc.domain().name()
    );
    use std::io::Write as _;
    let _ = std::io::stdout().flush();

    let started = Instant::now();
    let (mut map_at, mut report_at) = (None::<Instant>, started + REPORT_PERIOD);
    let (mut received, mut lost) = (0u64, 0u64);
    while !stop.is_set() && opts.duration.is_none_or(|d| started.elapsed() < d) {
        let now = interfaces::clock::wall_now_ns();
        if let Some(m) = &map
            && map_at.is_none_or(|t| t.elapsed() >= MAP_PERIOD)
        {
            viz.log_map(m, now);
            map_at = Some(Instant::now());
        }
        for t in &mut topics {
            let (g, l) = t.drain(&mut viz, now)?;
            received += g;
            lost += l;
        }
        if Instant::now() >= report_at {
            tracing::info!(received, lost, clients = server.client_count(), "foxglove bridge");
            report_at += REPORT_PERIOD;
        }
        std::thread::sleep(POLL);
    }
    server.stop().wait_blocking();
    eprintln!("pgap-topic: forwarded {received} messages, {lost} lost before this process read them");
    Ok(())
}
