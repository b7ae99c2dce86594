//! [`ChildGuard`]: a started process whose output goes to files and which is killed (with
//! everything it started) when dropped.

use std::fs;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use crate::*;

static SEQ: AtomicUsize = AtomicUsize::new(0);

/// A fresh directory for the stdout/stderr files of processes labelled `label`.
pub(crate) fn log_dir(label: &str) -> PathBuf {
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
/// ([`pegsim_transport::Domain::cleanup_abandoned_runs`] in the test's [`domain`]; a [`Run`]
/// cleans its own run's on drop), so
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
    /// Start `cmd` (stdin is /dev/null) in the test's iceoryx2 domain ([`in_test_domain`]); its
    /// output goes to `<log_dir>/<label>.stdout` and `.stderr`.
    ///
    /// # Panics
    /// If it cannot be started.
    pub fn spawn(label: &str, mut cmd: Command, log_dir: &Path) -> ChildGuard {
        let stdout = log_dir.join(format!("{}.stdout", file_label(label)));
        let stderr = log_dir.join(format!("{}.stderr", file_label(label)));
        let file = |p: &Path| {
            fs::File::create(p).unwrap_or_else(|e| panic!("cannot create {}: {e}", p.display()))
        };
        in_test_domain(&mut cmd)
            .stdin(Stdio::null())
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
            domain().cleanup_abandoned_runs();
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
