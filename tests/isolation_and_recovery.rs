//! Runs side by side never meet; a run whose processes were all SIGKILLed leaves nothing that
//! stops the next run with the same id; the processes of a run end when their launcher or
//! their world goes; and the world survives an agent that sends garbage.

use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::ExitStatusExt;

use pegsim_e2e::{
    assert_run_gone, assert_same_game, children_of, describe_status, node_name, parse_one_json,
    poll_until, run_json, run_leftovers, run_nodes, run_process_alive, send_signal, sim_json,
    unique_run_id, wait_service_nodes, Direct, Run, Signal, TruthMonitor, EXIT, GAME, ROLES,
    STARTUP,
};
use pegsim_interfaces::names;
use pegsim_interfaces::AgentId;

/// Wait until run `run_id` has the nodes of its six processes alive; returns pid by node
/// role (`world`, `coordinator`, `p1`…; a node of the launcher's own is left out).
#[track_caller]
fn six_alive(run_id: &str) -> BTreeMap<String, u32> {
    let prefix = format!("pegsim-{run_id}-");
    let want: BTreeSet<&str> = ROLES.iter().map(|(_, r)| *r).collect();
    poll_until(STARTUP, &format!("the six nodes of run {run_id}"), || {
        let alive: BTreeMap<String, u32> = run_nodes(run_id)
            .into_iter()
            .filter(|n| n.alive)
            .filter_map(|n| Some((n.name.strip_prefix(&prefix)?.to_string(), n.pid)))
            .filter(|(role, _)| want.contains(role.as_str()))
            .collect();
        let roles: BTreeSet<&str> = alive.keys().map(String::as_str).collect();
        if roles == want {
            Ok(alive)
        } else {
            Err(format!("alive {alive:?}"))
        }
    })
}

/// Wait until none of `pids` is a running process of run `run_id`.
#[track_caller]
fn all_exit(run_id: &str, pids: &[u32], what: &str) {
    poll_until(EXIT, what, || {
        let left: Vec<u32> = pids
            .iter()
            .copied()
            .filter(|p| run_process_alive(*p, run_id))
            .collect();
        if left.is_empty() {
            Ok(())
        } else {
            Err(format!("still running: {left:?}"))
        }
    });
}

/// Wait until nothing of run `run_id` is left: no node, alive or dead, and no service.
#[track_caller]
fn run_gone(run_id: &str, what: &str) {
    poll_until(EXIT, what, || {
        if run_nodes(run_id).is_empty() && pegsim_e2e::run_services(run_id).is_empty() {
            Ok(())
        } else {
            Err(run_leftovers(run_id))
        }
    });
}

/// (a) Two runs at the same time, with different run ids, each play their own game.
#[test]
fn two_runs_side_by_side_are_isolated() {
    let id2 = unique_run_id("iso-side-a");
    let id3 = unique_run_id("iso-side-b");
    // Paced, so that they surely overlap (checked below), yet only ~3.5 s each.
    let mut r2 = Run::launch(&id2, &["--realtime", "--speed", "8", "--seed", "2"]);
    let mut r3 = Run::launch(&id3, &["--realtime", "--speed", "8", "--seed", "3"]);
    // Both are live at once...
    let p2 = six_alive(&id2);
    let p3 = six_alive(&id3);
    assert!(
        r2.launcher().try_status().is_none() && r3.launcher().try_status().is_none(),
        "one run ended before the other was up"
    );
    let disjoint: BTreeSet<u32> = p2.values().chain(p3.values()).copied().collect();
    assert_eq!(
        disjoint.len(),
        12,
        "the runs share processes: {p2:?} {p3:?}"
    );
    // ... and each one's services hold only its own nodes.
    for id in [&id2, &id3] {
        let obs = names::observation(id, AgentId::Evader);
        let want: BTreeSet<String> = [node_name(id, "evader"), node_name(id, "world")].into();
        let got = wait_service_nodes(&obs, &want, STARTUP);
        assert_eq!(got, want, "the nodes of {obs} while both runs are live");
    }
    let j2 = r2.finish_json(GAME);
    let j3 = r3.finish_json(GAME);
    assert_same_game("run side by side, seed 2, vs sim", &j2, &sim_json(2));
    assert_same_game("run side by side, seed 3, vs sim", &j3, &sim_json(3));
    assert_run_gone(&id2, "after the side-by-side run a");
    assert_run_gone(&id3, "after the side-by-side run b");
}

/// (b) All six processes of a run SIGKILLed mid-game: a new run with the same id just works,
/// and afterwards nothing of the run id is left (the dead nodes were cleaned).
#[test]
fn run_after_all_six_were_killed_reuses_the_run_id() {
    let id = unique_run_id("iso-killed-six");
    {
        let mut run = Run::direct(
            &id,
            &Direct {
                seed: 4,
                realtime_speed: Some(2.0),
                ..Direct::default()
            },
        );
        let mut monitor = TruthMonitor::open(&id);
        let tick = monitor.wait_tick(100, STARTUP);
        let alive = six_alive(&id);
        let pids: Vec<i64> = run.pids().iter().map(|(_, p)| i64::from(*p)).collect();
        assert_eq!(
            alive
                .values()
                .map(|p| i64::from(*p))
                .collect::<BTreeSet<_>>(),
            pids.iter().copied().collect::<BTreeSet<_>>(),
            "the run's nodes belong to the processes started"
        );
        send_signal(&pids, Signal::Kill).expect("SIGKILL the six");
        for p in run.procs() {
            let status = p.expect_exit(EXIT, "SIGKILL");
            assert_eq!(
                status.signal(),
                Some(9),
                "{} {} instead of being killed",
                p.label(),
                describe_status(status)
            );
        }
        drop(monitor);
        // Nothing of the run is alive any more (its dead nodes may linger until someone
        // cleans them up: any new node does).
        poll_until(EXIT, "no node of the killed run to be alive", || {
            let alive: Vec<_> = run_nodes(&id).into_iter().filter(|n| n.alive).collect();
            if alive.is_empty() {
                Ok(())
            } else {
                Err(format!("{alive:?}"))
            }
        });
        eprintln!("killed at tick ≥ {tick}; left: {}", run_leftovers(&id));
    }
    let again = run_json(4, &id, &[]);
    assert_same_game(
        "the run after the SIGKILLed one vs sim",
        &again,
        &sim_json(4),
    );
    // The dead nodes were cleaned by the new run's processes. (Poll: another process of the
    // domain may be cleaning the same dead nodes right now, and finish a moment later.)
    run_gone(
        &id,
        "nothing of the run id to be left after the run that reused it",
    );
}

/// (c) SIGKILL of the launcher: every process it started exits by itself, cleanly.
#[test]
fn children_exit_when_the_launcher_is_killed() {
    let id = unique_run_id("iso-launcher-kill");
    let mut run = Run::launch(&id, &["--realtime", "--speed", "4", "--seed", "5"]);
    let mut monitor = TruthMonitor::open(&id);
    monitor.wait_tick(20, STARTUP);
    let launcher = run.launcher().pid();
    let nodes = six_alive(&id);
    let node_pids: BTreeSet<u32> = nodes.values().copied().collect();
    let children = poll_until(STARTUP, "the six children of the launcher", || {
        let c: BTreeSet<u32> = children_of(launcher).into_iter().collect();
        if c == node_pids {
            Ok(c)
        } else {
            Err(format!("children {c:?}, nodes {nodes:?}"))
        }
    });
    run.launcher().signal(Signal::Kill);
    let status = run.launcher().expect_exit(EXIT, "SIGKILL");
    assert_eq!(
        status.signal(),
        Some(9),
        "launcher {}",
        describe_status(status)
    );
    let pids: Vec<u32> = children.into_iter().collect();
    all_exit(&id, &pids, "every child of the killed launcher to exit");
    drop(monitor);
    // They exited by themselves (the launcher was gone), so they removed their own nodes; what
    // is left is the killed launcher's own (its supervisor node, dead, and the ground truth it
    // held open), which the next launcher in the domain removes as an abandoned run. In a
    // domain shared with other tests, their launchers used to do that unseen.
    let supervisor = node_name(&id, "supervisor");
    poll_until(
        EXIT,
        "every node but the killed launcher's to be gone",
        || {
            let left = run_nodes(&id);
            if left.iter().all(|n| n.name == supervisor && !n.alive) {
                Ok(())
            } else {
                Err(format!("{left:?}"))
            }
        },
    );
    pegsim_e2e::domain().cleanup_abandoned_runs();
    run_gone(&id, "the orphaned run's nodes and services to be gone");
}

/// (d) SIGTERM to the world of a live run ends every process of the run, and the run's shared
/// memory goes with them.
#[test]
fn sigterm_to_the_world_ends_the_whole_run() {
    let id = unique_run_id("iso-world-term");
    let mut run = Run::launch(&id, &["--realtime", "--speed", "4", "--seed", "1"]);
    let mut monitor = TruthMonitor::open(&id);
    monitor.wait_tick(20, STARTUP);
    let launcher = run.launcher().pid();
    let nodes = six_alive(&id);
    let world = nodes["world"];
    assert!(
        children_of(launcher).contains(&world),
        "the world (pid {world}) is not a child of the launcher (pid {launcher})"
    );
    send_signal(&[i64::from(world)], Signal::Term).expect("SIGTERM the world");
    let status = run.launcher().expect_exit(EXIT, "the world got SIGTERM");
    eprintln!(
        "launcher {} after SIGTERM to the world; stderr:\n{}",
        describe_status(status),
        run.launcher().stderr()
    );
    let pids: Vec<u32> = nodes.values().copied().collect();
    all_exit(&id, &pids, "every process of the run to exit");
    drop(monitor);
    run_gone(
        &id,
        "the run's nodes and services to be gone after SIGTERM to the world",
    );
}

/// (e) An evader that sends NaN wheel speeds: the world clamps them, finishes the game and
/// exits 0.
#[test]
fn world_finishes_a_game_with_a_nan_evader() {
    let id = unique_run_id("iso-corrupt-nan");
    let mut run = Run::direct(
        &id,
        &Direct {
            seed: 1,
            evader_args: &["--corrupt", "nan"],
            ..Direct::default()
        },
    );
    run.proc("world")
        .expect_success(GAME, "the game with a NaN evader");
    let summary = parse_one_json(&run.proc("world").stdout(), "pegsim-world");
    let outcome = summary["outcome"].as_str().unwrap_or_default();
    assert!(
        ["captured", "escaped", "timeout"].contains(&outcome),
        "the game did not finish: {summary}"
    );
    assert!(
        summary["ticks"].as_u64().is_some_and(|t| t > 0),
        "no tick played: {summary}"
    );
    assert!(
        summary["clamped_commands"].as_u64().is_some_and(|c| c > 0),
        "NaN commands were not counted as clamped: {summary}"
    );
    for p in run.procs() {
        let label = p.label().to_string();
        p.expect_success(EXIT, &format!("{label} at game over"));
    }
    assert_run_gone(&id, "after the game with a NaN evader");
}

/// Each test works in an iceoryx2 domain of its own (tests/support, `PEGSIM_IOX2_DOMAIN`): a
/// live run in this test's domain is listed there, and is invisible from another domain, even
/// for a role of the same run id, and from iceoryx2's default domain (which no test touches).
#[test]
fn a_run_in_one_iceoryx2_domain_is_invisible_from_another() {
    let id = unique_run_id("domains");
    let mut run = Run::launch(&id, &["--seed", "2", "--realtime", "--speed", "4"]);
    let ours = pegsim_e2e::domain();
    let alive = six_alive(&id);
    let mut monitor = TruthMonitor::open(&id);
    monitor.wait_tick(1, STARTUP);
    let of_run = |names: Vec<String>, prefix: &str| -> Vec<String> {
        names
            .into_iter()
            .filter(|n| n.starts_with(prefix))
            .collect()
    };
    let node_prefix = format!("pegsim-{id}-");
    let service_prefix = format!("{}/", names::run_prefix(&id));
    // Seen in the test's own domain, through pegsim_transport's listings of that domain...
    let here = of_run(ours.node_names(), &node_prefix);
    for role in alive.keys() {
        assert!(
            here.contains(&node_name(&id, role)),
            "{role} not listed in the test's domain {}: {here:?}",
            ours.prefix()
        );
    }
    assert!(
        of_run(ours.service_names(), &service_prefix).contains(&names::truth(&id)),
        "the run's ground truth is not listed in the test's domain"
    );
    // ...and nowhere else.
    let other = pegsim_transport::Domain::scratch("other");
    for (what, domain) in [
        ("another domain", &*other),
        (
            "iceoryx2's default domain",
            &pegsim_transport::Domain::iceoryx2_default(),
        ),
    ] {
        assert_ne!(domain.prefix(), ours.prefix());
        assert_eq!(
            of_run(domain.node_names(), &node_prefix),
            Vec::<String>::new(),
            "{what}"
        );
        assert_eq!(
            of_run(domain.service_names(), &service_prefix),
            Vec::<String>::new(),
            "{what}"
        );
    }
    // The role of the live world is refused in its own domain, and free in another one.
    match ours.open_node(&id, "world") {
        Err(pegsim_transport::TransportError::Duplicate { pid, .. }) => {
            assert_eq!(pid, alive["world"])
        }
        Err(e) => panic!("another error in the run's domain: {e}"),
        Ok(_) => panic!("a second world was let into the run's own domain"),
    }
    let elsewhere = other
        .open_node(&id, "world")
        .unwrap_or_else(|e| panic!("a world of the same run id in another domain: {e}"));
    assert_eq!(
        of_run(ours.node_names(), &node_prefix).len(),
        here.len(),
        "the other domain's node showed up in the run's"
    );
    drop(elsewhere);
    assert_eq!(
        of_run(other.node_names(), &node_prefix),
        Vec::<String>::new()
    );
    drop(monitor);
    run.launcher().signal(Signal::Term);
    run.launcher().expect_exit(EXIT, "SIGTERM ends the run");
    assert_run_gone(&id, "after SIGTERM");
}
