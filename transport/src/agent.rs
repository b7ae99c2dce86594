//! The agent side of the lockstep tick, for the evader and the pursuers alike, written once
//! for every transport ([`lockstep`] over some [`AgentPorts`]).
//!
//! An agent hears its own observations only (never the ground truth), waits for observation k
//! (pursuers also for the team state of k−1), decides, and sends its command k (pursuers also
//! their team message k). Until its first observation it repeats a hello (on transports whose
//! hellos are messages) so the world knows it is up.
//!
//! With a sensor frame (`--sensor-bytes`), the agent also waits for the frame of tick k, reads
//! it whole and returns its checksum. Every command carries the agent's benchmark stamps
//! (observation in, frame read, command out, CPU time), which the world turns into the per-hop
//! latencies of the game benchmark. The iceoryx2 ports are [`crate::ipc_agent`], the
//! Unix-socket ports [`crate::uds`].

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use pegsim_interfaces::{
    Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK, PROTOCOL_VERSION,
};

use crate::clock::{now_ns, process_cpu_ns};
use crate::{sensor, TransportError, WaitOutcome, WaitStats, POLL};

/// The bit of [`WheelCommand::reserved`] an agent sets when its wait for the tick's
/// observation (and team state) moved on without a wake-up (on the rescue look,
/// [`crate::RESCUE`]): the world counts such ticks (`advanced_by_poll`). The game never reads
/// it.
pub const POLLED: u8 = 1;

/// The bit of [`WheelCommand::reserved`] an agent sets when, besides [`POLLED`], its wait
/// found a notification in its listener that no wake-up had delivered (a lost wake-up; see
/// [`WaitStats::pending_after_poll`]). The world names who in `lost_wakeups_by`.
pub const FOUND_PENDING: u8 = 2;

/// The bit of [`WheelCommand::reserved`] an agent sets when one of its notifications since its
/// last command took longer than the poll inside `notify` ([`crate::slow_wakes`]): the world
/// counts them by sender (`slow_notifies_by`), beside the lost wake-ups they may explain.
pub const SLOW_NOTIFY: u8 = 4;

/// Where an agent puts, in [`WheelCommand::reserved`], how many of its wake-ups while waiting
/// for the tick were in vain (woken, but still not ready: e.g. a pursuer woken by its
/// observation before the team state came), saturating at [`IN_VAIN_MAX`]: bits 3-5. The
/// world totals them by agent (`woken_in_vain_by`); the game never reads them.
pub const IN_VAIN_SHIFT: u8 = 3;

/// The largest in-vain count a command carries (three bits).
pub const IN_VAIN_MAX: u8 = 7;

/// The in-vain wake-ups a command reports ([`IN_VAIN_SHIFT`]).
pub fn woken_in_vain(cmd: &WheelCommand) -> u8 {
    (cmd.reserved >> IN_VAIN_SHIFT) & IN_VAIN_MAX
}

/// How often an agent repeats its hello until the world answers.
const HELLO_EVERY: Duration = Duration::from_millis(50);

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
#[derive(Debug, Clone, Copy)]
pub struct FrameRead {
    /// The frame's tick.
    pub tick: u64,
    /// Its checksum ([`sensor::checksum`]).
    pub sum: u64,
    /// When it had been read (`CLOCK_MONOTONIC` ns).
    pub done_ns: u64,
}

impl FrameRead {
    /// Read the frame of `tick` in `bytes` whole (its checksum), stamped when done.
    pub fn read(tick: u64, bytes: &[u8]) -> FrameRead {
        let sum = sensor::checksum(bytes);
        FrameRead {
            tick,
            sum,
            done_ns: now_ns(),
        }
    }
}

/// Fill in a command's benchmark stamps and sensor checksum right before it is sent:
/// `received_ns` is when observation k came in, `frame` the frame of tick k (if any).
pub fn stamp_command(cmd: &mut WheelCommand, received_ns: u64, frame: Option<FrameRead>) {
    cmd.obs_received_ns = received_ns;
    cmd.sensor_done_ns = frame.map_or(received_ns, |f| f.done_ns.max(received_ns));
    cmd.sensor_sum = frame.map_or(0, |f| f.sum);
    cmd.cpu_ns = process_cpu_ns();
    cmd.sent_ns = now_ns();
}

/// Whether an agent (`pursuer`: one that reads team states) can answer `obs`, having the team
/// state of tick `team_tick`: pursuers decide on the team state of k−1 (none exists before
/// tick 1), and nobody answers the game-over observation.
pub fn team_ready(pursuer: bool, obs: &Observation, team_tick: Option<u64>) -> bool {
    !pursuer || obs.tick == 0 || obs.game_over == 1 || team_tick.is_some_and(|t| t + 1 >= obs.tick)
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

/// What the agent's lockstep makes of the messages that arrive during a wait.
pub trait AgentInbox {
    /// The world's observation, received at `received_ns`.
    fn observation(&mut self, obs: Observation, received_ns: u64);
    /// Whether an observation is in (frames are read only then, so that a frame's read time
    /// is never counted in the observation's hop).
    fn has_observation(&self) -> bool;
    /// The sensor frame, read whole.
    fn frame(&mut self, frame: FrameRead);
    /// The coordinator's team state.
    fn team(&mut self, state: TeamState);
    /// The team channel is gone (its peer closed at the end of the game): stop waiting for it.
    fn team_closed(&mut self);
    /// Whether what the wait is for has come.
    fn ready(&self) -> bool;
}

/// What an agent sends, through whichever transport: what [`Lockstep`] answers with.
pub trait AgentOutbox {
    /// Say hello: a hello command to the world and, for a pursuer, a hello team message to
    /// the coordinator (which answers with the last team state, relayed before it existed).
    fn send_hello(
        &mut self,
        hello: &WheelCommand,
        team_hello: Option<&TeamMessage>,
    ) -> Result<(), TransportError> {
        self.send_command(hello)?;
        match team_hello {
            Some(m) => self.send_team(m),
            None => Ok(()),
        }
    }

    /// Send the command of the tick and wake the world.
    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError>;

    /// Send the pursuer's team message and wake the coordinator.
    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError>;

    /// Send the pursuer's team message of the tick, decided on the team state `decided_on`
    /// (an empty one, `valid` 0, when it had none), which goes out before its command (see
    /// [`Lockstep::answer`]); a transport whose wake-up is apart from its data may wake the
    /// coordinator only after the command ([`AgentOutbox::send_command`] next), so that the
    /// world is woken first — the message is in the coordinator's queue either way. By
    /// default [`AgentOutbox::send_team`]. (Over Zenoh the command also carries both to the
    /// world, which hands them on when a coordinator says hello: services/world's `zenoh`.)
    fn send_team_before_command(
        &mut self,
        msg: &TeamMessage,
        _decided_on: &TeamState,
    ) -> Result<(), TransportError> {
        self.send_team(msg)
    }

    /// (A pursuer, before it sends what tick `tick` needs) Its wait for `tick` needs `inputs`
    /// messages (the observation and the team state): a transport that can may then wake it
    /// once, for the last of them.
    fn expect_inputs(&mut self, _tick: u64, _inputs: u32) {}
}

/// What a transport gives an agent's [`lockstep`]: its outbox, and a wait for what comes.
pub trait AgentPorts: AgentOutbox {
    /// Block until `inbox.ready()` holds or `until` passes, handing over what arrived from the
    /// world and the coordinator (only from them).
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn AgentInbox,
    ) -> Result<WaitOutcome, TransportError>;

    /// Whether this agent reads team states (a pursuer).
    fn has_team(&self) -> bool;

    /// Whether this agent reads sensor frames.
    fn has_frames(&self) -> bool;

    /// The process's wait-up accounting so far, for transports that keep one.
    fn wait_stats(&self) -> Option<WaitStats> {
        None
    }

    /// Whether the agent's hellos are messages (repeated until the world answers) and it
    /// survives a restart of its peers; a transport whose connection is the hello says no.
    fn says_hello(&self) -> bool {
        true
    }
}

/// An agent's state between waits.
struct Tick {
    pursuer: bool,
    frames: bool,
    latest: Option<(Observation, u64)>,
    frame: Option<FrameRead>,
    team: TeamHistory,
    last_tick: Option<u64>,
    observed_at: Instant,
    team_patience: Option<Duration>,
    /// A (restarted) coordinator said hello: it needs this pursuer's last team messages again.
    coordinator_hello: bool,
}

impl AgentInbox for Tick {
    fn observation(&mut self, o: Observation, received_ns: u64) {
        if o.version == PROTOCOL_VERSION
            && self
                .last_tick
                .is_none_or(|t| o.tick >= t || o.game_over == 1)
        {
            tracing::trace!(tick = o.tick, game_over = o.game_over, "observation");
            if self.latest.is_none() {
                self.observed_at = Instant::now();
            }
            self.latest = Some((o, received_ns));
        } else if o.version != PROTOCOL_VERSION {
            tracing::warn!(version = o.version, "observation refused");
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
            self.coordinator_hello = self.pursuer;
        } else if s.valid == 1 {
            self.team.push(s);
        }
    }

    fn team_closed(&mut self) {
        self.pursuer = false;
    }

    fn ready(&self) -> bool {
        if self.coordinator_hello {
            return true;
        }
        let Some((o, _)) = &self.latest else {
            return false;
        };
        let given_up = self
            .team_patience
            .is_some_and(|p| self.observed_at.elapsed() >= p);
        let team_ready = team_ready(self.pursuer, o, self.team.latest_tick()) || given_up;
        let frame_ready = o.sensor_bytes == 0
            || !self.frames
            || o.game_over == 1
            || self.frame.is_some_and(|f| f.tick == o.tick);
        team_ready && frame_ready
    }
}

/// How long an agent waits, whatever its transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patience {
    /// Bounds the wait for the next observation (a world that never comes).
    pub idle: Duration,
    /// If set (the `stall` policy), bounds the wait of a pursuer for the team state once its
    /// observation has come: after it, the pursuer decides on its own observations alone.
    pub team: Option<Duration>,
}

/// An agent's side of the lockstep between its waits: what has come in, and what the agent
/// answers once it has all it needs. [`lockstep`] drives it with blocking waits; a transport
/// that delivers on threads of its own may drive it there instead, answering in the callback
/// that completes a tick's inputs (`pegsim_process::zenoh_agent`).
pub struct Lockstep {
    state: Tick,
    hello: WheelCommand,
    team_hello: Option<TeamMessage>,
    /// The last two team messages sent, older first, for a coordinator that restarts before
    /// relaying them (see [`Lockstep::answer`]).
    last_teams: [Option<TeamMessage>; 2],
    slow_wakes_reported: u64,
    /// Whether the world has answered (over a transport whose connection is the hello, from
    /// the start).
    greeted: bool,
    last_hello: Option<Instant>,
}

impl Lockstep {
    /// Agent `index`'s lockstep before its first observation: `pursuer` reads team states,
    /// `frames` sensor frames; `says_hello` as [`AgentPorts::says_hello`].
    pub fn new(
        index: u8,
        pursuer: bool,
        frames: bool,
        says_hello: bool,
        patience: Patience,
    ) -> Lockstep {
        Lockstep {
            state: Tick {
                pursuer,
                frames,
                latest: None,
                frame: None,
                team: TeamHistory::default(),
                last_tick: None,
                observed_at: Instant::now(),
                team_patience: patience.team,
                coordinator_hello: false,
            },
            hello: WheelCommand {
                version: PROTOCOL_VERSION,
                agent: index,
                tick: HELLO_TICK,
                ..WheelCommand::default()
            },
            team_hello: pursuer.then_some(TeamMessage {
                from: index,
                tick: HELLO_TICK,
                ..TeamMessage::default()
            }),
            last_teams: [None, None],
            slow_wakes_reported: crate::slow_wakes(),
            greeted: !says_hello,
            last_hello: None,
        }
    }

    /// Where the messages that arrive go.
    pub fn inbox(&mut self) -> &mut dyn AgentInbox {
        &mut self.state
    }

    /// Whether the agent has what it needs to answer ([`Lockstep::answer`]).
    pub fn ready(&self) -> bool {
        self.state.ready()
    }

    /// Whether the agent reads sensor frames.
    pub fn reads_frames(&self) -> bool {
        self.state.frames
    }

    /// Say hello (again) if the world has not answered yet and the last hello is
    /// [`HELLO_EVERY`] old.
    pub fn hello_if_due<O: AgentOutbox + ?Sized>(
        &mut self,
        ports: &mut O,
    ) -> Result<(), TransportError> {
        if !self.greeted && self.last_hello.is_none_or(|t| t.elapsed() >= HELLO_EVERY) {
            self.last_hello = Some(Instant::now());
            ports.send_hello(&self.hello, self.team_hello.as_ref())?;
        }
        Ok(())
    }

    /// When a wait that may go on until `until` should end to look again: until the first
    /// observation, for the next hello; after it, only at `until` — but a pursuer with a
    /// patience for the team state (`stall`) looks every poll, since its patience runs from an
    /// observation that may come in the middle of a wait.
    pub fn look_again_by(&self, until: Instant) -> Instant {
        match self.last_hello {
            _ if self.state.pursuer && self.state.team_patience.is_some() => {
                (Instant::now() + POLL).min(until)
            }
            Some(t) if !self.greeted => (t + HELLO_EVERY).min(until),
            _ => until,
        }
    }

    /// Answer what has come, once [`Lockstep::ready`] holds: the command of the tick (and a
    /// pursuer's team message before it), or a restarted coordinator's last team message.
    /// `waited` is the transport's wait accounting when the wait for this tick began and
    /// when it ended, if it keeps one. Returns the agent's end, if the game is over for it.
    pub fn answer<O: AgentOutbox + ?Sized>(
        &mut self,
        ports: &mut O,
        decide: &mut Decide,
        waited: Option<(WaitStats, WaitStats)>,
    ) -> Result<Option<AgentExit>, TransportError> {
        let state = &mut self.state;
        // The world does not wait for the team state (the pursuers do), so a coordinator that
        // died before relaying tick k−1 would hold the game for good: when its successor says
        // hello, each pursuer sends it its last team messages again — the last two, older
        // first. One would do for a coordinator that died between relays; but one killed while
        // its state of k went out may have got it to some pursuers only, and one of those may
        // have gone on to k+1 (its last message k+1) while the others wait for the state of k,
        // which needs that pursuer's message of k: with one message the successor could never
        // make it, and `pause` held for good.
        if std::mem::take(&mut state.coordinator_hello) {
            for m in self.last_teams.iter().flatten() {
                ports.send_team(m)?;
            }
            return Ok(None);
        }
        // The first observation is waited for while saying hello on a timer: it is not a
        // lockstep wait, so it is not counted.
        let greeted_before = std::mem::replace(&mut self.greeted, true);
        let Some((obs, received_ns)) = state.latest.take() else {
            return Ok(None);
        };
        if obs.game_over == 1 {
            return Ok(Some(AgentExit::GameOver));
        }
        let team_in = state.team.input_for(obs.tick);
        let (mut cmd, msg) = decide(&obs, &team_in);
        // The team message goes out before the command: the command lets the world move on
        // to k+1, after which a pursuer killed and restarted is handed observation k+1 and can
        // never make its team message of k again, so a coordinator still waiting for it would
        // hold the team state of k (which every pursuer needs for k+1) for good under `pause`.
        // Sent first, a kill before the command leaves the world at k: the restarted pursuer
        // answers k again, identically (its duplicate team message is dropped).
        if state.pursuer && state.team_patience.is_none() {
            // Before the team message: the team state it leads to is one of tick k+1's two
            // inputs, and either may come as soon as the messages of k are out. (Not with a
            // patience for the team state, `stall`: a pursuer may then go on without it, and
            // looks at its inputs every poll anyway; with the count there, a restarted
            // coordinator took up to a patience to be back in some drills, against about a
            // millisecond without — not explained, so not done.)
            ports.expect_inputs(obs.tick + 1, 2);
        }
        if let Some(mut m) = msg.filter(|_| state.pursuer) {
            m.sent_ns = now_ns();
            ports.send_team_before_command(&m, &team_in)?;
            keep_last_two(&mut self.last_teams, m);
        }
        stamp_command(
            &mut cmd,
            received_ns,
            state.frame.filter(|f| f.tick == obs.tick),
        );
        // The tick's own waits, as the transport counted them (none before the greeting).
        if let (true, Some((before, after))) = (greeted_before, waited) {
            let in_vain = after.woken_in_vain.saturating_sub(before.woken_in_vain);
            cmd.reserved |= (in_vain.min(u64::from(IN_VAIN_MAX)) as u8) << IN_VAIN_SHIFT;
            if let Some(lost) = after.advanced_by_poll_since(&before) {
                cmd.reserved |= POLLED;
                if lost {
                    cmd.reserved |= FOUND_PENDING;
                }
            }
        }
        let slow_wakes = crate::slow_wakes();
        if slow_wakes > self.slow_wakes_reported {
            cmd.reserved |= SLOW_NOTIFY;
            self.slow_wakes_reported = slow_wakes;
        }
        ports.send_command(&cmd)?;
        state.last_tick = Some(obs.tick);
        Ok(None)
    }
}

/// Keep team message `m` among the two of the newest ticks sent, older first: a tick answered
/// again (a restarted world's) replaces its own copy, a newer one pushes the oldest out.
fn keep_last_two(last: &mut [Option<TeamMessage>; 2], m: TeamMessage) {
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

/// Play agent `index`'s side of the lockstep over `ports` until the game ends, waiting as
/// `patience` says.
pub fn lockstep<P: AgentPorts>(
    ports: &mut P,
    index: u8,
    patience: Patience,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    let mut step = Lockstep::new(
        index,
        ports.has_team(),
        ports.has_frames(),
        ports.says_hello(),
        patience,
    );
    loop {
        let until = Instant::now() + patience.idle;
        let before = ports.wait_stats();
        let outcome = loop {
            step.hello_if_due(ports)?;
            let outcome = ports.wait(step.look_again_by(until), step.inbox())?;
            if outcome != WaitOutcome::TimedOut || Instant::now() >= until {
                break outcome;
            }
        };
        match outcome {
            WaitOutcome::Ready => {}
            WaitOutcome::Terminated => return Ok(AgentExit::Terminated),
            WaitOutcome::Orphaned => return Ok(AgentExit::Orphaned),
            WaitOutcome::GameOver => return Ok(AgentExit::GameOver),
            WaitOutcome::TimedOut => return Ok(AgentExit::Idle),
        }
        let waited = before.zip(ports.wait_stats());
        if let Some(exit) = step.answer(ports, decide, waited)? {
            return Ok(exit);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ports that hand a pursuer observation 0, then the game-over observation, and record
    /// what it sends (hellos left out).
    #[derive(Default)]
    struct Scripted {
        sent: Vec<&'static str>,
        handed: u64,
    }

    impl AgentOutbox for Scripted {
        fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
            if cmd.tick != HELLO_TICK {
                self.sent.push("command");
            }
            Ok(())
        }

        fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
            if msg.tick != HELLO_TICK {
                self.sent.push("team message");
            }
            Ok(())
        }
    }

    impl AgentPorts for Scripted {
        fn wait(
            &mut self,
            _until: Instant,
            inbox: &mut dyn AgentInbox,
        ) -> Result<WaitOutcome, TransportError> {
            let obs = Observation {
                version: PROTOCOL_VERSION,
                agent: 1,
                tick: self.handed,
                game_over: u8::from(self.handed > 0),
                ..Observation::default()
            };
            self.handed += 1;
            inbox.observation(obs, 0);
            Ok(WaitOutcome::Ready)
        }

        fn has_team(&self) -> bool {
            true
        }

        fn has_frames(&self) -> bool {
            false
        }
    }

    /// Pursuer 1's command of `tick`.
    fn command(tick: u64) -> WheelCommand {
        WheelCommand {
            version: PROTOCOL_VERSION,
            agent: 1,
            tick,
            ..WheelCommand::default()
        }
    }

    /// Pursuer 1's team message of `tick`, told apart by `sent_ns`.
    fn team_message(tick: u64, sent_ns: u64) -> TeamMessage {
        TeamMessage {
            version: PROTOCOL_VERSION,
            from: 1,
            tick,
            sent_ns,
            ..TeamMessage::default()
        }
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

    /// Ports that record the ticks of the team messages sent.
    #[derive(Default)]
    struct TeamLog(Vec<u64>);

    impl AgentOutbox for TeamLog {
        fn send_command(&mut self, _cmd: &WheelCommand) -> Result<(), TransportError> {
            Ok(())
        }

        fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
            self.0.push(msg.tick);
            Ok(())
        }
    }

    /// A coordinator's hello is answered with the pursuer's last two team messages, older
    /// first: a pursuer that went on to k+1 (its predecessor's state of k reached it and not
    /// the others) must give the successor its message of k too, or the state of k the others
    /// wait for can never be made.
    #[test]
    fn a_coordinators_hello_is_answered_with_the_last_two_team_messages_older_first() {
        let patience = Patience {
            idle: Duration::from_secs(1),
            team: None,
        };
        let mut step = Lockstep::new(1, true, false, false, patience);
        let mut log = TeamLog::default();
        let mut decide =
            |o: &Observation, _: &TeamState| (command(o.tick), Some(team_message(o.tick, 0)));
        let observation = |tick| Observation {
            version: PROTOCOL_VERSION,
            agent: 1,
            tick,
            ..Observation::default()
        };
        let team_state = |tick| TeamState {
            version: PROTOCOL_VERSION,
            tick,
            valid: 1,
            ..TeamState::default()
        };
        for tick in 0..3 {
            if tick > 0 {
                step.inbox().team(team_state(tick - 1));
            }
            step.inbox().observation(observation(tick), 0);
            assert!(step.ready(), "tick {tick}");
            step.answer(&mut log, &mut decide, None).expect("answers");
        }
        assert_eq!(log.0, [0, 1, 2]);
        step.inbox().team(TeamState {
            version: PROTOCOL_VERSION,
            tick: HELLO_TICK,
            ..TeamState::default()
        });
        assert!(step.ready());
        step.answer(&mut log, &mut decide, None)
            .expect("answers the hello");
        assert_eq!(log.0, [0, 1, 2, 1, 2]);
    }

    /// A pursuer's team message of tick k goes out before its command of k: the command lets
    /// the world move on, after which a restarted pursuer could never send that team message
    /// again (and a `pause` game would hold for good on it).
    #[test]
    fn a_pursuer_sends_its_team_message_before_its_command() {
        let mut ports = Scripted::default();
        let mut decide =
            |o: &Observation, _: &TeamState| (command(o.tick), Some(team_message(o.tick, 0)));
        let patience = Patience {
            idle: Duration::from_secs(1),
            team: None,
        };
        let exit = lockstep(&mut ports, 1, patience, &mut decide).expect("the lockstep runs");
        assert_eq!(exit, AgentExit::GameOver);
        assert_eq!(ports.sent, ["team message", "command"]);
    }
}
