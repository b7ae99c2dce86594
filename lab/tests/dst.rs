//! The deterministic simulator's own checks, the schedules of the holds it found (each fixed
//! in the protocol, kept as regressions), and the suite's subset of its exploration: the
//! exhaustive sets (every crash point, and every pair within a tick, over start-up, a mid-game
//! tick and the last tick) and seeded random schedules of one or two crashes.

use std::path::PathBuf;

use pegsim_geometry::scenario::LoadScenario;
use pegsim_interfaces::scenario::Scenario;
use pegsim_lab::dst::{explore, Exploration, Explorer, Schedule, Sim, SimSettings, Verdict};
use pegsim_protocol::{LossPolicy, MS};

fn paper() -> Scenario {
    Scenario::paper()
}

fn schedule_file(name: &str) -> Schedule {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/dst")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("the schedule file");
    serde_json::from_str(&text).expect("a schedule")
}

/// With no crash, the simulated run of six machines is the in-process game, tick for tick, to
/// its end.
#[test]
fn without_faults_the_simulated_run_is_the_in_process_game() {
    let settings = SimSettings {
        scenario: paper(),
        deadline: 500 * MS,
        idle: 100_000 * MS,
        window: 3,
    };
    let mut sim = Sim::new(&settings, 3, LossPolicy::Pause);
    assert_eq!(sim.play_until(u64::MAX, 20_000 * MS), None);
    assert!(sim.game_ended());
    assert_eq!(sim.misses, 0);
    let sim_hash = sim.recorded_hash().expect("the world is up");
    let game = pegsim_lab::inproc::simulate(paper(), 3, &mut ()).expect("plays");
    assert_eq!(sim_hash, game.trajectory_hash);
    assert_eq!(sim.recording().len() as u64, game.ticks);
}

/// A crash is a crash: a schedule that kills a role at an action it does reports it as
/// happened, and a hold is seen as one (the relay never restarted holds the game).
#[test]
fn a_crash_happens_where_it_is_planned_and_a_role_never_back_holds_the_game() {
    let explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    let mut schedule = schedule_file("pursuer-and-coordinator-in-one-tick.json");
    let (verdict, crashed) = explorer.play(&schedule);
    assert!(verdict.ok(), "{verdict:?}");
    assert_eq!(crashed, 2);
    // A coordinator that is not back for a minute of virtual time: the run stands still.
    schedule.crashes[0].restart_after_us = 60_000_000;
    let (verdict, _) = explorer.play(&schedule);
    assert!(matches!(verdict, Verdict::Hold { .. }), "{verdict:?}");
}

/// The schedules of the holds the simulator found, each fixed in the protocol once
/// (docs/protocol.md, "What the simulator found"): every one now plays the fault-free game.
#[test]
fn the_holds_found_are_fixed() {
    let explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    for name in [
        "coordinator-locked-onto-k-plus-1.json",
        "pursuer-decided-on-no-state.json",
        "pursuer-and-coordinator-in-one-tick.json",
        "coordinator-restarted-at-tick-0.json",
    ] {
        let schedule = schedule_file(name);
        let (verdict, crashed) = explorer.play(&schedule);
        assert!(verdict.ok(), "{name}: {verdict:?}");
        assert_eq!(crashed, schedule.crashes.len() as u64, "{name}");
    }
}

/// The one class still open (docs/protocol.md): the world, the coordinator and a pursuer
/// killed within one tick lose the world's copies of the pursuer's messages (not recorded).
/// This asserts that it still holds, so that the day it is fixed the file moves to the list
/// above instead of being forgotten.
#[test]
fn the_open_class_still_holds() {
    let explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    let schedule = schedule_file("open-world-coordinator-and-pursuer-in-one-tick.json");
    let (verdict, _) = explorer.play(&schedule);
    assert!(matches!(verdict, Verdict::Hold { .. }), "{verdict:?}");
}

#[test]
fn the_exhaustive_sets_and_random_schedules_hold_the_fault_free_game_under_pause() {
    let report = explore(&Exploration {
        scenario: paper(),
        game_seed: 3,
        policy: LossPolicy::Pause,
        schedules: 2_000,
        seed: 7,
        exhaustive: true,
        deadline_ms: 500,
        max_crashes: 2,
    });
    println!("{}", serde_json::to_string(&report).unwrap_or_default());
    assert!(report.exhaustive.single > 100 && report.exhaustive.pairs > 500);
    assert!(report.crash_points > 2_000);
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
fn under_stall_every_schedule_plays_on() {
    let report = explore(&Exploration {
        scenario: paper(),
        game_seed: 3,
        policy: LossPolicy::Stall,
        schedules: 300,
        seed: 9,
        exhaustive: false,
        deadline_ms: 500,
        max_crashes: 3,
    });
    assert!(report.crash_points > 300);
    assert_eq!(report.holds + report.diverged, 0, "{:#?}", report.failures);
}

/// The second open class (docs/protocol.md): a pursuer's command of k reached the world while
/// its team message to the world was lost with it, and the coordinator died before relaying k.
#[test]
fn the_command_without_its_message_still_holds() {
    let explorer = Explorer::new(paper(), 3, LossPolicy::Pause, 500);
    let schedule = schedule_file("open-pursuer-command-without-its-message.json");
    let (verdict, _) = explorer.play(&schedule);
    assert!(matches!(verdict, Verdict::Hold { .. }), "{verdict:?}");
}
