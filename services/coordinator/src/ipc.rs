//! The coordinator process over iceoryx2: gather every live pursuer's team message of tick k
//! (or what came by the deadline), relay them as team state k, wake the world.

use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{TeamMessage, TeamState, HELLO_TICK, N_PURSUERS, PROTOCOL_VERSION};
use pegsim_transport::{
    listener, node_name, notifier, open_node, publisher, subscriber, with_waiter, LossPolicy,
    TransportError, WaitOutcome, WaitStrategy, Writers, EVENT_DATA,
};

use crate::{stamp_state, Coordinator};
use pegsim_transport::clock::now_ns;

/// How often the coordinator repeats its hello until the first team message comes.
const HELLO_EVERY: Duration = Duration::from_millis(50);

/// How the coordinator's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoordinatorExit {
    /// The world said the game is over.
    GameOver,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The launcher died.
    Orphaned,
    /// Nothing came for the idle timeout.
    Idle,
}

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
    let played = relay(
        &node,
        run_id,
        &up,
        &mut pursuers,
        strategy,
        policy,
        deadline,
        idle,
    );
    *foreign = pursuers.foreign();
    played
}

#[allow(clippy::too_many_arguments)]
fn relay(
    node: &pegsim_transport::IpcNode,
    run_id: &str,
    up: &pegsim_transport::Receiver<TeamMessage>,
    pursuers: &mut Writers,
    strategy: WaitStrategy,
    policy: LossPolicy,
    deadline: Duration,
    idle: Duration,
) -> Result<CoordinatorExit, TransportError> {
    let down = publisher::<TeamState>(node, &names::team_down(run_id))?;
    let world = notifier(node, &names::wake(run_id, "world"))?;
    let wake = listener(node, &names::wake(run_id, "coordinator"))?;
    let hello = TeamState {
        tick: HELLO_TICK,
        valid: 0,
        ..TeamState::default()
    };
    let core = Coordinator::new();

    with_waiter(
        &wake,
        strategy,
        |waiter| -> Result<CoordinatorExit, TransportError> {
            // The world tells the coordinator that the game is over with an event.
            waiter.end_on_game_over();
            let mut last: Option<u64> = None;
            let mut last_state: Option<TeamState> = None;
            let mut asked = false;
            let mut last_hello: Option<Instant> = None;
            let mut greeted = false;
            let mut pending: Vec<TeamMessage> = Vec::new();
            loop {
                // Wait for the first message of a new tick (saying hello until one comes).
                let until = Instant::now() + idle;
                let mut current: Option<u64> = None;
                let outcome = loop {
                    if !greeted && last_hello.is_none_or(|t: Instant| t.elapsed() >= HELLO_EVERY) {
                        last_hello = Some(Instant::now());
                        down.send(hello)?;
                        world.wake(EVENT_DATA)?;
                    }
                    // Until the first team message the wait ends for the next hello; after
                    // it only a notification (or the idle timeout) ends it.
                    let step = match (greeted, last_hello) {
                        (false, Some(t)) => (t + HELLO_EVERY).min(until),
                        _ => until,
                    };
                    let outcome = waiter.wait_until(step, &mut || {
                        up.drain_from(pursuers, |m| {
                            if m.version != PROTOCOL_VERSION {
                            } else if m.tick == HELLO_TICK {
                                asked = true;
                            } else if last.is_none_or(|t| m.tick >= t) {
                                pending.push(m);
                            }
                        })?;
                        // A restarted pursuer asks for the team state it missed.
                        if std::mem::take(&mut asked) {
                            if let Some(state) = &last_state {
                                down.send(*state)?;
                            }
                        }
                        current = pending.iter().map(|m| m.tick).min();
                        Ok(current.is_some())
                    })?;
                    if waiter.game_over() {
                        return Ok(CoordinatorExit::GameOver);
                    }
                    if outcome != WaitOutcome::TimedOut || Instant::now() >= until {
                        break outcome;
                    }
                };
                match outcome {
                    WaitOutcome::Ready => {}
                    WaitOutcome::Terminated => return Ok(CoordinatorExit::Terminated),
                    WaitOutcome::Orphaned => return Ok(CoordinatorExit::Orphaned),
                    WaitOutcome::GameOver => return Ok(CoordinatorExit::GameOver),
                    WaitOutcome::TimedOut => return Ok(CoordinatorExit::Idle),
                }
                greeted = true;
                let Some(tick) = current else { continue };
                // Then for every live pursuer's message of that tick.
                let alive = core.alive();
                let complete = |pending: &[TeamMessage]| {
                    (0..N_PURSUERS).all(|i| {
                        !alive[i]
                            || pending
                                .iter()
                                .any(|m| m.tick == tick && m.from as usize == i + 1)
                    })
                };
                // A tick relayed before comes again when a restarted world publishes it anew
                // (every pursuer answers again, identically) or when the world hands a
                // restarted pursuer its observation again (only that one answers). It is
                // waited for one deadline at most, never held: relayed again if it is whole
                // by then, or once a later tick begins, else dropped (the world already has
                // its team state).
                let resent = last == Some(tick);
                let mut waiting = true;
                // Under stall the world waits `deadline` for this tick's team state too: give
                // up on a missing pursuer in half of it, so the relay of the others still lands
                // in time (else every tick without that pursuer would miss the team state too).
                let patience = match policy {
                    LossPolicy::Stall => deadline / 2,
                    LossPolicy::Pause => deadline,
                };
                while waiting {
                    let outcome = waiter.wait_until(Instant::now() + patience, &mut || {
                        up.drain_from(pursuers, |m| {
                            if m.version != PROTOCOL_VERSION {
                            } else if m.tick == HELLO_TICK {
                                asked = true;
                            } else if m.tick >= tick {
                                pending.push(m);
                            }
                        })?;
                        if std::mem::take(&mut asked) {
                            if let Some(state) = &last_state {
                                down.send(*state)?;
                            }
                        }
                        let moved_on = resent && pending.iter().any(|m| m.tick > tick);
                        Ok(complete(&pending) || moved_on)
                    })?;
                    match outcome {
                        WaitOutcome::Terminated => return Ok(CoordinatorExit::Terminated),
                        WaitOutcome::Orphaned => return Ok(CoordinatorExit::Orphaned),
                        WaitOutcome::GameOver => return Ok(CoordinatorExit::GameOver),
                        WaitOutcome::Ready => waiting = false,
                        WaitOutcome::TimedOut if waiter.game_over() => {
                            return Ok(CoordinatorExit::GameOver)
                        }
                        WaitOutcome::TimedOut if resent => waiting = false,
                        WaitOutcome::TimedOut if policy == LossPolicy::Pause => {
                            tracing::warn!(tick, "team messages missing; holding the tick (pause)")
                        }
                        WaitOutcome::TimedOut => {
                            tracing::warn!(
                                tick,
                                "team messages missing; relaying what came (stall)"
                            );
                            waiting = false;
                        }
                    }
                }
                if resent && !complete(&pending) {
                    pending.retain(|m| m.tick > tick);
                    continue;
                }
                let gathered_ns = now_ns();
                let mut slots: [Option<TeamMessage>; N_PURSUERS] = [None; N_PURSUERS];
                for m in pending.iter().filter(|m| m.tick == tick) {
                    if let Some(slot) = (m.from as usize)
                        .checked_sub(1)
                        .and_then(|i| slots.get_mut(i))
                    {
                        *slot = Some(*m);
                    }
                }
                pending.retain(|m| m.tick > tick);
                // Under stall, a pursuer whose message did not come is lost to the team this
                // tick (it re-joins when its messages come again).
                let mut relay = core.clone();
                if policy == LossPolicy::Stall {
                    for (i, slot) in slots.iter().enumerate() {
                        relay.set_alive(i as u8 + 1, slot.is_some());
                    }
                }
                let state = stamp_state(relay.relay(tick, &slots), gathered_ns);
                down.send(state)?;
                last_state = Some(state);
                world.wake(EVENT_DATA)?;
                last = Some(tick);
            }
        },
    )?
}
