//! The agent side of the lockstep tick, for the evader and the pursuers alike.
//!
//! An agent subscribes to its own observation service only (never the ground truth), waits for
//! observation k (pursuers also for the team state of k−1), decides, and publishes its command
//! k (pursuers also their team message k), then wakes the world (and the coordinator). Until
//! its first observation it repeats a hello command so the world knows it is up.
//!
//! With a sensor frame (`--sensor-bytes`), the agent also waits for the frame of tick k on its
//! own service, reads it whole in shared memory and returns its checksum. Every command carries
//! the agent's benchmark stamps (observation in, frame read, command out, CPU time), which the
//! world turns into the per-hop latencies of the game benchmark.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use pegsim_interfaces::names;
use pegsim_interfaces::{
    AgentId, Observation, TeamMessage, TeamState, WheelCommand, HELLO_TICK, PROTOCOL_VERSION,
};

use crate::clock::{now_ns, process_cpu_ns};
use crate::{
    frame_subscriber, listener, notifier, open_node, publisher, sensor, subscriber, with_waiter,
    Receiver, Sender, TransportError, WaitOutcome, WaitStrategy, Waker, Writers, EVENT_DATA, POLL,
};

/// The bit of [`WheelCommand::reserved`] an agent sets when its wait for the tick's
/// observation (and team state) moved on because it polled, not because it was woken: the
/// world counts such ticks (`advanced_by_poll`). The game never reads it.
pub const POLLED: u8 = 1;

/// The bit of [`WheelCommand::reserved`] an agent sets when, besides [`POLLED`], its wait
/// found notifications waiting in its listener after a poll timeout: the notification had come
/// but the WaitSet was not woken for it — a lost wake-up. A poll without it is a late one (the
/// sample was there before its notification, e.g. the sender was preempted between the two).
pub const FOUND_PENDING: u8 = 2;

/// How often an agent repeats its hello until the world answers.
const HELLO_EVERY: Duration = Duration::from_millis(50);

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
    from_coordinator: Writers,
}

/// What an agent read of its sensor frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameRead {
    /// The frame's tick.
    pub tick: u64,
    /// Its checksum ([`sensor::checksum`]).
    pub sum: u64,
    /// When it had been read (`CLOCK_MONOTONIC` ns).
    pub done_ns: u64,
}

/// Fill in a command's benchmark stamps and sensor checksum right before it is sent:
/// `received_ns` is when observation k came in, `frame` the frame of tick k (if any).
pub fn stamp_command(cmd: &mut WheelCommand, received_ns: u64, frame: Option<FrameRead>) {
    cmd.obs_received_ns = received_ns;
    cmd.sensor_done_ns = frame.map_or(received_ns, |f| f.done_ns.max(received_ns));
    cmd.sensor_sum = frame.map_or(0, |f| f.sum);
    cmd.cpu_ns = process_cpu_ns();
    cmd.sent_ns = now_ns();
}

/// Whether an agent (`pursuer`: one that reads team states) can answer `obs`, having the team
/// state of tick `team_tick`: pursuers decide on the team state of k−1 (none exists before
/// tick 1), and nobody answers the game-over observation.
pub fn team_ready(pursuer: bool, obs: &Observation, team_tick: Option<u64>) -> bool {
    !pursuer || obs.tick == 0 || obs.game_over == 1 || team_tick.is_some_and(|t| t + 1 >= obs.tick)
}

/// The latest team states a pursuer received, by tick. A restarted world publishes the tick in
/// flight again, and a pursuer must answer it as before, on the team state of k−1 — not on the
/// state of k that the coordinator relayed before the world died.
#[derive(Debug, Clone, Default)]
pub struct TeamHistory {
    states: VecDeque<TeamState>,
}

impl TeamHistory {
    /// Team states kept (the world never goes back more than the tick in flight).
    const KEPT: usize = 4;

    /// Keep `state` (a newer copy of the same tick replaces the older).
    pub fn push(&mut self, state: TeamState) {
        self.states.retain(|kept| kept.tick != state.tick);
        if self.states.len() == Self::KEPT {
            self.states.pop_front();
        }
        self.states.push_back(state);
    }

    /// The newest tick held.
    pub fn latest_tick(&self) -> Option<u64> {
        self.states.iter().map(|s| s.tick).max()
    }

    /// The team state a pursuer decides observation tick `tick` on: the one of tick k−1, else
    /// an empty one.
    pub fn input_for(&self, tick: u64) -> TeamState {
        self.states
            .iter()
            .find(|s| s.tick + 1 == tick)
            .copied()
            .unwrap_or_default()
    }
}

/// Run agent `agent` of run `run_id` until the game ends. `idle` bounds the wait for the next
/// observation (a world that never comes); `sensor_bytes > 0` subscribes to the agent's
/// sensor frames (before the hello, so the world's first frame reaches it); `team_patience`,
/// if set (the `stall` policy), bounds the wait of a pursuer for the team state once its
/// observation has come: after it, the pursuer decides on its own observations alone.
pub fn run(
    run_id: &str,
    agent: AgentId,
    strategy: WaitStrategy,
    idle: Duration,
    sensor_bytes: u64,
    team_patience: Option<Duration>,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    let node = open_node(run_id, &agent.name())?;
    let obs_in: Receiver<Observation> = subscriber(&node, &names::observation(run_id, agent))?;
    // Observations and team states count only from the world and the coordinator.
    let mut from_world = Writers::role(obs_in.service(), run_id, "world");
    let frames_in = match sensor_bytes {
        0 => None,
        _ => Some(frame_subscriber(&node, &names::sensor(run_id, agent))?),
    };
    let cmd_out: Sender<WheelCommand> = publisher(&node, &names::command(run_id, agent))?;
    let world = notifier(&node, &names::wake(run_id, "world"))?;
    let mut ports = match agent {
        AgentId::Pursuer(_) => Some(TeamPorts {
            up: publisher(&node, &names::team_up(run_id))?,
            down: subscriber(&node, &names::team_down(run_id))?,
            wake: notifier(&node, &names::wake(run_id, "coordinator"))?,
            from_coordinator: Writers::role(&names::team_down(run_id), run_id, "coordinator"),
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
            let mut latest: Option<(Observation, u64)> = None;
            let mut frame: Option<FrameRead> = None;
            let mut team = TeamHistory::default();
            let mut last_tick: Option<u64> = None;
            let mut observed_at = Instant::now();
            let mut greeted = false;
            let mut last_hello: Option<Instant> = None;
            loop {
                let until = Instant::now() + idle;
                let before = waiter.stats();
                let outcome = loop {
                    if !greeted && last_hello.is_none_or(|t: Instant| t.elapsed() >= HELLO_EVERY) {
                        last_hello = Some(Instant::now());
                        cmd_out.send(hello)?;
                        world.wake(EVENT_DATA)?;
                        // A (re)started pursuer also asks the coordinator for the last team
                        // state, which was relayed before it existed.
                        if let Some(t) = &ports {
                            t.up.send(TeamMessage {
                                from: index,
                                tick: HELLO_TICK,
                                ..TeamMessage::default()
                            })?;
                            t.wake.wake(EVENT_DATA)?;
                        }
                    }
                    // Until the first observation the wait ends for the next hello; after it
                    // only a notification (or the idle timeout) ends it. A pursuer with a
                    // patience for the team state (`stall`) looks again every poll, since its
                    // patience runs from an observation that may come in the middle of a wait.
                    let step = match (greeted, last_hello) {
                        _ if ports.is_some() && team_patience.is_some() => {
                            (Instant::now() + POLL).min(until)
                        }
                        (false, Some(t)) => (t + HELLO_EVERY).min(until),
                        _ => until,
                    };
                    let outcome = waiter.wait_until(step, &mut || {
                        obs_in.drain_from(&mut from_world, |o| {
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
                                latest = Some((o, now_ns()));
                            }
                        })?;
                        // The frame is read once its observation is in, so that the frame's
                        // read time is never counted in the observation's hop.
                        if let (Some(rx), Some(_)) = (&frames_in, &latest) {
                            rx.drain(|tick, bytes| {
                                let sum = sensor::checksum(bytes);
                                frame = Some(FrameRead {
                                    tick,
                                    sum,
                                    done_ns: now_ns(),
                                });
                            })?;
                        }
                        if let Some(t) = ports.as_mut() {
                            t.down.drain_from(&mut t.from_coordinator, |s| {
                                if s.version == PROTOCOL_VERSION
                                    && s.tick != HELLO_TICK
                                    && s.valid == 1
                                {
                                    team.push(s);
                                }
                            })?;
                        }
                        let Some((o, _)) = &latest else {
                            return Ok(false);
                        };
                        let given_up = team_patience.is_some_and(|p| observed_at.elapsed() >= p);
                        let team_ready =
                            team_ready(ports.is_some(), o, team.latest_tick()) || given_up;
                        let frame_ready = o.sensor_bytes == 0
                            || frames_in.is_none()
                            || o.game_over == 1
                            || frame.is_some_and(|f| f.tick == o.tick);
                        Ok(team_ready && frame_ready)
                    })?;
                    if outcome != WaitOutcome::TimedOut || Instant::now() >= until {
                        break outcome;
                    }
                };
                match outcome {
                    WaitOutcome::Ready => {}
                    WaitOutcome::Terminated => return Ok(AgentExit::Terminated),
                    WaitOutcome::Orphaned => return Ok(AgentExit::Orphaned),
                    WaitOutcome::GameOver => return Ok(AgentExit::GameOver),
                    WaitOutcome::TimedOut => return Ok(AgentExit::Idle),
                }
                // The first observation is waited for while saying hello on a timer: it is
                // not a lockstep wait, so it is not counted.
                let greeted_before = std::mem::replace(&mut greeted, true);
                let Some((obs, received_ns)) = latest.take() else {
                    continue;
                };
                if obs.game_over == 1 {
                    return Ok(AgentExit::GameOver);
                }
                let team_in = team.input_for(obs.tick);
                let (mut cmd, msg) = decide(&obs, &team_in);
                stamp_command(&mut cmd, received_ns, frame.filter(|f| f.tick == obs.tick));
                let after = waiter.stats();
                if greeted_before && after.advanced_by_poll > before.advanced_by_poll {
                    cmd.reserved |= POLLED;
                    if after.pending_after_poll > before.pending_after_poll {
                        cmd.reserved |= FOUND_PENDING;
                    }
                }
                cmd_out.send(cmd)?;
                world.wake(EVENT_DATA)?;
                if let (Some(t), Some(mut m)) = (&ports, msg) {
                    m.sent_ns = now_ns();
                    t.up.send(m)?;
                    t.wake.wake(EVENT_DATA)?;
                }
                last_tick = Some(obs.tick);
            }
        },
    )?
}
