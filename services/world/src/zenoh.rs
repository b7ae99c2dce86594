//! The world's ports over Zenoh (`--transport zenoh`, [`WorldPorts`] for
//! [`crate::lockstep::Lockstep`]): each agent's observation on its own key
//! (`pegsim/<run>/obs/<agent>`, which only that agent subscribes to), ground truth on
//! `pegsim/<run>/truth` for remote monitors (and over iceoryx2 for the local supervisor, as
//! over uds), the commands and the team state in through subscriber callbacks into the
//! world's one [`Mailbox`], and the run's liveliness tokens watched: a process the tick is
//! still waiting for whose token disappears ends the wait at once ([`Waited::Vanished`]), so
//! a lost process is detected within the deadline, not only at it.
//!
//! Fault tolerant like iceoryx2: hellos are messages, a restarted process says hello and is
//! handed its observation again, `pause` holds the clock, `stall` runs on. Unlike iceoryx2,
//! Zenoh delivers a put only to the subscribers the session knows of when it is made, so an
//! agent the tick waits for is also handed its observation again when its subscription
//! reaches the world (matching status) or its token appears: a restarted world's first
//! observations, put before the agents' sessions had reconnected, would otherwise reach nobody.
//! With `--sensor-bytes` each agent's frame goes on `pegsim/<run>/sensor/<agent>` first.
//!
//! **The pursuers' team messages, kept.** A pursuer sends its team message of tick k before
//! its command of k, so that a pursuer killed before the command leaves the world at k and its
//! replacement makes that message again. Over iceoryx2 and uds the message is in the
//! coordinator's queue once the command is in the world's; over Zenoh the two go to two peers
//! by two links, and a pursuer killed as it sent them may get its command to the world and
//! its team message to nobody: the world moves on to k+1, the replacement can never make the
//! message of k, and a coordinator under `pause` holds the team state of k for good (a CI
//! drill hung so). So a pegsim pursuer's command of k carries its team message of k as the
//! sample's Zenoh attachment (one sample: if the command reached the world, the message did),
//! the world keeps each pursuer's last message, and puts them on `team/up` again whenever the
//! coordinator says hello (it does so every 50 ms while a tick is incomplete); the coordinator
//! drops what it has. (The world subscribing to `team/up` did the same at three more
//! messages a tick: loopback tick p50 and CPU a tick +10 % against the build before, where the
//! attachment costs nothing measurable; docs/bench-notes.md.) A command without an attachment
//! (a user's own pursuer) is a command all the same; that pursuer's message is then not kept.
//!
//! **The team state, kept too.** A coordinator killed while its state of k went out over its
//! links may get it to one pursuer and not to the others nor the world: that pursuer moves on
//! to k+1, so its message of k is gone, and its successor can never make the state of k the
//! others wait for (`pause` held for good; reproduced by dropping the state in the world and
//! two pursuers). So the attachment also carries the team state the pursuer decided on (a
//! [`Pair`]), and on a coordinator's hello the world hands on the newest state it has, its own
//! or one a command brought.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use pegsim_interfaces::names::{self, ProcessRole};
use pegsim_interfaces::{
    AgentId, GroundTruth, Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK,
    N_PURSUERS, N_ROBOTS,
};
use pegsim_transport::{launcher_pid, publisher, sensor, IpcNode, Sender, WaitStats};
use pegsim_zenoh::keys::SensorFrame;
use pegsim_zenoh::{
    keys, subscribe_attached, subscribe_into, watch_into, AliveToken, CallbackSubscriber,
    MailStats, MailWait, Mailbox, Pair, Presence, PresenceChange, Publisher, RefusedMessage, Step,
    Wake, ZenohArgs, ZenohError,
};

use crate::lockstep::{who, Arrival, Inbox, LinkError, Waited, WorldPorts};

/// What reaches the world's mailbox.
// Moved once through the channel and never stored: boxing would allocate per message.
#[allow(clippy::large_enum_variant)]
enum Event {
    Command(usize, Result<WheelCommand, RefusedMessage>),
    Team(Result<TeamState, RefusedMessage>),
    Presence(PresenceChange),
    /// Agent `i`'s observation key has a subscriber again (its session connected).
    Matched(usize),
}

/// How an event wakes the world's wait: a tick's commands are counted (the wait is woken once,
/// by the last it needs); the team state is taken along quietly, since the world never waits
/// for it (the team hop is off the critical path, [`crate::lockstep`]) — as over iceoryx2, it
/// is read, and its hop timed, when the commands wake the world; what changes the wait (a
/// hello, a process gone or back, a refused message) wakes it at once.
fn wake(event: &Event) -> Wake {
    match event {
        Event::Command(_, Ok(c)) if c.tick != HELLO_TICK => Wake::Counted,
        Event::Team(Ok(s)) if s.tick != HELLO_TICK => Wake::Quiet,
        _ => Wake::AtOnce,
    }
}

fn zenoh_error(e: ZenohError) -> LinkError {
    LinkError::Transport(pegsim_transport::TransportError::io(
        "zenoh",
        "world",
        e.to_string(),
    ))
}

/// The slot of a role the world waits for: a robot index, or [`N_ROBOTS`] for the coordinator.
fn slot_of(role: ProcessRole) -> Option<usize> {
    match role {
        ProcessRole::World => None,
        ProcessRole::Coordinator => Some(N_ROBOTS),
        ProcessRole::Agent(a) => Some(a.index()),
    }
}

/// The world's Zenoh ports.
pub struct ZenohWorldPorts<'n> {
    node: &'n IpcNode,
    _session: pegsim_zenoh::Session,
    _alive: AliveToken,
    to_agents: ToAgents,
    truth: Publisher<GroundTruth>,
    /// The last ground truth goes here when the game ends (the coordinator's end).
    over: Publisher<GroundTruth>,
    last_truth: GroundTruth,
    /// Ground truth over iceoryx2 too: the local supervisor follows the game through it.
    local_truth: Sender<GroundTruth>,
    mailbox: Mailbox<Event>,
    _subscribers: Vec<CallbackSubscriber>,
    last_sent: [Option<Observation>; N_ROBOTS],
    /// The slots whose token disappeared and has not come back, not yet reported: a process
    /// that dies between two waits is reported by the next wait that waits for it, once.
    gone: [bool; N_ROBOTS + 1],
    /// The coordinator's last team state, handed on again when a restarted coordinator says
    /// hello: a coordinator killed while it sent it may have reached the world but not every
    /// pursuer (over Zenoh delivery is per subscriber), and a pursuer cannot answer tick k
    /// without the state of k−1.
    team_down: Publisher<TeamState>,
    last_team: Option<TeamState>,
    /// What the pursuers' commands carried (see the module doc): their last team messages, put
    /// on `team/up` again when the coordinator says hello, and the newest state they decided
    /// on, which goes on `team/down` then if the world has none as new.
    team_up: Publisher<TeamMessage>,
    carried: Arc<Carried>,
}

/// What the pursuers' commands carried (see the module doc), filled in by the commands'
/// subscriber callbacks before they hand the command on.
#[derive(Default)]
struct Carried(Mutex<CarriedSoFar>);

#[derive(Default, Clone, Copy)]
struct CarriedSoFar {
    /// Each pursuer's last team message.
    messages: [Option<TeamMessage>; N_PURSUERS],
    /// The newest team state a pursuer decided on.
    state: Option<TeamState>,
}

impl Carried {
    /// Keep what came attached to a command of `agent`: `msg` as that pursuer's last message
    /// (its commands come in the order it sent them; kept by arrival, not by tick, a forged
    /// message of a far tick is gone with the pursuer's next), and `decided_on` if it is newer
    /// than the state kept. A hello, or a message that is not `agent`'s own, is not kept.
    fn keep(&self, agent: AgentId, Pair(msg, decided_on): Pair<TeamMessage, TeamState>) {
        let AgentId::Pursuer(n) = agent else {
            return;
        };
        if msg.from != n || msg.tick == HELLO_TICK {
            return;
        }
        let mut kept = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(slot) = kept.messages.get_mut(usize::from(n) - 1) {
            *slot = Some(msg);
        }
        if let Some(state) = decided_on {
            keep_newer(&mut kept.state, state);
        }
    }

    /// What was carried so far.
    fn snapshot(&self) -> CarriedSoFar {
        *self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Make `state` the `last` if it is a relayed state of a newer tick.
fn keep_newer(last: &mut Option<TeamState>, state: TeamState) {
    if state.valid == 1 && state.tick != HELLO_TICK && last.is_none_or(|l| l.tick < state.tick) {
        *last = Some(state);
    }
}

impl<'n> ZenohWorldPorts<'n> {
    /// Open the world's session (from `zenoh`) and ports of run `run_id`; `node` is the
    /// world's iceoryx2 node (its seat, signals, and ground truth for the local supervisor).
    /// With `sensor_bytes` above 0 each agent also gets its sensor frame of every tick on
    /// `pegsim/<run>/sensor/<agent>`, just before its observation.
    pub fn open(
        node: &'n IpcNode,
        run_id: &str,
        zenoh: &ZenohArgs,
        sensor_bytes: u64,
    ) -> Result<Self, LinkError> {
        let session = zenoh.open().map_err(zenoh_error)?;
        let mailbox = Mailbox::counting(launcher_pid(), wake);
        let mut subscribers = Vec::new();
        let mut observations = Vec::new();
        let mut frames = Vec::new();
        let topic = keys::team_up(run_id).map_err(zenoh_error)?;
        let team_up = Publisher::declare(&session, &topic).map_err(zenoh_error)?;
        let carried = Arc::new(Carried::default());
        for agent in AgentId::ALL {
            let i = agent.index();
            if sensor_bytes > 0 {
                let topic = keys::sensor(run_id, agent).map_err(zenoh_error)?;
                frames.push(Publisher::declare(&session, &topic).map_err(zenoh_error)?);
            }
            let topic = keys::observation(run_id, agent).map_err(zenoh_error)?;
            let observation = Publisher::declare(&session, &topic).map_err(zenoh_error)?;
            observation
                .on_matching(mailbox.sender(), move || Event::Matched(i))
                .map_err(zenoh_error)?;
            observations.push(observation);
            let topic = keys::command(run_id, agent).map_err(zenoh_error)?;
            let (tx, kept) = (mailbox.sender(), carried.clone());
            subscribers.push(
                // Kept before the command goes on, so that the world has the message before
                // the command can move it past the tick. A refused attachment is not read and
                // not reported (the coordinator reports the bad team messages it receives).
                subscribe_attached(&session, &topic, move |c, team| {
                    if let Some(Ok(m)) = team {
                        kept.keep(agent, m);
                    }
                    tx.send(Event::Command(i, c));
                })
                .map_err(zenoh_error)?,
            );
        }
        let topic = keys::team_down(run_id).map_err(zenoh_error)?;
        let team_down = Publisher::declare(&session, &topic).map_err(zenoh_error)?;
        subscribers.push(
            subscribe_into(&session, &topic, mailbox.sender(), Event::Team).map_err(zenoh_error)?,
        );
        subscribers.push(
            watch_into(&session, run_id, mailbox.sender(), Event::Presence).map_err(zenoh_error)?,
        );
        let truth = Publisher::declare(&session, &keys::truth(run_id).map_err(zenoh_error)?)
            .map_err(zenoh_error)?;
        let over = Publisher::declare(&session, &keys::game_over(run_id).map_err(zenoh_error)?)
            .map_err(zenoh_error)?;
        let alive =
            AliveToken::declare(&session, run_id, ProcessRole::World).map_err(zenoh_error)?;
        Ok(ZenohWorldPorts {
            node,
            _session: session,
            _alive: alive,
            to_agents: ToAgents {
                observations,
                frames,
                frame_bytes: sensor_bytes as usize,
            },
            truth,
            over,
            last_truth: GroundTruth::default(),
            local_truth: publisher(node, &names::truth(run_id))?,
            mailbox,
            _subscribers: subscribers,
            last_sent: [None; N_ROBOTS],
            gone: [false; N_ROBOTS + 1],
            team_down,
            last_team: None,
            team_up,
            carried,
        })
    }
}

/// Put the coordinator's last team state (if the world has heard one) on `team/down` again.
fn hand_on(
    team_down: &Publisher<TeamState>,
    last_team: &Option<TeamState>,
) -> Result<(), LinkError> {
    match last_team {
        Some(state) => team_down.put(state).map_err(zenoh_error),
        None => Ok(()),
    }
}

/// What the world sends each agent: its observations and (with `--sensor-bytes`) frames.
struct ToAgents {
    observations: Vec<Publisher<Observation>>,
    /// One per agent, or none without frames.
    frames: Vec<Publisher<SensorFrame>>,
    frame_bytes: usize,
}

impl ToAgents {
    /// Send agent `agent` its sensor frame of `tick` (if the run has frames).
    fn frame(&self, agent: usize, tick: u64) -> Result<(), LinkError> {
        let Some(frames) = self.frames.get(agent) else {
            return Ok(());
        };
        let base = sensor::base(tick, agent as u8);
        frames
            .put_frame(agent as u8, tick, self.frame_bytes, |words| {
                sensor::fill(words, base)
            })
            .map_err(zenoh_error)
    }

    /// Send agent `slot` its last observation again, and its frame first, if it has one (the
    /// coordinator's slot has none): a restarted agent said hello, or an agent's session
    /// (re)connected, so that what was put before its subscription reached this session went
    /// to nobody (a restarted world's first tick, a link that came back). A duplicate is
    /// harmless: the agent answers it with the same command, which the tick takes once.
    fn send_again(
        &self,
        last: &[Option<Observation>; N_ROBOTS],
        slot: usize,
        why: &str,
    ) -> Result<(), LinkError> {
        let (Some(publisher), Some(Some(obs))) = (self.observations.get(slot), last.get(slot))
        else {
            return Ok(());
        };
        if obs.sensor_bytes > 0 {
            self.frame(slot, obs.tick)?;
        }
        publisher.put(obs).map_err(zenoh_error)?;
        tracing::info!(who = %who(slot), why, "observation sent again");
        Ok(())
    }
}

impl WorldPorts for ZenohWorldPorts<'_> {
    fn send_truth(&mut self, truth: &GroundTruth) -> Result<(), LinkError> {
        self.last_truth = *truth;
        self.local_truth.send(*truth)?;
        self.truth.put(truth).map_err(zenoh_error)
    }

    /// The frame is put before the observation, on the same session: Zenoh keeps the order of
    /// one session's puts to one peer, so the frame is there when the observation is.
    fn stage_frame(&mut self, agent: usize, tick: u64) -> Result<(), LinkError> {
        self.to_agents.frame(agent, tick)
    }

    fn send_observation(&mut self, agent: usize, obs: &Observation) -> Result<(), LinkError> {
        self.to_agents.observations[agent]
            .put(obs)
            .map_err(zenoh_error)?;
        self.last_sent[agent] = Some(*obs);
        Ok(())
    }

    fn wait(&mut self, until: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError> {
        let to_agents = &self.to_agents;
        let last = &self.last_sent;
        let node = self.node;
        let mut failed: Option<LinkError> = None;
        let mut vanished: Option<usize> = None;
        let gone = &mut self.gone;
        let (team_down, last_team) = (&self.team_down, &mut self.last_team);
        let (team_up, carried) = (&self.team_up, &self.carried);
        let mut handle = |event: Option<Event>| -> Step {
            let Some(event) = event else {
                if inbox.ready() {
                    return Step::Ready;
                }
                // Reported once: then the wait goes on for a replacement (pause) or the
                // lockstep runs on without it (stall).
                if let Some(slot) = (0..=N_ROBOTS).find(|&s| gone[s] && inbox.waiting_for(s)) {
                    gone[slot] = false;
                    vanished = Some(slot);
                    return Step::Interrupt;
                }
                // Woken once, by the last command the tick needs.
                return Step::WaitFor((0..N_ROBOTS).filter(|&i| inbox.waiting_for(i)).count());
            };
            // What the event asks for, `?` on a failed send (then the wait ends with it).
            let take = || -> Result<Step, LinkError> {
                let arrival = match event {
                    Event::Command(i, Ok(c)) => Arrival::Command(i, c),
                    Event::Team(Ok(s)) => {
                        keep_newer(last_team, s);
                        // A restarted coordinator's hello: its predecessor may have died while
                        // it put its last state, which then reached some pursuers and not
                        // others; a pursuer without it could not answer, and the new
                        // coordinator would wait for that pursuer's next message.
                        // It also says hello while a tick is incomplete: a pursuer's message that
                        // reached the world but not the coordinator goes to it again.
                        // And a pursuer's command may have brought a state newer than the
                        // world's: the dying coordinator's last reached that pursuer only.
                        if s.tick == HELLO_TICK {
                            let kept = carried.snapshot();
                            if let Some(state) = kept.state {
                                keep_newer(last_team, state);
                            }
                            hand_on(team_down, last_team)?;
                            for msg in kept.messages.iter().flatten() {
                                team_up.put(msg).map_err(zenoh_error)?;
                            }
                        }
                        Arrival::Team(s)
                    }
                    Event::Command(_, Err(refused)) | Event::Team(Err(refused)) => {
                        tracing::warn!(%refused, "message refused");
                        return Ok(Step::Wait);
                    }
                    Event::Presence(change) => {
                        let Some(slot) = slot_of(change.role) else {
                            return Ok(Step::Wait);
                        };
                        tracing::info!(role = %change.role, presence = ?change.presence, "liveliness");
                        gone[slot] = change.presence == Presence::Disappeared;
                        if change.presence == Presence::Appeared && inbox.waiting_for(slot) {
                            to_agents.send_again(last, slot, "its token appeared")?;
                        }
                        return Ok(Step::Wait);
                    }
                    Event::Matched(i) => {
                        if inbox.waiting_for(i) {
                            to_agents.send_again(last, i, "its subscriber appeared")?;
                        }
                        return Ok(Step::Wait);
                    }
                };
                let resend = inbox.arrived(arrival)?;
                // Every pursuer restarted (each said hello): they get the last team state once
                // more, then their observation.
                if resend[1..].iter().all(|&r| r) {
                    hand_on(team_down, last_team)?;
                }
                for (i, _) in resend.iter().enumerate().filter(|(_, &r)| r) {
                    to_agents.send_again(last, i, "it said hello")?;
                }
                Ok(Step::Wait)
            };
            take().unwrap_or_else(|e| {
                failed = Some(e);
                Step::Interrupt
            })
        };
        let outcome = self
            .mailbox
            .wait(until, &mut handle, &|| node.wait(Duration::ZERO).is_err());
        if let Some(e) = failed {
            return Err(e);
        }
        Ok(match outcome {
            MailWait::Ready => Waited::Ready,
            MailWait::TimedOut => Waited::TimedOut,
            MailWait::Terminated => Waited::Terminated,
            MailWait::Orphaned => Waited::Orphaned,
            MailWait::Interrupted => match vanished {
                Some(slot) => Waited::Vanished(slot),
                None => Waited::TimedOut,
            },
        })
    }

    /// The mailbox's wake-ups, in the iceoryx2 waiter's terms.
    fn wait_stats(&self) -> Option<WaitStats> {
        Some(mail_wait_stats(self.mailbox.stats()))
    }

    /// Tell the coordinator the game is over (agents learn it from their last observation).
    fn announce_game_over(&mut self) -> Result<(), LinkError> {
        self.over.put(&self.last_truth).map_err(zenoh_error)
    }
}

/// A Zenoh mailbox's wake-ups in the iceoryx2 waiter's terms, for the accounting every
/// transport reports alike (nothing is ever found by a poll: a callback wakes a blocked wait
/// whenever the queue holds what it asked for).
fn mail_wait_stats(m: MailStats) -> WaitStats {
    WaitStats {
        waits: m.waits,
        ready_at_once: m.ready_at_once,
        blocked: m.blocked,
        woken: m.woken,
        woken_in_vain: m.woken_in_vain,
        polled: m.polled,
        ..WaitStats::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::Resend;
    use pegsim_zenoh::Subscriber;

    /// An inbox that waits for nothing.
    struct Idle;

    impl Inbox for Idle {
        fn arrived(&mut self, _: Arrival) -> Result<Resend, LinkError> {
            Ok([false; N_ROBOTS])
        }
        fn ready(&self) -> bool {
            false
        }
        fn waiting_for(&self, _: usize) -> bool {
            false
        }
    }

    /// What a pursuer's command carries, its team message and the team state it decided on,
    /// goes to a coordinator that says hello (the message on `team/up`, the state on
    /// `team/down`) although neither reached it: over Zenoh a pursuer killed as it sent its
    /// message and command can get the command to the world and the message to nobody, and
    /// a coordinator killed as it sent its state can get it to one pursuer only (see the
    /// module doc). A message that is not the commanding pursuer's own is not kept.
    #[test]
    fn what_a_command_carries_goes_to_a_coordinator_that_says_hello() {
        let domain = pegsim_transport::Domain::scratch("world-zenoh");
        let run = format!("wz{}", std::process::id());
        let node = domain.open_node(&run, "world").expect("node");
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let listen = ZenohArgs::listening(&endpoint).expect("endpoint");
        let mut world = ZenohWorldPorts::open(&node, &run, &listen, 0).expect("world ports");
        let connect = ZenohArgs::connecting(&endpoint).expect("endpoint");
        let deadline = Instant::now() + Duration::from_secs(20);

        let pursuer = connect.open().expect("pursuer session");
        let p2 = AgentId::Pursuer(2);
        let command = Publisher::declare(&pursuer, &keys::command(&run, p2).expect("key"))
            .expect("publisher");
        let cmd = WheelCommand {
            agent: 2,
            tick: 7,
            ..WheelCommand::default()
        };
        let sent = TeamMessage {
            from: 2,
            tick: 7,
            sent_ns: 12345,
            ..TeamMessage::default()
        };
        let decided_on = TeamState {
            tick: 6,
            valid: 1,
            gathered_ns: 678,
            ..TeamState::default()
        };
        let not_its_own = TeamMessage { from: 3, ..sent };
        // Until the world's subscription has reached the pursuer's session.
        while world.carried.snapshot().messages[1].is_none() {
            assert!(
                Instant::now() < deadline,
                "the world never kept the message"
            );
            command
                .put_attached(&cmd, &Pair(not_its_own, None::<TeamState>))
                .expect("put");
            command
                .put_attached(&cmd, &Pair(sent, Some(decided_on)))
                .expect("put");
            world
                .wait(Instant::now() + Duration::from_millis(10), &mut Idle)
                .expect("wait");
        }
        assert_eq!(world.carried.snapshot().messages[2], None);
        drop(pursuer);

        let coordinator = connect.open().expect("coordinator session");
        let heard = Subscriber::declare(&coordinator, &keys::team_up(&run).expect("key"))
            .expect("subscriber");
        let down_key = keys::team_down(&run).expect("key");
        let states = Subscriber::<TeamState>::declare(&coordinator, &down_key).expect("subscriber");
        let down = Publisher::declare(&coordinator, &down_key).expect("publisher");
        let hello = TeamState {
            tick: HELLO_TICK,
            ..TeamState::default()
        };
        let (mut got, mut state): (Option<TeamMessage>, Option<TeamState>) = (None, None);
        while got.is_none() || state.is_none() {
            assert!(
                Instant::now() < deadline,
                "not handed on: message of tick {:?}, state of tick {:?}",
                got.map(|m| m.tick),
                state.map(|s| s.tick)
            );
            down.put(&hello).expect("hello");
            world
                .wait(Instant::now() + Duration::from_millis(20), &mut Idle)
                .expect("wait");
            got = got.or(heard.try_recv().expect("receive"));
            // The coordinator's own hellos come back on its subscriber too.
            while let Some(s) = states.try_recv().expect("receive") {
                if s.tick != HELLO_TICK {
                    state = Some(s);
                }
            }
        }
        assert_eq!(got, Some(sent));
        assert_eq!(state, Some(decided_on));
    }
}
