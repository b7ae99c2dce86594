//! Services: every pub-sub, event and sensor-frame service of a run is opened here with one
//! set of settings, so that any process may create it and any other open it, in any order;
//! a service that another process is creating at the same moment is retried.
//!
//! Each publish-subscribe service admits the writers and readers its role needs and no more
//! ([`Limits::of`]): one world on `truth`, `obs/<agent>` and `sensor/<agent>`, that agent on
//! `cmd/<agent>`, the three pursuers on `team/up`, the coordinator on `team/down`. iceoryx2
//! then refuses a second writer's port; a process that replaces a dead one first removes its
//! dead predecessor's ports ([`crate::open_node`]), so restarts still take their place.

use std::time::Duration;

use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::{Svc, TransportError, EVENT_GAME_OVER};

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::service(name, e))
}

/// How many publishers and subscribers a publish-subscribe service admits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Writers.
    pub publishers: usize,
    /// Readers.
    pub subscribers: usize,
}

impl Limits {
    /// Readers of ground truth: the supervisor, `pegsim watch`/`live`, monitors, the iox2
    /// command-line tool, Python clients.
    const WATCHERS: usize = 8;

    /// What the service `name` (`pegsim/<run>/<what>`) of a run admits: the writers of its
    /// role and its readers. A name that is not one of a run's data services (a test's own)
    /// gets room for a few of each.
    pub fn of(name: &str) -> Limits {
        let what = name
            .strip_prefix("pegsim/")
            .and_then(|rest| rest.split_once('/'))
            .map_or("", |(_, what)| what);
        let (publishers, subscribers) = match what {
            // The world writes; monitors watch.
            "truth" => (1, Self::WATCHERS),
            // The three pursuers write; the coordinator and the world read (the world keeps
            // each pursuer's last two for a restarted coordinator: `team/resume`).
            "team/up" => (pegsim_interfaces::N_PURSUERS, 2),
            // The world writes them to the coordinator.
            "team/resume" => (1, 1),
            // The coordinator writes; the pursuers and the world read.
            "team/down" => (1, pegsim_interfaces::N_PURSUERS + 1),
            // One agent's own: the world writes its observations and frames, it writes its
            // commands, and nobody else reads either.
            w if w.starts_with("obs/") || w.starts_with("cmd/") || w.starts_with("sensor/") => {
                (1, 1)
            }
            _ => (4, 8),
        };
        Limits {
            publishers,
            subscribers,
        }
    }
}

/// The pub-sub service `name` carrying `T`.
pub(crate) fn pubsub<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, TransportError> {
    let service = service_name(name)?;
    let limits = Limits::of(name);
    let builder = || {
        node.service_builder(&service)
            .publish_subscribe::<T>()
            .max_publishers(limits.publishers)
            .max_subscribers(limits.subscribers)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(8)
            .enable_safe_overflow(true)
    };
    let factory = with_retry(name, || builder().open_or_create())?;
    warn_if_wider(name, limits, factory.static_config());
    Ok(factory)
}

/// A service created by another program may admit more writers than its role needs (iceoryx2
/// opens a service that admits at least what is asked). Say so: the readers' checks of who
/// wrote ([`crate::Writers`]) are then what keeps a stray writer out.
fn warn_if_wider(
    name: &str,
    limits: Limits,
    config: &iceoryx2::service::static_config::publish_subscribe::StaticConfig,
) {
    if config.max_publishers() > limits.publishers || config.max_subscribers() > limits.subscribers
    {
        tracing::warn!(
            service = name,
            publishers = config.max_publishers(),
            subscribers = config.max_subscribers(),
            needed_publishers = limits.publishers,
            needed_subscribers = limits.subscribers,
            "this service was created by another program with room for more ports than its role needs; samples of foreign writers are ignored"
        );
    }
}

/// The event service `name`.
///
/// Its event ids end at [`EVENT_GAME_OVER`]: every look into a listener (each drain) swaps every
/// id's counter in shared memory, and iceoryx2's default range (0..=255) made that 256 atomic
/// swaps over 32 cache lines that the notifiers on the other core write too — 14 % of a game's
/// CPU in the profile of a `pegsim run` (docs/bench-notes.md, "Where a tick's CPU goes").
pub(crate) fn event(
    node: &Node<Svc>,
    name: &str,
) -> Result<event::PortFactory<Svc>, TransportError> {
    let service = service_name(name)?;
    let builder = || {
        node.service_builder(&service)
            .event()
            .event_id_max_value(EVENT_GAME_OVER.as_value())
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
            .max_publishers(Limits::of(name).publishers)
            .max_subscribers(Limits::of(name).subscribers)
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
    fn each_service_admits_the_writers_of_its_role() {
        let of = |what: &str| {
            let l = Limits::of(&format!("pegsim/run-1/{what}"));
            (l.publishers, l.subscribers)
        };
        assert_eq!(of("truth"), (1, 8));
        assert_eq!(of("cmd/evader"), (1, 1));
        assert_eq!(of("obs/p2"), (1, 1));
        assert_eq!(of("sensor/p3"), (1, 1));
        assert_eq!(of("team/up"), (3, 2));
        assert_eq!(of("team/resume"), (1, 1));
        assert_eq!(of("team/down"), (1, 4));
        assert_eq!(Limits::of("e2e/own").publishers, 4);
    }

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
    fn event_services_hold_only_the_ids_pegsim_sends() {
        // Each drain of a listener swaps one counter per id: the range is a cost of every wait.
        let run = format!("events{}", std::process::id());
        let domain = crate::Domain::scratch("events");
        let node = domain.open_node(&run, "test").expect("node");
        let service = event(&node, &format!("pegsim/{run}/wake/world")).expect("event service");
        assert_eq!(
            service.static_config().event_id_max_value(),
            EVENT_GAME_OVER.as_value()
        );
        // A notification of each id pegsim sends still goes out.
        let notifier = service.notifier_builder().create().expect("notifier");
        for id in [crate::EVENT_DATA, EVENT_GAME_OVER] {
            notifier.notify_with_custom_event_id(id).expect("in range");
        }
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
