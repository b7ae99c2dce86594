//! The world's side of the lockstep over a transport: a thin driver of the protocol's
//! [`WorldMachine`] (`pegsim-protocol`), which holds every rule — the start-up hellos, what a
//! tick waits for, the deadline and the loss policy, who is not waited for under `stall`, who
//! is named for a miss. [`Lockstep`] is the [`WorldLink`] that paces the ticks, stamps each
//! observation, records the per-hop latencies, and waits where the machine says. What a
//! transport must give it is small ([`WorldPorts`]): send ground truth, a sensor frame and an
//! observation, and a blocking wait with a deadline that hands over what arrived. The iceoryx2
//! ports are [`crate::ipc`], the Unix-socket ports [`crate::uds`], Zenoh's [`crate::zenoh`].

use std::time::{Duration, Instant};

use pegsim_interfaces::{GroundTruth, Observation, TeamState, WheelCommand, N_ROBOTS};
pub use pegsim_protocol::who;
pub use pegsim_protocol::world::hello_fault;
use pegsim_protocol::world::{Took, WorldConfig, WorldFault, WorldMachine, WorldStep};
use pegsim_transport::clock::{instant_at, nanos, now_ns};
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
    /// A pursuer's team message (transports that hand them to the world too), from one of
    /// the pursuers' own writers.
    TeamUp(pegsim_interfaces::TeamMessage),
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

/// Where the messages that arrive during a wait go.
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

    /// Hand a (restarted) coordinator each pursuer's last team message the world has seen
    /// ([`WorldStep::HandOn`]). Only a transport that hands the world the pursuers' team
    /// messages is asked; by default nothing is sent.
    fn hand_on(
        &mut self,
        _messages: &[[Option<pegsim_interfaces::TeamMessage>; 2]; pegsim_interfaces::N_PURSUERS],
    ) -> Result<(), LinkError> {
        Ok(())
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
    machine: WorldMachine,
    pacing: Option<(Pacing, Instant)>,
    sensor_bytes: u64,
    tick_started: Option<(Instant, u64)>,
    /// Wall time of each tick, publish to the last command (µs).
    pub tick_micros: Vec<u64>,
    /// Every tick at which some command or the team state missed the deadline.
    pub missed: Vec<MissedDeadline>,
    /// The per-hop latencies of every tick.
    pub hops: HopRecorder,
}

/// The machine and the latency record as the ports see them during a wait.
struct WaitInbox<'a> {
    machine: &'a mut WorldMachine,
    hops: &'a mut HopRecorder,
}

impl Inbox for WaitInbox<'_> {
    fn arrived(&mut self, arrival: Arrival) -> Result<Resend, LinkError> {
        let mut resend = [false; N_ROBOTS];
        let received = now_ns();
        match arrival {
            Arrival::Command(i, c) => match self.machine.command(i, c) {
                Took::First => self.hops.command(i, &c, received),
                Took::Resend => resend[i] = true,
                Took::Again | Took::Dropped => {}
            },
            Arrival::Team(s) => {
                if self.machine.team(s) {
                    self.hops.team(&s, received);
                }
            }
            Arrival::TeamUp(m) => {
                if let Some(pursuer) = usize::from(m.from).checked_sub(1) {
                    self.machine.team_message(pursuer, m);
                }
            }
        }
        Ok(resend)
    }

    fn ready(&self) -> bool {
        self.machine.ready()
    }

    fn waiting_for(&self, slot: usize) -> bool {
        self.machine.waiting_for(slot)
    }
}

impl From<WorldFault> for LinkError {
    fn from(fault: WorldFault) -> LinkError {
        match fault {
            WorldFault::Refused { role, reason } => LinkError::Refused { role, reason },
            WorldFault::Startup { missing } => LinkError::Startup {
                waited_ms: 0,
                missing: missing.join(", "),
            },
            WorldFault::Deadline { tick, missing } => LinkError::Deadline {
                tick,
                missing: missing.join(", "),
            },
        }
    }
}

impl<P: WorldPorts> Lockstep<P> {
    /// The lockstep over `ports` (pacing counts from now).
    pub fn new(ports: P, settings: Settings) -> Self {
        let config = WorldConfig {
            policy: settings.policy,
            deadline: nanos(settings.deadline),
            tolerant: ports.tolerates_faults(),
        };
        Lockstep {
            ports,
            machine: WorldMachine::new(config),
            pacing: settings.pacing.map(|p| (p, Instant::now())),
            sensor_bytes: settings.sensor_bytes,
            tick_started: None,
            tick_micros: Vec::new(),
            missed: Vec::new(),
            hops: HopRecorder::new(settings.sensor_bytes),
        }
    }

    /// The transport's ports.
    pub fn ports(&self) -> &P {
        &self.ports
    }

    /// Ticks played without each robot's command because it was not waited for (`stall`).
    pub fn played_without(&self) -> [u64; N_ROBOTS] {
        self.machine.played_without
    }

    /// Wait for what the machine waits for, until `until` (a clock reading): `Ok` when the
    /// wait ended on its own (something came, or the time), else how the process must end.
    fn wait(&mut self, until: u64) -> Result<(), LinkError> {
        let mut inbox = WaitInbox {
            machine: &mut self.machine,
            hops: &mut self.hops,
        };
        match self.ports.wait(instant_at(until), &mut inbox)? {
            Waited::Ready | Waited::TimedOut => Ok(()),
            Waited::Terminated => Err(LinkError::Terminated),
            Waited::Orphaned => Err(LinkError::Orphaned),
            Waited::Closed(who) => Err(LinkError::Closed(who)),
            Waited::Vanished(slot) => {
                if self.machine.vanished(slot) {
                    tracing::warn!(who = %who(slot), "vanished while the world waited for it");
                }
                Ok(())
            }
        }
    }

    /// Wait until every agent and the coordinator have said hello (transports whose hellos
    /// are messages). A hello (or any message before the game) of another protocol version,
    /// or an agent's of another robot index, ends the wait at once with
    /// [`LinkError::Refused`]: waiting on could only time out.
    pub fn await_hellos(&mut self, timeout: Duration) -> Result<(), LinkError> {
        let start = Instant::now();
        self.machine
            .startup(now_ns().saturating_add(nanos(timeout)));
        loop {
            match self.machine.poll(now_ns()) {
                WorldStep::Started => return Ok(()),
                WorldStep::Wait(until) => self.wait(until)?,
                WorldStep::Fault(WorldFault::Startup { missing }) => {
                    return Err(LinkError::Startup {
                        waited_ms: start.elapsed().as_millis() as u64,
                        missing: missing.join(", "),
                    })
                }
                WorldStep::Fault(fault) => return Err(fault.into()),
                WorldStep::HandOn(messages) => self.ports.hand_on(&messages)?,
                WorldStep::Missed(_) | WorldStep::Collected(_) => {}
            }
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
        self.tick_started = Some((Instant::now(), truth.tick));
        self.hops.tick_started(truth.tick);
        // Ground truth first: the supervisor must know the game is over before an agent that
        // has its game-over observation exits (else the exit looks like a fault).
        self.ports.send_truth(truth)?;
        // The commands this tick waits for (nobody answers the game-over observation).
        let answering = match observations.iter().all(|o| o.game_over == 0) {
            true => self.machine.begin_tick(truth.tick, now_ns()),
            false => 0,
        };
        self.ports.expect_commands(truth.tick, answering);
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
        let before = self.ports.wait_stats();
        // Under `stall`, a tick with robots not waited for may be whole at once, and then no
        // wait would look at what arrived: a late command (or a hello) that makes a robot
        // waited for again would never be seen, and a world with every robot absent would
        // run to its timeout alone. So such a tick looks first, without waiting.
        if self.machine.absent().iter().any(|&a| a) {
            self.wait(now_ns())?;
        }
        let commands = loop {
            match self.machine.poll(now_ns()) {
                WorldStep::Collected(commands) => break commands,
                WorldStep::Wait(until) => self.wait(until)?,
                WorldStep::Missed(m) => {
                    tracing::warn!(
                        tick = m.tick,
                        missing = %m.missing.join(", "),
                        detected_after_ms = m.waited / 1_000_000,
                        "missed the deadline"
                    );
                    self.missed.push(MissedDeadline {
                        tick: m.tick,
                        missing: m.missing,
                        waited_ms: m.waited as f64 / 1e6,
                    });
                }
                WorldStep::HandOn(messages) => self.ports.hand_on(&messages)?,
                WorldStep::Fault(fault) => return Err(fault.into()),
                WorldStep::Started => {}
            }
        };
        if let Some((t, _)) = self.tick_started.take() {
            self.tick_micros.push(t.elapsed().as_micros() as u64);
        }
        if let (Some(after), Some(before)) = (self.ports.wait_stats(), before) {
            if let Some(lost) = after.advanced_by_poll_since(&before) {
                self.hops.advanced_by_poll("world", lost);
            }
            self.hops.world_waits(after);
        }
        self.hops.collected();
        debug_assert!(self.tick_started.is_none_or(|(_, t)| t == tick));
        Ok(commands)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::HELLO_TICK;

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
        fn wait(&mut self, until: Instant, inbox: &mut dyn Inbox) -> Result<Waited, LinkError> {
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
            if inbox.ready() {
                return Ok(Waited::Ready);
            }
            // A wait that times out ends at its deadline, as a real port's does (the machine,
            // not the port, judges the deadline).
            if self.then == Waited::TimedOut {
                std::thread::sleep(until.saturating_duration_since(Instant::now()));
            }
            Ok(self.then.clone())
        }
    }

    fn stalling(silent: usize, then: Waited) -> Lockstep<Scripted> {
        lockstep(silent, then, LossPolicy::Stall)
    }

    fn lockstep(silent: usize, then: Waited, policy: LossPolicy) -> Lockstep<Scripted> {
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
            policy,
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
        assert_eq!(link.played_without(), [0, 5, 0, 0]);
        // Its late command of tick 4 arrives: from then on it is waited for again.
        link.ports.queued.push(Scripted::command(1, 4));
        link.ports.answering[1] = true;
        assert_eq!(play(&mut link, 5), [true; N_ROBOTS]);
        assert_eq!(link.played_without(), [0, 5, 0, 0]);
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
        assert_eq!(link.played_without(), [3, 0, 0, 0]);
        // Each tick after the first is one wait, ready at once.
        assert_eq!(link.ports.waits, 3);
        // A replacement's hello: waited for from the next arrival on.
        link.ports.queued.push(Scripted::command(0, HELLO_TICK));
        link.ports.answering[0] = true;
        assert_eq!(play(&mut link, 3), [true; N_ROBOTS]);
        assert_eq!(link.played_without(), [3, 0, 0, 0]);
    }

    #[test]
    fn under_pause_a_robot_that_missed_its_deadline_is_still_waited_for() {
        let mut link = lockstep(2, Waited::TimedOut, LossPolicy::Pause);
        // It answers on the third wait: the tick holds for it through two missed deadlines.
        link.ports.late = Some((2, 3));
        assert_eq!(play(&mut link, 0), [true; N_ROBOTS]);
        assert_eq!(link.ports.waits, 3);
        assert_eq!(link.missed.len(), 1, "one missed tick, reported once");
        assert_eq!(link.played_without(), [0; N_ROBOTS]);
    }
}
