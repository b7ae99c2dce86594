//! Typed publishers and subscribers: one message type per key expression ([`Topic`]), the
//! payload its bytes ([`crate::wire`]), receive blocking with a deadline.
//!
//! Publishers send reliably, blocking under congestion rather than dropping (the lockstep waits
//! for every message of a tick; a dropped command would only become a missed deadline), and
//! `express` (unbatched): a tick is one message each way, so batching would add latency and
//! save nothing.

use std::marker::PhantomData;
use std::time::Instant;

use zenoh::handlers::FifoChannelHandler;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::error::ZenohError;
use crate::keys::{SensorFrame, Topic};
use crate::wire::{decode, encode_frame, Attachment, Message};

/// Publishes messages of type `T` on one key expression.
pub struct Publisher<T> {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
    message: PhantomData<fn(T)>,
}

impl<T> Publisher<T> {
    /// Declare a publisher on `topic`.
    pub fn declare(session: &Session, topic: &Topic<T>) -> Result<Publisher<T>, ZenohError> {
        let key = topic.key().to_string();
        let inner = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .express(true)
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "publisher",
                key: key.clone(),
                source,
            })?;
        Ok(Publisher {
            inner,
            key,
            message: PhantomData,
        })
    }

    /// Send raw bytes on this key: for tests of the receivers' checks, and for relaying a
    /// payload untouched.
    pub fn put_bytes(&self, bytes: Vec<u8>) -> Result<(), ZenohError> {
        self.put_sample(bytes, None)
    }

    /// Send one sample: `bytes`, with `attachment` if there is one.
    fn put_sample(&self, bytes: Vec<u8>, attachment: Option<Vec<u8>>) -> Result<(), ZenohError> {
        self.inner
            .put(bytes)
            .attachment(attachment)
            .wait()
            .map_err(|source| ZenohError::Send {
                key: self.key.clone(),
                source,
            })
    }

    /// Send `event()` to `tx` each time this publisher goes from no matching subscriber to at
    /// least one (Zenoh's matching status), for as long as the publisher lives.
    ///
    /// Zenoh routes a publication only to the subscribers its session knows of *at that
    /// moment*: a message put while a peer's subscription is still on its way (a session that
    /// just connected or reconnected) reaches nobody, reliably or not. A sender that must not
    /// lose such a message sends it again on this event. (A subscriber on a wildcard that
    /// covers the key, a monitor's `pegsim/<run>/**`, keeps the status matching, and then no
    /// event comes; the liveliness tokens are the second signal for that case.)
    pub fn on_matching<E: Send + 'static>(
        &self,
        tx: crate::MailSender<E>,
        event: impl Fn() -> E + Send + Sync + 'static,
    ) -> Result<(), ZenohError> {
        self.inner
            .matching_listener()
            .callback(move |status| {
                if status.matching() {
                    tx.send(event());
                }
            })
            .background()
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "matching listener",
                key: self.key.clone(),
                source,
            })
    }

    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

impl<T: Message> Publisher<T> {
    /// Send `msg` (its bytes, as docs/layouts.md tables them).
    pub fn put(&self, msg: &T) -> Result<(), ZenohError> {
        self.put_bytes(msg.to_wire())
    }

    /// Send `msg` with `attached` (another message, or a [`crate::Pair`] of them) as the
    /// sample's Zenoh attachment, in the same bytes' form: the two arrive together or not at
    /// all, which two puts on two keys cannot promise (`subscribe_attached` reads it).
    pub fn put_attached<A: Attachment>(&self, msg: &T, attached: &A) -> Result<(), ZenohError> {
        self.put_sample(msg.to_wire(), Some(attached.attachment_bytes()))
    }
}

impl Publisher<SensorFrame> {
    /// Send agent `agent`'s sensor frame of `tick`: `frame_bytes` bytes that `fill` writes
    /// after the header ([`crate::wire::encode_frame`]).
    pub fn put_frame(
        &self,
        agent: u8,
        tick: u64,
        frame_bytes: usize,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<(), ZenohError> {
        self.put_bytes(encode_frame(agent, tick, frame_bytes, fill))
    }
}

/// Receives messages of type `T` on one key expression.
pub struct Subscriber<T> {
    inner: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    key: String,
    message: PhantomData<fn() -> T>,
}

impl<T: Message> Subscriber<T> {
    /// Declare a subscriber on `topic`. Zenoh queues what arrives (a FIFO of 256 samples; a
    /// full one holds the sender back rather than dropping) until it is received.
    pub fn declare(session: &Session, topic: &Topic<T>) -> Result<Subscriber<T>, ZenohError> {
        let key = topic.key().to_string();
        let inner = session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(|source| ZenohError::Declare {
                what: "subscriber",
                key: key.clone(),
                source,
            })?;
        Ok(Subscriber {
            inner,
            key,
            message: PhantomData,
        })
    }

    /// The next message, blocking (no spinning) until one arrives or `deadline` passes
    /// (`Ok(None)`). A payload of another size or version is `Err(ZenohError::Refused)`, not
    /// read; the subscriber stays usable, so a caller may log it and receive again.
    pub fn recv_deadline(&self, deadline: Instant) -> Result<Option<T>, ZenohError> {
        match self.inner.recv_deadline(deadline) {
            Ok(Some(sample)) => self.read(&sample).map(Some),
            Ok(None) => Ok(None),
            Err(_) => Err(self.closed()),
        }
    }

    /// The next message if one is waiting, without blocking.
    pub fn try_recv(&self) -> Result<Option<T>, ZenohError> {
        match self.inner.try_recv() {
            Ok(Some(sample)) => self.read(&sample).map(Some),
            Ok(None) => Ok(None),
            Err(_) => Err(self.closed()),
        }
    }

    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }

    fn read(&self, sample: &Sample) -> Result<T, ZenohError> {
        let bytes = sample.payload().to_bytes();
        Ok(decode(sample.key_expr().as_str(), &bytes)?)
    }

    fn closed(&self) -> ZenohError {
        ZenohError::Closed {
            key: self.key.clone(),
        }
    }
}
