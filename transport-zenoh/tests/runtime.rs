//! Zenoh's threads in a pegsim process (`src/runtime.rs`): Zenoh's own layout by default, the
//! user's `ZENOH_RUNTIME` read when set, and a value Zenoh cannot read refused with an error
//! naming the variable (Zenoh itself would panic). Real processes (the crate's test peer), since
//! the variable is read once a process.

mod support;

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::AgentId;
use pegsim_zenoh::{AliveWatcher, Presence};
use support::{args, listening_session, run_id, Proc, PEER};

/// The names of a live process's threads (Zenoh names its runtimes' threads `app-0`, `rx-1`, …).
fn thread_names(pid: u32) -> Vec<String> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).expect("the peer's threads");
    let mut names: Vec<String> = tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim().to_string())
        .collect();
    names.sort();
    names
}

/// The Zenoh runtimes that have threads in the process (`app`, `rx`, …).
fn runtimes_with_threads(names: &[String]) -> Vec<&str> {
    let mut runtimes: Vec<&str> = names
        .iter()
        .filter_map(|n| n.split_once('-'))
        .filter(|(runtime, id)| {
            ["app", "acc", "tx", "rx", "net"].contains(runtime) && id.parse::<u32>().is_ok()
        })
        .map(|(runtime, _)| runtime)
        .collect();
    runtimes.dedup();
    runtimes
}

/// An `alive` peer (it opens a session, declares a token and waits) under `zenoh_runtime`
/// (`None`: the variable removed), connected to a session of this test, once the test has
/// seen its token over that link (so that every runtime of the peer has had work: the link's
/// receiving and sending tasks too); the peer and the test's session.
fn alive_peer(tag: &str, zenoh_runtime: Option<&str>) -> (Proc, zenoh::Session) {
    let run = run_id(tag);
    let (endpoint, session) = listening_session();
    let watcher = AliveWatcher::watch(&session, &run).expect("watch");
    let peer = Proc::start_env(
        tag,
        PEER,
        &args(
            "alive",
            &run,
            &["--zenoh-connect", &endpoint],
            &["--role", "evader"],
        ),
        &[("ZENOH_RUNTIME", zenoh_runtime)],
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let seen = watcher
        .wait_for(
            ProcessRole::Agent(AgentId::Evader),
            Presence::Appeared,
            deadline,
        )
        .expect("watch");
    assert!(seen, "{tag}: the peer's token did not arrive within 30 s");
    (peer, session)
}

/// How many of `names` are workers of `runtime`.
fn workers(names: &[String], runtime: &str) -> usize {
    let prefix = format!("{runtime}-");
    names.iter().filter(|n| n.starts_with(&prefix)).count()
}

#[test]
fn a_process_keeps_zenohs_thread_layout_unless_zenoh_runtime_says_otherwise() {
    // Zenoh's own layout (why pegsim keeps it: src/runtime.rs): five runtimes, two rx
    // workers.
    let (default, _link) = alive_peer("runtime-default", None);
    let names = thread_names(default.pid());
    assert_eq!(
        runtimes_with_threads(&names),
        ["acc", "app", "net", "rx", "tx"],
        "{names:?}"
    );
    // (Tokio names a runtime's blocking threads like its workers: at least two.)
    assert!(workers(&names, "rx") >= 2, "{names:?}");

    // A user's own choice is read: every runtime handed over to two app workers.
    let one_pool = "(app: (worker_threads: 2), acc: (handover: app), tx: (handover: app), \
                    rx: (handover: app), net: (handover: app))";
    let (users, _link) = alive_peer("runtime-users", Some(one_pool));
    let names = thread_names(users.pid());
    assert_eq!(runtimes_with_threads(&names), ["app"], "{names:?}");
    assert!(workers(&names, "app") >= 2, "{names:?}");
}

#[test]
fn a_zenoh_runtime_zenoh_cannot_read_is_an_error_naming_it_not_a_panic() {
    for bad in [
        "",
        "(rx: (worker_threads: banana))",
        "(turbo: (worker_threads: 1))",
    ] {
        let run = run_id("runtime-bad");
        let out = std::process::Command::new(PEER)
            .args(args("alive", &run, &[], &["--role", "evader"]))
            .env("ZENOH_RUNTIME", bad)
            .stdin(std::process::Stdio::null())
            .output()
            .expect("run the peer");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad:?}: the peer ran: {stderr}");
        assert!(
            stderr.contains("ZENOH_RUNTIME") && stderr.contains(&format!("{bad:?}")),
            "{bad:?}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{bad:?}: {stderr}");
    }
}
