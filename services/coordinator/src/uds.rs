//! The coordinator over Unix domain sockets (`--transport uds`, see
//! [`pegsim_transport::uds`]): listen for the three pursuers, connect to the world, and each
//! tick relay every pursuer's team message as the team state, to the pursuers first, then the
//! world. The world closing its connection is the end of the game. No fault tolerance: a
//! pursuer that leaves before the end, or a tick that does not complete within the deadline,
//! is an error.

use std::os::fd::BorrowedFd;
use std::time::{Duration, Instant};

use pegsim_interfaces::{TeamMessage, N_PURSUERS, PROTOCOL_VERSION};
use pegsim_transport::clock::now_ns;
use pegsim_transport::uds::{
    connect, pursuer_roles, socket_path, wait_readable, Conn, Listener, Readable, ROLE_COORDINATOR,
};
use pegsim_transport::{TransportError, WaitStrategy};

use crate::ipc::CoordinatorExit;
use crate::{stamp_state, Coordinator};

fn protocol(what: String) -> TransportError {
    TransportError::io("relay", "coordinator", what)
}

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
    let mut world = connect(
        &socket_path(run_id, "world"),
        ROLE_COORDINATOR,
        "world",
        idle,
    )?;
    let mut pursuers: Vec<Option<Conn>> = listener
        .accept_roles(&pursuer_roles(), |n| format!("p{n}"), idle)?
        .into_iter()
        .map(Some)
        .collect();
    let core = Coordinator::new();
    let mut pending: Vec<TeamMessage> = Vec::new();
    let mut tick_began: Option<Instant> = None;
    loop {
        // Relay every tick whose messages are all in (oldest first).
        while let Some(tick) = pending.iter().map(|m| m.tick).min() {
            let mut slots: [Option<TeamMessage>; N_PURSUERS] = [None; N_PURSUERS];
            for m in pending.iter().filter(|m| m.tick == tick) {
                if let Some(slot) = (m.from as usize)
                    .checked_sub(1)
                    .and_then(|i| slots.get_mut(i))
                {
                    *slot = Some(*m);
                }
            }
            if slots.iter().any(Option::is_none) {
                break;
            }
            let state = stamp_state(core.relay(tick, &slots), now_ns());
            for p in pursuers.iter_mut().flatten() {
                p.send(&state)?;
            }
            world.send(&state)?;
            pending.retain(|m| m.tick > tick);
            tick_began = None;
        }
        let until = match tick_began {
            Some(t) => t + deadline,
            None => Instant::now() + idle,
        };
        let fds: Vec<BorrowedFd> = std::iter::once(world.fd())
            .chain(pursuers.iter().flatten().map(Conn::fd))
            .collect();
        let which = match wait_readable(&fds, strategy, until)? {
            Readable::Ready(which) => which,
            Readable::Orphaned => return Ok(CoordinatorExit::Orphaned),
            Readable::TimedOut if tick_began.is_some() => {
                return Err(protocol(format!(
                    "team messages of tick {:?} missing after {} ms (the uds transport has no fault tolerance)",
                    pending.iter().map(|m| m.tick).min(),
                    deadline.as_millis()
                )))
            }
            Readable::TimedOut => return Ok(CoordinatorExit::Idle),
        };
        drop(fds);
        // Positions in the poll set: 0 the world, then the pursuers still connected.
        let live: Vec<usize> = (0..pursuers.len())
            .filter(|&i| pursuers[i].is_some())
            .collect();
        for w in which {
            if w == 0 {
                // The world sends the coordinator nothing; readable means it closed: the game
                // is over.
                return Ok(CoordinatorExit::GameOver);
            }
            let slot = live[w - 1];
            let Some(conn) = pursuers[slot].as_mut() else {
                continue;
            };
            match conn.recv::<TeamMessage>()? {
                Some(m) if m.version == PROTOCOL_VERSION && m.from as usize == slot + 1 => {
                    tick_began.get_or_insert_with(Instant::now);
                    pending.push(m);
                }
                Some(m) => tracing::warn!(from = m.from, "team message refused"),
                // A pursuer leaves when it has the game-over observation; the world's
                // closing follows.
                None => pursuers[slot] = None,
            }
        }
    }
}
