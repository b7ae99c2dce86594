//! A robot process of the user's own, in Python: `pegsim run --agent evader='python3
//! examples/python/evader.py'` plays a whole game over iceoryx2 with the `pegsim_agent`
//! package (python/pegsim-agent), deterministically, and a Python agent that sends commands for
//! the wrong tick or opens its service with the wrong message size is refused without
//! disturbing the game. The Python side runs in the project's own virtual environment
//! (scripts/python-env.sh, from PyPI's iceoryx2 0.10.0).

use std::path::PathBuf;

use pegsim_e2e::{
    assert_run_gone, assert_same_game, project_python, repo, unique_run_id, Run, GAME,
};
use pegsim_interfaces::{GroundTruth, Observation, TeamMessage, TeamState, WheelCommand};

/// The project's Python.
fn python() -> PathBuf {
    project_python()
}

fn evader_command(script: &str) -> String {
    format!(
        "evader={} {}",
        python().display(),
        repo().join(script).display()
    )
}

fn play(seed: u64, agent: &str, test: &str) -> (serde_json::Value, String) {
    let run_id = unique_run_id(test);
    let mut run = Run::launch(&run_id, &["--seed", &seed.to_string(), "--agent", agent]);
    let report = run.finish_json(GAME);
    let stderr = run.launcher().stderr();
    drop(run);
    assert_run_gone(&run_id, test);
    (report, stderr)
}

#[test]
fn the_python_mirrors_have_the_rust_sizes_and_protocol_version() {
    let out = pegsim_e2e::command(python())
        .args([
            "-c",
            "import json, pegsim_agent as p; print(json.dumps({'sizes': p.SIZES, 'version': p.PROTOCOL_VERSION}))",
        ])
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(got["version"], pegsim_interfaces::PROTOCOL_VERSION);
    for (name, size) in [
        ("Observation", std::mem::size_of::<Observation>()),
        ("WheelCommand", std::mem::size_of::<WheelCommand>()),
        ("TeamMessage", std::mem::size_of::<TeamMessage>()),
        ("TeamState", std::mem::size_of::<TeamState>()),
        ("GroundTruth", std::mem::size_of::<GroundTruth>()),
    ] {
        assert_eq!(got["sizes"][name], size, "{name}: {got}");
    }
}

/// Every field of every Python mirror sits at the offset, with the size, that docs/layouts.md
/// gives (and interfaces/tests/layouts.rs proves the page is the compiler's), so a mirror with
/// two fields swapped, or a field of the wrong width that another one makes up for, fails here
/// even when the total size still matches.
#[test]
fn the_python_mirrors_put_every_field_where_the_documented_layout_does() {
    let script = "import json, ctypes, pegsim_agent.messages as m\n\
        out = {}\n\
        for name in dir(m):\n\
        \x20   cls = getattr(m, name)\n\
        \x20   if isinstance(cls, type) and issubclass(cls, ctypes.Structure) and hasattr(cls, '_fields_'):\n\
        \x20       out[name] = [[f[0], getattr(cls, f[0]).offset, getattr(cls, f[0]).size] for f in cls._fields_] + [['**total**', 0, ctypes.sizeof(cls)]]\n\
        print(json.dumps(out))";
    let out = pegsim_e2e::command(python())
        .args(["-c", script])
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let python: std::collections::BTreeMap<String, Vec<(String, usize, usize)>> =
        serde_json::from_slice(&out.stdout).expect("one JSON object");
    let docs = std::fs::read_to_string(repo().join("docs/layouts.md")).expect("docs/layouts.md");
    let documented = documented_layouts(&docs);
    assert!(
        documented.len() >= 10,
        "docs/layouts.md should document every message: found {:?}",
        documented.keys().collect::<Vec<_>>()
    );
    for (name, fields) in &documented {
        let mirror = python
            .get(name)
            .unwrap_or_else(|| panic!("pegsim_agent.messages has no mirror of {name}"));
        let mirror: Vec<_> = mirror
            .iter()
            // `from` is a Python keyword: the mirror calls it `from_` (PEP 8's convention).
            .map(|(f, offset, size)| (f.trim_end_matches('_').to_string(), *offset, *size))
            .collect();
        assert_eq!(
            &mirror, fields,
            "{name}: the Python mirror against docs/layouts.md"
        );
    }
}

/// `message → [(field, offset, size)]` from the `<!-- layout NAME -->` tables of docs/layouts.md,
/// padding rows left out and the total kept as `("**total**", 0, size)`.
fn documented_layouts(
    docs: &str,
) -> std::collections::BTreeMap<String, Vec<(String, usize, usize)>> {
    let mut layouts = std::collections::BTreeMap::new();
    for section in docs.split("<!-- layout ").skip(1) {
        let (name, rest) = section.split_once(" -->").expect("a named layout section");
        let body = rest.split("<!-- /layout -->").next().unwrap_or_default();
        let rows = body
            .lines()
            .filter_map(|line| {
                let cells: Vec<&str> = line.split('|').map(str::trim).collect();
                let [_, field, _, offset, size, _] = cells[..] else {
                    return None;
                };
                let field = field.trim_matches('`');
                if field == "(padding)" {
                    return None;
                }
                let size = size.parse().ok()?;
                let offset = if field == "**total**" {
                    0
                } else {
                    offset.parse().ok()?
                };
                Some((field.to_string(), offset, size))
            })
            .collect();
        layouts.insert(name.to_string(), rows);
    }
    layouts
}

#[test]
fn a_python_evader_plays_a_whole_game_and_the_same_seed_gives_the_same_game() {
    let agent = evader_command("examples/python/evader.py");
    let (first, err) = play(2, &agent, "py-evader-a");
    let outcome = first["outcome"].as_str().unwrap_or("?");
    assert!(
        ["captured", "escaped", "timeout"].contains(&outcome),
        "{first}"
    );
    assert!(first["ticks"].as_u64().unwrap_or(0) > 100, "{first}");
    assert_eq!(first["refused_commands"], 0, "{first}");
    assert!(
        first["distances_m"]["evader"].as_f64().unwrap_or(0.0) > 0.5,
        "the Python evader moved in pursuit: {first}"
    );
    assert!(
        err.contains("evader: game over"),
        "the agent ended on game over: {err}"
    );
    let (second, _) = play(2, &agent, "py-evader-b");
    assert_same_game("the Python evader twice, seed 2", &second, &first);
}

#[test]
fn a_python_agent_that_sends_wrong_ticks_and_sizes_is_refused_not_crashed_on() {
    let good = play(5, &evader_command("examples/python/evader.py"), "py-good").0;
    let (bad, err) = play(5, &evader_command("tests/python/bad_evader.py"), "py-bad");
    assert!(
        err.contains("wrong-size payload refused"),
        "iceoryx2 refused the wrong-size port: {err}"
    );
    // Every bogus command (for tick k+1000, with the wheels reversed) was dropped by the world's
    // link before the referee saw it: had one been applied, the evader would have driven
    // backwards and the game would differ. (Counting them in the summary is #14's
    // `foreign_samples`.)
    assert_same_game("bad evader vs good evader, seed 5", &bad, &good);
}

/// The pid of the launcher's child that runs `script`.
fn python_child(launcher: u32, script: &str) -> Result<u32, String> {
    pegsim_e2e::children_of(launcher)
        .into_iter()
        .find(|&pid| {
            pegsim_e2e::proc_cmdline(pid)
                .is_some_and(|args| args.iter().any(|a| a.ends_with(script)))
        })
        .ok_or_else(|| format!("no child of {launcher} runs {script}"))
}

#[test]
fn a_python_evader_killed_under_pause_is_restarted_and_the_game_is_unchanged() {
    let agent = evader_command("examples/python/evader.py");
    let (fault_free, _) = play(6, &agent, "py-kill-ref");
    let run_id = unique_run_id("py-kill");
    // Paced at 10× so that the kill lands mid-game whatever the machine's speed.
    let mut run = Run::launch(
        &run_id,
        &[
            "--seed",
            "6",
            "--agent",
            &agent,
            "--restart",
            "always",
            "--backoff-ms",
            "20",
            "--realtime",
            "--speed",
            "10",
        ],
    );
    let launcher = run.launcher().pid();
    let mut truth = pegsim_e2e::TruthMonitor::open(&run_id);
    truth.wait_tick(300, GAME);
    let first = pegsim_e2e::poll_until(GAME, "the Python evader", || {
        python_child(launcher, "evader.py")
    });
    pegsim_e2e::send_signal(&[i64::from(first)], pegsim_e2e::Signal::Kill).expect("SIGKILL");
    let report = run.finish_json(GAME);
    drop(truth);
    drop(run);
    assert_same_game(
        "Python evader killed at tick ≥ 300 under pause",
        &report,
        &fault_free,
    );
    let faults = report["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 1, "one fault: {faults:?}");
    assert_eq!(faults[0]["role"], "evader", "{faults:?}");
    assert_eq!(faults[0]["pid"], first, "{faults:?}");
    assert!(faults[0]["restarted_pid"].as_u64().is_some(), "{faults:?}");
    assert_run_gone(&run_id, "after the Python evader's restart");
}

#[test]
fn a_python_pursuer_plays_beside_pegsims_own() {
    let agent = format!(
        "pursuer2={} {}",
        python().display(),
        repo().join("examples/python/pursuer.py").display()
    );
    let (report, err) = play(2, &agent, "py-pursuer");
    assert!(err.contains("pursuer2: game over"), "{err}");
    assert!(report["ticks"].as_u64().unwrap_or(0) > 100, "{report}");
    assert!(
        report["distances_m"]["pursuers"][1].as_f64().unwrap_or(0.0) > 0.5,
        "the Python pursuer (P2) drove in pursuit: {report}"
    );
    let procs = report["processes"].as_array().expect("processes");
    assert!(
        procs
            .iter()
            .any(|p| p["role"] == "pursuer2" && p["command"].as_str().is_some()),
        "{procs:?}"
    );
}

/// `pegsim bench game --agent evader=…` plays each iceoryx2 case twice, side by side: with
/// pegsim's own evader and with the Python one; the Python rows carry the user's command and the
/// evader's own compute hop, and each set of players agrees with itself across its cases.
#[test]
fn bench_game_puts_a_python_evader_in_the_loop_beside_pegsims_own() {
    let out_dir = std::env::temp_dir().join(unique_run_id("bench-python"));
    let agent = evader_command("examples/python/evader.py");
    let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim"))
        .args(["bench", "game", "--seeds", "1", "--transport", "iceoryx2"])
        .args([
            "--sensor-bytes",
            "0",
            "--wait",
            "block",
            "--json",
            "--quiet",
        ])
        .args(["--agent", &agent, "--out"])
        .arg(&out_dir)
        .output()
        .expect("pegsim bench game");
    let _ = std::fs::remove_dir_all(&out_dir);
    assert!(
        out.status.success(),
        "pegsim bench game --agent failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON report");
    let results = report["results"].as_array().expect("results");
    assert_eq!(
        results.len(),
        2,
        "pegsim's own and the Python case: {report}"
    );
    let (own, python): (Vec<_>, Vec<_>) = results
        .iter()
        .partition(|r| r["user_agents"].as_array().is_some_and(|a| a.is_empty()));
    assert_eq!((own.len(), python.len()), (1, 1), "{report}");
    assert_eq!(python[0]["user_agents"][0], agent.as_str());
    for case in [own[0], python[0]] {
        let evader = &case["compute_by_agent"]["evader"];
        let ticks = case["games"][0]["ticks"].as_u64().expect("ticks");
        assert!(ticks > 0, "{case}");
        assert!(
            evader["count"].as_u64() >= Some(ticks),
            "the evader's compute is measured every tick: {evader}"
        );
    }
    // Both players must differ: the Python evader is not pegsim's (otherwise this would not
    // show that the user's program was the one in the loop).
    assert_ne!(
        own[0]["games"][0]["trajectory_hash"], python[0]["games"][0]["trajectory_hash"],
        "the Python evader played pegsim's own game"
    );
    assert_eq!(report["hashes_agree"], true, "{report}");
}
