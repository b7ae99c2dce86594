//! SIGINT/SIGTERM end `pegsim run` and `pegsim chaos` at any moment: the launcher, the
//! supervisor and every child are gone within a second, and the run leaves no node and no
//! service behind. One test per state the launcher can be in: starting its children, playing,
//! backing off before a restart (`--restart always --backoff-ms 100000`, where Ctrl-C used to
//! wait out the backoff), restarting a killed world, and a chaos drill mid-game.

use std::time::{Duration, Instant};

use pegsim_e2e::{
    assert_run_gone, children_of, poll_until, proc_cmdline, proc_stat, send_signal, unique_run_id,
    Run, Signal, TruthMonitor, GAME, STARTUP,
};

/// The bound asserted: the issue's own, everything ends within a second. Measured (this file
/// with `--nocapture`, four runs, 2 cores, load average 4.3-7.6 from two other builds): 15-86 ms
/// playing, backing off and in a chaos drill, 22-330 ms restarting, 29-190 ms starting. Before,
/// the children inherited the launcher's blocked SIGTERM and none could end on it: every stop
/// waited out the 250 ms grace, SIGKILLed all six and removed their dead nodes, 0.3-0.45 s at
/// load 5 (0.15-0.9 s at load 16; src/signals.rs, `spawn`). A second leaves three times the
/// worst measured for a loaded 2-core CI machine; the bugs guarded against (a launcher that
/// waits out a 100 s backoff, a drill that ignores SIGTERM, children that cannot end on it)
/// miss it by far. Each check prints the time it took.
const WITHIN: Duration = Duration::from_secs(1);

/// One run of this file at a time: the time is measured on the run alone, not on five runs
/// sharing two cores.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Send `signal` to the launcher of `run`, then check that it and every one of `children`
/// ended within [`WITHIN`], with exit code 128 + the signal, and that the runs `run_ids` left
/// nothing in iceoryx2.
fn signal_and_check(run: &mut Run, signal: Signal, run_ids: &[String], state: &str) {
    let launcher_pid = run.launcher().pid();
    let children = children_of(launcher_pid);
    assert!(
        run.launcher().try_status().is_none(),
        "{state}: the launcher ended early"
    );
    // Each child can end on the supervisor's SIGTERM: it did not inherit the launcher's
    // blocked SIGINT/SIGTERM (then every stop was a SIGKILL after the whole grace). A child not
    // yet past its exec (still the launcher's image, every signal blocked for the moment of the
    // spawn) is not judged.
    let launcher_image = proc_cmdline(launcher_pid).and_then(|a| a.first().cloned());
    for &pid in &children {
        let image = proc_cmdline(pid).and_then(|a| a.first().cloned());
        if image.is_none() || image == launcher_image {
            continue;
        }
        if let Some(mask) = blocked_signals(pid) {
            let termination =
                (1u64 << (Signal::Int.number() - 1)) | (1u64 << (Signal::Term.number() - 1));
            assert_eq!(
                mask & termination,
                0,
                "{state}: child {pid} blocks SIGINT/SIGTERM (mask {mask:#x})"
            );
        }
    }
    let number = nix::sys::signal::Signal::try_from(signal.number())
        .unwrap_or_else(|e| panic!("{signal:?} is no Linux signal: {e}"));
    // Straight from this process (kill(1) would add its own start-up to the measured time).
    let sent = Instant::now();
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(launcher_pid as i32), number)
        .unwrap_or_else(|e| panic!("{state}: signalling the launcher: {e}"));
    let status = run.launcher().wait_exit(WITHIN).unwrap_or_else(|| {
        panic!("{state}: the launcher still runs {WITHIN:?} after SIG{signal:?}")
    });
    let took = sent.elapsed();
    assert_eq!(
        status.code(),
        Some(128 + signal.number()),
        "{state}: the launcher's exit status; stderr: {}",
        run.launcher().stderr()
    );
    let left: Vec<u32> = children
        .iter()
        .copied()
        .filter(|&pid| proc_stat(pid).is_some_and(|p| p.running()))
        .collect();
    assert!(
        left.is_empty(),
        "{state}: children {left:?} outlived the launcher (it ended {took:?} after the signal)"
    );
    assert!(took <= WITHIN, "{state}: took {took:?}");
    println!("{state}: launcher and children gone {took:?} after SIG{signal:?}");
    for id in run_ids {
        assert_run_gone(id, state);
    }
}

/// The signals `pid` blocks (`SigBlk` in /proc/PID/status), if it still runs.
fn blocked_signals(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("SigBlk:"))?;
    u64::from_str_radix(line.trim_start_matches("SigBlk:").trim(), 16).ok()
}

/// The pid of the launcher's child running `program`, with `--id <id>` if `id` is given.
fn child_with(launcher: u32, program: &str, id: Option<&str>) -> Option<u32> {
    children_of(launcher).into_iter().find(|&pid| {
        proc_cmdline(pid).is_some_and(|args| {
            args.first().is_some_and(|a| a.ends_with(program))
                && id.is_none_or(|id| args.windows(2).any(|w| w[0] == "--id" && w[1] == id))
        })
    })
}

#[test]
fn sigterm_while_the_children_start() {
    let _alone = one_at_a_time();
    let id = unique_run_id("sig-start");
    let mut run = Run::launch(&id, &["--realtime", "--speed", "1"]);
    let pid = run.launcher().pid();
    poll_until(STARTUP, "the launcher's first child", || {
        let c = children_of(pid);
        if c.is_empty() {
            Err("no child yet".into())
        } else {
            Ok(())
        }
    });
    signal_and_check(
        &mut run,
        Signal::Term,
        std::slice::from_ref(&id),
        "starting",
    );
}

#[test]
fn sigint_while_playing() {
    let _alone = one_at_a_time();
    let id = unique_run_id("sig-play");
    let mut run = Run::launch(&id, &["--realtime", "--speed", "1"]);
    TruthMonitor::open(&id).wait_tick(10, GAME);
    signal_and_check(&mut run, Signal::Int, std::slice::from_ref(&id), "playing");
}

#[test]
fn sigint_during_a_long_restart_backoff() {
    let _alone = one_at_a_time();
    let id = unique_run_id("sig-backoff");
    let mut run = Run::launch(
        &id,
        &[
            "--realtime",
            "--speed",
            "1",
            "--restart",
            "always",
            "--backoff-ms",
            "100000",
        ],
    );
    TruthMonitor::open(&id).wait_tick(10, GAME);
    let launcher = run.launcher().pid();
    let victim = child_with(launcher, "pegsim-pursuer", Some("2")).expect("pursuer 2 runs");
    send_signal(&[i64::from(victim)], Signal::Kill).expect("kill pursuer 2");
    // The supervisor has reaped it (5 children left) and now waits out the backoff.
    poll_until(GAME, "the supervisor to reap the killed pursuer", || {
        let c = children_of(launcher);
        if c.len() == 5 && !c.contains(&victim) && proc_stat(victim).is_none() {
            Ok(())
        } else {
            Err(format!("children {c:?}"))
        }
    });
    signal_and_check(
        &mut run,
        Signal::Int,
        std::slice::from_ref(&id),
        "backing off",
    );
}

#[test]
fn sigterm_while_a_killed_world_is_restarted() {
    let _alone = one_at_a_time();
    let id = unique_run_id("sig-restart");
    let mut run = Run::launch(
        &id,
        &[
            "--realtime",
            "--speed",
            "2",
            "--restart",
            "always",
            "--backoff-ms",
            "0",
        ],
    );
    TruthMonitor::open(&id).wait_tick(10, GAME);
    let launcher = run.launcher().pid();
    let world = child_with(launcher, "pegsim-world", None).expect("the world runs");
    send_signal(&[i64::from(world)], Signal::Kill).expect("kill the world");
    // Its replacement is starting (it resumes from the recording): signal at once.
    poll_until(GAME, "the world's replacement", || {
        match child_with(launcher, "pegsim-world", None) {
            Some(p) if p != world => Ok(()),
            other => Err(format!("world {other:?}")),
        }
    });
    signal_and_check(
        &mut run,
        Signal::Term,
        std::slice::from_ref(&id),
        "restarting",
    );
}

#[test]
fn sigterm_ends_a_chaos_drill_mid_game() {
    let _alone = one_at_a_time();
    let mut run = Run::new(&unique_run_id("sig-chaos"));
    let mut cmd = pegsim_e2e::command(pegsim_e2e::bin("pegsim"));
    cmd.args([
        "chaos",
        "--runs",
        "3",
        "--kills",
        "2",
        "--deadline-ms",
        "200",
        "--backoff-ms",
        "50",
    ]);
    run.spawn("launcher", cmd);
    let pid = run.launcher().pid();
    poll_until(GAME, "the drill's six processes", || {
        let c = children_of(pid);
        if c.len() == 6 {
            Ok(())
        } else {
            Err(format!("children {c:?}"))
        }
    });
    let ids: Vec<String> = (0..3).map(|i| format!("chaos{pid}-{i}")).collect();
    signal_and_check(&mut run, Signal::Term, &ids, "chaos drill");
}
