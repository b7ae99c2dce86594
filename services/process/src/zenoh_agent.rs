//! An agent over Zenoh (`--transport zenoh`). The agent subscribes to its own observation key
//! only (`pegsim/<run>/obs/<agent>`) and, a pursuer, to `pegsim/<run>/team/down` — never to
//! ground truth or another agent's key, so Zenoh routes nothing else to the agent's host. With
//! `--sensor-bytes` it also subscribes to its own sensor-frame key
//! (`pegsim/<run>/sensor/<agent>`); a frame is held as it came and read (summed) only once its
//! observation is in, as over iceoryx2, so that reading it is never counted in the
//! observation's hop. The agent's liveliness token (`pegsim/<run>/alive/<role>`) tells the
//! world it is there, and when it is gone.
//!
//! **The agent answers where its inputs come in.** Zenoh hands every sample to a callback on
//! one of its own threads. Handing it on to the process's thread, as the world and the
//! coordinator do ([`pegsim_zenoh::Mailbox`]), costs two thread wake-ups a tick on the agent's
//! side of the tick's critical path (the callback waking the process's thread, which then
//! wakes Zenoh's again to send the command) — on two cores shared by six processes, about
//! 100 µs of a 600 µs tick (the bench page's `compute` hop over Zenoh). So the agent's
//! [`Lockstep`] lives under a mutex that the callbacks share: the callback that completes a
//! tick's inputs decides and sends the command itself. The process's own thread keeps what is
//! not driven by a message: the hellos until the world answers, a pursuer's patience for the
//! team state under `stall`, the idle timeout, SIGINT/SIGTERM and a dead launcher — and, with
//! sensor frames, reading the frame and answering (a large frame read on Zenoh's one worker
//! held up everything else the worker does).

use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::{AgentId, Observation, TeamMessage, TeamState, WheelCommand};
use pegsim_transport::agent::{
    self as agent, AgentExit, AgentInbox, AgentOutbox, Decide, Lockstep, Patience, Stepped,
};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{launcher_pid, open_node, TransportError};
use pegsim_zenoh::{
    decode_frame, keys, subscribe_messages, subscribe_samples, AliveToken, Pair, Publisher,
    RefusedMessage, Sample, ZenohArgs, ZenohError, SIGNAL_CHECK,
};

/// What arrives for the agent (an observation with the time it came, for the benchmark's
/// stamps).
// Handed straight to the lockstep, never stored: boxing would allocate per message.
#[allow(clippy::large_enum_variant)]
enum Input {
    Observation(Result<Observation, RefusedMessage>, u64),
    Team(Result<TeamState, RefusedMessage>),
    /// A sensor frame, not read yet.
    Frame(Sample),
}

fn zenoh_error(agent: AgentId, e: ZenohError) -> TransportError {
    TransportError::io("zenoh", &agent.name(), e.to_string())
}

/// Run agent `agent` of run `run_id` over Zenoh (the session from `zenoh`) until the game
/// ends; `patience` as over iceoryx2. `decide` runs on whichever thread completes a tick's
/// inputs (a Zenoh callback, or the process's own thread when a `stall` patience runs out).
pub fn run(
    run_id: &str,
    agent: AgentId,
    zenoh: &ZenohArgs,
    patience: Patience,
    sensor_bytes: u64,
    decide: Box<Decide<'static>>,
) -> Result<AgentExit, TransportError> {
    // The role's iceoryx2 node first: a second process for the role on this host is refused
    // (and SIGINT/SIGTERM are seen through it).
    let node = open_node(run_id, &agent.name())?;
    let err = |e| zenoh_error(agent, e);
    let session = zenoh.open().map_err(err)?;
    let pursuer = matches!(agent, AgentId::Pursuer(_));
    let frames = sensor_bytes > 0;
    let outbox = ZenohOutbox {
        agent,
        commands: Publisher::declare(&session, &keys::command(run_id, agent).map_err(err)?)
            .map_err(err)?,
        team: match pursuer {
            true => Some(
                Publisher::declare(&session, &keys::team_up(run_id).map_err(err)?).map_err(err)?,
            ),
            false => None,
        },
        attach: None,
    };
    let shared = Arc::new(Shared {
        agent: Mutex::new(AgentState {
            lockstep: Lockstep::new(agent.index() as u8, pursuer, frames, true, patience),
            outbox,
            decide,
            unread_frame: None,
            end: None,
        }),
        changed: Condvar::new(),
    });
    let obs = keys::observation(run_id, agent).map_err(err)?;
    let to = shared.clone();
    let mut subscribers = vec![subscribe_messages(&session, &obs, move |o| {
        to.input(Input::Observation(o, now_ns()))
    })
    .map_err(err)?];
    if frames {
        let topic = keys::sensor(run_id, agent).map_err(err)?;
        let to = shared.clone();
        subscribers.push(
            subscribe_samples(&session, &topic, move |s| to.input(Input::Frame(s))).map_err(err)?,
        );
    }
    if pursuer {
        let down = keys::team_down(run_id).map_err(err)?;
        let to = shared.clone();
        subscribers.push(
            subscribe_messages(&session, &down, move |s| to.input(Input::Team(s))).map_err(err)?,
        );
    }
    let _alive = AliveToken::declare(&session, run_id, ProcessRole::Agent(agent)).map_err(err)?;
    let parent = launcher_pid();
    let end = loop {
        let mut state = shared.lock();
        if let Some(end) = state.end.take() {
            break end;
        }
        // An agent with sensor frames reads them, and answers, here; so does a pursuer whose
        // patience for the team state ran out, and the hellos and the idle limit are judged
        // here.
        state.read_frame_if_due();
        let look_by = match state.step() {
            Some(until) => until,
            None => continue,
        };
        let now = Instant::now();
        let look_by = look_by.min(now + SIGNAL_CHECK);
        let (state, _) = shared
            .changed
            .wait_timeout(state, look_by.saturating_duration_since(now))
            .unwrap_or_else(PoisonError::into_inner);
        drop(state);
        if node.wait(Duration::ZERO).is_err() {
            break Ok(AgentExit::Terminated);
        }
        if std::os::unix::process::parent_id() != parent {
            break Ok(AgentExit::Orphaned);
        }
    };
    // Undeclared before the end is reported: no callback answers after it.
    drop(subscribers);
    end
}

/// What the callbacks and the process's thread share.
struct Shared {
    agent: Mutex<AgentState>,
    /// Signalled when the agent's run has ended (in a callback), and, for an agent with
    /// sensor frames, when an input came.
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, AgentState> {
        self.agent.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// `input` came (on a Zenoh thread): hand it to the lockstep, and answer if the tick's
    /// inputs are complete — but an agent with sensor frames leaves reading the frame and
    /// answering to its own thread: read on Zenoh's one worker, a 1 MiB frame held up that
    /// worker's other work (A/B, 1 MiB frames: tick p50 4.9–5.2 → 6.4–7.7 ms, `sensor_read`
    /// 170–190 µs → 0.9–1.2 ms).
    fn input(&self, input: Input) {
        let mut state = self.lock();
        if state.end.is_some() {
            return;
        }
        state.take(input);
        // With frames, the process's thread is told of every input; without, only of the end.
        if state.lockstep.reads_frames() {
            self.changed.notify_one();
            return;
        }
        while state.step().is_none() {
            if state.end.is_some() {
                self.changed.notify_one();
                return;
            }
        }
    }
}

/// The agent between its answers.
struct AgentState {
    lockstep: Lockstep,
    outbox: ZenohOutbox,
    decide: Box<Decide<'static>>,
    /// The newest frame that came, until its observation is in and it is read.
    unread_frame: Option<Sample>,
    /// How the run ended, once it has (where it happened), for the process's thread.
    end: Option<Result<AgentExit, TransportError>>,
}

impl AgentState {
    fn take(&mut self, input: Input) {
        let inbox = self.lockstep.inbox();
        match input {
            Input::Observation(Ok(o), received_ns) => inbox.observation(o, received_ns),
            Input::Team(Ok(s)) => inbox.team(s),
            Input::Frame(sample) => self.unread_frame = Some(sample),
            Input::Observation(Err(refused), _) | Input::Team(Err(refused)) => {
                tracing::warn!(%refused, "message refused");
            }
        }
    }

    /// Read the frame that came, once its observation is in (so that reading it is never
    /// counted in the observation's hop).
    fn read_frame_if_due(&mut self) {
        let inbox = self.lockstep.inbox();
        if inbox.has_observation() {
            if let Some(sample) = self.unread_frame.take() {
                read_frame(&sample, inbox);
            }
        }
    }

    /// One step of the lockstep: `Some(until)` when it waits (until then), `None` when it
    /// sent something or the run ended (then `end` says how).
    fn step(&mut self) -> Option<Instant> {
        match self
            .lockstep
            .step(&mut self.outbox, &mut *self.decide, None)
        {
            Ok(Stepped::Wait(until)) => Some(until),
            Ok(Stepped::Acted) => None,
            Ok(Stepped::Exit(exit)) => {
                self.end = Some(Ok(exit));
                None
            }
            Err(e) => {
                self.end = Some(Err(e));
                None
            }
        }
    }
}

/// An agent's Zenoh publishers.
struct ZenohOutbox {
    agent: AgentId,
    commands: Publisher<WheelCommand>,
    team: Option<Publisher<TeamMessage>>,
    /// What the tick's command carries as its attachment: the team message just sent before
    /// it, and the team state it was decided on. The world keeps them for a restarted
    /// coordinator: the message for a coordinator it never reached, the state for pursuers a
    /// dying coordinator's last state never reached (the command and the message go to two
    /// peers by two links, and a state to several; see services/world's `zenoh` module doc).
    attach: Option<Pair<TeamMessage, TeamState>>,
}

impl AgentOutbox for ZenohOutbox {
    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
        let agent = self.agent;
        match self.attach.take() {
            Some(kept) => self.commands.put_attached(cmd, &kept),
            None => self.commands.put(cmd),
        }
        .map_err(|e| zenoh_error(agent, e))
    }

    fn send_team_before_command(
        &mut self,
        msg: &TeamMessage,
        decided_on: &TeamState,
    ) -> Result<(), TransportError> {
        self.send_team(msg)?;
        let state = Some(*decided_on).filter(|s| s.valid == 1);
        self.attach = Some(Pair(*msg, state));
        Ok(())
    }

    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
        let agent = self.agent;
        match &self.team {
            Some(up) => up.put(msg).map_err(|e| zenoh_error(agent, e)),
            None => Ok(()),
        }
    }
}

/// Read a sensor frame that came as `sample` whole (its checksum) and hand it to `inbox`; a
/// payload that is not a frame of this protocol is refused (logged), not read.
fn read_frame(sample: &Sample, inbox: &mut dyn AgentInbox) {
    let bytes = sample.payload().to_bytes();
    match decode_frame(sample.key_expr().as_str(), &bytes) {
        Ok(frame) => inbox.frame(agent::read_frame(frame.tick, frame.words)),
        Err(refused) => tracing::warn!(%refused, "sensor frame refused"),
    }
}
