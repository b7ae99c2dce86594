//! Ports: the publishers, subscribers, notifiers and listeners of a run, each knowing its
//! service's name for errors, and the sensor-frame ports that write and read frames in place.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;

use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use pegsim_interfaces::names;

use crate::doorbell::Bell;
use crate::services::{event, frame_pubsub, pubsub};
use crate::wait::Ear;
use crate::writers::{Visit, Writers};
use crate::{sensor, Svc, TransportError, WakeKind};

/// A publisher of `T` on `name`.
pub fn publisher<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Sender<T>, TransportError> {
    let port = pubsub::<T>(node, name)?
        .publisher_builder()
        .create()
        .map_err(|e| TransportError::service(name, e))?;
    Ok(Sender {
        port,
        service: name.to_string(),
    })
}

/// A subscriber of `T` on `name`.
pub fn subscriber<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<Receiver<T>, TransportError> {
    let factory = pubsub::<T>(node, name)?;
    let port = factory
        .subscriber_builder()
        .create()
        .map_err(|e| TransportError::service(name, e))?;
    Ok(Receiver {
        port,
        factory,
        service: name.to_string(),
    })
}

/// A notifier on the event service `name`.
pub fn notifier(node: &Node<Svc>, name: &str) -> Result<EventWaker, TransportError> {
    let factory = event(node, name)?;
    let port = factory
        .notifier_builder()
        .create()
        .map_err(|e| TransportError::service(name, e))?;
    Ok(EventWaker {
        factory,
        port: std::cell::RefCell::new(port),
        service: name.to_string(),
    })
}

/// What wakes role `role` of run `run_id`, of the run's kind: a notifier on its event service
/// `pegsim/<run>/wake/<role>`, or its doorbell in `node`'s domain.
pub fn waker(
    node: &Node<Svc>,
    run_id: &str,
    role: &str,
    kind: WakeKind,
) -> Result<Waker, TransportError> {
    Ok(match kind {
        WakeKind::Event => Waker::Event(Box::new(notifier(node, &names::wake(run_id, role))?)),
        WakeKind::Bell => Waker::Bell(bell(node, run_id, role)?),
    })
}

/// What role `role` of run `run_id` wakes on, of the run's kind (see [`waker`]).
pub fn ear(
    node: &Node<Svc>,
    run_id: &str,
    role: &str,
    kind: WakeKind,
) -> Result<Ear, TransportError> {
    Ok(match kind {
        WakeKind::Event => Ear::Event(Box::new(listener(node, &names::wake(run_id, role))?)),
        WakeKind::Bell => Ear::Bell(bell(node, run_id, role)?),
    })
}

/// Role `role`'s doorbell of run `run_id`, in `node`'s domain.
fn bell(node: &Node<Svc>, run_id: &str, role: &str) -> Result<Bell, TransportError> {
    Bell::open(&node.config().global.prefix.to_string(), run_id, role)
}

/// A listener on the event service `name`.
pub fn listener(node: &Node<Svc>, name: &str) -> Result<Listener<Svc>, TransportError> {
    event(node, name)?
        .listener_builder()
        .create()
        .map_err(|e| TransportError::service(name, e))
}

/// A publisher of sensor frames of `bytes` bytes on `name`. A frame is a whole number of
/// 64-bit words ([`sensor`]); any other length is refused here, before anything is loaned,
/// since [`FrameSender::send`] relies on writing every byte it loans.
pub fn frame_publisher(
    node: &Node<Svc>,
    name: &str,
    bytes: usize,
) -> Result<FrameSender, TransportError> {
    sensor::check_size(bytes as u64).map_err(|reason| TransportError::Refused {
        service: name.to_string(),
        reason,
    })?;
    let port = frame_pubsub(node, name)?
        .publisher_builder()
        .initial_max_slice_len(bytes.max(1))
        .create()
        .map_err(|e| TransportError::service(name, e))?;
    Ok(FrameSender {
        port,
        bytes,
        service: name.to_string(),
    })
}

/// A subscriber of sensor frames on `name`.
pub fn frame_subscriber(node: &Node<Svc>, name: &str) -> Result<FrameReceiver, TransportError> {
    let port = frame_pubsub(node, name)?
        .subscriber_builder()
        .create()
        .map_err(|e| TransportError::service(name, e))?;
    Ok(FrameReceiver {
        port,
        service: name.to_string(),
    })
}

/// Writes sensor frames in place in shared memory (zero-copy: the reader reads the very bytes
/// written here).
pub struct FrameSender {
    port: Publisher<Svc, [u8], u64>,
    /// A multiple of 8 ([`frame_publisher`] checks).
    bytes: usize,
    service: String,
}

impl FrameSender {
    /// Loan an uninitialised frame, write the frame of [`sensor::fill`] from `base` into it in
    /// place (once: nothing zeroes it first), tag it with `tick` and send it.
    pub fn send(&self, tick: u64, base: u64) -> Result<(), TransportError> {
        let mut sample = self
            .port
            .loan_slice_uninit(self.bytes)
            .map_err(|e| TransportError::io("loan", &self.service, e))?;
        *sample.user_header_mut() = tick;
        let payload = sample.payload_mut();
        // SAFETY: `payload` is `self.bytes` bytes of the loaned sample; `MaybeUninit<u8>` has
        // the layout of `u8`, and `sensor::fill` writes every byte of a buffer whose length is a
        // multiple of 8 (checked in `frame_publisher`) before anything reads one, so the slice
        // is initialised when `assume_init` runs.
        let sample = unsafe {
            let bytes =
                std::slice::from_raw_parts_mut(payload.as_mut_ptr().cast::<u8>(), payload.len());
            sensor::fill(bytes, base);
            sample.assume_init()
        };
        sample
            .send()
            .map_err(|e| TransportError::io("send", &self.service, e))?;
        Ok(())
    }
}

/// Reads sensor frames in place.
pub struct FrameReceiver {
    port: Subscriber<Svc, [u8], u64>,
    service: String,
}

impl FrameReceiver {
    /// Hand every frame waiting, oldest first, to `f` with its tick; returns how many.
    pub fn drain(&self, mut f: impl FnMut(u64, &[u8])) -> Result<usize, TransportError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    f(*sample.user_header(), sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(TransportError::io("receive", &self.service, e)),
            }
        }
    }
}

/// A publisher that knows its service's name, for errors.
pub struct Sender<T: ZeroCopySend + std::fmt::Debug + 'static> {
    port: Publisher<Svc, T, ()>,
    service: String,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Sender<T> {
    /// Publish a copy of `value`.
    pub fn send(&self, value: T) -> Result<(), TransportError> {
        self.port
            .send_copy(value)
            .map(|delivered| tracing::trace!(service = %self.service, delivered, "sent"))
            .map_err(|e| TransportError::io("send", &self.service, e))
    }
}

/// A subscriber that knows its service's name, for errors, and its service's publishers, to
/// tell who wrote a sample ([`Receiver::drain_from`]).
pub struct Receiver<T: ZeroCopySend + std::fmt::Debug + 'static> {
    port: Subscriber<Svc, T, ()>,
    factory: PubSubFactory<Svc, T, ()>,
    service: String,
}

impl<T: ZeroCopySend + std::fmt::Debug + Copy + 'static> Receiver<T> {
    /// Take every sample waiting, oldest first, handing a copy of each to `f`.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, TransportError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    f(*sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(TransportError::io("receive", &self.service, e)),
            }
        }
    }

    /// Like [`Receiver::drain`], but only samples that a writer `writers` accepts are handed
    /// to `f`; the others are counted there and dropped. Returns how many were handed on.
    pub fn drain_from(
        &self,
        writers: &mut Writers,
        mut f: impl FnMut(T),
    ) -> Result<usize, TransportError> {
        let mut n = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    let publisher = sample.header().publisher_id().value();
                    let ports = |visit: &mut Visit| {
                        self.factory.dynamic_config().list_publishers(visit);
                    };
                    if writers.accepts(publisher, ports) {
                        f(*sample.payload());
                        n += 1;
                    }
                }
                Ok(None) => return Ok(n),
                Err(e) => return Err(TransportError::io("receive", &self.service, e)),
            }
        }
    }

    /// The service's name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// How many publishers the service has now.
    pub fn publishers(&self) -> usize {
        self.factory.dynamic_config().number_of_publishers()
    }
}

/// Notifications of this process that took longer than the poll ([`crate::POLL`]) inside
/// iceoryx2's `notify`: the sender was preempted between setting its receiver's event bit and
/// writing the socket that wakes it. Its receiver is woken late, not lost: a wait leaves its
/// listener alone on a poll timeout (until the rescue), so the write still wakes it. Until
/// 2026-12-23 a poll took the bit, and with it, now and then, the write landing during the
/// take: such waits were counted as lost wake-ups.
static SLOW_WAKES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// How many of this process's notifications took longer than the poll (see [`SLOW_WAKES`]).
pub fn slow_wakes() -> u64 {
    SLOW_WAKES.load(std::sync::atomic::Ordering::Relaxed)
}

/// What wakes one role: an iceoryx2 notifier or the role's doorbell ([`waker`]).
pub enum Waker {
    /// A notifier on the role's event service (boxed: it is large, the doorbell small).
    Event(Box<EventWaker>),
    /// The role's doorbell.
    Bell(Bell),
}

impl Waker {
    /// Wake the role with `id` ([`crate::EVENT_DATA`] or [`crate::EVENT_GAME_OVER`]).
    pub fn wake(&self, id: EventId) -> Result<(), TransportError> {
        match self {
            Waker::Event(w) => w.wake(id),
            Waker::Bell(b) if id == crate::EVENT_GAME_OVER => {
                b.ring_game_over();
                Ok(())
            }
            Waker::Bell(b) => {
                b.ring();
                Ok(())
            }
        }
    }

    /// Wake the role for an answer to `tick` it waits for (a command to the world; an
    /// observation or team state to a pursuer): over a doorbell only the answer that
    /// completes what the role expects rings
    /// ([`Bell::ring_answer`]); an event always notifies.
    pub fn wake_answer(&self, tick: u64) -> Result<(), TransportError> {
        match self {
            Waker::Event(w) => w.wake(crate::EVENT_DATA),
            Waker::Bell(b) => {
                b.ring_answer(tick);
                Ok(())
            }
        }
    }
}

/// A notifier that knows its service's name, for errors.
pub struct EventWaker {
    factory: EventFactory<Svc>,
    port: std::cell::RefCell<Notifier<Svc>>,
    service: String,
}

impl EventWaker {
    /// How many listeners the service has now (whether or not this notifier has connected to
    /// them yet).
    pub fn listeners(&self) -> usize {
        self.factory.dynamic_config().number_of_listeners()
    }

    /// Wake the listeners with `id`.
    ///
    /// A notifier created before its listener existed sometimes never connects to it (seen
    /// under load: the world woken only by its poll, ten ticks a second). When a notification
    /// reaches nobody while the service has a listener, the notifier is made anew and the
    /// notification sent again.
    pub fn wake(&self, id: EventId) -> Result<(), TransportError> {
        let io = |e: Box<dyn std::error::Error + Send + Sync>| {
            TransportError::io("notify", &self.service, e)
        };
        let started = std::time::Instant::now();
        let reached = self
            .port
            .borrow()
            .notify_with_custom_event_id(id)
            .map_err(|e| io(e.into()))?;
        if started.elapsed() > crate::POLL {
            SLOW_WAKES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }

        if reached == 0 && self.factory.dynamic_config().number_of_listeners() > 0 {
            let fresh = self
                .factory
                .notifier_builder()
                .create()
                .map_err(|e| io(e.into()))?;
            fresh
                .notify_with_custom_event_id(id)
                .map_err(|e| io(e.into()))?;
            *self.port.borrow_mut() = fresh;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_that_is_not_whole_words_is_refused_before_anything_is_loaned() {
        let run = format!("ports{}", std::process::id());
        // A domain of its own, like every test's.
        let domain = crate::Domain::scratch("ports");
        let node = domain.open_node(&run, "test").expect("node");
        let name = format!("pegsim/{run}/sensor/test");
        for bytes in [1usize, 12, 65_537] {
            match frame_publisher(&node, &name, bytes) {
                Err(TransportError::Refused { reason, .. }) => {
                    assert!(reason.contains("multiple of 8"), "{bytes}: {reason}")
                }
                Err(e) => panic!("{bytes}: another error: {e}"),
                Ok(_) => panic!("{bytes}: accepted"),
            }
        }
        assert!(frame_publisher(&node, &name, 64).is_ok());
    }
}
