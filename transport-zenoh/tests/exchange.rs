//! Two real processes play the lockstep exchange (observation k out, wheel command k back)
//! over Zenoh on TCP 127.0.0.1, one listening and one connecting.

mod support;

use std::time::Duration;

use support::{args, field, free_port, run_id, Proc};

const TICKS: u64 = 200;

#[test]
fn commands_and_observations_cross_tcp_between_two_processes() {
    let run = run_id("x");
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    // The connecting side starts first: it must find the listener once that comes up.
    let mut agent = Proc::peer(
        "agent",
        &args(
            "agent",
            &run,
            &["--zenoh-connect", &endpoint],
            &["--agent", "2"],
        ),
    );
    let ticks = TICKS.to_string();
    let mut world = Proc::peer(
        "world",
        &args(
            "world",
            &run,
            &["--zenoh-listen", &endpoint],
            &["--agent", "2", "--ticks", &ticks],
        ),
    );
    let (status, summary) = world.finish(Duration::from_secs(60));
    assert!(status.success(), "world failed: {summary}");
    assert_eq!(field(&summary, "ticks"), Some(TICKS), "{summary}");
    // The agent's memory block went round the loop every tick: each command carried the
    // counter the world echoed back, plus one.
    assert_eq!(field(&summary, "counter"), Some(TICKS), "{summary}");
    let (status, last) = agent.finish(Duration::from_secs(20));
    assert!(status.success(), "agent failed: {last}");
    assert_eq!(last, format!("game over after {TICKS} commands"));
    println!("zenoh tcp loopback, {TICKS} ticks: {summary}");
}
