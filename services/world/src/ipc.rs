//! The world process's link over iceoryx2: the [`WorldLink`] that publishes each agent's
//! observation on its own service, waits (with a deadline) for every command and for the
//! coordinator's team state of the tick, and publishes ground truth for monitors. With
//! `--sensor-bytes N` it also writes each agent's sensor frame of the tick in place in shared
//! memory, on the agent's own service, before the observation; and it records the per-hop
//! latencies of every tick from the stamps in the messages ([`crate::latency`]).

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{
    AgentId, GroundTruth, Observation, TeamState, WheelCommand, HELLO_TICK, N_ROBOTS,
    PROTOCOL_VERSION,
};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{
    frame_publisher, notifier, publisher, sensor, subscriber, FrameSender, LossPolicy, Receiver,
    Sender, TransportError, WaitOutcome, Waiter, Waker, Writers, EVENT_DATA, EVENT_GAME_OVER,
};

use crate::latency::HopRecorder;
use crate::service::WorldLink;

/// Why the world's link stopped.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// iceoryx2 failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// SIGINT or SIGTERM.
    #[error("terminated by a signal")]
    Terminated,
    /// The launcher died.
    #[error("the launcher died")]
    Orphaned,
    /// A process said hello in a way the world cannot play with (another protocol version,
    /// another role's robot index): the run ends at once, naming it.
    #[error("{role} refused: {reason}")]
    Refused {
        /// The role (`evader`, `p1`..`p3`, `coordinator`).
        role: String,
        /// Why, with both versions for a version mismatch.
        reason: String,
    },
    /// Not every process said hello in time.
    #[error("start-up timed out after {waited_ms} ms; missing: {missing}")]
    Startup {
        /// How long we waited.
        waited_ms: u64,
        /// Who never said hello.
        missing: String,
    },
    /// (uds) Some process did not answer within the deadline.
    #[error("tick {tick}: no answer from {missing} within the deadline (the uds transport has no fault tolerance)")]
    Deadline {
        /// The tick.
        tick: u64,
        /// Who did not answer.
        missing: String,
    },
    /// (uds) A process closed its connection mid-game.
    #[error("{0} closed its connection before the game ended (the uds transport has no fault tolerance)")]
    Closed(String),
}

/// Wall-clock pacing for `--realtime`.
#[derive(Debug, Clone, Copy)]
pub struct Pacing {
    /// Game seconds per tick.
    pub dt: f64,
    /// Speed-up over real time (1 = real time).
    pub speed: f64,
}

/// A tick at which the world noticed that someone had not answered: its detection of a dead
/// (or stuck) process.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MissedDeadline {
    /// The tick.
    pub tick: u64,
    /// Who had not answered: agents by name, `coordinator` for the team state.
    pub missing: Vec<String>,
    /// From publishing the tick's observations to declaring them missing, ms.
    pub waited_ms: f64,
}

impl Pacing {
    /// Sleep until tick `tick` is due, counting from `start`.
    pub fn wait_for(&self, start: Instant, tick: u64) {
        // Pacing for people watching, not synchronisation: the lockstep needs no clock.
        let due = start + Duration::from_secs_f64(tick as f64 * self.dt / self.speed);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
}

/// The world's ports.
pub struct IpcWorldLink<'w, 'a> {
    observations: Vec<Sender<Observation>>,
    wakes: Vec<Waker>,
    commands: Vec<Receiver<WheelCommand>>,
    /// Who may write each command service: that agent's node.
    command_writers: Vec<Writers>,
    team: Receiver<TeamState>,
    /// Who may write the team state: the coordinator's node.
    team_writers: Writers,
    coordinator: Waker,
    truth: Sender<GroundTruth>,
    waiter: &'w mut Waiter<'a>,
    deadline: Duration,
    pacing: Option<(Pacing, Instant)>,
    policy: LossPolicy,
    last_published: Option<[Observation; N_ROBOTS]>,
    /// Wall time of each tick, publish to the last command (µs).
    pub tick_micros: Vec<u64>,
    /// Every tick at which some command or the team state missed the deadline.
    pub missed: Vec<MissedDeadline>,
    tick_started: Option<Instant>,
    frames: Vec<FrameSender>,
    sensor_bytes: u64,
    /// The per-hop latencies of every tick.
    pub hops: HopRecorder,
}

fn who(i: usize) -> String {
    AgentId::from_index(i).map_or_else(|| "coordinator".to_string(), |a| a.name())
}

/// Why the world cannot play with a process whose message (for slot `slot`: a robot index, or
/// [`N_ROBOTS`] for the coordinator) carries `version` and robot index `agent`; `None` if it
/// can. (For the coordinator's team state, `agent` is passed as its slot.)
pub fn hello_fault(version: u32, agent: u8, slot: usize) -> Option<String> {
    if version != PROTOCOL_VERSION {
        return Some(format!(
            "it speaks protocol version {version}, this world speaks version {PROTOCOL_VERSION} (docs/protocol.md, \"Versions and sizes\")"
        ));
    }
    if agent as usize != slot {
        return Some(format!(
            "its hello on {}'s command service names robot {agent} ({}); each role says hello with its own robot index",
            who(slot),
            AgentId::from_index(agent as usize).map_or_else(|| "no robot".to_string(), |a| a.name())
        ));
    }
    None
}

impl<'w, 'a> IpcWorldLink<'w, 'a> {
    /// Open the world's ports of run `run_id` on `node`.
    pub fn open(
        node: &pegsim_transport::IpcNode,
        run_id: &str,
        waiter: &'w mut Waiter<'a>,
        deadline: Duration,
        pacing: Option<Pacing>,
        policy: LossPolicy,
        sensor_bytes: u64,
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
            wakes.push(notifier(node, &names::wake(run_id, &agent.name()))?);
            let command = names::command(run_id, agent);
            command_writers.push(Writers::role(&command, run_id, &agent.name()));
            commands.push(subscriber(node, &command)?);
        }
        let team_down = names::team_down(run_id);
        Ok(IpcWorldLink {
            observations,
            wakes,
            commands,
            command_writers,
            team_writers: Writers::role(&team_down, run_id, "coordinator"),
            team: subscriber(node, &team_down)?,
            coordinator: notifier(node, &names::wake(run_id, "coordinator"))?,
            truth: publisher(node, &names::truth(run_id))?,
            waiter,
            deadline,
            pacing: pacing.map(|p| (p, Instant::now())),
            policy,
            last_published: None,
            tick_micros: Vec::new(),
            missed: Vec::new(),
            tick_started: None,
            frames,
            sensor_bytes,
            hops: HopRecorder::new(sensor_bytes),
        })
    }

    /// Wait until every agent and the coordinator have said hello. A hello (or any message
    /// before the game) of another protocol version, or an agent's of another robot index,
    /// ends the wait at once with [`LinkError::Refused`]: waiting on could only time out.
    pub fn await_hellos(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        let mut here = [false; N_ROBOTS + 1];
        // The first hello the world cannot play with: (slot, why).
        let mut refused: Option<(usize, String)> = None;
        let commands = &self.commands;
        let writers = &mut self.command_writers;
        let team = &self.team;
        let team_writers = &mut self.team_writers;
        let outcome = self.waiter.wait_until(start + timeout, &mut || {
            let mut greet = |slot: usize, version: u32, agent: u8, tick: u64| match hello_fault(
                version, agent, slot,
            ) {
                Some(reason) => drop(refused.get_or_insert((slot, reason))),
                None => here[slot] |= tick == HELLO_TICK,
            };
            for (i, (rx, w)) in commands.iter().zip(writers.iter_mut()).enumerate() {
                rx.drain_from(w, |c| greet(i, c.version, c.agent, c.tick))?;
            }
            // The coordinator's hello names no robot: only its version is checked.
            team.drain_from(team_writers, |s| {
                greet(N_ROBOTS, s.version, N_ROBOTS as u8, s.tick)
            })?;
            Ok(refused.is_some() || here.iter().all(|&h| h))
        })?;
        if let Some((slot, reason)) = refused {
            return Err(LinkError::Refused {
                role: who(slot),
                reason,
            });
        }
        match outcome {
            WaitOutcome::Ready => Ok(()),
            WaitOutcome::Terminated => Err(LinkError::Terminated),
            WaitOutcome::Orphaned => Err(LinkError::Orphaned),
            // Only for a waiter that asked for it; the world does not.
            WaitOutcome::GameOver => Err(LinkError::Terminated),
            WaitOutcome::TimedOut => Err(LinkError::Startup {
                waited_ms: start.elapsed().as_millis() as u64,
                missing: (0..=N_ROBOTS)
                    .filter(|&i| !here[i])
                    .map(who)
                    .collect::<Vec<_>>()
                    .join(", "),
            }),
        }
    }

    /// Samples ignored because a foreign writer sent them, by service (`cmd/<agent>`,
    /// `team/down`), every service listed.
    pub fn foreign_samples(&self) -> std::collections::BTreeMap<String, u64> {
        let mut out: std::collections::BTreeMap<String, u64> = AgentId::ALL
            .iter()
            .zip(&self.command_writers)
            .map(|(a, w)| (format!("cmd/{}", a.name()), w.foreign()))
            .collect();
        out.insert("team/down".into(), self.team_writers.foreign());
        out
    }

    /// Tell the coordinator the game is over (agents learn it from their last observation).
    pub fn announce_game_over(&self) -> Result<(), TransportError> {
        self.coordinator.wake(EVENT_GAME_OVER)
    }

    /// The world is stopping before the game ended (a signal): flag `observations` as the
    /// last and send them, and tell the coordinator, so every process of the run ends too.
    pub fn announce_stop(
        &mut self,
        mut observations: [Observation; N_ROBOTS],
    ) -> Result<(), TransportError> {
        for (i, obs) in observations.iter_mut().enumerate() {
            obs.game_over = 1;
            self.observations[i].send(*obs)?;
            self.wakes[i].wake(EVENT_DATA)?;
        }
        self.announce_game_over()
    }
}

impl WorldLink for IpcWorldLink<'_, '_> {
    type Error = LinkError;

    fn publish(
        &mut self,
        observations: &[Observation; N_ROBOTS],
        truth: &GroundTruth,
    ) -> Result<(), LinkError> {
        if let Some((p, start)) = self.pacing {
            p.wait_for(start, truth.tick);
        }
        self.tick_started = Some(Instant::now());
        self.hops.tick_started(truth.tick);
        // Ground truth first: the supervisor must know the game is over before an agent that
        // has its game-over observation exits (else the exit looks like a fault).
        self.truth.send(*truth)?;
        let mut stamped = *observations;
        for (i, obs) in stamped.iter_mut().enumerate() {
            // The frame first, so that it is there when the agent has the observation; none
            // with the last observation, which agents do not answer.
            if obs.game_over == 0 {
                if let Some(frames) = self.frames.get(i) {
                    frames.send(obs.tick, sensor::base(obs.tick, i as u8))?;
                    obs.sensor_bytes = self.sensor_bytes;
                }
            }
            obs.sent_ns = now_ns();
            self.hops.observation_sent(i, obs.sent_ns);
            self.observations[i].send(*obs)?;
            self.wakes[i].wake(EVENT_DATA)?;
        }
        self.hops.published();
        self.last_published = Some(stamped);
        Ok(())
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], LinkError> {
        let mut pending: [Option<WheelCommand>; N_ROBOTS] = [None; N_ROBOTS];
        let mut team_ok = false;
        let started = self.tick_started.unwrap_or_else(Instant::now);
        let mut reported = false;
        let before = self.waiter.stats();
        loop {
            let commands = &self.commands;
            let writers = &mut self.command_writers;
            let team = &self.team;
            let team_writers = &mut self.team_writers;
            let senders = &self.observations;
            let wakes = &self.wakes;
            let last = &self.last_published;
            let hops = &mut self.hops;
            let mut resent: Vec<usize> = Vec::new();
            let outcome = self
                .waiter
                .wait_until(Instant::now() + self.deadline, &mut || {
                    // A hello during a tick is a restarted process: hand it (for the coordinator:
                    // the pursuers, who answer again identically) the observation of this tick.
                    let mut republish = [false; N_ROBOTS];
                    for (i, (rx, w)) in commands.iter().zip(writers.iter_mut()).enumerate() {
                        rx.drain_from(w, |c| {
                            if c.version != PROTOCOL_VERSION || c.agent as usize != i {
                                return;
                            }
                            if c.tick == tick {
                                if pending[i].is_none() {
                                    hops.command(i, &c, now_ns());
                                }
                                pending[i] = Some(c);
                            } else if c.tick == HELLO_TICK {
                                republish[i] = true;
                            }
                        })?;
                    }
                    team.drain_from(team_writers, |s| {
                        if s.tick == tick && s.valid == 1 && !team_ok {
                            hops.team(&s, now_ns());
                            team_ok = true;
                        }
                        if s.tick == HELLO_TICK {
                            republish[1..].iter_mut().for_each(|r| *r = true);
                        }
                    })?;
                    if let Some(obs) = last {
                        for (i, _) in republish.iter().enumerate().filter(|(_, &r)| r) {
                            senders[i].send(obs[i])?;
                            wakes[i].wake(EVENT_DATA)?;
                            resent.push(i);
                        }
                    }
                    Ok(team_ok && pending.iter().all(Option::is_some))
                })?;
            for i in resent {
                tracing::info!(tick, who = %who(i), "a restarted process said hello; observation sent again");
            }
            match outcome {
                WaitOutcome::Ready => break,
                WaitOutcome::Terminated => return Err(LinkError::Terminated),
                WaitOutcome::Orphaned => return Err(LinkError::Orphaned),
                WaitOutcome::GameOver => return Err(LinkError::Terminated),
                WaitOutcome::TimedOut => {
                    let missing: Vec<String> = (0..N_ROBOTS)
                        .filter(|&i| pending[i].is_none())
                        .map(who)
                        .chain((!team_ok).then(|| "coordinator".to_string()))
                        .collect();
                    if !reported {
                        reported = true;
                        self.missed.push(MissedDeadline {
                            tick,
                            missing: missing.clone(),
                            waited_ms: started.elapsed().as_secs_f64() * 1e3,
                        });
                        tracing::warn!(
                            tick,
                            missing = %missing.join(", "),
                            detected_after_ms = started.elapsed().as_millis() as u64,
                            policy = %self.policy,
                            "missed the deadline"
                        );
                    }
                    if self.policy == LossPolicy::Stall {
                        break;
                    }
                }
            }
        }
        if let Some(t) = self.tick_started.take() {
            self.tick_micros.push(t.elapsed().as_micros() as u64);
        }
        let after = self.waiter.stats();
        if after.advanced_by_poll > before.advanced_by_poll {
            let lost = after.pending_after_poll > before.pending_after_poll;
            self.hops.advanced_by_poll("world", lost);
        }
        self.hops.world_waits(self.waiter.stats());
        self.hops.collected();
        Ok(pending)
    }
}
