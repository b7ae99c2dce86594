//! The coordinator's relay, written once for every transport: wait for the first team
//! message of a new tick (saying hello to the world until one comes, on transports whose
//! hellos are messages), then for every live pursuer's message of that tick (or, under
//! `stall`, what came by half the deadline), relay them as the team state of the tick, and
//! answer a restarted pursuer's hello with the last team state. What a transport must give it
//! is [`CoordinatorPorts`]; the iceoryx2 ports are [`crate::ipc`], the Unix-socket ports
//! [`crate::uds`].
//!
//! A transport without fault tolerance (uds, [`CoordinatorPorts::tolerates_faults`] false)
//! connects its peers once, says no hello, and a tick not complete within the deadline ends
//! the coordinator with an error, whatever the loss policy.

use std::time::{Duration, Instant};

use pegsim_interfaces::{TeamMessage, TeamState, HELLO_TICK, N_PURSUERS, PROTOCOL_VERSION};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{LossPolicy, TransportError, WaitOutcome};

use crate::{stamp_state, Coordinator};

/// How the coordinator's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoordinatorExit {
    /// The world said the game is over.
    GameOver,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The launcher died.
    Orphaned,
    /// Nothing came for the idle timeout.
    Idle,
}

/// What the relay makes of the team messages that arrive during a wait.
pub trait Inbox {
    /// Take one message.
    fn arrived(&mut self, msg: TeamMessage);
    /// The team states to send the pursuers again, once, older first (a restarted pursuer
    /// asked for them): the last two relayed.
    fn take_reply(&mut self) -> [Option<TeamState>; 2];
    /// Whether what the wait is for has come.
    fn ready(&self) -> bool;
    /// How many more team messages the wait needs at least (a transport that can may wake it
    /// only once they are in): 1 for the first of a tick, then one a pursuer still awaited.
    fn awaited(&self) -> usize;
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

    /// Block until `inbox.ready()` holds or `until` passes. Every team message that arrived
    /// from one of the run's pursuers goes to [`Inbox::arrived`]; after each round the ports
    /// send the pursuers the state [`Inbox::take_reply`] gives (a restarted pursuer asked for
    /// it), then ask [`Inbox::ready`].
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
    /// message (see the module doc).
    fn tolerates_faults(&self) -> bool {
        true
    }
}

/// What the relay is waiting for.
#[derive(Debug, Clone, Copy)]
enum Phase {
    /// The first message of a new tick.
    First,
    /// Every live pursuer's message of `tick`; `resent`: it was relayed before, or this is a
    /// restarted coordinator's first tick (`fresh`, see [`relay`]).
    Tick {
        tick: u64,
        resent: bool,
        fresh: bool,
        alive: [bool; N_PURSUERS],
    },
}

/// The relay's state between waits.
struct Gather {
    phase: Phase,
    /// The last tick relayed, and its state.
    last: Option<u64>,
    last_state: Option<TeamState>,
    /// The state relayed before `last_state`: a pursuer restarted after its team message of
    /// k but before its command is handed observation k again and needs the state of k−1,
    /// while the coordinator may already have relayed k.
    before_last_state: Option<TeamState>,
    /// A restarted pursuer asked for the last team state.
    asked: bool,
    pending: Vec<TeamMessage>,
}

impl Gather {
    /// `state` was relayed: it is the last, and the one before it, if `state` is of a newer
    /// tick, the one before the last (a tick relayed again keeps the older state it had).
    fn relayed(&mut self, state: TeamState) {
        if self.last_state.is_some_and(|s| s.tick < state.tick) {
            self.before_last_state = self.last_state;
        }
        self.last_state = Some(state);
        self.last = Some(state.tick);
    }

    fn complete(&self, tick: u64, alive: &[bool; N_PURSUERS]) -> bool {
        (0..N_PURSUERS).all(|i| !alive[i] || self.has_message(tick, i))
    }

    /// Whether pursuer `i` (0-based) has sent its team message of `tick`.
    fn has_message(&self, tick: u64, i: usize) -> bool {
        self.pending
            .iter()
            .any(|m| m.tick == tick && m.from as usize == i + 1)
    }
}

impl Inbox for Gather {
    fn arrived(&mut self, m: TeamMessage) {
        if m.version != PROTOCOL_VERSION {
        } else if m.tick == HELLO_TICK {
            self.asked = true;
        } else {
            let keep = match self.phase {
                Phase::First => self.last.is_none_or(|t| m.tick >= t),
                Phase::Tick { tick, .. } => m.tick >= tick,
            };
            if keep {
                self.pending.push(m);
            }
        }
    }

    fn take_reply(&mut self) -> [Option<TeamState>; 2] {
        if std::mem::take(&mut self.asked) {
            [self.before_last_state, self.last_state]
        } else {
            [None, None]
        }
    }

    fn awaited(&self) -> usize {
        match self.phase {
            // A tick relayed again ends on a newer tick's message too.
            Phase::First | Phase::Tick { resent: true, .. } => 1,
            Phase::Tick { tick, alive, .. } => (0..N_PURSUERS)
                .filter(|&i| alive[i] && !self.has_message(tick, i))
                .count(),
        }
    }

    fn ready(&self) -> bool {
        match self.phase {
            Phase::First => !self.pending.is_empty(),
            Phase::Tick {
                tick,
                resent,
                fresh,
                alive,
            } => {
                // A tick relayed before is given up once a later one begins (the world and the
                // pursuers have its state). A restarted coordinator's first tick k only once
                // some pursuer has sent k+2: pursuers answer its hello with their last two
                // messages, so one at k+1 still gives it k, and k may be the state the others
                // wait for; a pursuer at k+2 had the state of k+1, so everyone had k.
                let later = tick + 1 + u64::from(fresh);
                let moved_on = resent && self.pending.iter().any(|m| m.tick >= later);
                self.complete(tick, &alive) || moved_on
            }
        }
    }
}

/// How often a coordinator says hello until the first tick begins.
const HELLO_EVERY: Duration = Duration::from_millis(50);

/// Relay team messages over `ports` until the game ends. `deadline` bounds the wait for the
/// rest of a tick's messages once the first has come; `idle` the wait for a tick to begin.
pub fn relay<P: CoordinatorPorts>(
    ports: &mut P,
    policy: LossPolicy,
    deadline: Duration,
    idle: Duration,
) -> Result<CoordinatorExit, TransportError> {
    let hello = TeamState {
        tick: HELLO_TICK,
        valid: 0,
        ..TeamState::default()
    };
    let core = Coordinator::new();
    let tolerant = ports.tolerates_faults();
    let mut gather = Gather {
        phase: Phase::First,
        last: None,
        last_state: None,
        before_last_state: None,
        asked: false,
        pending: Vec::new(),
    };
    // Over a transport whose connection is the hello, the coordinator is greeted already.
    let mut greeted = !tolerant;
    let mut last_hello: Option<Instant> = None;
    loop {
        // Wait for the first message of a new tick (saying hello until one comes).
        gather.phase = Phase::First;
        let until = Instant::now() + idle;
        let outcome = loop {
            if !greeted && last_hello.is_none_or(|t: Instant| t.elapsed() >= HELLO_EVERY) {
                last_hello = Some(Instant::now());
                ports.send_hello(&hello)?;
            }
            // Until its first team message the wait ends for the next hello; after it only a
            // notification (the game-over event included) or the idle timeout ends it.
            let step = match last_hello {
                Some(t) if !greeted => (t + HELLO_EVERY).min(until),
                _ => until,
            };
            let outcome = ports.wait(step, &mut gather)?;
            if ports.game_over() {
                return Ok(CoordinatorExit::GameOver);
            }
            if outcome != WaitOutcome::TimedOut || Instant::now() >= until {
                break outcome;
            }
        };
        match outcome {
            WaitOutcome::Ready => {}
            WaitOutcome::Terminated => return Ok(CoordinatorExit::Terminated),
            WaitOutcome::Orphaned => return Ok(CoordinatorExit::Orphaned),
            WaitOutcome::GameOver => return Ok(CoordinatorExit::GameOver),
            WaitOutcome::TimedOut => return Ok(CoordinatorExit::Idle),
        }
        greeted = true;
        let Some(tick) = gather.pending.iter().map(|m| m.tick).min() else {
            continue;
        };
        // Then for every live pursuer's message of that tick. A tick relayed before comes
        // again when a restarted world publishes it anew (every pursuer answers again,
        // identically) or when the world hands a restarted pursuer its observation again
        // (only that one answers). It is waited for one deadline at most, never held:
        // relayed again if it is whole by then, or once a later tick begins, else dropped
        // (the world already has its team state).
        // A restarted coordinator (nothing relayed yet, the game past tick 0) treats its first
        // tick like a resent one: pursuers answer its hello with their last two messages,
        // which need not be of the same ticks (its predecessor died while it put a state that
        // reached some of them only), and a tick some pursuer has already left two behind
        // never completes.
        let fresh = gather.last.is_none() && tick > 0;
        let resent = gather.last == Some(tick) || fresh;
        let mut alive = core.alive();
        if policy == LossPolicy::Stall {
            // A pursuer known to be gone is not waited for: its tick would only time out.
            for (a, gone) in alive.iter_mut().zip(ports.gone()) {
                *a &= !gone;
            }
        }
        gather.phase = Phase::Tick {
            tick,
            resent,
            fresh,
            alive,
        };
        // Under stall the world waits `deadline` for this tick's team state too: give up on
        // a missing pursuer in half of it, so the relay of the others still lands in time
        // (else every tick without that pursuer would miss the team state too).
        let patience = match policy {
            LossPolicy::Stall if tolerant => deadline / 2,
            _ => deadline,
        };
        let mut waiting = true;
        let mut patience_ends = Instant::now() + patience;
        while waiting {
            // A team message can be lost before the coordinator's subscription reached its
            // sender (over Zenoh at start-up; a restarted coordinator): a tick still incomplete
            // after HELLO_EVERY says hello again, and each pursuer sends its last team message
            // anew (duplicates are dropped). A tick completes in well under that.
            let step = if tolerant {
                (Instant::now() + HELLO_EVERY).min(patience_ends)
            } else {
                patience_ends
            };
            let outcome = ports.wait(step, &mut gather)?;
            if outcome == WaitOutcome::TimedOut && Instant::now() < patience_ends {
                if ports.game_over() {
                    return Ok(CoordinatorExit::GameOver);
                }
                ports.send_hello(&hello)?;
                continue;
            }
            match outcome {
                WaitOutcome::Terminated => return Ok(CoordinatorExit::Terminated),
                WaitOutcome::Orphaned => return Ok(CoordinatorExit::Orphaned),
                WaitOutcome::GameOver => return Ok(CoordinatorExit::GameOver),
                WaitOutcome::Ready => waiting = false,
                WaitOutcome::TimedOut if ports.game_over() => {
                    return Ok(CoordinatorExit::GameOver)
                }
                WaitOutcome::TimedOut if !tolerant => {
                    return Err(TransportError::io(
                        "relay",
                        "coordinator",
                        format!(
                            "team messages of tick {tick} missing after {} ms (the uds transport has no fault tolerance)",
                            deadline.as_millis()
                        ),
                    ))
                }
                WaitOutcome::TimedOut if resent => waiting = false,
                WaitOutcome::TimedOut if policy == LossPolicy::Pause => {
                    tracing::warn!(tick, "team messages missing; holding the tick (pause)");
                    patience_ends = Instant::now() + patience;
                }
                WaitOutcome::TimedOut => {
                    tracing::warn!(tick, "team messages missing; relaying what came (stall)");
                    waiting = false;
                }
            }
        }
        if resent && !gather.complete(tick, &alive) {
            gather.pending.retain(|m| m.tick > tick);
            continue;
        }
        let gathered_ns = now_ns();
        let mut slots: [Option<TeamMessage>; N_PURSUERS] = [None; N_PURSUERS];
        for m in gather.pending.iter().filter(|m| m.tick == tick) {
            if let Some(slot) = (m.from as usize)
                .checked_sub(1)
                .and_then(|i| slots.get_mut(i))
            {
                *slot = Some(*m);
            }
        }
        gather.pending.retain(|m| m.tick > tick);
        // Under stall, a pursuer whose message did not come is lost to the team this tick (it
        // re-joins when its messages come again).
        let mut relay = core.clone();
        if policy == LossPolicy::Stall {
            for (i, slot) in slots.iter().enumerate() {
                relay.set_alive(i as u8 + 1, slot.is_some());
            }
        }
        let state = stamp_state(relay.relay(tick, &slots), gathered_ns);
        ports.send_state(&state)?;
        gather.relayed(state);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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

    fn state(tick: u64) -> TeamState {
        TeamState {
            tick,
            valid: 1,
            ..TeamState::default()
        }
    }

    /// A restarted pursuer's hello is answered with the last two states relayed, older first
    /// (it may be handed observation k again after k was relayed, and decides k on k−1), once.
    #[test]
    fn a_pursuers_hello_is_answered_with_the_last_two_states_once() {
        let mut gather = Gather {
            phase: Phase::First,
            last: Some(8),
            last_state: Some(state(8)),
            before_last_state: Some(state(7)),
            asked: false,
            pending: Vec::new(),
        };
        assert_eq!(gather.take_reply().map(|s| s.map(|s| s.tick)), [None, None]);
        gather.arrived(TeamMessage {
            version: PROTOCOL_VERSION,
            from: 2,
            tick: HELLO_TICK,
            ..TeamMessage::default()
        });
        let reply = gather.take_reply().map(|s| s.map(|s| s.tick));
        assert_eq!(reply, [Some(7), Some(8)]);
        assert_eq!(gather.take_reply().map(|s| s.map(|s| s.tick)), [None, None]);
        // Tick 8 relayed again (a restarted world's tick) keeps 7 as the one before; 9 moves
        // both on.
        gather.relayed(state(8));
        gather.asked = true;
        assert_eq!(
            gather.take_reply().map(|s| s.map(|s| s.tick)),
            [Some(7), Some(8)]
        );
        gather.relayed(state(9));
        gather.asked = true;
        assert_eq!(
            gather.take_reply().map(|s| s.map(|s| s.tick)),
            [Some(8), Some(9)]
        );
    }
}
