//! Zenoh's threads in a pegsim process (`src/runtime.rs`): pegsim's layout by default, the
//! user's `ZENOH_RUNTIME` read when set, a value Zenoh cannot read refused with an error naming
//! the variable (Zenoh itself would panic), and the TCP links' linger that the layout depends
//! on. Real processes (the crate's test peer), since the variable is read once a process.

mod support;

use std::time::{Duration, Instant};

use pegsim_interfaces::names::ProcessRole;
use pegsim_interfaces::AgentId;
use pegsim_zenoh::{AliveToken, AliveWatcher, Presence};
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
fn a_process_runs_pegsims_thread_layout_unless_zenoh_runtime_says_otherwise() {
    // pegsim's layout (src/runtime.rs): every runtime handed over to `app`.
    let (default, _link) = alive_peer("runtime-default", None);
    let names = thread_names(default.pid());
    assert_eq!(runtimes_with_threads(&names), ["app"], "{names:?}");

    // "()" gives Zenoh's own layout back: five runtimes, two rx workers. (Tokio names a
    // runtime's blocking threads like its workers: at least two.)
    let (zenohs, _link) = alive_peer("runtime-zenohs", Some("()"));
    let names = thread_names(zenohs.pid());
    assert_eq!(
        runtimes_with_threads(&names),
        ["acc", "app", "net", "rx", "tx"],
        "{names:?}"
    );
    assert!(workers(&names, "rx") >= 2, "{names:?}");

    // A user's own choice is read: only rx handed over.
    let (users, _link) = alive_peer("runtime-users", Some("(rx: (handover: app))"));
    let names = thread_names(users.pid());
    assert_eq!(
        runtimes_with_threads(&names),
        ["acc", "app", "net", "tx"],
        "{names:?}"
    );
}

/// Every connected TCP socket of this process: (its fd, SO_LINGER's on/off and seconds).
fn tcp_links_lingers() -> Vec<(i32, i32, i32)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc/self/fd").expect("/proc/self/fd") {
        let Some(fd) = entry
            .ok()
            .and_then(|e| e.file_name().to_str()?.parse::<i32>().ok())
        else {
            continue;
        };
        let mut kind: libc::c_int = 0;
        let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        let mut peer: libc::sockaddr_storage = unsafe { std::mem::zeroed() };
        let mut peer_len = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
        let mut linger = libc::linger {
            l_onoff: 0,
            l_linger: 0,
        };
        let mut linger_len = std::mem::size_of::<libc::linger>() as libc::socklen_t;
        // SAFETY: each call writes at most the length it is given into a local of that size;
        // an fd that is not a socket (or has closed meanwhile) makes the call fail.
        let connected_tcp = unsafe {
            libc::getsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_TYPE,
                (&mut kind as *mut libc::c_int).cast(),
                &mut len,
            ) == 0
                && kind == libc::SOCK_STREAM
                && libc::getpeername(
                    fd,
                    (&mut peer as *mut libc::sockaddr_storage).cast(),
                    &mut peer_len,
                ) == 0
                && [libc::AF_INET, libc::AF_INET6].contains(&(peer.ss_family as libc::c_int))
                && libc::getsockopt(
                    fd,
                    libc::SOL_SOCKET,
                    libc::SO_LINGER,
                    (&mut linger as *mut libc::linger).cast(),
                    &mut linger_len,
                ) == 0
        };
        if connected_tcp {
            found.push((fd, linger.l_onoff, linger.l_linger));
        }
    }
    found
}

#[test]
fn zenohs_tcp_links_close_at_once() {
    // pegsim's layout needs a lost link closed without lingering (src/runtime.rs): this build
    // says so, and both ends of a link between two sessions of this process have SO_LINGER on
    // with 0 s.
    let build = match pegsim_zenoh::runtime::LINKS_CLOSE_AT_ONCE {
        true => "TCP_LINGER_TIMEOUT=0",
        false => "no TCP_LINGER_TIMEOUT=0 (.cargo/config.toml)",
    };
    assert_eq!(build, "TCP_LINGER_TIMEOUT=0", "how this test was built");
    let (endpoint, listening) = listening_session();
    let run = run_id("linger");
    let watcher = AliveWatcher::watch(&listening, &run).expect("watch");
    let connecting = pegsim_zenoh::ZenohArgs::connecting(&endpoint)
        .expect("endpoint")
        .open()
        .expect("session");
    // The connecting session's token reaching the listening one: the link is up, both ends.
    let role = ProcessRole::Agent(AgentId::Evader);
    let _token = AliveToken::declare(&connecting, &run, role).expect("token");
    let deadline = Instant::now() + Duration::from_secs(30);
    let seen = watcher
        .wait_for(role, Presence::Appeared, deadline)
        .expect("watch");
    assert!(seen, "the sessions did not connect in 30 s");
    let links = tcp_links_lingers();
    assert!(links.len() >= 2, "both ends of the link: {links:?}");
    for (fd, on, seconds) in &links {
        assert!(
            *on != 0 && *seconds == 0,
            "fd {fd}: SO_LINGER on={on} {seconds} s (the build's TCP_LINGER_TIMEOUT not in force?)"
        );
    }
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
