//! The coordinator's ports over Unix domain sockets (`--transport uds`, see
//! [`pegsim_transport::uds`]): listen for the three pursuers, connect to the world, and relay
//! each tick's team state to the pursuers first, then the world, through the same
//! [`crate::relay::relay`] as over iceoryx2. The world closing its connection is the end of
//! the game. No fault tolerance ([`CoordinatorPorts::tolerates_faults`] is false): a tick that
//! does not complete within the deadline is an error; a pursuer leaves only at the end.

use std::os::fd::BorrowedFd;
use std::time::{Duration, Instant};

use pegsim_interfaces::{TeamMessage, TeamState};
use pegsim_transport::uds::{
    connect, peer_closed, pursuer_roles, socket_path, wait_readable, Conn, Listener, Readable,
    ROLE_COORDINATOR,
};
use pegsim_transport::{LossPolicy, TransportError, WaitOutcome, WaitStrategy};

use crate::relay::{relay, CoordinatorExit, CoordinatorPorts, Inbox};

/// Run the coordinator of run `run_id` over Unix sockets. `deadline` bounds the wait for a
/// tick's messages once the first has come; `idle` the start-up and the wait for a tick.
pub fn run(
    run_id: &str,
    strategy: WaitStrategy,
    deadline: Duration,
    idle: Duration,
) -> Result<CoordinatorExit, TransportError> {
    // The role first: a second coordinator must not replace the live one's socket.
    let _seat = pegsim_transport::open_node(run_id, "coordinator")?;
    let listener = Listener::bind(&socket_path(run_id, "coordinator"))?;
    let world = connect(
        &socket_path(run_id, "world"),
        ROLE_COORDINATOR,
        "world",
        idle,
    )?;
    let pursuers = listener
        .accept_roles(&pursuer_roles(), |n| format!("p{n}"), idle)?
        .into_iter()
        .map(Some)
        .collect();
    let mut ports = UdsCoordinatorPorts {
        world,
        pursuers,
        strategy,
        world_closed: false,
    };
    // Without fault tolerance the policy changes nothing: every tick is whole or an error.
    relay(&mut ports, LossPolicy::Pause, deadline, idle)
}

/// The coordinator's connections.
struct UdsCoordinatorPorts {
    world: Conn,
    /// By pursuer slot; `None` once it left.
    pursuers: Vec<Option<Conn>>,
    strategy: WaitStrategy,
    world_closed: bool,
}

impl CoordinatorPorts for UdsCoordinatorPorts {
    fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError> {
        for slot in self.pursuers.iter_mut() {
            if let Some(p) = slot {
                match p.send(state) {
                    // A pursuer ends on its game-over observation, which may come before the
                    // last team state: it is gone, not failed.
                    Err(e) if peer_closed(&e) => *slot = None,
                    sent => sent?,
                }
            }
        }
        if self.world_closed {
            return Ok(());
        }
        // The world does not wait for the team state, so it may have played its last tick
        // and closed before the last state reaches it: that is the end of the game, not an
        // error.
        match self.world.send(state) {
            Err(e) if peer_closed(&e) => {
                self.world_closed = true;
                Ok(())
            }
            sent => sent,
        }
    }

    /// The connection is the hello.
    fn send_hello(&mut self, _: &TeamState) -> Result<(), TransportError> {
        Ok(())
    }

    /// A restarted pursuer's request goes to the pursuers only.
    fn send_reply(&mut self, states: &[TeamState]) -> Result<(), TransportError> {
        for state in states {
            for p in self.pursuers.iter_mut().flatten() {
                p.send(state)?;
            }
        }
        Ok(())
    }

    /// Ends as timed out, with [`Self::game_over`] true, once the world closed its socket.
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn Inbox,
    ) -> Result<WaitOutcome, TransportError> {
        while !inbox.ready() {
            let fds: Vec<BorrowedFd> = std::iter::once(self.world.fd())
                .chain(self.pursuers.iter().flatten().map(Conn::fd))
                .collect();
            let which = match wait_readable(&fds, self.strategy, until)? {
                Readable::Ready(which) => which,
                Readable::Orphaned => return Ok(WaitOutcome::Orphaned),
                Readable::TimedOut => return Ok(WaitOutcome::TimedOut),
            };
            drop(fds);
            // Positions in the poll set: 0 the world, then the pursuers still connected.
            let live: Vec<usize> = (0..self.pursuers.len())
                .filter(|&i| self.pursuers[i].is_some())
                .collect();
            for w in which {
                if w == 0 {
                    // The world sends the coordinator nothing; readable means it closed: the
                    // game is over.
                    self.world_closed = true;
                    return Ok(WaitOutcome::TimedOut);
                }
                let slot = live[w - 1];
                let Some(conn) = self.pursuers[slot].as_mut() else {
                    continue;
                };
                match conn.recv::<TeamMessage>() {
                    Ok(Some(m)) if m.from as usize == slot + 1 => inbox.arrived(m),
                    Ok(Some(m)) => tracing::warn!(from = m.from, "team message refused"),
                    // A pursuer leaves when it has the game-over observation; the world's
                    // closing follows.
                    Ok(None) => self.pursuers[slot] = None,
                    Err(e) if peer_closed(&e) => self.pursuers[slot] = None,
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(WaitOutcome::Ready)
    }

    fn game_over(&self) -> bool {
        self.world_closed
    }

    fn tolerates_faults(&self) -> bool {
        false
    }
}
