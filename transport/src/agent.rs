//! The agent side of the lockstep tick, for the evader and the pursuers alike.
//!
//! An agent subscribes to its own observation service only (never the ground truth), waits for
//! observation k (pursuers also for the team state of k−1), decides, and publishes its command
//! k (pursuers also their team message k), then wakes the world (and the coordinator). Until
//! its first observation it repeats a hello command so the world knows it is up.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{
    AgentId, Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK, PROTOCOL_VERSION,
};

use crate::{
    listener, notifier, open_node, publisher, subscriber, with_waiter, Receiver, Sender,
    TransportError, WaitOutcome, WaitStrategy, Waker, EVENT_DATA, POLL,
};

/// How often an agent repeats its hello until the world answers.
const HELLO_EVERY: Duration = Duration::from_millis(50);
/// Team states a pursuer keeps (the world never goes back more than the tick in flight).
const TEAM_STATES_KEPT: usize = 4;

/// The decision of one tick: the command, and for pursuers the team message.
pub type Decide<'a> =
    dyn FnMut(&Observation, &TeamState) -> (WheelCommand, Option<TeamMessage>) + 'a;

/// How an agent's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentExit {
    /// The world said the game is over.
    GameOver,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The launcher died.
    Orphaned,
    /// No observation came for the idle timeout.
    Idle,
}

struct TeamPorts {
    up: Sender<TeamMessage>,
    down: Receiver<TeamState>,
    wake: Waker,
}

/// Run agent `agent` of run `run_id` until the game ends. `idle` bounds the wait for the next
/// observation (a world that never comes); `team_patience`, if set (the `stall` policy), the
/// wait of a pursuer for the team state once its observation has come: after it, the pursuer
/// decides on its own observations alone.
pub fn run(
    run_id: &str,
    agent: AgentId,
    strategy: WaitStrategy,
    idle: Duration,
    team_patience: Option<Duration>,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    let node = open_node(run_id, &agent.name())?;
    let obs_in: Receiver<Observation> = subscriber(&node, &names::observation(run_id, agent))?;
    let cmd_out: Sender<WheelCommand> = publisher(&node, &names::command(run_id, agent))?;
    let world = notifier(&node, &names::wake(run_id, "world"))?;
    let team = match agent {
        AgentId::Pursuer(_) => Some(TeamPorts {
            up: publisher(&node, &names::team_up(run_id))?,
            down: subscriber(&node, &names::team_down(run_id))?,
            wake: notifier(&node, &names::wake(run_id, "coordinator"))?,
        }),
        AgentId::Evader => None,
    };
    let wake = listener(&node, &names::wake(run_id, &agent.name()))?;
    let index = agent.index() as u8;
    let hello = WheelCommand {
        version: PROTOCOL_VERSION,
        agent: index,
        tick: HELLO_TICK,
        ..WheelCommand::default()
    };

    with_waiter(
        &wake,
        strategy,
        |waiter| -> Result<AgentExit, TransportError> {
            let mut latest: Option<Observation> = None;
            // The latest team states by tick: a restarted world publishes the tick in flight
            // again, and a pursuer must answer it as before, on the team state of k−1 — not
            // on the state of k that the coordinator relayed before the world died.
            let mut team_states: VecDeque<TeamState> = VecDeque::with_capacity(TEAM_STATES_KEPT);
            let mut team_tick: Option<u64> = None;
            let mut last_tick: Option<u64> = None;
            let mut observed_at = Instant::now();
            let mut greeted = false;
            let mut last_hello: Option<Instant> = None;
            loop {
                let until = Instant::now() + idle;
                let outcome = loop {
                    if !greeted && last_hello.is_none_or(|t: Instant| t.elapsed() >= HELLO_EVERY) {
                        last_hello = Some(Instant::now());
                        cmd_out.send(hello)?;
                        world.wake(EVENT_DATA)?;
                        // A (re)started pursuer also asks the coordinator for the last team
                        // state, which was relayed before it existed.
                        if let Some(t) = &team {
                            t.up.send(TeamMessage {
                                from: index,
                                tick: HELLO_TICK,
                                ..TeamMessage::default()
                            })?;
                            t.wake.wake(EVENT_DATA)?;
                        }
                    }
                    let step = (Instant::now() + POLL).min(until);
                    let outcome = waiter.wait_until(step, &mut || {
                        obs_in.drain(|o| {
                            if o.version == PROTOCOL_VERSION
                                && last_tick.is_none_or(|t| o.tick >= t || o.game_over == 1)
                            {
                                tracing::trace!(
                                    tick = o.tick,
                                    game_over = o.game_over,
                                    "observation"
                                );
                                if latest.is_none() {
                                    observed_at = Instant::now();
                                }
                                latest = Some(o);
                            }
                        })?;
                        if let Some(t) = &team {
                            t.down.drain(|s| {
                                if s.version == PROTOCOL_VERSION
                                    && s.tick != HELLO_TICK
                                    && s.valid == 1
                                {
                                    team_states.retain(|kept| kept.tick != s.tick);
                                    if team_states.len() == TEAM_STATES_KEPT {
                                        team_states.pop_front();
                                    }
                                    team_states.push_back(s);
                                    team_tick = team_tick.max(Some(s.tick));
                                }
                            })?;
                        }
                        let Some(o) = &latest else { return Ok(false) };
                        // Pursuers decide on the team state of k−1 (none exists before tick 1).
                        let team_ready = team.is_none()
                            || o.tick == 0
                            || o.game_over == 1
                            || team_tick.is_some_and(|t| t + 1 >= o.tick);
                        let given_up = team_patience.is_some_and(|p| observed_at.elapsed() >= p);
                        Ok(team_ready || given_up)
                    })?;
                    if outcome != WaitOutcome::TimedOut || Instant::now() >= until {
                        break outcome;
                    }
                };
                match outcome {
                    WaitOutcome::Ready => {}
                    WaitOutcome::Terminated => return Ok(AgentExit::Terminated),
                    WaitOutcome::Orphaned => return Ok(AgentExit::Orphaned),
                    WaitOutcome::TimedOut => return Ok(AgentExit::Idle),
                }
                greeted = true;
                let Some(obs) = latest.take() else { continue };
                if obs.game_over == 1 {
                    return Ok(AgentExit::GameOver);
                }
                let team_in = team_states
                    .iter()
                    .find(|s| s.tick + 1 == obs.tick)
                    .copied()
                    .unwrap_or_default();
                let (cmd, msg) = decide(&obs, &team_in);
                cmd_out.send(cmd)?;
                world.wake(EVENT_DATA)?;
                if let (Some(t), Some(m)) = (&team, msg) {
                    t.up.send(m)?;
                    t.wake.wake(EVENT_DATA)?;
                }
                last_tick = Some(obs.tick);
            }
        },
    )?
}
