//! A wake-up sent at the very start of a run must wake its receiver, for both kinds a run can
//! use ([`WakeKind`]): two real processes over iceoryx2 shared memory. With iceoryx2's events
//! the notifier is created before the listener exists (as when an agent starts before the
//! world) and the first notification sent the moment the listener is there; with the doorbell
//! the sender publishes and rings the moment it starts, while the receiver is about to wait.
//! The wait must end on that wake-up, never on the poll: if it is lost, the wait still ends
//! (the poll or the rescue look finds the sample) but `advanced_by_poll` says so and the test
//! fails. The poll and rescue rules are tested for both kinds too.
//!
//! The child is this test binary itself, run again with `PEGSIM_WAKE_CHILD` set.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use std::cell::Cell;

use pegsim_transport::{
    ear, listener, notifier, open_node, publisher, subscriber, waker, with_ear, Domain, Ear,
    IpcNode, Receiver, Sender, TransportError, WaitOutcome, WaitStrategy, WakeKind, Waker,
    DOMAIN_ENV, EVENT_DATA, EVENT_GAME_OVER,
};

const CHILD: &str = "PEGSIM_WAKE_CHILD";
/// The receiver's role (a doorbell is one role's of a run).
const ROLE: &str = "world";
const ROUNDS: usize = 20;

fn names(run: &str) -> (String, String) {
    (
        format!("pegsim/{run}/data"),
        pegsim_interfaces::names::wake(run, ROLE),
    )
}

/// The child (in the domain the parent gave it, as its process domain). Over events: create
/// the notifier and the publisher, say so, wait (with a deadline) until the listener exists,
/// then publish one sample and notify once. With a doorbell: publish and ring at once. Then
/// stay until the parent closes stdin (a sample lives in its publisher's memory).
fn child(run: &str) {
    let (data, wake) = names(run);
    let node = open_node(run, "notifier").expect("node");
    let tx = publisher::<u64>(&node, &data).expect("publisher");
    if run.starts_with("bell") {
        // The receiver's subscriber and doorbell are there already: publish and ring at once.
        let bell = waker(&node, run, ROLE, WakeKind::Bell).expect("doorbell");
        tx.send(42).expect("send");
        bell.wake(EVENT_DATA).expect("ring");
        return until_stdin_closes();
    }
    let waker = notifier(&node, &wake).expect("notifier");
    // Straight to the pipe: `println!` would be held by the test harness's output capture.
    let mut out = std::io::stdout().lock();
    out.write_all(b"ready\n")
        .and_then(|()| out.flush())
        .expect("say ready");
    drop(out);
    let until = Instant::now() + Duration::from_secs(10);
    while waker.listeners() == 0 {
        assert!(Instant::now() < until, "the listener never came");
        std::thread::yield_now();
    }
    tx.send(42).expect("send");
    waker.wake(EVENT_DATA).expect("wake");
    until_stdin_closes();
}

/// Block until the parent closes this process's stdin (or dies).
fn until_stdin_closes() {
    let _ = std::io::copy(&mut std::io::stdin().lock(), &mut std::io::sink());
}

#[test]
fn a_notification_sent_at_the_start_of_a_run_wakes_its_listener() {
    start_of_run_rounds(
        "a_notification_sent_at_the_start_of_a_run_wakes_its_listener",
        WakeKind::Event,
    );
}

#[test]
fn a_ring_sent_at_the_start_of_a_run_wakes_its_waiter() {
    start_of_run_rounds(
        "a_ring_sent_at_the_start_of_a_run_wakes_its_waiter",
        WakeKind::Bell,
    );
}

/// [`ROUNDS`] runs of one child each: the first wake-up of a run, of `kind`, must end the
/// receiver's wait (the test named `test`, which is also the child's entry).
fn start_of_run_rounds(test: &str, kind: WakeKind) {
    if let Ok(run) = std::env::var(CHILD) {
        child(&run);
        return;
    }
    // The test's own domain, the child's through the environment.
    let domain = Domain::scratch("wakeups");
    for round in 0..ROUNDS {
        let run = format!("{kind}{}x{round}", std::process::id());
        let (data, wake) = names(&run);
        let spawn = || {
            Command::new(std::env::current_exe().expect("test binary"))
                .args(["--exact", test, "--test-threads=1"])
                .env(CHILD, &run)
                .env(DOMAIN_ENV, domain.prefix())
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .spawn()
                .expect("child")
        };
        let node = domain.open_node(&run, "listener").expect("node");
        let rx;
        let ear = match kind {
            WakeKind::Event => {
                // The notifier exists once the child says so; only then does the listener
                // appear.
                let mut kid = spawn();
                let mut line = String::new();
                let mut out = BufReader::new(kid.stdout.take().expect("stdout"));
                // The harness prints "test NAME ... " without a newline before the child's line.
                while !line.trim_end().ends_with("ready") {
                    line.clear();
                    assert!(
                        out.read_line(&mut line).expect("read") > 0,
                        "child ended early"
                    );
                }
                rx = subscriber::<u64>(&node, &data).expect("subscriber");
                let ear = Ear::Event(Box::new(listener(&node, &wake).expect("listener")));
                (ear, kid, Some(out))
            }
            WakeKind::Bell => {
                // The subscriber and the doorbell first; the child rings as soon as it runs.
                rx = subscriber::<u64>(&node, &data).expect("subscriber");
                let ear = ear(&node, &run, ROLE, kind).expect("doorbell");
                (ear, spawn(), None)
            }
        };
        // The child's stdout stays open until it has ended (its harness writes to it).
        let (ear, mut kid, _out) = ear;
        let (outcome, stats, got) = with_ear(&ear, WaitStrategy::Block, |waiter| {
            let mut got = None;
            let outcome = waiter
                .wait_until(Instant::now() + Duration::from_secs(10), &mut || {
                    rx.drain(|v| got = Some(v))?;
                    Ok(got.is_some())
                })
                .expect("wait");
            (outcome, waiter.stats(), got)
        })
        .expect("waitset");
        drop(kid.stdin.take());
        assert!(kid.wait().expect("child exit").success(), "round {round}");
        assert_eq!(outcome, WaitOutcome::Ready, "round {round}");
        assert_eq!(got, Some(42), "round {round}");
        assert_eq!(
            stats.advanced_by_poll, 0,
            "round {round}: the first wake-up was lost; the wait moved on by polling: {stats:?}"
        );
        domain.remove_run_bells(&run);
    }
}

/// Both sides of one wake-up pair in this process, each on its own node: the listener's
/// subscriber and listener, the sender's publisher and notifier.
struct Pair {
    rx: Receiver<u64>,
    ear: Ear,
    tx: Sender<u64>,
    waker: Waker,
    run: String,
    _nodes: (IpcNode, IpcNode),
}

impl Pair {
    fn new(run: &str, kind: WakeKind) -> Pair {
        let (data, _) = names(run);
        let node = open_node(run, "listener").expect("node");
        let sender = open_node(run, "sender").expect("node");
        Pair {
            rx: subscriber::<u64>(&node, &data).expect("subscriber"),
            ear: ear(&node, run, ROLE, kind).expect("ear"),
            tx: publisher::<u64>(&sender, &data).expect("publisher"),
            waker: waker(&sender, run, ROLE, kind).expect("waker"),
            run: run.to_string(),
            _nodes: (node, sender),
        }
    }

    /// `ready()` for a wait whose sample comes without its notification: the wait's first
    /// look (before it blocks) finds nothing and publishes `value`, unnotified, while the wait
    /// goes on to block and poll; later looks take it into `got`. `looks` counts the looks.
    fn publish_unnotified_on_first_look<'a>(
        &'a self,
        value: u64,
        got: &'a mut Option<u64>,
        looks: &'a Cell<u32>,
    ) -> impl FnMut() -> Result<bool, TransportError> + 'a {
        move || {
            looks.set(looks.get() + 1);
            if looks.get() == 1 {
                self.tx.send(value)?;
                return Ok(false);
            }
            self.rx.drain(|v| *got = Some(v))?;
            Ok(got.is_some())
        }
    }
}

impl Drop for Pair {
    fn drop(&mut self) {
        pegsim_transport::remove_run_bells(&self.run);
    }
}

/// The poll never moves a wait on by itself: a sample published without its notification
/// (a sender killed between the two) is not taken on a poll timeout, so the wait runs into
/// its deadline — where a missing process belongs — instead of hiding the missing wake-up
/// behind the 2 ms poll. The same sample with its notification is taken at once. (The
/// deadline is well inside `RESCUE`, after which a wait looks anyway: the next test.)
#[test]
fn a_sample_without_its_notification_does_not_end_a_wait_on_the_poll() {
    for kind in [WakeKind::Event, WakeKind::Bell] {
        without_its_notification(kind);
    }
}

fn without_its_notification(kind: WakeKind) {
    let pair = Pair::new(&format!("nopoll{kind}{}", std::process::id()), kind);
    with_ear(&pair.ear, WaitStrategy::Block, |waiter| {
        let looks = Cell::new(0u32);
        let mut late = None;
        let deadline = Instant::now() + Duration::from_millis(40);
        let outcome = waiter
            .wait_until(
                deadline,
                &mut pair.publish_unnotified_on_first_look(8, &mut late, &looks),
            )
            .expect("wait");
        let stats = waiter.stats();
        assert_eq!(
            outcome,
            WaitOutcome::TimedOut,
            "{kind}: the wait moved on without a notification: {stats:?}"
        );
        assert_eq!(
            looks.get(),
            1,
            "{kind}: the data was looked at on a poll: {stats:?}"
        );
        assert!(stats.polled >= 2, "the wait did not poll: {stats:?}");
        // With its notification the sample ends the next wait at once.
        pair.waker.wake(EVENT_DATA).expect("wake");
        let outcome = waiter
            .wait_until(Instant::now() + Duration::from_secs(5), &mut || {
                pair.rx.drain(|v| late = Some(v))?;
                Ok(late.is_some())
            })
            .expect("wait");
        assert_eq!(outcome, WaitOutcome::Ready);
        assert_eq!(late, Some(8));
        assert_eq!(waiter.stats().advanced_by_poll, 0, "{:?}", waiter.stats());
    })
    .expect("waitset");
}

/// A notification that comes while the wait looks (before it blocks) is looked at at once, but
/// it is not a wake-up: nothing slept. The counters say `pending_before_block`, and neither a
/// wake-up nor one in vain (the bench page's "in vain" columns count sleeps that were woken
/// for nothing).
#[test]
fn a_notification_found_before_blocking_is_not_counted_as_a_wake_up() {
    for kind in [WakeKind::Event, WakeKind::Bell] {
        let pair = Pair::new(&format!("pending{kind}{}", std::process::id()), kind);
        with_ear(&pair.ear, WaitStrategy::Block, |waiter| {
            let looks = Cell::new(0u32);
            let outcome = waiter
                .wait_until(Instant::now() + Duration::from_millis(30), &mut || {
                    looks.set(looks.get() + 1);
                    if looks.get() == 1 {
                        // During the first look: a notification with nothing new behind it.
                        pair.waker.wake(EVENT_DATA)?;
                    }
                    Ok(false)
                })
                .expect("wait");
            let stats = waiter.stats();
            assert_eq!(outcome, WaitOutcome::TimedOut, "{kind}: {stats:?}");
            assert_eq!(looks.get(), 2, "{kind}: looked again at once: {stats:?}");
            assert_eq!(stats.pending_before_block, 1, "{kind}: {stats:?}");
            assert_eq!(
                (stats.woken, stats.woken_in_vain),
                (0, 0),
                "{kind}: counted as a wake-up: {stats:?}"
            );
        })
        .expect("waitset");
    }
}

/// A notification that never comes (a restarted peer's first ones can be lost) must not hold
/// a game for good: after `RESCUE` without any notification the wait looks at its data, and
/// says so in its counters.
#[test]
fn a_sample_whose_notification_never_comes_is_taken_by_the_rescue_look() {
    for kind in [WakeKind::Event, WakeKind::Bell] {
        never_notified(kind);
    }
}

fn never_notified(kind: WakeKind) {
    let pair = Pair::new(&format!("rescue{kind}{}", std::process::id()), kind);
    with_ear(&pair.ear, WaitStrategy::Block, |waiter| {
        let looks = Cell::new(0u32);
        let mut got = None;
        let started = Instant::now();
        let outcome = waiter
            .wait_until(
                Instant::now() + Duration::from_secs(5),
                &mut pair.publish_unnotified_on_first_look(9, &mut got, &looks),
            )
            .expect("wait");
        let stats = waiter.stats();
        assert_eq!(outcome, WaitOutcome::Ready, "{stats:?}");
        assert_eq!(got, Some(9));
        assert!(
            started.elapsed() >= pegsim_transport::RESCUE,
            "{kind}: taken before the rescue time: {stats:?}"
        );
        assert_eq!(stats.rescued, 1, "{stats:?}");
        assert_eq!(stats.advanced_by_poll, 1, "{stats:?}");
    })
    .expect("waitset");
}

/// A game-over mark left on a doorbell for a process that is gone (the world ended on a fault
/// and the coordinator is restarted) does not end its successor's waits, as iceoryx2's event
/// would not (it tells only the listener that exists when it is sent); one rung while the
/// successor waits does, at once.
#[test]
fn a_game_over_left_for_a_dead_process_does_not_end_its_successor() {
    let run = format!("over{}", std::process::id());
    let node = open_node(&run, "listener").expect("node");
    let world = waker(&node, &run, "coordinator", WakeKind::Bell).expect("waker");
    world.wake(EVENT_GAME_OVER).expect("ring");
    let ear = ear(&node, &run, "coordinator", WakeKind::Bell).expect("ear");
    with_ear(&ear, WaitStrategy::Block, |waiter| {
        waiter.end_on_game_over();
        let outcome = waiter
            .wait_until(Instant::now() + Duration::from_millis(30), &mut || {
                Ok(false)
            })
            .expect("wait");
        assert_eq!(outcome, WaitOutcome::TimedOut, "{:?}", waiter.stats());
        assert!(!waiter.game_over());
        world.wake(EVENT_GAME_OVER).expect("ring");
        let outcome = waiter
            .wait_until(Instant::now() + Duration::from_secs(5), &mut || Ok(false))
            .expect("wait");
        assert_eq!(outcome, WaitOutcome::GameOver, "{:?}", waiter.stats());
    })
    .expect("waiter");
    drop((ear, world));
    assert!(
        !pegsim_transport::Domain::of_process()
            .expect("domain")
            .bells_path(&run)
            .exists(),
        "the last holder left the doorbell file"
    );
}
