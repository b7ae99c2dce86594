//! The world's link over Unix domain sockets (`--transport uds`, see
//! [`pegsim_transport::uds`]): the same [`WorldLink`] as [`crate::ipc`], for the game
//! benchmark's baseline. It accepts every agent and the coordinator on its socket, writes each
//! agent's observation (then its sensor frame) on the agent's stream, and waits in `poll(2)`
//! for every command and the team state of the tick. Ground truth still goes to monitors over
//! iceoryx2 (the supervisor of `pegsim run` follows the game through it).
//!
//! No fault tolerance: a peer that closes its socket, or misses the deadline, ends the game
//! with an error naming it.

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{
    GroundTruth, Observation, TeamState, WheelCommand, N_ROBOTS, PROTOCOL_VERSION,
};
use pegsim_transport::clock::now_ns;
use pegsim_transport::uds::{agent_name, socket_path, wait_readable, Conn, Listener, Readable};
use pegsim_transport::{publisher, sensor, IpcNode, Sender, WaitStrategy};

use crate::ipc::{hello_fault, LinkError, Pacing};
use crate::latency::HopRecorder;
use crate::service::WorldLink;

/// How often a wait looks at the node (SIGINT/SIGTERM) at the latest.
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// The world's connections.
pub struct UdsWorldLink<'n> {
    node: &'n IpcNode,
    agents: Vec<Conn>,
    coordinator: Conn,
    _listener: Listener,
    truth: Sender<GroundTruth>,
    strategy: WaitStrategy,
    deadline: Duration,
    pacing: Option<(Pacing, Instant)>,
    sensor_bytes: u64,
    frame: Vec<u8>,
    tick_started: Option<Instant>,
    /// Wall time of each tick, publish to the last command (µs).
    pub tick_micros: Vec<u64>,
    /// The per-hop latencies of every tick.
    pub hops: HopRecorder,
}

impl<'n> UdsWorldLink<'n> {
    /// Listen on the run's world socket and accept every agent and the coordinator within
    /// `startup`.
    #[allow(clippy::too_many_arguments)]
    pub fn open(
        node: &'n IpcNode,
        run_id: &str,
        strategy: WaitStrategy,
        deadline: Duration,
        startup: Duration,
        pacing: Option<Pacing>,
        sensor_bytes: u64,
    ) -> Result<Self, LinkError> {
        let listener = Listener::bind(&socket_path(run_id, "world"))?;
        let truth = publisher(node, &names::truth(run_id))?;
        let roles: Vec<u8> = (0..=N_ROBOTS as u8).collect();
        let mut conns = listener.accept_roles(&roles, agent_name, startup)?;
        let coordinator = conns.pop().ok_or_else(|| LinkError::Startup {
            waited_ms: 0,
            missing: "coordinator".into(),
        })?;
        Ok(UdsWorldLink {
            node,
            agents: conns,
            coordinator,
            _listener: listener,
            truth,
            strategy,
            deadline,
            pacing: pacing.map(|p| (p, Instant::now())),
            sensor_bytes,
            frame: vec![0; sensor_bytes as usize],
            tick_started: None,
            tick_micros: Vec::new(),
            hops: HopRecorder::new(sensor_bytes),
        })
    }

    /// Wait for readable sockets (indices: agents by robot index, then the coordinator),
    /// looking at SIGINT/SIGTERM now and then.
    fn wait(&self, until: Instant) -> Result<Option<Vec<usize>>, LinkError> {
        loop {
            let fds: Vec<_> = self
                .agents
                .iter()
                .chain(std::iter::once(&self.coordinator))
                .map(Conn::fd)
                .collect();
            let step = until.min(Instant::now() + SIGNAL_CHECK);
            match wait_readable(&fds, self.strategy, step)? {
                Readable::Ready(which) => return Ok(Some(which)),
                Readable::Orphaned => return Err(LinkError::Orphaned),
                Readable::TimedOut if Instant::now() >= until => return Ok(None),
                Readable::TimedOut => {
                    if self.node.wait(Duration::ZERO).is_err() {
                        return Err(LinkError::Terminated);
                    }
                }
            }
        }
    }
}

impl WorldLink for UdsWorldLink<'_> {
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
        for (i, obs) in observations.iter().enumerate() {
            let mut obs = *obs;
            // Agents do not answer the last observation: it carries no frame.
            let with_frame = self.sensor_bytes > 0 && obs.game_over == 0;
            if with_frame {
                sensor::fill(&mut self.frame, sensor::base(obs.tick, i as u8));
                obs.sensor_bytes = self.sensor_bytes;
            }
            obs.sent_ns = now_ns();
            self.hops.observation_sent(i, obs.sent_ns);
            self.agents[i].send(&obs)?;
            if with_frame {
                self.agents[i].send_bytes(&self.frame)?;
            }
        }
        self.hops.published();
        Ok(())
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], LinkError> {
        let mut pending: [Option<WheelCommand>; N_ROBOTS] = [None; N_ROBOTS];
        let mut team_ok = false;
        let until = Instant::now() + self.deadline;
        while !(team_ok && pending.iter().all(Option::is_some)) {
            let Some(which) = self.wait(until)? else {
                let missing: Vec<String> = (0..N_ROBOTS)
                    .filter(|&i| pending[i].is_none())
                    .map(|i| agent_name(i as u8))
                    .chain((!team_ok).then(|| "coordinator".to_string()))
                    .collect();
                return Err(LinkError::Deadline {
                    tick,
                    missing: missing.join(", "),
                });
            };
            for i in which {
                if i < N_ROBOTS {
                    let conn = &mut self.agents[i];
                    let Some(c) = conn.recv::<WheelCommand>()? else {
                        return Err(LinkError::Closed(conn.who().to_string()));
                    };
                    let received = now_ns();
                    // Over uds the hello is the connection; the command of tick 0 is the
                    // first message that says which protocol the peer speaks.
                    if tick == 0 {
                        if let Some(reason) = hello_fault(c.version, c.agent, i) {
                            return Err(LinkError::Refused {
                                role: agent_name(i as u8),
                                reason,
                            });
                        }
                    }
                    if c.version == PROTOCOL_VERSION
                        && c.agent as usize == i
                        && c.tick == tick
                        && pending[i].is_none()
                    {
                        self.hops.command(i, &c, received);
                        pending[i] = Some(c);
                    }
                } else {
                    let Some(s) = self.coordinator.recv::<TeamState>()? else {
                        return Err(LinkError::Closed("coordinator".into()));
                    };
                    let received = now_ns();
                    if tick == 0 {
                        if let Some(reason) = hello_fault(s.version, N_ROBOTS as u8, N_ROBOTS) {
                            return Err(LinkError::Refused {
                                role: "coordinator".into(),
                                reason,
                            });
                        }
                    }
                    if s.version == PROTOCOL_VERSION && s.tick == tick && s.valid == 1 && !team_ok {
                        self.hops.team(&s, received);
                        team_ok = true;
                    }
                }
            }
        }
        if let Some(t) = self.tick_started.take() {
            self.tick_micros.push(t.elapsed().as_micros() as u64);
        }
        self.hops.collected();
        Ok(pending)
    }
}
