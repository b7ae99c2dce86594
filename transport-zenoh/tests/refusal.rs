//! A command of another protocol version or size, sent by a real process over TCP, is refused
//! by the receiving subscriber with the typed error (naming message, size and version), and the
//! subscriber goes on receiving good messages.

mod support;

use std::time::{Duration, Instant};

use pegsim_interfaces::{AgentId, WheelCommand, HELLO_TICK, PROTOCOL_VERSION};
use pegsim_zenoh::wire::Refusal;
use pegsim_zenoh::{keys, Subscriber, ZenohError};
use support::{args, listening_session, run_id, Proc};

fn refused(corrupt: &str) -> (pegsim_zenoh::RefusedMessage, WheelCommand) {
    let run = run_id(corrupt);
    let (endpoint, session) = listening_session();
    let topic = keys::command(&run, AgentId::Pursuer(1)).expect("key");
    let commands = Subscriber::<WheelCommand>::declare(&session, &topic).expect("subscriber");
    let _sender = Proc::peer(
        "corrupt agent",
        &args(
            "agent",
            &run,
            &["--zenoh-connect", &endpoint],
            &["--agent", "1", "--corrupt", corrupt],
        ),
    );
    let until = Instant::now() + Duration::from_secs(30);
    let mut refusal = None;
    loop {
        match commands.recv_deadline(until) {
            Err(ZenohError::Refused(r)) => refusal = Some(r),
            Ok(Some(cmd)) if refusal.is_some() => {
                return (refusal.expect("seen"), cmd);
            }
            Ok(Some(_)) => {} // a good hello before the first bad one arrived
            Ok(None) => panic!("no refused and good command pair within 30 s ({refusal:?})"),
            Err(e) => panic!("unexpected error: {e}"),
        }
    }
}

#[test]
fn a_command_of_another_version_is_refused_and_the_next_good_one_read() {
    let (r, good) = refused("version");
    assert_eq!(r.why, Refusal::Version);
    assert_eq!(r.message, "pegsim::WheelCommand");
    assert_eq!((r.size, r.version), (1096, Some(PROTOCOL_VERSION + 1)));
    let text = r.to_string();
    assert!(
        text.contains("/cmd/p1") && text.contains("version 4"),
        "{text}"
    );
    assert_eq!((good.tick, good.agent), (HELLO_TICK, 1));
}

#[test]
fn a_command_of_another_size_is_refused_and_the_next_good_one_read() {
    let (r, good) = refused("size");
    assert_eq!(r.why, Refusal::Size);
    assert_eq!((r.size, r.expected_size), (1088, 1096));
    assert_eq!(r.version, Some(PROTOCOL_VERSION));
    assert!(r.to_string().contains("1088 bytes"), "{r}");
    assert_eq!((good.tick, good.agent), (HELLO_TICK, 1));
}
