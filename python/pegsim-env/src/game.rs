//! One in-process game that a learner can step: pegsim's world, with each role played either
//! by pegsim's own strategy or by the caller's wheel commands.
//!
//! The tick is the one of `lab/src/inproc.rs` (`InMemoryTransport::collect` under
//! `pegsim_world::service`'s loop), written here over the cores' public APIs so that a game with
//! every role left to pegsim is `pegsim sim`'s, to the trajectory hash:
//!
//! 1. every agent's observation of tick k (`World::observe_into`, robot-index order);
//! 2. the evader decides on observation k; each pursuer on observation k and the team state of
//!    k−1 (`Team::decode` of what the coordinator relayed last tick);
//! 3. the coordinator relays team state k from the pursuers' messages of k;
//! 4. the world integrates to k+1 with the commands of k.
//!
//! A role the caller plays answers step 2 with its wheel speeds instead, in a command built as
//! `pegsim_agent` builds one (`python/pegsim-agent`: version, robot index, tick, phase and
//! role 0, the memory block echoed); a pursuer also sends the team message `pegsim_agent`
//! sends (its pose, an empty payload), so pegsim's pursuers see it as they see a Python
//! pursuer process.

use pegsim_coordinator::Coordinator;
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, ScenarioError};
use pegsim_interfaces::{
    AgentId, Observation, Outcome, TeamMessage, TeamState, WheelCommand, N_PURSUERS, N_ROBOTS,
    PROTOCOL_VERSION,
};
use pegsim_pursuer::team::Team;
use pegsim_world::recording::{Header, Recording, FORMAT_VERSION};
use pegsim_world::{Frame, World, WorldError};

/// Why a game could not be made.
#[derive(Debug, thiserror::Error)]
pub enum GameError {
    /// The scenario does not read or validate.
    #[error("scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// The world could not be set up for this scenario and seed.
    #[error(transparent)]
    World(#[from] WorldError),
}

/// `paper` (built in), TOML text (anything with a `[` in it), or a path to a TOML file.
pub fn load_scenario(spec: &str) -> Result<Scenario, ScenarioError> {
    if spec.contains('[') {
        Scenario::from_toml(spec)
    } else {
        Scenario::resolve(spec)
    }
}

/// Who plays each robot (by robot index): `true` where the caller gives the wheel commands.
pub type Controlled = [bool; N_ROBOTS];

/// One game, stepped a tick at a time.
#[derive(Debug, Clone)]
pub struct Game {
    world: World,
    controlled: Controlled,
    /// Every agent's observation of the current tick (refreshed after each step, so that the
    /// caller and pegsim's deciders read the same one).
    observations: [Observation; N_ROBOTS],
    commands: [Option<WheelCommand>; N_ROBOTS],
    team_up: [Option<TeamMessage>; N_PURSUERS],
    /// The team state of the previous tick while the agents decide.
    team_down: TeamState,
    coordinator: Coordinator,
    /// Every frame played, when the game is recorded (for MCAP); `None` otherwise.
    frames: Option<Vec<Frame>>,
}

impl Game {
    /// A new game of `scenario` and `seed` at tick 0; `record` keeps every frame.
    pub fn new(
        scenario: Scenario,
        seed: u64,
        controlled: Controlled,
        record: bool,
    ) -> Result<Game, GameError> {
        let world = World::new(scenario, seed)?;
        let mut game = Game {
            world,
            controlled,
            observations: [Observation::default(); N_ROBOTS],
            commands: [None; N_ROBOTS],
            team_up: [None; N_PURSUERS],
            team_down: TeamState::default(),
            coordinator: Coordinator::default(),
            frames: record.then(Vec::new),
        };
        game.observe();
        Ok(game)
    }

    fn observe(&mut self) {
        for (agent, obs) in AgentId::ALL.into_iter().zip(&mut self.observations) {
            self.world.observe_into(agent, obs);
        }
    }

    /// The world (its truth, outcome, bookkeeping and trajectory hash).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Who the caller plays.
    pub fn controlled(&self) -> Controlled {
        self.controlled
    }

    /// The observation of the current tick of robot `index`.
    pub fn observation(&self, index: usize) -> &Observation {
        &self.observations[index]
    }

    /// Whether the game has ended.
    pub fn over(&self) -> bool {
        self.world.outcome() != Outcome::Running
    }

    /// Play the current tick: `wheels[i]` = [left, right] (m/s) for each robot the caller
    /// plays (ignored for pegsim's). Returns whether a tick was played (`false` once over).
    pub fn step(&mut self, wheels: &[[f64; 2]; N_ROBOTS]) -> bool {
        if self.over() {
            return false;
        }
        let tick = self.world.tick();
        let [evader, pursuers @ ..] = &mut self.commands;
        let cmd = evader.get_or_insert_default();
        if self.controlled[0] {
            external_command(&self.observations[0], wheels[0], cmd);
        } else {
            pegsim_evader::decide_into(&self.observations[0], cmd);
        }
        let team = Team::decode(&self.team_down);
        for (p, (cmd, msg)) in pursuers.iter_mut().zip(&mut self.team_up).enumerate() {
            let (obs, cmd, msg) = (
                &self.observations[p + 1],
                cmd.get_or_insert_default(),
                msg.get_or_insert_default(),
            );
            if self.controlled[p + 1] {
                external_command(obs, wheels[p + 1], cmd);
                external_team_message(obs, msg);
            } else {
                pegsim_pursuer::decide_into(obs, &team, cmd, msg);
            }
        }
        // Team state k, read by the pursuers at k+1.
        self.team_down = self.coordinator.relay(tick, &self.team_up);
        let played = match &mut self.frames {
            Some(frames) => match self.world.step(&self.commands) {
                Some(frame) => {
                    frames.push(frame);
                    true
                }
                None => false,
            },
            None => self.world.advance(&self.commands),
        };
        self.observe();
        played
    }

    /// Play with pegsim's strategies in every role until the game ends (what the caller's
    /// roles do meanwhile: stand still).
    pub fn play_out(&mut self) {
        while self.step(&[[0.0; 2]; N_ROBOTS]) {}
    }

    /// The recording of the game so far (header and frames), when it is recorded.
    pub fn recording(&self) -> Option<Recording> {
        let frames = self.frames.as_ref()?;
        Some(Recording {
            header: Header {
                format_version: FORMAT_VERSION,
                scenario_toml: self.world.scenario().to_toml(),
                seed: self.world.seed(),
                // `pegsim sim`'s header: the same game, so the same recording and MCAP file.
                build: format!("pegsim {}", env!("CARGO_PKG_VERSION")),
            },
            frames: frames.clone(),
            torn: None,
        })
    }
}

/// The caller's command of the observation's tick, as `pegsim_agent` builds it.
fn external_command(obs: &Observation, wheels: [f64; 2], cmd: &mut WheelCommand) {
    *cmd = WheelCommand {
        version: PROTOCOL_VERSION,
        agent: obs.agent,
        phase: 0,
        role: 0,
        tick: obs.tick,
        left: wheels[0],
        right: wheels[1],
        memory: obs.memory,
        ..WheelCommand::default()
    };
}

/// The team message `pegsim_agent` sends for a pursuer of the caller's: its pose, no payload.
fn external_team_message(obs: &Observation, msg: &mut TeamMessage) {
    *msg = TeamMessage {
        version: PROTOCOL_VERSION,
        from: obs.agent,
        tick: obs.tick,
        pose: obs.pose,
        ..TeamMessage::default()
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every role pegsim's: the trajectory hash of lab's in-process `simulate` (what `pegsim
    /// sim` prints), over seeds whose games end each way the paper scenario's do.
    #[test]
    fn pegsim_in_every_role_plays_the_game_of_pegsim_sim() {
        for seed in 1..=6 {
            let scenario = load_scenario("paper").expect("paper");
            let summary = pegsim_lab::simulate(scenario.clone(), seed, &mut ()).expect("sim");
            let mut game = Game::new(scenario, seed, [false; N_ROBOTS], false).expect("game");
            game.play_out();
            assert_eq!(
                game.world().trajectory_hash(),
                summary.trajectory_hash,
                "seed {seed}"
            );
            assert_eq!(game.world().tick(), summary.ticks, "seed {seed}");
        }
    }

    /// A recorded game keeps one frame per tick and the same trajectory as an unrecorded one.
    #[test]
    fn a_recorded_game_has_every_frame_and_the_same_hash() {
        let scenario = load_scenario("paper").expect("paper");
        let mut plain =
            Game::new(scenario.clone(), 3, [true, false, false, false], false).expect("game");
        let mut recorded = Game::new(scenario, 3, [true, false, false, false], true).expect("game");
        let mut ticks = 0;
        while plain.step(&[[0.3, 0.5]; N_ROBOTS]) {
            assert!(recorded.step(&[[0.3, 0.5]; N_ROBOTS]));
            ticks += 1;
        }
        assert!(!recorded.step(&[[0.3, 0.5]; N_ROBOTS]), "both end together");
        assert_eq!(
            plain.world().trajectory_hash(),
            recorded.world().trajectory_hash()
        );
        let rec = recorded.recording().expect("recorded");
        assert_eq!(rec.frames.len(), ticks);
        assert!(plain.recording().is_none());
    }

    /// The caller's wheel speeds are the ones the world applies to its robot.
    #[test]
    fn the_callers_wheels_drive_its_robot() {
        let scenario = load_scenario("paper").expect("paper");
        let mut game = Game::new(scenario, 1, [true, false, false, false], true).expect("game");
        assert!(game.step(&[[0.2, -0.1], [9.0; 2], [9.0; 2], [9.0; 2]]));
        let frame = &game.recording().expect("recorded").frames[0];
        assert_eq!(frame.wheels[0], [0.2, -0.1]);
        assert_eq!(game.observation(0).wheels, [0.2, -0.1]);
        // pegsim's pursuers played their own: the 9 m/s given for them would have been clamped.
        assert_eq!(game.world().bookkeeping().clamped_commands, 0);
        assert_eq!(game.world().bookkeeping().refused_commands, 0);
    }
}
