//! `pegsim run --agent ROLE=COMMAND`: a role played by the user's own program. The launcher
//! starts the command with the role's flags and the PEGSIM_* variables, lists it in
//! `processes`, and a command that dies before the game ends fails the run with an error that
//! names the role and the command. (Here the "user's program" is pegsim's own evader behind a
//! shell wrapper: the game must be the one `pegsim sim` plays.)

use pegsim_e2e::{assert_run_gone, assert_same_game, bin, sim_json, unique_run_id, Run, GAME};

/// A temporary directory removed on drop.
struct TempDir(std::path::PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("pegsim-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_user_command_plays_the_evader_and_the_game_is_the_same() {
    let dir = TempDir::new("user-agent");
    let env_file = dir.0.join("env.txt");
    let evader = bin("pegsim-evader");
    // The wrapper writes what it was given, then becomes the evader with the role's flags.
    let command = format!(
        "sh -c 'env | grep ^PEGSIM_ | sort > {}; echo \"$@\" > {}; exec {} \"$@\"' wrapper",
        env_file.display(),
        dir.0.join("args.txt").display(),
        evader.display()
    );
    let run_id = unique_run_id("user-agent-evader");
    let agent = format!("evader={command}");
    let run = Run::launch(&run_id, &["--seed", "4", "--agent", &agent]).finish_json(GAME);
    assert_same_game("--agent evader=<pegsim-evader>", &run, &sim_json(4));

    let procs = run["processes"].as_array().expect("processes");
    let listed = procs
        .iter()
        .find(|p| p["role"] == "evader")
        .expect("the evader is listed");
    assert_eq!(listed["command"], command.as_str(), "{listed}");
    assert!(
        procs
            .iter()
            .filter(|p| p["role"] != "evader")
            .all(|p| p.get("command").is_none()),
        "only the user's role has a command: {procs:?}"
    );

    let env = std::fs::read_to_string(&env_file).expect("the wrapper ran");
    for want in [
        format!("PEGSIM_RUN_ID={run_id}"),
        "PEGSIM_ROLE=evader".to_string(),
        "PEGSIM_NODE_ROLE=evader".to_string(),
        "PEGSIM_DEADLINE_MS=5000".to_string(),
        format!(
            "PEGSIM_PROTOCOL_VERSION={}",
            pegsim_interfaces::PROTOCOL_VERSION
        ),
    ] {
        assert!(env.lines().any(|l| l == want), "{want} not in:\n{env}");
    }
    let args = std::fs::read_to_string(dir.0.join("args.txt")).expect("args");
    assert!(
        args.contains(&format!("--run-id {run_id}")),
        "the role's flags follow the command: {args}"
    );
    // A user's program is woken through iceoryx2's events, and so is the whole run.
    assert!(args.contains("--wake event"), "{args}");
    assert_eq!(run["wake"], "event", "the run's wake kind");
    assert_run_gone(&run_id, "after a run with a user agent");
}

#[test]
fn a_user_command_that_exits_at_once_fails_the_run_naming_role_and_command() {
    let run_id = unique_run_id("user-agent-exits");
    let mut run = Run::launch(&run_id, &["--agent", "pursuer2=sh -c 'exit 7' x"]);
    let status = run
        .launcher()
        .wait_exit(GAME)
        .expect("the launcher gives up on its own");
    assert_eq!(status.code(), Some(1), "{}", run.launcher().stderr());
    let err = run.launcher().stderr();
    assert!(
        err.contains("pursuer2, played by your command `sh -c 'exit 7' x`")
            && err.contains("exited with code 7"),
        "{err}"
    );
    assert_run_gone(&run_id, "after a user agent that exited at once");
}

#[test]
fn agent_flags_that_cannot_work_are_usage_errors() {
    for (flag, want) in [
        ("world=foo", "cannot replace the world"),
        ("evader", "must be ROLE=COMMAND"),
        ("pilot=foo", "unknown process role \"pilot\""),
        ("evader=  ", "the command is empty"),
    ] {
        let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim"))
            .args(["run", "--agent", flag])
            .output()
            .expect("pegsim");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--agent {flag}: {err}");
        assert!(err.contains(want), "--agent {flag}: {err}");
    }
    let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim"))
        .args(["run", "--agent", "evader=a", "--agent", "evader=b"])
        .output()
        .expect("pegsim");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("given twice"));
    let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim"))
        .args(["run", "--agent", "evader=a", "--wake", "bell"])
        .output()
        .expect("pegsim");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--wake bell cannot be used with --agent"),
        "{err}"
    );
}
