//! The harness itself: run ids are valid, waits end at their deadline or at the event, and a
//! panicking test leaves no process and no shared memory behind.

use std::collections::BTreeSet;
use std::os::unix::process::ExitStatusExt;
use std::process::Command;
use std::time::{Duration, Instant};

use pegsim_e2e::{
    poll_until, run_leftovers, run_nodes, run_process_alive, run_services, unique_run_id,
    wait_exit, ChildGuard, Run, Signal, ROLES, STARTUP,
};
use pegsim_interfaces::names::valid_run_id;

#[test]
fn run_ids_are_valid_and_distinct() {
    let long = "x".repeat(200);
    for name in ["wiring", "a b/c:d", "", long.as_str(), "iso::side_a"] {
        let id = unique_run_id(name);
        assert!(valid_run_id(&id), "{name:?} gave {id:?}");
        assert!(id.ends_with(&format!("-{}", std::process::id())), "{id}");
    }
    assert_ne!(unique_run_id("a"), unique_run_id("b"));
}

#[test]
fn wait_exit_ends_at_the_deadline_or_at_the_exit() {
    let dir = std::env::temp_dir().join(format!("pegsim-e2e-harness-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut cmd = Command::new("sleep");
    cmd.arg("600");
    let mut child = ChildGuard::spawn("sleep", cmd, &dir);
    let t = Instant::now();
    assert_eq!(wait_exit(&mut child, Duration::from_millis(100)), None);
    assert!(t.elapsed() >= Duration::from_millis(100));
    child.signal(Signal::Kill);
    let status = wait_exit(&mut child, Duration::from_secs(10)).expect("exits on SIGKILL");
    assert_eq!(status.signal(), Some(9));
    drop(child);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A test that panics mid-run kills every process of the run (the launcher's children too)
/// and leaves no node or service of the run.
#[test]
fn a_panicking_test_leaves_nothing_behind() {
    let id = unique_run_id("harness-panic");
    let mut pids = Vec::new();
    let mut logs = None;
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let run = Run::launch(&id, &["--realtime", "--speed", "1", "--seed", "1"]);
        logs = Some(run.log_dir().to_path_buf());
        let want: BTreeSet<String> = ROLES
            .iter()
            .map(|(_, r)| format!("pegsim-{id}-{r}"))
            .collect();
        pids = poll_until(STARTUP, "the six nodes of the run", || {
            let nodes = run_nodes(&id);
            let alive: BTreeSet<String> = nodes
                .iter()
                .filter(|n| n.alive)
                .map(|n| n.name.clone())
                .collect();
            if want.is_subset(&alive) {
                Ok(nodes
                    .iter()
                    .filter(|n| want.contains(&n.name))
                    .map(|n| n.pid)
                    .collect::<Vec<u32>>())
            } else {
                Err(format!("{alive:?}"))
            }
        });
        panic!("deliberate panic with a live run");
    }));
    assert!(result.is_err(), "the closure panics");
    let left: Vec<u32> = pids
        .iter()
        .copied()
        .filter(|p| run_process_alive(*p, &id))
        .collect();
    assert!(left.is_empty(), "processes outlived the panic: {left:?}");
    assert!(
        run_nodes(&id).is_empty() && run_services(&id).is_empty(),
        "the panicked run left {}",
        run_leftovers(&id)
    );
    if let Some(dir) = logs {
        let _ = std::fs::remove_dir_all(dir);
    }
}
