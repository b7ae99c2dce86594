//! The world's ports over iceoryx2 ([`WorldPorts`] for [`crate::lockstep::Lockstep`]): each
//! agent's observation on its own service, each agent's sensor frame of the tick written in
//! place in shared memory on the agent's own service (`--sensor-bytes N`, before the
//! observation), ground truth for monitors, and the wait on the world's one wake-up (its
//! doorbell or iceoryx2 listener, [`Waiter`]) that drains every command service and the team
//! state, each only from its own writer ([`Writers`]). Over a doorbell the world says before
//! each tick how many commands it expects, so that only the last one rings it. The world also
//! reads the pursuers' team messages (`team/up`, drained before the commands: a pursuer sends
//! its message before its command) and hands the last two of each to a coordinator that says
//! hello on `team/resume` (the protocol's hand-on, docs/protocol.md step 5).

use std::time::Instant;

use pegsim_interfaces::names;
use pegsim_interfaces::{
    AgentId, GroundTruth, Observation, TeamMessage, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS,
};
use pegsim_transport::{
    frame_publisher, node_name, publisher, sensor, subscriber, waker, FrameSender, Receiver,
    Sender, TransportError, WaitOutcome, WaitStats, Waiter, WakeKind, Waker, Writers, EVENT_DATA,
    EVENT_GAME_OVER,
};

use crate::lockstep::{who, Arrival, Inbox, LinkError, Waited, WorldPorts};
use crate::summary::ForeignSamples;

pub use crate::lockstep::{hello_fault, MissedDeadline, Pacing};

/// The world's iceoryx2 ports.
pub struct IpcWorldPorts<'w, 'a> {
    observations: Vec<Sender<Observation>>,
    wakes: Vec<Waker>,
    commands: Vec<Receiver<WheelCommand>>,
    /// Who may write each command service: that agent's node.
    command_writers: Vec<Writers>,
    team: Receiver<TeamState>,
    /// Who may write the team state: the coordinator's node.
    team_writers: Writers,
    /// The pursuers' team messages, from the pursuers' nodes only.
    team_up: Receiver<TeamMessage>,
    team_up_writers: Writers,
    /// To a coordinator that says hello: each pursuer's last two team messages.
    resume: Sender<TeamMessage>,
    coordinator: Waker,
    truth: Sender<GroundTruth>,
    waiter: &'w mut Waiter<'a>,
    /// The observation last sent to each agent (a restarted agent is handed it again).
    last_sent: [Option<Observation>; N_ROBOTS],
    frames: Vec<FrameSender>,
}

impl<'w, 'a> IpcWorldPorts<'w, 'a> {
    /// Open the world's ports of run `run_id` on `node`.
    pub fn open(
        node: &pegsim_transport::IpcNode,
        run_id: &str,
        waiter: &'w mut Waiter<'a>,
        sensor_bytes: u64,
        wake: WakeKind,
    ) -> Result<Self, TransportError> {
        let mut observations = Vec::new();
        let mut wakes = Vec::new();
        let mut commands = Vec::new();
        let mut command_writers = Vec::new();
        let mut frames = Vec::new();
        for agent in AgentId::ALL {
            if sensor_bytes > 0 {
                frames.push(frame_publisher(
                    node,
                    &names::sensor(run_id, agent),
                    sensor_bytes as usize,
                )?);
            }
            observations.push(publisher(node, &names::observation(run_id, agent))?);
            wakes.push(waker(node, run_id, &agent.name(), wake)?);
            let command = names::command(run_id, agent);
            command_writers.push(Writers::role(&command, run_id, &agent.name()));
            commands.push(subscriber(node, &command)?);
        }
        let team_down = names::team_down(run_id);
        let team_up = subscriber::<TeamMessage>(node, &names::team_up(run_id))?;
        let team_up_writers = Writers::new(
            team_up.service(),
            (1..=N_PURSUERS)
                .map(|n| node_name(run_id, &format!("p{n}")))
                .collect(),
        );
        Ok(IpcWorldPorts {
            team_up,
            team_up_writers,
            resume: publisher(node, &names::team_resume(run_id))?,
            observations,
            wakes,
            commands,
            command_writers,
            team_writers: Writers::role(&team_down, run_id, "coordinator"),
            team: subscriber(node, &team_down)?,
            coordinator: waker(node, run_id, "coordinator", wake)?,
            truth: publisher(node, &names::truth(run_id))?,
            waiter,
            last_sent: [None; N_ROBOTS],
            frames,
        })
    }
}

impl WorldPorts for IpcWorldPorts<'_, '_> {
    fn send_truth(&mut self, truth: &GroundTruth) -> Result<(), LinkError> {
        Ok(self.truth.send(*truth)?)
    }

    fn stage_frame(&mut self, agent: usize, tick: u64) -> Result<(), LinkError> {
        if let Some(frames) = self.frames.get(agent) {
            frames.send(tick, sensor::base(tick, agent as u8))?;
        }
        Ok(())
    }

    fn expect_commands(&mut self, tick: u64, commands: u32) {
        self.waiter.expect_answers(tick, commands);
    }

    fn send_observation(&mut self, agent: usize, obs: &Observation) -> Result<(), LinkError> {
        self.observations[agent].send(*obs)?;
        if obs.game_over == 0 {
            // One of a pursuer's two inputs of the tick (its doorbell rings for the last).
            self.wakes[agent].wake_answer(obs.tick)?;
        } else {
            // The end is looked at at once, whatever else the agent waits for.
            self.wakes[agent].wake(EVENT_DATA)?;
        }
        self.last_sent[agent] = Some(*obs);
        Ok(())
    }

    fn wait(&mut self, until: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError> {
        let commands = &self.commands;
        let writers = &mut self.command_writers;
        let team = &self.team;
        let team_writers = &mut self.team_writers;
        let (team_up, team_up_writers) = (&self.team_up, &mut self.team_up_writers);
        let senders = &self.observations;
        let wakes = &self.wakes;
        let last = &self.last_sent;
        let mut resent: Vec<usize> = Vec::new();
        // The inbox may refuse a message; the wait ends at once with that error.
        let mut refused: Option<LinkError> = None;
        let outcome = self.waiter.wait_until(until, &mut || {
            let mut resend = [false; N_ROBOTS];
            let mut take = |arrival| match inbox.arrived(arrival) {
                Ok(r) => resend.iter_mut().zip(r).for_each(|(a, b)| *a |= b),
                Err(e) => drop(refused.get_or_insert(e)),
            };
            // Before the commands: a pursuer's message of k is in before its command of k.
            team_up.drain_from(team_up_writers, |m| take(Arrival::TeamUp(m)))?;
            for (i, (rx, w)) in commands.iter().zip(writers.iter_mut()).enumerate() {
                rx.drain_from(w, |c| take(Arrival::Command(i, c)))?;
            }
            team.drain_from(team_writers, |s| take(Arrival::Team(s)))?;
            for (i, _) in resend.iter().enumerate().filter(|(_, &r)| r) {
                if let Some(obs) = last[i] {
                    senders[i].send(obs)?;
                    wakes[i].wake(EVENT_DATA)?;
                    resent.push(i);
                }
            }
            Ok(refused.is_some() || inbox.ready())
        })?;
        for i in resent {
            tracing::info!(who = %who(i), "a restarted process said hello; observation sent again");
        }
        if let Some(e) = refused {
            return Err(e);
        }
        Ok(match outcome {
            WaitOutcome::Ready => Waited::Ready,
            WaitOutcome::TimedOut => Waited::TimedOut,
            WaitOutcome::Terminated => Waited::Terminated,
            WaitOutcome::Orphaned => Waited::Orphaned,
            // Only for a waiter that asked for it; the world does not.
            WaitOutcome::GameOver => Waited::Terminated,
        })
    }

    fn wait_stats(&self) -> Option<WaitStats> {
        Some(self.waiter.stats())
    }

    fn hand_on(
        &mut self,
        messages: &[[Option<TeamMessage>; 2]; N_PURSUERS],
    ) -> Result<(), LinkError> {
        for m in messages.iter().flatten().flatten() {
            self.resume.send(*m)?;
        }
        tracing::info!("a coordinator said hello; the pursuers' last team messages handed on");
        Ok(self.coordinator.wake(EVENT_DATA)?)
    }

    /// Tell the coordinator the game is over (agents learn it from their last observation).
    fn announce_game_over(&mut self) -> Result<(), LinkError> {
        Ok(self.coordinator.wake(EVENT_GAME_OVER)?)
    }

    fn foreign_samples(&self) -> ForeignSamples {
        let mut out: ForeignSamples = AgentId::ALL
            .iter()
            .zip(&self.command_writers)
            .map(|(a, w)| (format!("cmd/{}", a.name()), w.foreign()))
            .collect();
        out.insert("team/down".into(), self.team_writers.foreign());
        out.insert("team/up".into(), self.team_up_writers.foreign());
        out
    }
}
