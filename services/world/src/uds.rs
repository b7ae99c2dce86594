//! The world's ports over Unix domain sockets (`--transport uds`, see
//! [`pegsim_transport::uds`]): the same [`crate::lockstep::Lockstep`] as over iceoryx2, for
//! the game benchmark's baseline. The ports accept every agent and the coordinator on the
//! world's socket, write each agent's observation (then its sensor frame) on the agent's
//! stream, and wait in `poll(2)` for every command and the team state of the tick. Ground
//! truth still goes to monitors over iceoryx2 (the supervisor of `pegsim run` follows the game
//! through it).
//!
//! No fault tolerance ([`WorldPorts::tolerates_faults`] is false): a peer that closes its
//! socket, or misses the deadline, ends the game with an error naming it.

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{GroundTruth, Observation, TeamState, WheelCommand, N_ROBOTS};
use pegsim_transport::uds::{agent_name, socket_path, wait_readable, Conn, Listener, Readable};
use pegsim_transport::{publisher, sensor, IpcNode, Sender, WaitStrategy};

use crate::lockstep::{Arrival, Inbox, LinkError, Waited, WorldPorts};

/// How often a wait looks at the node (SIGINT/SIGTERM) at the latest.
const SIGNAL_CHECK: Duration = Duration::from_millis(100);

/// The world's connections.
pub struct UdsWorldPorts<'n> {
    node: &'n IpcNode,
    agents: Vec<Conn>,
    coordinator: Conn,
    _listener: Listener,
    truth: Sender<GroundTruth>,
    strategy: WaitStrategy,
    frame: Vec<u8>,
    /// The agent whose frame is in `frame`, to follow its next observation.
    staged: Option<usize>,
}

impl<'n> UdsWorldPorts<'n> {
    /// Listen on the run's world socket and accept every agent and the coordinator within
    /// `startup`.
    pub fn open(
        node: &'n IpcNode,
        run_id: &str,
        strategy: WaitStrategy,
        startup: Duration,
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
        Ok(UdsWorldPorts {
            node,
            agents: conns,
            coordinator,
            _listener: listener,
            truth,
            strategy,
            frame: vec![0; sensor_bytes as usize],
            staged: None,
        })
    }

    /// Wait for readable sockets (indices: agents by robot index, then the coordinator),
    /// looking at SIGINT/SIGTERM now and then.
    fn readable(&self, until: Instant) -> Result<Result<Vec<usize>, Waited>, LinkError> {
        loop {
            let fds: Vec<_> = self
                .agents
                .iter()
                .chain(std::iter::once(&self.coordinator))
                .map(Conn::fd)
                .collect();
            let step = until.min(Instant::now() + SIGNAL_CHECK);
            match wait_readable(&fds, self.strategy, step)? {
                Readable::Ready(which) => return Ok(Ok(which)),
                Readable::Orphaned => return Ok(Err(Waited::Orphaned)),
                Readable::TimedOut if Instant::now() >= until => return Ok(Err(Waited::TimedOut)),
                Readable::TimedOut => {
                    if self.node.wait(Duration::ZERO).is_err() {
                        return Ok(Err(Waited::Terminated));
                    }
                }
            }
        }
    }
}

impl WorldPorts for UdsWorldPorts<'_> {
    fn send_truth(&mut self, truth: &GroundTruth) -> Result<(), LinkError> {
        Ok(self.truth.send(*truth)?)
    }

    fn stage_frame(&mut self, agent: usize, tick: u64) -> Result<(), LinkError> {
        sensor::fill(&mut self.frame, sensor::base(tick, agent as u8));
        self.staged = Some(agent);
        Ok(())
    }

    fn send_observation(&mut self, agent: usize, obs: &Observation) -> Result<(), LinkError> {
        self.agents[agent].send(obs)?;
        if self.staged == Some(agent) {
            self.staged = None;
            self.agents[agent].send_bytes(&self.frame)?;
        }
        Ok(())
    }

    fn wait(&mut self, until: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError> {
        while !inbox.ready() {
            let which = match self.readable(until)? {
                Ok(which) => which,
                Err(end) => return Ok(end),
            };
            for i in which {
                let arrival = if i < N_ROBOTS {
                    let conn = &mut self.agents[i];
                    let Some(c) = conn.recv::<WheelCommand>()? else {
                        return Ok(Waited::Closed(conn.who().to_string()));
                    };
                    Arrival::Command(i, c)
                } else {
                    let Some(s) = self.coordinator.recv::<TeamState>()? else {
                        return Ok(Waited::Closed("coordinator".into()));
                    };
                    Arrival::Team(s)
                };
                // Nobody restarts over uds: no hello asks for an observation again.
                inbox.arrived(arrival)?;
            }
        }
        Ok(Waited::Ready)
    }

    fn tolerates_faults(&self) -> bool {
        false
    }
}
