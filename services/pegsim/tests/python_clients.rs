//! The Python side against real games: the project's virtual environment (made by
//! `scripts/python-env.sh` from `python/requirements.txt`), the independent MCAP check
//! (`python/check_mcap.py`: PyPI `mcap` with CRC validation, `jsonschema`), the MCAP reader,
//! the iceoryx2 ground-truth monitor and the Foxglove WebSocket client of `examples/python/`,
//! each run on a game the `pegsim` binary plays here (the live ones over real iceoryx2 shared
//! memory, one process per robot).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use serde_json::Value;

/// Paper game with seed 3: 20.85 s, sweep → pursuit → captured.
const SEED: &str = "3";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

thread_local! {
    /// The running test's own iceoryx2 domain (libtest runs each test in a thread of its own):
    /// the game and the Python clients that follow it work in it, and no other test does.
    static DOMAIN: pegsim_transport::ScratchDomain = pegsim_transport::Domain::scratch("py");
}

/// `program`, in the running test's iceoryx2 domain.
fn in_domain(program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut cmd = Command::new(program);
    DOMAIN.with(|d| cmd.env(pegsim_transport::DOMAIN_ENV, d.prefix()));
    cmd
}

fn pegsim() -> Command {
    in_domain(env!("CARGO_BIN_EXE_pegsim"))
}

/// The project's Python (creating the environment on first use; safe when tests race).
fn python() -> PathBuf {
    let out = Command::new(root().join("scripts/python-env.sh"))
        .output()
        .expect("scripts/python-env.sh runs");
    assert!(
        out.status.success(),
        "scripts/python-env.sh failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    PathBuf::from(String::from_utf8(out.stdout).unwrap().trim())
}

fn ok(what: &str, out: Output) -> String {
    assert!(
        out.status.success(),
        "{what} failed ({}):\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pegsim-py-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run_id(name: &str) -> String {
    format!("py{name}{}", std::process::id())
}

#[test]
fn python_checks_and_reads_the_mcap_file_of_a_real_game() {
    let python = python();
    let dir = temp_dir("mcap");
    let rec = dir.join("game.pgsm");
    let summary: Value = serde_json::from_str(&ok(
        "pegsim sim",
        pegsim()
            .args(["sim", "--seed", SEED, "--json", "--record"])
            .arg(&rec)
            .output()
            .unwrap(),
    ))
    .unwrap();
    let mcap = dir.join("game.mcap");
    ok(
        "pegsim export --format mcap",
        pegsim()
            .arg("export")
            .arg(&rec)
            .args(["--format", "mcap", "--out"])
            .arg(&mcap)
            .output()
            .unwrap(),
    );
    // `--record FILE.mcap` writes the same file directly.
    let direct = dir.join("direct.mcap");
    ok(
        "pegsim sim --record x.mcap",
        pegsim()
            .args(["sim", "--seed", SEED, "--record"])
            .arg(&direct)
            .output()
            .unwrap(),
    );
    assert_eq!(
        std::fs::read(&mcap).unwrap(),
        std::fs::read(&direct).unwrap()
    );

    let report = ok(
        "python/check_mcap.py",
        in_domain(&python)
            .arg(root().join("python/check_mcap.py"))
            .arg(&mcap)
            .args(["--dt", "0.01", "--schemas"])
            .arg(root().join("services/pegsim/schemas"))
            .output()
            .unwrap(),
    );
    assert!(report.contains(" passed, 0 failed"), "{report}");
    let ticks = summary["ticks"].as_u64().expect("the summary's ticks");
    assert!(
        report.contains(&format!("one /tf per tick ({ticks} /tf, {ticks} ticks)")),
        "{report}"
    );

    let read: Value = serde_json::from_str(&ok(
        "examples/python/read_mcap.py",
        in_domain(&python)
            .arg(root().join("examples/python/read_mcap.py"))
            .arg(&mcap)
            .arg("--json")
            .output()
            .unwrap(),
    ))
    .unwrap();
    assert_eq!(read["topics"]["/tf"]["messages"].as_u64(), Some(ticks));
    assert_eq!(read["topics"]["/tf"]["schema"], "foxglove.FrameTransforms");
    assert_eq!(read["last_state"]["outcome"], summary["outcome"]);
    assert_eq!(read["metadata"]["seed"], SEED);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Wait for `child` with a deadline, killing it if it overruns. The wait blocks on the exit
/// itself (a thread reads the child's output to its end and hands it over), never on sleeps,
/// and the pipes are drained while it runs.
fn wait_with_deadline(child: std::process::Child, what: &str, limit: Duration) -> Output {
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    let (tx, rx) = std::sync::mpsc::channel();
    let waiter = std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(limit) {
        Ok(out) => {
            let _ = waiter.join();
            out.unwrap()
        }
        Err(_) => {
            let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGKILL);
            let out = rx.recv().unwrap().unwrap();
            panic!(
                "{what} still running after {limit:?}:\n{}\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
    }
}

#[test]
fn the_iceoryx2_python_monitor_follows_a_live_run_to_its_end() {
    let python = python();
    let run = run_id("mon");
    // The monitor starts first and waits (up to --quiet-s) for the run's ground truth.
    let monitor = in_domain(&python)
        .arg(root().join("examples/python/monitor.py"))
        .args(["--run-id", &run, "--quiet-s", "30", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let game = ok(
        "pegsim run",
        pegsim()
            .args([
                "run",
                "--seed",
                SEED,
                "--realtime",
                "--speed",
                "10",
                "--json",
                "--run-id",
                &run,
            ])
            .output()
            .unwrap(),
    );
    let game: Value = serde_json::from_str(game.trim()).unwrap();
    let seen = wait_with_deadline(monitor, "monitor.py", Duration::from_secs(60));
    let seen: Value = serde_json::from_str(&ok("monitor.py", seen)).unwrap();
    assert_eq!(seen["outcome"], game["outcome"], "{seen}");
    // The world's last ground truth is the end state, at tick `ticks`.
    assert_eq!(seen["last_tick"], game["ticks"], "{seen}");
    assert!(seen["samples"].as_u64().unwrap() > 10, "{seen}");
    assert_eq!(
        seen["room"],
        serde_json::json!([[0.0, 0.0], [6.5, 0.0], [6.5, 5.5], [0.0, 5.5]])
    );
    assert_eq!(seen["gate"], serde_json::json!([[0.0, 0.0], [1.0, 0.0]]));
}

#[test]
fn a_websocket_client_receives_tf_from_a_live_run() {
    let python = python();
    let run = run_id("ws");
    let mut game = pegsim()
        .args([
            "run",
            "--seed",
            SEED,
            "--realtime",
            "--speed",
            "5",
            "--json",
            "--run-id",
            &run,
        ])
        .args(["--foxglove", "127.0.0.1:0"])
        // The summary is not needed here (and a full pipe nobody reads would block the run).
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The launcher says where it serves before the game starts.
    let mut stderr = BufReader::new(game.stderr.take().unwrap());
    let mut url = None;
    let mut said = String::new();
    for _ in 0..50 {
        let mut line = String::new();
        if stderr.read_line(&mut line).unwrap() == 0 {
            break;
        }
        said.push_str(&line);
        if let Some(rest) = line.trim().strip_prefix("pegsim: serving Foxglove on ") {
            url = Some(rest.to_string());
            break;
        }
    }
    let url = url.unwrap_or_else(|| panic!("no address announced:\n{said}"));
    let client = in_domain(&python)
        .arg(root().join("examples/python/foxglove_client.py"))
        .arg(&url)
        .args(["--count", "20", "--timeout-s", "20"])
        .output()
        .unwrap();
    let drained = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut rest);
        rest
    });
    let out = wait_with_deadline(game, "pegsim run --foxglove", Duration::from_secs(120));
    let rest = drained.join().unwrap();
    assert!(out.status.success(), "pegsim run failed: {said}{rest}");
    let seen: Value = serde_json::from_str(&ok("foxglove_client.py", client)).unwrap();
    assert_eq!(seen["subprotocol"], "foxglove.sdk.v1");
    let topics: Vec<&str> = seen["advertised"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    for topic in [
        "/room",
        "/robots",
        "/tf",
        "/events",
        "/game/state",
        "/trajectory/p1",
    ] {
        assert!(
            topics.contains(&topic),
            "{topic} not advertised: {topics:?}"
        );
    }
    let times: Vec<u64> = seen["tf_times_ns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert_eq!(times.len(), 20);
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    assert_eq!(seen["last_tf"]["transforms"].as_array().unwrap().len(), 4);
    assert!(rest.contains("Foxglove view sent"), "{rest}");
}
