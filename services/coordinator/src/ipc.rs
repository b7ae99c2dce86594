//! The coordinator's ports over iceoryx2 ([`CoordinatorPorts`] for [`crate::relay::relay`]):
//! team messages in on `team/up` (only from the run's pursuers' nodes), team states out on
//! `team/down`, the pursuers woken after each (they wait for it; the world does not), and the
//! wait on the coordinator's one wake-up (doorbell or listener), which also carries the
//! world's game-over.

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{TeamMessage, TeamState, HELLO_TICK, N_PURSUERS};
use pegsim_transport::{
    ear, node_name, open_node, publisher, subscriber, waker, with_ear, LossPolicy, Receiver,
    Sender, TransportError, WaitOutcome, WaitStrategy, Waiter, WakeKind, Waker, Writers,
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
    wake: WakeKind,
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
    // The pursuers' last messages, from the world only, when this coordinator says hello.
    let resume = subscriber::<TeamMessage>(&node, &names::team_resume(run_id))?;
    let mut world = Writers::role(resume.service(), run_id, "world");
    let wakes = (1..=N_PURSUERS)
        .map(|n| waker(&node, run_id, &format!("p{n}"), wake))
        .collect::<Result<Vec<_>, _>>()?;
    let ear = ear(&node, run_id, "coordinator", wake)?;
    let played = with_ear(&ear, strategy, |waiter| {
        // The world tells the coordinator that the game is over with an event.
        waiter.end_on_game_over();
        let mut ports = IpcCoordinatorPorts {
            up: &up,
            pursuers: &mut pursuers,
            resume: &resume,
            world: &mut world,
            down,
            wakes,
            waiter,
        };
        relay(&mut ports, policy, deadline, idle)
    });
    *foreign = pursuers.foreign() + world.foreign();
    played?
}

/// The coordinator's iceoryx2 ports.
struct IpcCoordinatorPorts<'p, 'w, 'a> {
    up: &'p Receiver<TeamMessage>,
    pursuers: &'p mut Writers,
    /// What the world hands on when this coordinator says hello, from the world's node.
    resume: &'p Receiver<TeamMessage>,
    world: &'p mut Writers,
    down: Sender<TeamState>,
    /// The pursuers' wake-up services: they wait for the team state themselves.
    wakes: Vec<Waker>,
    waiter: &'w mut Waiter<'a>,
}

/// Wake every pursuer: a team state (or a hello) is on `team/down`. The world is not woken:
/// it does not wait for the team state, and reads it whenever a command wakes it.
fn wake_pursuers(wakes: &[Waker]) -> Result<(), TransportError> {
    wakes.iter().try_for_each(|w| w.wake(EVENT_DATA))
}

/// Wake every pursuer for the team state of `tick`, one of the two inputs of its tick `tick`
/// + 1 (over a doorbell only the last of the two rings: `Bell::ring_answer`).
fn wake_pursuers_for(wakes: &[Waker], tick: u64) -> Result<(), TransportError> {
    wakes.iter().try_for_each(|w| w.wake_answer(tick + 1))
}

impl CoordinatorPorts for IpcCoordinatorPorts<'_, '_, '_> {
    fn send_state(&mut self, state: &TeamState) -> Result<(), TransportError> {
        self.down.send(*state)?;
        if state.tick == HELLO_TICK {
            wake_pursuers(&self.wakes)
        } else {
            wake_pursuers_for(&self.wakes, state.tick)
        }
    }

    /// A restarted pursuer asked for the team states it missed.
    fn send_reply(&mut self, states: &[TeamState]) -> Result<(), TransportError> {
        for state in states {
            self.down.send(*state)?;
        }
        wake_pursuers(&self.wakes)
    }

    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn Inbox,
    ) -> Result<WaitOutcome, TransportError> {
        let (up, pursuers) = (self.up, &mut *self.pursuers);
        let (resume, world) = (self.resume, &mut *self.world);
        self.waiter.wait_until(until, &mut || {
            resume.drain_from(world, |m| inbox.arrived(m))?;
            up.drain_from(pursuers, |m| inbox.arrived(m))?;
            Ok(inbox.ready())
        })
    }

    fn game_over(&self) -> bool {
        self.waiter.game_over()
    }
}
