//! Who is attached to which service of a live run: agents see only their own observation and
//! command services, never the ground truth; the evader never sees the team channel; and a
//! process that opens a service with another payload type is refused without disturbing the
//! game.

use std::collections::BTreeSet;

use pegsim_e2e::{
    assert_run_gone, assert_same_game, node_name, poll_until, run_node_names, run_nodes,
    service_nodes, service_payload_type, sim_json, test_node, unique_run_id, Run, AGENTS, GAME,
    STARTUP,
};
use pegsim_interfaces::names;
use pegsim_interfaces::{AgentId, WheelCommand};

fn set(run_id: &str, roles: &[&str]) -> BTreeSet<String> {
    roles.iter().map(|r| node_name(run_id, r)).collect()
}

fn agent(name: &str) -> AgentId {
    match name {
        "evader" => AgentId::Evader,
        p => AgentId::Pursuer(p[1..].parse().expect("p1..p3")),
    }
}

/// The nodes that must be attached to each agent's observation and command services: exactly
/// the world and that agent.
fn agent_wiring(run_id: &str) -> Vec<(String, BTreeSet<String>)> {
    let mut v = Vec::new();
    for a in AGENTS {
        let want = set(run_id, &["world", a]);
        v.push((names::observation(run_id, agent(a)), want.clone()));
        v.push((names::command(run_id, agent(a)), want));
    }
    v
}

/// The nodes that must (at least) be attached to the ground truth and the team channel.
fn shared_wiring(run_id: &str) -> Vec<(String, BTreeSet<String>)> {
    vec![
        (names::truth(run_id), set(run_id, &["world"])),
        (
            names::team_up(run_id),
            set(run_id, &["coordinator", "p1", "p2", "p3"]),
        ),
        (
            names::team_down(run_id),
            set(run_id, &["coordinator", "p1", "p2", "p3", "world"]),
        ),
    ]
}

fn nodes_of(service: &str) -> BTreeSet<String> {
    service_nodes(service)
        .unwrap_or_default()
        .into_iter()
        .collect()
}

#[test]
fn services_are_wired_per_robot_and_refuse_other_types() {
    let id = unique_run_id("wiring");
    let mut run = Run::launch(&id, &["--realtime", "--speed", "4", "--seed", "1"]);

    // All six nodes are up (the launcher may have a node of its own as well)...
    let six = run_node_names(&id);
    poll_until(STARTUP, "the six nodes of the run to be alive", || {
        let alive: BTreeSet<String> = run_nodes(&id)
            .into_iter()
            .filter(|n| n.alive)
            .map(|n| n.name)
            .collect();
        if six.is_subset(&alive) {
            Ok(())
        } else {
            Err(format!("alive {alive:?}"))
        }
    });
    // ... and have opened all their services (ports are opened once, at start, and kept).
    let agents = agent_wiring(&id);
    let shared = shared_wiring(&id);
    poll_until(
        STARTUP,
        "every service of the run to have its nodes",
        || {
            for (service, want) in agents.iter().chain(&shared) {
                let got = nodes_of(service);
                if !want.is_subset(&got) {
                    return Err(format!("{service} has {got:?}, needs {want:?}"));
                }
            }
            Ok(())
        },
    );
    assert!(
        run.launcher().try_status().is_none(),
        "the paced run ended before the wiring could be checked"
    );

    // Ground truth: the world; no agent, no coordinator (a monitor such as the launcher's
    // supervisor may read it too).
    let truth = nodes_of(&names::truth(&id));
    assert!(
        truth.contains(&node_name(&id, "world")),
        "truth lacks the world: {truth:?}"
    );
    for who in AGENTS.iter().chain(&["coordinator"]) {
        assert!(
            !truth.contains(&node_name(&id, who)),
            "{who} is attached to the ground truth: {truth:?}"
        );
    }
    // Each agent's own observation and command services: exactly {world, that agent}.
    for (service, want) in &agents {
        assert_eq!(&nodes_of(service), want, "the nodes of {service}");
    }
    // The team channel: the coordinator and the pursuers (team/down: and the world), never
    // the evader.
    for (service, want) in &shared[1..] {
        let got = nodes_of(service);
        assert!(
            want.is_subset(&got),
            "{service} has {got:?}, needs {want:?}"
        );
        assert!(
            !got.contains(&node_name(&id, "evader")),
            "the evader is attached to {service}: {got:?}"
        );
    }

    // An intruder opening the evader's observations as wheel commands is refused.
    let obs_evader = names::observation(&id, AgentId::Evader);
    let intruder = test_node(&format!("e2e-intruder-{id}"));
    match pegsim_transport::publisher::<WheelCommand>(&intruder, &obs_evader) {
        Ok(_) => panic!("{obs_evader} accepted a WheelCommand publisher"),
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.contains(&obs_evader) && msg.contains("IncompatibleTypes"),
                "the refusal should name {obs_evader} and IncompatibleTypes: {msg}"
            );
        }
    }
    match pegsim_transport::subscriber::<WheelCommand>(&intruder, &obs_evader) {
        Ok(_) => panic!("{obs_evader} accepted a WheelCommand subscriber"),
        Err(e) => assert!(
            e.to_string().contains("IncompatibleTypes"),
            "subscriber refusal: {e}"
        ),
    }
    // The service is as it was: same type, same two nodes, and the run goes on.
    assert_eq!(
        service_payload_type(&obs_evader).as_deref(),
        Some("pegsim::Observation"),
        "the payload type of {obs_evader}"
    );
    assert_eq!(
        nodes_of(&obs_evader),
        set(&id, &["world", "evader"]),
        "the nodes of {obs_evader} after the intrusion"
    );
    assert!(
        run.launcher().try_status().is_none(),
        "the run ended before the intruder was refused (it must be refused while live)"
    );
    drop(intruder);

    // The intruder changed nothing: the game is the in-process game.
    let summary = run.finish_json(GAME);
    assert_same_game(
        "paced run with an intruder vs pegsim sim",
        &summary,
        &sim_json(1),
    );
    assert_run_gone(&id, "after the paced run");
}
