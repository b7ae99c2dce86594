//! Ground truth read from Python over Zenoh: a Python `zenoh` session (PyPI's eclipse-zenoh
//! 1.10.2, in the project's virtual environment from scripts/python-env.sh) subscribes to
//! `pegsim/<run>/truth` of a live `pegsim run --transport zenoh` game and decodes the payloads
//! exactly as docs/zenoh.md documents them (tests/python/zenoh_truth.py). Every truth it
//! decodes must be the recording's frame of that tick, bit for bit (time and the four poses),
//! the ticks must follow one another without a gap, and the last one must be the end of the
//! game the launcher reports.
//!
//! The game is paced (`--realtime`) so that it is still running when Python has started and
//! subscribed; the test waits on conditions (the world's command line, the processes' exits),
//! never for a fixed time.

use pegsim_e2e::{
    children_of, command, parse_one_json, poll_until, proc_cmdline, project_python, repo,
    unique_run_id, Run, EXIT, GAME, STARTUP,
};

/// Game seconds per wall second: seed 3 (2,561 ticks, 25.6 game seconds) lasts 6.4 wall
/// seconds, ample for Python to start and subscribe (it takes about one under load).
const SPEED: &str = "4";

/// The endpoint the run's world listens on, from its command line (`pegsim run` picks a free
/// loopback port and gives it as `--zenoh-listen`).
fn world_endpoint(launcher: u32) -> String {
    poll_until(STARTUP, "the world process and its --zenoh-listen", || {
        for pid in children_of(launcher) {
            let Some(args) = proc_cmdline(pid) else {
                continue;
            };
            if !args.first().is_some_and(|a| a.ends_with("pegsim-world")) {
                continue;
            }
            if let Some(i) = args.iter().position(|a| a == "--zenoh-listen") {
                if let Some(endpoint) = args.get(i + 1) {
                    return Ok(endpoint.clone());
                }
            }
        }
        Err(format!(
            "children of {launcher}: {:?}",
            children_of(launcher)
        ))
    })
}

#[test]
fn python_decodes_the_ground_truth_of_a_live_zenoh_run() {
    let python = project_python();
    let run_id = unique_run_id("pyzenoh");
    let dir = tempdir_for(&run_id);
    let recording = dir.join("game.rec");
    let rec = recording.display().to_string();
    let mut run = Run::launch(
        &run_id,
        &[
            "--transport",
            "zenoh",
            "--seed",
            "3",
            "--record",
            &rec,
            "--realtime",
            "--speed",
            SPEED,
        ],
    );
    let endpoint = world_endpoint(run.launcher().pid());
    let mut reader = command(&python);
    reader
        .arg(repo().join("tests/python/zenoh_truth.py"))
        .args([&endpoint, &run_id]);
    run.spawn("python", reader);
    let report = run.finish_json(GAME);
    run.proc("python").expect_success(
        EXIT,
        "the Python reader (it ends on the truth that ends the game)",
    );
    let got = parse_one_json(&run.proc("python").stdout(), "zenoh_truth.py");
    assert_eq!(got["refused"], 0, "Python refused a payload: {got}");
    let truths = got["truths"].as_array().expect("a list of truths");
    assert!(!truths.is_empty(), "Python read no ground truth");

    let frames = pegsim_world::recording::read_file(&recording)
        .expect("the run's recording")
        .frames;
    // Every truth before the last is a recorded frame (the state at tick k); the last one is
    // the state after the final step, which the recording holds no frame of.
    let ticks: Vec<u64> = truths
        .iter()
        .map(|t| t[0].as_u64().expect("tick"))
        .collect();
    for pair in ticks.windows(2) {
        assert_eq!(pair[1], pair[0] + 1, "Python missed or repeated a truth");
    }
    let (last, before) = truths.split_last().expect("at least one");
    for t in before {
        let tick = t[0].as_u64().expect("tick");
        let frame = frames
            .iter()
            .find(|f| f.tick == tick)
            .unwrap_or_else(|| panic!("no recorded frame for tick {tick}"));
        assert_eq!(t[1].as_f64(), Some(frame.time), "time of tick {tick}");
        let poses: Vec<f64> = t[3]
            .as_array()
            .expect("poses")
            .iter()
            .map(|v| v.as_f64().expect("a number"))
            .collect();
        let want: Vec<f64> = frame.poses.iter().flatten().copied().collect();
        assert_eq!(poses, want, "poses of tick {tick}");
    }
    // The last truth Python read is the end of the game the launcher reports.
    assert_ne!(
        last[2], 0,
        "the last truth read does not end the game: {last}"
    );
    let final_frame = frames.last().expect("a recorded frame");
    assert_eq!(last[0].as_u64(), Some(final_frame.tick + 1), "{last}");
    assert_eq!(
        last[0].as_u64(),
        report["ticks"].as_u64(),
        "Python's last tick against the report's ticks: {report}"
    );
    assert_eq!(
        last[1].as_f64(),
        report["game_time_s"].as_f64(),
        "Python's last time against the report's game time: {report}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A directory of this test's own for the recording.
fn tempdir_for(run_id: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir()
        .join("pegsim-e2e")
        .join(format!("{run_id}-rec"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}
