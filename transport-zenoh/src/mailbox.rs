//! One process's wait-up over Zenoh: every subscriber of the process (and its liveliness
//! watcher) hands what arrives, from Zenoh's own threads, to one queue through a callback
//! ([`subscribe_into`], [`watch_into`]); the process's loop blocks on that queue with a
//! deadline ([`Mailbox::wait`]). Nothing spins: the loop sleeps on a condition variable until
//! what it waits for comes, the deadline passes, or [`SIGNAL_CHECK`] elapses (to look at
//! SIGINT/SIGTERM and the launcher, as the uds transport does).
//!
//! **One wake-up for several inputs.** A wait that knows how many messages it still needs (the
//! world's commands of a tick, a pursuer's observation and team state) says so
//! ([`Step::WaitFor`]), and the callbacks wake it only when that many are queued — or at once
//! for an event that changes what the wait needs (a process gone or back, a hello, the game's
//! end, a refused message). The mailbox's `wake` sorts events into those kinds ([`Wake`]). A
//! counted message that is not one the wait needs (a duplicate, a stale tick) counts all the
//! same, so the count can only wake a wait too early (a wake-up in vain, counted), never leave
//! it asleep with what it needs queued.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

use crate::error::ZenohError;
use crate::keys::{self, Topic};
use crate::liveliness::{Presence, PresenceChange};
use crate::wire::{decode, Attachment, Message, RefusedMessage};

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
    tx: MailSender<E>,
    to_event: impl Fn(Result<T, RefusedMessage>) -> E + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    subscribe_messages(session, topic, move |message| tx.send(to_event(message)))
}

/// Subscribe to `topic`; each sample, checked and decoded as [`subscribe_into`] does, goes to
/// `on_message` on the Zenoh thread that received it (for a process that answers there).
pub fn subscribe_messages<T: Message>(
    session: &Session,
    topic: &Topic<T>,
    on_message: impl Fn(Result<T, RefusedMessage>) + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    subscribe_samples(session, topic, move |sample| {
        let bytes = sample.payload().to_bytes();
        on_message(decode(sample.key_expr().as_str(), &bytes))
    })
}

/// Subscribe to `topic`, whose samples may carry an `A` (a message, or a [`crate::Pair`]) as
/// their attachment ([`crate::Publisher::put_attached`]): each sample, checked and decoded as
/// [`subscribe_into`] does, goes to `on_message` on the Zenoh thread that received it, with its
/// attachment checked the same way (`None` when it has none).
pub fn subscribe_attached<T: Message, A: Attachment>(
    session: &Session,
    topic: &Topic<T>,
    on_message: impl Fn(Result<T, RefusedMessage>, Option<Result<A, RefusedMessage>>)
        + Send
        + Sync
        + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    subscribe_samples(session, topic, move |sample| {
        let key = sample.key_expr().as_str();
        let attached = sample
            .attachment()
            .map(|a| A::from_attachment(key, &a.to_bytes()));
        on_message(decode(key, &sample.payload().to_bytes()), attached)
    })
}

/// Subscribe to `topic`; each sample, as it came, goes to `on_sample` on the Zenoh thread that
/// received it.
pub fn subscribe_samples<T>(
    session: &Session,
    topic: &Topic<T>,
    on_sample: impl Fn(Sample) + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    let key = topic.key().to_string();
    let inner = session
        .declare_subscriber(key.clone())
        .callback(on_sample)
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
    tx: MailSender<E>,
    to_event: impl Fn(PresenceChange) -> E + Send + Sync + 'static,
) -> Result<CallbackSubscriber, ZenohError> {
    let key = keys::alive_all(run_id)?;
    let run = run_id.to_string();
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
            tx.send(to_event(PresenceChange { role, presence }));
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
/// world's ports copy it; its own type so that this crate needs no iceoryx2). A wake-up is a
/// blocked wait that the callbacks woke with messages queued; there is no lost wake-up to
/// count, since a callback wakes a blocked wait whenever the queue holds what it asked for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MailStats {
    /// Calls of [`Mailbox::wait`].
    pub waits: u64,
    /// Of those, how many found what they waited for without blocking at all.
    pub ready_at_once: u64,
    /// Times a wait blocked on the queue.
    pub blocked: u64,
    /// Blocks that ended with a message: real wake-ups.
    pub woken: u64,
    /// Wake-ups after which the wait still had to go on (the message was not the last one
    /// the wait needed).
    pub woken_in_vain: u64,
    /// Blocks that ended on [`SIGNAL_CHECK`] or the deadline without being woken.
    pub polled: u64,
}

/// How an event that reaches a [`Mailbox::counting`] wakes its waiting loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// At once: it changes what the wait needs (a process gone, a hello, the game's end).
    AtOnce,
    /// As one of the messages a wait counts ([`Step::WaitFor`]).
    Counted,
    /// Never by itself: read when something else wakes the loop (a message the loop takes
    /// along but never waits for, as the world the team state).
    Quiet,
}

/// What the callbacks and the waiting loop share.
struct Shared<E> {
    state: Mutex<Queue<E>>,
    /// Signalled when a blocked wait has what it asked for.
    arrived: Condvar,
    /// How each event wakes ([`Mailbox::counting`]).
    wake: fn(&E) -> Wake,
}

struct Queue<E> {
    events: VecDeque<E>,
    /// Of those, how many are counted.
    counted: usize,
    /// One that wakes at once is among them.
    urgent: bool,
    /// How many counted events a blocked wait waits for; 0: no wait is blocked.
    wake_at: usize,
}

impl<E> Shared<E> {
    /// The queue, also if a callback panicked while it held the lock (its event is lost, the
    /// queue is whole: a push is one call).
    fn lock(&self) -> MutexGuard<'_, Queue<E>> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl<E> Queue<E> {
    /// Count an event in, as its `wake` says.
    fn note(&mut self, wake: Wake) {
        match wake {
            Wake::AtOnce => self.urgent = true,
            Wake::Counted => self.counted += 1,
            Wake::Quiet => {}
        }
    }

    /// Whether a wait for `needed` counted events has what it needs.
    fn has(&self, needed: usize) -> bool {
        self.urgent || self.counted >= needed
    }
}

/// A subscriber callback's end of a [`Mailbox`].
pub struct MailSender<E> {
    shared: Arc<Shared<E>>,
}

impl<E> Clone for MailSender<E> {
    fn clone(&self) -> Self {
        MailSender {
            shared: self.shared.clone(),
        }
    }
}

impl<E> MailSender<E> {
    /// Queue `event`, and wake the blocked wait if it now has what it asked for.
    pub fn send(&self, event: E) {
        let wake = (self.shared.wake)(&event);
        let mut queue = self.shared.lock();
        queue.events.push_back(event);
        queue.note(wake);
        if queue.wake_at > 0 && queue.has(queue.wake_at) {
            queue.wake_at = 0;
            self.shared.arrived.notify_one();
        }
    }
}

/// The one queue a process's subscribers feed.
pub struct Mailbox<E> {
    shared: Arc<Shared<E>>,
    parent: u32,
    stats: std::cell::Cell<MailStats>,
    /// The events taken off the queue, handled outside its lock (kept for its capacity).
    taken: std::cell::RefCell<VecDeque<E>>,
}

impl<E> Mailbox<E> {
    /// A mailbox whose waits end when process `parent` (the launcher) is no longer the
    /// parent; every event wakes a blocked wait.
    pub fn new(parent: u32) -> Mailbox<E> {
        Mailbox::counting(parent, |_| Wake::AtOnce)
    }

    /// A mailbox whose waits may ask to be woken only once several events are in
    /// ([`Step::WaitFor`]); `wake` says how each event wakes ([`Wake`]).
    pub fn counting(parent: u32, wake: fn(&E) -> Wake) -> Mailbox<E> {
        Mailbox {
            shared: Arc::new(Shared {
                state: Mutex::new(Queue {
                    events: VecDeque::new(),
                    counted: 0,
                    urgent: false,
                    wake_at: 0,
                }),
                arrived: Condvar::new(),
                wake,
            }),
            parent,
            stats: Default::default(),
            taken: Default::default(),
        }
    }

    /// What the waits did so far.
    pub fn stats(&self) -> MailStats {
        self.stats.get()
    }

    /// A sender for a subscriber's callback.
    pub fn sender(&self) -> MailSender<E> {
        MailSender {
            shared: self.shared.clone(),
        }
    }

    /// Hand every event that arrives to `handle` (as `Some`) until `handle(None)` (asked
    /// first, then after every batch of events) says [`Step::Ready`], `until` passes, `stop()`
    /// is true, or an answer is [`Step::Interrupt`] (end early, e.g. a peer vanished).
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
        let mut taken = self.taken.borrow_mut();
        loop {
            // Everything already here first, handled outside the lock.
            {
                let mut queue = self.shared.lock();
                std::mem::swap(&mut queue.events, &mut *taken);
                queue.counted = 0;
                queue.urgent = false;
            }
            while let Some(event) = taken.pop_front() {
                if handle(Some(event)) == Step::Interrupt {
                    // What is left goes back, first in line, for the next wait.
                    let mut queue = self.shared.lock();
                    while let Some(rest) = taken.pop_back() {
                        queue.note((self.shared.wake)(&rest));
                        queue.events.push_front(rest);
                    }
                    return MailWait::Interrupted;
                }
            }
            let needed = match handle(None) {
                Step::Ready => {
                    if !blocked {
                        stats.ready_at_once += 1;
                    }
                    return MailWait::Ready;
                }
                Step::Interrupt => return MailWait::Interrupted,
                Step::Wait => 1,
                Step::WaitFor(n) => n.max(1),
            };
            if woken {
                stats.woken_in_vain += 1;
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
            let mut queue = self.shared.lock();
            if queue.has(needed) {
                // Came while the handler ran: looked at at once, not a wake-up.
                woken = false;
                continue;
            }
            blocked = true;
            stats.blocked += 1;
            queue.wake_at = needed;
            let (mut queue, _) = self
                .shared
                .arrived
                .wait_timeout_while(queue, (until - now).min(SIGNAL_CHECK), |q| q.wake_at > 0)
                .unwrap_or_else(|p| p.into_inner());
            woken = queue.wake_at == 0;
            queue.wake_at = 0;
            if woken {
                stats.woken += 1;
            } else {
                stats.polled += 1;
            }
        }
    }
}

/// What a wait's handler says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Go on waiting: wake for the next event that is not [`Wake::Quiet`].
    Wait,
    /// Go on waiting until this many more counted events are in (or one that wakes at once):
    /// the messages the wait still needs, which it knows are on their way.
    WaitFor(usize),
    /// (To `None`) what the wait is for has come.
    Ready,
    /// End the wait now.
    Interrupt,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc::channel;

    /// The wake-up accounting: a wait that finds its message already there does not block; one
    /// that needs two messages, sent from another thread, blocks and is woken once in vain; a
    /// wait for nothing ends on its deadline.
    #[test]
    fn waits_count_their_blocks_and_wake_ups() {
        let mailbox: Mailbox<u32> = Mailbox::new(std::os::unix::process::parent_id());
        let tx = mailbox.sender();
        tx.send(1);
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
            tx.send(2);
            took_rx.recv().expect("the wait took the first");
            tx.send(3);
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
        // Woken for 3, and for 2 too if it came after the wait blocked (then in vain) — or
        // only for 2, in vain, when 3 came before the wait blocked again.
        assert!((1..=2).contains(&s.woken), "{s:?}");
        assert!(
            s.woken_in_vain == s.woken - 1 || (s.woken, s.woken_in_vain) == (1, 1),
            "{s:?}"
        );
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

    /// Events of the counting test: counted, quiet, or waking at once.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Ev {
        Input(u32),
        Aside,
        Gone,
    }

    fn wake_of(e: &Ev) -> Wake {
        match e {
            Ev::Input(_) => Wake::Counted,
            Ev::Aside => Wake::Quiet,
            Ev::Gone => Wake::AtOnce,
        }
    }

    /// A wait for what `got` lacks: ready with `n` inputs, asking for the rest by count.
    fn want_inputs(n: usize, got: &mut Vec<Ev>, e: Option<Ev>) -> Step {
        match e {
            Some(e) => {
                got.push(e);
                Step::Wait
            }
            None if got.contains(&Ev::Gone) => Step::Interrupt,
            None => {
                let inputs = got.iter().filter(|e| matches!(e, Ev::Input(_))).count();
                if inputs >= n {
                    Step::Ready
                } else {
                    Step::WaitFor(n - inputs)
                }
            }
        }
    }

    /// Send `events` from another thread, each while the wait is blocked (so that each could
    /// wake it); the outcome, what it was handed and the stats of one wait for three inputs.
    fn wait_for_three(events: Vec<Ev>) -> (MailWait, Vec<Ev>, MailStats) {
        let mailbox: Mailbox<Ev> = Mailbox::counting(std::os::unix::process::parent_id(), wake_of);
        let tx = mailbox.sender();
        let shared = mailbox.shared.clone();
        let sender = std::thread::spawn(move || {
            for e in events {
                // Until the wait is blocked on the queue (a deadline: the test fails, not hangs).
                let limit = Instant::now() + Duration::from_secs(30);
                while shared.lock().wake_at == 0 {
                    assert!(Instant::now() < limit, "the wait never blocked");
                    std::thread::yield_now();
                }
                tx.send(e);
            }
        });
        let mut got = Vec::new();
        let far = Instant::now() + Duration::from_secs(30);
        let outcome = mailbox.wait(far, &mut |e| want_inputs(3, &mut got, e), &|| false);
        sender.join().expect("sender");
        (outcome, got, mailbox.stats())
    }

    /// A wait that counts is woken once for three inputs sent one at a time; a quiet event
    /// wakes nobody and is handed over with them; an event that wakes at once does so.
    #[test]
    fn a_counting_wait_is_woken_once_for_its_inputs_and_at_once_when_it_must() {
        // Each input is sent while the wait is blocked for three: one wake-up, none in vain.
        let (outcome, got, s) = wait_for_three(vec![Ev::Input(1), Ev::Input(2), Ev::Input(3)]);
        assert_eq!(outcome, MailWait::Ready);
        assert_eq!(got, [Ev::Input(1), Ev::Input(2), Ev::Input(3)]);
        assert_eq!(
            (s.blocked, s.woken, s.woken_in_vain, s.polled),
            (1, 1, 0, 0),
            "{s:?}"
        );

        // A quiet event among them does not wake the wait, and is not lost.
        let (outcome, got, s) =
            wait_for_three(vec![Ev::Input(1), Ev::Aside, Ev::Input(2), Ev::Input(3)]);
        assert_eq!(outcome, MailWait::Ready);
        assert_eq!(got, [Ev::Input(1), Ev::Aside, Ev::Input(2), Ev::Input(3)]);
        assert_eq!((s.woken, s.woken_in_vain), (1, 0), "{s:?}");

        // One that wakes at once ends the wait before its inputs are in.
        let (outcome, got, s) = wait_for_three(vec![Ev::Input(1), Ev::Gone]);
        assert_eq!(outcome, MailWait::Interrupted);
        assert_eq!(got, [Ev::Input(1), Ev::Gone]);
        assert_eq!((s.woken, s.polled), (1, 0), "{s:?}");
    }
}
