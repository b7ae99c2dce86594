//! The in-process mode: world, evader, pursuers and coordinator in one process, connected by
//! an in-memory transport that carries exactly the messages the iceoryx2 services carry, in
//! the same lockstep order (ARCHITECTURE.md, "One tick"). The world runs the same loop as the
//! world process (`pegsim_world::service`); only the link differs. This is how `pegsim sim`
//! and batches play, and it gives the same game, bit for bit, as one process per robot.

use std::convert::Infallible;

use pegsim_coordinator::Coordinator;
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{
    GroundTruth, Observation, TeamMessage, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS,
};
use pegsim_pursuer::decide_into;
use pegsim_pursuer::team::Team;
use pegsim_world::recording::{Header, RecordingError};
use pegsim_world::service::{self, FrameSink, LoopError, WorldLink};
use pegsim_world::{Frame, GameSummary, World, WorldError};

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

impl From<LoopError<Infallible>> for GameError {
    fn from(e: LoopError<Infallible>) -> Self {
        match e {
            LoopError::Recording(r) => GameError::Recording(r),
            LoopError::Link(never) => match never {},
        }
    }
}

/// The in-memory transport: the latest message on each "service" of the run, and the agents'
/// and coordinator's cores that answer them.
#[derive(Debug, Clone, Default)]
pub struct InMemoryTransport {
    /// `obs/<agent>`: what the world published this tick.
    pub observations: [Observation; N_ROBOTS],
    /// `cmd/<agent>`.
    pub commands: [Option<WheelCommand>; N_ROBOTS],
    /// `team/up`, one slot per pursuer.
    pub team_up: [Option<TeamMessage>; N_PURSUERS],
    /// `team/down`: the latest team state (of the previous tick while agents decide).
    pub team_down: TeamState,
    /// `truth`.
    pub truth: GroundTruth,
    /// The coordinator's core.
    pub coordinator: Coordinator,
    /// Play this adversary evader instead of the one the observation names (the adversary
    /// search's candidates, which have no strategy code); `None` in every ordinary game.
    pub evader_params: Option<pegsim_evader::adversary::Params>,
}

impl WorldLink for InMemoryTransport {
    type Error = Infallible;

    fn publish(
        &mut self,
        observations: &[Observation; N_ROBOTS],
        truth: &GroundTruth,
    ) -> Result<(), Infallible> {
        self.observations = *observations;
        self.truth = *truth;
        Ok(())
    }

    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], Infallible> {
        // Agents read observation k (pursuers also team state k−1) and answer.
        // Commands and messages are written in place (1 kB and 0.8 kB structs, every tick).
        let [evader, pursuers @ ..] = &mut self.commands;
        match &self.evader_params {
            None => {
                pegsim_evader::decide_into(&self.observations[0], evader.get_or_insert_default())
            }
            Some(params) => pegsim_evader::decide_adversary_into(
                &self.observations[0],
                params,
                evader.get_or_insert_default(),
            ),
        }
        let team = Team::decode(&self.team_down);
        for (p, (cmd, msg)) in pursuers.iter_mut().zip(&mut self.team_up).enumerate() {
            decide_into(
                &self.observations[p + 1],
                &team,
                cmd.get_or_insert_default(),
                msg.get_or_insert_default(),
            );
        }
        // The coordinator relays team state k, read at k+1.
        self.team_down = self.coordinator.relay(tick, &self.team_up);
        Ok(self.commands)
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

/// Play one lockstep tick; returns the frame, or `None` once over.
pub fn play_tick(world: &mut World, bus: &mut InMemoryTransport) -> Option<Frame> {
    match service::tick(world, bus, &mut ()) {
        Ok(frame) => frame,
        Err(LoopError::Recording(_)) => None,
        Err(LoopError::Link(never)) => match never {},
    }
}

/// Play a whole game in process, handing every frame to `sink`.
pub fn play(scenario: Scenario, seed: u64, sink: &mut dyn FrameSink) -> Result<World, GameError> {
    let mut world = World::new(scenario, seed)?;
    let mut bus = InMemoryTransport::default();
    service::run(&mut world, &mut bus, sink)?;
    Ok(world)
}

/// Play a game with a candidate adversary evader (its parameters, not a named strategy) and
/// summarise it. The scenario should name an adversary strategy, so that the world grants the
/// evader the gate's position as it does for the named ones.
pub fn simulate_adversary(
    scenario: Scenario,
    seed: u64,
    params: pegsim_evader::adversary::Params,
) -> Result<GameSummary, GameError> {
    let mut world = World::new(scenario, seed)?;
    let mut bus = InMemoryTransport {
        evader_params: Some(params),
        ..InMemoryTransport::default()
    };
    service::run(&mut world, &mut bus, &mut ())?;
    Ok(GameSummary::from_world(&world, "in-process"))
}

/// Play a game and summarise it.
pub fn simulate(
    scenario: Scenario,
    seed: u64,
    sink: &mut dyn FrameSink,
) -> Result<GameSummary, GameError> {
    let world = play(scenario, seed, sink)?;
    Ok(GameSummary::from_world(&world, "in-process"))
}
