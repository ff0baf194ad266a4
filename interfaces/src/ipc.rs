//! The one IPC layer of every process: nodes in a domain, topics with the project's QoS,
//! publishing and draining, and an orderly shutdown on SIGINT/SIGTERM.
//!
//! Every topic admits several publishers (room for a restarted process whose dead predecessor
//! is still registered, and for tools), so nothing in iceoryx2 stops a second planner from
//! publishing commands next to the first. [`Subscriber::live_publishers`] counts the publishers
//! of live processes, and [`PublisherWatch`] turns that into a cheap per-cycle verdict for a
//! consumer that must have exactly one source (the driver shim for `pgap/cmd_vel`).
//!
//! Allocation behaviour (iceoryx2 0.10, measured in `tests/alloc.rs`): [`Publisher::publish`]
//! makes one small heap allocation (iceoryx2 allocates the shared state of each loaned sample);
//! [`Subscriber::drain`], [`Notifier::notify`] and [`Listener`] waits make none. A real-time
//! thread serves that one allocation from the reserved pool of [`crate::rt`].

use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::config::Config;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;

use crate::domain::Domain;
use crate::error::IpcError;
use crate::msg::Message;
use crate::topics::Topic;

type Node2 = iceoryx2::node::Node<ipc::Service>;
type PubSub<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// A process's membership of a domain: one iceoryx2 node.
pub struct Ipc {
    node: Node2,
    domain: Domain,
}

impl core::fmt::Debug for Ipc {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Ipc").field("domain", &self.domain).finish_non_exhaustive()
    }
}

/// What start-up cleanup found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: usize,
    /// Dead nodes that could not be removed (permissions, or being removed by another process).
    pub failed: usize,
}

impl Ipc {
    /// Joins `domain` as node `node_name`: creates the root directory (mode 0700, never shared
    /// with other users), creates the node, and removes the resources of dead nodes (processes
    /// that crashed or were killed) so that their topic slots are free again.
    pub fn open(domain: &Domain, node_name: &str) -> Result<Self, IpcError> {
        prepare_root(domain)?;
        let config = iceoryx_config(domain)?;
        let name = NodeName::new(node_name).map_err(|e| IpcError::Domain(format!("node name '{node_name}': {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            // Signals are ours (see `ShutdownFlag`): iceoryx2 would report them only from its own
            // wait calls, which the real-time loops do not use.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|source| IpcError::Node {
                node: node_name.to_owned(),
                domain: domain.name().to_owned(),
                source,
            })?;
        restrict_node_counter(domain);
        let ipc = Self { node, domain: domain.clone() };
        let report = ipc.cleanup_dead_nodes();
        if report.cleaned + report.failed > 0 {
            tracing::warn!(
                domain = domain.name(),
                cleaned = report.cleaned,
                failed = report.failed,
                "removed resources of dead processes"
            );
        }
        Ok(ipc)
    }

    /// The domain this node belongs to.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Removes the resources of every dead node of the domain.
    pub fn cleanup_dead_nodes(&self) -> CleanupReport {
        let state = self.node.try_cleanup_dead_nodes();
        CleanupReport { cleaned: state.cleanups as usize, failed: state.failed_cleanups as usize }
    }

    /// Opens (or creates) `topic` and a publisher on it.
    pub fn publisher<T: Message>(&self, topic: &Topic<T>) -> Result<Publisher<T>, IpcError> {
        let service = self.pub_sub(topic)?;
        let create = || service.publisher_builder().max_loaned_samples(2).create();
        let port = match create() {
            Ok(p) => p,
            // A crashed predecessor may still hold its slot: free it and try once more.
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                self.cleanup_dead_nodes();
                create().map_err(|source| IpcError::CreatePublisher { topic: topic.name, source })?
            }
            Err(source) => {
                return Err(IpcError::CreatePublisher { topic: topic.name, source });
            }
        };
        let arrival = if topic.qos.notify_arrival { Some(self.notifier(topic.name)?) } else { None };
        Ok(Publisher { port, service, topic: topic.name, arrival })
    }

    /// A listener woken by every message published on `topic`, whose QoS notifies arrivals
    /// ([`crate::topics::Qos::notify_arrival`]); for another topic nothing would ever wake it,
    /// so that is an error.
    pub fn arrival_listener<T: Message>(&self, topic: &Topic<T>) -> Result<Listener, IpcError> {
        if !topic.qos.notify_arrival {
            return Err(IpcError::Domain(format!("{} does not notify its arrivals", topic.name)));
        }
        self.listener(topic.name)
    }

    /// Opens (or creates) `topic` and a subscriber on it.
    pub fn subscriber<T: Message>(&self, topic: &Topic<T>) -> Result<Subscriber<T>, IpcError> {
        let service = self.pub_sub(topic)?;
        let create = || service.subscriber_builder().create();
        let port = match create() {
            Ok(p) => p,
            Err(_) => {
                self.cleanup_dead_nodes();
                create().map_err(|source| IpcError::CreateSubscriber { topic: topic.name, source })?
            }
        };
        Ok(Subscriber { port, service, topic: topic.name })
    }

    /// A notifier on the event service `event`.
    pub fn notifier(&self, event: &'static str) -> Result<Notifier, IpcError> {
        let service = self.event(event)?;
        let port = service.notifier_builder().create().map_err(|source| IpcError::CreateNotifier { event, source })?;
        Ok(Notifier { port, event })
    }

    /// A listener on the event service `event`.
    pub fn listener(&self, event: &'static str) -> Result<Listener, IpcError> {
        let service = self.event(event)?;
        let port = service.listener_builder().create().map_err(|source| IpcError::CreateListener { event, source })?;
        Ok(Listener { port, event })
    }

    fn pub_sub<T: Message>(&self, topic: &Topic<T>) -> Result<PubSub<T>, IpcError> {
        let name = service_name(topic.name)?;
        let q = topic.qos;
        let open = || {
            self.node
                .service_builder(&name)
                .publish_subscribe::<T>()
                .max_publishers(q.max_publishers)
                .max_subscribers(q.max_subscribers)
                .max_nodes(q.max_nodes)
                .history_size(q.history_size)
                .subscriber_max_buffer_size(q.subscriber_buffer)
                .enable_safe_overflow(q.safe_overflow)
                .open_or_create()
        };
        match open() {
            Ok(s) => Ok(s),
            // Dead nodes can keep a service's node slots; clean up and retry once.
            Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::ExceedsMaxNumberOfNodes,
            )) => {
                self.cleanup_dead_nodes();
                open().map_err(|source| IpcError::OpenTopic { topic: topic.name, type_name: T::TYPE_NAME, source })
            }
            Err(source) => Err(IpcError::OpenTopic { topic: topic.name, type_name: T::TYPE_NAME, source }),
        }
    }

    fn event(
        &self,
        event: &'static str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let name = service_name(event)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(8)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
            .map_err(|source| IpcError::OpenEvent { event, source })
    }
}

fn service_name(name: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(name).map_err(|e| IpcError::Domain(format!("service name '{name}': {e:?}")))
}

fn iceoryx_config(domain: &Domain) -> Result<Config, IpcError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(domain.prefix().as_bytes())
        .map_err(|e| IpcError::Domain(format!("prefix '{}': {e:?}", domain.prefix())))?;
    let root = domain.root().to_string_lossy();
    let root = iceoryx2::prelude::Path::new(root.as_bytes())
        .map_err(|e| IpcError::Domain(format!("root path '{root}': {e:?}")))?;
    config.global.set_root_path(&root);
    // iceoryx2 would remove dead nodes silently inside node creation; `Ipc::open` does it right
    // after, so that a restart after a crash is logged with what was removed.
    config.global.node.cleanup_dead_nodes_on_creation = false;
    Ok(config)
}

fn prepare_root(domain: &Domain) -> Result<(), IpcError> {
    let root = domain.root();
    let err = |source| IpcError::RootDirectory { path: root.display().to_string(), source };
    std::fs::DirBuilder::new().recursive(true).mode(0o700).create(root).map_err(err)?;
    // `recursive` leaves an existing directory's mode alone: enforce it.
    std::fs::set_permissions(root, std::fs::Permissions::from_mode(0o700)).map_err(err)
}

/// What [`clean_domain`] removed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanReport {
    /// Dead nodes (killed or crashed processes) whose resources iceoryx2 removed.
    pub dead_nodes: usize,
    /// Whether iceoryx2's management segment (`/dev/shm/<prefix>...global_mgmt`) was removed.
    pub management_segment: bool,
    /// Whether the root directory was removed (it was left empty).
    pub root_removed: bool,
    /// Entries left in the root that iceoryx2's records do not account for; never deleted.
    pub remaining: Vec<std::path::PathBuf>,
}

/// Removes everything a domain leaves behind once no process of it is alive: the resources of
/// dead nodes (iceoryx2's own dead-node cleanup), the management segment iceoryx2 keeps by
/// design, and the then empty `nodes`, `services` and root directories. Refuses, naming them,
/// while a live (or unidentifiable) node is in the domain; deletes no file it cannot account for.
///
/// A process that joins the domain while this runs is not protected: stop the domain's units
/// first.
pub fn clean_domain(domain: &Domain) -> Result<CleanReport, IpcError> {
    let config = iceoryx_config(domain)?;
    let mut report = CleanReport::default();
    if domain.root().is_dir() {
        let mut live = Vec::new();
        let mut failed = 0usize;
        let listed = Node2::list(&config, |state| {
            match state {
                NodeState::Alive(view) => live.push(describe(view.details().as_ref())),
                NodeState::Dead(view) => match view.try_remove_stale_resources() {
                    Ok(()) => report.dead_nodes += 1,
                    Err(_) => failed += 1,
                },
                NodeState::Inaccessible(id) => live.push(format!("node {} (no permission to inspect it)", id.value())),
                NodeState::Undefined(id) => live.push(format!("node {} (inconsistent records)", id.value())),
            }
            CallbackProgression::Continue
        });
        listed.map_err(|e| IpcError::Domain(format!("cannot list the nodes of domain '{}': {e:?}", domain.name())))?;
        if !live.is_empty() {
            return Err(IpcError::Domain(format!(
                "domain '{}' is in use, not cleaned: {}; stop its processes first",
                domain.name(),
                live.join(", ")
            )));
        }
        if failed > 0 {
            return Err(IpcError::Domain(format!(
                "domain '{}': the resources of {failed} dead process(es) could not be removed (another user's, or \
                 being removed by another process); nothing else was touched",
                domain.name()
            )));
        }
    }
    // Shared-memory names carry the prefix but not the root: a domain of the same name with
    // another root (a configuration mistake) would share the segment. Any other segment of the
    // prefix still present after the dead nodes' cleanup belongs to such live processes.
    let prefix = domain.prefix();
    let others: Vec<_> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| {
            let n = e.file_name();
            let n = n.to_string_lossy();
            n.starts_with(&prefix) && !n.ends_with(".global_mgmt")
        })
        .map(|e| e.path())
        .collect();
    if others.is_empty() {
        // SAFETY: no node of the domain is alive (checked above) and no other segment of its
        // prefix exists, so no process uses the segment; one that starts now creates it again.
        report.management_segment =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }.unwrap_or(false);
    } else {
        report.remaining.extend(others);
    }
    let root = domain.root();
    for sub in ["nodes", "services"] {
        remove_empty_dir(&root.join(sub), &mut report.remaining);
    }
    if root.is_dir() && report.remaining.is_empty() {
        remove_empty_dir(root, &mut report.remaining);
        report.root_removed = !root.exists();
    }
    Ok(report)
}

fn describe(details: Option<&iceoryx2::node::NodeDetails>) -> String {
    match details {
        Some(d) => format!("{} (pid {}, {})", d.name().as_str(), d.process_id().value(), d.executable()),
        None => "a node without details".into(),
    }
}

/// Removes `dir` if it is empty; otherwise records what it holds (and removes nothing).
fn remove_empty_dir(dir: &std::path::Path, remaining: &mut Vec<std::path::PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let held: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    if held.is_empty() {
        if std::fs::remove_dir(dir).is_err() {
            remaining.push(dir.to_path_buf());
        }
    } else {
        remaining.extend(held);
    }
}

/// iceoryx2 0.10 creates the domain's node counter (`/dev/shm/<prefix><hash>_node.<version>.global_mgmt`)
/// with mode 0666 on purpose (for domains shared between users) and sets the mode itself, so no
/// umask helps. Every process of a domain runs as the one service user: make it owner-only, like
/// every other segment. Best effort: a segment of another user is left alone (chmod would fail).
fn restrict_node_counter(domain: &Domain) {
    // iceoryx2 puts a hash of the root path between the prefix and the name.
    let prefix = domain.prefix();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&prefix)
            && name.contains("_node.")
            && name.ends_with(".global_mgmt")
            && let Err(error) = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600))
        {
            tracing::warn!(segment = %name, %error, "cannot make the node counter owner-only");
        }
    }
}

/// Publishers registered on a topic, dead processes' included: one counter in shared memory,
/// no allocation, no system call.
fn registered_publishers<T: Message>(service: &PubSub<T>) -> usize {
    service.dynamic_config().number_of_publishers()
}

/// Publishers of a topic whose process is alive. A publisher of a process that died stays
/// registered until someone removes the dead node's resources; it is not counted. A node whose
/// state cannot be read (another user's) counts as alive: the conservative answer.
fn live_publishers<T: Message>(service: &PubSub<T>, topic: &'static str) -> Result<usize, IpcError> {
    let mut owners: Vec<UniqueNodeId> = Vec::new();
    service.dynamic_config().list_publishers(|p| {
        owners.push(p.node_id);
        CallbackProgression::Continue
    });
    if owners.is_empty() {
        return Ok(0);
    }
    let mut alive: Vec<UniqueNodeId> = Vec::new();
    service
        .nodes(|state| {
            match state {
                NodeState::Alive(view) => alive.push(*view.id()),
                NodeState::Inaccessible(id) => alive.push(id),
                NodeState::Dead(_) | NodeState::Undefined(_) => {}
            }
            CallbackProgression::Continue
        })
        .map_err(|source| IpcError::ListNodes { topic, source })?;
    Ok(owners.iter().filter(|o| alive.contains(o)).count())
}

/// Publisher of one topic.
pub struct Publisher<T: Message> {
    port: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    service: PubSub<T>,
    topic: &'static str,
    /// Notifies each publish, on a topic whose QoS says so.
    arrival: Option<Notifier>,
}

impl<T: Message> core::fmt::Debug for Publisher<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Publisher").field("topic", &self.topic).finish_non_exhaustive()
    }
}

impl<T: Message> Publisher<T> {
    /// Publishes a copy of `msg`; returns how many subscribers received it.
    pub fn publish(&self, msg: &T) -> Result<usize, IpcError> {
        self.publish_with(|slot| *slot = *msg)
    }

    /// Loans a sample, lets `fill` write the message in shared memory, and sends it. The sample
    /// starts as `T::default()`. Use this for large messages to avoid a copy on the stack.
    pub fn publish_with(&self, fill: impl FnOnce(&mut T)) -> Result<usize, IpcError> {
        let sample = self.port.loan_uninit().map_err(|source| IpcError::Loan { topic: self.topic, source })?;
        crate::rt::count_loan();
        let mut sample = sample.write_payload(T::default());
        fill(sample.payload_mut());
        let delivered = sample.send().map_err(|source| IpcError::Send { topic: self.topic, source })?;
        self.notify_arrival()?;
        Ok(delivered)
    }

    /// Wakes the topic's arrival listeners, if its QoS notifies arrivals (after every send).
    fn notify_arrival(&self) -> Result<(), IpcError> {
        match &self.arrival {
            Some(n) => n.notify(0),
            None => Ok(()),
        }
    }

    /// Loans a sample initialised to `T::default()` for filling in place and sending later with
    /// [`Publisher::send`] (dropping it unsent returns it). For callers that cannot hand over a closure,
    /// such as the C binding `libpgap`; at most two loans are outstanding per publisher.
    pub fn loan(&self) -> Result<Loan<T>, IpcError> {
        let sample = self.port.loan_uninit().map_err(|source| IpcError::Loan { topic: self.topic, source })?;
        crate::rt::count_loan();
        Ok(Loan { sample: sample.write_payload(T::default()), topic: self.topic })
    }

    /// Sends a sample loaned from this publisher with [`Publisher::loan`]; returns how many
    /// subscribers received it.
    pub fn send(&self, loan: Loan<T>) -> Result<usize, IpcError> {
        let delivered = loan.sample.send().map_err(|source| IpcError::Send { topic: loan.topic, source })?;
        self.notify_arrival()?;
        Ok(delivered)
    }

    /// Connects subscribers that appeared since the last send and hands them the topic's history
    /// (the last value of a latched topic such as `pgap/estop`) without publishing anew. A
    /// process that holds a latched state calls this periodically, or simply re-publishes.
    pub fn deliver_history(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.port.update_connections().map_err(|source| IpcError::Connections { topic: self.topic, source })
    }

    /// Service name of the topic.
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// Publishers registered on the topic, this one and dead processes' included. No
    /// allocation, no system call: usable in a real-time cycle.
    pub fn registered_publishers(&self) -> usize {
        registered_publishers(&self.service)
    }

    /// Subscribers registered on the topic, dead processes' included (one counter in shared
    /// memory).
    pub fn registered_subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Publishers of live processes on the topic, this one included. Lists the topic's nodes
    /// (allocates, reads the file system): not for a real-time cycle.
    pub fn live_publishers(&self) -> Result<usize, IpcError> {
        live_publishers(&self.service, self.topic)
    }
}

/// A sample loaned from a [`Publisher`], in shared memory, not yet sent.
pub struct Loan<T: Message> {
    sample: iceoryx2::sample_mut::SampleMut<ipc::Service, T, ()>,
    topic: &'static str,
}

impl<T: Message> core::fmt::Debug for Loan<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Loan").field("topic", &self.topic).finish_non_exhaustive()
    }
}

impl<T: Message> Loan<T> {
    /// The message in shared memory.
    pub fn payload_mut(&mut self) -> &mut T {
        self.sample.payload_mut()
    }
}

/// Subscriber of one topic.
pub struct Subscriber<T: Message> {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    service: PubSub<T>,
    topic: &'static str,
}

impl<T: Message> core::fmt::Debug for Subscriber<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Subscriber").field("topic", &self.topic).finish_non_exhaustive()
    }
}

impl<T: Message> Subscriber<T> {
    /// Calls `f` with every buffered message, oldest first, and returns how many there were.
    /// The message is read in place in shared memory (no copy, no allocation).
    pub fn drain(&self, mut f: impl FnMut(&T)) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    n += 1;
                    f(sample.payload());
                }
                Ok(None) => return Ok(n),
                Err(source) => {
                    return Err(IpcError::Receive { topic: self.topic, source });
                }
            }
        }
    }

    /// Whether a message is buffered, without taking it (no allocation).
    pub fn has_samples(&self) -> Result<bool, IpcError> {
        self.port.has_samples().map_err(|e| IpcError::Receive { topic: self.topic, source: e.into() })
    }

    /// Copies the newest buffered message into `out`, discarding older ones; false if none.
    pub fn latest_into(&self, out: &mut T) -> Result<bool, IpcError> {
        let mut got = false;
        self.drain(|m| {
            *out = *m;
            got = true;
        })?;
        Ok(got)
    }

    /// Service name of the topic.
    pub fn topic(&self) -> &'static str {
        self.topic
    }

    /// Publishers registered on the topic, dead processes' included. No allocation, no system
    /// call: usable in a real-time cycle.
    pub fn registered_publishers(&self) -> usize {
        registered_publishers(&self.service)
    }

    /// Publishers of live processes on the topic. Lists the topic's nodes (allocates, reads the
    /// file system): not for a real-time cycle (see [`PublisherWatch`]).
    pub fn live_publishers(&self) -> Result<usize, IpcError> {
        live_publishers(&self.service, self.topic)
    }
}

/// What [`PublisherWatch::update`] found out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatchChange {
    /// More live publishers than allowed (the count) appeared.
    Conflict(usize),
    /// Back to at most the allowed number of live publishers.
    Cleared,
}

/// Watches a topic that must have at most `allowed` live publishers (the driver shim's
/// `pgap/cmd_vel`: one planner), without costing the real-time cycle anything in the normal case.
///
/// The cycle reads [`conflict`](Self::conflict). Outside the cycle the caller hands
/// [`update`](Self::update) the cheap registered count; only when that exceeds `allowed` does
/// the watch ask for the live count (which lists nodes): at once when the registered count
/// changes, then every `interval_ns` while it stays high. A dead predecessor still registered
/// (a restarting process) is thus told apart from a second live publisher in one cycle.
#[derive(Debug, Clone)]
pub struct PublisherWatch {
    allowed: usize,
    interval_ns: u64,
    registered: usize,
    live: usize,
    next_check_ns: u64,
}

impl PublisherWatch {
    /// A watch allowing `allowed` live publishers, re-checking every `interval_ns` while more
    /// are registered.
    pub fn new(allowed: usize, interval_ns: u64) -> Self {
        Self { allowed, interval_ns, registered: 0, live: 0, next_check_ns: 0 }
    }

    /// True while more live publishers than allowed were found.
    pub fn conflict(&self) -> bool {
        self.live > self.allowed
    }

    /// Live publishers at the last check (the registered count while that is within bounds).
    pub fn live(&self) -> usize {
        self.live
    }

    /// Takes this cycle's registered count; calls `live` (the expensive count) when due. A
    /// failing live count is taken as every registered publisher being alive (fail safe).
    pub fn update(
        &mut self,
        registered: usize,
        now_ns: u64,
        live: impl FnOnce() -> Result<usize, IpcError>,
    ) -> Option<WatchChange> {
        let before = self.conflict();
        if registered <= self.allowed {
            self.live = registered;
        } else if registered != self.registered || now_ns >= self.next_check_ns {
            self.live = live().unwrap_or(registered).min(registered);
            self.next_check_ns = now_ns.saturating_add(self.interval_ns);
        }
        self.registered = registered;
        match (before, self.conflict()) {
            (false, true) => Some(WatchChange::Conflict(self.live)),
            (true, false) => Some(WatchChange::Cleared),
            _ => None,
        }
    }
}

/// Notifier of an event service.
pub struct Notifier {
    port: iceoryx2::port::notifier::Notifier<ipc::Service>,
    event: &'static str,
}

impl core::fmt::Debug for Notifier {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Notifier").field("event", &self.event).finish_non_exhaustive()
    }
}

impl Notifier {
    /// Wakes every listener with event id `id`.
    pub fn notify(&self, id: usize) -> Result<(), IpcError> {
        self.port
            .notify_with_custom_event_id(EventId::new(id))
            .map(|_| ())
            .map_err(|source| IpcError::Notify { event: self.event, source })
    }
}

/// Listener of an event service.
pub struct Listener {
    port: iceoryx2::port::listener::Listener<ipc::Service>,
    event: &'static str,
}

impl core::fmt::Debug for Listener {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Listener").field("event", &self.event).finish_non_exhaustive()
    }
}

impl Listener {
    /// Waits up to `timeout` for notifications and calls `f` with each event id received. A
    /// signal ends the wait early without error: the caller checks its [`ShutdownFlag`].
    pub fn wait(&self, timeout: Duration, mut f: impl FnMut(usize)) -> Result<(), IpcError> {
        match self.port.timed_wait(|e| f(e.id.as_value()), timeout) {
            Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => Ok(()),
            Err(source) => Err(IpcError::Wait { event: self.event, source }),
        }
    }

    /// Collects pending notifications without blocking.
    pub fn poll(&self, mut f: impl FnMut(usize)) -> Result<(), IpcError> {
        self.port
            .try_wait(|e| f(e.id.as_value()))
            .map(|_| ())
            .map_err(|source| IpcError::Wait { event: self.event, source })
    }
}

/// Set by SIGINT or SIGTERM; every daemon loop checks it once per cycle and shuts down in order.
#[derive(Debug, Clone)]
pub struct ShutdownFlag(Arc<AtomicBool>);

impl ShutdownFlag {
    /// Installs the handler for SIGINT and SIGTERM (SIGHUP too: a daemon has no terminal).
    pub fn install() -> Result<Self, IpcError> {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM, signal_hook::consts::SIGHUP] {
            signal_hook::flag::register(sig, Arc::clone(&flag)).map_err(IpcError::Signals)?;
        }
        Ok(Self(flag))
    }

    /// A flag no signal sets (in-process tests, tools).
    pub fn manual() -> Self {
        Self(Arc::new(AtomicBool::new(false)))
    }

    /// True once a shutdown was requested.
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }

    /// Requests a shutdown.
    pub fn set(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
}
