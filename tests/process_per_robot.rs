//! One process per robot over iceoryx2 plays the same game as the in-process mode, and leaves
//! nothing behind: no process, no node, no service of its run.

use std::collections::BTreeSet;

use pegsim_e2e::{
    assert_run_gone, assert_same_game, processes, run_json, run_process_alive, sim_json,
    sim_json_with, unique_run_id, ROLES,
};

/// `pegsim run` and `pegsim sim` of `seed` agree, and the run cleaned up after itself.
fn run_equals_sim(seed: u64) {
    let run_id = unique_run_id(&format!("ppr-seed{seed}"));
    let sim = sim_json(seed);
    let run = run_json(seed, &run_id, &[]);
    assert_same_game(
        &format!("seed {seed}: pegsim run vs pegsim sim"),
        &run,
        &sim,
    );
    assert_eq!(
        run["transport"], "iceoryx2",
        "seed {seed}: the run's transport: {run}"
    );
    assert_eq!(run["run_id"], run_id.as_str(), "seed {seed}: run id: {run}");
    // The JSON users see has the committed example's shape: the same keys at every level.
    let example = pegsim_e2e::parse_one_json(
        include_str!("../docs/examples/run-report.json"),
        "the committed run report",
    );
    assert_eq!(
        pegsim_e2e::key_paths(&run),
        pegsim_e2e::key_paths(&example),
        "seed {seed}: pegsim run --json and docs/examples/run-report.json differ in shape"
    );

    let procs = processes(&run);
    assert_eq!(procs.len(), 6, "seed {seed}: six processes: {procs:?}");
    let roles: BTreeSet<&str> = procs.iter().map(|(r, _)| r.as_str()).collect();
    let want: BTreeSet<&str> = ROLES.iter().map(|(r, _)| *r).collect();
    assert_eq!(roles, want, "seed {seed}: the processes' roles: {procs:?}");
    let pids: BTreeSet<u32> = procs.iter().map(|(_, p)| *p).collect();
    assert_eq!(pids.len(), 6, "seed {seed}: distinct pids: {procs:?}");

    // `pegsim run` has returned: every process of the run has exited, and took its node and
    // the run's services with it.
    let alive: Vec<&(String, u32)> = procs
        .iter()
        .filter(|(_, pid)| run_process_alive(*pid, &run_id))
        .collect();
    assert!(
        alive.is_empty(),
        "seed {seed}: still running after pegsim run returned: {alive:?}"
    );
    assert_run_gone(&run_id, &format!("seed {seed}: after pegsim run returned"));
}

#[test]
fn seed_1_run_equals_sim() {
    run_equals_sim(1);
}

#[test]
fn seed_2_run_equals_sim() {
    run_equals_sim(2);
}

#[test]
fn seed_3_run_equals_sim() {
    run_equals_sim(3);
}

#[test]
fn seed_4_run_equals_sim() {
    run_equals_sim(4);
}

#[test]
fn seed_5_run_equals_sim() {
    run_equals_sim(5);
}

/// The wait strategy changes how processes wait, never the game.
#[test]
fn spin_then_block_equals_block() {
    let seed = 3;
    let block_id = unique_run_id("ppr-wait-block");
    let spin_id = unique_run_id("ppr-wait-spin");
    let block = run_json(seed, &block_id, &["--wait", "block"]);
    let spin = run_json(seed, &spin_id, &["--wait", "spin-then-block"]);
    assert_same_game("--wait spin-then-block vs --wait block", &spin, &block);
    assert_same_game("--wait block vs pegsim sim", &block, &sim_json(seed));
    assert_run_gone(&block_id, "after the --wait block run");
    assert_run_gone(&spin_id, "after the --wait spin-then-block run");
}

/// A scenario naming non-default strategies (omniscient Voronoi pursuers, whose full
/// information the world grants, against the gate-aware evader) plays the same game in both
/// modes: the strategies travel in the scenario, not in the agents' command lines.
#[test]
fn baseline_strategies_run_equals_sim() {
    let dir = std::env::temp_dir().join(unique_run_id("ppr-strategies"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("baselines.toml");
    let text = pegsim_interfaces::scenario::PAPER_TOML
        .replace(
            "start = \"random\"",
            "start = \"random\"\nstrategy = \"gate-aware\"",
        )
        .replace(
            "sweep = \"default\"",
            "sweep = \"default\"\nstrategy = \"voronoi\"",
        );
    std::fs::write(&file, text).expect("scenario file");
    let path = file.to_str().expect("utf-8 path");
    let seed = 6;
    let sim = sim_json_with(seed, &["--scenario", path]);
    let default = sim_json(seed);
    assert_ne!(
        sim["trajectory_hash"], default["trajectory_hash"],
        "the strategies must change the game: {sim}"
    );
    let run_id = unique_run_id("ppr-strategies");
    let run = run_json(seed, &run_id, &["--scenario", path]);
    assert_same_game(
        "voronoi vs gate-aware: pegsim run vs pegsim sim",
        &run,
        &sim,
    );
    assert_run_gone(&run_id, "after the strategies run");
    let _ = std::fs::remove_dir_all(&dir);
}
