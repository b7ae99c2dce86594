//! The coordinator's relay over a transport: a thin driver of the protocol's
//! [`RelayMachine`] (`pegsim-protocol`), which holds every rule — when a tick is whole, when
//! one is given up, the hellos, the replies to a restarted pursuer, a restarted coordinator's
//! first tick. The driver waits where the machine says, hands it the team messages that arrive,
//! builds each tick's team state with the coordinator's core ([`Coordinator::relay`]) and sends
//! what the machine says. What a transport must give it is [`CoordinatorPorts`]; the iceoryx2
//! ports are [`crate::ipc`], the Unix-socket ports [`crate::uds`], Zenoh's [`crate::zenoh`].

use std::time::{Duration, Instant};

use pegsim_interfaces::{TeamMessage, TeamState, N_PURSUERS};
pub use pegsim_protocol::relay::CoordinatorExit;
use pegsim_protocol::relay::{RelayConfig, RelayMachine, RelayStep};
use pegsim_transport::clock::{instant_at, nanos, now_ns};
use pegsim_transport::{LossPolicy, TransportError, WaitOutcome};

use crate::{stamp_state, Coordinator};

/// Where the team messages that arrive during a wait go.
pub trait Inbox {
    /// Take one message.
    fn arrived(&mut self, msg: TeamMessage);
    /// Whether what the wait is for has come.
    fn ready(&self) -> bool;
    /// How many more team messages the wait needs at least (a transport that can may wake it
    /// only once they are in): 1 for the first of a tick, then one a pursuer still awaited.
    fn awaited(&self) -> usize;
}

/// The machine as the ports see it during a wait: messages are stamped with the time they came.
impl Inbox for RelayMachine {
    fn arrived(&mut self, msg: TeamMessage) {
        self.message(msg, now_ns());
    }
    fn ready(&self) -> bool {
        RelayMachine::ready(self)
    }
    fn awaited(&self) -> usize {
        RelayMachine::awaited(self)
    }
}

/// What a transport gives the coordinator's relay.
pub trait CoordinatorPorts {
    /// Send a team state to the pursuers and the world, and wake them.
    fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError>;

    /// Say hello to the world (transports whose hellos are messages): the hello is a team
    /// state like any other.
    fn send_hello(&mut self, hello: &TeamState) -> Result<(), TransportError> {
        self.send_state(hello)
    }

    /// Send a restarted pursuer the team states it asked for, older first, and wake the
    /// pursuers. By default each through [`CoordinatorPorts::send_state`].
    fn send_reply(&mut self, states: &[TeamState]) -> Result<(), TransportError> {
        states.iter().try_for_each(|s| self.send_state(s))
    }

    /// Block until `inbox.ready()` holds or `until` passes. Every team message that arrived
    /// from one of the run's pursuers goes to [`Inbox::arrived`].
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn Inbox,
    ) -> Result<WaitOutcome, TransportError>;

    /// Whether the world said that the game is over.
    fn game_over(&self) -> bool;

    /// The pursuers known to be gone now (their process ended or their host was lost), where
    /// the transport can tell (Zenoh's liveliness); under `stall` a tick does not wait for
    /// them. By default none.
    fn gone(&self) -> [bool; N_PURSUERS] {
        [false; N_PURSUERS]
    }

    /// Whether this transport survives a pursuer that dies or is late, and says hello by
    /// message.
    fn tolerates_faults(&self) -> bool {
        true
    }
}

/// Relay team messages over `ports` until the game ends. `deadline` bounds the wait for the
/// rest of a tick's messages once the first has come; `idle` the wait for a tick to begin.
pub fn relay<P: CoordinatorPorts>(
    ports: &mut P,
    policy: LossPolicy,
    deadline: Duration,
    idle: Duration,
) -> Result<CoordinatorExit, TransportError> {
    let config = RelayConfig {
        policy,
        deadline: nanos(deadline),
        idle: nanos(idle),
        tolerant: ports.tolerates_faults(),
    };
    let mut machine = RelayMachine::new(config, now_ns());
    let mut make =
        |tick: u64, slots: &[Option<TeamMessage>; N_PURSUERS], alive: [bool; N_PURSUERS]| {
            let gathered_ns = now_ns();
            stamp_state(
                Coordinator::with_alive(alive).relay(tick, slots),
                gathered_ns,
            )
        };
    loop {
        if ports.game_over() {
            machine.game_over();
        }
        machine.set_gone(ports.gone());
        match machine.poll(now_ns(), &mut make) {
            RelayStep::Wait(until) => match ports.wait(instant_at(until), &mut machine)? {
                WaitOutcome::Ready | WaitOutcome::TimedOut => {}
                WaitOutcome::Terminated => return Ok(CoordinatorExit::Terminated),
                WaitOutcome::Orphaned => return Ok(CoordinatorExit::Orphaned),
                WaitOutcome::GameOver => return Ok(CoordinatorExit::GameOver),
            },
            RelayStep::Hello(hello) => ports.send_hello(&hello)?,
            RelayStep::Reply(states) => {
                let states: Vec<TeamState> = states.iter().flatten().copied().collect();
                if !states.is_empty() {
                    ports.send_reply(&states)?;
                }
            }
            RelayStep::Relay(state) => ports.send_state(&state)?,
            RelayStep::Holding(tick) => {
                tracing::warn!(tick, "team messages missing; holding the tick (pause)")
            }
            RelayStep::RelayingWhatCame(tick) => {
                tracing::warn!(tick, "team messages missing; relaying what came (stall)")
            }
            RelayStep::Exit(exit) => return Ok(exit),
            RelayStep::Failed(why) => return Err(TransportError::io("relay", "coordinator", why)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::{HELLO_TICK, PROTOCOL_VERSION};
    use std::collections::VecDeque;

    fn message(from: u8, tick: u64) -> TeamMessage {
        TeamMessage {
            version: PROTOCOL_VERSION,
            from,
            tick,
            ..TeamMessage::default()
        }
    }

    /// Ports that hand the relay one batch of team messages per wait that is not ready at
    /// once, record the ticks of the states it sends (hellos left out), and end the game when
    /// the script is done.
    struct Scripted {
        script: VecDeque<Vec<TeamMessage>>,
        relayed: Vec<u64>,
        over: bool,
    }

    impl CoordinatorPorts for Scripted {
        fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError> {
            if state.tick != HELLO_TICK {
                self.relayed.push(state.tick);
            }
            Ok(())
        }

        fn wait(
            &mut self,
            _until: Instant,
            inbox: &mut dyn Inbox,
        ) -> Result<WaitOutcome, TransportError> {
            // As the real ports do: what is already in is looked at before anything new.
            if inbox.ready() {
                return Ok(WaitOutcome::Ready);
            }
            let Some(batch) = self.script.pop_front() else {
                self.over = true;
                return Ok(WaitOutcome::GameOver);
            };
            for m in batch {
                inbox.arrived(m);
            }
            Ok(if inbox.ready() {
                WaitOutcome::Ready
            } else {
                WaitOutcome::TimedOut
            })
        }

        fn game_over(&self) -> bool {
            self.over
        }
    }

    fn relayed(script: Vec<Vec<TeamMessage>>) -> Vec<u64> {
        let mut ports = Scripted {
            script: VecDeque::from(script),
            relayed: Vec::new(),
            over: false,
        };
        let second = Duration::from_secs(1);
        let exit = relay(&mut ports, LossPolicy::Pause, second, second).expect("relays");
        assert_eq!(exit, CoordinatorExit::GameOver);
        ports.relayed
    }

    /// A restarted coordinator whose predecessor died while it put the state of tick 9,
    /// which reached pursuers 1 and 3 only: 1 and 3 went on to 10, and answer its hello with
    /// their messages of 9 and 10, pursuer 2 with its 8 and 9. It drops 8 (left two behind)
    /// and relays 9, which pursuer 2 waits for, then 10 once pursuer 2 sends it — whatever
    /// the order in which the pursuers' answers come (with 1's 10 before 2's 9, giving 9 up
    /// on a later message held the game for good).
    #[test]
    fn a_restarted_coordinator_makes_the_state_some_pursuers_missed() {
        let (m, last) = (message, vec![message(2, 10)]);
        for answers in [
            vec![
                vec![m(2, 8), m(2, 9)],
                vec![m(1, 9), m(1, 10)],
                vec![m(3, 9), m(3, 10)],
            ],
            vec![
                vec![m(1, 9), m(1, 10)],
                vec![m(3, 9), m(3, 10)],
                vec![m(2, 8), m(2, 9)],
            ],
            vec![
                vec![m(1, 9), m(1, 10), m(2, 8)],
                vec![m(2, 9), m(3, 9), m(3, 10)],
            ],
        ] {
            let script = answers.into_iter().chain([last.clone()]).collect();
            assert_eq!(relayed(script), [9, 10]);
        }
    }

    /// A restarted coordinator whose predecessor died between relays: every pursuer answers
    /// its hello with its messages of 8 and 9; 8 is relayed again (the pursuers have it and
    /// take it as before), then 9.
    #[test]
    fn a_restarted_coordinator_after_a_whole_relay_relays_the_tick_in_flight() {
        let m = message;
        let script = vec![vec![m(1, 8), m(1, 9), m(2, 8), m(2, 9), m(3, 8), m(3, 9)]];
        assert_eq!(relayed(script), [8, 9]);
    }

    /// A tick relayed before (a restarted world's, or a restarted pursuer's answer) is given up
    /// as soon as a later tick begins.
    #[test]
    fn a_tick_relayed_before_is_given_up_for_a_later_one() {
        let m = message;
        let script = vec![
            vec![m(1, 5), m(2, 5), m(3, 5)],
            vec![m(1, 5)],
            vec![m(1, 6), m(2, 6), m(3, 6)],
        ];
        assert_eq!(relayed(script), [5, 6]);
    }
}
