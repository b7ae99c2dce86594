//! The strategies added for issue #13 — an adversary evader (parameters compiled in from
//! `services/evader/adversaries/`) and the speed-matched reading of the paper's pursuit —
//! play the same game with one process per robot over iceoryx2 as in process: the strategy
//! codes travel in the observation, not in the agents' command lines.

use pegsim_e2e::{
    assert_run_gone, assert_same_game, run_json, sim_json, sim_json_with, unique_run_id,
};

#[test]
fn adversary_evader_and_matched_pursuers_run_equals_sim() {
    let dir = std::env::temp_dir().join(unique_run_id("ppr-adversary"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("adversary.toml");
    let text = pegsim_interfaces::scenario::PAPER_TOML
        .replace(
            "start = \"random\"",
            "start = \"random\"\nstrategy = \"adversary-improved\"",
        )
        .replace(
            "sweep = \"default\"",
            "sweep = \"default\"\nstrategy = \"paper-matched\"",
        );
    assert_ne!(
        text,
        pegsim_interfaces::scenario::PAPER_TOML,
        "the strategies were set"
    );
    std::fs::write(&file, text).expect("scenario file");
    let path = file.to_str().expect("utf-8 path");
    let seed = 4;
    let sim = sim_json_with(seed, &["--scenario", path]);
    let default = sim_json(seed);
    assert_ne!(
        sim["trajectory_hash"], default["trajectory_hash"],
        "the strategies must change the game: {sim}"
    );
    let run_id = unique_run_id("ppr-adversary");
    let run = run_json(seed, &run_id, &["--scenario", path]);
    assert_same_game(
        "paper-matched vs adversary-improved: pegsim run vs pegsim sim",
        &run,
        &sim,
    );
    assert_run_gone(&run_id, "after the adversary run");
    let _ = std::fs::remove_dir_all(&dir);
}
