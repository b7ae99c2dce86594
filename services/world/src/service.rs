//! The world's lockstep loop, written once for every transport.
//!
//! Each tick k: publish the observations and ground truth of k ([`WorldLink::publish`]), wait
//! for every agent's command of k and the coordinator's word ([`WorldLink::collect`]), step the
//! world to k+1 and hand the frame of k to the sink (the recording). The in-process mode and
//! the process-per-robot mode both run this loop; only the link differs, which is why they give
//! the same game.

use pegsim_interfaces::{AgentId, Observation, Outcome, WheelCommand, N_ROBOTS};

use crate::recording::{Recorder, RecordingError};
use crate::world::{Frame, World};

/// What the world's loop needs from a transport.
pub trait WorldLink {
    /// The transport's error.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Publish tick k: each agent's observation (by robot index) and the ground truth; wake
    /// the agents.
    fn publish(
        &mut self,
        observations: &[Observation; N_ROBOTS],
        truth: &pegsim_interfaces::GroundTruth,
    ) -> Result<(), Self::Error>;

    /// The commands of tick `tick` (by robot index; `None` for an agent that sent none in
    /// time), once the coordinator has relayed the team state of `tick`.
    fn collect(&mut self, tick: u64) -> Result<[Option<WheelCommand>; N_ROBOTS], Self::Error>;
}

/// Something that takes every frame as it is played (the recorder, a test's trace).
pub trait FrameSink {
    /// Called once per tick, in order.
    fn frame(&mut self, frame: &Frame) -> Result<(), RecordingError>;

    /// Whether this sink looks at frames at all; one that does not (a batch's games) is
    /// spared building them: [`run`] then steps with [`World::advance`].
    fn wants_frames(&self) -> bool {
        true
    }
}

impl FrameSink for () {
    fn frame(&mut self, _: &Frame) -> Result<(), RecordingError> {
        Ok(())
    }

    fn wants_frames(&self) -> bool {
        false
    }
}

impl<W: std::io::Write> FrameSink for Recorder<W> {
    /// Each frame goes to the operating system before the next tick is published: a world
    /// killed at any moment leaves every tick its agents have seen answered on disk (but the
    /// last), so a restarted world resumes no further back than they are.
    fn frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        self.write_frame(frame)?;
        self.flush()
    }
}

impl FrameSink for Vec<Frame> {
    fn frame(&mut self, frame: &Frame) -> Result<(), RecordingError> {
        self.push(frame.clone());
        Ok(())
    }
}

/// Why the loop stopped before the game ended.
#[derive(Debug, thiserror::Error)]
pub enum LoopError<E: std::error::Error + 'static> {
    /// The transport failed.
    #[error("transport: {0}")]
    Link(#[source] E),
    /// The recording failed.
    #[error(transparent)]
    Recording(#[from] RecordingError),
}

/// Every agent's observation of the current tick.
pub fn observations(world: &World) -> [Observation; N_ROBOTS] {
    let mut out = [Observation::default(); N_ROBOTS];
    observe_all(world, &mut out);
    out
}

/// Every agent's observation of the current tick, written over `out` (by robot index).
pub fn observe_all(world: &World, out: &mut [Observation; N_ROBOTS]) {
    for (agent, obs) in AgentId::ALL.into_iter().zip(out) {
        world.observe_into(agent, obs);
    }
}

/// Publish the current tick (its observations built in `buffer`) and collect its commands.
/// The buffer outlives the tick so that 5.6 kB of observations are neither zeroed nor moved
/// each tick.
fn exchange<L: WorldLink>(
    world: &World,
    link: &mut L,
    buffer: &mut [Observation; N_ROBOTS],
) -> Result<[Option<WheelCommand>; N_ROBOTS], LoopError<L::Error>> {
    observe_all(world, buffer);
    link.publish(buffer, &world.truth())
        .map_err(LoopError::Link)?;
    link.collect(world.tick()).map_err(LoopError::Link)
}

/// Play one tick; `Ok(None)` once the game is over.
pub fn tick<L: WorldLink>(
    world: &mut World,
    link: &mut L,
    sink: &mut dyn FrameSink,
) -> Result<Option<Frame>, LoopError<L::Error>> {
    if world.outcome() != Outcome::Running {
        return Ok(None);
    }
    let commands = exchange(world, link, &mut [Observation::default(); N_ROBOTS])?;
    let frame = world.step(&commands);
    if let Some(f) = &frame {
        sink.frame(f)?;
    }
    Ok(frame)
}

/// Play until the game ends, then publish the final tick (observations flagged `game_over`),
/// so every agent learns that it is over.
pub fn run<L: WorldLink>(
    world: &mut World,
    link: &mut L,
    sink: &mut dyn FrameSink,
) -> Result<(), LoopError<L::Error>> {
    if sink.wants_frames() {
        while tick(world, link, sink)?.is_some() {}
    } else {
        let mut buffer = [Observation::default(); N_ROBOTS];
        while world.outcome() == Outcome::Running {
            let commands = exchange(world, link, &mut buffer)?;
            world.advance(&commands);
        }
    }
    link.publish(&observations(world), &world.truth())
        .map_err(LoopError::Link)?;
    Ok(())
}
