//! [`TransportError`]: why a transport operation failed, naming the node or service, with the
//! underlying error (iceoryx2's typed error, an `io::Error`) kept as its source.

/// The error a transport operation failed with (iceoryx2's own error types, `io::Error`, ...).
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Why a transport operation failed; every variant names the service or node.
///
/// The message also shows the cause, because the binaries print errors with `{}` alone; the
/// cause stays reachable as [`std::error::Error::source`] for callers that match on it.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A node could not be created.
    #[error("iceoryx2 node {name}: {source}")]
    Node {
        /// Node name.
        name: String,
        /// Why.
        #[source]
        source: Cause,
    },
    /// A service could not be created or opened (e.g. another payload type).
    #[error("iceoryx2 service {service}: {source}")]
    Service {
        /// Service name.
        service: String,
        /// Why.
        #[source]
        source: Cause,
    },
    /// Sending, receiving or waiting failed.
    #[error("{what} on {service}: {source}")]
    Io {
        /// What was attempted.
        what: &'static str,
        /// Service name (or, for sockets, the peer).
        service: String,
        /// Why.
        #[source]
        source: Cause,
    },
    /// Another live process plays this role of the run: this one must not (exit 2).
    #[error("role {role} of run {run_id} (node pegsim-{run_id}-{role}) is already played by the live process {pid}; refusing to start a second one")]
    Duplicate {
        /// The role (node role: `world`, `coordinator`, `evader`, `p1`..`p3`).
        role: String,
        /// The run.
        run_id: String,
        /// The live process's pid.
        pid: u32,
    },
    /// The iceoryx2 domain asked for (`PEGSIM_IOX2_DOMAIN`) is not a valid name (exit 2).
    #[error("{env}={value:?} {reason}", env = crate::nodes::DOMAIN_ENV)]
    Domain {
        /// The value given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A port was asked for something it cannot do (e.g. a frame length that is not a
    /// multiple of 8 bytes); nothing was sent.
    #[error("{service}: {reason}")]
    Refused {
        /// Service name.
        service: String,
        /// What was wrong.
        reason: String,
    },
}

impl TransportError {
    /// A service could not be created, opened or given a port.
    pub fn service(service: &str, source: impl Into<Cause>) -> TransportError {
        TransportError::Service {
            service: service.to_string(),
            source: source.into(),
        }
    }

    /// `what` failed on `service`.
    pub fn io(what: &'static str, service: &str, source: impl Into<Cause>) -> TransportError {
        TransportError::Io {
            what,
            service: service.to_string(),
            source: source.into(),
        }
    }

    /// The `io::ErrorKind` of the cause, if the cause is an `io::Error` (the uds transport).
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        let source: &(dyn std::error::Error + 'static) = match self {
            TransportError::Node { source, .. }
            | TransportError::Service { source, .. }
            | TransportError::Io { source, .. } => source.as_ref(),
            TransportError::Refused { .. }
            | TransportError::Duplicate { .. }
            | TransportError::Domain { .. } => return None,
        };
        source
            .downcast_ref::<std::io::Error>()
            .map(std::io::Error::kind)
    }
}
