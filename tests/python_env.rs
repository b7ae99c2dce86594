//! The learning environment `pegsim_env` (python/pegsim-env, issue #33) in the project's
//! Python environment (scripts/python-env.sh builds its wheel): PettingZoo's API and seed
//! tests and Gymnasium's env checker pass on it; with every role pegsim's it plays the game of
//! `pegsim sim` (trajectory hash) and writes its MCAP file byte for byte; its observations are
//! the ones `pegsim_agent` decodes from shared memory; the vectorised API plays the plain
//! env's games and releases the GIL; and a policy trained in it plays, as a robot process under `pegsim run
//! --agent`, the very game it plays in the env.

use std::path::PathBuf;
use std::process::Output;

use pegsim_e2e::{project_python, repo, sim_json, sim_json_with, unique_run_id, Run, GAME};

fn checks() -> PathBuf {
    repo().join("python/pegsim-env/tests/checks.py")
}

fn ok(what: &str, out: Output) -> String {
    assert!(
        out.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `checks.py NAME ARGS...` in the project's Python; its standard output.
fn check(name: &str, args: &[&str]) -> String {
    let out = pegsim_e2e::command(project_python())
        .arg(checks())
        .arg(name)
        .args(args)
        .output()
        .expect("python");
    ok(&format!("checks.py {name}"), out)
}

fn json(text: &str) -> serde_json::Value {
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {text}"))
}

#[test]
fn pettingzoos_parallel_api_test_passes() {
    assert!(check("parallel_api", &[]).contains("parallel_api_test passed"));
}

#[test]
fn pettingzoos_seed_test_passes_and_another_seed_is_another_game() {
    assert!(check("seed", &[]).contains("parallel_seed_test passed"));
}

#[test]
fn gymnasiums_check_env_passes_on_the_single_agent_wrapper() {
    assert!(check("check_env", &[]).contains("check_env passed"));
}

/// Every role left to pegsim: the episode is `pegsim sim --seed S`'s, to the trajectory hash.
#[test]
fn with_every_role_pegsims_an_episode_is_the_game_of_pegsim_sim() {
    let seeds = ["1", "2", "3", "11"];
    let played = json(&check("hashes", &seeds));
    for seed in seeds {
        let sim = sim_json(seed.parse().expect("seed"));
        let env = &played[seed];
        assert_eq!(
            env["trajectory_hash"], sim["trajectory_hash"],
            "seed {seed}"
        );
        assert_eq!(env["ticks"], sim["ticks"], "seed {seed}");
        assert_eq!(env["outcome"], sim["outcome"], "seed {seed}");
    }
}

#[test]
fn the_envs_observation_is_the_one_pegsim_agent_decodes_from_shared_memory() {
    let found = json(&check("same_observation", &[]));
    assert!(found["compared"].as_u64() >= Some(400), "{found}");
}

#[test]
fn the_vectorised_api_plays_the_games_of_the_parallel_env() {
    let hashes = json(&check("vector", &[]));
    let distinct: std::collections::BTreeSet<_> = hashes
        .as_object()
        .expect("seed → hash")
        .values()
        .map(|h| h.to_string())
        .collect();
    assert_eq!(distinct.len(), 3, "three slots, three games: {hashes}");
}

/// The vectorised step lets go of the GIL while the games play (checks.py `gil` says how that
/// is seen without timing anything).
#[test]
fn the_vectorised_step_releases_the_gil() {
    let found = json(&check("gil", &[]));
    assert!(found["moved_on_try"].as_u64() >= Some(1), "{found}");
}

/// render() draws, and an episode's MCAP file is `pegsim sim --record x.mcap`'s, byte for byte
/// (the same exporter on the same game).
#[test]
fn render_draws_the_game_and_write_mcap_is_pegsims_exporter() {
    let dir = std::env::temp_dir().join(unique_run_id("env-mcap"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let from_env = dir.join("env.mcap");
    let from_sim = dir.join("sim.mcap");
    let summary = json(&check(
        "picture_and_mcap",
        &[from_env.to_str().expect("utf-8 path"), "4"],
    ));
    let sim = sim_json_with(4, &["--record", from_sim.to_str().expect("utf-8 path")]);
    assert_eq!(summary["trajectory_hash"], sim["trajectory_hash"]);
    let (a, b) = (
        std::fs::read(&from_env).expect("the env's MCAP"),
        std::fs::read(&from_sim).expect("pegsim sim's MCAP"),
    );
    let _ = std::fs::remove_dir_all(&dir);
    assert!(a.len() > 10_000, "a whole game's file: {} bytes", a.len());
    assert!(a == b, "the env's MCAP file differs from pegsim sim's");
}

/// A policy from the training example (a short run of it), saved to policy.npz, plays as the
/// evader process of `pegsim run --agent` exactly the game it plays in the env on that seed:
/// the same observation (decoded from shared memory by pegsim_agent), the same numbers out.
#[test]
fn a_trained_policy_plays_as_a_robot_process_the_game_it_plays_in_the_env() {
    let dir = std::env::temp_dir().join(unique_run_id("env-policy"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let policy = dir.join("policy.npz");
    let python = project_python();
    let trained = ok(
        "train_evader.py",
        pegsim_e2e::command(&python)
            .arg(repo().join("examples/python/train_evader.py"))
            .args(["--generations", "1", "--population", "4", "--games", "1"])
            .args(["--eval-games", "2", "--out"])
            .arg(&policy)
            .arg("--json")
            .output()
            .expect("python"),
    );
    let report = json(&trained);
    assert!(report["eval"]["games"].as_u64() == Some(2), "{report}");
    let seed = 5u64;
    let in_env = json(&ok(
        "play_policy",
        pegsim_e2e::command(&python)
            .arg(repo().join("examples/python/train_evader.py"))
            .args(["--play", &seed.to_string(), "--policy"])
            .arg(&policy)
            .output()
            .expect("python"),
    ));
    let agent = format!(
        "evader={} {} {}",
        python.display(),
        repo().join("examples/python/policy_evader.py").display(),
        policy.display()
    );
    let run_id = unique_run_id("env-policy-run");
    let mut run = Run::launch(&run_id, &["--seed", &seed.to_string(), "--agent", &agent]);
    let process = run.finish_json(GAME);
    let stderr = run.launcher().stderr();
    drop(run);
    let _ = std::fs::remove_dir_all(&dir);
    assert!(stderr.contains("evader: game over"), "{stderr}");
    assert_eq!(process["refused_commands"], 0, "{process}");
    assert_eq!(
        process["trajectory_hash"], in_env["trajectory_hash"],
        "the policy as a process against the policy in the env, seed {seed}:\n{process}\n{in_env}"
    );
    assert_eq!(process["ticks"], in_env["ticks"]);
    // The policy, not pegsim's evader, played: pegsim's own game on this seed is another one.
    assert_ne!(
        process["trajectory_hash"],
        sim_json(seed)["trajectory_hash"]
    );
}
