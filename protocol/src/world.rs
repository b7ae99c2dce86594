//! The world's side of the lockstep: the start-up (every process says hello), then each tick's
//! wait for every command of the tick — not for the coordinator's team state, which the
//! pursuers wait for themselves — with the deadline and the loss policy; a restarted process's
//! hello is answered with its observation again; who missed a deadline is named.
//!
//! The driver publishes a tick (observations, ground truth), tells the machine
//! ([`WorldMachine::begin_tick`]), hands it what arrives ([`WorldMachine::command`],
//! [`WorldMachine::team`], [`WorldMachine::vanished`]) and asks [`WorldMachine::poll`] what to
//! do: wait until a time, or step with the commands of the tick. docs/protocol.md, "One tick"
//! and "Deadlines and missing processes".
//!
//! A transport without fault tolerance (uds, [`WorldConfig::tolerant`] false) connects its
//! peers once at start-up (the connection is the hello, so their first message is checked
//! instead), and a missed deadline ends the game whatever the loss policy.

use pegsim_interfaces::{
    AgentId, TeamMessage, TeamState, WheelCommand, HELLO_TICK, N_PURSUERS, N_ROBOTS,
    PROTOCOL_VERSION,
};

use crate::{who, LossPolicy, Nanos, COORDINATOR_SLOT};

/// How the world's lockstep is set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WorldConfig {
    /// What a missed deadline does.
    pub policy: LossPolicy,
    /// How long a tick's commands are waited for.
    pub deadline: Nanos,
    /// Whether the transport survives a process that dies or is late (see the module doc).
    pub tolerant: bool,
}

/// Why the world cannot play with a process whose message (for slot `slot`: a robot index, or
/// [`COORDINATOR_SLOT`]) carries `version` and robot index `agent`; `None` if it can. (For the
/// coordinator's team state, `agent` is passed as its slot.)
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

/// The world refuses to play: a process said hello in a way it cannot play with, or start-up
/// or a tick failed on a transport without fault tolerance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldFault {
    /// A process said hello with another protocol version or another role's robot index.
    Refused {
        /// The slot's name (`evader`, `p1`..`p3`, `coordinator`).
        role: String,
        /// Why, with both versions for a version mismatch.
        reason: String,
    },
    /// Not every process said hello in time.
    Startup {
        /// Who never said hello.
        missing: Vec<String>,
    },
    /// (No fault tolerance) Some process did not answer within the deadline.
    Deadline {
        /// The tick.
        tick: u64,
        /// Who did not answer.
        missing: Vec<String>,
    },
}

/// A tick at which the world noticed that someone had not answered.
#[derive(Debug, Clone, PartialEq)]
pub struct Missed {
    /// The tick.
    pub tick: u64,
    /// Who had not answered: agents by name, `coordinator` for the team state.
    pub missing: Vec<String>,
    /// From the tick's start to the miss.
    pub waited: Nanos,
}

/// What the arrival of a command meant ([`WorldMachine::command`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Took {
    /// Not for this tick (an old one, another version or robot index): dropped.
    Dropped,
    /// The first command of the tick from this robot (the driver records its hop).
    First,
    /// A copy of a command the tick has already.
    Again,
    /// A restarted process's hello: send it its last observation again.
    Resend,
}

/// What to do next ([`WorldMachine::poll`]).
// Handed over by value once per step and never stored: boxing the messages would allocate on
// every tick to save a copy of bytes that are copied anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum WorldStep {
    /// Nothing to do before something arrives or this time comes.
    Wait(Nanos),
    /// Every process said hello: the game can start.
    Started,
    /// Some process missed the tick's deadline (reported once a tick; the log and the
    /// summary take it, the wait goes on under `pause`).
    Missed(Missed),
    /// The tick is whole (or, under `stall`, given up on the missing): step with these.
    Collected([Option<WheelCommand>; N_ROBOTS]),
    /// A (restarted) coordinator said hello: hand it each pursuer's last two team messages
    /// the world has seen (by pursuer, 0-based; older first), as if the pursuer had sent them
    /// again.
    HandOn([[Option<TeamMessage>; 2]; N_PURSUERS]),
    /// The run cannot go on.
    Fault(WorldFault),
}

// Handed over by value once per step and never stored: boxing the messages would allocate on
// every tick to save a copy of bytes that are copied anyway.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Stage {
    /// Waiting for every hello, until `until`.
    Startup {
        here: [bool; N_ROBOTS + 1],
        refused: Option<(usize, String)>,
        until: Nanos,
    },
    /// Waiting for the commands of `tick`.
    Tick {
        tick: u64,
        pending: [Option<WheelCommand>; N_ROBOTS],
        started: Nanos,
        deadline_at: Nanos,
        reported: bool,
        /// Slots that vanished while the tick waited for them, not yet judged.
        vanished: [bool; N_ROBOTS + 1],
        refused: Option<(usize, String)>,
    },
    /// Between two ticks (the driver steps and publishes).
    Between,
}

/// The world's lockstep state between the messages it receives.
#[derive(Debug, Clone)]
pub struct WorldMachine {
    config: WorldConfig,
    stage: Stage,
    /// The newest tick whose team state has reached the world.
    team_seen: Option<u64>,
    /// Under `stall`, the robots that missed a deadline or vanished and have not been heard
    /// from since: a tick does not wait for them, so a process lost for good costs one
    /// deadline, not one per tick. Any message of theirs (a late command, a restarted
    /// process's hello) makes them waited for again.
    absent: [bool; N_ROBOTS],
    /// Ticks played without each robot's command because it was absent.
    pub played_without: [u64; N_ROBOTS],
    /// Each pursuer's last team message the world has seen (the pursuers send them to the
    /// world too). A pursuer and the coordinator killed within a tick can take the only
    /// copies of a message with them otherwise: the pursuer's message of k−1 reached the
    /// dying coordinator and nobody else, the restarted pursuer waits for the state of k−1,
    /// and no successor can make it. The world outlives both (and is the one process whose
    /// state is recorded), so it hands them on when a coordinator says hello.
    /// Two per pursuer, as a pursuer keeps its own: a coordinator killed as its state of k
    /// went out may have got it to that pursuer only, which then sent k+1 and died.
    kept: [[Option<TeamMessage>; 2]; N_PURSUERS],
    /// A coordinator said hello since the last hand-on.
    hand_on_due: bool,
}

impl WorldMachine {
    /// The world before its first tick. On a transport whose hellos are messages it waits for
    /// every hello until `startup_until` ([`WorldMachine::startup`]); otherwise the driver
    /// begins tick 0 at once.
    pub fn new(config: WorldConfig) -> WorldMachine {
        WorldMachine {
            config,
            stage: Stage::Between,
            team_seen: None,
            absent: [false; N_ROBOTS],
            played_without: [0; N_ROBOTS],
            kept: [[None; 2]; N_PURSUERS],
            hand_on_due: false,
        }
    }

    /// A pursuer's team message arrived (from that pursuer's own writer): kept, the two
    /// newest ticks per pursuer, for a coordinator that says hello.
    pub fn team_message(&mut self, pursuer: usize, m: TeamMessage) {
        if m.version != PROTOCOL_VERSION
            || m.tick == HELLO_TICK
            || usize::from(m.from) != pursuer + 1
        {
            return;
        }
        if let Some(kept) = self.kept.get_mut(pursuer) {
            crate::agent::keep_last_two(kept, m);
        }
    }

    /// Wait for every agent's and the coordinator's hello until `until`.
    pub fn startup(&mut self, until: Nanos) {
        self.stage = Stage::Startup {
            here: [false; N_ROBOTS + 1],
            refused: None,
            until,
        };
    }

    /// Tick `tick`'s observations are out (at `now`). Returns how many commands the tick
    /// waits for (a transport may wake the world once, for the last).
    pub fn begin_tick(&mut self, tick: u64, now: Nanos) -> u32 {
        self.stage = Stage::Tick {
            tick,
            pending: [None; N_ROBOTS],
            started: now,
            deadline_at: now.saturating_add(self.config.deadline),
            reported: false,
            vanished: [false; N_ROBOTS + 1],
            refused: None,
        };
        self.absent.iter().filter(|&&a| !a).count() as u32
    }

    /// Whether robot `i` is not waited for (under `stall`, see the field).
    pub fn absent(&self) -> [bool; N_ROBOTS] {
        self.absent
    }

    /// A command arrived from robot `slot`'s own writer.
    pub fn command(&mut self, slot: usize, c: WheelCommand) -> Took {
        let tolerant = self.config.tolerant;
        match &mut self.stage {
            Stage::Startup { here, refused, .. } => {
                match hello_fault(c.version, c.agent, slot) {
                    Some(reason) => drop(refused.get_or_insert((slot, reason))),
                    None => here[slot] |= c.tick == HELLO_TICK,
                }
                Took::Dropped
            }
            Stage::Tick {
                tick,
                pending,
                refused,
                ..
            } => {
                // Over uds the hello is the connection; the command of tick 0 is the first
                // message that says which protocol the peer speaks.
                if !tolerant && *tick == 0 {
                    if let Some(reason) = hello_fault(c.version, c.agent, slot) {
                        refused.get_or_insert((slot, reason));
                        return Took::Dropped;
                    }
                }
                if c.version != PROTOCOL_VERSION || c.agent as usize != slot || slot >= N_ROBOTS {
                    return Took::Dropped;
                }
                // Heard from: waited for again from now on (a late command of an earlier
                // tick, or a hello, means the process is there and answers this tick next).
                self.absent[slot] = false;
                if c.tick == *tick {
                    let first = pending[slot].is_none();
                    pending[slot] = Some(c);
                    if first {
                        Took::First
                    } else {
                        Took::Again
                    }
                } else if c.tick == HELLO_TICK {
                    // A hello during a tick is a restarted process: hand it the observation
                    // of this tick again.
                    Took::Resend
                } else {
                    Took::Dropped
                }
            }
            Stage::Between => {
                if c.version == PROTOCOL_VERSION && c.agent as usize == slot && slot < N_ROBOTS {
                    self.absent[slot] = false;
                }
                Took::Dropped
            }
        }
    }

    /// A team state arrived from the coordinator's own writer; whether it is the newest the
    /// world has seen (the driver records its hop).
    pub fn team(&mut self, s: TeamState) -> bool {
        match &mut self.stage {
            Stage::Startup { here, refused, .. } => {
                // The coordinator's hello names no robot: only its version is checked.
                match hello_fault(s.version, COORDINATOR_SLOT as u8, COORDINATOR_SLOT) {
                    Some(reason) => drop(refused.get_or_insert((COORDINATOR_SLOT, reason))),
                    None => here[COORDINATOR_SLOT] |= s.tick == HELLO_TICK,
                }
                false
            }
            Stage::Tick { refused, .. } => {
                // Over uds, the coordinator's first team state says which protocol it speaks.
                if !self.config.tolerant && self.team_seen.is_none() {
                    if let Some(reason) =
                        hello_fault(s.version, COORDINATOR_SLOT as u8, COORDINATOR_SLOT)
                    {
                        refused.get_or_insert((COORDINATOR_SLOT, reason));
                        return false;
                    }
                }
                self.take_team(s)
            }
            Stage::Between => self.take_team(s),
        }
    }

    fn take_team(&mut self, s: TeamState) -> bool {
        if s.version == PROTOCOL_VERSION && s.tick == HELLO_TICK {
            self.hand_on_due = true;
        }
        // A restarted coordinator's hello needs nothing from the world: the pursuers send it
        // their last team messages again.
        let newer = self.team_seen.is_none_or(|t| s.tick > t);
        let take = s.version == PROTOCOL_VERSION && s.tick != HELLO_TICK && s.valid == 1 && newer;
        if take {
            self.team_seen = Some(s.tick);
        }
        take
    }

    /// The newest tick whose team state has reached the world.
    pub fn team_seen(&self) -> Option<u64> {
        self.team_seen
    }

    /// The process of `slot` (a robot index, or [`COORDINATOR_SLOT`]) vanished (a transport
    /// that watches its peers' presence: Zenoh's liveliness). Whether the current wait was
    /// waiting for it (else it is nothing to the world now: a replacement may come).
    pub fn vanished(&mut self, slot: usize) -> bool {
        if !self.waiting_for(slot) {
            return false;
        }
        if let Stage::Tick { vanished, .. } = &mut self.stage {
            if let Some(v) = vanished.get_mut(slot) {
                *v = true;
            }
        }
        true
    }

    /// Whether the current wait is waiting for slot `slot`.
    pub fn waiting_for(&self, slot: usize) -> bool {
        match &self.stage {
            Stage::Startup { here, .. } => !here.get(slot).copied().unwrap_or(true),
            Stage::Tick { tick, pending, .. } => match pending.get(slot) {
                Some(command) => command.is_none() && !self.absent[slot],
                None => slot == COORDINATOR_SLOT && self.coordinator_holds(*tick),
            },
            Stage::Between => false,
        }
    }

    /// Whether what the current wait is for has come (a transport's wait may end on it): the
    /// tick's commands, a refusal, or a coordinator's hello to hand the team messages on to.
    pub fn ready(&self) -> bool {
        if self.hand_on_pending() {
            return true;
        }
        match &self.stage {
            Stage::Startup { here, refused, .. } => refused.is_some() || here.iter().all(|&h| h),
            Stage::Tick {
                pending, refused, ..
            } => refused.is_some() || self.whole(pending),
            Stage::Between => true,
        }
    }

    /// Whether a coordinator said hello and the world has team messages to hand it.
    fn hand_on_pending(&self) -> bool {
        self.hand_on_due && self.kept.iter().flatten().any(Option::is_some)
    }

    /// Whether a tick with these commands in is whole: every robot waited for has answered.
    fn whole(&self, pending: &[Option<WheelCommand>; N_ROBOTS]) -> bool {
        pending
            .iter()
            .zip(&self.absent)
            .all(|(command, &absent)| command.is_some() || absent)
    }

    /// Whether the team state the pursuers need for `tick` (k−1) has not come.
    fn coordinator_holds(&self, tick: u64) -> bool {
        tick >= 1 && self.team_seen.is_none_or(|t| t + 1 < tick)
    }

    /// Who has not answered tick `tick` yet (robots not waited for are not named again):
    /// agents by name, then `coordinator` if the team state the pursuers need for this tick
    /// has not come either.
    fn missing(&self, tick: u64, pending: &[Option<WheelCommand>; N_ROBOTS]) -> Vec<String> {
        (0..N_ROBOTS)
            .filter(|&i| pending[i].is_none() && !self.absent[i])
            .map(who)
            .chain(
                self.coordinator_holds(tick)
                    .then(|| "coordinator".to_string()),
            )
            .collect()
    }

    /// What to do next at `now`.
    pub fn poll(&mut self, now: Nanos) -> WorldStep {
        if self.hand_on_pending() {
            self.hand_on_due = false;
            return WorldStep::HandOn(self.kept);
        }
        self.hand_on_due = false;
        let tolerant = self.config.tolerant;
        match &mut self.stage {
            Stage::Between => WorldStep::Wait(Nanos::MAX),
            Stage::Startup {
                here,
                refused,
                until,
            } => {
                if let Some((slot, reason)) = refused.take() {
                    return WorldStep::Fault(WorldFault::Refused {
                        role: who(slot),
                        reason,
                    });
                }
                if here.iter().all(|&h| h) {
                    self.stage = Stage::Between;
                    return WorldStep::Started;
                }
                if now >= *until {
                    let missing = (0..=N_ROBOTS).filter(|&i| !here[i]).map(who).collect();
                    return WorldStep::Fault(WorldFault::Startup { missing });
                }
                WorldStep::Wait(*until)
            }
            Stage::Tick {
                tick,
                pending,
                started,
                deadline_at,
                vanished,
                refused,
                ..
            } => {
                if let Some((slot, reason)) = refused.take() {
                    return WorldStep::Fault(WorldFault::Refused {
                        role: who(slot),
                        reason,
                    });
                }
                let (tick, started, deadline) = (*tick, *started, *deadline_at);
                let pending_now = *pending;
                let vanished_now = std::mem::replace(vanished, [false; N_ROBOTS + 1]);
                if self.whole(&pending_now) {
                    return self.collected();
                }
                let timed_out = now >= deadline;
                if !timed_out && !vanished_now.iter().any(|&v| v) {
                    return WorldStep::Wait(deadline);
                }
                if !tolerant {
                    return WorldStep::Fault(WorldFault::Deadline {
                        tick,
                        missing: self.missing(tick, &pending_now),
                    });
                }
                // Re-armed: under pause the tick waits on, one deadline at a time; the miss is
                // reported once a tick.
                let mut report = false;
                if let Stage::Tick {
                    deadline_at,
                    reported,
                    ..
                } = &mut self.stage
                {
                    *deadline_at = now.saturating_add(self.config.deadline);
                    report = !std::mem::replace(reported, true);
                }
                let missing = self.missing(tick, &pending_now);
                if self.config.policy == LossPolicy::Stall {
                    if timed_out {
                        // Every robot still missing is absent from now on.
                        for (absent, command) in self.absent.iter_mut().zip(&pending_now) {
                            *absent |= command.is_none();
                        }
                    } else {
                        // Only those that vanished: the others still get their deadline. A
                        // vanished coordinator holds no robot.
                        for (absent, &v) in self.absent.iter_mut().zip(&vanished_now) {
                            *absent |= v;
                        }
                    }
                }
                if report {
                    return WorldStep::Missed(Missed {
                        tick,
                        missing,
                        waited: now.saturating_sub(started),
                    });
                }
                self.poll(now)
            }
        }
    }

    /// The tick's commands, and the bookkeeping of who played without.
    fn collected(&mut self) -> WorldStep {
        let Stage::Tick { pending, .. } = std::mem::replace(&mut self.stage, Stage::Between) else {
            return WorldStep::Wait(Nanos::MAX);
        };
        for (i, command) in pending.iter().enumerate() {
            if command.is_none() && self.absent[i] {
                self.played_without[i] += 1;
            }
        }
        WorldStep::Collected(pending)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MS;

    fn command(agent: usize, tick: u64) -> WheelCommand {
        WheelCommand {
            version: PROTOCOL_VERSION,
            agent: agent as u8,
            tick,
            ..WheelCommand::default()
        }
    }

    fn machine(policy: LossPolicy) -> WorldMachine {
        WorldMachine::new(WorldConfig {
            policy,
            deadline: 10 * MS,
            tolerant: true,
        })
    }

    /// Play `tick` at `now` with the robots in `answering` answering at once; poll until the
    /// tick is collected, moving the clock past each deadline. Which robots had a command, and
    /// the misses reported.
    fn play(
        m: &mut WorldMachine,
        tick: u64,
        answering: [bool; N_ROBOTS],
        now: &mut Nanos,
    ) -> ([bool; N_ROBOTS], Vec<Missed>) {
        m.begin_tick(tick, *now);
        for (i, _) in answering.iter().enumerate().filter(|(_, &a)| a) {
            m.command(i, command(i, tick));
        }
        let mut missed = Vec::new();
        for _ in 0..10 {
            match m.poll(*now) {
                WorldStep::Collected(c) => return (c.map(|c| c.is_some()), missed),
                WorldStep::Missed(x) => missed.push(x),
                WorldStep::Wait(until) => *now = until,
                other => panic!("unexpected {other:?}"),
            }
        }
        panic!("tick {tick} never collected (pause holds)");
    }

    #[test]
    fn every_hello_starts_the_game_and_a_wrong_one_refuses_it() {
        let mut m = machine(LossPolicy::Pause);
        m.startup(100);
        for i in 0..N_ROBOTS {
            m.command(i, command(i, HELLO_TICK));
        }
        assert_eq!(m.poll(1), WorldStep::Wait(100));
        m.team(TeamState {
            version: PROTOCOL_VERSION,
            tick: HELLO_TICK,
            ..TeamState::default()
        });
        assert_eq!(m.poll(2), WorldStep::Started);
        let mut m = machine(LossPolicy::Pause);
        m.startup(100);
        m.command(1, command(2, HELLO_TICK));
        assert!(
            matches!(m.poll(1), WorldStep::Fault(WorldFault::Refused { role, .. }) if role == "p1")
        );
        let mut m = machine(LossPolicy::Pause);
        m.startup(100);
        assert!(
            matches!(m.poll(100), WorldStep::Fault(WorldFault::Startup { missing }) if missing.len() == 5)
        );
    }

    #[test]
    fn under_stall_a_robot_that_missed_its_deadline_is_not_waited_for_until_heard_from() {
        let mut m = machine(LossPolicy::Stall);
        let mut now = 0;
        let silent = [true, false, true, true];
        for tick in 0..5 {
            let (had, missed) = play(&mut m, tick, silent, &mut now);
            assert_eq!(had, silent, "tick {tick}");
            assert_eq!(missed.len(), usize::from(tick == 0), "tick {tick}");
        }
        assert_eq!(m.played_without, [0, 5, 0, 0]);
        // Its late command of tick 4 arrives: from then on it is waited for again.
        m.command(1, command(1, 4));
        assert_eq!(
            play(&mut m, 5, [true; N_ROBOTS], &mut now).0,
            [true; N_ROBOTS]
        );
        let (had, missed) = play(&mut m, 6, silent, &mut now);
        assert_eq!(had, silent);
        assert_eq!(missed.len(), 1, "waited for again, and missed again");
    }

    #[test]
    fn under_stall_a_vanished_robot_is_absent_at_once_and_a_hello_brings_it_back() {
        let mut m = machine(LossPolicy::Stall);
        m.begin_tick(0, 0);
        for i in 1..N_ROBOTS {
            m.command(i, command(i, 0));
        }
        assert!(m.vanished(0));
        assert!(matches!(m.poll(1), WorldStep::Missed(x) if x.missing == ["evader"]));
        assert!(matches!(m.poll(1), WorldStep::Collected(c) if c[0].is_none()));
        m.begin_tick(1, 2);
        for i in 1..N_ROBOTS {
            m.command(i, command(i, 1));
        }
        assert!(
            matches!(m.poll(2), WorldStep::Collected(_)),
            "not waited for"
        );
        m.begin_tick(2, 3);
        assert_eq!(m.command(0, command(0, HELLO_TICK)), Took::Resend);
        for i in 1..N_ROBOTS {
            m.command(i, command(i, 2));
        }
        assert!(matches!(m.poll(3), WorldStep::Wait(_)), "waited for again");
    }

    #[test]
    fn under_pause_a_robot_that_missed_its_deadline_is_still_waited_for() {
        let mut m = machine(LossPolicy::Pause);
        m.begin_tick(0, 0);
        for i in [0, 1, 3] {
            m.command(i, command(i, 0));
        }
        assert!(matches!(m.poll(10 * MS), WorldStep::Missed(x) if x.missing == ["p2"]));
        assert_eq!(m.poll(10 * MS), WorldStep::Wait(20 * MS));
        assert_eq!(m.poll(20 * MS), WorldStep::Wait(30 * MS), "reported once");
        m.command(2, command(2, 0));
        assert!(
            matches!(m.poll(21 * MS), WorldStep::Collected(c) if c.iter().all(Option::is_some))
        );
        assert_eq!(m.played_without, [0; N_ROBOTS]);
    }
}
