//! The harness of pegsim's end-to-end tests (`tests/*.rs`): they start the real process
//! binaries (`pegsim`, `pegsim-world`, `pegsim-coordinator`, `pegsim-pursuer`,
//! `pegsim-evader`) and look at what they do over iceoryx2 from the outside.
//!
//! - [`bin`] finds a binary in the target profile directory of the running test;
//! - [`unique_run_id`] gives every test its own run id, so tests running side by side (and
//!   other people's runs on the same machine) never meet;
//! - [`ChildGuard`] and [`Run`] start processes and kill them (and everything they started)
//!   when dropped, so no process outlives its test, even when the test panics;
//! - [`wait_exit`] waits for a process to end with a deadline, blocking on the exit itself
//!   (no sleeping); [`poll_until`] waits with a deadline for a condition that has no event to
//!   block on (e.g. "the service now lists 6 nodes");
//! - [`service_nodes`], [`run_services`], [`run_nodes`] list what iceoryx2 knows about a run,
//!   with the same [`pegsim_transport::config`] every pegsim process uses;
//! - [`sim_json`] and [`run_json`] run the CLI and parse the one JSON object it prints;
//! - [`TruthMonitor`] follows a live run's ground truth (to act "mid-game"), and [`test_node`]
//!   gives a test its own iceoryx2 node; both observe without cleaning up dead nodes
//!   ([`observer_config`]), so they never hide what pegsim's processes failed to clean up.
//!
//! The binaries are NOT built by `cargo test -p pegsim-e2e` (Cargo builds the binaries of the
//! package under test only): `cargo test --workspace` builds them, or `cargo build --workspace
//! --bins` before `cargo test -p pegsim-e2e`. A missing binary is a test failure that says so.
//!
//! Every wait has a deadline, and a deadline failure says what it waited for and what it saw
//! last. Nothing here sleeps to synchronise: processes are waited for by blocking on their
//! exit; only [`poll_until`] re-checks a condition at a short interval, and it ends as soon as
//! the condition holds.

#![warn(missing_docs)]

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::fs;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, OnceLock};
use std::time::{Duration, Instant, SystemTime};

use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;
use pegsim_interfaces::{names, GroundTruth};
use pegsim_transport::IpcNode;

pub use serde_json::Value;

/// The six processes of a run: (role in `pegsim run`'s `processes` list, role in the node
/// name `pegsim-<run-id>-<role>`), in the order the launcher starts them.
pub const ROLES: [(&str, &str); 6] = [
    ("world", "world"),
    ("coordinator", "coordinator"),
    ("pursuer1", "p1"),
    ("pursuer2", "p2"),
    ("pursuer3", "p3"),
    ("evader", "evader"),
];

/// The agents' names in service and node names.
pub const AGENTS: [&str; 4] = ["p1", "p2", "p3", "evader"];

/// How long a process may take to start and attach to its services (generous: it only bounds a
/// hang; a healthy run is attached in well under a second).
pub const STARTUP: Duration = Duration::from_secs(20);

/// How long a whole unpaced game (or a paced one in the tests here) may take before the test
/// calls it a hang. A healthy one takes a few seconds.
pub const GAME: Duration = Duration::from_secs(60);

/// How long a process may take to exit once told to (a signal, its parent gone, game over).
pub const EXIT: Duration = Duration::from_secs(10);

/// The interval at which [`poll_until`] re-checks its condition.
pub const POLL_INTERVAL: Duration = Duration::from_millis(10);

// ---------------------------------------------------------------------------------------------
// Binaries and run ids

/// The path of the workspace binary `name` (e.g. `"pegsim"`, `"pegsim-world"`) in the target
/// profile directory of the running test (`target/<profile>/`; the test itself runs from
/// `target/<profile>/deps/`).
///
/// # Panics
/// If the binary is not there, with a message saying how to build it.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe()
        .unwrap_or_else(|e| panic!("cannot find the running test executable: {e}"));
    let mut dir = exe
        .parent()
        .unwrap_or_else(|| panic!("{} has no parent directory", exe.display()))
        .to_path_buf();
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.pop();
    }
    let path = dir.join(name);
    if path.is_file() {
        warn_if_stale(&path);
    } else {
        panic!(
            "the end-to-end tests need the binary {name}, which is not at {}: build the \
             workspace's binaries first (`cargo test --workspace` does; with `cargo test -p \
             pegsim-e2e` run `cargo build --workspace --bins` before, in the same profile)",
            path.display()
        );
    }
    path
}

/// The newest source file (`*.rs`, `Cargo.toml`) of the workspace's packages, and its time.
fn newest_source() -> Option<&'static (SystemTime, PathBuf)> {
    fn walk(dir: &Path, best: &mut Option<(SystemTime, PathBuf)>) {
        let Ok(entries) = fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            let Ok(meta) = e.metadata() else { continue };
            if meta.is_dir() {
                if path.file_name().is_some_and(|n| n != "target") {
                    walk(&path, best);
                }
            } else if path.extension().is_some_and(|x| x == "rs")
                || path.file_name().is_some_and(|n| n == "Cargo.toml")
            {
                if let Ok(t) = meta.modified() {
                    if best.as_ref().is_none_or(|(b, _)| t > *b) {
                        *best = Some((t, path));
                    }
                }
            }
        }
    }
    static NEWEST: OnceLock<Option<(SystemTime, PathBuf)>> = OnceLock::new();
    NEWEST
        .get_or_init(|| {
            let root = Path::new(env!("CARGO_MANIFEST_DIR"));
            let mut best = None;
            for dir in ["interfaces", "geometry", "transport", "services"] {
                walk(&root.join(dir), &mut best);
            }
            best
        })
        .as_ref()
}

/// Say on stderr (shown with a failing test's output) if `binary` is older than the newest
/// source of the workspace: `cargo test -p pegsim-e2e` does not rebuild it.
fn warn_if_stale(binary: &Path) {
    let built = fs::metadata(binary).and_then(|m| m.modified());
    if let (Ok(built), Some((newest, source))) = (built, newest_source()) {
        if built < *newest {
            eprintln!(
                "pegsim-e2e: warning: {} is older than {}; it may be stale (rebuild with \
                 `cargo build --workspace --bins`, or run `cargo test --workspace`)",
                binary.display(),
                source.display()
            );
        }
    }
}

/// A run id of its own for test `test`: the test name (characters a run id may not hold become
/// `_`) and this process's id, e.g. `wiring-4242`; always valid per
/// [`names::valid_run_id`].
pub fn unique_run_id(test: &str) -> String {
    let pid = std::process::id().to_string();
    let room = 64 - pid.len() - 1;
    let mut stem: String = test
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(room)
        .collect();
    if stem.is_empty() {
        stem.push('t');
    }
    let id = format!("{stem}-{pid}");
    assert!(names::valid_run_id(&id), "run id {id:?} is not valid");
    id
}

/// The node name of `role` (`world`, `coordinator`, `p1`…, `evader`) in run `run_id`.
pub fn node_name(run_id: &str, role: &str) -> String {
    format!("pegsim-{run_id}-{role}")
}

/// The node names of the six processes of run `run_id`.
pub fn run_node_names(run_id: &str) -> BTreeSet<String> {
    ROLES.iter().map(|(_, r)| node_name(run_id, r)).collect()
}

// ---------------------------------------------------------------------------------------------
// Processes

/// A signal the harness sends (through `kill(1)`: the standard library sends only SIGKILL, and
/// only to its own children).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// SIGINT (Ctrl-C): pegsim's processes end cleanly on it.
    Int,
    /// SIGTERM: pegsim's processes end cleanly on it.
    Term,
    /// SIGKILL: no clean-up at all.
    Kill,
}

impl Signal {
    fn name(self) -> &'static str {
        match self {
            Signal::Int => "INT",
            Signal::Term => "TERM",
            Signal::Kill => "KILL",
        }
    }

    /// The signal's number on Linux.
    pub fn number(self) -> i32 {
        match self {
            Signal::Int => 2,
            Signal::Term => 15,
            Signal::Kill => 9,
        }
    }
}

/// Send `signal` to each pid in `targets` (a negative number is a process group).
pub fn send_signal(targets: &[i64], signal: Signal) -> Result<(), String> {
    if targets.is_empty() {
        return Ok(());
    }
    let out = Command::new("kill")
        .args(["-s", signal.name(), "--"])
        .args(targets.iter().map(i64::to_string))
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run kill(1): {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "kill -s {} {targets:?}: {}",
            signal.name(),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// What `/proc/<pid>/stat` says of a process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProcStat {
    /// Its pid.
    pub pid: u32,
    /// Its executable's name (at most 15 characters).
    pub comm: String,
    /// `R`, `S`, `D`, `T`, `Z` (zombie: exited, not yet reaped), `X` (dead)…
    pub state: char,
    /// Its parent's pid.
    pub ppid: u32,
    /// Its process group.
    pub pgrp: u32,
}

impl ProcStat {
    /// Whether the process is still running (not a zombie, not dead).
    pub fn running(&self) -> bool {
        !matches!(self.state, 'Z' | 'X' | 'x')
    }
}

/// `/proc/<pid>/stat`, if the process exists.
pub fn proc_stat(pid: u32) -> Option<ProcStat> {
    let text = fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid pgrp ..."; comm may hold spaces and parentheses.
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let comm = text[open + 1..close].to_string();
    let mut rest = text[close + 1..].split_whitespace();
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    let pgrp = rest.next()?.parse().ok()?;
    Some(ProcStat {
        pid,
        comm,
        state,
        ppid,
        pgrp,
    })
}

/// Every process on the machine (that can be read), from `/proc`.
pub fn all_processes() -> Vec<ProcStat> {
    let Ok(dir) = fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse::<u32>().ok())
        .filter_map(proc_stat)
        .collect()
}

/// The running (non-zombie) children of `pid`, sorted.
pub fn children_of(pid: u32) -> Vec<u32> {
    let mut v: Vec<u32> = all_processes()
        .into_iter()
        .filter(|p| p.ppid == pid && p.running())
        .map(|p| p.pid)
        .collect();
    v.sort_unstable();
    v
}

/// The running (non-zombie) members of process group `pgrp`.
pub fn group_members(pgrp: u32) -> Vec<u32> {
    all_processes()
        .into_iter()
        .filter(|p| p.pgrp == pgrp && p.running())
        .map(|p| p.pid)
        .collect()
}

/// One line per running member of process group `pgrp`: pid, name, state, kernel wait
/// channel, CPU time (for the message of a timeout: who waits on what, who spins).
pub fn group_report(pgrp: u32) -> String {
    let mut out = String::new();
    for p in all_processes().into_iter().filter(|p| p.pgrp == pgrp) {
        let wchan = fs::read_to_string(format!("/proc/{}/wchan", p.pid)).unwrap_or_default();
        let cpu = fs::read_to_string(format!("/proc/{}/stat", p.pid))
            .ok()
            .and_then(|t| {
                let rest = t
                    .get(t.rfind(')')? + 2..)?
                    .split_whitespace()
                    .collect::<Vec<_>>();
                Some(format!("utime={} stime={}", rest.get(11)?, rest.get(12)?))
            })
            .unwrap_or_default();
        let args = proc_cmdline(p.pid).unwrap_or_default().join(" ");
        let _ = writeln!(
            out,
            "  pid {} {} state {} wchan {wchan} {cpu}: {args}",
            p.pid, p.comm, p.state
        );
    }
    if out.is_empty() {
        out.push_str("  (none running)");
    }
    out
}

/// The command line of `pid`, if it exists.
pub fn proc_cmdline(pid: u32) -> Option<Vec<String>> {
    let raw = fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    Some(
        raw.split(|&b| b == 0)
            .filter(|s| !s.is_empty())
            .map(|s| String::from_utf8_lossy(s).into_owned())
            .collect(),
    )
}

/// Whether `pid` is a running (non-zombie) process of run `run_id` (its command line holds
/// `--run-id <run_id>`; a pid reused by an unrelated process does not count).
pub fn run_process_alive(pid: u32, run_id: &str) -> bool {
    proc_stat(pid).is_some_and(|s| s.running())
        && proc_cmdline(pid).is_some_and(|args| {
            args.windows(2)
                .any(|w| w[0] == "--run-id" && w[1] == run_id)
        })
}

/// How a process ended, in words.
pub fn describe_status(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("was killed by signal {s}"),
        _ => format!("ended ({status:?})"),
    }
}

static SEQ: AtomicUsize = AtomicUsize::new(0);

/// A fresh directory for the stdout/stderr files of processes labelled `label`.
fn log_dir(label: &str) -> PathBuf {
    let dir = std::env::temp_dir().join("pegsim-e2e").join(format!(
        "{}-{}-{}",
        file_label(label),
        std::process::id(),
        SEQ.fetch_add(1, Ordering::Relaxed)
    ));
    if let Err(e) = fs::create_dir_all(&dir) {
        panic!("cannot create the log directory {}: {e}", dir.display());
    }
    dir
}

fn file_label(label: &str) -> String {
    label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A process started by a test, killed when dropped.
///
/// The process runs in a process group of its own, and stdout and stderr go to files (read
/// them with [`ChildGuard::stdout`] and [`ChildGuard::stderr`]; no pipe can fill up and block
/// it). A thread blocks in `wait()` for it and hands its exit status over a channel, which is
/// what [`wait_exit`] blocks on.
///
/// Dropping the guard SIGKILLs whatever is still running in its process group (the process
/// and everything it started, even what was re-parented after its parent died), reaps the
/// process, and, if it had to kill anything, removes the stale iceoryx2 resources that the
/// killed processes left if their run is now wholly dead
/// ([`pegsim_transport::cleanup_abandoned_runs`]; a [`Run`] cleans its own run's on drop), so
/// that a failed test leaves neither processes nor shared memory behind, and never cleans up
/// a dead process of another test's live run.
pub struct ChildGuard {
    label: String,
    pid: u32,
    exited: mpsc::Receiver<std::io::Result<ExitStatus>>,
    status: Option<ExitStatus>,
    stdout: PathBuf,
    stderr: PathBuf,
}

impl ChildGuard {
    /// Start `cmd` (stdin is /dev/null); its output goes to `<log_dir>/<label>.stdout` and
    /// `.stderr`.
    ///
    /// # Panics
    /// If it cannot be started.
    pub fn spawn(label: &str, mut cmd: Command, log_dir: &Path) -> ChildGuard {
        let stdout = log_dir.join(format!("{}.stdout", file_label(label)));
        let stderr = log_dir.join(format!("{}.stderr", file_label(label)));
        let file = |p: &Path| {
            fs::File::create(p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()))
        };
        cmd.stdin(Stdio::null())
            .stdout(file(&stdout))
            .stderr(file(&stderr))
            .process_group(0);
        let mut child = cmd
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {label} ({cmd:?}): {e}"));
        let pid = child.id();
        let (tx, exited) = mpsc::channel();
        std::thread::Builder::new()
            .name(format!("wait-{pid}"))
            .spawn(move || {
                let _ = tx.send(child.wait());
            })
            .unwrap_or_else(|e| panic!("cannot start the thread that waits for {label}: {e}"));
        ChildGuard {
            label: label.to_string(),
            pid,
            exited,
            status: None,
            stdout,
            stderr,
        }
    }

    /// The label it was started with.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.pid
    }

    fn take(&mut self, got: std::io::Result<ExitStatus>) -> ExitStatus {
        match got {
            Ok(s) => {
                self.status = Some(s);
                s
            }
            Err(e) => panic!("waiting for {} (pid {}) failed: {e}", self.label, self.pid),
        }
    }

    /// Its exit status if it has ended, without waiting.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Ok(got) = self.exited.try_recv() {
                self.take(got);
            }
        }
        self.status
    }

    /// Block until it exits, for at most `deadline`; `None` if it is still running then. The
    /// wait blocks on the exit itself (a channel fed by the thread in `wait()`), not on sleeps.
    pub fn wait_exit(&mut self, deadline: Duration) -> Option<ExitStatus> {
        if self.status.is_none() {
            match self.exited.recv_timeout(deadline) {
                Ok(got) => {
                    self.take(got);
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => panic!(
                    "the thread waiting for {} (pid {}) ended without a status",
                    self.label, self.pid
                ),
            }
        }
        self.status
    }

    /// Wait as [`ChildGuard::wait_exit`] does, and panic if it does not exit within
    /// `deadline`, saying it waited for `what` and showing its stderr.
    pub fn expect_exit(&mut self, deadline: Duration, what: &str) -> ExitStatus {
        match self.wait_exit(deadline) {
            Some(s) => s,
            None => panic!(
                "{} (pid {}) did not exit within {deadline:?} ({what}); its processes:\n{}\n\
                 stderr:\n{}",
                self.label,
                self.pid,
                group_report(self.pid),
                tail(&self.stderr(), 40)
            ),
        }
    }

    /// Wait for it to exit (see [`ChildGuard::expect_exit`]) and panic unless it exited with
    /// code 0.
    pub fn expect_success(&mut self, deadline: Duration, what: &str) {
        let status = self.expect_exit(deadline, what);
        if !status.success() {
            panic!(
                "{} (pid {}) {} ({what}); stderr:\n{}",
                self.label,
                self.pid,
                describe_status(status),
                tail(&self.stderr(), 40)
            );
        }
    }

    /// Send it `signal` (it only; not its process group).
    ///
    /// # Panics
    /// If it has been reaped already (its pid may be someone else's now) or `kill` fails.
    pub fn signal(&mut self, signal: Signal) {
        if let Some(s) = self.try_status() {
            panic!(
                "cannot send SIG{} to {} (pid {}): it already {}",
                signal.name(),
                self.label,
                self.pid,
                describe_status(s)
            );
        }
        if let Err(e) = send_signal(&[i64::from(self.pid)], signal) {
            panic!("signalling {}: {e}", self.label);
        }
    }

    /// What it wrote on stdout so far.
    pub fn stdout(&self) -> String {
        fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    /// What it wrote on stderr so far (its children write there too unless redirected).
    pub fn stderr(&self) -> String {
        fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// SIGKILL whatever of its process group still runs (it, and what it started) and reap
    /// it; true if anything was still running. Never panics (it runs in `drop`, maybe while
    /// a test panics). The stale iceoryx2 resources of what it killed are left to the caller
    /// (dropping the guard removes them).
    pub fn kill(&mut self) -> bool {
        let running = self.try_status().is_none();
        let members = group_members(self.pid);
        if !running && members.is_empty() {
            return false;
        }
        let _ = send_signal(&[-i64::from(self.pid)], Signal::Kill);
        if running {
            let _ = self.wait_exit(EXIT);
        }
        // Members that are not our children are reaped by whoever adopted them; they are
        // gone as far as iceoryx2 is concerned as soon as they are zombies.
        let _ = try_poll_until(EXIT, || {
            let left = group_members(self.pid);
            if left.is_empty() {
                Ok(())
            } else {
                Err(format!("{left:?}"))
            }
        });
        true
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if self.kill() {
            pegsim_transport::cleanup_abandoned_runs();
        }
    }
}

/// Block until `child` exits, for at most `deadline`; `None` if it is still running then.
/// No sleeping: see [`ChildGuard::wait_exit`].
pub fn wait_exit(child: &mut ChildGuard, deadline: Duration) -> Option<ExitStatus> {
    child.wait_exit(deadline)
}

/// The last `n` lines of `text`.
pub fn tail(text: &str, n: usize) -> String {
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// How to start the six processes of a run directly (as `pegsim run` does, see
/// `launcher::spawn`), without the launcher.
#[derive(Debug, Clone)]
pub struct Direct<'a> {
    /// `--seed` of the world.
    pub seed: u64,
    /// `--wait` of every process.
    pub wait: &'a str,
    /// `--deadline-ms` of the world and the coordinator.
    pub deadline_ms: u64,
    /// `--realtime --speed X` of the world, if paced.
    pub realtime_speed: Option<f64>,
    /// More flags of the evader (e.g. `--corrupt nan`).
    pub evader_args: &'a [&'a str],
}

impl Default for Direct<'_> {
    fn default() -> Self {
        Direct {
            seed: 1,
            wait: "block",
            deadline_ms: 5000,
            realtime_speed: None,
            evader_args: &[],
        }
    }
}

/// The processes of one run id: a launcher (`pegsim run`, [`Run::launch`]), the six process
/// binaries started directly ([`Run::direct`]), or anything added with [`Run::spawn`].
///
/// Dropping it kills whatever still runs (see [`ChildGuard`]). Its processes' output files are
/// removed on drop, unless the test is panicking (then the panic message names them).
pub struct Run {
    /// The run id.
    pub run_id: String,
    log_dir: PathBuf,
    procs: Vec<ChildGuard>,
}

impl Run {
    /// A run with no process yet.
    pub fn new(run_id: &str) -> Run {
        Run {
            run_id: run_id.to_string(),
            log_dir: log_dir(run_id),
            procs: Vec::new(),
        }
    }

    /// Start `cmd` as part of this run, labelled `label`.
    pub fn spawn(&mut self, label: &str, cmd: Command) -> &mut ChildGuard {
        let guard = ChildGuard::spawn(label, cmd, &self.log_dir);
        self.procs.push(guard);
        let last = self.procs.len() - 1;
        &mut self.procs[last]
    }

    /// Start `pegsim run --run-id <run_id> --json <args>` (labelled `launcher`).
    pub fn launch(run_id: &str, args: &[&str]) -> Run {
        let mut run = Run::new(run_id);
        let mut cmd = Command::new(bin("pegsim"));
        cmd.args(["run", "--run-id", run_id, "--json"]).args(args);
        run.spawn("launcher", cmd);
        run
    }

    /// Start the six process binaries of a run directly, with the flags `pegsim run` gives
    /// them, labelled with their [`ROLES`] (`world`, `coordinator`, `pursuer1`…, `evader`).
    pub fn direct(run_id: &str, how: &Direct<'_>) -> Run {
        let mut run = Run::new(run_id);
        let common = |cmd: &mut Command| {
            cmd.args(["--run-id", run_id, "--wait", how.wait]);
        };
        let deadline = how.deadline_ms.to_string();
        let mut world = Command::new(bin("pegsim-world"));
        common(&mut world);
        world.args([
            "--scenario",
            "paper",
            "--seed",
            &how.seed.to_string(),
            "--deadline-ms",
            &deadline,
        ]);
        if let Some(speed) = how.realtime_speed {
            world.args(["--realtime", "--speed", &speed.to_string()]);
        }
        run.spawn("world", world);
        let mut coordinator = Command::new(bin("pegsim-coordinator"));
        common(&mut coordinator);
        coordinator.args(["--deadline-ms", &deadline]);
        run.spawn("coordinator", coordinator);
        for id in 1..=3 {
            let mut p = Command::new(bin("pegsim-pursuer"));
            common(&mut p);
            p.args(["--id", &id.to_string()]);
            run.spawn(&format!("pursuer{id}"), p);
        }
        let mut evader = Command::new(bin("pegsim-evader"));
        common(&mut evader);
        evader.args(how.evader_args);
        run.spawn("evader", evader);
        run
    }

    /// The directory holding its processes' stdout and stderr files.
    pub fn log_dir(&self) -> &Path {
        &self.log_dir
    }

    /// Every process, in the order started.
    pub fn procs(&mut self) -> &mut [ChildGuard] {
        &mut self.procs
    }

    /// The process labelled `label`.
    ///
    /// # Panics
    /// If there is none.
    pub fn proc(&mut self, label: &str) -> &mut ChildGuard {
        let known: Vec<String> = self.procs.iter().map(|c| c.label.clone()).collect();
        self.procs
            .iter_mut()
            .find(|c| c.label == label)
            .unwrap_or_else(|| panic!("run has no process {label:?}; it has {known:?}"))
    }

    /// The launcher of a [`Run::launch`]ed run.
    pub fn launcher(&mut self) -> &mut ChildGuard {
        self.proc("launcher")
    }

    /// (label, pid) of every process.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.procs
            .iter()
            .map(|c| (c.label.clone(), c.pid))
            .collect()
    }

    /// Wait for the launcher to exit with code 0 within `deadline` and parse the one JSON
    /// object it printed.
    ///
    /// # Panics
    /// On a timeout, a failure or anything but one JSON object, with its stderr.
    pub fn finish_json(&mut self, deadline: Duration) -> Value {
        let run_id = self.run_id.clone();
        let launcher = self.launcher();
        launcher.expect_success(deadline, &format!("the game of run {run_id}"));
        parse_one_json(&launcher.stdout(), &format!("pegsim run --run-id {run_id}"))
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // Each guard kills its own process group: a launcher's takes its children too.
        let mut killed = false;
        for p in &mut self.procs {
            killed |= p.kill();
        }
        self.procs.clear();
        if killed {
            // Remove what the killed processes left. Another process of the domain may be
            // cleaning the same dead nodes at the same moment, so check, and retry.
            let run_id = self.run_id.clone();
            let _ = try_poll_until(EXIT, || {
                pegsim_transport::cleanup_run_dead_nodes(&run_id);
                if run_nodes(&run_id).is_empty() && run_services(&run_id).is_empty() {
                    Ok(())
                } else {
                    Err(run_leftovers(&run_id))
                }
            });
        }
        if std::thread::panicking() {
            eprintln!(
                "pegsim-e2e: the output of run {} is kept in {}",
                self.run_id,
                self.log_dir.display()
            );
        } else {
            let _ = fs::remove_dir_all(&self.log_dir);
        }
    }
}

/// Parse `text` as exactly one JSON object (what `pegsim ... --json` prints).
///
/// # Panics
/// If it is not, naming `what` and showing the text.
pub fn parse_one_json(text: &str, what: &str) -> Value {
    match serde_json::from_str::<Value>(text.trim()) {
        Ok(v) if v.is_object() => v,
        Ok(v) => panic!("{what} printed JSON that is not an object: {v}"),
        Err(e) => panic!("{what} did not print one JSON object ({e}); stdout:\n{text}"),
    }
}

/// `pegsim sim --seed <seed> --json`: the in-process game's summary.
///
/// # Panics
/// If it fails, takes longer than [`GAME`], or prints anything but one JSON object.
pub fn sim_json(seed: u64) -> Value {
    sim_json_with(seed, &[])
}

/// `pegsim sim --seed <seed> --json <extra_args>` (e.g. `--scenario FILE`).
///
/// # Panics
/// As [`sim_json`].
pub fn sim_json_with(seed: u64, extra_args: &[&str]) -> Value {
    let dir = log_dir(&format!("sim-{seed}"));
    let mut cmd = Command::new(bin("pegsim"));
    cmd.args(["sim", "--seed", &seed.to_string(), "--json"]);
    cmd.args(extra_args);
    let what = format!("pegsim sim --seed {seed} {}", extra_args.join(" "));
    let mut child = ChildGuard::spawn("sim", cmd, &dir);
    child.expect_success(GAME, &what);
    let v = parse_one_json(&child.stdout(), &what);
    drop(child);
    let _ = fs::remove_dir_all(&dir);
    v
}

/// `pegsim run --seed <seed> --run-id <run_id> --json <extra_args>`: the process-per-robot
/// game's summary (with `processes` and `run_id`).
///
/// # Panics
/// If it fails, takes longer than [`GAME`], or prints anything but one JSON object.
pub fn run_json(seed: u64, run_id: &str, extra_args: &[&str]) -> Value {
    let seed = seed.to_string();
    let mut args = vec!["--seed", seed.as_str()];
    args.extend_from_slice(extra_args);
    Run::launch(run_id, &args).finish_json(GAME)
}

/// Panic unless `got` and `want` (two summaries) are the same game: the same
/// `trajectory_hash`, `outcome` and `ticks`. `what` says which two they are.
pub fn assert_same_game(what: &str, got: &Value, want: &Value) {
    for key in ["trajectory_hash", "outcome", "ticks"] {
        assert!(
            want.get(key).is_some_and(|v| !v.is_null()),
            "{what}: the reference summary has no {key}: {want}"
        );
        assert_eq!(
            got.get(key),
            want.get(key),
            "{what}: {key} differs\n got: {got}\nwant: {want}"
        );
    }
}

/// The `processes` list of a `pegsim run` summary, as (role, pid).
///
/// # Panics
/// If it is missing or malformed.
pub fn processes(summary: &Value) -> Vec<(String, u32)> {
    let list = summary
        .get("processes")
        .and_then(Value::as_array)
        .unwrap_or_else(|| panic!("the summary has no processes list: {summary}"));
    list.iter()
        .map(|p| {
            let role = p.get("role").and_then(Value::as_str);
            let pid = p.get("pid").and_then(Value::as_u64);
            match (role, pid) {
                (Some(r), Some(pid)) => (
                    r.to_string(),
                    u32::try_from(pid).unwrap_or_else(|_| panic!("pid {pid} out of range")),
                ),
                _ => panic!("malformed process entry {p} in {summary}"),
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Waiting on conditions

/// Wait for `check` to return `Ok`, for at most `deadline`, and return its value.
///
/// This waits on a *condition* with a deadline, never for a fixed time: it returns as soon as
/// the condition holds. It is for conditions that have no event to block on (e.g. "the
/// service now lists 6 nodes"); it re-checks every [`POLL_INTERVAL`]. `check` returns
/// `Err(what it sees now)`, which the failure message shows.
///
/// # Panics
/// At the deadline: "timed out after … waiting for `<what>`; last seen: …".
#[track_caller]
pub fn poll_until<T>(
    deadline: Duration,
    what: &str,
    check: impl FnMut() -> Result<T, String>,
) -> T {
    match try_poll_until(deadline, check) {
        Ok(v) => v,
        Err(last) => panic!("timed out after {deadline:?} waiting for {what}; last seen: {last}"),
    }
}

/// [`poll_until`] without the panic: `Err(last thing seen)` at the deadline. `check` runs at
/// least once.
pub fn try_poll_until<T>(
    deadline: Duration,
    mut check: impl FnMut() -> Result<T, String>,
) -> Result<T, String> {
    let end = Instant::now() + deadline;
    loop {
        let last = match check() {
            Ok(v) => return Ok(v),
            Err(seen) => seen,
        };
        let now = Instant::now();
        if now >= end {
            return Err(last);
        }
        std::thread::sleep(POLL_INTERVAL.min(end - now));
    }
}

// ---------------------------------------------------------------------------------------------
// What iceoryx2 knows

/// A node iceoryx2 lists.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct NodeInfo {
    /// Its name (`pegsim-<run-id>-<role>` for pegsim's processes).
    pub name: String,
    /// The pid of the process that created it.
    pub pid: u32,
    /// Alive, or dead (its process died without removing it; its resources are stale).
    pub alive: bool,
}

fn node_info(state: &NodeState<ipc::Service>) -> Option<NodeInfo> {
    let (alive, details) = match state {
        NodeState::Alive(v) => (true, v.details()),
        NodeState::Dead(v) => (false, v.details()),
        // No details to attribute them by (another user's, or half created/removed).
        NodeState::Inaccessible(_) | NodeState::Undefined(_) => return None,
    };
    let d = details.as_ref()?;
    Some(NodeInfo {
        name: d.name().as_str().to_string(),
        pid: u32::try_from(d.process_id().value()).unwrap_or(0),
        alive,
    })
}

/// Retry an iceoryx2 listing a few times (it can fail while a service or node is being
/// created or removed next to it) and panic if it keeps failing.
fn retry<T, E: std::fmt::Debug>(what: &str, mut f: impl FnMut() -> Result<T, E>) -> T {
    let mut last = None;
    for _ in 0..5 {
        match f() {
            Ok(v) => return v,
            Err(e) => last = Some(e),
        }
    }
    panic!("iceoryx2: {what} failed: {last:?}")
}

/// The nodes attached to the service `service` of messaging pattern `pattern`, alive or dead;
/// `None` if there is no such service.
pub fn service_node_infos(service: &str, pattern: MessagingPattern) -> Option<Vec<NodeInfo>> {
    let name = ServiceName::new(service)
        .unwrap_or_else(|e| panic!("{service:?} is not a service name: {e:?}"));
    let details = retry(&format!("details of {service}"), || {
        ipc::Service::details(&name, pegsim_transport::config(), pattern)
    })?;
    let mut nodes: Vec<NodeInfo> = details
        .dynamic_details
        .map(|d| d.nodes.iter().filter_map(node_info).collect())
        .unwrap_or_default();
    nodes.sort();
    Some(nodes)
}

/// The names of the nodes attached to the publish-subscribe service `service` (e.g.
/// `pegsim/<run-id>/obs/p1`), sorted; `None` if there is no such service.
pub fn service_nodes(service: &str) -> Option<Vec<String>> {
    service_node_infos(service, MessagingPattern::PublishSubscribe)
        .map(|v| v.into_iter().map(|n| n.name).collect())
}

/// Wait until every node of `want` is attached to the publish-subscribe service `service`
/// (a process opens its services one after another, after its node exists), for at most
/// `deadline`; returns the nodes then attached, which may be more than `want`.
#[track_caller]
pub fn wait_service_nodes(
    service: &str,
    want: &BTreeSet<String>,
    deadline: Duration,
) -> BTreeSet<String> {
    poll_until(deadline, &format!("{want:?} on {service}"), || {
        let got: BTreeSet<String> = service_nodes(service)
            .unwrap_or_default()
            .into_iter()
            .collect();
        if want.is_subset(&got) {
            Ok(got)
        } else {
            Err(format!("{got:?}"))
        }
    })
}

/// The names of the nodes attached to the event service `service` (e.g.
/// `pegsim/<run-id>/wake/world`), sorted; `None` if there is no such service.
pub fn event_service_nodes(service: &str) -> Option<Vec<String>> {
    service_node_infos(service, MessagingPattern::Event)
        .map(|v| v.into_iter().map(|n| n.name).collect())
}

/// The payload type name of the publish-subscribe service `service` (e.g.
/// `pegsim::Observation`); `None` if there is no such service.
pub fn service_payload_type(service: &str) -> Option<String> {
    let name = ServiceName::new(service)
        .unwrap_or_else(|e| panic!("{service:?} is not a service name: {e:?}"));
    let details = retry(&format!("details of {service}"), || {
        ipc::Service::details(
            &name,
            pegsim_transport::config(),
            MessagingPattern::PublishSubscribe,
        )
    })?;
    Some(
        details
            .static_details
            .publish_subscribe()
            .message_type_details()
            .payload
            .type_name()
            .to_string(),
    )
}

/// Every service of the domain whose name starts with `prefix`, as (name, pattern), sorted.
fn services_with_prefix(prefix: &str) -> Vec<(String, &'static str)> {
    let mut found = Vec::new();
    retry("listing services", || {
        found.clear();
        ipc::Service::list(pegsim_transport::config(), |svc| {
            let name = svc.static_details.name().as_str();
            if name.starts_with(prefix) {
                let pattern = match svc.static_details.messaging_pattern() {
                    StaticPattern::PublishSubscribe(_) => "publish-subscribe",
                    StaticPattern::Event(_) => "event",
                    StaticPattern::RequestResponse(_) => "request-response",
                    _ => "other",
                };
                found.push((name.to_string(), pattern));
            }
            CallbackProgression::Continue
        })
    });
    found.sort();
    found
}

/// Every service (of any messaging pattern) of run `run_id`: the names starting with
/// `pegsim/<run-id>/`, sorted, each once.
pub fn run_services(run_id: &str) -> Vec<String> {
    let mut names: Vec<String> = services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    names.dedup();
    names
}

/// The services of run `run_id` of one messaging pattern (`"publish-subscribe"`, `"event"`
/// or `"request-response"`), sorted.
pub fn run_services_with_pattern(run_id: &str, pattern: &str) -> Vec<String> {
    services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .filter(|(_, p)| *p == pattern)
        .map(|(n, _)| n)
        .collect()
}

/// Like [`run_services`], with each service's messaging pattern: `"<name> (<pattern>)"`.
pub fn run_services_detailed(run_id: &str) -> Vec<String> {
    services_with_prefix(&format!("{}/", names::run_prefix(run_id)))
        .into_iter()
        .map(|(n, p)| format!("{n} ({p})"))
        .collect()
}

/// Every node, alive or dead, of run `run_id`: named `pegsim-<run-id>-<role>` where the role
/// holds no `-` (so run `a` does not claim the nodes of run `a-b`), sorted.
pub fn run_nodes(run_id: &str) -> Vec<NodeInfo> {
    let prefix = format!("pegsim-{run_id}-");
    let mut found = Vec::new();
    retry("listing nodes", || {
        found.clear();
        Node::<ipc::Service>::list(pegsim_transport::config(), |state| {
            if let Some(info) = node_info(&state) {
                if info
                    .name
                    .strip_prefix(&prefix)
                    .is_some_and(|role| !role.is_empty() && !role.contains('-'))
                {
                    found.push(info);
                }
            }
            CallbackProgression::Continue
        })
    });
    found.sort();
    found
}

/// A short description of what is left of run `run_id` (for failure messages).
pub fn run_leftovers(run_id: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "nodes {:?}; services {:?}",
        run_nodes(run_id),
        run_services_detailed(run_id)
    );
    s
}

/// Panic unless nothing of run `run_id` is left: no node (alive or dead) and no service.
#[track_caller]
pub fn assert_run_gone(run_id: &str, when: &str) {
    let nodes = run_nodes(run_id);
    let services = run_services_detailed(run_id);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "{when}: run {run_id} left nodes {nodes:?} and services {services:?}"
    );
}

/// The config of the test process's own nodes: pegsim's domain
/// ([`pegsim_transport::config`]), which has iceoryx2's automatic dead-node cleanup (on node
/// creation, node destruction and service open) turned off, so that the tests observe what
/// pegsim's processes clean up, rather than clean up for them.
pub fn observer_config() -> &'static iceoryx2::config::Config {
    let c = pegsim_transport::config();
    debug_assert!(!c.global.node.cleanup_dead_nodes_on_creation);
    c
}

/// An iceoryx2 node of the test process itself, in pegsim's domain, named `name` (choose a
/// name that is not `pegsim-<run-id>-…`, so that it is not counted as one of a run's nodes).
/// It installs no signal handler and never cleans up dead nodes ([`observer_config`]).
pub fn test_node(name: &str) -> IpcNode {
    let node_name =
        NodeName::new(name).unwrap_or_else(|e| panic!("{name:?} is not a node name: {e:?}"));
    NodeBuilder::new()
        .name(&node_name)
        .config(observer_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("cannot create the test node {name}: {e:?}"))
}

/// A subscriber of a run's ground truth in the test process, to see how far the game is. Its
/// node (`e2e-monitor-<run-id>`) is attached to the `truth` service while it lives: drop it
/// before checking that the run left nothing behind.
pub struct TruthMonitor {
    // Declared before the node: ports go first.
    rx: pegsim_transport::Receiver<GroundTruth>,
    _node: IpcNode,
    service: String,
    latest: Option<u64>,
}

impl TruthMonitor {
    /// Subscribe to run `run_id`'s ground truth, once its world has opened it (waits up to
    /// [`STARTUP`] for that: the monitor never creates a run's service itself).
    pub fn open(run_id: &str) -> TruthMonitor {
        let service = names::truth(run_id);
        let world: BTreeSet<String> = [node_name(run_id, "world")].into();
        wait_service_nodes(&service, &world, STARTUP);
        let node = test_node(&format!("e2e-monitor-{run_id}"));
        let rx = pegsim_transport::subscriber::<GroundTruth>(&node, &service)
            .unwrap_or_else(|e| panic!("cannot subscribe to {service}: {e}"));
        TruthMonitor {
            rx,
            _node: node,
            service,
            latest: None,
        }
    }

    /// The highest tick seen so far.
    pub fn latest_tick(&mut self) -> Option<u64> {
        let mut latest = self.latest;
        if let Err(e) = self.rx.drain(|t| latest = latest.max(Some(t.tick))) {
            panic!("receiving from {}: {e}", self.service);
        }
        self.latest = latest;
        latest
    }

    /// Wait until the world has published tick `tick` or later, for at most `deadline`.
    #[track_caller]
    pub fn wait_tick(&mut self, tick: u64, deadline: Duration) -> u64 {
        let service = self.service.clone();
        poll_until(
            deadline,
            &format!("tick {tick} on {service}"),
            || match self.latest_tick() {
                Some(t) if t >= tick => Ok(t),
                other => Err(format!("latest tick {other:?}")),
            },
        )
    }
}

/// Every key path of a JSON value (`latency.hops.tick.count`; array elements as `[]`), to
/// compare the shape of two reports whose numbers differ.
pub fn key_paths(value: &Value) -> BTreeSet<String> {
    fn walk(v: &Value, at: String, out: &mut BTreeSet<String>) {
        match v {
            Value::Object(map) => {
                for (k, child) in map {
                    let path = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    out.insert(path.clone());
                    walk(child, path, out);
                }
            }
            Value::Array(items) => {
                for child in items {
                    walk(child, format!("{at}[]"), out);
                }
            }
            _ => {}
        }
    }
    let mut out = BTreeSet::new();
    walk(value, String::new(), &mut out);
    out
}
