//! [`ZenohError`]: why a Zenoh operation failed, naming the flag, key expression or message.

use crate::wire::RefusedMessage;

/// Zenoh's own error type (a boxed error).
pub type Cause = zenoh::Error;

/// Why setting up or using the Zenoh transport failed. Every variant names what it is about: the
/// flag a user gave, the key expression, or the message refused.
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// A flag's value (an endpoint, a config file) is unusable.
    #[error("{flag} {value}: {reason}")]
    Flag {
        /// The flag, e.g. `--zenoh-config`.
        flag: &'static str,
        /// The value given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The session could not be opened (e.g. a listen address this host does not have).
    #[error("cannot open the Zenoh session ({flags}): {source}")]
    Open {
        /// The flags the session was opened with, as given.
        flags: String,
        /// Zenoh's error.
        #[source]
        source: Cause,
    },
    /// The `ZENOH_RUNTIME` environment variable holds a value Zenoh cannot read.
    #[error(
        "environment variable ZENOH_RUNTIME={value:?} is not a Zenoh runtime configuration \
             (RON, e.g. \"(rx: (worker_threads: 2))\"; unset it for pegsim's layout, \"()\" for Zenoh's \
             own): {reason}"
    )]
    Runtime {
        /// The value found.
        value: String,
        /// Zenoh's own complaint.
        reason: String,
    },
    /// A run id that cannot be part of a key expression.
    #[error("run id {0:?} must be 1-64 letters, digits, '-' or '_'")]
    RunId(String),
    /// A publisher, subscriber or liveliness token could not be declared.
    #[error("cannot declare the {what} on {key}: {source}")]
    Declare {
        /// Publisher, subscriber, liveliness token, ...
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's error.
        #[source]
        source: Cause,
    },
    /// Sending failed.
    #[error("cannot send on {key}: {source}")]
    Send {
        /// Key expression.
        key: String,
        /// Zenoh's error.
        #[source]
        source: Cause,
    },
    /// The subscriber's channel closed (the session is gone).
    #[error("the subscriber on {key} is closed")]
    Closed {
        /// Key expression.
        key: String,
    },
    /// A payload of another size or protocol version arrived; it was not read.
    #[error(transparent)]
    Refused(#[from] RefusedMessage),
}
