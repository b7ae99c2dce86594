//! One process's wait-up over Zenoh: every subscriber of the process (and its liveliness
//! watcher) hands what arrives, from Zenoh's own threads, to one channel through a callback
//! ([`subscribe_into`], [`watch_into`]); the process's loop blocks on that channel with a
//! deadline ([`Mailbox::wait`]). Nothing spins: the loop sleeps in the channel's receive until
//! a message comes, the deadline passes, or [`SIGNAL_CHECK`] elapses (to look at SIGINT/SIGTERM
//! and the launcher, as the uds transport does).

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

use crate::error::ZenohError;
use crate::keys::{self, Topic};
use crate::liveliness::{Presence, PresenceChange};
use crate::wire::{decode, Message, RefusedMessage};

/// How often a wait looks at signals and the parent process at the latest.
pub const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// A subscriber whose samples go to a callback; undeclared when dropped.
pub struct CallbackSubscriber {
    _inner: zenoh::pubsub::Subscriber<()>,
    key: String,
}

impl CallbackSubscriber {
    /// The key expression.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// Subscribe to `topic`; each sample, checked ([`crate::wire`]: size and version), is mapped by
/// `to_event` and sent to `tx`. A refused payload is handed over as `Err` (the process logs
/// it); it is never read.
pub fn subscribe_into<T: Message, E: Send + 'static>(
    session: &Session,
    topic: &Topic<T>,
    tx: Sender<E>,
    to_event: impl Fn(Result<T, RefusedMessage>) -> E + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    let key = topic.key().to_string();
    let tx = std::sync::Mutex::new(tx);
    let inner = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            let event = to_event(decode(sample.key_expr().as_str(), &bytes));
            if let Ok(tx) = tx.lock() {
                // The receiving loop has ended: nothing is waiting for it any more.
                let _ = tx.send(event);
            }
        })
        .wait()
        .map_err(|source| ZenohError::Declare {
            what: "subscriber",
            key: key.clone(),
            source,
        })?;
    Ok(CallbackSubscriber { _inner: inner, key })
}

/// Watch the liveliness tokens of run `run_id` (those already declared first, as
/// appearances); each change of a role's presence is mapped by `to_event` and sent to `tx`.
pub fn watch_into<E: Send + 'static>(
    session: &Session,
    run_id: &str,
    tx: Sender<E>,
    to_event: impl Fn(PresenceChange) -> E + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    let key = keys::alive_all(run_id)?;
    let run = run_id.to_string();
    let tx = std::sync::Mutex::new(tx);
    let inner = session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample| {
            let Some(role) = keys::role_of_alive_key(&run, sample.key_expr().as_str()) else {
                return;
            };
            let presence = match sample.kind() {
                SampleKind::Put => Presence::Appeared,
                SampleKind::Delete => Presence::Disappeared,
            };
            if let Ok(tx) = tx.lock() {
                let _ = tx.send(to_event(PresenceChange { role, presence }));
            }
        })
        .wait()
        .map_err(|source| ZenohError::Declare {
            what: "liveliness subscriber",
            key: key.clone(),
            source,
        })?;
    Ok(CallbackSubscriber { _inner: inner, key })
}

/// How a [`Mailbox::wait`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MailWait {
    /// `ready()` held.
    Ready,
    /// The deadline passed.
    TimedOut,
    /// `stop()` said to stop (SIGINT/SIGTERM).
    Terminated,
    /// The parent process (the launcher) died.
    Orphaned,
    /// `take` asked to end the wait early (e.g. a peer vanished).
    Interrupted,
}

/// The one channel a process's subscribers feed.
pub struct Mailbox<E> {
    tx: Sender<E>,
    rx: Receiver<E>,
    parent: u32,
}

impl<E> Mailbox<E> {
    /// A mailbox whose waits end when process `parent` (the launcher) is no longer the
    /// parent.
    pub fn new(parent: u32) -> Mailbox<E> {
        let (tx, rx) = channel();
        Mailbox { tx, rx, parent }
    }

    /// A sender for a subscriber's callback.
    pub fn sender(&self) -> Sender<E> {
        self.tx.clone()
    }

    /// Hand every event that arrives to `handle` (as `Some`) until `handle(None)` (asked
    /// first, then after every event) says [`Step::Ready`], `until` passes, `stop()` is true,
    /// or an answer is [`Step::Interrupt`] (end early, e.g. a peer vanished).
    pub fn wait(
        &self,
        until: Instant,
        handle: &mut dyn FnMut(Option<E>) -> Step,
        stop: &dyn Fn() -> bool,
    ) -> MailWait {
        loop {
            // Everything already here first, without blocking.
            while let Ok(event) = self.rx.try_recv() {
                if handle(Some(event)) == Step::Interrupt {
                    return MailWait::Interrupted;
                }
            }
            match handle(None) {
                Step::Ready => return MailWait::Ready,
                Step::Interrupt => return MailWait::Interrupted,
                Step::Wait => {}
            }
            if std::os::unix::process::parent_id() != self.parent {
                return MailWait::Orphaned;
            }
            if stop() {
                return MailWait::Terminated;
            }
            let now = Instant::now();
            if now >= until {
                return MailWait::TimedOut;
            }
            match self.rx.recv_timeout((until - now).min(SIGNAL_CHECK)) {
                Ok(event) => {
                    if handle(Some(event)) == Step::Interrupt {
                        return MailWait::Interrupted;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                // Never: the mailbox holds a sender itself.
                Err(RecvTimeoutError::Disconnected) => return MailWait::Terminated,
            }
        }
    }
}

/// What a wait's handler says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Go on waiting.
    Wait,
    /// (To `None`) what the wait is for has come.
    Ready,
    /// End the wait now.
    Interrupt,
}
