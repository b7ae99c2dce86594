//! The coordinator's ports over iceoryx2 ([`CoordinatorPorts`] for [`crate::relay::relay`]):
//! team messages in on `team/up` (only from the run's pursuers' nodes), team states out on
//! `team/down`, the world woken after each, and the wait on the coordinator's one wake-up
//! listener, which also carries the world's game-over event.

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{TeamMessage, TeamState, N_PURSUERS};
use pegsim_transport::{
    listener, node_name, notifier, open_node, publisher, subscriber, with_waiter, LossPolicy,
    Receiver, Sender, TransportError, WaitOutcome, WaitStrategy, Waiter, Waker, Writers,
    EVENT_DATA,
};

use crate::relay::{relay, CoordinatorPorts, Inbox};

pub use crate::relay::CoordinatorExit;

/// Run the coordinator of run `run_id`. `deadline` bounds the wait for the rest of a tick's
/// messages once the first has come; `idle` the wait for a tick to begin. Team messages count
/// only from the run's pursuers' nodes; `foreign` counts the others (ignored).
pub fn run(
    run_id: &str,
    strategy: WaitStrategy,
    policy: LossPolicy,
    deadline: Duration,
    idle: Duration,
    foreign: &mut u64,
) -> Result<CoordinatorExit, TransportError> {
    let node = open_node(run_id, "coordinator")?;
    let up = subscriber::<TeamMessage>(&node, &names::team_up(run_id))?;
    let mut pursuers = Writers::new(
        up.service(),
        (1..=N_PURSUERS)
            .map(|n| node_name(run_id, &format!("p{n}")))
            .collect(),
    );
    let down = publisher::<TeamState>(&node, &names::team_down(run_id))?;
    let world = notifier(&node, &names::wake(run_id, "world"))?;
    let wake = listener(&node, &names::wake(run_id, "coordinator"))?;
    let played = with_waiter(&wake, strategy, |waiter| {
        // The world tells the coordinator that the game is over with an event.
        waiter.end_on_game_over();
        let mut ports = IpcCoordinatorPorts {
            up: &up,
            pursuers: &mut pursuers,
            down,
            world,
            waiter,
        };
        relay(&mut ports, policy, deadline, idle)
    });
    *foreign = pursuers.foreign();
    played?
}

/// The coordinator's iceoryx2 ports.
struct IpcCoordinatorPorts<'p, 'w, 'a> {
    up: &'p Receiver<TeamMessage>,
    pursuers: &'p mut Writers,
    down: Sender<TeamState>,
    world: Waker,
    waiter: &'w mut Waiter<'a>,
}

impl CoordinatorPorts for IpcCoordinatorPorts<'_, '_, '_> {
    fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError> {
        self.down.send(*state)?;
        self.world.wake(EVENT_DATA)
    }

    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn Inbox,
    ) -> Result<WaitOutcome, TransportError> {
        let (up, pursuers, down) = (self.up, &mut *self.pursuers, &self.down);
        self.waiter.wait_until(until, &mut || {
            up.drain_from(pursuers, |m| inbox.arrived(m))?;
            // A restarted pursuer asks for the team state it missed.
            if let Some(state) = inbox.take_reply() {
                down.send(state)?;
            }
            Ok(inbox.ready())
        })
    }

    fn game_over(&self) -> bool {
        self.waiter.game_over()
    }
}
