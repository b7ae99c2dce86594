//! One process's wait-up over Zenoh: every subscriber of the process (and its liveliness
//! watcher) hands what arrives, from Zenoh's own threads, to one channel through a callback
//! ([`subscribe_into`], [`watch_into`]); the process's loop blocks on that channel with a
//! deadline ([`Mailbox::wait`]). Nothing spins: the loop sleeps in the channel's receive until
//! a message comes, the deadline passes, or [`SIGNAL_CHECK`] elapses (to look at SIGINT/SIGTERM
//! and the launcher, as the uds transport does).

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

use zenoh::sample::{Sample, SampleKind};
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
    subscribe_raw_into(session, topic, tx, move |sample| {
        let bytes = sample.payload().to_bytes();
        to_event(decode(sample.key_expr().as_str(), &bytes))
    })
}

/// Subscribe to `topic`; each sample, as it came (for payloads that are read later, in the
/// process's own thread: a sensor frame), is mapped by `to_event` and sent to `tx`.
pub fn subscribe_raw_into<T, E: Send + 'static>(
    session: &Session,
    topic: &Topic<T>,
    tx: Sender<E>,
    to_event: impl Fn(Sample) -> E + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    let key = topic.key().to_string();
    let tx = std::sync::Mutex::new(tx);
    let inner = session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            let event = to_event(sample);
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

/// What a mailbox's waits did, counted over its life: the wake-up accounting of `pegsim
/// bench game` for Zenoh (the counterpart of `pegsim_transport::WaitStats`, into which the
/// world's ports copy it; its own type so that this crate needs no iceoryx2). A wake-up is
/// one message handed over by the channel to a blocked wait; there is no lost wake-up to count,
/// since the channel hands over every message it holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MailStats {
    /// Calls of [`Mailbox::wait`].
    pub waits: u64,
    /// Of those, how many found what they waited for without blocking at all.
    pub ready_at_once: u64,
    /// Times a wait blocked in the channel's receive.
    pub blocked: u64,
    /// Blocks that ended with a message: real wake-ups.
    pub woken: u64,
    /// Wake-ups after which the wait still had to go on (the message was not the last one
    /// the wait needed).
    pub woken_in_vain: u64,
    /// Blocks that ended on [`SIGNAL_CHECK`] or the deadline without a message.
    pub polled: u64,
}

/// The one channel a process's subscribers feed.
pub struct Mailbox<E> {
    tx: Sender<E>,
    rx: Receiver<E>,
    parent: u32,
    stats: std::cell::Cell<MailStats>,
}

impl<E> Mailbox<E> {
    /// A mailbox whose waits end when process `parent` (the launcher) is no longer the
    /// parent.
    pub fn new(parent: u32) -> Mailbox<E> {
        let (tx, rx) = channel();
        Mailbox {
            tx,
            rx,
            parent,
            stats: Default::default(),
        }
    }

    /// What the waits did so far.
    pub fn stats(&self) -> MailStats {
        self.stats.get()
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
        let mut stats = self.stats.get();
        stats.waits += 1;
        let outcome = self.wait_counted(until, handle, stop, &mut stats);
        self.stats.set(stats);
        outcome
    }

    fn wait_counted(
        &self,
        until: Instant,
        handle: &mut dyn FnMut(Option<E>) -> Step,
        stop: &dyn Fn() -> bool,
        stats: &mut MailStats,
    ) -> MailWait {
        let (mut blocked, mut woken) = (false, false);
        loop {
            // Everything already here first, without blocking.
            while let Ok(event) = self.rx.try_recv() {
                if handle(Some(event)) == Step::Interrupt {
                    return MailWait::Interrupted;
                }
            }
            match handle(None) {
                Step::Ready => {
                    if !blocked {
                        stats.ready_at_once += 1;
                    }
                    return MailWait::Ready;
                }
                Step::Interrupt => return MailWait::Interrupted,
                Step::Wait if woken => stats.woken_in_vain += 1,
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
            blocked = true;
            stats.blocked += 1;
            match self.rx.recv_timeout((until - now).min(SIGNAL_CHECK)) {
                Ok(event) => {
                    stats.woken += 1;
                    woken = true;
                    if handle(Some(event)) == Step::Interrupt {
                        return MailWait::Interrupted;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    stats.polled += 1;
                    woken = false;
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The wake-up accounting: a wait that finds its message already there does not block; one
    /// that needs two messages, sent from another thread, blocks and is woken once in vain; a
    /// wait for nothing ends on its deadline.
    #[test]
    fn waits_count_their_blocks_and_wake_ups() {
        let mailbox: Mailbox<u32> = Mailbox::new(std::os::unix::process::parent_id());
        let tx = mailbox.sender();
        tx.send(1).expect("send");
        let mut got = Vec::new();
        let want = |n: usize, got: &mut Vec<u32>, e: Option<u32>| match e {
            Some(v) => {
                got.push(v);
                Step::Wait
            }
            None if got.len() >= n => Step::Ready,
            None => Step::Wait,
        };
        let far = Instant::now() + Duration::from_secs(30);
        let ready = mailbox.wait(far, &mut |e| want(1, &mut got, e), &|| false);
        assert_eq!(ready, MailWait::Ready);
        let s = mailbox.stats();
        assert_eq!((s.waits, s.ready_at_once, s.blocked), (1, 1, 0), "{s:?}");

        // Two messages, each sent only once the wait has blocked for it (the receiver
        // answers through a second channel when it has taken the first).
        let (took_tx, took_rx) = channel::<()>();
        let sender = std::thread::spawn(move || {
            tx.send(2).expect("send");
            took_rx.recv().expect("the wait took the first");
            tx.send(3).expect("send");
        });
        got.clear();
        let ready = mailbox.wait(
            far,
            &mut |e| {
                if e.is_some() {
                    let _ = took_tx.send(());
                }
                want(2, &mut got, e)
            },
            &|| false,
        );
        sender.join().expect("sender");
        assert_eq!(ready, MailWait::Ready);
        assert_eq!(got, [2, 3]);
        let s = mailbox.stats();
        assert_eq!(s.waits, 2);
        assert_eq!(s.ready_at_once, 1, "the second wait had to block: {s:?}");
        // Woken for 3, and for 2 too if it came after the wait blocked (then in vain).
        assert!((1..=2).contains(&s.woken), "{s:?}");
        assert_eq!(s.woken_in_vain, s.woken - 1, "{s:?}");
        assert_eq!(s.polled, 0, "{s:?}");

        let timed_out = mailbox.wait(
            Instant::now() + Duration::from_millis(50),
            &mut |e| want(1, &mut Vec::new(), e),
            &|| false,
        );
        assert_eq!(timed_out, MailWait::TimedOut);
        let after = mailbox.stats();
        // Every block of a wait for nothing ends without a message: a poll.
        assert_eq!(
            after.blocked - s.blocked,
            after.polled - s.polled,
            "{after:?}"
        );
        assert_eq!(after.woken, s.woken, "{after:?}");
    }
}
