//! The deterministic simulator's own checks, and the suite's subset of its exploration: the
//! exhaustive sets (every crash point and every pair within a tick) and random schedules.

use pegsim_geometry::scenario::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use pegsim_lab::dst::{explore, Exploration, Explorer, Schedule, Sim, SimSettings};
use pegsim_protocol::{LossPolicy, MS};

fn paper() -> Scenario {
    Scenario::paper()
}

/// With no crash, the simulated run of six machines is the in-process game, tick for tick, to
/// its end.
#[test]
fn without_faults_the_simulated_run_is_the_in_process_game() {
    let explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    let schedule = Schedule {
        game_seed: 3,
        start_tick: 0,
        seed: 1,
        policy: LossPolicy::Pause,
        crashes: Vec::new(),
    };
    let (verdict, crashed) = explorer.play(&schedule);
    assert!(verdict.ok(), "{verdict:?}");
    assert_eq!(crashed, 0);
    let settings = SimSettings {
        scenario: paper(),
        deadline: 500 * MS,
        idle: 100_000 * MS,
        window: 3,
    };
    let mut sim = Sim::new(&settings, 3, LossPolicy::Pause);
    assert_eq!(sim.play_until(u64::MAX, 20_000 * MS), None);
    assert!(sim.game_ended());
    let sim_hash = sim.recorded_hash().expect("the world is up");
    let game = pegsim_lab::inproc::simulate(paper(), 3, &mut ()).expect("plays");
    assert_eq!(sim_hash, game.trajectory_hash);
}

#[test]
fn the_exhaustive_sets_and_random_schedules_hold_the_fault_free_game_under_pause() {
    let report = explore(&Exploration {
        scenario: paper(),
        game_seed: 3,
        policy: LossPolicy::Pause,
        schedules: 300,
        seed: 7,
        exhaustive: true,
        deadline_ms: 500,
    });
    println!(
        "{}",
        serde_json::to_string_pretty(&report).unwrap_or_default()
    );
    assert!(report.exhaustive.single > 0 && report.exhaustive.pairs > 0);
    assert!(report.crash_points > 0);
    assert_eq!(
        report.holds + report.exhaustive.holds,
        0,
        "{:#?}",
        report.failures
    );
    assert_eq!(
        report.diverged + report.exhaustive.diverged,
        0,
        "{:#?}",
        report.failures
    );
}

#[test]
fn trace_one() {
    let mut explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    explorer.trace = true;
    let schedule: Schedule =
        serde_json::from_str(&std::env::var("DST_SCHEDULE").unwrap_or_default()).expect("schedule");
    let v = explorer.play(&schedule);
    println!("{v:?}");
}
