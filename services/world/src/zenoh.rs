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

use std::time::{Duration, Instant};

use pegsim_interfaces::names::{self, ProcessRole};
use pegsim_interfaces::{
    AgentId, GroundTruth, Observation, TeamState, WheelCommand, HELLO_TICK, N_ROBOTS,
};
use pegsim_transport::{launcher_pid, publisher, sensor, IpcNode, Sender, WaitStats};
use pegsim_zenoh::keys::SensorFrame;
use pegsim_zenoh::{
    keys, subscribe_into, watch_into, AliveToken, CallbackSubscriber, MailStats, MailWait, Mailbox,
    Presence, PresenceChange, Publisher, RefusedMessage, Step, Wake, ZenohArgs, ZenohError,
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
            subscribers.push(
                subscribe_into(&session, &topic, mailbox.sender(), move |c| {
                    Event::Command(i, c)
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
                        if s.valid == 1 && last_team.is_none_or(|l| l.tick < s.tick) {
                            *last_team = Some(s);
                        }
                        // A restarted coordinator's hello: its predecessor may have died while
                        // it put its last state, which then reached some pursuers and not
                        // others; a pursuer without it could not answer, and the new
                        // coordinator would wait for that pursuer's next message.
                        if s.tick == HELLO_TICK {
                            hand_on(team_down, last_team)?;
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
