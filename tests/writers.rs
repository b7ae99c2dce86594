//! Only a run's own processes drive its robots (issue #14): a forged writer on `cmd/evader`
//! and on `team/up` during a real run is ignored and counted (`foreign_samples`) and the game
//! is the fault-free one; a second process for a live role is refused with exit 2, naming the
//! live process, under both transports and when the role is a user's agent; a hello of another
//! protocol version ends the run at once, naming the role and both versions; and the run's
//! shared memory, iceoryx2 sockets and uds sockets are the user's alone (file modes).

use std::collections::BTreeMap;
use std::os::unix::fs::{FileTypeExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use iceoryx2::prelude::*;
use pegsim_e2e::{
    assert_run_gone, assert_same_game, node_name, poll_until, project_python, repo, run_nodes,
    sim_json, test_node, unique_run_id, wait_service_nodes, Run, TruthMonitor, GAME, ROLES,
    STARTUP,
};
use pegsim_interfaces::names;
use pegsim_interfaces::{AgentId, TeamMessage, WheelCommand, PROTOCOL_VERSION};

/// The pids of the run's six role nodes once all are alive, by node role.
fn six_alive(run_id: &str) -> BTreeMap<String, u32> {
    let prefix = format!("pegsim-{run_id}-");
    poll_until(STARTUP, &format!("the six nodes of run {run_id}"), || {
        let alive: BTreeMap<String, u32> = run_nodes(run_id)
            .into_iter()
            .filter(|n| n.alive)
            .filter_map(|n| Some((n.name.strip_prefix(&prefix)?.to_string(), n.pid)))
            .filter(|(role, _)| ROLES.iter().any(|(_, r)| r == role))
            .collect();
        if alive.len() == ROLES.len() {
            Ok(alive)
        } else {
            Err(format!("alive {alive:?}"))
        }
    })
}

/// `pegsim run` of seed 2, paced (4× real time) so that the test acts while it is live.
fn launch_paced(id: &str, extra: &[&str]) -> Run {
    let mut args = vec!["--seed", "2", "--realtime", "--speed", "4"];
    args.extend_from_slice(extra);
    Run::launch(id, &args)
}

/// A forger's publisher on a run's service, created *before* the run with room for one more
/// writer than the role has (as a program that gets there first could): pegsim's processes
/// open the service all the same, so only the readers' checks of who wrote keep it out.
fn forged_publisher<T: ZeroCopySend + std::fmt::Debug + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
    writers: usize,
) -> iceoryx2::port::publisher::Publisher<ipc::Service, T, ()> {
    let name = ServiceName::new(service).expect("service name");
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .max_publishers(writers + 1)
        .max_subscribers(pegsim_transport::Limits::of(service).subscribers)
        .max_nodes(16)
        .history_size(0)
        .subscriber_max_buffer_size(8)
        .enable_safe_overflow(true)
        .create()
        .unwrap_or_else(|e| panic!("the forger creates {service}: {e:?}"))
        .publisher_builder()
        .create()
        .unwrap_or_else(|e| panic!("the forger's publisher on {service}: {e:?}"))
}

#[test]
fn forged_writers_on_cmd_evader_and_team_up_are_ignored_counted_and_change_nothing() {
    let id = unique_run_id("forged-writers");
    let forger = test_node(&format!("e2e-forger-{id}"));
    let cmd = forged_publisher::<WheelCommand>(&forger, &names::command(&id, AgentId::Evader), 1);
    let team = forged_publisher::<TeamMessage>(&forger, &names::team_up(&id), 3);
    let mut run = Run::launch(&id, &["--seed", "3", "--realtime", "--speed", "8"]);
    let mut monitor = TruthMonitor::open(&id);
    // For every tick it sees, the forger sends the evader a command of that tick that drives
    // it backwards, and pursuer 1's team message of that tick with a pose of its own: taken,
    // either changes the game.
    let mut forged = 0u64;
    let mut last = None;
    poll_until(GAME, "the run to end while forging", || {
        if let Some(tick) = monitor.latest_tick().filter(|&t| Some(t) != last) {
            last = Some(tick);
            let mut c = WheelCommand {
                agent: 0,
                tick,
                left: -0.5,
                right: 0.5,
                ..WheelCommand::default()
            };
            c.memory[0] = 0xff;
            cmd.send_copy(c).expect("forged command");
            let mut m = TeamMessage {
                from: 1,
                tick,
                ..TeamMessage::default()
            };
            m.pose.x = 1.0;
            team.send_copy(m).expect("forged team message");
            forged += 1;
        }
        match run.launcher().try_status() {
            Some(_) => Ok(()),
            None => Err(format!("{forged} forged so far")),
        }
    });
    let report = run.finish_json(GAME);
    assert_same_game("a run with forged writers", &report, &sim_json(3));
    let foreign = &report["foreign_samples"];
    for service in ["cmd/evader", "team/up"] {
        let n = foreign[service].as_u64().unwrap_or(0);
        assert!(
            n > 0 && n <= forged,
            "{service}: {n} foreign samples counted, {forged} forged: {foreign}"
        );
    }
    for service in ["cmd/p1", "cmd/p2", "cmd/p3", "team/down"] {
        assert_eq!(foreign[service], 0, "{service}: {foreign}");
    }
    let stderr = run.launcher().stderr();
    assert!(
        stderr.contains("foreign writer") && stderr.contains(&format!("e2e-forger-{id}")),
        "the world and the coordinator log the forger's node: {stderr}"
    );
    drop((cmd, team, monitor, forger, run));
    assert_run_gone(&id, "after the forged run");
}

/// Start `pegsim-pursuer --id 1` for the live run `id` and check it is refused with exit 2,
/// naming the live pursuer 1's pid.
fn second_pursuer_1_is_refused(id: &str, transport: &str) {
    let live = six_alive(id);
    let out = pegsim_e2e::command(pegsim_e2e::bin("pegsim-pursuer"))
        .args(["--id", "1", "--run-id", id, "--transport", transport])
        .output()
        .expect("start a second pursuer 1");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{transport}: {stderr}");
    let pid = live["p1"];
    assert!(
        stderr.contains(&format!("live process {pid}")),
        "{transport}: the message names the live pursuer 1 ({pid}): {stderr}"
    );
}

/// A program that opens the live run's `cmd/evader` as a second publisher (as in issue #14)
/// gets no port: the service admits one writer, the evader's.
fn a_second_writer_on_cmd_evader_is_refused(id: &str) {
    let service = names::command(id, AgentId::Evader);
    // Once the evader has its port (its node may be up before its services are).
    let both = [node_name(id, "evader"), node_name(id, "world")].into();
    wait_service_nodes(&service, &both, STARTUP);
    let node = test_node(&format!("e2e-stray-{id}"));
    let name = ServiceName::new(&service).expect("service name");
    let opened = node
        .service_builder(&name)
        .publish_subscribe::<WheelCommand>()
        .open()
        .unwrap_or_else(|e| panic!("open {service}: {e:?}"));
    assert_eq!(opened.static_config().max_publishers(), 1, "{service}");
    let second = opened.publisher_builder().create();
    assert!(
        second.is_err(),
        "a second publisher on {service} was created"
    );
}

#[test]
fn a_second_pursuer_1_for_a_live_run_is_refused_with_exit_2_under_every_transport() {
    for transport in ["iceoryx2", "uds"] {
        let id = unique_run_id(&format!("dup-p1-{transport}"));
        let mut run = launch_paced(&id, &["--transport", transport]);
        second_pursuer_1_is_refused(&id, transport);
        if transport == "iceoryx2" {
            a_second_writer_on_cmd_evader_is_refused(&id);
        }
        // The live one played on undisturbed.
        let report = run.finish_json(GAME);
        assert_same_game(
            &format!("{transport}, a duplicate refused"),
            &report,
            &sim_json(2),
        );
        drop(run);
        assert_run_gone(&id, transport);
    }
}

/// `--agent ROLE=<project python> <script><flags>`.
fn python_agent(role: &str, script: &str, flags: &str) -> String {
    format!(
        "{role}={} {}{flags}",
        project_python().display(),
        repo().join(script).display()
    )
}

#[test]
fn a_second_pursuer_1_is_refused_when_a_users_agent_plays_it() {
    let id = unique_run_id("dup-p1-user");
    let agent = python_agent("pursuer1", "examples/python/pursuer.py", "");
    let mut run = launch_paced(&id, &["--agent", &agent]);
    second_pursuer_1_is_refused(&id, "iceoryx2");
    // A second Python pursuer 1 is refused the same way (pegsim_agent's DuplicateRole).
    let live = six_alive(&id)["p1"];
    let out = pegsim_e2e::command(project_python())
        .arg(repo().join("examples/python/pursuer.py"))
        .env("PEGSIM_RUN_ID", &id)
        .env("PEGSIM_ROLE", "pursuer1")
        .output()
        .expect("a second Python pursuer 1");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("live process {live}")), "{stderr}");
    let status = run
        .launcher()
        .expect_exit(GAME, "the run with a user's pursuer 1");
    assert!(status.success(), "{}", run.launcher().stderr());
    drop(run);
    assert_run_gone(&id, "the user's pursuer run");
}

#[test]
fn a_hello_in_another_protocol_version_ends_the_run_at_once_naming_role_and_versions() {
    let id = unique_run_id("wrong-version");
    let agent = python_agent("evader", "tests/python/bad_evader.py", " --wrong-version");
    let mut run = Run::launch(&id, &["--seed", "1", "--agent", &agent]);
    let status = run
        .launcher()
        .expect_exit(GAME, "the run with an evader of another version");
    let stderr = run.launcher().stderr();
    assert!(!status.success(), "{stderr}");
    let theirs = PROTOCOL_VERSION + 1;
    for want in [
        "the world refused evader".to_string(),
        "played by your command".to_string(),
        format!("protocol version {theirs}"),
        format!("this world speaks version {PROTOCOL_VERSION}"),
    ] {
        assert!(stderr.contains(&want), "wants {want:?}: {stderr}");
    }
    // The cause is the refusal, not the start-up timeout's "missing" list.
    assert!(!stderr.contains("start-up timed out"), "{stderr}");
    drop(run);
    assert_run_gone(&id, "the refused run");
}

/// Whether a file's mode keeps other users out: no bits for others; a regular file or a
/// socket none for the group either.
fn owner_only(path: &Path, meta: &std::fs::Metadata) -> Result<(), String> {
    let mode = meta.permissions().mode() & 0o777;
    // This process's user: the owner of its /proc entry.
    let uid = std::fs::metadata("/proc/self").expect("/proc/self").uid();
    let closed = if meta.is_dir() { 0o007 } else { 0o077 };
    if meta.uid() != uid || mode & closed != 0 {
        return Err(format!(
            "{}: user {} mode {mode:o} (kind {:?})",
            path.display(),
            meta.uid(),
            meta.file_type()
        ));
    }
    Ok(())
}

/// The iceoryx2 files (shared memory, sockets, directories) changed since `since`.
fn iceoryx2_files_since(since: SystemTime) -> Vec<(PathBuf, std::fs::Metadata)> {
    let domain = pegsim_e2e::domain();
    let config = domain.config();
    let prefix = config.global.prefix.as_str().to_string();
    let mut found = Vec::new();
    let mut walk = vec![PathBuf::from(config.global.root_path().as_str())];
    while let Some(dir) = walk.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let Ok(meta) = e.metadata() else { continue };
            if meta.is_dir() {
                walk.push(e.path());
            }
            if meta.modified().is_ok_and(|m| m >= since) {
                found.push((e.path(), meta));
            }
        }
    }
    for e in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        let named = e.file_name().to_string_lossy().starts_with(&prefix);
        if let (true, Ok(meta)) = (named, e.metadata()) {
            if meta.modified().is_ok_and(|m| m >= since) {
                found.push((e.path(), meta));
            }
        }
    }
    found
}

#[test]
fn the_runs_shared_memory_and_sockets_are_the_users_alone() {
    let since = SystemTime::now() - std::time::Duration::from_secs(1);
    let id = unique_run_id("file-modes");
    let mut run = launch_paced(&id, &["--transport", "uds"]);
    six_alive(&id);
    // The uds sockets: in a directory only the user may enter, both listening.
    let dir = pegsim_transport::uds::socket_dir();
    let sockets: Vec<PathBuf> = ["world", "coordinator"]
        .iter()
        .map(|w| pegsim_transport::uds::socket_path(&id, w))
        .collect();
    poll_until(STARTUP, "the run's two sockets", || {
        match sockets.iter().all(|s| s.exists()) {
            true => Ok(()),
            false => Err(format!("{sockets:?}")),
        }
    });
    let meta = std::fs::symlink_metadata(&dir).expect("the socket directory");
    assert!(meta.is_dir());
    assert_eq!(
        meta.permissions().mode() & 0o777,
        0o700,
        "{}",
        dir.display()
    );
    for s in &sockets {
        let meta = std::fs::symlink_metadata(s).expect("socket");
        assert!(meta.file_type().is_socket(), "{}", s.display());
        owner_only(s, &meta).expect("a socket of the run");
    }
    // Shared memory, event sockets and their directories, of this run and any other pegsim
    // run meanwhile: all created by pegsim's processes with the same configuration.
    let files = iceoryx2_files_since(since);
    assert!(
        files
            .iter()
            .any(|(p, m)| m.is_file() && p.starts_with("/dev/shm")),
        "the run has shared memory: {files:?}"
    );
    // But one: iceoryx2's global management segment of the domain (a node counter, made with
    // the domain's first node and never removed), which iceoryx2 opens to every user on
    // purpose (docs/threat-model.md). The test's domain is new, so it was made just now.
    let suffix = pegsim_e2e::domain()
        .config()
        .global
        .node
        .global_mgmt_suffix
        .to_string();
    let open: Vec<String> = files
        .iter()
        .filter(|(p, _)| !p.to_string_lossy().ends_with(&suffix))
        .filter_map(|(p, m)| owner_only(p, m).err())
        .collect();
    assert!(open.is_empty(), "open to other users: {open:#?}");
    let report = run.finish_json(GAME);
    assert_same_game("the uds run", &report, &sim_json(2));
    drop(run);
    assert_run_gone(&id, "the file-modes run");
    assert!(
        sockets.iter().all(|s| !s.exists()),
        "the sockets are removed with the run"
    );
}

#[test]
fn over_uds_a_first_command_of_another_version_ends_the_run_at_once() {
    let id = unique_run_id("uds-wrong-version");
    let mut run = Run::new(&id);
    let common = ["--run-id", id.as_str(), "--transport", "uds"];
    let mut world = pegsim_e2e::command(pegsim_e2e::bin("pegsim-world"));
    world.args(common).args(["--seed", "1"]);
    run.spawn("world", world);
    let mut coordinator = pegsim_e2e::command(pegsim_e2e::bin("pegsim-coordinator"));
    coordinator.args(common);
    run.spawn("coordinator", coordinator);
    for n in 1..=3 {
        let mut p = pegsim_e2e::command(pegsim_e2e::bin("pegsim-pursuer"));
        p.args(common).args(["--id", &n.to_string()]);
        run.spawn(&format!("pursuer{n}"), p);
    }
    // The evader is this test, on the world's real socket: it reads observation 0 and answers
    // in the next protocol version.
    let socket = pegsim_transport::uds::socket_path(&id, "world");
    let mut conn = pegsim_transport::uds::connect(&socket, 0, "world", STARTUP).expect("connect");
    let obs = conn
        .recv::<pegsim_interfaces::Observation>()
        .expect("observation 0")
        .expect("not closed");
    assert_eq!(obs.tick, 0);
    let theirs = PROTOCOL_VERSION + 1;
    conn.send(&WheelCommand {
        version: theirs,
        agent: 0,
        tick: 0,
        ..WheelCommand::default()
    })
    .expect("send");
    let world = run.proc("world");
    let status = world.expect_exit(GAME, "the world refusing the evader");
    assert_eq!(status.code(), Some(4), "{}", world.stderr());
    let refusal: serde_json::Value =
        serde_json::from_str(world.stdout().trim()).expect("one JSON line");
    assert_eq!(refusal["refused_role"], "evader", "{refusal}");
    let reason = refusal["reason"].as_str().unwrap_or_default();
    assert!(
        reason.contains(&format!("protocol version {theirs}"))
            && reason.contains(&format!("speaks version {PROTOCOL_VERSION}")),
        "{reason}"
    );
    drop(conn);
    drop(run);
    assert_run_gone(&id, "the refused uds run");
}
