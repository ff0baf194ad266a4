//! Errors of the IPC layer.
//!
//! Variants keep iceoryx2's own error values (all `Copy`), so that reporting a failure inside a
//! real-time cycle allocates nothing; the text is only formatted where the error is logged.

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use thiserror::Error;

/// Failure of the IPC layer.
#[derive(Debug, Error)]
pub enum IpcError {
    /// The domain name or root path is unusable.
    #[error("invalid IPC domain: {0}")]
    Domain(String),
    /// The domain's root directory could not be created or secured.
    #[error("cannot prepare the IPC root directory '{path}'")]
    RootDirectory {
        /// The directory.
        path: String,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node '{node}' in domain '{domain}': {source:?}")]
    Node {
        /// Node name.
        node: String,
        /// Domain name.
        domain: String,
        /// iceoryx2's reason.
        source: NodeCreationFailure,
    },
    /// The nodes of a topic could not be listed (to tell live publishers from dead ones).
    #[error("cannot list the processes on topic '{topic}': {source:?}")]
    ListNodes {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: NodeListFailure,
    },
    /// A topic could not be opened or created.
    #[error("cannot open topic '{topic}' as {type_name}: {}", explain_open(.source))]
    OpenTopic {
        /// Service name of the topic.
        topic: &'static str,
        /// Message type the caller asked for.
        type_name: &'static str,
        /// iceoryx2's reason.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// A publisher port could not be created.
    #[error("cannot create a publisher on topic '{topic}': {source:?}")]
    CreatePublisher {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: PublisherCreateError,
    },
    /// A subscriber port could not be created.
    #[error("cannot create a subscriber on topic '{topic}': {source:?}")]
    CreateSubscriber {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: SubscriberCreateError,
    },
    /// No sample could be loaned for publishing.
    #[error("cannot loan a sample on topic '{topic}': {source:?}")]
    Loan {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: LoanError,
    },
    /// A sample could not be delivered.
    #[error("cannot send on topic '{topic}': {source:?}")]
    Send {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: SendError,
    },
    /// Connecting to new subscribers failed.
    #[error("cannot update the connections of topic '{topic}': {source:?}")]
    Connections {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: iceoryx2::port::update_connections::ConnectionFailure,
    },
    /// Receiving failed.
    #[error("cannot receive on topic '{topic}': {source:?}")]
    Receive {
        /// Service name of the topic.
        topic: &'static str,
        /// iceoryx2's reason.
        source: ReceiveError,
    },
    /// An event service could not be opened or created.
    #[error("cannot open event service '{event}': {source:?}")]
    OpenEvent {
        /// Service name of the event.
        event: &'static str,
        /// iceoryx2's reason.
        source: EventOpenOrCreateError,
    },
    /// A notifier port could not be created.
    #[error("cannot create a notifier on event '{event}': {source:?}")]
    CreateNotifier {
        /// Service name of the event.
        event: &'static str,
        /// iceoryx2's reason.
        source: NotifierCreateError,
    },
    /// A listener port could not be created.
    #[error("cannot create a listener on event '{event}': {source:?}")]
    CreateListener {
        /// Service name of the event.
        event: &'static str,
        /// iceoryx2's reason.
        source: ListenerCreateError,
    },
    /// A notification could not be sent.
    #[error("cannot notify on event '{event}': {source:?}")]
    Notify {
        /// Service name of the event.
        event: &'static str,
        /// iceoryx2's reason.
        source: NotifierNotifyError,
    },
    /// Waiting on a listener failed.
    #[error("cannot wait on event '{event}': {source:?}")]
    Wait {
        /// Service name of the event.
        event: &'static str,
        /// iceoryx2's reason.
        source: ListenerWaitError,
    },
    /// The signal handler could not be installed.
    #[error("cannot install the SIGINT/SIGTERM handler: {0}")]
    Signals(std::io::Error),
    /// No process acknowledged the lockstep clock within the allowed time.
    #[error("lockstep participants {missing} did not acknowledge tick {tick} within {timeout_ms} ms")]
    LockstepTimeout {
        /// Tick that was not acknowledged.
        tick: u64,
        /// Participants that were missing, as names.
        missing: crate::clock::ParticipantSet,
        /// How long the simulator waited \[ms\].
        timeout_ms: u64,
    },
}

fn explain_open(e: &PublishSubscribeOpenOrCreateError) -> String {
    use PublishSubscribeOpenError as O;
    let why = match e {
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(o) => match o {
            O::IncompatibleTypes => "another process uses this topic with a different message type, version or layout",
            O::IncompatibleMessagingPattern => "the name is used by a service of another pattern",
            O::IncompatibleOverflowBehavior => {
                "another process created the topic with a different overflow (safe overflow) setting"
            }
            O::DoesNotSupportRequestedMinBufferSize
            | O::DoesNotSupportRequestedMinHistorySize
            | O::DoesNotSupportRequestedMinSubscriberBorrowedSamples
            | O::DoesNotSupportRequestedAmountOfPublishers
            | O::DoesNotSupportRequestedAmountOfSubscribers
            | O::DoesNotSupportRequestedAmountOfNodes => {
                "another process created the topic with smaller QoS limits than this process needs"
            }
            O::ExceedsMaxNumberOfNodes => "the topic already has its maximum number of processes",
            O::InsufficientPermissions => "the topic belongs to another user",
            _ => "",
        },
        PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
            PublishSubscribeCreateError::InsufficientPermissions,
        ) => "no permission to create the topic's shared memory",
        _ => "",
    };
    if why.is_empty() { format!("{e:?}") } else { format!("{why} ({e:?})") }
}
