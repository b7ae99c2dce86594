//! A notification sent at the very start of a run must wake its listener: two real processes
//! over iceoryx2, the notifier created before the listener exists (as when an agent starts
//! before the world), and the first notification sent the moment the listener is there. The
//! listener's wait must end on that notification, never on the poll: if it is lost, the wait
//! still ends (the poll finds the sample) but `advanced_by_poll` says so and the test fails.
//!
//! The child is this test binary itself, run again with `PEGSIM_WAKE_CHILD` set.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use std::cell::Cell;

use iceoryx2::port::listener::Listener;
use pegsim_transport::{
    listener, notifier, open_node, publisher, subscriber, with_waiter, Domain, IpcNode, Receiver,
    Sender, Svc, TransportError, WaitOutcome, WaitStrategy, Waker, DOMAIN_ENV, EVENT_DATA,
};

const CHILD: &str = "PEGSIM_WAKE_CHILD";
const ROUNDS: usize = 20;

fn names(run: &str) -> (String, String) {
    (
        format!("pegsim/{run}/data"),
        format!("pegsim/{run}/wake/test"),
    )
}

/// The child (in the domain the parent gave it, as its process domain): create the notifier and the publisher, say so, wait (with a deadline) until
/// the listener exists, then publish one sample and notify once.
fn child(run: &str) {
    let (data, wake) = names(run);
    let node = open_node(run, "notifier").expect("node");
    let tx = publisher::<u64>(&node, &data).expect("publisher");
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
}

#[test]
fn a_notification_sent_at_the_start_of_a_run_wakes_its_listener() {
    if let Ok(run) = std::env::var(CHILD) {
        child(&run);
        return;
    }
    // The test's own domain, the child's through the environment.
    let domain = Domain::scratch("wakeups");
    for round in 0..ROUNDS {
        let run = format!("wake{}x{round}", std::process::id());
        let (data, wake) = names(&run);
        let mut kid = Command::new(std::env::current_exe().expect("test binary"))
            .args([
                "--exact",
                "a_notification_sent_at_the_start_of_a_run_wakes_its_listener",
                "--test-threads=1",
            ])
            .env(CHILD, &run)
            .env(DOMAIN_ENV, domain.prefix())
            .stdout(Stdio::piped())
            .spawn()
            .expect("child");
        // The notifier exists once the child says so; only then does the listener appear.
        let mut line = String::new();
        let mut out = BufReader::new(kid.stdout.take().expect("stdout"));
        // The harness prints "test NAME ... " without a newline before the child's own line.
        while !line.trim_end().ends_with("ready") {
            line.clear();
            assert!(
                out.read_line(&mut line).expect("read") > 0,
                "child ended early"
            );
        }
        let node = domain.open_node(&run, "listener").expect("node");
        let rx = subscriber::<u64>(&node, &data).expect("subscriber");
        let ear = listener(&node, &wake).expect("listener");
        let (outcome, stats, got) = with_waiter(&ear, WaitStrategy::Block, |waiter| {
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
        assert!(kid.wait().expect("child exit").success(), "round {round}");
        assert_eq!(outcome, WaitOutcome::Ready, "round {round}");
        assert_eq!(got, Some(42), "round {round}");
        assert_eq!(
            stats.advanced_by_poll, 0,
            "round {round}: the first notification was lost; the wait moved on by polling: {stats:?}"
        );
    }
}

/// Both sides of one wake-up pair in this process, each on its own node: the listener's
/// subscriber and listener, the sender's publisher and notifier.
struct Pair {
    rx: Receiver<u64>,
    ear: Listener<Svc>,
    tx: Sender<u64>,
    waker: Waker,
    _nodes: (IpcNode, IpcNode),
}

impl Pair {
    fn new(run: &str) -> Pair {
        let (data, wake) = names(run);
        let node = open_node(run, "listener").expect("node");
        let sender = open_node(run, "sender").expect("node");
        Pair {
            rx: subscriber::<u64>(&node, &data).expect("subscriber"),
            ear: listener(&node, &wake).expect("listener"),
            tx: publisher::<u64>(&sender, &data).expect("publisher"),
            waker: notifier(&sender, &wake).expect("notifier"),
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

/// The poll never moves a wait on by itself: a sample published without its notification
/// (a sender killed between the two) is not taken on a poll timeout, so the wait runs into
/// its deadline — where a missing process belongs — instead of hiding the missing wake-up
/// behind the 2 ms poll. The same sample with its notification is taken at once. (The
/// deadline is well inside `RESCUE`, after which a wait looks anyway: the next test.)
#[test]
fn a_sample_without_its_notification_does_not_end_a_wait_on_the_poll() {
    let pair = Pair::new(&format!("nopoll{}", std::process::id()));
    with_waiter(&pair.ear, WaitStrategy::Block, |waiter| {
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
            "the wait moved on without a notification: {stats:?}"
        );
        assert_eq!(
            looks.get(),
            1,
            "the data was looked at on a poll: {stats:?}"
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

/// A notification that never comes (a restarted peer's first ones can be lost) must not hold
/// a game for good: after `RESCUE` without any notification the wait looks at its data, and
/// says so in its counters.
#[test]
fn a_sample_whose_notification_never_comes_is_taken_by_the_rescue_look() {
    let pair = Pair::new(&format!("rescue{}", std::process::id()));
    with_waiter(&pair.ear, WaitStrategy::Block, |waiter| {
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
            "taken before the rescue time: {stats:?}"
        );
        assert_eq!(stats.rescued, 1, "{stats:?}");
        assert_eq!(stats.advanced_by_poll, 1, "{stats:?}");
    })
    .expect("waitset");
}
