//! The runtime's errors, one enum per operation as iceoryx2 has them; each keeps the iceoryx2
//! error as its `source`, so `{:#}` prints the whole chain.

use crate::config::ConfigError;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};

/// Opening a port (a [`crate::Sender`] or [`crate::Receiver`]) on a configured service.
#[derive(Debug, thiserror::Error)]
pub enum PortOpenError {
    /// The service is not in the config, or carries another message type.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The prefix and service name do not make an iceoryx2 service name.
    #[error("invalid service name `{name}`")]
    Name {
        /// The full service name.
        name: String,
        /// What iceoryx2 objected to.
        #[source]
        source: ServiceNameError,
    },
    /// The data service exists with other attributes, or shared memory is unavailable.
    #[error("cannot open service `{service}` ({message_type})")]
    Data {
        /// The full service name.
        service: String,
        /// The message type the port expected.
        message_type: &'static str,
        /// iceoryx2's reason.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The wake-up or acknowledgement event service could not be opened.
    #[error("cannot open event service `{service}`")]
    Event {
        /// The full event service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// No publisher could be created (too many publishers, or out of memory).
    #[error("cannot create a publisher on `{service}`")]
    Publisher {
        /// The full service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: PublisherCreateError,
    },
    /// No subscriber could be created.
    #[error("cannot create a subscriber on `{service}`")]
    Subscriber {
        /// The full service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: SubscriberCreateError,
    },
    /// No notifier could be created on an event service.
    #[error("cannot create a notifier on `{service}`")]
    Notifier {
        /// The full event service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: NotifierCreateError,
    },
    /// No listener could be created on an event service.
    #[error("cannot create a listener on `{service}`")]
    Listener {
        /// The full event service name.
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: ListenerCreateError,
    },
}

/// Publishing one message.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The message is larger than the service allows.
    #[error(
        "message of {len} elements exceeds the maximum of {max} on `{service}` (raise [frame] max_width/max_height or services.{service}.max_elements)"
    )]
    TooLarge {
        /// The service (config name).
        service: String,
        /// Elements asked for.
        len: usize,
        /// Elements allowed.
        max: usize,
    },
    /// Shared memory for the message could not be loaned.
    #[error("cannot loan {len} elements on `{service}`")]
    Loan {
        /// The service (config name).
        service: String,
        /// Elements asked for.
        len: usize,
        /// iceoryx2's reason.
        #[source]
        source: LoanError,
    },
    /// The loaned message could not be sent.
    #[error("send on `{service}` failed")]
    Send {
        /// The service (config name).
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: SendError,
    },
    /// The subscribers could not be woken.
    #[error("notify on `{service}` failed")]
    Notify {
        /// The service (config name).
        service: String,
        /// iceoryx2's reason.
        #[source]
        source: NotifierNotifyError,
    },
}

/// Receiving one message.
#[derive(Debug, thiserror::Error)]
#[error("receive on `{service}` failed")]
pub struct ReceiveFailed {
    /// The service (config name).
    pub service: String,
    /// iceoryx2's reason.
    #[source]
    pub source: ReceiveError,
}

/// Setting up or running a stage loop.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The pipeline config, or this process's entry in it, is wrong.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A port could not be opened.
    #[error(transparent)]
    Open(#[from] PortOpenError),
    /// A message could not be published.
    #[error(transparent)]
    Publish(#[from] PublishError),
    /// A message could not be received.
    #[error(transparent)]
    Receive(#[from] ReceiveFailed),
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node `{name}`")]
    Node {
        /// The node (process) name.
        name: String,
        /// iceoryx2's reason.
        #[source]
        source: NodeCreationFailure,
    },
    /// The process name is not a valid iceoryx2 node name.
    #[error("process name `{0}` is not a valid node name")]
    NodeName(String),
    /// The WaitSet could not be created.
    #[error("cannot create the WaitSet")]
    WaitSetCreate(#[source] WaitSetCreateError),
    /// A listener could not be attached to the WaitSet.
    #[error("cannot attach to the WaitSet")]
    WaitSetAttach(#[source] WaitSetAttachmentError),
    /// Waiting failed.
    #[error("the WaitSet failed")]
    WaitSetRun(#[source] WaitSetRunError),
    /// The launcher's readiness pipe could not be written.
    #[error("reporting readiness to the launcher")]
    Readiness(#[source] std::io::Error),
    /// The stage failed in a way that is not the input's fault: a bug or a broken resource.
    #[error("stage failed")]
    Stage(#[source] Box<dyn std::error::Error + Send + Sync>),
}
