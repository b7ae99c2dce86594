//! An agent's ports over iceoryx2 ([`AgentPorts`] for [`crate::agent::lockstep`]): its own
//! observation service (only from the world's node), its own sensor-frame service, its
//! command service, and for a pursuer `team/up` and `team/down` (only from the coordinator's
//! node); the wait is on the agent's one wake-up, its doorbell or listener ([`Waiter`]).

use std::time::Instant;

use pegsim_interfaces::names;
use pegsim_interfaces::{AgentId, Observation, TeamMessage, TeamState, WheelCommand};

use crate::agent::{
    lockstep, read_frame, AgentExit, AgentInbox, AgentOutbox, AgentPorts, Decide, Patience,
};
use crate::clock::now_ns;
use crate::{
    ear, frame_subscriber, open_node, publisher, subscriber, waker, with_ear, FrameReceiver,
    Receiver, Sender, TransportError, WaitOutcome, WaitStats, WaitStrategy, Waiter, WakeKind,
    Waker, Writers, EVENT_DATA,
};

struct TeamPorts {
    up: Sender<TeamMessage>,
    down: Receiver<TeamState>,
    wake: Waker,
    from_coordinator: Writers,
}

/// An agent's iceoryx2 ports.
struct IpcAgentPorts<'w, 'a> {
    obs_in: Receiver<Observation>,
    from_world: Writers,
    frames_in: Option<FrameReceiver>,
    cmd_out: Sender<WheelCommand>,
    world: Waker,
    team: Option<TeamPorts>,
    /// A team message was published before the command and its coordinator is yet to be woken.
    wake_coordinator: bool,
    waiter: &'w mut Waiter<'a>,
}

/// Run agent `agent` of run `run_id` over iceoryx2 until the game ends. `idle` bounds the
/// wait for the next observation (a world that never comes); `sensor_bytes > 0` subscribes to
/// the agent's sensor frames (before the hello, so the world's first frame reaches it);
/// `team_patience`, if set (the `stall` policy), bounds the wait of a pursuer for the team
/// state once its observation has come.
pub fn run(
    run_id: &str,
    agent: AgentId,
    strategy: WaitStrategy,
    wake: WakeKind,
    patience: Patience,
    sensor_bytes: u64,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    let node = open_node(run_id, &agent.name())?;
    let obs_in: Receiver<Observation> = subscriber(&node, &names::observation(run_id, agent))?;
    // Observations and team states count only from the world and the coordinator.
    let from_world = Writers::role(obs_in.service(), run_id, "world");
    let frames_in = match sensor_bytes {
        0 => None,
        _ => Some(frame_subscriber(&node, &names::sensor(run_id, agent))?),
    };
    let cmd_out: Sender<WheelCommand> = publisher(&node, &names::command(run_id, agent))?;
    let world = waker(&node, run_id, "world", wake)?;
    let team = match agent {
        AgentId::Pursuer(_) => Some(TeamPorts {
            up: publisher(&node, &names::team_up(run_id))?,
            down: subscriber(&node, &names::team_down(run_id))?,
            wake: waker(&node, run_id, "coordinator", wake)?,
            from_coordinator: Writers::role(&names::team_down(run_id), run_id, "coordinator"),
        }),
        AgentId::Evader => None,
    };
    let ear = ear(&node, run_id, &agent.name(), wake)?;
    with_ear(&ear, strategy, |waiter| {
        let mut ports = IpcAgentPorts {
            obs_in,
            from_world,
            frames_in,
            cmd_out,
            world,
            team,
            wake_coordinator: false,
            waiter,
        };
        lockstep(&mut ports, agent.index() as u8, patience, decide)
    })?
}

impl AgentOutbox for IpcAgentPorts<'_, '_> {
    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
        self.cmd_out.send(*cmd)?;
        self.world.wake_answer(cmd.tick)?;
        match (std::mem::take(&mut self.wake_coordinator), &self.team) {
            (true, Some(t)) => t.wake.wake(EVENT_DATA),
            _ => Ok(()),
        }
    }

    /// The message goes into the coordinator's queue now, before the command; the
    /// coordinator is woken after the world (with the command), so the wake-ups keep the
    /// order they had when the message went after the command (world first: the tick's
    /// critical path). What waking the coordinator first would cost was not measured apart;
    /// this order against the old one showed no cost (docs/protocol.md, "One tick"). A
    /// pursuer killed between the two leaves the message there unannounced, which the
    /// coordinator takes at its next look (its hello while a tick is incomplete, 50 ms).
    fn send_team_before_command(
        &mut self,
        msg: &TeamMessage,
        _decided_on: &TeamState,
    ) -> Result<(), TransportError> {
        if let Some(t) = &self.team {
            t.up.send(*msg)?;
            self.wake_coordinator = true;
        }
        Ok(())
    }

    fn expect_inputs(&mut self, tick: u64, inputs: u32) {
        self.waiter.expect_answers(tick, inputs);
    }

    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
        match &self.team {
            Some(t) => {
                t.up.send(*msg)?;
                t.wake.wake(EVENT_DATA)
            }
            None => Ok(()),
        }
    }
}

impl AgentPorts for IpcAgentPorts<'_, '_> {
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn AgentInbox,
    ) -> Result<WaitOutcome, TransportError> {
        let (obs_in, from_world) = (&self.obs_in, &mut self.from_world);
        let (frames_in, team) = (&self.frames_in, &mut self.team);
        self.waiter.wait_until(until, &mut || {
            obs_in.drain_from(from_world, |o| inbox.observation(o, now_ns()))?;
            // The frame is read once its observation is in, so that the frame's read time is
            // never counted in the observation's hop.
            if let (Some(rx), true) = (frames_in, inbox.has_observation()) {
                rx.drain(|tick, bytes| inbox.frame(read_frame(tick, bytes)))?;
            }
            if let Some(t) = team.as_mut() {
                t.down
                    .drain_from(&mut t.from_coordinator, |s| inbox.team(s))?;
            }
            Ok(inbox.ready())
        })
    }

    fn has_team(&self) -> bool {
        self.team.is_some()
    }

    fn has_frames(&self) -> bool {
        self.frames_in.is_some()
    }

    fn wait_stats(&self) -> Option<WaitStats> {
        Some(self.waiter.stats())
    }
}
