//! An agent's side of the lockstep, for the evader and the pursuers alike.
//!
//! An agent hears its own observations (never the ground truth) and, a pursuer, the team
//! states; it waits for observation k (a pursuer also for the team state of k−1), decides, and
//! answers with its command k (a pursuer first with its team message k). Until its first
//! observation it repeats a hello (on transports whose hellos are messages). A restarted
//! coordinator's hello is answered with the last two team messages sent, older first.
//!
//! [`AgentMachine::poll`] says what to do next: wait until a time, say hello, answer, or end.
//! The driver (a transport's loop, the in-memory game, the simulator) hands what arrives to
//! [`AgentInbox`] and carries out what `poll` returns. docs/protocol.md, "One tick", steps 1–5.

use std::collections::VecDeque;

use pegsim_interfaces::{
    Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK, PROTOCOL_VERSION,
};

use crate::{Nanos, HELLO_EVERY};

/// The decision of one tick: the command, and for pursuers the team message. `Send`: a
/// transport may decide on the thread its inputs came in on.
pub type Decide<'a> =
    dyn FnMut(&Observation, &TeamState) -> (WheelCommand, Option<TeamMessage>) + Send + 'a;

/// How an agent's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentExit {
    /// The world said the game is over.
    GameOver,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The launcher died.
    Orphaned,
    /// No observation came for the idle timeout.
    Idle,
}

/// What an agent read of its sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameRead {
    /// The frame's tick.
    pub tick: u64,
    /// Its checksum.
    pub sum: u64,
    /// When it had been read (ns, the driver's clock).
    pub done_ns: u64,
}

/// Whether an agent (`pursuer`: one that reads team states) can answer `obs`, holding the team
/// states `team`: pursuers decide tick k on the team state of k−1 — that one, not a newer one
/// (none exists before tick 1) — and nobody answers the game-over observation.
///
/// A newer state alone is not enough: a restarted pursuer asks the coordinator for the last
/// two states and may get the relay of k before the reply's k−1 arrives; deciding then on no
/// state at all would be another game.
pub fn team_ready(pursuer: bool, obs: &Observation, team: &TeamHistory) -> bool {
    !pursuer || obs.tick == 0 || obs.game_over == 1 || team.holds(obs.tick - 1)
}

/// The latest team states a pursuer received, by tick. A restarted world publishes the tick in
/// flight again, and a pursuer must answer it as before, on the team state of k−1 — not on the
/// state of k that the coordinator relayed before the world died.
#[derive(Debug, Clone, Default)]
pub struct TeamHistory {
    states: VecDeque<TeamState>,
}

impl TeamHistory {
    /// Team states kept (the world never goes back more than the tick in flight).
    const KEPT: usize = 4;

    /// Keep `state` (a newer copy of the same tick replaces the older).
    pub fn push(&mut self, state: TeamState) {
        self.states.retain(|kept| kept.tick != state.tick);
        if self.states.len() == Self::KEPT {
            self.states.pop_front();
        }
        self.states.push_back(state);
    }

    /// The newest tick held.
    pub fn latest_tick(&self) -> Option<u64> {
        self.states.iter().map(|s| s.tick).max()
    }

    /// Whether the state of `tick` is held.
    pub fn holds(&self, tick: u64) -> bool {
        self.states.iter().any(|s| s.tick == tick)
    }

    /// The team state a pursuer decides observation tick `tick` on: the one of tick k−1, else
    /// an empty one.
    pub fn input_for(&self, tick: u64) -> TeamState {
        self.states
            .iter()
            .find(|s| s.tick + 1 == tick)
            .copied()
            .unwrap_or_default()
    }
}

/// Keep team message `m` among the two of the newest ticks sent, older first: a tick answered
/// again (a restarted world's) replaces its own copy, a newer one pushes the oldest out.
pub fn keep_last_two(last: &mut [Option<TeamMessage>; 2], m: TeamMessage) {
    let mut all = [last[0], last[1], Some(m)];
    for kept in &mut all[..2] {
        if kept.is_some_and(|k| k.tick == m.tick) {
            *kept = None;
        }
    }
    // Nothing sorts first: the two newest ticks are the last two.
    all.sort_by_key(|slot| slot.map(|k| k.tick));
    *last = [all[1], all[2]];
}

/// Where the messages that reach an agent go; a transport's wait hands them over as they come
/// and ends once [`AgentInbox::ready`] holds.
pub trait AgentInbox {
    /// The world's observation, received at `received_ns` (the driver's clock: it is also
    /// the time the observation came, for a patience that runs from it).
    fn observation(&mut self, obs: Observation, received_ns: Nanos);
    /// Whether an observation is in (frames are read only then, so that a frame's read time
    /// is never counted in the observation's hop).
    fn has_observation(&self) -> bool;
    /// The sensor frame, read whole.
    fn frame(&mut self, frame: FrameRead);
    /// The coordinator's team state (or its hello).
    fn team(&mut self, state: TeamState);
    /// The team channel is gone (its peer closed at the end of the game): stop waiting for it.
    fn team_closed(&mut self);
    /// Whether the agent can answer now without waiting for more (a patience for the team
    /// state, under `stall`, is [`AgentMachine::poll`]'s to judge).
    fn ready(&self) -> bool;
}

/// How an agent is set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgentConfig {
    /// Its robot index (0 the evader, 1..=3 the pursuers).
    pub index: u8,
    /// It reads team states (a pursuer).
    pub pursuer: bool,
    /// It reads sensor frames.
    pub frames: bool,
    /// Its hellos are messages, repeated until the world answers (a transport whose
    /// connection is the hello says no).
    pub says_hello: bool,
    /// Bounds the wait for the next observation (a world that never comes).
    pub idle: Nanos,
    /// If set (the `stall` policy), bounds the wait of a pursuer for the team state once its
    /// observation has come: after it, the pursuer decides on its own observations alone.
    pub team_patience: Option<Nanos>,
}

/// What to do next ([`AgentMachine::poll`]).
// Handed over by value once per step and never stored: boxing the messages would allocate on
// every tick to save a copy of bytes that are copied anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AgentStep {
    /// Nothing to do before something arrives or this time comes.
    Wait(Nanos),
    /// Say hello: this command to the world and, a pursuer, this team message to the
    /// coordinator.
    Hello(WheelCommand, Option<TeamMessage>),
    /// A restarted coordinator said hello: send it these team messages again, in order.
    Resend([Option<TeamMessage>; 2]),
    /// Answer the tick: the team message first (with the state it was decided on), then the
    /// command.
    Answer(Answer),
    /// The agent's run is over.
    Exit(AgentExit),
}

/// An agent's answer to one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Answer {
    /// The tick answered.
    pub tick: u64,
    /// A pursuer's team message and the team state it decided on (an empty one, `valid` 0,
    /// when it had none): sent before the command (see [`AgentMachine::poll`]).
    pub team: Option<(TeamMessage, TeamState)>,
    /// The command (the driver fills in its benchmark stamps).
    pub command: WheelCommand,
    /// When the observation came (the driver's clock).
    pub obs_received_ns: u64,
    /// The sensor frame of this tick, if one was read.
    pub frame: Option<FrameRead>,
    /// Whether this is the first answer since the world answered the hello (the first wait,
    /// said hello on a timer, is not a lockstep wait: the driver does not count it).
    pub first: bool,
}

/// An agent's lockstep state between the messages it receives.
#[derive(Debug, Clone)]
pub struct AgentMachine {
    config: AgentConfig,
    /// A pursuer whose team channel is still open.
    reads_team: bool,
    /// The observation to answer, and when it came.
    latest: Option<(Observation, Nanos)>,
    /// When the first observation not yet answered came (a patience runs from it).
    observed_at: Nanos,
    /// The last `Wait` was computed with the observation in (so it ends by the patience):
    /// until then a transport's wait must end on the observation itself.
    patience_armed: bool,
    frame: Option<FrameRead>,
    team: TeamHistory,
    last_tick: Option<u64>,
    /// A (restarted) coordinator said hello: it needs this pursuer's last team messages again.
    coordinator_hello: bool,
    /// The last two team messages sent, older first.
    last_teams: [Option<TeamMessage>; 2],
    /// Whether the world has answered (over a transport whose connection is the hello, from
    /// the start).
    greeted: bool,
    last_hello: Option<Nanos>,
    /// When the wait for the next observation gives up.
    idle_until: Nanos,
}

impl AgentMachine {
    /// An agent before its first observation, at `now`.
    pub fn new(config: AgentConfig, now: Nanos) -> AgentMachine {
        AgentMachine {
            config,
            reads_team: config.pursuer,
            latest: None,
            observed_at: now,
            patience_armed: false,
            frame: None,
            team: TeamHistory::default(),
            last_tick: None,
            coordinator_hello: false,
            last_teams: [None, None],
            greeted: !config.says_hello,
            last_hello: None,
            idle_until: now.saturating_add(config.idle),
        }
    }

    /// Whether the agent reads sensor frames.
    pub fn reads_frames(&self) -> bool {
        self.config.frames
    }

    /// Whether the agent reads team states (a pursuer whose team channel is open).
    pub fn reads_team(&self) -> bool {
        self.reads_team
    }

    /// Whether a pursuer goes on without the team state after a patience (`stall`).
    pub fn has_team_patience(&self) -> bool {
        self.config.team_patience.is_some()
    }

    /// The newest tick answered.
    pub fn last_tick(&self) -> Option<u64> {
        self.last_tick
    }

    /// Whether the stall patience for the team state has run out at `now`.
    fn given_up_on_team(&self, now: Nanos) -> bool {
        match (self.config.team_patience, &self.latest) {
            (Some(p), Some(_)) => now >= self.observed_at.saturating_add(p),
            _ => false,
        }
    }

    fn ready_at(&self, now: Nanos) -> bool {
        if self.coordinator_hello {
            return true;
        }
        let Some((o, _)) = &self.latest else {
            return false;
        };
        let team_ready = team_ready(self.reads_team, o, &self.team) || self.given_up_on_team(now);
        let frame_ready = o.sensor_bytes == 0
            || !self.config.frames
            || o.game_over == 1
            || self.frame.is_some_and(|f| f.tick == o.tick);
        team_ready && frame_ready
    }

    /// What to do next at `now`, deciding with `decide` if the tick's inputs are in.
    ///
    /// The team message goes out before the command: the command lets the world move on to
    /// k+1, after which a pursuer killed and restarted is handed observation k+1 and can never
    /// make its team message of k again, so a coordinator still waiting for it would hold the
    /// team state of k (which every pursuer needs for k+1) for good under `pause`. Sent first,
    /// a kill before the command leaves the world at k: the restarted pursuer answers k again,
    /// identically (its duplicate team message is dropped).
    pub fn poll(&mut self, now: Nanos, decide: &mut Decide) -> AgentStep {
        if std::mem::take(&mut self.coordinator_hello) {
            // Two, older first: a coordinator killed while its state of k went out may have
            // got it to some pursuers only; one of those may have gone on to k+1 while the
            // others wait for the state of k, which needs that pursuer's message of k.
            return AgentStep::Resend(self.last_teams);
        }
        if self.ready_at(now) {
            if let Some(step) = self.answer(now, decide) {
                return step;
            }
        }
        if !self.greeted && self.last_hello.is_none_or(|t| now >= t + HELLO_EVERY) {
            self.last_hello = Some(now);
            let hello = WheelCommand {
                version: PROTOCOL_VERSION,
                agent: self.config.index,
                tick: HELLO_TICK,
                ..WheelCommand::default()
            };
            let team_hello = self.config.pursuer.then_some(TeamMessage {
                version: PROTOCOL_VERSION,
                from: self.config.index,
                tick: HELLO_TICK,
                ..TeamMessage::default()
            });
            return AgentStep::Hello(hello, team_hello);
        }
        if now >= self.idle_until {
            return AgentStep::Exit(AgentExit::Idle);
        }
        self.patience_armed = self.latest.is_some();
        AgentStep::Wait(self.wake_by(now))
    }

    /// When a wait should end to look again: the idle limit; until the first observation, the
    /// next hello; a pursuer with a patience for the team state, when it runs out.
    fn wake_by(&self, now: Nanos) -> Nanos {
        let mut by = self.idle_until;
        if let (false, Some(t)) = (self.greeted, self.last_hello) {
            by = by.min(t + HELLO_EVERY);
        }
        if let (true, Some(p), true) = (
            self.reads_team,
            self.config.team_patience,
            self.latest.is_some(),
        ) {
            by = by.min(self.observed_at.saturating_add(p).max(now));
        }
        by
    }

    fn answer(&mut self, now: Nanos, decide: &mut Decide) -> Option<AgentStep> {
        let greeted_before = std::mem::replace(&mut self.greeted, true);
        let (obs, received_ns) = self.latest.take()?;
        self.idle_until = now.saturating_add(self.config.idle);
        if obs.game_over == 1 {
            return Some(AgentStep::Exit(AgentExit::GameOver));
        }
        let team_in = self.team.input_for(obs.tick);
        let (command, msg) = decide(&obs, &team_in);
        let team = msg.filter(|_| self.reads_team).map(|m| {
            keep_last_two(&mut self.last_teams, m);
            (m, team_in)
        });
        self.last_tick = Some(obs.tick);
        Some(AgentStep::Answer(Answer {
            tick: obs.tick,
            team,
            command,
            obs_received_ns: received_ns,
            frame: self.frame.filter(|f| f.tick == obs.tick),
            first: !greeted_before,
        }))
    }
}

impl AgentInbox for AgentMachine {
    fn observation(&mut self, o: Observation, received_ns: Nanos) {
        // An older tick than the one answered is a duplicate, but the game-over observation
        // always counts.
        if o.version == PROTOCOL_VERSION
            && self
                .last_tick
                .is_none_or(|t| o.tick >= t || o.game_over == 1)
        {
            // A newer copy replaces the one waiting; the patience runs from the first.
            if self.latest.is_none() {
                self.observed_at = received_ns;
                self.patience_armed = false;
            }
            self.latest = Some((o, received_ns));
        }
    }

    fn has_observation(&self) -> bool {
        self.latest.is_some()
    }

    fn frame(&mut self, frame: FrameRead) {
        self.frame = Some(frame);
    }

    fn team(&mut self, s: TeamState) {
        if s.version != PROTOCOL_VERSION {
            return;
        }
        if s.tick == HELLO_TICK {
            self.coordinator_hello = self.config.pursuer;
        } else if s.valid == 1 {
            self.team.push(s);
        }
    }

    fn team_closed(&mut self) {
        self.reads_team = false;
    }

    fn ready(&self) -> bool {
        // Without a clock: the patience is judged by `poll`. A wait that began before the
        // observation came ends on it, so that `poll` arms the patience (else the wait would
        // run to the idle limit, and under `stall` the world would step without this robot).
        let must_arm = self.config.team_patience.is_some()
            && self.reads_team
            && self.latest.is_some()
            && !self.patience_armed;
        self.ready_at(0) || must_arm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(pursuer: bool) -> AgentConfig {
        AgentConfig {
            index: 1,
            pursuer,
            frames: false,
            says_hello: true,
            idle: 1_000 * crate::MS,
            team_patience: None,
        }
    }

    fn observation(tick: u64) -> Observation {
        Observation {
            version: PROTOCOL_VERSION,
            agent: 1,
            tick,
            ..Observation::default()
        }
    }

    fn team_state(tick: u64) -> TeamState {
        TeamState {
            version: PROTOCOL_VERSION,
            tick,
            valid: 1,
            ..TeamState::default()
        }
    }

    fn team_message(tick: u64, sent_ns: u64) -> TeamMessage {
        TeamMessage {
            version: PROTOCOL_VERSION,
            from: 1,
            tick,
            sent_ns,
            ..TeamMessage::default()
        }
    }

    fn decide(o: &Observation, _: &TeamState) -> (WheelCommand, Option<TeamMessage>) {
        let cmd = WheelCommand {
            version: PROTOCOL_VERSION,
            agent: 1,
            tick: o.tick,
            ..WheelCommand::default()
        };
        (cmd, Some(team_message(o.tick, 0)))
    }

    /// The two newest ticks' messages are kept, older first; a tick answered again replaces
    /// its own copy; an older tick than both is not kept.
    #[test]
    fn a_pursuer_keeps_its_team_messages_of_the_two_newest_ticks() {
        let mut last = [None, None];
        let kept = |last: &[Option<TeamMessage>; 2]| last.map(|m| m.map(|m| (m.tick, m.sent_ns)));
        keep_last_two(&mut last, team_message(4, 1));
        assert_eq!(kept(&last), [None, Some((4, 1))]);
        keep_last_two(&mut last, team_message(5, 2));
        assert_eq!(kept(&last), [Some((4, 1)), Some((5, 2))]);
        keep_last_two(&mut last, team_message(5, 3));
        assert_eq!(kept(&last), [Some((4, 1)), Some((5, 3))]);
        keep_last_two(&mut last, team_message(6, 4));
        assert_eq!(kept(&last), [Some((5, 3)), Some((6, 4))]);
        keep_last_two(&mut last, team_message(5, 5));
        assert_eq!(kept(&last), [Some((5, 5)), Some((6, 4))]);
        keep_last_two(&mut last, team_message(3, 6));
        assert_eq!(kept(&last), [Some((5, 5)), Some((6, 4))]);
    }

    /// Until the first observation an agent says hello every [`HELLO_EVERY`], and waits in
    /// between; it answers once the observation is in.
    #[test]
    fn an_agent_says_hello_until_its_first_observation() {
        let mut m = AgentMachine::new(config(false), 0);
        let mut d = decide;
        assert!(matches!(m.poll(0, &mut d), AgentStep::Hello(h, None) if h.tick == HELLO_TICK));
        assert_eq!(m.poll(1, &mut d), AgentStep::Wait(HELLO_EVERY));
        assert!(matches!(m.poll(HELLO_EVERY, &mut d), AgentStep::Hello(..)));
        m.observation(observation(0), HELLO_EVERY + 5);
        match m.poll(HELLO_EVERY + 6, &mut d) {
            AgentStep::Answer(a) => {
                assert_eq!(
                    (a.tick, a.first, a.obs_received_ns),
                    (0, true, HELLO_EVERY + 5)
                )
            }
            other => panic!("expected an answer, got {other:?}"),
        }
        // Greeted: no more hellos, only the idle limit.
        assert_eq!(
            m.poll(HELLO_EVERY + 7, &mut d),
            AgentStep::Wait(HELLO_EVERY + 6 + 1_000 * crate::MS)
        );
    }

    /// A pursuer answers tick k only with the team state of k−1, on that state.
    #[test]
    fn a_pursuer_waits_for_the_team_state_of_the_tick_before() {
        let mut m = AgentMachine::new(config(true), 0);
        let mut d = decide;
        m.observation(observation(0), 1);
        assert!(matches!(m.poll(1, &mut d), AgentStep::Answer(a) if a.tick == 0));
        m.observation(observation(1), 2);
        assert!(!m.ready());
        assert!(matches!(m.poll(2, &mut d), AgentStep::Wait(_)));
        m.team(team_state(0));
        assert_decides_on(&mut m, 3, 0);
    }

    /// `m` answers at `now`, on the team state of `tick`.
    fn assert_decides_on(m: &mut AgentMachine, now: Nanos, tick: u64) {
        match m.poll(now, &mut decide) {
            AgentStep::Answer(a) => assert_eq!(a.team.map(|(_, s)| s.tick), Some(tick)),
            other => panic!("expected an answer, got {other:?}"),
        }
    }

    /// A restarted pursuer handed observation k may get the relay of k before the reply's
    /// k−1: it waits for k−1 and decides on it.
    #[test]
    fn a_pursuer_waits_for_the_state_of_k_minus_1_even_with_a_newer_one() {
        let mut m = AgentMachine::new(config(true), 0);
        let mut d = decide;
        m.observation(observation(7), 1);
        m.team(team_state(7));
        assert!(matches!(
            m.poll(2, &mut d),
            AgentStep::Hello(..) | AgentStep::Wait(_)
        ));
        assert!(!m.ready(), "the state of 6 has not come");
        m.team(team_state(6));
        assert_decides_on(&mut m, 3, 6);
    }

    /// Under `stall`, a wait that began before the observation came ends on it: the
    /// patience runs from the observation, and only `poll` can arm it.
    #[test]
    fn under_stall_an_observation_ends_the_wait_to_arm_the_patience() {
        let mut m = AgentMachine::new(
            AgentConfig {
                team_patience: Some(10),
                ..config(true)
            },
            0,
        );
        let mut d = decide;
        m.observation(observation(0), 0);
        assert!(matches!(m.poll(0, &mut d), AgentStep::Answer(_)));
        assert!(matches!(
            m.poll(1, &mut d),
            AgentStep::Hello(_, _) | AgentStep::Wait(_)
        ));
        assert!(!m.ready(), "nothing to look at");
        m.observation(observation(5), 100);
        assert!(m.ready(), "the wait must end to arm the patience");
        assert_eq!(m.poll(101, &mut d), AgentStep::Wait(110));
        assert!(!m.ready(), "armed: the wait may run to the patience");
    }

    /// Under `stall` a pursuer goes on without the team state once its patience (from the
    /// observation) has run out, and its wait ends by then.
    #[test]
    fn under_stall_a_pursuer_gives_up_on_the_team_state_after_its_patience() {
        let mut m = AgentMachine::new(
            AgentConfig {
                team_patience: Some(10),
                ..config(true)
            },
            0,
        );
        let mut d = decide;
        m.observation(observation(0), 0);
        assert!(matches!(m.poll(0, &mut d), AgentStep::Answer(_)));
        m.observation(observation(5), 100);
        assert_eq!(m.poll(101, &mut d), AgentStep::Wait(110));
        assert!(matches!(m.poll(110, &mut d), AgentStep::Answer(a) if a.tick == 5));
    }

    /// A coordinator's hello is answered with the pursuer's last two team messages, older
    /// first: a pursuer that went on to k+1 (its predecessor's state of k reached it and not
    /// the others) must give the successor its message of k too, or the state of k the others
    /// wait for can never be made.
    #[test]
    fn a_coordinators_hello_is_answered_with_the_last_two_team_messages_older_first() {
        let mut m = AgentMachine::new(config(true), 0);
        let mut d = decide;
        for tick in 0..3 {
            if tick > 0 {
                m.team(team_state(tick - 1));
            }
            m.observation(observation(tick), tick);
            assert!(
                matches!(m.poll(tick, &mut d), AgentStep::Answer(_)),
                "tick {tick}"
            );
        }
        m.team(TeamState {
            version: PROTOCOL_VERSION,
            tick: HELLO_TICK,
            ..TeamState::default()
        });
        match m.poll(10, &mut d) {
            AgentStep::Resend(two) => {
                assert_eq!(two.map(|m| m.map(|m| m.tick)), [Some(1), Some(2)])
            }
            other => panic!("expected the resend, got {other:?}"),
        }
    }

    /// The game-over observation ends the agent; an older tick than the last answered is a
    /// duplicate and not answered again.
    #[test]
    fn game_over_ends_and_older_ticks_are_dropped() {
        let mut m = AgentMachine::new(config(false), 0);
        let mut d = decide;
        m.observation(observation(3), 0);
        assert!(matches!(m.poll(0, &mut d), AgentStep::Answer(_)));
        m.observation(observation(2), 1);
        assert!(!m.has_observation());
        m.observation(
            Observation {
                game_over: 1,
                ..observation(2)
            },
            2,
        );
        assert_eq!(m.poll(2, &mut d), AgentStep::Exit(AgentExit::GameOver));
    }
}
