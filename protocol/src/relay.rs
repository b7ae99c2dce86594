//! The coordinator's relay: wait for the first team message of a new tick (saying hello until
//! one comes, on transports whose hellos are messages), then for every live pursuer's message
//! of that tick (under `stall`, what came within half the deadline), relay them as the team
//! state of the tick, and answer a restarted pursuer's hello with the last two states.
//!
//! A tick relayed before comes again when a restarted world publishes it anew (every pursuer
//! answers again, identically) or when the world hands a restarted pursuer its observation
//! again (only that one answers). It is waited for one deadline at most, never held: relayed
//! again if it is whole by then, or once a later tick begins, else dropped (the world and the
//! pursuers have its state). A restarted coordinator (nothing relayed yet, the game past tick
//! 0) treats its first tick like a resent one: the pursuers answer its hello with their last
//! two messages, which need not be of the same ticks.
//!
//! [`RelayMachine::poll`] says what to do next; the driver hands it the team messages that
//! arrive ([`RelayMachine::message`]) and tells it when the world announced the end.
//! docs/protocol.md, "One tick", steps 4–5.

use pegsim_interfaces::{TeamMessage, TeamState, HELLO_TICK, N_PURSUERS, PROTOCOL_VERSION};

use crate::{LossPolicy, Nanos, HELLO_EVERY};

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

/// How a relay is set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RelayConfig {
    /// What a missing pursuer does to a tick.
    pub policy: LossPolicy,
    /// How long the rest of a tick's messages are waited for once the first has come.
    pub deadline: Nanos,
    /// How long a tick is waited for to begin.
    pub idle: Nanos,
    /// Whether the transport survives a pursuer that dies or is late and says hello by message
    /// (uds does not: a tick incomplete within the deadline ends the coordinator).
    pub tolerant: bool,
}

/// The team state of a tick from the messages that came (by pursuer, 0-based) and which
/// pursuers are alive: the coordinator's decision core (`pegsim_coordinator::Coordinator`).
pub type MakeState<'a> =
    dyn FnMut(u64, &[Option<TeamMessage>; N_PURSUERS], [bool; N_PURSUERS]) -> TeamState + 'a;

/// What to do next ([`RelayMachine::poll`]).
// Handed over by value once per step and never stored: boxing the messages would allocate on
// every tick to save a copy of bytes that are copied anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum RelayStep {
    /// Nothing to do before something arrives or this time comes.
    Wait(Nanos),
    /// Say hello to the world and the pursuers (a team state of tick [`HELLO_TICK`]).
    Hello(TeamState),
    /// A restarted pursuer asked: send it these states again, older first.
    Reply([Option<TeamState>; 2]),
    /// Send this team state of a tick to the pursuers and the world.
    Relay(TeamState),
    /// Under `pause`, the tick's messages are still missing after a deadline: it is held
    /// (for the log; the relay waits on).
    Holding(u64),
    /// Under `stall`, the tick's messages are still missing after its patience: what came is
    /// relayed next (for the log).
    RelayingWhatCame(u64),
    /// The relay's run is over.
    Exit(CoordinatorExit),
    /// A transport without fault tolerance lost a tick: the coordinator ends with this error.
    Failed(String),
}

/// What the relay is waiting for.
#[derive(Debug, Clone, Copy)]
enum Stage {
    /// The first message of a new tick, until `idle_until`.
    First { idle_until: Nanos },
    /// Every live pursuer's message of `tick`; `resent`: it was relayed before, or this is
    /// the first tick of a coordinator that has relayed nothing yet (`fresh`: it may be a
    /// restarted one).
    Tick {
        tick: u64,
        resent: bool,
        fresh: bool,
        alive: [bool; N_PURSUERS],
        patience_ends: Nanos,
        /// Under `stall`, the patience ran out: relay what came.
        given_up: bool,
        /// When to say hello again if nothing comes (tolerant transports).
        hello_by: Nanos,
    },
}

/// The relay's state between the messages it receives.
#[derive(Debug, Clone)]
pub struct RelayMachine {
    config: RelayConfig,
    stage: Stage,
    /// Which pursuers the team counts as alive (a pursuer whose message did not come under
    /// `stall` is lost to the team for that tick only).
    alive: [bool; N_PURSUERS],
    /// The pursuers known to be gone (their process ended: Zenoh's liveliness).
    gone: [bool; N_PURSUERS],
    /// The last tick relayed.
    last: Option<u64>,
    last_state: Option<TeamState>,
    /// The state relayed before `last_state`: a pursuer restarted after its team message of
    /// k but before its command is handed observation k again and needs the state of k−1,
    /// while the coordinator may already have relayed k.
    before_last_state: Option<TeamState>,
    /// A restarted pursuer asked for the last team states.
    asked: bool,
    pending: Vec<TeamMessage>,
    /// Whether a tick has begun (over a transport whose connection is the hello, from the
    /// start): no more hellos until a tick stalls.
    greeted: bool,
    last_hello: Option<Nanos>,
    game_over: bool,
}

impl RelayMachine {
    /// A coordinator that has relayed nothing yet, at `now`.
    pub fn new(config: RelayConfig, now: Nanos) -> RelayMachine {
        RelayMachine {
            config,
            stage: Stage::First {
                idle_until: now.saturating_add(config.idle),
            },
            alive: [true; N_PURSUERS],
            gone: [false; N_PURSUERS],
            last: None,
            last_state: None,
            before_last_state: None,
            asked: false,
            pending: Vec::new(),
            greeted: !config.tolerant,
            last_hello: None,
            game_over: false,
        }
    }

    /// A team message arrived from one of the run's pursuers, at `now`.
    pub fn message(&mut self, m: TeamMessage, now: Nanos) {
        if m.version != PROTOCOL_VERSION {
            return;
        }
        if m.tick == HELLO_TICK {
            self.asked = true;
            return;
        }
        let keep = match self.stage {
            Stage::First { .. } => self.last.is_none_or(|t| m.tick >= t),
            // A restarted coordinator keeps older ticks too: see `poll`.
            Stage::Tick { tick, fresh, .. } => m.tick >= tick || fresh,
        };
        if keep {
            self.pending.push(m);
            // Progress: the next hello of a stalled tick counts from here.
            if let Stage::Tick { hello_by, .. } = &mut self.stage {
                *hello_by = now.saturating_add(HELLO_EVERY);
            }
        }
    }

    /// The world said the game is over.
    pub fn game_over(&mut self) {
        self.game_over = true;
    }

    /// The pursuers known to be gone now (where the transport can tell); under `stall` a tick
    /// that begins does not wait for them.
    pub fn set_gone(&mut self, gone: [bool; N_PURSUERS]) {
        self.gone = gone;
    }

    /// The last tick relayed.
    pub fn last_relayed(&self) -> Option<u64> {
        self.last
    }

    /// How many more team messages the current wait needs at least (a transport that can may
    /// wake the coordinator only once they are in): 1 for the first of a tick, then one per
    /// pursuer still awaited.
    pub fn awaited(&self) -> usize {
        match self.stage {
            // A tick relayed again ends on a newer tick's message too.
            Stage::First { .. } | Stage::Tick { resent: true, .. } => 1,
            Stage::Tick { tick, alive, .. } => (0..N_PURSUERS)
                .filter(|&i| alive[i] && !self.has_message(tick, i))
                .count(),
        }
    }

    /// Whether the current wait can end now: a reply is due, the game is over, a tick begins or
    /// is whole.
    pub fn ready(&self) -> bool {
        self.asked
            || self.game_over
            || match self.stage {
                Stage::First { .. } => !self.pending.is_empty(),
                Stage::Tick { .. } => self.tick_done(),
            }
    }

    /// Whether pursuer `i` (0-based) has sent its team message of `tick`.
    fn has_message(&self, tick: u64, i: usize) -> bool {
        self.pending
            .iter()
            .any(|m| m.tick == tick && m.from as usize == i + 1)
    }

    fn complete(&self, tick: u64, alive: &[bool; N_PURSUERS]) -> bool {
        (0..N_PURSUERS).all(|i| !alive[i] || self.has_message(tick, i))
    }

    fn tick_done(&self) -> bool {
        let Stage::Tick {
            tick,
            resent,
            fresh,
            alive,
            given_up,
            ..
        } = self.stage
        else {
            return false;
        };
        // A tick relayed before is given up once a later one begins (the world and the
        // pursuers have its state). A restarted coordinator's first tick k only once some
        // pursuer has sent k+2: pursuers answer its hello with their last two messages, so
        // one at k+1 still gives it k, and k may be the state the others wait for; a pursuer
        // at k+2 had the state of k+1, so everyone had k.
        let later = tick + 1 + u64::from(fresh);
        let moved_on = resent && self.pending.iter().any(|m| m.tick >= later);
        given_up || self.complete(tick, &alive) || moved_on
    }

    fn hello() -> TeamState {
        TeamState {
            version: PROTOCOL_VERSION,
            tick: HELLO_TICK,
            valid: 0,
            ..TeamState::default()
        }
    }

    /// How long a missing pursuer is waited for: under stall the world waits `deadline` for
    /// the tick's team state too, so the relay of the others must land within it.
    fn patience(&self) -> Nanos {
        match self.config.policy {
            LossPolicy::Stall if self.config.tolerant => self.config.deadline / 2,
            _ => self.config.deadline,
        }
    }

    /// What to do next at `now`; `make` builds a tick's team state from its messages.
    pub fn poll(&mut self, now: Nanos, make: &mut MakeState) -> RelayStep {
        if std::mem::take(&mut self.asked) {
            return RelayStep::Reply([self.before_last_state, self.last_state]);
        }
        match self.stage {
            Stage::First { idle_until } => {
                if self.game_over {
                    return RelayStep::Exit(CoordinatorExit::GameOver);
                }
                if let Some(tick) = self.pending.iter().map(|m| m.tick).min() {
                    self.greeted = true;
                    self.begin(tick, now);
                    return self.poll(now, make);
                }
                if !self.greeted && self.last_hello.is_none_or(|t| now >= t + HELLO_EVERY) {
                    self.last_hello = Some(now);
                    return RelayStep::Hello(Self::hello());
                }
                if now >= idle_until {
                    return RelayStep::Exit(CoordinatorExit::Idle);
                }
                let mut by = idle_until;
                if let (false, Some(t)) = (self.greeted, self.last_hello) {
                    by = by.min(t + HELLO_EVERY);
                }
                RelayStep::Wait(by)
            }
            Stage::Tick {
                tick,
                resent,
                fresh,
                alive,
                patience_ends,
                hello_by,
                ..
            } => {
                // A restarted coordinator's first tick is the oldest any pursuer answered its
                // hello with, not the first to come: a pursuer that had its predecessor's last
                // state may answer with k+1 before the others' k arrives, and the others wait
                // for the state of k, which only a relay of k gives them.
                if let Some(older) = self
                    .pending
                    .iter()
                    .map(|m| m.tick)
                    .filter(|&t| t < tick)
                    .min()
                {
                    if fresh {
                        self.begin(older, now);
                        return self.poll(now, make);
                    }
                }
                if self.tick_done() {
                    return self.finish(tick, resent, alive, now, make);
                }
                if self.game_over {
                    return RelayStep::Exit(CoordinatorExit::GameOver);
                }
                if now >= patience_ends {
                    if !self.config.tolerant {
                        return RelayStep::Failed(format!(
                            "team messages of tick {tick} missing after {} ms (the uds transport has no fault tolerance)",
                            self.config.deadline / crate::MS
                        ));
                    }
                    // A tick relayed before is not held (the world and the pursuers have its
                    // state); a restarted coordinator's first tick is, like any other: the
                    // state may be the one the pursuers wait for.
                    if resent && !fresh {
                        return self.finish(tick, resent, alive, now, make);
                    }
                    return match self.config.policy {
                        LossPolicy::Pause => {
                            let patience = self.patience();
                            if let Stage::Tick { patience_ends, .. } = &mut self.stage {
                                *patience_ends = now.saturating_add(patience);
                            }
                            RelayStep::Holding(tick)
                        }
                        LossPolicy::Stall => {
                            if let Stage::Tick { given_up, .. } = &mut self.stage {
                                *given_up = true;
                            }
                            RelayStep::RelayingWhatCame(tick)
                        }
                    };
                }
                // A team message can be lost before the coordinator's subscription reached its
                // sender (over Zenoh at start-up; a restarted coordinator): a tick still
                // incomplete after HELLO_EVERY without progress says hello again, and each
                // pursuer sends its last team messages anew (duplicates are dropped).
                if self.config.tolerant && now >= hello_by {
                    if let Stage::Tick { hello_by, .. } = &mut self.stage {
                        *hello_by = now.saturating_add(HELLO_EVERY);
                    }
                    return RelayStep::Hello(Self::hello());
                }
                let by = if self.config.tolerant {
                    hello_by.min(patience_ends)
                } else {
                    patience_ends
                };
                RelayStep::Wait(by)
            }
        }
    }

    /// Begin waiting for every live pursuer's message of `tick`.
    fn begin(&mut self, tick: u64, now: Nanos) {
        // A coordinator that has relayed nothing may be a restarted one, even at tick 0 (its
        // predecessor relayed 0 to some pursuers and died): its first tick is waited for as
        // one relayed before (given up once a pursuer is two ticks on). At a run's start
        // nobody can be two ticks on, so the rule costs nothing there.
        let fresh = self.last.is_none();
        let resent = self.last == Some(tick) || fresh;
        let mut alive = self.alive;
        if self.config.policy == LossPolicy::Stall {
            // A pursuer known to be gone is not waited for: its tick would only time out.
            for (a, gone) in alive.iter_mut().zip(self.gone) {
                *a &= !gone;
            }
        }
        self.stage = Stage::Tick {
            tick,
            resent,
            fresh,
            alive,
            patience_ends: now.saturating_add(self.patience()),
            given_up: false,
            hello_by: now.saturating_add(HELLO_EVERY),
        };
    }

    /// The tick's wait is over: relay it, or (a resent tick that is not whole) drop it.
    fn finish(
        &mut self,
        tick: u64,
        resent: bool,
        alive: [bool; N_PURSUERS],
        now: Nanos,
        make: &mut MakeState,
    ) -> RelayStep {
        self.stage = Stage::First {
            idle_until: now.saturating_add(self.config.idle),
        };
        if resent && !self.complete(tick, &alive) {
            self.pending.retain(|m| m.tick > tick);
            return self.poll(now, make);
        }
        let mut slots: [Option<TeamMessage>; N_PURSUERS] = [None; N_PURSUERS];
        for m in self.pending.iter().filter(|m| m.tick == tick) {
            if let Some(slot) = (m.from as usize)
                .checked_sub(1)
                .and_then(|i| slots.get_mut(i))
            {
                *slot = Some(*m);
            }
        }
        self.pending.retain(|m| m.tick > tick);
        // Under stall, a pursuer whose message did not come is lost to the team this tick (it
        // re-joins when its messages come again).
        let mut team = self.alive;
        if self.config.policy == LossPolicy::Stall {
            for (a, slot) in team.iter_mut().zip(&slots) {
                *a = slot.is_some();
            }
        }
        let state = make(tick, &slots, team);
        if self.last_state.is_some_and(|s| s.tick < state.tick) {
            self.before_last_state = self.last_state;
        }
        self.last_state = Some(state);
        self.last = Some(state.tick);
        RelayStep::Relay(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(from: u8, tick: u64) -> TeamMessage {
        TeamMessage {
            version: PROTOCOL_VERSION,
            from,
            tick,
            ..TeamMessage::default()
        }
    }

    fn make(
        tick: u64,
        _: &[Option<TeamMessage>; N_PURSUERS],
        alive: [bool; N_PURSUERS],
    ) -> TeamState {
        TeamState {
            version: PROTOCOL_VERSION,
            tick,
            valid: 1,
            alive: alive.map(u8::from),
            ..TeamState::default()
        }
    }

    fn config(policy: LossPolicy) -> RelayConfig {
        RelayConfig {
            policy,
            deadline: 100 * crate::MS,
            idle: 10_000 * crate::MS,
            tolerant: true,
        }
    }

    /// Hand `messages` to the relay and poll it until it waits; the ticks it relayed.
    fn feed(r: &mut RelayMachine, now: Nanos, messages: &[(u8, u64)]) -> Vec<u64> {
        for &(from, tick) in messages {
            r.message(message(from, tick), now);
        }
        let mut relayed = Vec::new();
        loop {
            match r.poll(now, &mut make) {
                RelayStep::Relay(s) => relayed.push(s.tick),
                RelayStep::Wait(_) => return relayed,
                RelayStep::Hello(_) | RelayStep::Reply(_) | RelayStep::Holding(_) => {}
                other => panic!("unexpected {other:?}"),
            }
        }
    }

    #[test]
    fn a_tick_is_relayed_once_every_pursuer_has_sent_its_message() {
        let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
        assert!(matches!(r.poll(0, &mut make), RelayStep::Hello(_)));
        assert_eq!(feed(&mut r, 1, &[(1, 0), (2, 0)]), Vec::<u64>::new());
        assert_eq!(feed(&mut r, 2, &[(3, 0)]), [0]);
        assert_eq!(feed(&mut r, 3, &[(1, 1), (2, 1), (3, 1)]), [1]);
    }

    /// A restarted coordinator makes the state some pursuers missed: its first tick k is
    /// relayed once whole, even after a pursuer sent k+1 (pursuers answer its hello with
    /// their last two messages), and given up only once one is at k+2.
    #[test]
    fn a_restarted_coordinator_makes_the_state_some_pursuers_missed() {
        for order in [
            vec![(1, 5), (1, 6), (2, 5), (3, 5)],
            vec![(2, 5), (1, 5), (1, 6), (3, 5)],
            vec![(3, 5), (2, 5), (1, 6), (1, 5)],
        ] {
            let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
            let relayed = feed(&mut r, 1, &order);
            assert_eq!(relayed, [5], "{order:?}");
        }
        // The predecessor's state of 5 reached p2 only, which answered 6 at once: p2's 6 comes
        // first, then the hello's answers (p2: 5, 6; p1 and p3: 4, 5). 4 is given up (p2 is
        // two on), 5 is relayed, then 6 once p1 and p3 have answered it.
        let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
        assert_eq!(feed(&mut r, 1, &[(2, 6)]), Vec::<u64>::new());
        let answers = [(2, 5), (2, 6), (1, 4), (1, 5), (3, 4), (3, 5)];
        assert_eq!(feed(&mut r, 2, &answers), [5]);
        assert_eq!(feed(&mut r, 3, &[(1, 6), (3, 6)]), [6]);
        let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
        assert_eq!(feed(&mut r, 1, &[(1, 5), (2, 5)]), Vec::<u64>::new());
        // p1 is at 7: everyone had 5; the relay gives 5 up and waits for 7.
        assert_eq!(feed(&mut r, 2, &[(1, 7)]), Vec::<u64>::new());
        assert_eq!(feed(&mut r, 3, &[(2, 7), (3, 7)]), [7]);
    }

    /// Under pause a tick whose messages are missing is held past its deadline; under stall
    /// what came is relayed once half the deadline has passed.
    #[test]
    fn a_missing_message_holds_under_pause_and_is_given_up_under_stall() {
        let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
        feed(&mut r, 0, &[(1, 0), (2, 0), (3, 0)]);
        feed(&mut r, 1, &[(1, 1), (2, 1)]);
        assert_eq!(r.poll(200 * crate::MS, &mut make), RelayStep::Holding(1));
        // Held, it says hello again (a message may have been lost before it subscribed).
        assert!(matches!(
            r.poll(200 * crate::MS, &mut make),
            RelayStep::Hello(_)
        ));
        assert_eq!(
            r.poll(200 * crate::MS, &mut make),
            RelayStep::Wait(250 * crate::MS)
        );
        let mut s = RelayMachine::new(config(LossPolicy::Stall), 0);
        feed(&mut s, 0, &[(1, 0), (2, 0), (3, 0)]);
        feed(&mut s, 1, &[(1, 1), (2, 1)]);
        assert_eq!(
            s.poll(51 * crate::MS, &mut make),
            RelayStep::RelayingWhatCame(1)
        );
        match s.poll(51 * crate::MS, &mut make) {
            RelayStep::Relay(state) => assert_eq!(state.alive, [1, 1, 0]),
            other => panic!("expected the relay, got {other:?}"),
        }
    }

    /// A restarted pursuer's hello is answered with the last two states relayed, older first.
    #[test]
    fn a_pursuers_hello_is_answered_with_the_last_two_states() {
        let mut r = RelayMachine::new(config(LossPolicy::Pause), 0);
        feed(&mut r, 0, &[(1, 0), (2, 0), (3, 0), (1, 1), (2, 1), (3, 1)]);
        r.message(message(2, HELLO_TICK), 1);
        match r.poll(1, &mut make) {
            RelayStep::Reply(two) => assert_eq!(two.map(|s| s.map(|s| s.tick)), [Some(0), Some(1)]),
            other => panic!("expected the reply, got {other:?}"),
        }
    }
}
