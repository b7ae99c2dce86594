//! What the crate's process tests share: the test peer binary, free ports, unique run ids, and
//! child processes that are killed when the test ends (also when it fails).

#![allow(dead_code)] // each test file uses its own part

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// The test peer (`src/bin/pegsim-zenoh-peer.rs`).
pub const PEER: &str = env!("CARGO_BIN_EXE_pegsim-zenoh-peer");

/// A run id no other test (or test run) uses.
pub fn run_id(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "zt-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A session of the test process itself, listening on a free port of 127.0.0.1: the endpoint
/// (for the peers' `--zenoh-connect`) and the session.
pub fn listening_session() -> (String, zenoh::Session) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let session = pegsim_zenoh::ZenohArgs::listening(&endpoint)
        .expect("endpoint")
        .open()
        .expect("session");
    (endpoint, session)
}

/// A child process, killed and reaped when dropped; its stdout arrives line by line.
pub struct Proc {
    pub name: String,
    child: Child,
    lines: Receiver<String>,
    exited: Option<ExitStatus>,
}

impl Proc {
    /// Start `program args` (stdin piped and held, so an `alive` peer lives until dropped).
    pub fn start(name: &str, program: &str, args: &[String]) -> Proc {
        Proc::start_env(name, program, args, &[])
    }

    /// [`Proc::start`] with environment variables set (`Some`) or removed (`None`).
    pub fn start_env(
        name: &str,
        program: &str,
        args: &[String],
        env: &[(&str, Option<&str>)],
    ) -> Proc {
        let mut command = Command::new(program);
        for (key, value) in env {
            match value {
                Some(v) => command.env(key, v),
                None => command.env_remove(key),
            };
        }
        let mut child = command
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name} ({program}): {e}"));
        let stdout = child.stdout.take().expect("stdout piped");
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc {
            name: name.to_string(),
            child,
            lines,
            exited: None,
        }
    }

    /// The test peer with `args`.
    pub fn peer(name: &str, args: &[String]) -> Proc {
        Proc::start(name, PEER, args)
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The next line of its stdout, waiting at most `timeout`.
    pub fn line(&self, timeout: Duration) -> Option<String> {
        self.lines.recv_timeout(timeout).ok()
    }

    /// Close its stdin (an `alive` peer then ends on its own).
    pub fn close_stdin(&mut self) {
        drop(self.child.stdin.take());
    }

    /// SIGKILL it now.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
    }

    /// Wait for it to exit within `timeout` (its stdout closes as it exits); its status and
    /// its last line.
    pub fn finish(&mut self, timeout: Duration) -> (ExitStatus, String) {
        let until = Instant::now() + timeout;
        let mut last = String::new();
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => last = line,
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    panic!("{} did not finish within {timeout:?}", self.name)
                }
            }
        }
        let status = self.child.wait().expect("wait");
        self.exited = Some(status);
        (status, last)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.exited.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `--run-id ID` and the Zenoh flags, as arguments.
pub fn common(run: &str, zenoh: &[&str]) -> Vec<String> {
    let mut v = vec!["--run-id".to_string(), run.to_string()];
    v.extend(zenoh.iter().map(|s| s.to_string()));
    v
}

/// `role --run-id ID zenoh…` plus `extra`.
pub fn args(role: &str, run: &str, zenoh: &[&str], extra: &[&str]) -> Vec<String> {
    let mut v = vec![role.to_string()];
    v.extend(common(run, zenoh));
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// The value of `key=` in a summary line.
pub fn field(line: &str, key: &str) -> Option<u64> {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.parse().ok())
}
