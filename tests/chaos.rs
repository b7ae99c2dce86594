//! Fault injection, the fast subset (the full drills are `scripts/chaos.sh`): processes killed
//! with SIGKILL mid-game are noticed, cleaned up after and restarted, and the game goes on.
//!
//! - under `pause`, drills over all four kinds of process give the fault-free game, and leave
//!   no process and no shared memory behind;
//! - under `stall`, a dead pursuer's robot stands still (zero wheel speeds in the recording)
//!   from its death until its replacement commands it again;
//! - a world killed at 20 random moments leaves a recording that reads up to its last whole
//!   frame each time, and the resumed game's recording is the fault-free one, frame for frame;
//! - an agent restarted by hand (no supervisor to clean up for it) removes the stale resources
//!   of its dead predecessor and joins the game.
//!
//! Each drill is `pegsim chaos --json`: its run ids are `chaos<its pid>-<game>`, its own.

use std::path::{Path, PathBuf};

use pegsim_e2e::{
    assert_run_gone, assert_same_game, node_name, parse_one_json, poll_until, run_nodes,
    run_process_alive, sim_json, unique_run_id, ChildGuard, Direct, Run, Signal, TruthMonitor,
    Value, EXIT, GAME, STARTUP,
};
use pegsim_world::recording::read_file;

/// Run `pegsim chaos --json <args>` and parse its report.
#[track_caller]
fn chaos(label: &str, args: &[&str]) -> Value {
    let dir = scratch(&format!("{label}-log"));
    let mut cmd = pegsim_e2e::command(pegsim_e2e::bin("pegsim"));
    cmd.arg("chaos").arg("--json").args(args);
    let mut child = ChildGuard::spawn(label, cmd, &dir);
    // A drill restarts processes; allow for each of its games and restarts.
    child.expect_success(GAME * 3, &format!("pegsim chaos {}", args.join(" ")));
    let report = parse_one_json(&child.stdout(), "pegsim chaos");
    drop(child);
    let _ = std::fs::remove_dir_all(&dir);
    report
}

/// A fresh, empty scratch folder for this test.
fn scratch(label: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("pegsim-e2e")
        .join(unique_run_id(label));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

fn u64_of(v: &Value, what: &str) -> u64 {
    v.as_u64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

/// Every game of a drill finished and left nothing: no process (first or restarted) still
/// running, no node or service of its run.
#[track_caller]
fn assert_finished_and_clean(report: &Value) {
    let runs = u64_of(&report["runs"], "runs");
    assert_eq!(
        u64_of(&report["finished"], "finished"),
        runs,
        "not every game finished: {report}"
    );
    assert_eq!(
        u64_of(&report["with_leftovers"], "with_leftovers"),
        0,
        "{report}"
    );
    for game in report["games"].as_array().expect("games") {
        let mut pids: Vec<u64> = game["processes"]
            .as_array()
            .expect("processes")
            .iter()
            .map(|p| u64_of(&p["pid"], "pid"))
            .collect();
        assert_eq!(pids.len(), 6, "{game}");
        for f in game["faults"].as_array().expect("faults") {
            pids.extend(f["restarted_pid"].as_u64());
        }
        for pid in pids {
            let pid = pid as u32;
            poll_until(
                EXIT,
                &format!("pid {pid} to be gone"),
                || match pegsim_e2e::proc_stat(pid) {
                    Some(s) if s.running() => Err(format!("{s:?}")),
                    _ => Ok(()),
                },
            );
        }
    }
}

/// The faults of the only game of `report`, each checked to be a SIGKILL the supervisor
/// noticed and answered with a restart.
#[track_caller]
fn restarted_faults(report: &Value) -> Vec<Value> {
    let faults = report["games"][0]["faults"]
        .as_array()
        .expect("faults")
        .clone();
    for f in &faults {
        assert_eq!(f["signal"].as_i64(), Some(9), "not a SIGKILL: {f}");
        assert!(f["detection_ms"].as_f64().is_some(), "undetected: {f}");
        assert!(f["restarted_pid"].as_u64().is_some(), "not restarted: {f}");
        assert!(f["restart_tick"].as_u64().is_some(), "no restart tick: {f}");
    }
    faults
}

/// `pause` with every kind of process as a target: the fault-free game, nothing left.
#[test]
fn pause_drill_over_every_target_gives_the_fault_free_game() {
    let report = chaos(
        "chaos-pause",
        &[
            "--runs", "2", "--kills", "3", "--seed", "11", "--policy", "pause",
        ],
    );
    assert_finished_and_clean(&report);
    assert_eq!(report["equal_hashes"], report["runs"], "{report}");
    for game in report["games"].as_array().expect("games") {
        assert_eq!(game["faults"].as_array().map(Vec::len), Some(3), "{game}");
        assert_eq!(game["trajectory_hash"], game["fault_free_hash"], "{game}");
    }
}

/// One game of `pegsim chaos` over Zenoh under `pause` (deadline 2 s) with `kills` kills of
/// `targets`, checked to have finished clean with the fault-free game; its report.
#[track_caller]
fn zenoh_pause_drill(label: &str, kills: &str, seed: &str, targets: &str) -> Value {
    let report = chaos(
        label,
        &[
            "--transport",
            "zenoh",
            "--runs",
            "1",
            "--kills",
            kills,
            "--seed",
            seed,
            "--targets",
            targets,
            "--policy",
            "pause",
            "--deadline-ms",
            "2000",
        ],
    );
    assert_finished_and_clean(&report);
    assert_eq!(report["equal_hashes"], report["runs"], "{report}");
    report
}

/// Over Zenoh the same pause drill (coordinator, pursuers, evader killed and restarted) gives
/// the fault-free game, and the world notices each death through the liveliness tokens, well
/// before the deadline (`world_detection_ms`: median, p99, max over the drill's misses).
#[test]
fn zenoh_pause_drill_gives_the_fault_free_game_and_liveliness_detects_before_the_deadline() {
    let report = zenoh_pause_drill("chaos-zenoh", "3", "11", "coordinator,pursuer,evader");
    let detections = report["world_detection_ms"]
        .as_array()
        .expect("world_detection_ms");
    assert_eq!(detections.len(), 3, "median, p99, max: {report}");
    for d in detections {
        let ms = d.as_f64().expect("ms");
        assert!(
            ms < 1000.0,
            "detected after {ms} ms, not through liveliness (deadline 2000 ms): {report}"
        );
    }
}

/// Over Zenoh a killed world is restarted, resumes from its recording and finds its agents
/// again: what it put before their sessions had reconnected went to nobody, and it sends each
/// agent its observation again once the agent's subscription (or token) reaches it. Two world
/// kills a game, `pause`: the fault-free game, each world back within the deadline, and the
/// last world waited for nobody past a deadline.
#[test]
fn zenoh_world_killed_twice_is_restarted_and_the_game_is_the_fault_free_one() {
    let report = zenoh_pause_drill("chaos-zenoh-world", "2", "3", "world");
    let faults = restarted_faults(&report);
    assert_eq!(faults.len(), 2, "{report}");
    for f in &faults {
        assert_eq!(f["role"], "world", "{f}");
        let back = f["recovery_ms"].as_f64().expect("recovery_ms");
        assert!(back < 2000.0, "the world was back after {back} ms: {f}");
    }
    assert!(
        report["world_detection_ms"]
            .as_array()
            .expect("world_detection_ms")
            .iter()
            .all(Value::is_null),
        "the restarted world missed a deadline: {report}"
    );
}

/// `stall`: the clock runs on without a dead pursuer, whose robot stands still from its death
/// until its replacement commands it again; the game still finishes.
#[test]
fn stall_stops_a_dead_pursuer_until_its_replacement_commands_it() {
    let dir = scratch("chaos-stall");
    // The backoff (400 ms) is eight deadlines (50 ms): the dead pursuer misses ticks.
    let report = chaos(
        "chaos-stall",
        &[
            "--runs",
            "1",
            "--kills",
            "1",
            "--seed",
            "5",
            "--targets",
            "pursuer",
            "--policy",
            "stall",
            "--deadline-ms",
            "50",
            "--backoff-ms",
            "400",
            "--record-dir",
            dir.to_str().expect("utf-8 path"),
        ],
    );
    assert_finished_and_clean(&report);
    let faults = restarted_faults(&report);
    assert_eq!(faults.len(), 1, "{report}");
    let fault = &faults[0];
    let role = fault["role"].as_str().expect("role");
    let robot: usize = role
        .strip_prefix("pursuer")
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("killed {role}, not a pursuer"));
    let noticed = u64_of(&fault["tick"], "tick");
    let restarted = u64_of(&fault["restart_tick"], "restart_tick");
    assert!(restarted > noticed, "the clock stood still: {fault}");

    let recording = read_file(&dir.join("game-0.pgsm")).expect("the drill's recording");
    assert!(recording.torn.is_none(), "{:?}", recording.torn);
    // Nowhere does a robot without a command move.
    for f in &recording.frames {
        for i in 0..f.commanded.len() {
            if !f.commanded[i] {
                assert_eq!(
                    f.wheels[i],
                    [0.0, 0.0],
                    "robot {i} moved uncommanded at {f:?}"
                );
            }
        }
    }
    // The dead pursuer's gap: from the first tick it did not answer (at most a tick after
    // the supervisor noticed: it may have answered the tick it died in) until it answers
    // again, which is after its replacement started.
    let gap_start = recording
        .frames
        .iter()
        .find(|f| f.tick >= noticed.saturating_sub(1) && !f.commanded[robot])
        .unwrap_or_else(|| panic!("{role} never missed a tick after {noticed}"));
    assert!(
        gap_start.tick <= noticed + 1,
        "{role} died at {noticed} but first missed tick {}",
        gap_start.tick
    );
    let back = recording
        .frames
        .iter()
        .find(|f| f.tick > gap_start.tick && f.commanded[robot])
        .unwrap_or_else(|| panic!("{role} never came back after tick {}", gap_start.tick));
    assert!(
        back.tick >= restarted,
        "{role} answered at {} before its restart at {restarted}",
        back.tick
    );
    assert!(
        back.tick - gap_start.tick >= 2,
        "the death spanned {} ticks",
        back.tick - gap_start.tick
    );
    for f in &recording.frames[gap_start.tick as usize..back.tick as usize] {
        assert!(
            !f.commanded[robot] && f.wheels[robot] == [0.0, 0.0],
            "{f:?}"
        );
    }
    let verdict = &report["games"][0]["recording"];
    assert_eq!(
        u64_of(&verdict["uncommanded_moving"], "uncommanded_moving"),
        0
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `stall` without the coordinator: the world notices the missing team state and runs on, and
/// the pursuers act on their own observations (no robot misses a command) until it is back.
#[test]
fn stall_without_the_coordinator_pursuers_act_on_their_own() {
    let dir = scratch("chaos-stall-coordinator");
    let report = chaos(
        "chaos-stall-coordinator",
        &[
            "--runs",
            "1",
            "--kills",
            "1",
            "--seed",
            "6",
            "--targets",
            "coordinator",
            "--policy",
            "stall",
            // The pursuers wait half the deadline for the team state, then act alone: the
            // other half is their margin to answer before the world steps without them. 50 ms
            // (25 ms of margin) was lost to scheduling on a 2-core CI machine running this
            // file's six drills at once (36 processes); 200 ms keeps the race out of it.
            "--deadline-ms",
            "200",
            "--backoff-ms",
            "600",
            "--record-dir",
            dir.to_str().expect("utf-8 path"),
        ],
    );
    assert_finished_and_clean(&report);
    let faults = restarted_faults(&report);
    assert_eq!(faults.len(), 1, "{report}");
    assert!(
        u64_of(&faults[0]["restart_tick"], "restart_tick") > u64_of(&faults[0]["tick"], "tick"),
        "the clock stood still without the coordinator: {report}"
    );
    // The world does not wait for the team state (the pursuers do, for half the deadline,
    // then act alone), so it never missed a deadline ...
    assert!(
        report["world_detection_ms"][0].is_null(),
        "the world waited for the coordinator: {report}"
    );
    // ... and every robot's command came every tick.
    let verdict = &report["games"][0]["recording"];
    assert_eq!(
        verdict["uncommanded"],
        serde_json::json!([0, 0, 0, 0]),
        "{verdict}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The world killed at 20 seeded-random moments: each time, the recording it leaves reads up
/// to its last whole frame (what the restarted world resumes from), and the finished recording
/// is the fault-free game's, frame for frame: no gap, no duplicate, nothing wrong.
#[test]
fn world_killed_at_20_moments_resumes_to_the_fault_free_recording() {
    let dir = scratch("chaos-world");
    let report = chaos(
        "chaos-world",
        &[
            "--runs",
            "1",
            "--kills",
            "20",
            "--seed",
            "3",
            "--targets",
            "world",
            "--policy",
            "pause",
            "--record-dir",
            dir.to_str().expect("utf-8 path"),
        ],
    );
    assert_finished_and_clean(&report);
    let faults = restarted_faults(&report);
    assert_eq!(faults.len(), 20, "{report}");
    let mut last_seen = 0;
    for f in &faults {
        assert_eq!(f["role"], "world", "{f}");
        let check = &f["recording"];
        assert!(check["error"].is_null(), "unreadable after a kill: {f}");
        let last = u64_of(&check["last_tick"], "last_tick");
        let frames = u64_of(&check["frames"], "frames");
        assert_eq!(frames, last + 1, "frames 0..={last} expected: {f}");
        assert!(last >= last_seen, "the recording went back: {f}");
        // Killed once the supervisor saw tick `tick`: at most the tick in flight is lost.
        assert!(last + 2 >= u64_of(&f["tick"], "tick"), "{f}");
        last_seen = last;
    }
    let game = &report["games"][0];
    assert_eq!(game["trajectory_hash"], game["fault_free_hash"], "{game}");
    let verdict = &game["recording"];
    assert!(verdict["error"].is_null(), "{verdict}");
    assert_eq!(u64_of(&verdict["torn_bytes"], "torn_bytes"), 0);
    assert_eq!(verdict["equal_to_fault_free"], true, "{verdict}");
    // Read it here too: consecutive ticks from 0, as many as the game had.
    let recording = read_file(&dir.join("game-0.pgsm")).expect("the drill's recording");
    for (i, f) in recording.frames.iter().enumerate() {
        assert_eq!(f.tick, i as u64, "gap or duplicate at frame {i}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// An agent started by hand after its predecessor was SIGKILLed (no supervisor cleans up for
/// it) finds the dead node, removes its stale resources, and the game goes on to the
/// fault-free end under `pause`.
#[test]
fn restarted_pursuer_cleans_its_dead_predecessor_and_joins() {
    let run_id = unique_run_id("stale-pursuer");
    let seed = 2;
    let want = sim_json(seed);
    let mut run = Run::direct(
        &run_id,
        &Direct {
            seed,
            ..Direct::default()
        },
    );
    let mut monitor = TruthMonitor::open(&run_id);
    monitor.wait_tick(40, GAME);
    run.proc("pursuer2").signal(Signal::Kill);
    run.proc("pursuer2").expect_exit(EXIT, "the killed pursuer");
    let dead = node_name(&run_id, "p2");
    // Its node is still there, dead: shared memory nobody removed.
    poll_until(STARTUP, &format!("{dead} listed as dead"), || {
        let nodes = run_nodes(&run_id);
        match nodes.iter().find(|n| n.name == dead) {
            Some(n) if !n.alive => Ok(()),
            _ => Err(format!("{nodes:?}")),
        }
    });
    let mut again = pegsim_e2e::command(pegsim_e2e::bin("pegsim-pursuer"));
    again
        .args(["--run-id", &run_id, "--wait", "block", "--id", "2"])
        .env("RUST_LOG", "pegsim_transport=info");
    run.spawn("pursuer2-again", again);
    drop(monitor);
    let world = run.proc("world");
    world.expect_success(GAME, "the world after the pursuer's restart");
    let got = parse_one_json(&world.stdout(), "the world's summary");
    assert_same_game("the game with a restarted pursuer", &got, &want);
    let stderr = run.proc("pursuer2-again").stderr();
    assert!(
        stderr.contains("removed the stale resources of a dead node") && stderr.contains(&dead),
        "the new pursuer did not clean {dead}; its stderr:\n{stderr}"
    );
    let pids: Vec<u32> = run.pids().into_iter().map(|(_, p)| p).collect();
    for proc in run.procs() {
        proc.expect_exit(EXIT, "every process of the run");
    }
    assert!(pids.iter().all(|&p| !run_process_alive(p, &run_id)));
    assert_run_gone(&run_id, "after the game with a restarted pursuer");
}

/// A drill's recording folder: a re-run into the same folder replaces the old recordings
/// rather than failing on them or appending to them.
#[test]
fn a_drill_rerun_into_the_same_folder_starts_afresh() {
    let dir = scratch("chaos-rerun");
    let args = [
        "--runs",
        "1",
        "--kills",
        "1",
        "--seed",
        "9",
        "--targets",
        "evader",
        "--record-dir",
        dir.to_str().expect("utf-8 path"),
    ];
    let first = chaos("chaos-rerun-1", &args);
    let second = chaos("chaos-rerun-2", &args);
    for report in [&first, &second] {
        assert_finished_and_clean(report);
        assert_eq!(report["recordings_ok"], 1, "{report}");
        assert_eq!(
            report["games"][0]["recording"]["equal_to_fault_free"], true,
            "{report}"
        );
    }
    assert!(Path::new(&dir.join("game-0.pgsm")).is_file());
    let _ = std::fs::remove_dir_all(&dir);
}
