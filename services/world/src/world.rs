//! The world's pure core: ground truth, one lockstep tick at a time.
//!
//! [`World::observe`] gives each agent its observation of tick k; [`World::step`] takes every
//! agent's command of tick k, integrates the robots to k+1, referees, and returns the
//! [`Frame`] of tick k for the recording. No I/O, no wall clock: the same scenario, seed and
//! commands give the same game bit for bit.

use pegsim_geometry::{v2, wrap_angle, Vec2};
use pegsim_interfaces::scenario::{EvaderStart, Scenario};
use pegsim_interfaces::{
    AgentId, GateKnowledge, GroundTruth, Observation, Outcome, Phase, Pose, Role, RoomKnowledge,
    WheelCommand, MEMORY_BYTES, N_PURSUERS, N_ROBOTS, PROTOCOL_VERSION,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::arena::Arena;
use crate::hash::TrajectoryHash;
use crate::kinematics::{arc_point, integrate, path_length};
use crate::sensing::{distance, gate_knowledge, position, reveal_robots, sense};
use pegsim_interfaces::truth::MAX_TRUTH_VERTICES;

/// Bisection steps when cutting a step short at a wall (2^-40 of a step).
const WALL_BISECTION_STEPS: u32 = 40;
/// Attempts at drawing a random evader start before giving up.
const START_ATTEMPTS: u32 = 100_000;

/// Why a world could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// The random evader start found no admissible point.
    #[error("no admissible evader start: the room has no point at least r from the walls and D from every pursuer")]
    NoEvaderStart,
    /// A fixed start is within D of a pursuer.
    #[error("the evader's fixed start is within D of a pursuer's start")]
    StartTooClose,
}

/// Why a world could not resume from a recording.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResumeError {
    /// The game could not be set up.
    #[error(transparent)]
    World(WorldError),
    /// Replaying the recording does not give the recorded game.
    #[error("the recording does not replay: frame of tick {tick} differs from the game (another scenario, seed or build?)")]
    Mismatch {
        /// The first tick that differs.
        tick: u64,
    },
}

/// One tick of the recording: the state at tick k and what was applied from k to k+1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Tick k.
    pub tick: u64,
    /// Game time of tick k (s).
    pub time: f64,
    /// Poses at tick k, [x, y, heading] by robot index.
    pub poses: [[f64; 3]; N_ROBOTS],
    /// Wheel speeds [left, right] applied from k to k+1 (after clamping).
    pub wheels: [[f64; 2]; N_ROBOTS],
    /// Team phase at tick k (the world's bookkeeping).
    pub phase: u8,
    /// Each pursuer's reported role.
    pub roles: [u8; N_PURSUERS],
    /// Which agents' commands arrived for tick k.
    pub commanded: [bool; N_ROBOTS],
    /// Each agent's memory block returned at tick k (trimmed of trailing zeros), echoed in k+1.
    pub memories: Vec<Vec<u8>>,
    /// Outcome after integrating to k+1.
    pub outcome: u8,
}

/// Phase and distance bookkeeping, referee results.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Bookkeeping {
    /// First tick at which some pursuer had the evader within D.
    pub detection_tick: Option<u64>,
    /// The pursuer (1..=3) that detected first.
    pub detector: Option<u8>,
    /// Whether the paper's sufficient condition held at detection.
    pub sufficient_condition: Option<bool>,
    /// First tick a pursuer reported the capture phase.
    pub capture_phase_tick: Option<u64>,
    /// Distance per robot over the pursuit and capture phases (m).
    pub distances: [f64; N_ROBOTS],
    /// Distance per robot over the whole game (m).
    pub total_distances: [f64; N_ROBOTS],
    /// Tick at which the game ended.
    pub end_tick: Option<u64>,
    /// Commands whose wheel speeds were NaN, infinite or over the limit, and were clamped.
    pub clamped_commands: u64,
    /// Commands refused outright (wrong protocol version, agent or tick).
    pub refused_commands: u64,
}

/// The world.
#[derive(Debug, Clone)]
pub struct World {
    scenario: Scenario,
    arena: Arena,
    seed: u64,
    evader_start: Pose,
    tick: u64,
    poses: [Pose; N_ROBOTS],
    wheels: [[f64; 2]; N_ROBOTS],
    memories: [[u8; MEMORY_BYTES]; N_ROBOTS],
    phase: Phase,
    roles: [Role; N_PURSUERS],
    outcome: Outcome,
    book: Bookkeeping,
    hash: TrajectoryHash,
}

/// Per-agent seed: the game seed mixed with the robot index (splitmix64 finaliser).
pub fn agent_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed ^ (0x9e37_79b9_7f4a_7c15u64.wrapping_mul(index as u64 + 1));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The pursuers' start poses (Eq. 2, 3); see [`Scenario::pursuer_starts`].
pub fn pursuer_starts(scenario: &Scenario) -> [Pose; N_PURSUERS] {
    scenario
        .pursuer_starts()
        .map(|[x, y, heading]| Pose { x, y, heading })
}

/// NaN counts as 0; anything else, infinities included, is clamped to ±Vmax.
fn sanitize_speed(value: f64, max: f64) -> (f64, bool) {
    if value.is_nan() {
        (0.0, true)
    } else if value.abs() > max {
        (value.clamp(-max, max), true)
    } else {
        (value, false)
    }
}

impl World {
    /// A new game: pursuers on the gate, the evader where the scenario says (random from `seed`).
    pub fn new(scenario: Scenario, seed: u64) -> Result<World, WorldError> {
        let arena = Arena::new(&scenario);
        let starts = pursuer_starts(&scenario);
        let d = scenario.params.sensing_range;
        let far_from_pursuers = |p: Vec2| starts.iter().all(|s| (position(s) - p).norm() >= d);
        let evader = match scenario.evader_start {
            EvaderStart::Fixed {
                position: p,
                heading,
            } => {
                if !far_from_pursuers(v2(p)) {
                    return Err(WorldError::StartTooClose);
                }
                Pose {
                    x: p[0],
                    y: p[1],
                    heading: wrap_angle(heading),
                }
            }
            EvaderStart::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let (lo, hi) = arena.room.bounds();
                let mut found = None;
                for _ in 0..START_ATTEMPTS {
                    let p = Vec2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
                    if arena.room.clearance(p) >= scenario.params.radius && far_from_pursuers(p) {
                        let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
                        found = Some(Pose {
                            x: p.x,
                            y: p.y,
                            heading,
                        });
                        break;
                    }
                }
                found.ok_or(WorldError::NoEvaderStart)?
            }
        };
        let mut poses = [evader; N_ROBOTS];
        poses[1..].copy_from_slice(&starts);
        Ok(World {
            scenario,
            arena,
            seed,
            evader_start: evader,
            tick: 0,
            poses,
            wheels: [[0.0; 2]; N_ROBOTS],
            memories: [[0; MEMORY_BYTES]; N_ROBOTS],
            phase: Phase::Sweep,
            roles: [Role::None; N_PURSUERS],
            outcome: Outcome::Running,
            book: Bookkeeping::default(),
            hash: TrajectoryHash::new(),
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The arena.
    pub fn arena(&self) -> &Arena {
        &self.arena
    }

    /// The game seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// The evader's start [x, y, heading].
    pub fn evader_start(&self) -> [f64; 3] {
        [
            self.evader_start.x,
            self.evader_start.y,
            self.evader_start.heading,
        ]
    }

    /// The current tick k.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Game time of the current tick.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.scenario.params.dt
    }

    /// Poses at the current tick, by robot index.
    pub fn poses(&self) -> &[Pose; N_ROBOTS] {
        &self.poses
    }

    /// The outcome so far.
    pub fn outcome(&self) -> Outcome {
        self.outcome
    }

    /// Phase, distance and referee bookkeeping.
    pub fn bookkeeping(&self) -> &Bookkeeping {
        &self.book
    }

    /// The trajectory hash so far (hex).
    pub fn trajectory_hash(&self) -> String {
        self.hash.hex()
    }

    /// Observation of the current tick for `agent`.
    pub fn observe(&self, agent: AgentId) -> Observation {
        let mut obs = Observation::default();
        self.observe_into(agent, &mut obs);
        obs
    }

    /// [`World::observe`] written over `obs`, every field of it, whatever it held before: the
    /// loop fills each tick's observations in place instead of moving 1.4 kB structs around.
    pub fn observe_into(&self, agent: AgentId, obs: &mut Observation) {
        let me = agent.index();
        let params = self.scenario.params;
        let pursuer = matches!(agent, AgentId::Pursuer(_));
        obs.version = PROTOCOL_VERSION;
        obs.agent = me as u8;
        obs.game_over = u8::from(self.outcome != Outcome::Running);
        obs.variant = if pursuer {
            self.scenario.sweep.code()
        } else {
            0
        };
        obs.strategy = 0;
        obs.tick = self.tick;
        obs.time = self.time();
        obs.seed = agent_seed(self.seed, me);
        obs.params = params;
        obs.wheels = self.wheels[me];
        obs.reserved2 = [0; 7];
        obs.gate = GateKnowledge::default();
        obs.room = RoomKnowledge::default();
        obs.memory = self.memories[me];
        // Stamped by the link that sends it, if any (benchmarks); never read by the game.
        obs.sensor_bytes = 0;
        obs.sent_ns = 0;
        // Pose, robots in view, beams and the gate in view.
        sense(&self.arena, &self.poses, me, params.sensing_range, obs);
        let gate = || gate_knowledge(&self.arena, self.scenario.theta1, self.scenario.theta2);
        // The strategies the scenario names, and the full information some of them are granted:
        // only the world knows the truth, so only it can hand it out.
        match agent {
            AgentId::Pursuer(_) => {
                let strategy = self.scenario.pursuer_strategy;
                obs.gate = gate();
                obs.strategy = strategy.code();
                if strategy.omniscient() {
                    reveal_robots(&self.poses, me, obs);
                    obs.room = RoomKnowledge::of(&self.scenario.vertices);
                }
            }
            AgentId::Evader => {
                let strategy = self.scenario.evader_strategy;
                obs.strategy = strategy.code();
                if strategy.knows_gate() {
                    obs.gate = gate();
                }
            }
        }
    }

    /// Ground truth of the current tick (wheels: those applied over the last step).
    pub fn truth(&self) -> GroundTruth {
        let mut roles = [0u8; N_PURSUERS];
        for (r, role) in roles.iter_mut().zip(self.roles) {
            *r = role.code();
        }
        GroundTruth {
            version: PROTOCOL_VERSION,
            phase: self.phase.code(),
            outcome: self.outcome.code(),
            roles,
            reserved: 0,
            tick: self.tick,
            time: self.time(),
            poses: self.poses,
            wheels: self.wheels,
            distances: self.book.distances,
            room_vertices: self.scenario.vertices.len().min(MAX_TRUTH_VERTICES) as u8,
            reserved2: [0; 7],
            room: {
                let mut room = [[0.0; 2]; MAX_TRUTH_VERTICES];
                for (slot, v) in room.iter_mut().zip(&self.scenario.vertices) {
                    *slot = *v;
                }
                room
            },
            gate: self.scenario.gate,
        }
    }

    /// Check that a command is for this tick and robot; `None` means it is refused.
    fn accept<'c>(
        &mut self,
        index: usize,
        cmd: Option<&'c WheelCommand>,
    ) -> Option<&'c WheelCommand> {
        let cmd = cmd?;
        if cmd.version != PROTOCOL_VERSION || cmd.agent as usize != index || cmd.tick != self.tick {
            self.book.refused_commands += 1;
            return None;
        }
        Some(cmd)
    }

    /// Integrate robot `index` one step with the wheels, stopping at walls; also the fraction of
    /// the step's arc that was driven.
    fn move_robot(&self, index: usize, wheels: [f64; 2]) -> (Pose, f64) {
        let params = &self.scenario.params;
        let start = self.poses[index];
        let is_evader = index == 0;
        let end = integrate(start, wheels[0], wheels[1], params.axle, params.dt);
        if self.arena.allowed(position(&end), is_evader) {
            return (end, 1.0);
        }
        // Keep the part of the arc that stays clear of the walls; the heading still turns fully.
        let (mut ok, mut bad) = (0.0, 1.0);
        for _ in 0..WALL_BISECTION_STEPS {
            let mid = (ok + bad) / 2.0;
            let p = arc_point(start, wheels[0], wheels[1], params.axle, params.dt, mid);
            if self.arena.allowed(position(&p), is_evader) {
                ok = mid;
            } else {
                bad = mid;
            }
        }
        let stop = arc_point(start, wheels[0], wheels[1], params.axle, params.dt, ok);
        (
            Pose {
                heading: end.heading,
                ..stop
            },
            ok,
        )
    }

    /// Play tick k: apply `commands` (by robot index; `None` stops the robot), integrate to k+1,
    /// referee, and return the frame of tick k. After the game has ended this does nothing and
    /// returns `None`.
    pub fn step(&mut self, commands: &[Option<WheelCommand>; N_ROBOTS]) -> Option<Frame> {
        // A traced tick always has its frame.
        self.play(commands, true).flatten()
    }

    /// [`World::step`] without building the frame (nobody records it, as in a batch); the
    /// same game and trajectory hash. Returns whether a tick was played.
    pub fn advance(&mut self, commands: &[Option<WheelCommand>; N_ROBOTS]) -> bool {
        self.play(commands, false).is_some()
    }

    /// Play tick k; the frame is built only when `traced`. `None` once the game is over.
    fn play(
        &mut self,
        commands: &[Option<WheelCommand>; N_ROBOTS],
        traced: bool,
    ) -> Option<Option<Frame>> {
        if self.outcome != Outcome::Running {
            return None;
        }
        let params = self.scenario.params;
        let d = params.sensing_range;

        // Detection at tick k, from ground truth: some pursuer has the evader within D.
        if self.book.detection_tick.is_none() {
            let detector = (1..N_ROBOTS).find(|&i| distance(&self.poses[i], &self.poses[0]) <= d);
            if let Some(i) = detector {
                self.book.detection_tick = Some(self.tick);
                self.book.detector = Some(i as u8);
                self.book.sufficient_condition = Some(self.sufficient_condition(i));
            }
        }

        let mut wheels = [[0.0; 2]; N_ROBOTS];
        let mut commanded = [false; N_ROBOTS];
        let mut memories = Vec::with_capacity(if traced { N_ROBOTS } else { 0 });
        let mut reported_capture = false;
        for index in 0..N_ROBOTS {
            let accepted = self.accept(index, commands[index].as_ref());
            if let Some(cmd) = accepted {
                commanded[index] = true;
                let (left, c1) = sanitize_speed(cmd.left, params.max_speed);
                let (right, c2) = sanitize_speed(cmd.right, params.max_speed);
                if c1 || c2 {
                    self.book.clamped_commands += 1;
                }
                wheels[index] = [left, right];
                self.memories[index] = cmd.memory;
                if index > 0 {
                    self.roles[index - 1] = Role::from_code(cmd.role).unwrap_or(Role::None);
                    reported_capture |= Phase::from_code(cmd.phase) == Some(Phase::Capture);
                }
            }
            if traced {
                let used = self.memories[index]
                    .iter()
                    .rposition(|&b| b != 0)
                    .map_or(0, |p| p + 1);
                memories.push(self.memories[index][..used].to_vec());
            }
        }

        self.phase = match self.book.detection_tick {
            None => Phase::Sweep,
            Some(_) => {
                if reported_capture && self.book.capture_phase_tick.is_none() {
                    self.book.capture_phase_tick = Some(self.tick);
                }
                if self.book.capture_phase_tick.is_some() {
                    Phase::Capture
                } else {
                    Phase::Pursuit
                }
            }
        };

        let mut frame = traced.then(|| Frame {
            tick: self.tick,
            time: self.time(),
            poses: self.poses.map(|p| [p.x, p.y, p.heading]),
            wheels,
            phase: self.phase.code(),
            roles: self.roles.map(Role::code),
            commanded,
            memories,
            outcome: Outcome::Running.code(),
        });

        let mut next = self.poses;
        for (index, pose) in next.iter_mut().enumerate() {
            let (moved, fraction) = self.move_robot(index, wheels[index]);
            *pose = moved;
            let travelled = path_length(wheels[index][0], wheels[index][1], params.dt) * fraction;
            self.book.total_distances[index] += travelled;
            if self.book.detection_tick.is_some() {
                self.book.distances[index] += travelled;
            }
        }
        self.hash.add_tick(self.tick, &self.poses, &wheels);
        self.poses = next;
        self.wheels = wheels;
        self.tick += 1;

        // Referee at k+1: capture (Eq. 1), then escape, then timeout.
        let evader = self.poses[0];
        let nearest = (1..N_ROBOTS)
            .map(|i| distance(&self.poses[i], &evader))
            .fold(f64::INFINITY, f64::min);
        self.outcome = if nearest <= 2.0 * params.radius + params.capture_epsilon {
            Outcome::Captured
        } else if self.arena.escaped(position(&evader)) {
            Outcome::Escaped
        } else if self.tick >= self.scenario.max_ticks() {
            Outcome::Timeout
        } else {
            Outcome::Running
        };
        if self.outcome != Outcome::Running {
            self.book.end_tick = Some(self.tick);
            self.hash
                .add_end(self.tick, self.outcome.code(), &self.poses);
        }
        if let Some(frame) = &mut frame {
            frame.outcome = self.outcome.code();
        }
        Some(frame)
    }

    /// The world as it stood after the recorded `frames` (a restarted world resuming from its
    /// recording): a new game of `scenario` and `seed`, replayed frame by frame with the wheel
    /// speeds, memories, phases and roles each frame holds. Every frame's poses are checked
    /// against the replay, so a recording of another game is refused, naming the tick.
    pub fn resume(scenario: Scenario, seed: u64, frames: &[Frame]) -> Result<World, ResumeError> {
        let mut world = World::new(scenario, seed).map_err(ResumeError::World)?;
        for frame in frames {
            let poses = world.poses.map(|p| [p.x, p.y, p.heading]);
            if frame.tick != world.tick || poses != frame.poses {
                return Err(ResumeError::Mismatch { tick: frame.tick });
            }
            let mut commands: [Option<WheelCommand>; N_ROBOTS] = [None; N_ROBOTS];
            for (i, slot) in commands.iter_mut().enumerate() {
                if !frame.commanded[i] {
                    continue;
                }
                let mut memory = [0u8; MEMORY_BYTES];
                let recorded = frame.memories.get(i).map_or(&[][..], Vec::as_slice);
                let n = recorded.len().min(MEMORY_BYTES);
                memory[..n].copy_from_slice(&recorded[..n]);
                *slot = Some(WheelCommand {
                    version: PROTOCOL_VERSION,
                    agent: i as u8,
                    phase: frame.phase,
                    role: if i > 0 {
                        frame.roles[i - 1]
                    } else {
                        Role::None.code()
                    },
                    tick: frame.tick,
                    left: frame.wheels[i][0],
                    right: frame.wheels[i][1],
                    memory,
                    ..WheelCommand::default()
                });
            }
            if world.step(&commands).is_none() {
                return Err(ResumeError::Mismatch { tick: frame.tick });
            }
        }
        Ok(world)
    }

    /// The paper's sufficient condition at detection by pursuer `detector` (Sec. 4.1):
    /// `min_{j≠i} max(d(O',Pj), d(O'',Pj)) < min(d(O',E), d(O'',E))`.
    fn sufficient_condition(&self, detector: usize) -> bool {
        let (a, b) = self.arena.inner_gate_ends();
        let e = position(&self.poses[0]);
        let evader_reach = (a - e).norm().min((b - e).norm());
        let best_guard = (1..N_ROBOTS)
            .filter(|&j| j != detector)
            .map(|j| {
                let p = position(&self.poses[j]);
                (a - p).norm().max((b - p).norm())
            })
            .fold(f64::INFINITY, f64::min);
        best_guard < evader_reach
    }
}
