//! The in-process mode: world, evader, pursuers and coordinator in one process, connected by
//! an in-memory transport that carries exactly the messages the iceoryx2 services carry, in
//! the same lockstep order (ARCHITECTURE.md, "One tick"). This is how `pegsim sim` and the
//! batch runs play, and it gives the same game, bit for bit, as one process per robot.

use pegsim_coordinator::Coordinator;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{AgentId, Observation, Outcome, TeamMessage, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS};
use pegsim_world::recording::{Header, Recorder, RecordingError};
use pegsim_world::{Frame, World, WorldError};

use crate::summary::GameSummary;

/// Why an in-process game stopped early.
#[derive(Debug, thiserror::Error)]
pub enum GameError {
    /// The world could not be set up.
    #[error(transparent)]
    World(#[from] WorldError),
    /// The recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// The in-memory transport: the latest message on each "service" of the run.
#[derive(Debug, Clone, Default)]
pub struct InMemoryTransport {
    /// `obs/<agent>`.
    pub observations: Vec<Observation>,
    /// `cmd/<agent>`.
    pub commands: [Option<WheelCommand>; N_ROBOTS],
    /// `team/up`, one slot per pursuer.
    pub team_up: [Option<TeamMessage>; N_PURSUERS],
    /// `team/down`: the team state of the previous tick.
    pub team_down: TeamState,
}

/// Something that looks at every frame as it is played (the recorder, a test's trace).
pub trait FrameSink {
    /// Called once per tick, in order.
    fn frame(&mut self, frame: &Frame) -> Result<(), GameError>;
}

impl FrameSink for () {
    fn frame(&mut self, _: &Frame) -> Result<(), GameError> {
        Ok(())
    }
}

impl<W: std::io::Write> FrameSink for Recorder<W> {
    fn frame(&mut self, frame: &Frame) -> Result<(), GameError> {
        Ok(self.write_frame(frame)?)
    }
}

impl FrameSink for Vec<Frame> {
    fn frame(&mut self, frame: &Frame) -> Result<(), GameError> {
        self.push(frame.clone());
        Ok(())
    }
}

/// The recording header for a game.
pub fn header(scenario: &Scenario, seed: u64) -> Header {
    Header {
        format_version: pegsim_world::recording::FORMAT_VERSION,
        scenario_toml: scenario.to_toml(),
        seed,
        build: format!("pegsim {}", env!("CARGO_PKG_VERSION")),
    }
}

/// Play one lockstep tick through the pure cores; returns the frame, or `None` once over.
pub fn play_tick(world: &mut World, coordinator: &Coordinator, bus: &mut InMemoryTransport) -> Option<Frame> {
    // 1. The world publishes tick k.
    bus.observations = AgentId::ALL.iter().map(|&a| world.observe(a)).collect();
    // 2. Each agent reads its observation (pursuers also the team state of k−1) and answers.
    bus.commands[0] = Some(pegsim_evader::decide(&bus.observations[0]));
    for p in 0..N_PURSUERS {
        let (cmd, msg) = pegsim_pursuer::decide(&bus.observations[p + 1], &bus.team_down);
        bus.commands[p + 1] = Some(cmd);
        bus.team_up[p] = Some(msg);
    }
    // 3. The coordinator relays team state k (read at k+1).
    bus.team_down = coordinator.relay(world.tick(), &bus.team_up);
    // 4. The world integrates to k+1.
    world.step(&bus.commands)
}

/// Play a whole game in process, handing every frame to `sink`.
pub fn play(scenario: Scenario, seed: u64, sink: &mut dyn FrameSink) -> Result<(World, [f64; 3]), GameError> {
    let mut world = World::new(scenario, seed)?;
    let e = world.poses()[0];
    let start = [e.x, e.y, e.heading];
    let coordinator = Coordinator::new();
    let mut bus = InMemoryTransport::default();
    while world.outcome() == Outcome::Running {
        match play_tick(&mut world, &coordinator, &mut bus) {
            Some(frame) => sink.frame(&frame)?,
            None => break,
        }
    }
    Ok((world, start))
}

/// Play a game and summarise it.
pub fn simulate(scenario: Scenario, seed: u64, sink: &mut dyn FrameSink) -> Result<GameSummary, GameError> {
    let (world, start) = play(scenario, seed, sink)?;
    Ok(GameSummary::from_world(&world, start, "in-process"))
}
