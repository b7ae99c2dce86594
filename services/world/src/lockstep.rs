//! The world's side of the lockstep, written once for every transport: [`Lockstep`] is the
//! [`WorldLink`] that paces the ticks, stamps each observation, records the per-hop latencies,
//! waits (with the deadline and the loss policy) for every command of the tick — not for the
//! coordinator's team state, which the pursuers wait for themselves ([`TickInbox`]) — answers a
//! restarted process's hello with its observation again, and names who missed the deadline. What a transport must give it is small ([`WorldPorts`]):
//! send ground truth, a sensor frame and an observation, and a blocking wait with a deadline
//! that hands over what arrived. The iceoryx2 ports are [`crate::ipc`], the Unix-socket ports
//! [`crate::uds`].
//!
//! A transport without fault tolerance (uds) says so through [`WorldPorts::tolerates_faults`]:
//! its peers are connected once at start-up (the connection is the hello, so their first
//! message is checked instead), a closed connection is an error ([`Waited::Closed`]), and a
//! missed deadline ends the game with [`LinkError::Deadline`] whatever the loss policy.

use std::time::{Duration, Instant};

use pegsim_interfaces::{
    AgentId, GroundTruth, Observation, TeamState, WheelCommand, HELLO_TICK, N_ROBOTS,
    PROTOCOL_VERSION,
};
use pegsim_transport::clock::now_ns;
use pegsim_transport::{LossPolicy, TransportError, WaitStats};

use crate::latency::HopRecorder;
use crate::service::WorldLink;
use crate::summary::ForeignSamples;

/// Why the world's link stopped.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The transport failed.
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

/// A message that reached the world: an agent's command (by robot index) or the team state.
// Handed over by value once per message and never stored: boxing the team state would
// allocate on every tick to save a copy of bytes that are copied anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Arrival {
    /// Robot `.0`'s command, from that robot's own writer.
    Command(usize, WheelCommand),
    /// The coordinator's team state.
    Team(TeamState),
}

/// Which agents a round of arrivals asks to be handed their last observation again (a
/// restarted process's hello), by robot index.
pub type Resend = [bool; N_ROBOTS];

/// How a wait of the ports ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Waited {
    /// What the world waits for has come.
    Ready,
    /// The deadline passed first.
    TimedOut,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The launcher died.
    Orphaned,
    /// This peer closed its connection (transports without fault tolerance).
    Closed(String),
    /// The process of this slot (a robot index, or [`N_ROBOTS`] for the coordinator), which
    /// the wait was still waiting for, vanished (transports that watch their peers' presence,
    /// e.g. Zenoh's liveliness): its deadline is taken as missed now.
    Vanished(usize),
}

/// What the lockstep makes of the messages that arrive during a wait.
pub trait Inbox {
    /// Take one message; say which agents to hand their last observation again.
    fn arrived(&mut self, arrival: Arrival) -> Result<Resend, LinkError>;
    /// Whether what the wait is for has come.
    fn ready(&self) -> bool;
    /// Whether the wait is still waiting for slot `slot` (a robot index, or [`N_ROBOTS`] for
    /// the coordinator): a transport that sees a process vanish ends the wait only then.
    fn waiting_for(&self, slot: usize) -> bool;
}

/// What a transport gives the world's lockstep.
pub trait WorldPorts {
    /// Send ground truth of the tick (monitors, the supervisor).
    fn send_truth(&mut self, truth: &GroundTruth) -> Result<(), LinkError>;

    /// Make agent `agent`'s sensor frame of `tick` ready; it goes with (iceoryx2: before,
    /// uds: after) the observation sent next to that agent. Only called with `sensor_bytes`
    /// above 0.
    fn stage_frame(&mut self, agent: usize, tick: u64) -> Result<(), LinkError>;

    /// Send agent `agent` its (stamped) observation and wake it.
    fn send_observation(&mut self, agent: usize, obs: &Observation) -> Result<(), LinkError>;

    /// Before the observations of `tick` go out: `commands` commands of it are to come (a
    /// transport may then wake the world once, for the last of them).
    fn expect_commands(&mut self, _tick: u64, _commands: u32) {}

    /// Block until `inbox.ready()` holds or `until` passes. Every message that arrived from a
    /// writer of its service goes to [`Inbox::arrived`] (in the order of arrival per service;
    /// the commands before the team state in one round); after each round the ports hand the
    /// agents that the inbox asked for their last observation again, then ask
    /// [`Inbox::ready`].
    fn wait(&mut self, until: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError>;

    /// The process's wait-up accounting so far, for transports that keep one.
    fn wait_stats(&self) -> Option<WaitStats> {
        None
    }

    /// Whether this transport survives a process that dies or is late (see the module doc).
    fn tolerates_faults(&self) -> bool {
        true
    }

    /// Tell every process of the run that the game is over (after the last observations).
    fn announce_game_over(&mut self) -> Result<(), LinkError> {
        Ok(())
    }

    /// The samples ignored for their writer, by service.
    fn foreign_samples(&self) -> ForeignSamples {
        crate::summary::no_foreign_samples()
    }
}

/// The name of slot `i`: a robot by index, else the coordinator.
pub fn who(i: usize) -> String {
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

/// How the world plays a game whatever the transport.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// How long a tick's commands and team state are waited for.
    pub deadline: Duration,
    /// Wall-clock pacing (`--realtime`).
    pub pacing: Option<Pacing>,
    /// What a missed deadline does.
    pub policy: LossPolicy,
    /// Each agent's sensor frame per tick, bytes (0: none).
    pub sensor_bytes: u64,
}

/// The world's lockstep over some transport's ports.
pub struct Lockstep<P: WorldPorts> {
    ports: P,
    deadline: Duration,
    pacing: Option<(Pacing, Instant)>,
    policy: LossPolicy,
    sensor_bytes: u64,
    tick_started: Option<Instant>,
    /// Wall time of each tick, publish to the last command (µs).
    pub tick_micros: Vec<u64>,
    /// Every tick at which some command or the team state missed the deadline.
    pub missed: Vec<MissedDeadline>,
    /// The per-hop latencies of every tick.
    pub hops: HopRecorder,
    /// The newest tick whose team state has reached the world.
    team_seen: Option<u64>,
    /// Under `stall`, the robots that missed a deadline or vanished and have not been heard
    /// from since: the lockstep does not wait for them, so a process lost for good (a host
    /// gone) costs one deadline, not one per tick. Any message of theirs (a late command, a
    /// restarted process's hello) makes them waited for again.
    absent: [bool; N_ROBOTS],
    /// Ticks played without each robot's command because it was [`Lockstep::absent`].
    pub played_without: [u64; N_ROBOTS],
}

impl<P: WorldPorts> Lockstep<P> {
    /// The lockstep over `ports` (pacing counts from now).
    pub fn new(ports: P, settings: Settings) -> Self {
        Lockstep {
            ports,
            deadline: settings.deadline,
            pacing: settings.pacing.map(|p| (p, Instant::now())),
            policy: settings.policy,
            sensor_bytes: settings.sensor_bytes,
            tick_started: None,
            tick_micros: Vec::new(),
            missed: Vec::new(),
            hops: HopRecorder::new(settings.sensor_bytes),
            team_seen: None,
            absent: [false; N_ROBOTS],
            played_without: [0; N_ROBOTS],
        }
    }

    /// The transport's ports.
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Wait until every agent and the coordinator have said hello (transports whose hellos
    /// are messages). A hello (or any message before the game) of another protocol version,
    /// or an agent's of another robot index, ends the wait at once with
    /// [`LinkError::Refused`]: waiting on could only time out.
    pub fn await_hellos(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        let mut hellos = Hellos::default();
        // A process that vanishes before its hello is waited for on: a replacement may come.
        let outcome = loop {
            match self.ports.wait(start + timeout, &mut hellos)? {
                Waited::Vanished(_) => continue,
                outcome => break outcome,
            }
        };
        if let Some((slot, reason)) = hellos.refused {
            return Err(LinkError::Refused {
                role: who(slot),
                reason,
            });
        }
        match outcome {
            Waited::Ready => Ok(()),
            Waited::Terminated => Err(LinkError::Terminated),
            Waited::Orphaned => Err(LinkError::Orphaned),
            Waited::Closed(who) => Err(LinkError::Closed(who)),
            Waited::TimedOut | Waited::Vanished(_) => Err(LinkError::Startup {
                waited_ms: start.elapsed().as_millis() as u64,
                missing: (0..=N_ROBOTS)
                    .filter(|&i| !hellos.here[i])
                    .map(who)
                    .collect::<Vec<_>>()
                    .join(", "),
            }),
        }
    }

    /// Tell every process of the run that it ended; `observations` (flagged `game_over`)
    /// go first when the world stops mid-game (a signal), so that every agent ends too.
    pub fn announce_end(
        &mut self,
        observations: Option<[Observation; N_ROBOTS]>,
    ) -> Result<(), LinkError> {
        if let Some(mut observations) = observations {
            for (i, obs) in observations.iter_mut().enumerate() {
                obs.game_over = 1;
                self.ports.send_observation(i, obs)?;
            }
        }
        self.ports.announce_game_over()
    }

    /// The samples ignored for their writer, by service.
    pub fn foreign_samples(&self) -> ForeignSamples {
        self.ports.foreign_samples()
    }
}

/// The start-up wait: who said hello, and the first hello the world cannot play with.
#[derive(Default)]
struct Hellos {
    here: [bool; N_ROBOTS + 1],
    /// (slot, why).
    refused: Option<(usize, String)>,
}

impl Hellos {
    fn greet(&mut self, slot: usize, version: u32, agent: u8, tick: u64) {
        match hello_fault(version, agent, slot) {
            Some(reason) => drop(self.refused.get_or_insert((slot, reason))),
            None => self.here[slot] |= tick == HELLO_TICK,
        }
    }
}

impl Inbox for Hellos {
    fn arrived(&mut self, arrival: Arrival) -> Result<Resend, LinkError> {
        match arrival {
            Arrival::Command(i, c) => self.greet(i, c.version, c.agent, c.tick),
            // The coordinator's hello names no robot: only its version is checked.
            Arrival::Team(s) => self.greet(N_ROBOTS, s.version, N_ROBOTS as u8, s.tick),
        }
        Ok([false; N_ROBOTS])
    }

    fn ready(&self) -> bool {
        self.refused.is_some() || self.here.iter().all(|&h| h)
    }

    fn waiting_for(&self, slot: usize) -> bool {
        !self.here.get(slot).copied().unwrap_or(true)
    }
}

/// One tick's wait: the commands of `tick` as they come, and the team states on their way.
///
/// The team hop is off the critical path: the world steps once every command of the tick is in
/// and does not wait for the team state. Pursuers decide tick k on the team state of k−1, which
/// they wait for themselves, so the game is the same; the team state of k reaches the world
/// during tick k or k+1, for the latency record and to name a coordinator that holds the game
/// (the pursuers cannot answer tick k without the state of k−1).
struct TickInbox<'h> {
    tick: u64,
    pending: [Option<WheelCommand>; N_ROBOTS],
    /// The newest tick whose team state has come (carried from tick to tick).
    team_seen: Option<u64>,
    /// Robots not waited for (see [`Lockstep::absent`]; carried from tick to tick); a message
    /// of theirs clears the mark.
    absent: [bool; N_ROBOTS],
    /// Transports whose connection is the hello check the first messages instead.
    check_first: bool,
    hops: &'h mut HopRecorder,
}

impl Inbox for TickInbox<'_> {
    fn arrived(&mut self, arrival: Arrival) -> Result<Resend, LinkError> {
        let mut resend = [false; N_ROBOTS];
        match arrival {
            Arrival::Command(i, c) => {
                let received = now_ns();
                // Over uds the hello is the connection; the command of tick 0 is the first
                // message that says which protocol the peer speaks.
                if self.check_first && self.tick == 0 {
                    if let Some(reason) = hello_fault(c.version, c.agent, i) {
                        return Err(LinkError::Refused {
                            role: who(i),
                            reason,
                        });
                    }
                }
                if c.version != PROTOCOL_VERSION || c.agent as usize != i {
                    return Ok(resend);
                }
                // Heard from: waited for again from now on (a late command of an earlier
                // tick, or a hello, means the process is there and answers this tick next).
                self.absent[i] = false;
                if c.tick == self.tick {
                    if self.pending[i].is_none() {
                        self.hops.command(i, &c, received);
                    }
                    self.pending[i] = Some(c);
                } else if c.tick == HELLO_TICK {
                    // A hello during a tick is a restarted process: hand it the observation
                    // of this tick again.
                    resend[i] = true;
                }
            }
            Arrival::Team(s) => {
                let received = now_ns();
                // Over uds, the coordinator's first team state says which protocol it speaks.
                if self.check_first && self.team_seen.is_none() {
                    if let Some(reason) = hello_fault(s.version, N_ROBOTS as u8, N_ROBOTS) {
                        return Err(LinkError::Refused {
                            role: who(N_ROBOTS),
                            reason,
                        });
                    }
                }
                // A restarted coordinator's hello needs nothing from the world: the pursuers
                // send it their last team message again.
                let newer = self.team_seen.is_none_or(|t| s.tick > t);
                if s.version == PROTOCOL_VERSION && s.tick != HELLO_TICK && s.valid == 1 && newer {
                    self.hops.team(&s, received);
                    self.team_seen = Some(s.tick);
                }
            }
        }
        Ok(resend)
    }

    fn ready(&self) -> bool {
        self.pending
            .iter()
            .zip(&self.absent)
            .all(|(command, &absent)| command.is_some() || absent)
    }

    fn waiting_for(&self, slot: usize) -> bool {
        match self.pending.get(slot) {
            Some(command) => command.is_none() && !self.absent[slot],
            None => slot == N_ROBOTS && self.coordinator_holds(),
        }
    }
}

impl TickInbox<'_> {
    /// Whether the team state the pursuers need for this tick (k−1) has not come.
    fn coordinator_holds(&self) -> bool {
        self.tick >= 1 && self.team_seen.is_none_or(|t| t + 1 < self.tick)
    }

    /// Who has not answered yet (robots not waited for, [`Lockstep::absent`], are not
    /// named again): agents by name, then `coordinator` if the team state the pursuers need
    /// for this tick has not come either.
    fn missing(&self) -> Vec<String> {
        (0..N_ROBOTS)
            .filter(|&i| self.pending[i].is_none() && !self.absent[i])
            .map(who)
            .chain(self.coordinator_holds().then(|| "coordinator".to_string()))
            .collect()
    }
}

impl<P: WorldPorts> WorldLink for Lockstep<P> {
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
        self.ports.send_truth(truth)?;
        // The commands this tick waits for: every robot that is not absent and is to answer
        // (nobody answers the game-over observation).
        let answering = observations
            .iter()
            .zip(&self.absent)
            .filter(|(o, &absent)| o.game_over == 0 && !absent)
            .count();
        self.ports.expect_commands(truth.tick, answering as u32);
        for (i, obs) in observations.iter().enumerate() {
            let mut obs = *obs;
            // The frame is made ready first, so that it is there when the agent has the
            // observation; none with the last observation, which agents do not answer.
            if self.sensor_bytes > 0 && obs.game_over == 0 {
                self.ports.stage_frame(i, obs.tick)?;
                obs.sensor_bytes = self.sensor_bytes;
            }
            obs.sent_ns = now_ns();
            self.hops.observation_sent(i, obs.sent_ns);
            self.ports.send_observation(i, &obs)?;
        }
        self.hops.published();
        Ok(())
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], LinkError> {
        let started = self.tick_started.unwrap_or_else(Instant::now);
        let before = self.ports.wait_stats();
        let tolerant = self.ports.tolerates_faults();
        let mut inbox = TickInbox {
            tick,
            pending: [None; N_ROBOTS],
            team_seen: self.team_seen,
            absent: self.absent,
            check_first: !tolerant,
            hops: &mut self.hops,
        };
        let mut reported = false;
        loop {
            match self
                .ports
                .wait(Instant::now() + self.deadline, &mut inbox)?
            {
                Waited::Ready => break,
                Waited::Terminated => return Err(LinkError::Terminated),
                Waited::Orphaned => return Err(LinkError::Orphaned),
                Waited::Closed(who) => return Err(LinkError::Closed(who)),
                Waited::TimedOut | Waited::Vanished(_) if !tolerant => {
                    return Err(LinkError::Deadline {
                        tick,
                        missing: inbox.missing().join(", "),
                    })
                }
                outcome @ (Waited::TimedOut | Waited::Vanished(_)) => {
                    let missing = inbox.missing();
                    if let Waited::Vanished(slot) = outcome {
                        tracing::warn!(tick, who = %who(slot), "vanished while the tick waited for it");
                    }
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
                        // Run on without them, and stop waiting for them: a robot that
                        // vanished is absent at once (the others still get their deadline), one
                        // that let the deadline pass is absent with every robot still missing.
                        match outcome {
                            Waited::Vanished(slot) => {
                                if let Some(absent) = inbox.absent.get_mut(slot) {
                                    *absent = true;
                                }
                                // A vanished coordinator holds no robot: its pursuers act
                                // alone and answer within their deadline.
                                if !inbox.ready() {
                                    continue;
                                }
                            }
                            _ => {
                                for (absent, command) in inbox.absent.iter_mut().zip(&inbox.pending)
                                {
                                    *absent |= command.is_none();
                                }
                            }
                        }
                        break;
                    }
                }
            }
        }
        let pending = inbox.pending;
        self.team_seen = inbox.team_seen;
        self.absent = inbox.absent;
        for (i, command) in pending.iter().enumerate() {
            if command.is_none() && self.absent[i] {
                self.played_without[i] += 1;
            }
        }
        if let Some(t) = self.tick_started.take() {
            self.tick_micros.push(t.elapsed().as_micros() as u64);
        }
        if let (Some(after), Some(before)) = (self.ports.wait_stats(), before) {
            if let Some(lost) = after.advanced_by_poll_since(&before) {
                self.hops.advanced_by_poll("world", lost);
            }
            self.hops.world_waits(after);
        }
        self.hops.collected();
        Ok(pending)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ports whose robots answer (or not) as the test says, at once: a wait hands the inbox
    /// the current tick's command of every robot in `answering`, plus whatever the test
    /// queued, and ends `Ready` if that is enough, else as `then` says (the deadline passed, or
    /// a process vanished: a real transport reports a vanished process once, but the lockstep
    /// must not wait for it again either way). No time passes: the lockstep's bookkeeping is
    /// what is tested.
    struct Scripted {
        tick: u64,
        answering: [bool; N_ROBOTS],
        queued: Vec<WheelCommand>,
        then: Waited,
        waits: usize,
        /// (robot, wait): that robot starts answering from that wait on (counted from 1).
        late: Option<(usize, usize)>,
    }

    impl Scripted {
        fn command(agent: usize, tick: u64) -> WheelCommand {
            WheelCommand {
                agent: agent as u8,
                tick,
                ..WheelCommand::default()
            }
        }
    }

    impl WorldPorts for Scripted {
        fn send_truth(&mut self, truth: &GroundTruth) -> Result<(), LinkError> {
            self.tick = truth.tick;
            Ok(())
        }
        fn stage_frame(&mut self, _: usize, _: u64) -> Result<(), LinkError> {
            Ok(())
        }
        fn send_observation(&mut self, _: usize, _: &Observation) -> Result<(), LinkError> {
            Ok(())
        }
        fn wait(&mut self, _: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError> {
            self.waits += 1;
            if let Some((robot, from)) = self.late {
                self.answering[robot] |= self.waits >= from;
            }
            let arrivals: Vec<WheelCommand> = (0..N_ROBOTS)
                .filter(|&i| self.answering[i])
                .map(|i| Scripted::command(i, self.tick))
                .chain(self.queued.drain(..))
                .collect();
            for c in arrivals {
                inbox.arrived(Arrival::Command(c.agent as usize, c))?;
            }
            Ok(if inbox.ready() {
                Waited::Ready
            } else {
                self.then.clone()
            })
        }
    }

    fn stalling(silent: usize, then: Waited) -> Lockstep<Scripted> {
        let mut answering = [true; N_ROBOTS];
        answering[silent] = false;
        let ports = Scripted {
            tick: 0,
            answering,
            queued: Vec::new(),
            then,
            waits: 0,
            late: None,
        };
        let settings = Settings {
            deadline: Duration::from_millis(1),
            pacing: None,
            policy: LossPolicy::Stall,
            sensor_bytes: 0,
        };
        Lockstep::new(ports, settings)
    }

    /// Play `tick`; which robots had a command.
    fn play(link: &mut Lockstep<Scripted>, tick: u64) -> [bool; N_ROBOTS] {
        let observations = [Observation::default(); N_ROBOTS];
        let truth = GroundTruth {
            tick,
            ..GroundTruth::default()
        };
        link.publish(&observations, &truth).expect("publish");
        link.collect(tick).expect("collect").map(|c| c.is_some())
    }

    #[test]
    fn under_stall_a_robot_that_missed_its_deadline_is_not_waited_for_until_heard_from() {
        let mut link = stalling(1, Waited::TimedOut);
        for tick in 0..5 {
            assert_eq!(
                play(&mut link, tick),
                [true, false, true, true],
                "tick {tick}"
            );
        }
        // One wait ran into the deadline; the four ticks after it did not wait for robot 1.
        assert_eq!(link.missed.len(), 1, "{:?}", link.missed);
        assert_eq!(link.missed[0].missing, ["p1"]);
        assert_eq!(link.played_without, [0, 5, 0, 0]);
        // Its late command of tick 4 arrives: from then on it is waited for again.
        link.ports.queued.push(Scripted::command(1, 4));
        link.ports.answering[1] = true;
        assert_eq!(play(&mut link, 5), [true; N_ROBOTS]);
        assert_eq!(link.played_without, [0, 5, 0, 0]);
        link.ports.answering[1] = false;
        assert_eq!(play(&mut link, 6), [true, false, true, true]);
        assert_eq!(link.missed.len(), 2, "waited for again, and missed again");
    }

    #[test]
    fn under_stall_a_vanished_robot_is_absent_at_once_and_a_hello_brings_it_back() {
        let mut link = stalling(0, Waited::Vanished(0));
        for tick in 0..3 {
            assert_eq!(
                play(&mut link, tick),
                [false, true, true, true],
                "tick {tick}"
            );
        }
        assert_eq!(link.missed.len(), 1);
        assert_eq!(link.played_without, [3, 0, 0, 0]);
        // Each tick after the first is one wait, ready at once.
        assert_eq!(link.ports.waits, 3);
        // A replacement's hello: waited for from the next arrival on.
        link.ports.queued.push(Scripted::command(0, HELLO_TICK));
        link.ports.answering[0] = true;
        assert_eq!(play(&mut link, 3), [true; N_ROBOTS]);
        assert_eq!(link.played_without, [3, 0, 0, 0]);
    }

    #[test]
    fn under_pause_a_robot_that_missed_its_deadline_is_still_waited_for() {
        let mut link = stalling(2, Waited::TimedOut);
        link.policy = LossPolicy::Pause;
        // It answers on the third wait: the tick holds for it through two missed deadlines.
        link.ports.late = Some((2, 3));
        assert_eq!(play(&mut link, 0), [true; N_ROBOTS]);
        assert_eq!(link.ports.waits, 3);
        assert_eq!(link.missed.len(), 1, "one missed tick, reported once");
        assert_eq!(link.played_without, [0; N_ROBOTS]);
    }
}
