//! `pgap-topic play LOG`: publishes a log's messages back onto the topics, at the recorded pace
//! (scaled by `--rate`) or as fast as possible, so that a recorded run or incident can be watched
//! live (`pgap-topic foxglove`) or fed to a changed planner.

use std::any::Any;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use interfaces::log::LogReader;
use interfaces::msg::*;
use interfaces::topics::{Topic, TopicId, TopicVisitor};
use interfaces::{Ipc, Publisher, ShutdownFlag};
use pgap_topic::viz::{MessageVisitor, visit_message};

/// Options of `play`.
pub struct PlayOptions {
    /// Speed factor on the recorded pace; `None`: as fast as possible.
    pub rate: Option<f64>,
    /// Only these topics (all when empty).
    pub only: Vec<TopicId>,
    /// Replace each message's `stamp_ns` by the current time (for a planner on the wall clock,
    /// which rejects old stamps).
    pub restamp: bool,
}

struct MakePublisher<'a>(&'a Ipc);

impl TopicVisitor for MakePublisher<'_> {
    type Output = Result<Box<dyn Any>>;
    fn visit<T: Message>(&mut self, _: TopicId, topic: &'static Topic<T>) -> Self::Output {
        Ok(Box::new(self.0.publisher(topic)?))
    }
}

/// Publishes one message on its topic's publisher.
struct Publish<'a> {
    publishers: &'a [Option<Box<dyn Any>>],
    restamp: bool,
    result: Result<()>,
}

/// `msg` stamped now. Not through JSON, which has no infinity: a scan's "no return" ranges would
/// come back as null.
fn restamped<T: Message>(msg: &T) -> Result<T> {
    let now = interfaces::clock::wall_now_ns();
    let mut m = *msg;
    let any = &mut m as &mut dyn Any;
    if let Some(x) = any.downcast_mut::<LaserScan>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<Odometry>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<VelocityCommand>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<WheelCommand>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<NavGoal>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<PlannerStatus>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<Trajectory>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<DriveState>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<EmergencyStop>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<SimClock>() {
        x.stamp_ns = now;
    } else if let Some(x) = any.downcast_mut::<Gaps>() {
        x.stamp_ns = now;
    }
    anyhow::ensure!(m.stamp_ns() == now, "cannot restamp a {}", T::TYPE_NAME);
    Ok(m)
}

impl MessageVisitor for Publish<'_> {
    fn visit<T: Message>(&mut self, topic: TopicId, msg: &T) {
        let Some(Some(p)) = self.publishers.get(topic.code() as usize) else { return };
        let Some(p) = p.downcast_ref::<Publisher<T>>() else { return };
        let sent = match self.restamp {
            true => restamped(msg).and_then(|m| p.publish(&m).map_err(anyhow::Error::from)),
            false => p.publish(msg).map_err(anyhow::Error::from),
        };
        self.result = sent.map(drop).with_context(|| format!("cannot publish on {}", topic.name()));
    }
}

/// Plays the log at `path`; returns the number of messages published.
pub fn play(ipc: &Ipc, path: &Path, opts: &PlayOptions, stop: &ShutdownFlag) -> Result<u64> {
    let reader = LogReader::open(path).with_context(|| format!("cannot read the log '{}'", path.display()))?;
    let publishers = TopicId::ALL
        .into_iter()
        .map(|t| {
            if opts.only.is_empty() || opts.only.contains(&t) {
                t.visit(&mut MakePublisher(ipc)).map(Some)
            } else {
                Ok(None)
            }
        })
        .collect::<Result<Vec<_>>>()?;
    let started = Instant::now();
    let mut first_ns = None;
    let mut sent = 0u64;
    for frame in reader {
        if stop.is_set() {
            break;
        }
        let frame = frame.with_context(|| format!("log '{}'", path.display()))?;
        let first = *first_ns.get_or_insert(frame.recv_ns);
        if let Some(rate) = opts.rate {
            let due = started + Duration::from_secs_f64(frame.recv_ns.saturating_sub(first) as f64 * 1e-9 / rate);
            while !stop.is_set() {
                let Some(left) = due.checked_duration_since(Instant::now()) else { break };
                std::thread::sleep(left.min(Duration::from_millis(50)));
            }
        }
        let mut publish = Publish { publishers: &publishers, restamp: opts.restamp, result: Ok(()) };
        visit_message(&frame.message, &mut publish);
        publish.result?;
        if publishers.get(frame.message.topic().code() as usize).is_some_and(Option::is_some) {
            sent += 1;
        }
    }
    Ok(sent)
}
