//! A message sent with others attached (`Publisher::put_attached`, how a pursuer's command
//! carries its team message and the team state it decided on, a `Pair`) arrives with them in
//! the one sample, the second part left out or not; an attachment of another size is refused,
//! not read, while the message it came with is read; a sample without one is read as before.
//! Two sessions of the test process over TCP on 127.0.0.1.

mod support;

use std::sync::mpsc::channel;
use std::time::Duration;

use pegsim_interfaces::{AgentId, TeamMessage, TeamState, WheelCommand};
use pegsim_zenoh::wire::Refusal;
use pegsim_zenoh::{keys, subscribe_attached, Message, Pair, Publisher, ZenohArgs};
use zenoh::Wait;

use support::{listening_session, run_id};

#[test]
fn an_attached_message_comes_with_its_sample_and_one_of_another_size_is_refused() {
    let run = run_id("attach");
    let (endpoint, world) = listening_session();
    let topic = keys::command(&run, AgentId::Pursuer(2)).expect("key");
    let (tx, rx) = channel();
    let _subscriber = subscribe_attached::<WheelCommand, Pair<TeamMessage, TeamState>>(
        &world,
        &topic,
        move |cmd, team| {
            let _ = tx.send((cmd, team));
        },
    )
    .expect("subscriber");

    let pursuer = ZenohArgs::connecting(&endpoint)
        .expect("endpoint")
        .open()
        .expect("session");
    let commands = Publisher::declare(&pursuer, &topic).expect("publisher");
    let cmd = WheelCommand {
        agent: 2,
        tick: 41,
        ..WheelCommand::default()
    };
    let team = TeamMessage {
        from: 2,
        tick: 41,
        ..TeamMessage::default()
    };
    let state = TeamState {
        tick: 40,
        valid: 1,
        ..TeamState::default()
    };
    // Until the subscription has reached the pursuer's session (a put before it reaches nobody).
    let first = (0..200)
        .find_map(|_| {
            commands
                .put_attached(&cmd, &Pair(team, Some(state)))
                .expect("put");
            rx.recv_timeout(Duration::from_millis(100)).ok()
        })
        .expect("no sample within 20 s");
    assert_eq!(first.0.expect("command read"), cmd);
    assert_eq!(
        first.1.expect("an attachment").expect("read"),
        Pair(team, Some(state))
    );

    // The message alone; an attachment one byte short of a message; a command without one.
    commands
        .put_attached(&cmd, &Pair(team, None::<TeamState>))
        .expect("put");
    let mut short = team.to_wire();
    short.pop();
    pursuer
        .put(topic.key(), cmd.to_wire())
        .attachment(short)
        .wait()
        .expect("put");
    commands.put(&cmd).expect("put");
    // What the first loop put more than once comes first; then the three, in order.
    let mut later = std::iter::from_fn(|| rx.recv_timeout(Duration::from_secs(20)).ok())
        .skip_while(|(_, t)| matches!(t, Some(Ok(Pair(_, Some(_))))));
    let (alone_cmd, alone) = later.next().expect("the message alone");
    assert_eq!(alone_cmd.expect("command read"), cmd);
    assert_eq!(
        alone.expect("an attachment").expect("read"),
        Pair(team, None)
    );
    let (short_cmd, short_team) = later.next().expect("the short attachment's sample");
    assert_eq!(short_cmd.expect("command read"), cmd);
    let refused = short_team.expect("an attachment").expect_err("refused");
    assert_eq!(refused.why, Refusal::Size);
    assert_eq!(
        (refused.size, refused.expected_size),
        (TeamMessage::SIZE - 1, TeamMessage::SIZE)
    );
    let (plain_cmd, plain_team) = later.next().expect("the plain sample");
    assert_eq!(plain_cmd.expect("command read"), cmd);
    assert!(plain_team.is_none(), "{plain_team:?}");
}
