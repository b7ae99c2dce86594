//! A pursuer's memory block comes back to it through the world (and, in a fault, from a
//! damaged or foreign writer): whatever it decodes to must not panic the pursuer. The review
//! found a `vertex` index ≥ 3 (there are two triangle vertices) indexing out of bounds in the
//! enclosing step; such a memory is now refused and the pursuer starts afresh.

use pegsim::inproc::{play_tick, InMemoryTransport};
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::codec::{decode_block, encode_block};
use pegsim_interfaces::scenario::Scenario;
use pegsim_interfaces::{Outcome, TeamMessage, WheelCommand, N_PURSUERS};
use pegsim_pursuer::team::{Stage, Team};
use pegsim_pursuer::{decide_into, PursuerMemory};
use pegsim_world::World;

#[test]
fn a_memory_naming_a_vertex_that_does_not_exist_is_refused_not_indexed() {
    let scenario = Scenario::resolve("paper").expect("built-in scenario");
    let mut world = World::new(scenario, 1).expect("world");
    let mut bus = InMemoryTransport::default();
    let mut damaged_calls = 0u64;
    let mut enclosing_calls = 0u64;
    while world.outcome() == Outcome::Running {
        play_tick(&mut world, &mut bus).expect("a frame each tick");
        let team = Team::decode(&bus.team_down);
        for p in 0..N_PURSUERS {
            let obs = &bus.observations[p + 1];
            let Ok(Some(mut memory)) = decode_block::<PursuerMemory>(&obs.memory) else {
                continue;
            };
            // Every stage with a broken vertex: the enclosing step is among them.
            for stage in [Stage::Intercept, Stage::Hold, Stage::Vertex, Stage::Track] {
                memory.stage = stage;
                memory.vertex = 3 + (obs.tick % 253) as u8;
                let mut damaged = *obs;
                encode_block(&memory, &mut damaged.memory).expect("memory fits its block");
                let (mut cmd, mut msg) = (WheelCommand::default(), TeamMessage::default());
                decide_into(&damaged, &team, &mut cmd, &mut msg);
                assert!(cmd.left.is_finite() && cmd.right.is_finite());
                let written: PursuerMemory = decode_block(&cmd.memory)
                    .expect("readable")
                    .expect("the pursuer writes its memory");
                assert!(written.vertex <= 2, "tick {}: {}", obs.tick, written.vertex);
                damaged_calls += 1;
            }
            enclosing_calls += u64::from(memory.view.phase != pegsim_interfaces::Phase::Sweep);
        }
    }
    assert!(damaged_calls > 1000, "{damaged_calls}");
    assert!(
        enclosing_calls > 0,
        "the game never left the sweep, so the vertex was never used"
    );
}
