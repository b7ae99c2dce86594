//! The game benchmark's transports and sensor frames change how data moves, never the game:
//! `pegsim run --transport uds`, `--transport zenoh` and `--sensor-bytes N` play the game of
//! `pegsim sim`, every frame is read whole, the world's latency report covers every tick, and
//! a uds or zenoh run leaves no process, node, service or socket file behind.

use pegsim_e2e::{
    assert_run_gone, assert_same_game, processes, run_json, run_process_alive, sim_json,
    unique_run_id, Run, Value, GAME,
};

/// The world's latency report of a run covers all its ticks and all four agents.
fn assert_latency_complete(what: &str, run: &Value, sensor: bool) {
    let ticks = run["ticks"].as_u64().expect("ticks");
    let lat = &run["latency"];
    assert_eq!(
        lat["ticks"].as_u64(),
        Some(ticks),
        "{what}: ticks measured: {lat}"
    );
    for hop in ["observation", "compute", "command"] {
        assert_eq!(
            lat["hops"][hop]["count"].as_u64(),
            Some(4 * ticks),
            "{what}: {hop} samples, one per agent per tick"
        );
    }
    assert_eq!(
        lat["hops"]["lockstep"]["count"].as_u64(),
        Some(ticks),
        "{what}: lockstep samples"
    );
    // The world does not wait for the team state (the pursuers do): when the game ends the
    // states of the last two ticks may still be on their way to it. The pursuers needed the
    // state of T−2 to answer T−1, the world only their commands, so it may not have read that
    // state yet either (seen over Zenoh on a loaded machine: 2 of 2387 missing).
    let team = lat["hops"]["coordinator"]["count"].as_u64().unwrap_or(0);
    assert!(
        (ticks - 2..=ticks).contains(&team),
        "{what}: coordinator samples {team} of {ticks} ticks"
    );
    assert!(
        lat["rtf_10ms"].as_f64().is_some_and(|r| r > 0.0),
        "{what}: real-time factor: {lat}"
    );
    assert_eq!(
        lat["hops"].get("sensor_read").is_some(),
        sensor,
        "{what}: sensor_read hop present iff frames were sent"
    );
    assert_eq!(
        lat["sensor_mismatches"].as_u64(),
        Some(0),
        "{what}: every sensor frame read whole"
    );
    // Slow notifications are counted for every process, the coordinator's by the launcher.
    for who in ["world", "evader", "p1", "p2", "p3", "coordinator"] {
        assert!(
            lat["slow_notifies_by"][who].is_u64(),
            "{what}: no count of {who}'s slow notifications: {}",
            lat["slow_notifies_by"]
        );
    }
}

/// The run had six processes, none is still running, and it left no node or service.
fn assert_six_ended(what: &str, run: &Value, run_id: &str) {
    let procs = processes(run);
    assert_eq!(procs.len(), 6, "{what}: six processes: {procs:?}");
    let alive: Vec<_> = procs
        .iter()
        .filter(|(_, pid)| run_process_alive(*pid, run_id))
        .collect();
    assert!(alive.is_empty(), "{what}: still running: {alive:?}");
    assert_run_gone(run_id, what);
}

fn socket_files(run_id: &str) -> Vec<std::path::PathBuf> {
    ["world", "coordinator"]
        .iter()
        .map(|w| pegsim_transport::uds::socket_path(run_id, w))
        .filter(|p| p.exists())
        .collect()
}

fn uds_run_equals_sim(seed: u64, extra: &[&str]) {
    let run_id = unique_run_id(&format!("uds-seed{seed}"));
    let mut args = vec!["--transport", "uds"];
    args.extend_from_slice(extra);
    let run = run_json(seed, &run_id, &args);
    let what = format!("seed {seed}: pegsim run --transport uds {extra:?}");
    assert_same_game(&format!("{what} vs pegsim sim"), &run, &sim_json(seed));
    assert_eq!(run["transport"], "uds", "{what}: transport");
    assert_six_ended(&what, &run, &run_id);
    assert_eq!(
        socket_files(&run_id),
        Vec::<std::path::PathBuf>::new(),
        "{what}: socket files left"
    );
    assert_latency_complete(&what, &run, false);
}

/// `pegsim run --transport zenoh` (every process a Zenoh peer on loopback TCP) plays the game
/// of `pegsim sim`, for several seeds and both wait strategies, and leaves nothing behind.
#[test]
fn zenoh_seeds_equal_sim() {
    for (seed, extra) in [(1, &[][..]), (3, &["--policy", "stall"][..]), (5, &[][..])] {
        let run_id = unique_run_id(&format!("zenoh-seed{seed}"));
        let mut args = vec!["--transport", "zenoh"];
        args.extend_from_slice(extra);
        let run = run_json(seed, &run_id, &args);
        let what = format!("seed {seed}: pegsim run --transport zenoh {extra:?}");
        assert_same_game(&format!("{what} vs pegsim sim"), &run, &sim_json(seed));
        assert_eq!(run["transport"], "zenoh", "{what}: transport");
        assert_eq!(
            run["missed_deadline_ticks"].as_u64(),
            Some(0),
            "{what}: no deadline missed"
        );
        assert_six_ended(&what, &run, &run_id);
        assert_latency_complete(&what, &run, false);
        // Woken once a tick, by the last input it needs: the world by the last command, each
        // agent by its observation and (a pursuer, but not under `stall`, where it may go on
        // without it) the team state.
        assert_woken_in_vain_rarely(
            &what,
            &run,
            "world",
            &run["latency"]["world_waits"]["woken_in_vain"],
        );
        let agents: &[&str] = if extra.is_empty() {
            &["evader", "p1", "p2", "p3"]
        } else {
            &["evader"]
        };
        for agent in agents {
            assert_woken_in_vain_rarely(
                &what,
                &run,
                agent,
                &run["latency"]["woken_in_vain_by"][agent],
            );
        }
    }
}

#[test]
fn uds_seed_1_equals_sim() {
    uds_run_equals_sim(1, &[]);
}

#[test]
fn uds_seed_4_spin_then_block_equals_sim() {
    uds_run_equals_sim(4, &["--wait", "spin-then-block"]);
}

/// A 64 KiB frame per agent per tick, over every transport: the same game, every frame read
/// whole (the world checks each command's checksum of its frame).
#[test]
fn sensor_frames_do_not_change_the_game() {
    let seed = 2;
    let sim = sim_json(seed);
    for transport in ["iceoryx2", "uds", "zenoh"] {
        let run_id = unique_run_id(&format!("sensor-{transport}"));
        let run = run_json(
            seed,
            &run_id,
            &["--transport", transport, "--sensor-bytes", "64K"],
        );
        let what = format!("--transport {transport} --sensor-bytes 64K");
        assert_same_game(&format!("{what} vs pegsim sim"), &run, &sim);
        assert_eq!(
            run["latency"]["sensor_bytes"].as_u64(),
            Some(65_536),
            "{what}"
        );
        assert_latency_complete(&what, &run, true);
        assert_run_gone(&run_id, &what);
    }
}

/// Over iceoryx2 the processes wake each other through pegsim's doorbell by default or
/// through iceoryx2's events (`--wake event`, what a user's program uses): the same game of
/// `pegsim sim` either way, no tick moved on by a poll, and nothing left behind — the
/// doorbell page included.
#[test]
fn doorbells_and_events_play_the_same_game() {
    for (seed, wake) in [(1, "bell"), (1, "event"), (3, "event")] {
        let run_id = unique_run_id(&format!("wake-{wake}{seed}"));
        let run = run_json(seed, &run_id, &["--wake", wake]);
        let what = format!("seed {seed}: pegsim run --wake {wake}");
        assert_same_game(&format!("{what} vs pegsim sim"), &run, &sim_json(seed));
        assert_eq!(run["wake"], wake, "{what}: the summary's wake kind");
        assert_eq!(
            run["advanced_by_poll"].as_u64(),
            Some(0),
            "{what}: by process {}, lost {}, the world's waits {}",
            run["latency"]["advanced_by_poll_by"],
            run["latency"]["lost_wakeups_by"],
            run["latency"]["world_waits"]
        );
        assert_latency_complete(&what, &run, false);
        if wake == "bell" {
            assert_one_wake_up_a_tick_for_the_pursuers(&what, &run);
        }
        assert_run_gone(&run_id, &what);
    }
}

/// Over iceoryx2's event with both cores busy, so that senders are preempted in the middle of
/// `notify` (between their receiver's event bit and the socket write that wakes it): the games
/// still move on wake-ups alone and stay `pegsim sim`'s. Three spinning threads of this test
/// contend with two games side by side, three rounds. Until the waits stopped looking into
/// their listener on a poll timeout, a poll that fell inside such a `notify` took the bit, now
/// and then with the write landing during the take, and the wait was left to the rescue: 18 of
/// 24 games under this kind of load moved on the poll.
#[test]
fn event_games_under_cpu_contention_never_move_on_the_poll() {
    let spinning = Spinners::start(3);
    for round in 0..3u64 {
        let games: Vec<_> = [1, 2]
            .map(|n| {
                let seed = 2 * round + n;
                let run_id = unique_run_id(&format!("busy-event{seed}"));
                let args = ["--seed", &seed.to_string(), "--wake", "event"].map(String::from);
                let args: Vec<&str> = args.iter().map(String::as_str).collect();
                (seed, run_id.clone(), Run::launch(&run_id, &args))
            })
            .into_iter()
            .collect();
        for (seed, run_id, mut game) in games {
            let run = game.finish_json(GAME);
            let what = format!("seed {seed}: pegsim run --wake event beside {spinning}");
            assert_same_game(&format!("{what} vs pegsim sim"), &run, &sim_json(seed));
            assert_eq!(
                run["advanced_by_poll"].as_u64(),
                Some(0),
                "{what}: by process {}, lost {}",
                run["latency"]["advanced_by_poll_by"],
                run["latency"]["lost_wakeups_by"]
            );
            assert_run_gone(&run_id, &what);
        }
    }
}

/// Threads that keep the cores busy until dropped (also when a test panics).
struct Spinners {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Spinners {
    fn start(n: usize) -> Spinners {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        std::hint::spin_loop();
                    }
                })
            })
            .collect();
        Spinners { stop, threads }
    }
}

impl std::fmt::Display for Spinners {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} spinning threads", self.threads.len())
    }
}

impl Drop for Spinners {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Over pegsim's doorbell a pursuer is woken once a tick, by the last of its two inputs (its
/// observation, the team state), not by each.
fn assert_one_wake_up_a_tick_for_the_pursuers(what: &str, run: &serde_json::Value) {
    for pursuer in ["p1", "p2", "p3"] {
        let count = &run["latency"]["woken_in_vain_by"][pursuer];
        assert_woken_in_vain_rarely(what, run, pursuer, count);
    }
}

/// `who`'s wake-ups in vain (`count`, from the run's summary) are a small fraction of the
/// run's ticks: under 5% (one a tick, or more, where each input wakes it).
fn assert_woken_in_vain_rarely(what: &str, run: &serde_json::Value, who: &str, count: &Value) {
    let ticks = run["ticks"].as_u64().expect("ticks");
    let n = count
        .as_u64()
        .unwrap_or_else(|| panic!("{what}: no in-vain count of {who}: {}", run["latency"]));
    assert!(
        n * 20 < ticks,
        "{what}: {who} woken in vain {n} times in {ticks} ticks (over 5%)"
    );
}

/// What the uds transport does not do is refused before any process starts.
#[test]
fn uds_refuses_restarts_and_bad_frame_sizes() {
    for (args, needle) in [
        (
            vec!["--transport", "uds", "--restart", "always"],
            "no fault tolerance",
        ),
        (vec!["--sensor-bytes", "100"], "multiple of 8"),
        (vec!["--transport", "tcp"], "iceoryx2, uds or zenoh"),
    ] {
        let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim"))
            .arg("run")
            .args(&args)
            .output()
            .expect("pegsim runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: exit code; stderr: {stderr}"
        );
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr says why: {stderr}"
        );
    }
}
