//! The agent side of the lockstep tick over a transport: a thin driver ([`lockstep`] over some
//! [`AgentPorts`]) of the protocol's [`AgentMachine`] (`pegsim-protocol`), which holds every
//! rule — the hellos, what an agent waits for, the order of what it sends, what it answers a
//! restarted coordinator. The driver waits where the machine says, hands it what arrives and
//! sends what it answers.
//!
//! With a sensor frame (`--sensor-bytes`), the agent also waits for the frame of tick k, reads
//! it whole and returns its checksum. Every command carries the agent's benchmark stamps
//! (observation in, frame read, command out, CPU time), which the world turns into the per-hop
//! latencies of the game benchmark. The iceoryx2 ports are [`crate::ipc_agent`], the
//! Unix-socket ports [`crate::uds`].

use std::time::{Duration, Instant};

use pegsim_interfaces::{TeamMessage, TeamState, WheelCommand};

use crate::clock::{instant_at, nanos, now_ns, process_cpu_ns};
use crate::{sensor, TransportError, WaitOutcome, WaitStats};

/// The bit of [`WheelCommand::reserved`] an agent sets when its wait for the tick's
/// observation (and team state) moved on without a wake-up (on the rescue look,
/// [`crate::RESCUE`]): the world counts such ticks (`advanced_by_poll`). The game never reads
/// it.
pub const POLLED: u8 = 1;

/// The bit of [`WheelCommand::reserved`] an agent sets when, besides [`POLLED`], its wait
/// found a notification in its listener that no wake-up had delivered (a lost wake-up; see
/// [`WaitStats::pending_after_poll`]). The world names who in `lost_wakeups_by`.
pub const FOUND_PENDING: u8 = 2;

/// The bit of [`WheelCommand::reserved`] an agent sets when one of its notifications since its
/// last command took longer than the poll inside `notify` ([`crate::slow_wakes`]): the world
/// counts them by sender (`slow_notifies_by`), beside the lost wake-ups they may explain.
pub const SLOW_NOTIFY: u8 = 4;

/// Where an agent puts, in [`WheelCommand::reserved`], how many of its wake-ups while waiting
/// for the tick were in vain (woken, but still not ready: e.g. a pursuer woken by its
/// observation before the team state came), saturating at [`IN_VAIN_MAX`]: bits 3-5. The
/// world totals them by agent (`woken_in_vain_by`); the game never reads them.
pub const IN_VAIN_SHIFT: u8 = 3;

/// The largest in-vain count a command carries (three bits).
pub const IN_VAIN_MAX: u8 = 7;

/// The in-vain wake-ups a command reports ([`IN_VAIN_SHIFT`]).
pub fn woken_in_vain(cmd: &WheelCommand) -> u8 {
    (cmd.reserved >> IN_VAIN_SHIFT) & IN_VAIN_MAX
}

pub use pegsim_protocol::agent::{
    keep_last_two, team_ready, AgentConfig, AgentExit, AgentInbox, AgentMachine, AgentStep, Answer,
    Decide, FrameRead, TeamHistory,
};

/// Read the frame of `tick` in `bytes` whole (its checksum), stamped when done.
pub fn read_frame(tick: u64, bytes: &[u8]) -> FrameRead {
    let sum = sensor::checksum(bytes);
    FrameRead {
        tick,
        sum,
        done_ns: now_ns(),
    }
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

/// What an agent sends, through whichever transport: what [`Lockstep`] answers with.
pub trait AgentOutbox {
    /// Say hello: a hello command to the world and, for a pursuer, a hello team message to
    /// the coordinator (which answers with the last team state, relayed before it existed).
    fn send_hello(
        &mut self,
        hello: &WheelCommand,
        team_hello: Option<&TeamMessage>,
    ) -> Result<(), TransportError> {
        self.send_command(hello)?;
        match team_hello {
            Some(m) => self.send_team(m),
            None => Ok(()),
        }
    }

    /// Send the command of the tick and wake the world.
    fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError>;

    /// Send the pursuer's team message and wake the coordinator.
    fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError>;

    /// Send the pursuer's team message of the tick, decided on the team state `decided_on`
    /// (an empty one, `valid` 0, when it had none), which goes out before its command; a
    /// transport whose wake-up is apart from its data may wake the coordinator only after the
    /// command ([`AgentOutbox::send_command`] next), so that the world is woken first — the
    /// message is in the coordinator's queue either way. By default
    /// [`AgentOutbox::send_team`]. (Over Zenoh the command also carries both to the world.)
    fn send_team_before_command(
        &mut self,
        msg: &TeamMessage,
        _decided_on: &TeamState,
    ) -> Result<(), TransportError> {
        self.send_team(msg)
    }

    /// (A pursuer, before it sends what tick `tick` needs) Its wait for `tick` needs `inputs`
    /// messages (the observation and the team state): a transport that can may then wake it
    /// once, for the last of them.
    fn expect_inputs(&mut self, _tick: u64, _inputs: u32) {}
}

/// What a transport gives an agent's [`lockstep`]: its outbox, and a wait for what comes.
pub trait AgentPorts: AgentOutbox {
    /// Block until `inbox.ready()` holds or `until` passes, handing over what arrived from the
    /// world and the coordinator (only from them).
    fn wait(
        &mut self,
        until: Instant,
        inbox: &mut dyn AgentInbox,
    ) -> Result<WaitOutcome, TransportError>;

    /// Whether this agent reads team states (a pursuer).
    fn has_team(&self) -> bool;

    /// Whether this agent reads sensor frames.
    fn has_frames(&self) -> bool;

    /// The process's wait-up accounting so far, for transports that keep one.
    fn wait_stats(&self) -> Option<WaitStats> {
        None
    }

    /// Whether the agent's hellos are messages (repeated until the world answers) and it
    /// survives a restart of its peers; a transport whose connection is the hello says no.
    fn says_hello(&self) -> bool {
        true
    }
}

/// How long an agent waits, whatever its transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Patience {
    /// Bounds the wait for the next observation (a world that never comes).
    pub idle: Duration,
    /// If set (the `stall` policy), bounds the wait of a pursuer for the team state once its
    /// observation has come: after it, the pursuer decides on its own observations alone.
    pub team: Option<Duration>,
}

/// What one step of an agent's [`Lockstep`] came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stepped {
    /// Nothing more to do before something arrives or this time comes.
    Wait(Instant),
    /// It sent something; step again.
    Acted,
    /// The agent's run is over.
    Exit(AgentExit),
}

/// An agent's side of the lockstep over a transport: the protocol's [`AgentMachine`] and the
/// benchmark bits its commands carry. [`lockstep`] drives it with blocking waits; a transport
/// that delivers on threads of its own may drive it there instead, answering in the callback
/// that completes a tick's inputs (`pegsim_process::zenoh_agent`).
pub struct Lockstep {
    machine: AgentMachine,
    slow_wakes_reported: u64,
    /// The transport's wait accounting when the wait for the current tick began.
    waits_before: Option<WaitStats>,
}

impl Lockstep {
    /// Agent `index`'s lockstep before its first observation: `pursuer` reads team states,
    /// `frames` sensor frames; `says_hello` as [`AgentPorts::says_hello`].
    pub fn new(
        index: u8,
        pursuer: bool,
        frames: bool,
        says_hello: bool,
        patience: Patience,
    ) -> Lockstep {
        let config = AgentConfig {
            index,
            pursuer,
            frames,
            says_hello,
            idle: nanos(patience.idle),
            team_patience: patience.team.map(nanos),
        };
        Lockstep {
            machine: AgentMachine::new(config, now_ns()),
            slow_wakes_reported: crate::slow_wakes(),
            waits_before: None,
        }
    }

    /// Where the messages that arrive go.
    pub fn inbox(&mut self) -> &mut dyn AgentInbox {
        &mut self.machine
    }

    /// Whether the agent reads sensor frames.
    pub fn reads_frames(&self) -> bool {
        self.machine.reads_frames()
    }

    /// Do what the protocol says is next, sending through `ports`; `waits` is the transport's
    /// wait accounting now, if it keeps one.
    pub fn step<O: AgentOutbox + ?Sized>(
        &mut self,
        ports: &mut O,
        decide: &mut Decide,
        waits: Option<WaitStats>,
    ) -> Result<Stepped, TransportError> {
        match self.machine.poll(now_ns(), decide) {
            AgentStep::Wait(until) => {
                // A pursuer with a patience for the team state (`stall`) looks at its inputs
                // every poll: its patience runs from an observation that may come in the
                // middle of a wait, and a wake-up that does not come would cost it the
                // deadline (the world then steps without it).
                let until = instant_at(until);
                if self.machine.reads_team() && self.machine.has_team_patience() {
                    return Ok(Stepped::Wait(until.min(Instant::now() + crate::POLL)));
                }
                return Ok(Stepped::Wait(until));
            }
            AgentStep::Exit(exit) => return Ok(Stepped::Exit(exit)),
            AgentStep::Hello(hello, team_hello) => ports.send_hello(&hello, team_hello.as_ref())?,
            AgentStep::Resend(messages) => {
                for m in messages.iter().flatten() {
                    ports.send_team(m)?;
                }
            }
            AgentStep::Answer(answer) => {
                let before = std::mem::replace(&mut self.waits_before, waits);
                self.send_answer(ports, answer, before.zip(waits))?;
            }
        }
        Ok(Stepped::Acted)
    }

    /// Send a tick's answer: the team message (see [`AgentMachine::poll`] for why first),
    /// then the command with its benchmark stamps. `waited` is the transport's wait
    /// accounting when the wait for this tick began and when it ended.
    fn send_answer<O: AgentOutbox + ?Sized>(
        &mut self,
        ports: &mut O,
        answer: Answer,
        waited: Option<(WaitStats, WaitStats)>,
    ) -> Result<(), TransportError> {
        let Answer {
            tick,
            team,
            mut command,
            obs_received_ns,
            frame,
            first,
        } = answer;
        if let Some((m, decided_on)) = team {
            // Before the team message: the team state it leads to is one of tick k+1's two
            // inputs, and either may come as soon as the messages of k are out. (Not with a
            // patience for the team state, `stall`: a pursuer may then go on without it.)
            if self.machine.reads_team() && !self.machine.has_team_patience() {
                ports.expect_inputs(tick + 1, 2);
            }
            let mut m = m;
            m.sent_ns = now_ns();
            ports.send_team_before_command(&m, &decided_on)?;
        }
        stamp_command(&mut command, obs_received_ns, frame);
        // The tick's own waits, as the transport counted them (none before the greeting).
        if let (false, Some((before, after))) = (first, waited) {
            let in_vain = after.woken_in_vain.saturating_sub(before.woken_in_vain);
            command.reserved |= (in_vain.min(u64::from(IN_VAIN_MAX)) as u8) << IN_VAIN_SHIFT;
            if let Some(lost) = after.advanced_by_poll_since(&before) {
                command.reserved |= POLLED;
                if lost {
                    command.reserved |= FOUND_PENDING;
                }
            }
        }
        let slow_wakes = crate::slow_wakes();
        if slow_wakes > self.slow_wakes_reported {
            command.reserved |= SLOW_NOTIFY;
            self.slow_wakes_reported = slow_wakes;
        }
        ports.send_command(&command)
    }
}

/// Play agent `index`'s side of the lockstep over `ports` until the game ends, waiting as
/// `patience` says.
pub fn lockstep<P: AgentPorts>(
    ports: &mut P,
    index: u8,
    patience: Patience,
    decide: &mut Decide,
) -> Result<AgentExit, TransportError> {
    let mut step = Lockstep::new(
        index,
        ports.has_team(),
        ports.has_frames(),
        ports.says_hello(),
        patience,
    );
    loop {
        let waits = ports.wait_stats();
        match step.step(ports, decide, waits)? {
            Stepped::Acted => {}
            Stepped::Exit(exit) => return Ok(exit),
            Stepped::Wait(until) => match ports.wait(until, step.inbox())? {
                WaitOutcome::Ready | WaitOutcome::TimedOut => {}
                WaitOutcome::Terminated => return Ok(AgentExit::Terminated),
                WaitOutcome::Orphaned => return Ok(AgentExit::Orphaned),
                WaitOutcome::GameOver => return Ok(AgentExit::GameOver),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pegsim_interfaces::{Observation, HELLO_TICK, PROTOCOL_VERSION};

    /// Ports that hand a pursuer observation 0, then the game-over observation, and record
    /// what it sends (hellos left out).
    #[derive(Default)]
    struct Scripted {
        sent: Vec<&'static str>,
        handed: u64,
    }

    impl AgentOutbox for Scripted {
        fn send_command(&mut self, cmd: &WheelCommand) -> Result<(), TransportError> {
            if cmd.tick != HELLO_TICK {
                self.sent.push("command");
            }
            Ok(())
        }

        fn send_team(&mut self, msg: &TeamMessage) -> Result<(), TransportError> {
            if msg.tick != HELLO_TICK {
                self.sent.push("team message");
            }
            Ok(())
        }
    }

    impl AgentPorts for Scripted {
        fn wait(
            &mut self,
            _until: Instant,
            inbox: &mut dyn AgentInbox,
        ) -> Result<WaitOutcome, TransportError> {
            let obs = Observation {
                version: PROTOCOL_VERSION,
                agent: 1,
                tick: self.handed,
                game_over: u8::from(self.handed > 0),
                ..Observation::default()
            };
            self.handed += 1;
            inbox.observation(obs, 0);
            Ok(WaitOutcome::Ready)
        }

        fn has_team(&self) -> bool {
            true
        }

        fn has_frames(&self) -> bool {
            false
        }
    }

    /// Pursuer 1's command of `tick`.
    fn command(tick: u64) -> WheelCommand {
        WheelCommand {
            version: PROTOCOL_VERSION,
            agent: 1,
            tick,
            ..WheelCommand::default()
        }
    }

    /// Pursuer 1's team message of `tick`.
    fn team_message(tick: u64) -> TeamMessage {
        TeamMessage {
            version: PROTOCOL_VERSION,
            from: 1,
            tick,
            ..TeamMessage::default()
        }
    }

    /// A pursuer's team message of tick k goes out before its command of k: the command lets
    /// the world move on, after which a restarted pursuer could never send that team message
    /// again (and a `pause` game would hold for good on it).
    #[test]
    fn a_pursuer_sends_its_team_message_before_its_command() {
        let mut ports = Scripted::default();
        let mut decide =
            |o: &Observation, _: &TeamState| (command(o.tick), Some(team_message(o.tick)));
        let patience = Patience {
            idle: Duration::from_secs(1),
            team: None,
        };
        let exit = lockstep(&mut ports, 1, patience, &mut decide).expect("the lockstep runs");
        assert_eq!(exit, AgentExit::GameOver);
        assert_eq!(ports.sent, ["team message", "command"]);
    }
}
