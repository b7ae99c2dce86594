//! One schedule of the deterministic simulator: the six roles' protocol machines
//! (`pegsim-protocol`) and the real game (the world core, the pursuers', evader's and
//! coordinator's decisions) in one process, in virtual time, over links that behave as
//! iceoryx2's do, with the crashes and restarts a [`Schedule`] names.
//!
//! The link model (docs/protocol.md, "Transports and what they guarantee"): a message is in the
//! receiver's queue from the moment it is sent and is read after a drawn delay, in order per
//! link (sender, receiver); a receiver that dies loses its queue, and a restarted one never
//! sees what was sent before it came back (iceoryx2's `history_size 0`); what a dead sender
//! had sent may or may not still be read (the replacement's removal of its dead predecessor's
//! resources may take it away): drawn per message. A publish to several subscribers is one
//! delivery each, in a drawn order, and a crash may fall between any two.
//!
//! A crash point is an action: one message sent, or a tick recorded. A role's `n`-th action
//! (counted from the schedule's start) is where [`Crash::at_action`] kills it: the action is
//! not done, and the role is restarted after [`Crash::restart_after_us`] — a world from its
//! recording, an agent or the coordinator fresh (crash-only).

use std::collections::BTreeMap;

use pegsim_coordinator::Coordinator;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{
    AgentId, Observation, Outcome, TeamMessage, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS,
};
use pegsim_protocol::agent::{AgentConfig, AgentExit, AgentInbox, AgentMachine, AgentStep};
use pegsim_protocol::relay::{CoordinatorExit, RelayConfig, RelayMachine, RelayStep};
use pegsim_protocol::world::{Took, WorldConfig, WorldMachine, WorldStep};
use pegsim_protocol::{LossPolicy, Nanos, MS};
use pegsim_world::{Frame, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A role of the run (a process of its own in `pegsim run`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The world.
    World,
    /// The coordinator.
    Coordinator,
    /// The evader.
    Evader,
    /// Pursuer 1.
    P1,
    /// Pursuer 2.
    P2,
    /// Pursuer 3.
    P3,
}

impl Role {
    /// Every role, in index order.
    pub const ALL: [Role; 6] = [
        Role::World,
        Role::Coordinator,
        Role::Evader,
        Role::P1,
        Role::P2,
        Role::P3,
    ];

    fn index(self) -> usize {
        self as usize
    }

    /// The role of robot `i` (0 the evader).
    fn robot(i: usize) -> Role {
        Role::ALL[2 + i]
    }

    /// The robot index of an agent role.
    fn robot_index(self) -> Option<usize> {
        (self.index() >= 2).then(|| self.index() - 2)
    }

    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Role::World => "world",
            Role::Coordinator => "coordinator",
            Role::Evader => "evader",
            Role::P1 => "p1",
            Role::P2 => "p2",
            Role::P3 => "p3",
        }
    }
}

/// One crash of a schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Crash {
    /// The role killed.
    pub role: Role,
    /// Killed instead of doing its action number `at_action` (0 its first after the start).
    pub at_action: u64,
    /// Restarted this long after (virtual µs).
    pub restart_after_us: u64,
}

/// What a schedule plays: where it starts, how messages are delayed, what crashes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Schedule {
    /// The scenario's seed.
    pub game_seed: u64,
    /// The tick the schedule starts at (a snapshot of the fault-free run, taken as the tick's
    /// observations go out; 0 is before start-up).
    pub start_tick: u64,
    /// The seed of every delay and every drawn choice.
    pub seed: u64,
    /// The loss policy.
    #[serde(with = "policy_as_text")]
    pub policy: LossPolicy,
    /// The crashes.
    pub crashes: Vec<Crash>,
}

/// The loss policy in a schedule file as its flag value (`pause`, `stall`).
mod policy_as_text {
    use pegsim_protocol::LossPolicy;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(p: &LossPolicy, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&p.to_string())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<LossPolicy, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// How a schedule ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Verdict {
    /// Every check held.
    Ok,
    /// The run stood still: nothing more could happen, or a process gave up waiting.
    Hold {
        /// The world's tick when it stopped.
        tick: u64,
        /// What was seen.
        why: String,
    },
    /// Under `pause`, the trajectory differs from the fault-free one.
    Diverged {
        /// The tick compared at.
        tick: u64,
    },
    /// A check on the recording or the commands failed.
    Broken {
        /// The tick.
        tick: u64,
        /// What.
        why: String,
    },
}

impl Verdict {
    /// Whether every check held.
    pub fn ok(&self) -> bool {
        *self == Verdict::Ok
    }
}

/// A message on a link.
#[derive(Debug, Clone, Copy)]
// Messages are copied into the event queue anyway; boxing would allocate per message.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Obs(Observation),
    Cmd(WheelCommand),
    Up(TeamMessage),
    Down(TeamState),
    /// The world's "game over" to the coordinator.
    Over,
}

#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
enum Event {
    /// `msg` from `from` is read by `to` (if `to` is still incarnation `incarnation`).
    Deliver {
        to: Role,
        from: Role,
        incarnation: u32,
        msg: Msg,
    },
    /// A timer of `role`'s incarnation.
    Wake { role: Role, incarnation: u32 },
    /// The supervisor restarts `role`.
    Restart { role: Role },
}

/// The world's process: the machine, the game and what it sent last.
#[derive(Debug, Clone)]
struct WorldProc {
    machine: WorldMachine,
    game: World,
    last_sent: [Option<Observation>; N_ROBOTS],
    /// A resumed world publishes the tick it resumed at first.
    needs_publish: bool,
    /// The game ended and its end was announced.
    ended: bool,
}

#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
enum Machine {
    World(Box<WorldProc>),
    Relay(RelayMachine),
    Agent(AgentMachine),
    /// Crashed, waiting for its restart.
    Dead,
    /// Its run ended.
    Exited,
}

#[derive(Debug, Clone)]
struct Proc {
    machine: Machine,
    incarnation: u32,
    /// The time of the timer asked for last (an older Wake is stale).
    timer: Option<Nanos>,
}

/// Settings every schedule of an exploration shares.
#[derive(Debug, Clone)]
pub struct SimSettings {
    /// The scenario played.
    pub scenario: Scenario,
    /// The world's deadline for a tick's commands (and the relay's).
    pub deadline: Nanos,
    /// How long a process waits for anything before it gives up (a hold, here).
    pub idle: Nanos,
    /// Ticks played after the start tick (and after the last restart) before the comparison.
    pub window: u64,
}

/// The simulator's whole state: cloned to start schedules from a snapshot.
#[derive(Debug, Clone)]
pub struct Sim {
    settings_deadline: Nanos,
    idle: Nanos,
    policy: LossPolicy,
    scenario_seed: u64,
    now: Nanos,
    seq: u64,
    events: BTreeMap<(Nanos, u64), Event>,
    procs: Vec<Proc>,
    /// When the last message on each link (sender, receiver) is read: later ones not before.
    link_clear: [[Nanos; 6]; 6],
    /// The world's recording: every frame, kept across world crashes (it is on disk).
    recording: Vec<Frame>,
    /// Each role's actions since the schedule started.
    actions: [u64; 6],
    crashes: Vec<Crash>,
    rng: ChaCha8Rng,
    /// When each role died last and came back (for "a fault that explains a miss").
    down_since: [Option<Nanos>; 6],
    last_up: [Option<Nanos>; 6],
    /// The first check that failed.
    broken: Option<Verdict>,
    /// Deadline misses the world reported, and those no fault explains.
    pub misses: u64,
    unexplained_miss: Option<u64>,
    /// Print every event (replaying a schedule to see why it failed).
    pub trace: bool,
    /// The world's tick advanced at (virtual) time.
    progress_at: Nanos,
    scenario: Scenario,
}

/// Read-delay of a message: mostly microseconds, sometimes a slow wake-up of milliseconds.
fn draw_delay(rng: &mut ChaCha8Rng) -> Nanos {
    if rng.random_ratio(1, 16) {
        rng.random_range(MS..20 * MS)
    } else {
        rng.random_range(1_000..400_000)
    }
}

impl Sim {
    /// A run of `settings.scenario` with `game_seed`, every process just started.
    pub fn new(settings: &SimSettings, game_seed: u64, policy: LossPolicy) -> Sim {
        let world = World::new(settings.scenario.clone(), game_seed).expect("a valid scenario");
        let mut sim = Sim {
            settings_deadline: settings.deadline,
            idle: settings.idle,
            policy,
            scenario_seed: game_seed,
            now: 0,
            seq: 0,
            events: BTreeMap::new(),
            procs: Vec::new(),
            link_clear: [[0; 6]; 6],
            recording: Vec::new(),
            actions: [0; 6],
            crashes: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            down_since: [None; 6],
            last_up: [None; 6],
            broken: None,
            misses: 0,
            unexplained_miss: None,
            progress_at: 0,
            trace: false,
            scenario: settings.scenario.clone(),
        };
        for role in Role::ALL {
            let machine = sim.fresh(role, Some(world.clone()));
            sim.procs.push(Proc {
                machine,
                incarnation: 0,
                timer: None,
            });
        }
        for role in Role::ALL {
            sim.run(role);
        }
        sim
    }

    fn fresh(&self, role: Role, world: Option<World>) -> Machine {
        match role {
            Role::World => {
                let resumed = world.is_none();
                let game = match world {
                    Some(w) => w,
                    None => {
                        World::resume(self.scenario.clone(), self.scenario_seed, &self.recording)
                            .expect("the world resumes from its own recording")
                    }
                };
                let mut machine = WorldMachine::new(WorldConfig {
                    policy: self.policy,
                    deadline: self.settings_deadline,
                    tolerant: true,
                });
                if !resumed {
                    machine.startup(self.now + 30_000 * MS);
                }
                Machine::World(Box::new(WorldProc {
                    machine,
                    game,
                    last_sent: [None; N_ROBOTS],
                    needs_publish: resumed,
                    ended: false,
                }))
            }
            Role::Coordinator => Machine::Relay(RelayMachine::new(
                RelayConfig {
                    policy: self.policy,
                    deadline: self.settings_deadline,
                    idle: self.idle,
                    tolerant: true,
                },
                self.now,
            )),
            agent => {
                let index = agent.robot_index().unwrap_or(0);
                Machine::Agent(AgentMachine::new(
                    AgentConfig {
                        index: index as u8,
                        pursuer: index > 0,
                        frames: false,
                        says_hello: true,
                        idle: self.idle,
                        team_patience: (self.policy == LossPolicy::Stall)
                            .then_some(self.settings_deadline / 2),
                    },
                    self.now,
                ))
            }
        }
    }

    /// Start `schedule` from this state (a snapshot): its seed and crashes, actions counted
    /// from now.
    pub fn begin(&mut self, schedule: &Schedule) {
        self.rng = ChaCha8Rng::seed_from_u64(schedule.seed);
        self.crashes = schedule.crashes.clone();
        self.actions = [0; 6];
    }

    /// The world's current tick.
    pub fn tick(&self) -> u64 {
        match &self.procs[0].machine {
            Machine::World(w) => w.game.tick(),
            _ => self.recording.len() as u64,
        }
    }

    /// Each role's actions since the schedule began.
    pub fn actions(&self) -> [u64; 6] {
        self.actions
    }

    /// The trajectory hash of the recording so far (the fault-free run's at the same tick
    /// is the reference).
    pub fn recorded_hash(&self) -> Option<String> {
        match &self.procs[0].machine {
            Machine::World(w) if w.game.tick() == self.recording.len() as u64 => {
                Some(w.game.trajectory_hash())
            }
            _ => None,
        }
    }

    /// The recording.
    pub fn recording(&self) -> &[Frame] {
        &self.recording
    }

    fn schedule_event(&mut self, at: Nanos, event: Event) {
        self.seq += 1;
        self.events.insert((at, self.seq), event);
    }

    fn alive(&self, role: Role) -> bool {
        matches!(
            self.procs[role.index()].machine,
            Machine::World(_) | Machine::Relay(_) | Machine::Agent(_)
        )
    }

    /// `from` performs one action; `false` if it was killed instead.
    fn act(&mut self, from: Role) -> bool {
        let n = self.actions[from.index()];
        self.actions[from.index()] += 1;
        let planned = self
            .crashes
            .iter()
            .position(|c| c.role == from && c.at_action == n);
        let Some(i) = planned else {
            return true;
        };
        let crash = self.crashes.remove(i);
        if self.trace {
            eprintln!(
                "{:>12} µs  crash {} at its action {n}",
                self.now / 1_000,
                from.name()
            );
        }
        self.kill(from, crash.restart_after_us * 1_000);
        false
    }

    fn kill(&mut self, role: Role, restart_after: Nanos) {
        let p = &mut self.procs[role.index()];
        p.machine = Machine::Dead;
        p.incarnation += 1;
        p.timer = None;
        self.down_since[role.index()] = Some(self.now);
        // What it had sent may or may not still be read: drawn per message.
        let keys: Vec<(Nanos, u64)> = self
            .events
            .iter()
            .filter(|(_, e)| matches!(e, Event::Deliver { from, .. } if *from == role))
            .map(|(k, _)| *k)
            .collect();
        for k in keys {
            if self.rng.random_bool(0.5) {
                self.events.remove(&k);
            }
        }
        let at = self.now + restart_after;
        self.schedule_event(at, Event::Restart { role });
    }

    /// Send `msg` from `from` to `to` (one action).
    fn send(&mut self, from: Role, to: Role, msg: Msg) -> bool {
        if !self.act(from) {
            return false;
        }
        let at =
            (self.now + draw_delay(&mut self.rng)).max(self.link_clear[from.index()][to.index()]);
        self.link_clear[from.index()][to.index()] = at;
        let event = Event::Deliver {
            to,
            from,
            incarnation: self.procs[to.index()].incarnation,
            msg,
        };
        // A receiver that is down has no subscriber: the message goes to nobody.
        if self.alive(to) {
            self.schedule_event(at, event);
        }
        true
    }

    /// Publish to several receivers, one delivery each in a drawn order.
    fn publish(&mut self, from: Role, to: &[Role], msg: Msg) -> bool {
        let mut order = to.to_vec();
        for i in (1..order.len()).rev() {
            let j = self.rng.random_range(0..=i);
            order.swap(i, j);
        }
        order.into_iter().all(|r| self.send(from, r, msg))
    }

    /// Run the next event; `false` when none is left.
    pub fn step(&mut self) -> bool {
        let Some(((at, _), event)) = self.events.pop_first() else {
            return false;
        };
        self.now = self.now.max(at);
        if self.trace {
            let what = match &event {
                Event::Deliver { to, from, msg, .. } => {
                    let m = match msg {
                        Msg::Obs(o) => format!("obs {} over={}", o.tick, o.game_over),
                        Msg::Cmd(c) => format!(
                            "cmd {} l={} r={} mem={}",
                            c.tick as i64,
                            c.left,
                            c.right,
                            c.memory.iter().map(|&b| b as u64).sum::<u64>()
                        ),
                        Msg::Up(m) => format!(
                            "up {} from p{} pay={}",
                            m.tick as i64,
                            m.from,
                            m.payload.iter().map(|&b| b as u64).sum::<u64>()
                        ),
                        Msg::Down(s) => format!("down {} valid={}", s.tick as i64, s.valid),
                        Msg::Over => "over".into(),
                    };
                    format!("{} -> {}: {m}", from.name(), to.name())
                }
                Event::Wake { role, .. } => format!("wake {}", role.name()),
                Event::Restart { role } => format!("restart {}", role.name()),
            };
            eprintln!("{:>12} µs  {what}", at / 1_000);
        }
        match event {
            Event::Deliver {
                to,
                from,
                incarnation,
                msg,
            } => {
                if self.procs[to.index()].incarnation != incarnation || !self.alive(to) {
                    return true;
                }
                self.take(to, from, msg);
                // As a transport's wait does: it ends on what the machine is waiting for, not
                // on every message (the timer it asked for ends it otherwise).
                if self.ready(to) {
                    self.run(to);
                }
            }
            Event::Wake { role, incarnation } => {
                let p = &self.procs[role.index()];
                if p.incarnation == incarnation && p.timer == Some(at) {
                    self.procs[role.index()].timer = None;
                    self.run(role);
                }
            }
            Event::Restart { role } => {
                self.down_since[role.index()] = None;
                self.last_up[role.index()] = Some(self.now);
                // After the game there is nothing to rejoin (the supervisor is done too).
                if self.world_ended() && role != Role::World {
                    self.procs[role.index()].machine = Machine::Exited;
                    return true;
                }
                let machine = self.fresh(role, None);
                self.procs[role.index()].machine = machine;
                self.run(role);
            }
        }
        true
    }

    /// Whether `role`'s machine would end a transport's wait now.
    fn ready(&self, role: Role) -> bool {
        match &self.procs[role.index()].machine {
            Machine::World(w) => w.machine.ready() || w.needs_publish,
            Machine::Relay(r) => r.ready(),
            Machine::Agent(a) => a.ready(),
            Machine::Dead | Machine::Exited => false,
        }
    }

    fn take(&mut self, to: Role, from: Role, msg: Msg) {
        let now = self.now;
        let p = &mut self.procs[to.index()];
        match (&mut p.machine, msg) {
            (Machine::World(w), Msg::Cmd(c)) => {
                // The world knows the writer of each command service: its slot, not the
                // index the message claims.
                let Some(slot) = from.robot_index() else {
                    return;
                };
                if w.machine.command(slot, c) == Took::Resend {
                    if let Some(obs) = w.last_sent[slot] {
                        self.send(Role::World, Role::robot(slot), Msg::Obs(obs));
                    }
                }
            }
            (Machine::World(w), Msg::Down(s)) => {
                w.machine.team(s);
            }
            (Machine::World(w), Msg::Up(m)) => {
                if let Some(i) = from.robot_index().and_then(|i| i.checked_sub(1)) {
                    w.machine.team_message(i, m);
                }
            }
            (Machine::Relay(r), Msg::Up(m)) => r.message(m, now),
            (Machine::Relay(r), Msg::Over) => r.game_over(),
            (Machine::Agent(a), Msg::Obs(o)) => a.observation(o, now),
            (Machine::Agent(a), Msg::Down(s)) => a.team(s),
            _ => {}
        }
    }

    /// Let `role` do what its machine says until it waits.
    fn run(&mut self, role: Role) {
        for _ in 0..10_000 {
            if !self.alive(role) {
                return;
            }
            let until = match role {
                Role::World => self.run_world(),
                Role::Coordinator => self.run_relay(),
                _ => self.run_agent(role),
            };
            match until {
                Some(Some(t)) => {
                    let p = &mut self.procs[role.index()];
                    if t < Nanos::MAX && p.timer != Some(t) {
                        p.timer = Some(t);
                        let incarnation = p.incarnation;
                        self.schedule_event(t.max(self.now), Event::Wake { role, incarnation });
                    }
                    return;
                }
                Some(None) => {}
                None => return,
            }
        }
        self.broken.get_or_insert(Verdict::Hold {
            tick: self.tick(),
            why: format!("{} never waits (a busy loop)", role.name()),
        });
    }

    /// One step of the world: `Some(Some(t))` waits until t, `Some(None)` acted, `None` done.
    fn run_world(&mut self) -> Option<Option<Nanos>> {
        let now = self.now;
        let Machine::World(w) = &mut self.procs[0].machine else {
            return None;
        };
        if w.ended {
            return None;
        }
        if std::mem::take(&mut w.needs_publish) {
            self.publish_tick();
            return Some(None);
        }
        let step = w.machine.poll(now);
        match step {
            WorldStep::Wait(t) => Some(Some(t)),
            WorldStep::Started => {
                self.publish_tick();
                Some(None)
            }
            WorldStep::HandOn(messages) => {
                for m in messages.iter().flatten().flatten() {
                    if !self.send(Role::World, Role::Coordinator, Msg::Up(*m)) {
                        return None;
                    }
                }
                Some(None)
            }
            WorldStep::Missed(m) => {
                self.misses += 1;
                let from = now.saturating_sub(m.waited);
                let explained = Role::ALL.iter().any(|r| {
                    self.down_since[r.index()].is_some()
                        || self.last_up[r.index()].is_some_and(|up| up >= from)
                });
                if !explained {
                    self.unexplained_miss.get_or_insert(m.tick);
                }
                Some(None)
            }
            WorldStep::Collected(commands) => {
                if self.policy == LossPolicy::Pause && commands.iter().any(Option::is_none) {
                    let tick = w.game.tick();
                    self.broken.get_or_insert(Verdict::Broken {
                        tick,
                        why: "a robot moved without a command under pause".into(),
                    });
                }
                if !self.act(Role::World) {
                    return None;
                }
                let Machine::World(w) = &mut self.procs[0].machine else {
                    return None;
                };
                if let Some(frame) = w.game.step(&commands) {
                    if frame.tick != self.recording.len() as u64 {
                        self.broken.get_or_insert(Verdict::Broken {
                            tick: frame.tick,
                            why: format!(
                                "the recording holds {} frames and the next is of tick {}",
                                self.recording.len(),
                                frame.tick
                            ),
                        });
                    }
                    self.recording.push(frame);
                }
                self.progress_at = now;
                self.publish_tick();
                Some(None)
            }
            WorldStep::Fault(f) => {
                self.broken.get_or_insert(Verdict::Hold {
                    tick: self.tick(),
                    why: format!("the world failed: {f:?}"),
                });
                None
            }
        }
    }

    /// Publish the world's current tick (or, the game over, its end).
    fn publish_tick(&mut self) {
        let now = self.now;
        let Machine::World(w) = &mut self.procs[0].machine else {
            return;
        };
        let over = w.game.outcome() != Outcome::Running;
        let tick = w.game.tick();
        if !over {
            w.machine.begin_tick(tick, now);
        } else {
            w.ended = true;
        }
        let observations: Vec<Observation> = AgentId::ALL
            .iter()
            .map(|&a| {
                let mut o = w.game.observe(a);
                o.game_over = u8::from(over);
                o
            })
            .collect();
        for (i, obs) in observations.into_iter().enumerate() {
            if let Machine::World(w) = &mut self.procs[0].machine {
                w.last_sent[i] = Some(obs);
            }
            if !self.send(Role::World, Role::robot(i), Msg::Obs(obs)) {
                return;
            }
        }
        if over {
            self.send(Role::World, Role::Coordinator, Msg::Over);
        }
    }

    fn run_relay(&mut self) -> Option<Option<Nanos>> {
        let now = self.now;
        let Machine::Relay(r) = &mut self.procs[1].machine else {
            return None;
        };
        let mut make =
            |tick: u64, slots: &[Option<TeamMessage>; N_PURSUERS], alive: [bool; N_PURSUERS]| {
                Coordinator::with_alive(alive).relay(tick, slots)
            };
        let step = r.poll(now, &mut make);
        const TO_ALL: [Role; 4] = [Role::P1, Role::P2, Role::P3, Role::World];
        const PURSUERS: [Role; 3] = [Role::P1, Role::P2, Role::P3];
        match step {
            RelayStep::Wait(t) => return Some(Some(t)),
            RelayStep::Hello(h) => {
                self.publish(Role::Coordinator, &TO_ALL, Msg::Down(h));
            }
            RelayStep::Reply(states) => {
                for s in states.iter().flatten() {
                    if !self.publish(Role::Coordinator, &PURSUERS, Msg::Down(*s)) {
                        break;
                    }
                }
            }
            RelayStep::Relay(s) => {
                self.publish(Role::Coordinator, &TO_ALL, Msg::Down(s));
            }
            RelayStep::Holding(_) | RelayStep::RelayingWhatCame(_) => {}
            RelayStep::Exit(CoordinatorExit::GameOver) => {
                self.procs[1].machine = Machine::Exited;
                return None;
            }
            RelayStep::Exit(other) => {
                self.broken.get_or_insert(Verdict::Hold {
                    tick: self.tick(),
                    why: format!("the coordinator gave up: {other:?}"),
                });
                self.procs[1].machine = Machine::Exited;
                return None;
            }
            RelayStep::Failed(why) => {
                self.broken.get_or_insert(Verdict::Hold {
                    tick: self.tick(),
                    why,
                });
                return None;
            }
        }
        Some(None)
    }

    fn run_agent(&mut self, role: Role) -> Option<Option<Nanos>> {
        // `team/up`: the coordinator and the world read it.
        const UP: [Role; 2] = [Role::Coordinator, Role::World];
        let now = self.now;
        let Machine::Agent(a) = &mut self.procs[role.index()].machine else {
            return None;
        };
        let mut decide = |obs: &Observation, team: &TeamState| {
            if obs.agent == 0 {
                (pegsim_evader::decide(obs), None)
            } else {
                let (cmd, msg) = pegsim_pursuer::decide(obs, team);
                (cmd, Some(msg))
            }
        };
        match a.poll(now, &mut decide) {
            AgentStep::Wait(t) => return Some(Some(t)),
            AgentStep::Hello(c, t) => {
                if self.send(role, Role::World, Msg::Cmd(c)) {
                    if let Some(t) = t {
                        self.send(role, Role::Coordinator, Msg::Up(t));
                    }
                }
            }
            AgentStep::Resend(messages) => {
                for m in messages.iter().flatten() {
                    if !self.publish(role, &UP, Msg::Up(*m)) {
                        break;
                    }
                }
            }
            AgentStep::Answer(answer) => {
                let team_sent = match answer.team {
                    Some((m, _)) => self.publish(role, &UP, Msg::Up(m)),
                    None => true,
                };
                if team_sent {
                    self.send(role, Role::World, Msg::Cmd(answer.command));
                }
            }
            AgentStep::Exit(AgentExit::GameOver) => {
                self.procs[role.index()].machine = Machine::Exited;
                return None;
            }
            AgentStep::Exit(other) => {
                self.broken.get_or_insert(Verdict::Hold {
                    tick: self.tick(),
                    why: format!("{} gave up: {other:?}", role.name()),
                });
                self.procs[role.index()].machine = Machine::Exited;
                return None;
            }
        }
        Some(None)
    }

    /// Play until the world has recorded tick `until_tick` (or the game ended), every planned
    /// crash has happened and every role is back; `limit` bounds the virtual time after the
    /// last progress. Returns the first failed check, or `None`.
    pub fn play_until(&mut self, until_tick: u64, limit: Nanos) -> Option<Verdict> {
        loop {
            if let Some(v) = self.broken.take() {
                return Some(v);
            }
            // A crash planned at an action its role never came to within many ticks is not
            // going to happen.
            if self.tick() >= until_tick.saturating_add(200) {
                self.crashes.clear();
            }
            let all_up = Role::ALL
                .iter()
                .all(|r| self.down_since[r.index()].is_none());
            let done = self.game_ended() || (self.tick() >= until_tick && self.crashes.is_empty());
            if done && all_up {
                return None;
            }
            if self.now > self.progress_at + limit {
                return Some(Verdict::Hold {
                    tick: self.tick(),
                    why: format!(
                        "no tick for {} ms of virtual time",
                        (self.now - self.progress_at) / MS
                    ),
                });
            }
            if !self.step() {
                if self.game_ended() {
                    return None;
                }
                return Some(Verdict::Hold {
                    tick: self.tick(),
                    why: "nothing left to happen".into(),
                });
            }
        }
    }

    fn world_ended(&self) -> bool {
        matches!(&self.procs[0].machine, Machine::World(w) if w.ended)
            || self
                .recording
                .last()
                .is_some_and(|f| f.outcome != Outcome::Running.code())
    }

    /// Whether the game ended: the world recorded its last tick and announced the end. (The
    /// run is over then: the launcher ends what is still running, such as a coordinator
    /// restarted while the end was announced, which never heard it.)
    pub fn game_ended(&self) -> bool {
        matches!(&self.procs[0].machine, Machine::World(w) if w.ended)
    }

    /// A miss of a deadline that no fault explains, if one was reported.
    pub fn unexplained_miss(&self) -> Option<u64> {
        self.unexplained_miss
    }

    /// The planned crashes not yet happened.
    pub fn pending_crashes(&self) -> usize {
        self.crashes.len()
    }
}
