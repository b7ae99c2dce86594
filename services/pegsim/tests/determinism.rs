//! Determinism guards: same scenario + seed ⇒ the same game, frame for frame and hash for hash;
//! the recording holds exactly the game that was played.

use pegsim::inproc::{header, simulate};
use pegsim_geometry::LoadScenario;
use pegsim_interfaces::scenario::{Scenario, SweepKind};
use pegsim_world::recording::{read_bytes, Recorder};
use pegsim_world::Frame;

fn frames(scenario: Scenario, seed: u64) -> (pegsim::GameSummary, Vec<Frame>) {
    let mut frames = Vec::new();
    let summary = simulate(scenario, seed, &mut frames).expect("game");
    (summary, frames)
}

#[test]
fn same_seed_same_game() {
    for sweep in [SweepKind::Default, SweepKind::Paper] {
        let mut scenario = Scenario::paper();
        scenario.sweep = sweep;
        let (a, fa) = frames(scenario.clone(), 11);
        let (b, fb) = frames(scenario, 11);
        assert_eq!(a, b);
        assert_eq!(fa, fb);
        assert!(!fa.is_empty());
    }
}

#[test]
fn different_seeds_start_the_evader_elsewhere_and_hash_differently() {
    let runs: Vec<_> = (1..=5).map(|s| frames(Scenario::paper(), s).0).collect();
    for i in 0..runs.len() {
        for j in i + 1..runs.len() {
            assert_ne!(runs[i].evader_start, runs[j].evader_start);
            assert_ne!(runs[i].trajectory_hash, runs[j].trajectory_hash);
        }
    }
}

#[test]
fn the_two_sweeps_play_different_games() {
    let mut paper = Scenario::paper();
    paper.sweep = SweepKind::Paper;
    assert_ne!(
        frames(Scenario::paper(), 3).0.trajectory_hash,
        frames(paper, 3).0.trajectory_hash
    );
}

#[test]
fn recording_holds_the_game_played() {
    let scenario = Scenario::paper();
    let mut recorder = Recorder::new(Vec::new(), &header(&scenario, 4)).expect("recorder");
    let summary = simulate(scenario.clone(), 4, &mut recorder).expect("game");
    let bytes = recorder.into_inner().expect("bytes");
    let recording = read_bytes(&bytes).expect("readable");
    let (again, played) = frames(scenario.clone(), 4);
    assert_eq!(summary, again);
    assert_eq!(recording.frames, played);
    assert_eq!(recording.header.seed, 4);
    assert!(recording.torn.is_none());
    // The header's scenario replays the same game.
    let replayed = Scenario::from_toml(&recording.header.scenario_toml).expect("scenario");
    assert_eq!(replayed, scenario);
    assert_eq!(
        frames(replayed, 4).0.trajectory_hash,
        summary.trajectory_hash
    );
}

#[test]
fn agents_are_pure_functions_of_their_inputs() {
    // Crash-only: everything an agent needs is in its observation (memory echoed) and the team
    // state, so deciding twice on the same inputs gives the same outputs, bit for bit.
    let scenario = Scenario::paper();
    let mut world = pegsim_world::World::new(scenario, 9).expect("world");
    let mut bus = pegsim::inproc::InMemoryTransport::default();
    for _ in 0..700 {
        let team = bus.team_down;
        if pegsim::inproc::play_tick(&mut world, &mut bus).is_none() {
            break;
        }
        for p in 1..=3usize {
            let obs = bus.observations[p];
            let (c1, m1) = pegsim_pursuer::decide(&obs, &team);
            let (c2, m2) = pegsim_pursuer::decide(&obs, &team);
            assert_eq!((c1, m1), (c2, m2));
            assert_eq!(Some(c1), bus.commands[p]);
        }
        assert_eq!(
            Some(pegsim_evader::decide(&bus.observations[0])),
            bus.commands[0]
        );
    }
}
