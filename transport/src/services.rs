//! Services: every pub-sub, event and sensor-frame service of a run is opened here with one
//! set of settings, so that any process may create it and any other open it, in any order;
//! a service that another process is creating at the same moment is retried.

use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::{Svc, TransportError};

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::service(name, e))
}

/// The pub-sub service `name` carrying `T`.
pub(crate) fn pubsub<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, TransportError> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(8)
            .enable_safe_overflow(true)
    };
    with_retry(name, || builder().open_or_create())
}

/// The event service `name`.
pub(crate) fn event(
    node: &Node<Svc>,
    name: &str,
) -> Result<event::PortFactory<Svc>, TransportError> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .event()
            .max_notifiers(8)
            .max_listeners(4)
            .max_nodes(16)
    };
    with_retry(name, || builder().open_or_create())
}

/// The sensor-frame service `name`: a slice of bytes per sample with the tick in the user
/// header. Buffers are short (2): a frame is read the tick it is written, and each buffered
/// frame costs its size in shared memory.
pub(crate) fn frame_pubsub(
    node: &Node<Svc>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<Svc, [u8], u64>, TransportError> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .publish_subscribe::<[u8]>()
            .user_header::<u64>()
            .max_publishers(2)
            .max_subscribers(2)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(2)
            .enable_safe_overflow(true)
    };
    with_retry(name, || builder().open_or_create())
}

/// An open-or-create failure that passes by itself: another process is creating the same
/// service at this moment (seen under load), or the service is in flux.
pub(crate) trait Transient {
    /// Whether trying again shortly may succeed.
    fn is_transient(&self) -> bool;
}

impl Transient for PublishSubscribeOpenOrCreateError {
    fn is_transient(&self) -> bool {
        matches!(
            self,
            PublishSubscribeOpenOrCreateError::SystemInFlux
                | PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::HangsInCreation
                )
                | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                    PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                        | PublishSubscribeCreateError::HangsInCreation
                )
        )
    }
}

impl Transient for EventOpenOrCreateError {
    fn is_transient(&self) -> bool {
        matches!(
            self,
            EventOpenOrCreateError::SystemInFlux
                | EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation)
                | EventOpenOrCreateError::EventCreateError(
                    EventCreateError::IsBeingCreatedByAnotherInstance
                )
        )
    }
}

/// Open or create a service, retrying a few times while the failure is [`Transient`]; any
/// other error is returned at once.
fn with_retry<T, E>(
    name: &str,
    mut attempt: impl FnMut() -> Result<T, E>,
) -> Result<T, TransportError>
where
    E: Transient + std::error::Error + Send + Sync + 'static,
{
    let mut tries = 0;
    loop {
        match attempt() {
            Ok(v) => return Ok(v),
            Err(e) if e.is_transient() && tries < 4 => {
                tries += 1;
                tracing::debug!(service = name, error = ?e, "service in creation elsewhere; retrying");
                std::thread::sleep(Duration::from_millis(20 * tries));
            }
            Err(e) => return Err(TransportError::service(name, e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_creation_races_are_retried() {
        use PublishSubscribeOpenOrCreateError as E;
        assert!(
            E::PublishSubscribeOpenError(PublishSubscribeOpenError::HangsInCreation).is_transient()
        );
        assert!(E::PublishSubscribeCreateError(
            PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
        )
        .is_transient());
        assert!(
            !E::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes)
                .is_transient()
        );
        assert!(
            EventOpenOrCreateError::EventOpenError(EventOpenError::HangsInCreation).is_transient()
        );
        assert!(
            !EventOpenOrCreateError::EventOpenError(EventOpenError::InsufficientPermissions)
                .is_transient()
        );
    }

    #[test]
    fn a_lasting_failure_is_returned_with_its_cause() {
        let mut calls = 0;
        let err = with_retry::<(), _>("svc", || {
            calls += 1;
            Err(EventOpenOrCreateError::EventOpenError(
                EventOpenError::IncompatibleAttributes,
            ))
        })
        .expect_err("fails");
        assert_eq!(calls, 1, "not retried");
        let source = std::error::Error::source(&err).expect("a cause");
        assert!(source.downcast_ref::<EventOpenOrCreateError>().is_some());
        assert!(err.to_string().contains("svc"));
    }
}
