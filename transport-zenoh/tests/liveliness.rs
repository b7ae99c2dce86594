//! Liveliness across processes: a peer's token is seen appearing, and after a SIGKILL seen
//! disappearing, within a generous deadline (the time it took is printed; the benchmark is
//! where timing is judged).

mod support;

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::AgentId;
use pegsim_zenoh::{AliveWatcher, Presence};
use support::{args, listening_session, run_id, Proc};

#[test]
fn a_sigkilled_peer_is_seen_gone_through_its_liveliness_token() {
    let run = run_id("live");
    let (endpoint, session) = listening_session();
    let watcher = AliveWatcher::watch(&session, &run).expect("watcher");
    let role = ProcessRole::Agent(AgentId::Pursuer(2));
    let mut peer = Proc::peer(
        "pursuer2",
        &args(
            "alive",
            &run,
            &["--zenoh-connect", &endpoint],
            &["--role", "pursuer2"],
        ),
    );
    let appeared = watcher
        .wait_for(
            role,
            Presence::Appeared,
            Instant::now() + Duration::from_secs(30),
        )
        .expect("watch");
    assert!(appeared, "pursuer2's token never appeared");
    let killed = Instant::now();
    peer.kill();
    let gone = watcher
        .wait_for(
            role,
            Presence::Disappeared,
            killed + Duration::from_secs(10),
        )
        .expect("watch");
    let took = killed.elapsed();
    assert!(gone, "pursuer2 still alive {took:?} after SIGKILL");
    println!(
        "liveliness: SIGKILLed peer seen gone after {:.2} ms (tcp loopback)",
        took.as_secs_f64() * 1e3
    );
}

#[test]
fn a_peer_that_ends_is_seen_gone_and_other_runs_are_not_seen() {
    let run = run_id("end");
    let other = run_id("other");
    let (endpoint, session) = listening_session();
    let watcher = AliveWatcher::watch(&session, &run).expect("watcher");
    let until = Instant::now() + Duration::from_secs(30);
    // A process of another run on the same Zenoh network, seen live by a watcher of its run
    // before this run's process starts: this run's watcher must never report it.
    let stranger_watch = AliveWatcher::watch(&session, &other).expect("watcher");
    let _stranger = Proc::peer(
        "other run",
        &args(
            "alive",
            &other,
            &["--zenoh-connect", &endpoint],
            &["--role", "world"],
        ),
    );
    assert!(stranger_watch
        .wait_for(ProcessRole::World, Presence::Appeared, until)
        .expect("watch"));
    let mut peer = Proc::peer(
        "evader",
        &args(
            "alive",
            &run,
            &["--zenoh-connect", &endpoint],
            &["--role", "evader"],
        ),
    );
    let evader = ProcessRole::Agent(AgentId::Evader);
    let first = watcher
        .next_change(until)
        .expect("watch")
        .expect("a change");
    assert_eq!((first.role, first.presence), (evader, Presence::Appeared));
    peer.close_stdin(); // it undeclares its token and exits 0
    let (status, last) = peer.finish(Duration::from_secs(20));
    assert!(status.success(), "{last}");
    let next = watcher
        .next_change(until)
        .expect("watch")
        .expect("a change");
    assert_eq!((next.role, next.presence), (evader, Presence::Disappeared));
}
