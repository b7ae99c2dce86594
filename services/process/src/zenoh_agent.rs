//! An agent's ports over Zenoh (`--transport zenoh`, [`AgentPorts`] for
//! [`pegsim_transport::agent::lockstep`]). The agent subscribes to its own observation key
//! only (`pegsim/<run>/obs/<agent>`) and, a pursuer, to `pegsim/<run>/team/down` — never to
//! ground truth or another agent's key, so Zenoh routes nothing else to the agent's host. What
//! arrives goes through subscriber callbacks into the agent's one [`Mailbox`], on which the
//! lockstep blocks with its deadline. With `--sensor-bytes` it also subscribes to its own
//! sensor-frame key (`pegsim/<run>/sensor/<agent>`); a frame is held as it came and read
//! (summed) only once its observation is in, as over iceoryx2, so that reading it is never
//! counted in the observation's hop. The agent's liveliness token
//! (`pegsim/<run>/alive/<role>`) tells the world it is there, and when it is gone.

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::{AgentId, Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK};
use pegsim_transport::agent::{
    lockstep, AgentExit, AgentInbox, AgentPorts, Decide, FrameRead, Patience,
};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{launcher_pid, open_node, IpcNode, TransportError, WaitOutcome, WaitStats};
use pegsim_zenoh::{
    decode_frame, keys, subscribe_into, subscribe_raw_into, AliveToken, CallbackSubscriber,
    MailStats, MailWait, Mailbox, Publisher, RefusedMessage, Sample, Step, Wake, ZenohArgs,
    ZenohError,
};

/// What reaches an agent's mailbox (with the time it came, for the benchmark's stamps).
// Moved once through the channel and never stored: boxing would allocate per message.
#[allow(clippy::large_enum_variant)]
enum Event {
    Observation(Result<Observation, RefusedMessage>, u64),
    Team(Result<TeamState, RefusedMessage>),
    /// A sensor frame, not read yet.
    Frame(Sample),
}

/// How an event wakes the agent's wait: its inputs (the observation, the team state, the sensor
/// frame) are counted, so that a pursuer that expects two (or three) is woken once, by the last;
/// the game's end, a coordinator's hello and a refused message wake it at once.
fn wake(event: &Event) -> Wake {
    match event {
        Event::Observation(Ok(o), _) if o.game_over == 0 => Wake::Counted,
        Event::Team(Ok(s)) if s.tick != HELLO_TICK => Wake::Counted,
        Event::Frame(_) => Wake::Counted,
        _ => Wake::AtOnce,
    }
}

fn zenoh_error(agent: AgentId, e: ZenohError) -> TransportError {
    TransportError::io("zenoh", &agent.name(), e.to_string())
}

/// Run agent `agent` of run `run_id` over Zenoh (the session from `zenoh`) until the game
/// ends; `idle` and `team_patience` as over iceoryx2.
pub fn run(
    run_id: &str,
    agent: AgentId,
    zenoh: &ZenohArgs,
    patience: Patience,
    sensor_bytes: u64,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    // The role's iceoryx2 node first: a second process for the role on this host is refused
    // (and SIGINT/SIGTERM are seen through it).
    let node = open_node(run_id, &agent.name())?;
    let err = |e| zenoh_error(agent, e);
    let session = zenoh.open().map_err(err)?;
    let mailbox = Mailbox::counting(launcher_pid(), wake);
    let obs = keys::observation(run_id, agent).map_err(err)?;
    let mut subscribers = vec![subscribe_into(&session, &obs, mailbox.sender(), |o| {
        Event::Observation(o, now_ns())
    })
    .map_err(err)?];
    let frames = sensor_bytes > 0;
    if frames {
        let topic = keys::sensor(run_id, agent).map_err(err)?;
        subscribers.push(
            subscribe_raw_into(&session, &topic, mailbox.sender(), Event::Frame).map_err(err)?,
        );
    }
    let team = match agent {
        AgentId::Pursuer(_) => {
            let down = keys::team_down(run_id).map_err(err)?;
            subscribers
                .push(subscribe_into(&session, &down, mailbox.sender(), Event::Team).map_err(err)?);
            let up = keys::team_up(run_id).map_err(err)?;
            Some(Publisher::declare(&session, &up).map_err(err)?)
        }
        AgentId::Evader => None,
    };
    let cmd = keys::command(run_id, agent).map_err(err)?;
    let commands = Publisher::declare(&session, &cmd).map_err(err)?;
    let _alive = AliveToken::declare(&session, run_id, ProcessRole::Agent(agent)).map_err(err)?;
    let mut ports = ZenohAgentPorts {
        agent,
        node: &node,
        mailbox,
        commands,
        team,
        frames,
        unread_frame: None,
        expected_inputs: None,
        _subscribers: subscribers,
    };
    lockstep(&mut ports, agent.index() as u8, patience, decide)
}

/// An agent's Zenoh ports.
struct ZenohAgentPorts<'n> {
    agent: AgentId,
    node: &'n IpcNode,
    mailbox: Mailbox<Event>,
    commands: Publisher<WheelCommand>,
    team: Option<Publisher<TeamMessage>>,
    frames: bool,
    /// The newest frame that came, until its observation is in.
    unread_frame: Option<Sample>,
    /// The messages the next wait needs besides a frame ([`AgentPorts::expect_inputs`]).
    expected_inputs: Option<u32>,
    _subscribers: Vec<CallbackSubscriber>,
}

impl AgentPorts for ZenohAgentPorts<'_> {
    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
        let agent = self.agent;
        self.commands.put(cmd).map_err(|e| zenoh_error(agent, e))
    }

    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
        let agent = self.agent;
        match &self.team {
            Some(up) => up.put(msg).map_err(|e| zenoh_error(agent, e)),
            None => Ok(()),
        }
    }

    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn AgentInbox,
    ) -> Result<WaitOutcome, TransportError> {
        let unread_frame = &mut self.unread_frame;
        // The inputs still to come: the observation (and the team state when the lockstep
        // said so), and the frame. Any input counts down, so an unexpected one can only make
        // the wait look early.
        let mut due = self.expected_inputs.take().unwrap_or(1) as usize + usize::from(self.frames);
        let mut handle = |event: Option<Event>| -> Step {
            if matches!(
                event,
                Some(Event::Observation(Ok(_), _) | Event::Team(Ok(_)) | Event::Frame(_))
            ) {
                due = due.saturating_sub(1);
            }
            match event {
                None => {}
                Some(Event::Observation(Ok(o), received_ns)) => inbox.observation(o, received_ns),
                Some(Event::Team(Ok(s))) => inbox.team(s),
                Some(Event::Frame(sample)) => *unread_frame = Some(sample),
                Some(Event::Observation(Err(refused), _) | Event::Team(Err(refused))) => {
                    tracing::warn!(%refused, "message refused");
                }
            }
            if inbox.has_observation() {
                if let Some(sample) = unread_frame.take() {
                    read_frame(&sample, inbox);
                }
            }
            // (Asked of `None`, after each batch; an answer to an event only says go on.)
            if inbox.ready() {
                Step::Ready
            } else {
                Step::WaitFor(due)
            }
        };
        let node = self.node;
        Ok(
            match self
                .mailbox
                .wait(until, &mut handle, &|| node.wait(Duration::ZERO).is_err())
            {
                MailWait::Ready => WaitOutcome::Ready,
                MailWait::TimedOut | MailWait::Interrupted => WaitOutcome::TimedOut,
                MailWait::Terminated => WaitOutcome::Terminated,
                MailWait::Orphaned => WaitOutcome::Orphaned,
            },
        )
    }

    fn has_team(&self) -> bool {
        self.team.is_some()
    }

    fn has_frames(&self) -> bool {
        self.frames
    }

    fn expect_inputs(&mut self, _tick: u64, inputs: u32) {
        self.expected_inputs = Some(inputs);
    }

    fn wait_stats(&self) -> Option<WaitStats> {
        Some(mail_wait_stats(self.mailbox.stats()))
    }
}

/// A Zenoh mailbox's wake-ups in the iceoryx2 waiter's terms, for the accounting every
/// transport reports alike (nothing is ever found by a poll: a callback wakes a blocked wait
/// whenever the queue holds what it asked for).
pub fn mail_wait_stats(m: MailStats) -> WaitStats {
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

/// Read a sensor frame that came as `sample` whole (its checksum) and hand it to `inbox`; a
/// payload that is not a frame of this protocol is refused (logged), not read.
fn read_frame(sample: &Sample, inbox: &mut dyn AgentInbox) {
    let bytes = sample.payload().to_bytes();
    match decode_frame(sample.key_expr().as_str(), &bytes) {
        Ok(frame) => inbox.frame(FrameRead::read(frame.tick, frame.words)),
        Err(refused) => tracing::warn!(%refused, "sensor frame refused"),
    }
}
